//! The sweep on a real Slurm cluster: a single-node cluster on localhost (`slurmctld` and
//! `slurmd` of Debian's `slurm-wlm`, auth/none), started by `deploy/slurm/local-cluster.sh`, runs
//! `config/sweeps/smoke.toml` as an array of 4 with the merge as a dependent job
//! (`deploy/slurm/submit.sh`), and the merged table must equal a single-process run's byte for
//! byte. Needs root (slurmd launches the jobs, the script installs slurm-wlm when missing): it
//! runs when WIND_SLURM=1, as `.ci/run` sets it, and says so and passes otherwise.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sh(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?}: {text}");
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Stops the cluster however the test ends.
struct Cluster(PathBuf);

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(root().join("deploy/slurm/local-cluster.sh"))
            .arg("stop")
            .arg(&self.0)
            .status();
    }
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_slurm_array_of_4_and_its_merge_equal_the_single_process_sweep() {
    if std::env::var("WIND_SLURM").as_deref() != Ok("1") {
        println!("WIND_SLURM is not 1: no Slurm cluster started (.ci/run sets it)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("wind-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cluster_dir = dir.join("cluster");
    // Ports of this run's own, so that a cluster left by another run is never the one asked.
    let base = 20000 + (std::process::id() % 20000) as u16;
    let start = std::time::Instant::now();
    let export = sh(Command::new(root().join("deploy/slurm/local-cluster.sh"))
        .arg("start")
        .arg(&cluster_dir)
        .env("SLURMCTLD_PORT", base.to_string())
        .env("SLURMD_PORT", (base + 1).to_string()));
    let _cluster = Cluster(cluster_dir.clone());
    let conf = export.trim().trim_start_matches("export SLURM_CONF=").to_string();
    assert!(conf.ends_with("slurm.conf"), "{export}");
    println!("cluster up in {:.1} s", start.elapsed().as_secs_f64());

    let bin = env!("CARGO_BIN_EXE_wind-driver");
    let out = dir.join("shards");
    let t0 = std::time::Instant::now();
    let ids = sh(Command::new(root().join("deploy/slurm/submit.sh"))
        .current_dir(root())
        .args(["config/sweeps/smoke.toml"])
        .arg(&out)
        .arg("4")
        .env("SLURM_CONF", &conf)
        .env("WIND_DRIVER", bin));
    let ids: Vec<&str> = ids.split_whitespace().collect();
    assert_eq!(ids.len(), 2, "{ids:?}");
    sh(Command::new(root().join("deploy/slurm/wait-jobs.sh"))
        .args(&ids)
        .env("SLURM_CONF", &conf)
        .env("WAIT_JOBS_TIMEOUT", "600"));
    let wall = t0.elapsed().as_secs_f64();
    println!("array job {} and merge job {}: done in {wall:.1} s", ids[0], ids[1]);
    for k in 0..4 {
        assert!(
            out.join(format!("shard-{k}-of-4/runs.csv")).exists(),
            "shard {k} wrote nothing"
        );
    }

    let single = dir.join("single");
    sh(Command::new(bin)
        .current_dir(root())
        .args(["-q", "sweep", "config/sweeps/smoke.toml", "--out"])
        .arg(&single));
    let merged = read(&out.join("runs.csv"));
    let whole = read(&single.join("runs.csv"));
    assert_eq!(String::from_utf8_lossy(&merged).lines().count(), 17);
    assert!(
        merged == whole,
        "the merged table differs from the single-process run's"
    );
    assert_eq!(read(&out.join("summary.csv")), read(&single.join("summary.csv")));
    println!("merged table = single-process table ({} bytes)", merged.len());
    drop(_cluster);
    let _ = std::fs::remove_dir_all(&dir);
}
