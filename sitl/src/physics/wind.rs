//! Wind fields: seeded, deterministic air velocity as a function of time and position.
//!
//! Velocities are the air's velocity in the world frame (ENU inside; the CLI speaks NED).
//! A new model implements [`WindField`]; [`parse_wind_spec`] builds one from a CLI string.

use crate::config_file::{ConfigError, load_toml};
use crate::frames::ned_to_enu;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;
use std::path::Path;

type V3 = Vector3<f64>;

/// The one interface of a wind model.
pub trait WindField: Send {
    /// Air velocity (world ENU, m/s) at time `t` (s since start) and position `p` (ENU, m).
    /// Calls come with non-decreasing `t`; stateful models (gusts) advance lazily.
    fn velocity(&mut self, t: f64, p: &V3) -> V3;
}

/// Still air.
pub struct Calm;
impl WindField for Calm {
    fn velocity(&mut self, _t: f64, _p: &V3) -> V3 {
        V3::zeros()
    }
}

/// A uniform, steady wind.
pub struct ConstantWind(pub V3);
impl WindField for ConstantWind {
    fn velocity(&mut self, _t: f64, _p: &V3) -> V3 {
        self.0
    }
}

/// Independent standard-normal samples held over `dt`-long intervals, a pure function of the
/// interval index, so the field does not depend on how often it is sampled.
struct HeldNoise {
    seed: u64,
    dt: f64,
    index: i64,
    value: [f64; 3],
}

impl HeldNoise {
    fn new(seed: u64, dt: f64) -> Self {
        HeldNoise {
            seed,
            dt,
            index: i64::MIN,
            value: [0.0; 3],
        }
    }
    fn at(&mut self, t: f64) -> [f64; 3] {
        let k = (t / self.dt).floor() as i64;
        if k != self.index {
            let mut rng = StdRng::seed_from_u64(self.seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            self.value = [0; 3].map(|_| StandardNormal.sample(&mut rng));
            self.index = k;
        }
        self.value
    }
}

/// The paper's R15 profile: piecewise-quadratic x and y components of opposite sign, peak
/// `v_max`, plus N(0, noise_std^2) noise drawn per `noise_dt` sample. Paper x, y = world x, y.
pub struct R15Wind {
    pub v_max: f64,
    pub noise_std: f64,
    noise: HeldNoise,
}

impl R15Wind {
    pub fn new(v_max: f64, noise_std: f64, seed: u64) -> Self {
        R15Wind {
            v_max,
            noise_std,
            noise: HeldNoise::new(seed, 0.01),
        }
    }

    /// The noise-free x component.
    pub fn profile_x(v_max: f64, t: f64) -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        let k = ((t / 10.0).ceil() - 1.0).max(0.0);
        let a = t - 10.0 * k;
        let sign = if (k as i64) % 2 == 0 { 1.0 } else { -1.0 };
        sign * v_max * a * (a - 10.0) / 25.0
    }
}

impl WindField for R15Wind {
    fn velocity(&mut self, t: f64, _p: &V3) -> V3 {
        let base = Self::profile_x(self.v_max, t);
        let n = self.noise.at(t);
        V3::new(base + self.noise_std * n[0], -base + self.noise_std * n[1], 0.0)
    }
}

/// The supplementary's R3 7th-degree polynomial F(t), t in s.
pub fn r3_polynomial(t: f64) -> f64 {
    const C: [f64; 8] = [
        7.68551879496219,
        -6.45591931724366,
        3.80371750780161,
        -0.898587003628853,
        0.102200130575888,
        -5.96490697906819e-3,
        1.72198869604469e-4,
        -1.94712845535921e-6,
    ];
    C.iter().rev().fold(0.0, |acc, c| acc * t + c)
}

/// Wind along world x equal to `gain * R3(t)` m/s over [0, 25] s, held at the end value after.
pub struct Poly7Wind {
    pub gain: f64,
}
impl WindField for Poly7Wind {
    fn velocity(&mut self, t: f64, _p: &V3) -> V3 {
        V3::new(self.gain * r3_polynomial(t.clamp(0.0, 25.0)), 0.0, 0.0)
    }
}

/// Two regions with opposite lateral wind (Table R6): `v_y = speed` where `y > 0`, `-speed` where `y < 0`.
pub struct RegionalWind {
    pub speed: f64,
}
impl WindField for RegionalWind {
    fn velocity(&mut self, _t: f64, p: &V3) -> V3 {
        V3::new(0.0, if p.y >= 0.0 { self.speed } else { -self.speed }, 0.0)
    }
}

/// One exact Ornstein-Uhlenbeck step of each axis: `x+ = a x + sigma sqrt(1 - a^2) n`,
/// `a = exp(-dt/tau)`, which keeps the stationary standard deviation `sigma` (per axis).
pub fn ou_step(x: &mut V3, sigma: &V3, a: f64, rng: &mut StdRng) {
    let b = (1.0 - a * a).sqrt();
    for i in 0..3 {
        let n: f64 = StandardNormal.sample(rng);
        x[i] = x[i] * a + n * (sigma[i] * b);
    }
}

/// Ornstein-Uhlenbeck gust around a mean, exactly discretised:
/// `x+ = a x + sigma sqrt(1 - a^2) n`, `a = exp(-dt/tau)`, so the stationary standard deviation is
/// `sigma` per axis whatever `dt` is.
pub struct OuGust {
    pub mean: V3,
    pub sigma: f64,
    pub tau: f64,
    dt: f64,
    next_t: f64,
    x: V3,
    rng: StdRng,
}

impl OuGust {
    pub fn new(mean: V3, sigma: f64, tau: f64, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        let x = V3::new(n(), n(), n()) * sigma;
        OuGust {
            mean,
            sigma,
            tau,
            dt: 0.01,
            next_t: 0.0,
            x,
            rng,
        }
    }
}

impl WindField for OuGust {
    fn velocity(&mut self, t: f64, _p: &V3) -> V3 {
        let a = (-self.dt / self.tau).exp();
        let sigma = V3::repeat(self.sigma);
        while t >= self.next_t + self.dt {
            ou_step(&mut self.x, &sigma, a, &mut self.rng);
            self.next_t += self.dt;
        }
        self.mean + self.x
    }
}

/// The sum of several fields.
pub struct SumWind(pub Vec<Box<dyn WindField>>);
impl WindField for SumWind {
    fn velocity(&mut self, t: f64, p: &V3) -> V3 {
        self.0.iter_mut().map(|w| w.velocity(t, p)).sum()
    }
}

/// A wind file: a list of components that add up.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindFile {
    /// Seed of every random component (an offset is added per component).
    #[serde(default)]
    pub seed: u64,
    pub component: Vec<WindComponent>,
}

/// One component of a wind file.
#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WindComponent {
    /// Steady wind, air velocity in local NED (m/s).
    Const { ned_m_s: [f64; 3] },
    /// R15 profile with peak `v_max_m_s` and noise std `noise_m_s` (default 0.05).
    R15 { v_max_m_s: f64, noise_m_s: Option<f64> },
    /// R3 polynomial along x, scaled by `gain` (default 1).
    Poly7 { gain: Option<f64> },
    /// Opposite lateral winds either side of y = 0, `speed_m_s` (m/s).
    Regional { speed_m_s: f64 },
    /// OU gust: mean air velocity NED (m/s), per-axis std `sigma_m_s`, correlation time `tau_s`.
    Ou {
        mean_ned_m_s: [f64; 3],
        sigma_m_s: f64,
        tau_s: f64,
    },
}

/// A CLI wind spec that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum WindSpecError {
    #[error("--wind `{spec}`: {msg}")]
    Spec { spec: String, msg: String },
    #[error("{0}")]
    File(#[from] ConfigError),
}

fn spec_err(spec: &str, msg: impl Into<String>) -> WindSpecError {
    WindSpecError::Spec {
        spec: spec.to_string(),
        msg: msg.into(),
    }
}

fn numbers(spec: &str, args: &str, n: usize, what: &str) -> Result<Vec<f64>, WindSpecError> {
    let v: Vec<f64> = args
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| spec_err(spec, format!("expected {what}")))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        return Err(spec_err(spec, format!("expected {what}")));
    }
    Ok(v)
}

fn ned(v: &[f64]) -> V3 {
    ned_to_enu(&V3::new(v[0], v[1], v[2]))
}

fn check_speed(spec: &str, what: &str, v: f64, max: f64) -> Result<(), WindSpecError> {
    if !(0.0..=max).contains(&v) {
        return Err(spec_err(spec, format!("{what} {v} is outside [0, {max}]")));
    }
    Ok(())
}

/// Build a wind field from a CLI spec. Terms joined by `+` add up:
/// `calm`, `const:N,E,D`, `r15:VMAX`, `poly7[:GAIN]`, `regional:SPEED`, `ou:N,E,D,SIGMA,TAU`, `file:PATH.toml`.
pub fn parse_wind_spec(spec: &str, seed: u64) -> Result<Box<dyn WindField>, WindSpecError> {
    let mut parts: Vec<Box<dyn WindField>> = Vec::new();
    for (i, term) in spec.split('+').enumerate() {
        let term = term.trim();
        let s = seed.wrapping_add(i as u64 * 1000);
        let (kind, args) = term.split_once(':').unwrap_or((term, ""));
        let field: Box<dyn WindField> = match kind {
            "calm" | "none" => Box::new(Calm),
            "const" => Box::new(ConstantWind(ned(&numbers(term, args, 3, "const:N,E,D (m/s)")?))),
            "r15" => {
                let v = numbers(term, args, 1, "r15:VMAX (m/s)")?[0];
                check_speed(term, "VMAX", v, 50.0)?;
                Box::new(R15Wind::new(v, 0.05, s))
            }
            "poly7" => {
                let g = if args.is_empty() {
                    1.0
                } else {
                    numbers(term, args, 1, "poly7[:GAIN]")?[0]
                };
                Box::new(Poly7Wind { gain: g })
            }
            "regional" => {
                let v = numbers(term, args, 1, "regional:SPEED (m/s)")?[0];
                check_speed(term, "SPEED", v, 50.0)?;
                Box::new(RegionalWind { speed: v })
            }
            "ou" => {
                let v = numbers(term, args, 5, "ou:N,E,D,SIGMA,TAU")?;
                check_speed(term, "SIGMA", v[3], 50.0)?;
                if v[4] <= 0.0 {
                    return Err(spec_err(term, "TAU must be > 0 s"));
                }
                Box::new(OuGust::new(ned(&v[..3]), v[3], v[4], s))
            }
            "file" => wind_from_file(Path::new(args), s)?,
            _ => {
                return Err(spec_err(
                    term,
                    "unknown kind (calm, const, r15, poly7, regional, ou, file)",
                ));
            }
        };
        parts.push(field);
    }
    Ok(if parts.len() == 1 {
        parts.pop().expect("one part")
    } else {
        Box::new(SumWind(parts))
    })
}

/// Load a wind file (see [`WindFile`]).
pub fn wind_from_file(path: &Path, seed: u64) -> Result<Box<dyn WindField>, WindSpecError> {
    let file: WindFile = load_toml(path)?;
    let name = path.display().to_string();
    let mut parts: Vec<Box<dyn WindField>> = Vec::new();
    for (i, c) in file.component.iter().enumerate() {
        let s = seed.wrapping_add(file.seed).wrapping_add(i as u64 * 7919);
        let field = |f: &str| format!("component[{i}].{f}");
        let bad = |f: &str, m: &str| WindSpecError::File(ConfigError::invalid(&name, &field(f), m));
        parts.push(match c {
            WindComponent::Const { ned_m_s } => Box::new(ConstantWind(ned(ned_m_s))),
            WindComponent::R15 { v_max_m_s, noise_m_s } => {
                if !(0.0..=50.0).contains(v_max_m_s) {
                    return Err(bad("v_max_m_s", "must be in [0, 50] m/s"));
                }
                Box::new(R15Wind::new(*v_max_m_s, noise_m_s.unwrap_or(0.05), s))
            }
            WindComponent::Poly7 { gain } => Box::new(Poly7Wind {
                gain: gain.unwrap_or(1.0),
            }),
            WindComponent::Regional { speed_m_s } => Box::new(RegionalWind { speed: *speed_m_s }),
            WindComponent::Ou {
                mean_ned_m_s,
                sigma_m_s,
                tau_s,
            } => {
                if *tau_s <= 0.0 {
                    return Err(bad("tau_s", "must be > 0 s"));
                }
                Box::new(OuGust::new(ned(mean_ned_m_s), *sigma_m_s, *tau_s, s))
            }
        });
    }
    Ok(Box::new(SumWind(parts)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn const_spec_is_ned() {
        let mut w = parse_wind_spec("const:0,5,0", 1).unwrap();
        // Air moving toward east: +x in ENU.
        assert_eq!(w.velocity(0.0, &V3::zeros()), V3::new(5.0, 0.0, 0.0));
    }

    #[test]
    fn r15_profile_matches_the_supplementary() {
        assert!((R15Wind::profile_x(8.0, 5.0) + 8.0).abs() < 1e-12);
        assert!((R15Wind::profile_x(8.0, 15.0) - 8.0).abs() < 1e-12);
        assert!((R15Wind::profile_x(8.0, 25.0) + 8.0).abs() < 1e-12);
        assert!(R15Wind::profile_x(8.0, 10.0).abs() < 1e-12);
        let mut w = R15Wind::new(8.0, 0.05, 3);
        let v = w.velocity(15.0, &V3::zeros());
        assert!((v.x - 8.0).abs() < 0.3 && (v.y + 8.0).abs() < 0.3);
        // Noise statistics over 25 s of 0.01 s samples.
        let n = 2500;
        let e: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 * 0.01 + 0.005;
                w.velocity(t, &V3::zeros()).x - R15Wind::profile_x(8.0, t)
            })
            .collect();
        let sd = (e.iter().map(|x| x * x).sum::<f64>() / n as f64).sqrt();
        assert!((sd - 0.05).abs() < 0.005, "noise sd {sd}");
    }

    #[test]
    fn r3_values_match_the_spec() {
        assert!((r3_polynomial(0.0) - 7.686).abs() < 1e-3);
        assert!((r3_polynomial(25.0) - 10.481).abs() < 2e-3);
        assert!((r3_polynomial(1.436) - 3.997).abs() < 2e-3);
    }

    #[test]
    fn ou_has_the_requested_variance_and_correlation() {
        let mut w = OuGust::new(V3::zeros(), 2.0, 1.5, 9);
        let xs: Vec<f64> = (0..200_000)
            .map(|k| w.velocity(k as f64 * 0.01, &V3::zeros()).x)
            .collect();
        let sd = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((sd - 2.0).abs() < 0.15, "sd {sd}");
        // Lag-150 (1.5 s) autocorrelation ~ e^-1.
        let lag = 150;
        let c: f64 = xs.windows(lag + 1).map(|p| p[0] * p[lag]).sum::<f64>() / (xs.len() - lag) as f64;
        let rho = c / (sd * sd);
        assert!((rho - (-1.0f64).exp()).abs() < 0.08, "rho {rho}");
    }

    #[test]
    fn regional_wind_flips_across_y_zero() {
        let mut w = parse_wind_spec("regional:4", 0).unwrap();
        assert_eq!(w.velocity(0.0, &V3::new(3.0, 2.0, 1.0)), V3::new(0.0, 4.0, 0.0));
        assert_eq!(w.velocity(0.0, &V3::new(3.0, -2.0, 1.0)), V3::new(0.0, -4.0, 0.0));
    }

    #[test]
    fn wind_file_components_add_up() {
        let dir = std::env::temp_dir().join(format!("wind-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("w.toml");
        std::fs::write(
            &f,
            "[[component]]\nkind = \"const\"\nned_m_s = [1, 2, 0]\n[[component]]\nkind = \"poly7\"\ngain = 0.5\n",
        )
        .unwrap();
        let mut w = parse_wind_spec(&format!("file:{}", f.display()), 0).unwrap();
        let v = w.velocity(0.0, &V3::zeros());
        // NED (1, 2, 0) is ENU (2, 1, 0); poly7 adds 0.5 R3(0) along x.
        assert!(
            (v - V3::new(2.0 + 0.5 * r3_polynomial(0.0), 1.0, 0.0)).norm() < 1e-12,
            "{v}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn same_seed_same_wind() {
        let mut a = parse_wind_spec("r15:6+ou:0,0,0,1,2", 42).unwrap();
        let mut b = parse_wind_spec("r15:6+ou:0,0,0,1,2", 42).unwrap();
        for k in 0..1000 {
            let t = k as f64 * 0.003;
            assert_eq!(a.velocity(t, &V3::zeros()), b.velocity(t, &V3::zeros()));
        }
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        for s in ["const:1,2", "r15:-3", "gale:4", "ou:0,0,0,1,0", "const:a,b,c"] {
            let e = parse_wind_spec(s, 0).err().unwrap().to_string();
            assert!(e.starts_with("--wind"), "{e}");
        }
    }
}
