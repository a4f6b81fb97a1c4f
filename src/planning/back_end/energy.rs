//! Propulsion energy of a sampled trajectory (docs/maths.md §7).
//!
//! Momentum (actuator-disk) theory: a rotor of disk area `A = πr²` producing thrust `T` in hover
//! accelerates air through the disk with induced velocity `v_i = √(T/(2ρA))`, so the ideal power is
//! `T·v_i = T^{3/2}/√(2ρA)`. Real rotors need more; the figure of merit `FoM = P_ideal/P_real`
//! accounts for profile drag and losses. Per sample the required thrust vector is
//! `f = m(a − g_vec) − F_w` (NED, `g_vec = (0,0,g)`, `F_w = m·F̂_w/m(v)`), split equally over the
//! rotors (attitude assumed to track the thrust direction). Forward-flight inflow, which lowers
//! the induced power, is ignored: the estimate is conservative and hover-dominated.

use super::bspline::Sample;
use super::{PlanError, Wind, finite3, invalid};
use nalgebra::Vector3;

/// Vehicle and air parameters (defaults: ~1.5 kg quadrotor with 0.12 m rotors at sea level).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct EnergyConfig {
    pub mass_kg: f64,
    pub gravity: f64,
    /// Air density ρ, kg/m³.
    pub air_density: f64,
    /// Figure of merit, ideal/actual hover power (0 < FoM ≤ 1).
    pub figure_of_merit: f64,
    pub rotor_radius_m: f64,
    pub rotors: u32,
}

impl Default for EnergyConfig {
    fn default() -> Self {
        EnergyConfig {
            mass_kg: 1.5,
            gravity: 9.81,
            air_density: 1.225,
            figure_of_merit: 0.6,
            rotor_radius_m: 0.12,
            rotors: 4,
        }
    }
}

/// Energy figures of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyReport {
    /// ∫P dt over the samples (trapezoidal), J.
    pub energy_j: f64,
    pub duration_s: f64,
    pub mean_power_w: f64,
    pub max_power_w: f64,
    /// Power to hover in still air, W (reference).
    pub hover_power_w: f64,
}

impl EnergyConfig {
    /// Electrical-equivalent propulsion power for a total thrust magnitude `thrust_n`, W.
    pub fn power(&self, thrust_n: f64) -> f64 {
        let disk = std::f64::consts::PI * self.rotor_radius_m * self.rotor_radius_m;
        let per_rotor = thrust_n.max(0.0) / f64::from(self.rotors);
        f64::from(self.rotors) * per_rotor.powf(1.5) / (self.figure_of_merit * (2.0 * self.air_density * disk).sqrt())
    }

    fn validate(&self) -> Result<(), PlanError> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        let fom_ok = self.figure_of_merit > 0.0 && self.figure_of_merit <= 1.0;
        let all_ok = ok(self.mass_kg) && ok(self.gravity) && ok(self.air_density) && ok(self.rotor_radius_m);
        if !(all_ok && fom_ok) || self.rotors == 0 {
            return invalid("energy config: mass, g, ρ, rotor radius > 0, 0 < FoM ≤ 1, rotors ≥ 1");
        }
        Ok(())
    }
}

/// Thrust vector the rotors must produce for one sample, N.
pub fn required_thrust(s: &Sample, wind: &Wind, cfg: &EnergyConfig) -> Vector3<f64> {
    let g = Vector3::new(0.0, 0.0, cfg.gravity);
    (s.a - g - wind.accel_at(&s.v)) * cfg.mass_kg
}

/// Propulsion energy of `samples` (time-ordered) flown in `wind`.
pub fn propulsion_energy(samples: &[Sample], wind: &Wind, cfg: &EnergyConfig) -> Result<EnergyReport, PlanError> {
    cfg.validate()?;
    if samples.len() < 2 {
        return invalid(format!("energy needs at least 2 samples, got {}", samples.len()));
    }
    if !wind.is_finite()
        || !samples
            .iter()
            .all(|s| s.t.is_finite() && finite3(&s.v) && finite3(&s.a))
    {
        return invalid("non-finite sample or wind");
    }
    let powers: Vec<f64> = samples
        .iter()
        .map(|s| cfg.power(required_thrust(s, wind, cfg).norm()))
        .collect();
    let mut energy = 0.0;
    for (w, p) in samples.windows(2).zip(powers.windows(2)) {
        let h = w[1].t - w[0].t;
        if h < 0.0 {
            return invalid("samples are not time-ordered");
        }
        energy += 0.5 * h * (p[0] + p[1]);
    }
    let duration = samples[samples.len() - 1].t - samples[0].t;
    Ok(EnergyReport {
        energy_j: energy,
        duration_s: duration,
        mean_power_w: if duration > 0.0 { energy / duration } else { 0.0 },
        max_power_w: powers.iter().copied().fold(0.0, f64::max),
        hover_power_w: cfg.power(cfg.mass_kg * cfg.gravity),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hover(t: f64) -> Sample {
        Sample {
            t,
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            a: Vector3::zeros(),
            yaw: 0.0,
        }
    }

    #[test]
    fn hover_power_matches_momentum_theory() {
        let cfg = EnergyConfig::default();
        // T_i = 1.5·9.81/4 = 3.679 N; P = 4·T_i^1.5 / (0.6·√(2·1.225·π·0.12²)) ≈ 141.3 W.
        let p = cfg.power(1.5 * 9.81);
        assert!((p - 141.3).abs() < 0.2, "{p}");
        let r = propulsion_energy(&[hover(0.0), hover(1.0), hover(2.0)], &Wind::default(), &cfg).unwrap();
        assert!((r.energy_j - 2.0 * p).abs() < 1e-9);
        // A steady wind must be fought: more thrust, more power.
        let w = Wind::from_velocity(Vector3::new(5.0, 0.0, 0.0), 0.41);
        let rw = propulsion_energy(&[hover(0.0), hover(1.0)], &w, &cfg).unwrap();
        assert!(rw.energy_j > p);
    }

    #[test]
    fn bad_inputs() {
        let cfg = EnergyConfig::default();
        assert!(propulsion_energy(&[], &Wind::default(), &cfg).is_err());
        assert!(propulsion_energy(&[hover(1.0), hover(0.0)], &Wind::default(), &cfg).is_err());
        assert!(propulsion_energy(&[hover(0.0), hover(f64::NAN)], &Wind::default(), &cfg).is_err());
        let bad = EnergyConfig {
            figure_of_merit: 0.0,
            ..cfg
        };
        assert!(propulsion_energy(&[hover(0.0), hover(1.0)], &Wind::default(), &bad).is_err());
    }
}
