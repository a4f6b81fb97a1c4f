//! A sweep's spec (`config/sweeps/*.toml`): the axes whose every combination is one flight, and
//! the grid they span, in one fixed order, so that a flight's index names the same flight in
//! every process, every shard and every rerun.

use super::flights::{ALWAYS, METRICS};
use crate::cmd::experiment::{Mismatch, mismatched};
use crate::config::CompanionConfig;
use crate::flight::engage::AutopilotKind;
use crate::flight::mission::Mission;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use wind_common::config_file::{ConfigError, parse_toml};
use wind_common::world::WorldFile;
use wind_sitl::physics::wind::parse_wind_spec;
use wind_sitl::vehicle::estimator::Telemetry;

/// The file as written. Paths are relative to the spec's own folder.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    /// Companion configurations: a name (the table's column) and a file; without `path`, the
    /// bundled `config/companion.toml` (name "default") or the paper's gains (name "paper").
    configs: Vec<ConfigEntry>,
    /// Winds, as `demo --wind` takes them (air velocity in local NED, m/s).
    winds: Vec<String>,
    /// Worlds with their missions; without `world`, open air; without `mission`, the default
    /// mission (take-off, hover, 4 m square, landing).
    #[serde(default = "open_air")]
    worlds: Vec<WorldEntry>,
    /// Simulated autopilot personalities: "px4", "ardupilot".
    #[serde(default = "px4_only")]
    autopilots: Vec<String>,
    /// Telemetry presets of the simulator: "gps" (an EKF's estimate), "rtk", "mocap", "ideal".
    #[serde(default = "gps_only")]
    telemetry: Vec<String>,
    /// Seeds of the simulator's random parts (telemetry errors, turbulence), each one flight.
    seeds: Vec<u64>,
    /// The metric columns to keep (default: all); completed, crashed and reason are always kept.
    metrics: Option<Vec<String>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigEntry {
    name: String,
    path: Option<PathBuf>,
    /// The companion's model of the vehicle put wrong against the simulator's truth
    /// (`experiment mismatch`): scale factors on its mass and drag, and a hover throttle set to
    /// this fraction of the simulated autopilot's true one instead of read from it.
    model: Option<ModelScale>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelScale {
    #[serde(default = "one")]
    mass: f64,
    #[serde(default = "one")]
    drag: f64,
    hover_throttle: Option<f64>,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldEntry {
    name: String,
    world: Option<PathBuf>,
    mission: Option<PathBuf>,
}

fn open_air() -> Vec<WorldEntry> {
    vec![WorldEntry {
        name: "open".into(),
        world: None,
        mission: None,
    }]
}

fn px4_only() -> Vec<String> {
    vec!["px4".into()]
}

fn gps_only() -> Vec<String> {
    vec!["gps".into()]
}

/// A world axis entry, loaded.
#[derive(Debug, Clone)]
pub struct WorldCase {
    pub name: String,
    pub world: Option<WorldFile>,
    pub mission: Mission,
}

/// The spec, loaded and checked: every file read, every name valid.
#[derive(Debug, Clone)]
pub struct Spec {
    pub configs: Vec<(String, CompanionConfig)>,
    /// Per configuration, its model put wrong for each flight's personality (`mismatched`).
    pub models: Vec<Option<Mismatch>>,
    pub winds: Vec<String>,
    pub worlds: Vec<WorldCase>,
    pub autopilots: Vec<AutopilotKind>,
    pub telemetry: Vec<(String, Telemetry)>,
    pub seeds: Vec<u64>,
    /// The metric columns kept, in `flights::METRICS`'s order.
    pub metrics: Vec<&'static str>,
    /// A hash of the spec's text and of every file it names: shards of another spec (or of
    /// this one after an edit) are refused by `merge` and by a resumed run.
    pub fingerprint: String,
}

/// One flight of the grid: an index into each axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cell {
    pub index: usize,
    pub config: usize,
    pub world: usize,
    pub wind: usize,
    pub autopilot: usize,
    pub telemetry: usize,
    pub seed: usize,
}

fn bad(file: &str, field: &str, msg: impl Into<String>) -> String {
    ConfigError::invalid(file, field, msg).to_string()
}

/// FNV-1a over the bytes: stable across builds and machines (std's hasher is not promised to be).
fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

impl Spec {
    /// Read and check `path`: one line naming the field on any error.
    pub fn load(path: &Path) -> Result<Spec, String> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| format!("{file}: {e}"))?;
        Spec::parse(&file, &text, path.parent().unwrap_or(Path::new(".")))
    }

    /// A spec's `text` (named `file` in errors), its paths relative to `dir`.
    pub fn parse(file: &str, text: &str, dir: &Path) -> Result<Spec, String> {
        let file = file.to_string();
        let raw: SpecFile = parse_toml(&file, text).map_err(|e| e.to_string())?;
        let mut hash = fnv1a(text.as_bytes(), 0xcbf2_9ce4_8422_2325);
        let mut read = |p: &Path, field: &str| -> Result<PathBuf, String> {
            let full = dir.join(p);
            let bytes = std::fs::read(&full).map_err(|e| bad(&file, field, format!("{}: {e}", full.display())))?;
            hash = fnv1a(&bytes, hash);
            Ok(full)
        };
        let (mut configs, mut models) = (Vec::new(), Vec::new());
        for (i, c) in raw.configs.iter().enumerate() {
            let field = format!("configs[{i}].path");
            let config = match (&c.path, c.name.as_str()) {
                (Some(p), _) => {
                    let full = read(p, &field)?;
                    CompanionConfig::load(&full).map_err(|e| bad(&file, &field, e.to_string()))?
                }
                (None, "paper") => CompanionConfig::paper(),
                (None, "default") => CompanionConfig::bundled(),
                (None, _) if c.model.is_some() => CompanionConfig::bundled(),
                (None, other) => {
                    return Err(bad(
                        &file,
                        &field,
                        format!(
                            "config `{other}` has no path (built in: `default`, `paper`, or any name with a `model`)"
                        ),
                    ));
                }
            };
            configs.push((c.name.clone(), config));
            let field = format!("configs[{i}].model");
            models.push(match c.model {
                None => None,
                Some(m) => {
                    let ok = |v: f64| v.is_finite() && (0.2..=5.0).contains(&v);
                    if !(ok(m.mass) && ok(m.drag) && m.hover_throttle.is_none_or(ok)) {
                        return Err(bad(&file, &field, "scale factors must be in 0.2..=5"));
                    }
                    Some(Mismatch {
                        name: "spec",
                        mass: m.mass,
                        drag: m.drag,
                        hover: m.hover_throttle,
                    })
                }
            });
        }
        for (i, w) in raw.winds.iter().enumerate() {
            parse_wind_spec(w, 1).map_err(|e| bad(&file, &format!("winds[{i}]"), e.to_string()))?;
        }
        let mut worlds = Vec::new();
        for (i, w) in raw.worlds.iter().enumerate() {
            let world = match &w.world {
                Some(p) => Some(crate::config::load_world(&read(p, &format!("worlds[{i}].world"))?)?),
                None => None,
            };
            let mission = match &w.mission {
                Some(p) => {
                    let field = format!("worlds[{i}].mission");
                    Mission::load(&read(p, &field)?).map_err(|e| bad(&file, &field, e.to_string()))?
                }
                None => Mission::default_mission(),
            };
            worlds.push(WorldCase {
                name: w.name.clone(),
                world,
                mission,
            });
        }
        let autopilots = raw
            .autopilots
            .iter()
            .enumerate()
            .map(|(i, a)| match a.as_str() {
                "px4" => Ok(AutopilotKind::Px4),
                "ardupilot" => Ok(AutopilotKind::ArduPilot),
                other => Err(bad(
                    &file,
                    &format!("autopilots[{i}]"),
                    format!("`{other}`: px4 or ardupilot"),
                )),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let telemetry = raw
            .telemetry
            .iter()
            .enumerate()
            .map(|(i, t)| {
                Telemetry::parse(t)
                    .map(|p| (t.clone(), p))
                    .map_err(|e| bad(&file, &format!("telemetry[{i}]"), e))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let metrics = match &raw.metrics {
            None => METRICS.to_vec(),
            Some(v) => {
                for (i, m) in v.iter().enumerate() {
                    if !METRICS.contains(&m.as_str()) {
                        return Err(bad(
                            &file,
                            &format!("metrics[{i}]"),
                            format!("`{m}`: one of {}", METRICS.join(", ")),
                        ));
                    }
                }
                METRICS
                    .iter()
                    .copied()
                    .filter(|m| ALWAYS.contains(m) || v.iter().any(|x| x == m))
                    .collect()
            }
        };
        let spec = Spec {
            configs,
            models,
            metrics,
            winds: raw.winds.clone(),
            worlds,
            autopilots,
            telemetry,
            seeds: raw.seeds.clone(),
            fingerprint: format!("{hash:016x}"),
        };
        spec.check_axes(&file, &raw)?;
        Ok(spec)
    }

    /// Every axis has an entry, and no two entries of an axis share a name (a row's name must
    /// say which flight it is).
    fn check_axes(&self, file: &str, raw: &SpecFile) -> Result<(), String> {
        let names: [(&str, Vec<String>); 6] = [
            ("configs", raw.configs.iter().map(|c| c.name.clone()).collect()),
            ("winds", raw.winds.clone()),
            ("worlds", raw.worlds.iter().map(|w| w.name.clone()).collect()),
            ("autopilots", raw.autopilots.clone()),
            ("telemetry", raw.telemetry.clone()),
            ("seeds", raw.seeds.iter().map(u64::to_string).collect()),
        ];
        for (axis, v) in names {
            if v.is_empty() {
                return Err(bad(file, axis, "empty: give at least one"));
            }
            for (i, n) in v.iter().enumerate() {
                if v[..i].contains(n) {
                    return Err(bad(file, &format!("{axis}[{i}]"), format!("`{n}` is given twice")));
                }
                if n.contains(['\n', '\r']) {
                    return Err(bad(file, &format!("{axis}[{i}]"), "a name may not hold a line break"));
                }
            }
        }
        Ok(())
    }

    /// A spec built in code (an experiment's grid over configurations made on the fly), in open
    /// air on the default mission.
    pub fn in_code(
        configs: Vec<(String, CompanionConfig)>,
        winds: &[&str],
        autopilots: &[AutopilotKind],
        telemetry: &[(&str, Telemetry)],
        seeds: Vec<u64>,
    ) -> Spec {
        Spec {
            models: vec![None; configs.len()],
            configs,
            winds: winds.iter().map(|w| w.to_string()).collect(),
            worlds: vec![WorldCase {
                name: "open".into(),
                world: None,
                mission: Mission::default_mission(),
            }],
            autopilots: autopilots.to_vec(),
            telemetry: telemetry.iter().map(|(n, t)| (n.to_string(), *t)).collect(),
            seeds,
            metrics: METRICS.to_vec(),
            fingerprint: "in code".into(),
        }
    }

    /// Every configuration based on `config` instead (an experiment's `--config`), each with its
    /// own model error, if any.
    pub fn rebase(&mut self, config: &CompanionConfig) {
        for c in &mut self.configs {
            c.1 = config.clone();
        }
    }

    /// The configuration cell `c` flies, for its personality: its model put wrong if the spec
    /// says so.
    pub fn config_for(&self, c: &Cell) -> CompanionConfig {
        let base = &self.configs[c.config].1;
        match self.models.get(c.config).copied().flatten() {
            Some(m) => {
                let p = match self.autopilots[c.autopilot] {
                    AutopilotKind::Px4 => wind_sitl::autopilot::Personality::Px4,
                    AutopilotKind::ArduPilot => wind_sitl::autopilot::Personality::ArduPilot,
                };
                mismatched(base, &m, p)
            }
            None => base.clone(),
        }
    }

    /// The number of flights in the grid.
    pub fn flights(&self) -> usize {
        self.configs.len()
            * self.worlds.len()
            * self.winds.len()
            * self.autopilots.len()
            * self.telemetry.len()
            * self.seeds.len()
    }

    /// Flight `index` of the grid: the seed varies fastest, then telemetry, autopilot, wind,
    /// world, configuration.
    pub fn cell(&self, index: usize) -> Cell {
        let mut r = index;
        let mut take = |n: usize| {
            let k = r % n;
            r /= n;
            k
        };
        let seed = take(self.seeds.len());
        let telemetry = take(self.telemetry.len());
        let autopilot = take(self.autopilots.len());
        let wind = take(self.winds.len());
        let world = take(self.worlds.len());
        let config = take(self.configs.len());
        Cell {
            index,
            config,
            world,
            wind,
            autopilot,
            telemetry,
            seed,
        }
    }

    /// The axes' values of a cell as the table writes them (config, world, wind, autopilot,
    /// telemetry, seed).
    pub fn names(&self, c: &Cell) -> [String; 6] {
        [
            self.configs[c.config].0.clone(),
            self.worlds[c.world].name.clone(),
            self.winds[c.wind].clone(),
            crate::cmd::autopilot_name(self.autopilots[c.autopilot]).to_string(),
            self.telemetry[c.telemetry].0.clone(),
            self.seeds[c.seed].to_string(),
        ]
    }
}

/// Which part of the grid a process flies: shard `k` of `n` (0-based) takes every flight whose
/// index is `k` modulo `n`, so the shards partition the grid for any `n`, and each holds a share
/// of every cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    pub const WHOLE: Shard = Shard { k: 0, n: 1 };

    /// `K/N`, 0 <= K < N.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let err = || format!("--shard {s}: expected K/N with 0 <= K < N (K counts from 0)");
        let (k, n) = s.split_once('/').ok_or_else(err)?;
        let (k, n) = (
            k.trim().parse().map_err(|_| err())?,
            n.trim().parse().map_err(|_| err())?,
        );
        if n == 0 || k >= n {
            return Err(err());
        }
        Ok(Shard { k, n })
    }

    /// The shard a batch scheduler gives through the environment: a Slurm job array
    /// (SLURM_ARRAY_TASK_ID counted from SLURM_ARRAY_TASK_MIN, of SLURM_ARRAY_TASK_COUNT), or a
    /// Kubernetes Indexed Job (JOB_COMPLETION_INDEX, of JOB_COMPLETIONS, which the manifest
    /// sets: Kubernetes does not pass the count). None when neither is set.
    pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, String> {
        let num = |name: &str| -> Result<Option<usize>, String> {
            get(name)
                .map(|v| v.trim().parse().map_err(|_| format!("{name}={v}: not a whole number")))
                .transpose()
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let n = num("SLURM_ARRAY_TASK_COUNT")?
                .ok_or("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not: give --shard K/N")?;
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let k = id
                .checked_sub(min)
                .ok_or("SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?;
            if n == 0 || k >= n {
                return Err(format!(
                    "Slurm array task {id} (from {min}) is not one of {n}: the array must be contiguous, e.g. --array=0-{}",
                    n.max(1) - 1
                ));
            }
            return Ok(Some(Shard { k, n }));
        }
        if let Some(k) = num("JOB_COMPLETION_INDEX")? {
            let n = num("JOB_COMPLETIONS")?.ok_or(
                "JOB_COMPLETION_INDEX is set but JOB_COMPLETIONS is not: set it in the Job's env, or give --shard K/N",
            )?;
            if n == 0 || k >= n {
                return Err(format!("JOB_COMPLETION_INDEX {k} is not below JOB_COMPLETIONS {n}"));
            }
            return Ok(Some(Shard { k, n }));
        }
        Ok(None)
    }

    /// Whether flight `index` is this shard's.
    pub fn holds(&self, index: usize) -> bool {
        index % self.n == self.k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: std::collections::HashMap<String, String> =
            pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn the_shards_partition_the_grid_whatever_their_number() {
        for total in [1usize, 7, 16, 144] {
            for n in 1..=9 {
                let mut seen = vec![0u32; total];
                for k in 0..n {
                    for (i, s) in seen.iter_mut().enumerate() {
                        *s += u32::from(Shard { k, n }.holds(i));
                    }
                }
                assert!(seen.iter().all(|c| *c == 1), "{total} flights in {n} shards: {seen:?}");
            }
        }
    }

    #[test]
    fn a_shard_is_read_from_the_flag_slurm_or_kubernetes() {
        assert_eq!(Shard::parse("2/4"), Ok(Shard { k: 2, n: 4 }));
        for bad in ["4/4", "1/0", "-1/3", "1", "a/b", "1/2/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(Shard::from_env(env(&[])), Ok(None));
        let slurm = env(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "4")]);
        assert_eq!(Shard::from_env(slurm), Ok(Some(Shard { k: 3, n: 4 })));
        // --array=1-4: ids from 1.
        let from_one = env(&[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ]);
        assert_eq!(Shard::from_env(from_one), Ok(Some(Shard { k: 0, n: 4 })));
        // --array=0,5 is not a contiguous 0..N: refused rather than a shard flown twice.
        let gap = env(&[("SLURM_ARRAY_TASK_ID", "5"), ("SLURM_ARRAY_TASK_COUNT", "2")]);
        assert!(Shard::from_env(gap).unwrap_err().contains("contiguous"));
        let k8s = env(&[("JOB_COMPLETION_INDEX", "1"), ("JOB_COMPLETIONS", "3")]);
        assert_eq!(Shard::from_env(k8s), Ok(Some(Shard { k: 1, n: 3 })));
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "1")])).is_err());
        assert!(Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "x"), ("SLURM_ARRAY_TASK_COUNT", "2")])).is_err());
    }

    fn spec_in(dir: &Path, text: &str) -> Result<Spec, String> {
        let p = dir.join("spec.toml");
        std::fs::write(&p, text).unwrap();
        Spec::load(&p)
    }

    #[test]
    fn every_index_is_one_cell_and_a_bad_spec_names_its_field() {
        let dir = std::env::temp_dir().join(format!("wind-sweep-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let s = spec_in(
            &dir,
            "winds = [\"calm\", \"const:0,5,0\", \"r15:2\"]\nautopilots = [\"px4\", \"ardupilot\"]\n\
             telemetry = [\"gps\", \"ideal\"]\nseeds = [1, 2, 3, 4]\n\
             [[configs]]\nname = \"default\"\n[[configs]]\nname = \"paper\"\n",
        )
        .unwrap();
        assert_eq!(s.flights(), 3 * 2 * 2 * 4 * 2);
        let mut cells: Vec<_> = (0..s.flights()).map(|i| s.names(&s.cell(i))).collect();
        assert_eq!(
            s.names(&s.cell(0)),
            ["default", "open", "calm", "px4", "gps", "1"].map(String::from)
        );
        assert_eq!(s.names(&s.cell(1))[5], "2", "the seed varies fastest");
        cells.sort();
        cells.dedup();
        assert_eq!(cells.len(), s.flights(), "two indices name the same flight");
        for (text, field) in [
            (
                "winds = [\"gale\"]\nseeds = [1]\n[[configs]]\nname = \"default\"\n",
                "winds[0]",
            ),
            (
                "winds = [\"calm\"]\nseeds = []\n[[configs]]\nname = \"default\"\n",
                "seeds",
            ),
            (
                "winds = [\"calm\"]\nseeds = [1, 1]\n[[configs]]\nname = \"default\"\n",
                "seeds[1]",
            ),
            (
                "winds = [\"calm\"]\nseeds = [1]\nautopilots = [\"inav\"]\n[[configs]]\nname = \"default\"\n",
                "autopilots[0]",
            ),
            (
                "winds = [\"calm\"]\nseeds = [1]\n[[configs]]\nname = \"mine\"\n",
                "configs[0].path",
            ),
            (
                "winds = [\"calm\"]\nseeds = [1]\n[[configs]]\nname = \"x\"\npath = \"nope.toml\"\n",
                "configs[0].path",
            ),
            (
                "winds = [\"calm\"]\nseed = [1]\n[[configs]]\nname = \"default\"\n",
                "seed",
            ),
            (
                "winds = [\"calm\"]\nseeds = [1]\nmetrics = [\"rmse\"]\n[[configs]]\nname = \"default\"\n",
                "metrics[0]",
            ),
            (
                "winds = [\"calm\"]\nseeds = [1]\n[[configs]]\nname = \"m\"\nmodel = { mass = 0 }\n",
                "configs[0].model",
            ),
        ] {
            let e = spec_in(&dir, text).unwrap_err();
            assert!(e.contains(field) && !e.contains('\n'), "{field}: {e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
