//! `wind-driver sweep`: the shards of a grid, flown apart (by flag and by a Slurm array's
//! environment) and merged, give the single-process table byte for byte; a killed run resumes
//! where it stopped; a merge with a hole in the grid is refused. The spec is the bundled
//! `config/sweeps/smoke.toml` (16 lockstep flights of the default mission).

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sweep(args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_wind-driver"));
    c.current_dir(root()).arg("sweep").args(args);
    for k in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
        "JOB_COMPLETION_INDEX",
    ] {
        c.env_remove(k);
    }
    c.envs(env.iter().copied());
    let out = c.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn shards_merge_into_the_single_process_table_and_a_killed_run_resumes() {
    let dir = std::env::temp_dir().join(format!("wind-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let s = |p: &str| dir.join(p).display().to_string();
    let spec = "config/sweeps/smoke.toml";

    // The whole grid in one process, two flights at a time.
    let (code, out, err) = sweep(&[spec, "--out", &s("whole"), "--jobs", "2"], &[]);
    assert_eq!(code, 0, "{out}\n{err}");
    let whole = bytes(&dir.join("whole/runs.csv"));
    let text = String::from_utf8_lossy(&whole).to_string();
    assert_eq!(text.lines().count(), 17, "a header and 16 rows:\n{text}");
    assert!(
        text.lines().skip(1).all(|l| l.contains(",true,false,")),
        "every flight completed:\n{text}"
    );
    assert!(
        out.contains("16 flights") && dir.join("whole/summary.png").exists(),
        "{out}"
    );

    // Three shards: one by flag, two as Slurm array tasks 1 and 2 of --array=1-3.
    let (code, _, err) = sweep(&[spec, "--out", &s("parts"), "--shard", "0/3", "--jobs", "1"], &[]);
    assert_eq!(code, 0, "{err}");
    for id in ["2", "3"] {
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", id),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ];
        let (code, _, err) = sweep(&[spec, "--out", &s("parts")], &slurm);
        assert_eq!(code, 0, "{err}");
    }
    let rows = |k: usize| {
        String::from_utf8_lossy(&bytes(&dir.join(format!("parts/shard-{k}-of-3/runs.csv"))))
            .lines()
            .count()
            - 1
    };
    assert_eq!((rows(0), rows(1), rows(2)), (6, 5, 5), "16 flights as 6 + 5 + 5");

    // Two shards are not the grid: refused, naming what is missing.
    let (code, _, err) = sweep(
        &[
            "merge",
            &s("parts/shard-0-of-3"),
            &s("parts/shard-2-of-3"),
            "--out",
            &s("holes"),
        ],
        &[],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("5 of 16 flights are in no shard"), "{err}");

    let (code, out, err) = sweep(&["merge", &s("parts"), "--out", &s("merged")], &[]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(
        bytes(&dir.join("merged/runs.csv")) == whole,
        "the merged table differs from the single run's"
    );
    assert_eq!(
        bytes(&dir.join("merged/summary.csv")),
        bytes(&dir.join("whole/summary.csv"))
    );

    // A run killed after 5 flights, mid-way through writing the sixth row: the rerun keeps the
    // 5, flies the other 11, and the table is the whole one again.
    std::fs::create_dir_all(dir.join("killed")).unwrap();
    std::fs::copy(dir.join("whole/sweep.json"), dir.join("killed/sweep.json")).unwrap();
    let cut: Vec<&str> = text.lines().take(7).collect();
    let partial = format!("{}\n{}", cut[..6].join("\n"), &cut[6][..cut[6].len() / 2]);
    std::fs::write(dir.join("killed/runs.csv"), partial).unwrap();
    let (code, _, err) = sweep(&[spec, "--out", &s("killed")], &[]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("5 already flown"), "{err}");
    assert!(err.contains("sweep: 11 flights in"), "{err}");
    assert!(
        bytes(&dir.join("killed/runs.csv")) == whole,
        "the resumed table differs"
    );

    // Another spec's table is not resumed into.
    let other = dir.join("other.toml");
    std::fs::write(
        &other,
        "winds = [\"calm\"]\nseeds = [1]\n[[configs]]\nname = \"default\"\n",
    )
    .unwrap();
    let (code, _, err) = sweep(&[&other.display().to_string(), "--out", &s("whole")], &[]);
    assert_ne!(code, 0);
    assert!(err.contains("use another --out"), "{err}");

    // The metrics a spec keeps are the table's columns (what became of the flight always).
    std::fs::write(
        &other,
        "winds = [\"calm\"]\nseeds = [1]\nmetrics = [\"rmse_truth_m\", \"energy_j\"]\n[[configs]]\nname = \"default\"\n",
    )
    .unwrap();
    let (code, _, err) = sweep(&[&other.display().to_string(), "--out", &s("few")], &[]);
    assert_eq!(code, 0, "{err}");
    let table = String::from_utf8_lossy(&bytes(&dir.join("few/runs.csv"))).to_string();
    assert_eq!(
        table.lines().next(),
        Some("index,config,world,wind,autopilot,telemetry,seed,completed,crashed,rmse_truth_m,energy_j,reason")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_kubernetes_job_passes_its_own_shard_count() {
    // Kubernetes gives a pod its index but not the count: the manifest must set JOB_COMPLETIONS
    // to its completions, or shards would overlap or leave flights out.
    let text = std::fs::read_to_string(root().join("deploy/k8s/sweep-job.yaml")).unwrap();
    let value_after = |key: &str| -> String {
        let at = text.find(key).unwrap_or_else(|| panic!("{key} not in the manifest"));
        text[at + key.len()..]
            .split_whitespace()
            .next()
            .unwrap()
            .trim_matches('"')
            .to_string()
    };
    let completions = value_after("completions:");
    let at = text.find("name: JOB_COMPLETIONS").expect("JOB_COMPLETIONS is set");
    let count = text[at..]
        .split("value:")
        .nth(1)
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .trim_matches('"');
    assert_eq!(completions, count);
    assert_eq!(value_after("completionMode:"), "Indexed");
    assert!(
        text.contains("\"sweep\", \"config/sweeps/"),
        "the pods run a bundled spec"
    );
}
