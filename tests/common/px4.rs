//! A real PX4 for the tests: upstream PX4 SITL (SIH quadrotor) from `../shared/px4-sitl` or
//! `$WIND_PX4_SITL`, one instance per test (ports and system id shifted by its number), and the
//! companion flown against it.

use super::Gcs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The PX4 SITL folder (`bin/px4`, `etc/`), if there is one.
pub fn px4_home() -> Option<PathBuf> {
    let dir = std::env::var_os("WIND_PX4_SITL")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/px4-sitl"));
    if dir.join("bin/px4").is_file() {
        return Some(dir);
    }
    let msg = format!(
        "real PX4 tests NOT RUN: no PX4 SITL at {} (set WIND_PX4_SITL)",
        dir.display()
    );
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{msg}");
    }
    eprintln!("\n*** {msg} ***\n");
    None
}

/// One running PX4 SITL instance; stopped (SIGINT, then SIGKILL) when dropped.
pub struct Px4 {
    child: Child,
    pub instance: u16,
    pub work: PathBuf,
}

impl Px4 {
    pub fn start(home: &Path, instance: u16) -> Px4 {
        let work = std::env::temp_dir().join(format!("wd-px4-{instance}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&work);
        let bin = work.join("bin");
        std::fs::create_dir_all(&bin).unwrap();
        // PX4 runs its startup script's commands through `px4-NAME` links to its own binary; a
        // copied build may hold them as small text files naming `px4`: either way, make real links
        // in a folder of ours.
        std::os::unix::fs::symlink(home.join("bin/px4"), bin.join("px4")).unwrap();
        for e in std::fs::read_dir(home.join("bin")).unwrap().flatten() {
            let name = e.file_name();
            let n = name.to_string_lossy();
            if n.starts_with("px4-") {
                // A build tree holds them as symlinks (copying one would copy the whole binary).
                let link = e.file_type().is_ok_and(|t| t.is_symlink());
                let text = std::fs::read_to_string(e.path()).unwrap_or_default();
                if link || text.trim() == "px4" {
                    std::os::unix::fs::symlink("px4", bin.join(&*n)).unwrap();
                } else {
                    std::fs::copy(e.path(), bin.join(&*n)).unwrap();
                }
            }
        }
        let child = Command::new(bin.join("px4"))
            .args(["-d", "-i", &instance.to_string()])
            .arg(home.join("etc"))
            .current_dir(&work)
            .env("PX4_SIM_MODEL", "sihsim_quadx")
            .env("PX4_SIMULATOR", "sihsim")
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(work.join("px4.log")).unwrap())
            .stderr(Stdio::null())
            .spawn()
            .expect("PX4 starts");
        Px4 { child, instance, work }
    }

    pub fn system_id(&self) -> u8 {
        self.instance as u8 + 1
    }

    /// Where PX4 sends its onboard (offboard API) link (instances 0..9 each have their own).
    pub fn companion_addr(&self) -> String {
        format!("127.0.0.1:{}", 14540 + self.instance)
    }

    /// A ground station on this instance: PX4's ground-station link listens on 18570 + N and
    /// sends to 14550 whatever the instance, so the ground station talks first, from a port of
    /// its own, and PX4 answers it there.
    pub async fn gcs(&self) -> Gcs {
        let gcs = Gcs::bind("127.0.0.1:0".parse().unwrap()).await;
        gcs.hello(([127, 0, 0, 1], 18570 + self.instance).into());
        assert!(
            gcs.wait_beat(Duration::from_secs(20)).await,
            "PX4 {} never answered",
            self.instance
        );
        gcs
    }

    /// The shipped default configuration (`config/companion.toml`: its 1.5 kg model, not SIH's
    /// 1 kg; nothing typed in for this vehicle), aimed at this instance's system id.
    pub fn companion_config(&self) -> PathBuf {
        self.config_from(include_str!("../../config/companion.toml"))
    }

    /// A companion configuration's `text`, aimed at this instance's system id, in its folder.
    pub fn config_from(&self, text: &str) -> PathBuf {
        let line = text
            .lines()
            .find(|l| l.starts_with("target_system"))
            .expect("target_system in the config");
        let ours = text.replace(line, &format!("target_system = {}", self.system_id()));
        let path = self.work.join("companion.toml");
        std::fs::write(&path, ours).unwrap();
        path
    }

    /// `wind-driver fly` against this instance.
    pub fn fly(&self) -> Child {
        self.fly_tracked_by("companion")
    }

    /// `wind-driver fly --track-with WHO` against this instance.
    pub fn fly_tracked_by(&self, who: &str) -> Child {
        self.fly_with(who, &self.companion_config(), None)
    }

    /// `wind-driver fly --track-with WHO --config CONFIG [--mission MISSION]` against this
    /// instance; the flight's recording goes to `logs/flight.tlog` in its folder.
    pub fn fly_with(&self, who: &str, config: &Path, mission: Option<&Path>) -> Child {
        let mut c = Command::new(env!("CARGO_BIN_EXE_wind-driver"));
        c.args([
            "fly",
            "--json",
            "--heartbeat-wait-s",
            "60",
            "--track-with",
            who,
            "--connect",
        ])
        .arg(format!("udpin:{}", self.companion_addr()))
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(self.work.join("logs"));
        if let Some(m) = mission {
            c.arg("--mission").arg(m);
        }
        c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
    }
}

impl Drop for Px4 {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status();
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(3) {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.work);
    }
}

/// The companion's summary and stderr once it has exited.
pub async fn finish(child: Child) -> (Option<i32>, serde_json::Value, String) {
    let out = tokio::task::spawn_blocking(move || child.wait_with_output())
        .await
        .unwrap()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let summary = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}\n{stderr}"));
    (out.status.code(), summary, stderr)
}
