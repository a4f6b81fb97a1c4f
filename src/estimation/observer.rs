//! Wind observers: WSO (first order) and IWSO (n-th order with sliding-window integrals), pure.
//!
//! Discrete form (docs/maths.md §3.5), per axis, with Δt the control period:
//! `I1 = m v − ξ`, `I_{j+1} += Δt (I_j − I_j[k − N_w])` (N_w = round(t_w/Δt); no window: no
//! subtraction), `F̂ = Σ_j c_j I_j`, `ξ += Δt (u_n + F̂)`, with the known force
//! `u_n = −T R e3 + m g e3 − R A Rᵀ v` (NED: thrust along −z body, gravity +z).
//! With all roots at −λ the gains are `c_j = C(n, j) λ^j` (n = 3, λ = 0.5: 1.5, 0.75, 0.125).
//! The applied thrust T is taken as commanded (through the thrust map): the observer then also
//! absorbs any error of that map. The wind estimate is `v̂_w = R A⁻¹ Rᵀ F̂`.
//!
//! Coordinates of the integrals (`coordinates`): with `"force"` the chain runs on I1 itself, so
//! the error obeys `e⁽ⁿ⁾ + … + L0 e = F_w⁽ⁿ⁾`, and F_w = R A Rᵀ v_w varies with the attitude even
//! in a smooth wind. With `"wind"` (default) each momentum increment ΔI1 = ∫R A Rᵀ ṽ_w dt is
//! mapped back through the attitude it was measured at, J1 += (R A Rᵀ)⁻¹ ΔI1, the chain runs on
//! J1 and the estimate is v̂_w = Σ c_j J_j, F̂ = R A Rᵀ v̂_w: the error then obeys the same
//! polynomial driven by v_w⁽ⁿ⁾, whatever the tilt. Level (R constant) both are identical.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::collections::VecDeque;

type V3 = Vector3<f64>;

/// Which observer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ObserverKind {
    None,
    Wso,
    Iwso,
}

/// What the observer's integrals are kept in (see the module comment).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Coordinates {
    /// Integrate the force error: the reconstruction of docs/maths.md §3.3 as written.
    Force,
    /// Integrate the wind-speed error, mapped through the measured attitude.
    #[default]
    Wind,
}

// By hand, so that a bad value names its field: `[observer]` is flattened into its table, and
// serde then reports errors against `observer` only.
impl<'de> Deserialize<'de> for Coordinates {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        match String::deserialize(d)?.as_str() {
            "wind" => Ok(Coordinates::Wind),
            "force" => Ok(Coordinates::Force),
            other => Err(serde::de::Error::custom(format!(
                "observer.coordinates `{other}`: expected \"wind\" or \"force\""
            ))),
        }
    }
}

/// The `[observer]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverConfig {
    pub kind: ObserverKind,
    /// Order n (WSO is 1; IWSO 2..=7, the paper's is 3).
    #[serde(default = "default_order")]
    pub order: usize,
    /// All error roots at −root_per_s (1/s); ignored when `gains` is given.
    #[serde(default = "default_root")]
    pub root_per_s: f64,
    /// Explicit gains c_1..c_n of I_1..I_n (the paper's L_{n−1}..L_0).
    pub gains: Option<Vec<f64>>,
    /// Sliding window t_w (s); absent = unbounded integrals; 0 degenerates IWSO to WSO.
    pub window_s: Option<f64>,
    /// The companion's rotor-drag model A = diag(a_xy, a_xy, a_z) (N s/m); in a config file it
    /// comes from `[vehicle]`.
    #[serde(skip)]
    pub drag_xy_n_s_per_m: f64,
    #[serde(skip)]
    pub drag_z_n_s_per_m: f64,
    /// The quadratic (parasitic) drag C = diag(c_xy, c_xy, c_z) (N s²/m²) of the drag
    /// −R (A + C ‖v_b‖) v_b, v_b the body airspeed; from `[vehicle]`, 0 = linear. Only the wind
    /// product uses it: the force estimate and the feed-forward take the whole unknown force.
    #[serde(skip)]
    pub drag_quadratic_xy_n_s2_per_m2: f64,
    #[serde(skip)]
    pub drag_quadratic_z_n_s2_per_m2: f64,
    /// What the integrals are kept in: "wind" (default) or "force".
    #[serde(default)]
    pub coordinates: Coordinates,
}

fn default_order() -> usize {
    3
}
fn default_root() -> f64 {
    0.5
}

impl ObserverConfig {
    /// The paper's IWSO: order 3, roots −0.5, t_w = 3 s, A for the 1.5 kg default vehicle.
    pub fn paper_iwso() -> Self {
        ObserverConfig {
            kind: ObserverKind::Iwso,
            order: 3,
            root_per_s: 0.5,
            gains: None,
            window_s: Some(3.0),
            drag_xy_n_s_per_m: 0.615,
            drag_z_n_s_per_m: 1.23,
            drag_quadratic_xy_n_s2_per_m2: 0.0,
            drag_quadratic_z_n_s2_per_m2: 0.0,
            coordinates: Coordinates::Wind,
        }
    }

    /// The paper's WSO: L = 0.5.
    pub fn paper_wso() -> Self {
        ObserverConfig {
            kind: ObserverKind::Wso,
            order: 1,
            root_per_s: 0.5,
            window_s: None,
            ..Self::paper_iwso()
        }
    }

    /// The rotor-drag model A (body frame, N s/m).
    pub fn drag_matrix(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&V3::new(
            self.drag_xy_n_s_per_m,
            self.drag_xy_n_s_per_m,
            self.drag_z_n_s_per_m,
        ))
    }

    /// The quadratic drag C (body frame, N s²/m²).
    pub fn quadratic_drag(&self) -> V3 {
        V3::new(
            self.drag_quadratic_xy_n_s2_per_m2,
            self.drag_quadratic_xy_n_s2_per_m2,
            self.drag_quadratic_z_n_s2_per_m2,
        )
    }

    /// The gains c_1..c_n.
    pub fn gain_vector(&self) -> Vec<f64> {
        if let Some(g) = &self.gains {
            return g.clone();
        }
        let n = if self.kind == ObserverKind::Wso {
            1
        } else {
            self.order.max(1)
        };
        (1..=n)
            .map(|j| binomial(n, j) * self.root_per_s.powi(j as i32))
            .collect()
    }

    /// Check ranges; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        // The order first: the gain vector has `order` entries (a fuzzed file asked for 2^35).
        if self.gains.is_none() && !(1..=7).contains(&self.order) {
            return Err(format!("observer.order {}: must be 1..=7", self.order));
        }
        let g = self.gain_vector();
        if !(1..=7).contains(&g.len()) {
            return Err(format!("observer.order {}: must be 1..=7", g.len()));
        }
        if g.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err("observer.gains: must be finite and >= 0".into());
        }
        if !(self.root_per_s.is_finite() && self.root_per_s > 0.0 && self.root_per_s <= 50.0) {
            return Err(format!("observer.root_per_s {}: must be in (0, 50]", self.root_per_s));
        }
        if self
            .window_s
            .is_some_and(|w| !(w.is_finite() && (0.0..=600.0).contains(&w)))
        {
            return Err("observer.window_s: must be in [0, 600] s".into());
        }
        if !(self.drag_xy_n_s_per_m > 0.0 && self.drag_z_n_s_per_m > 0.0) {
            return Err("vehicle.drag_xy_n_s_per_m / drag_z_n_s_per_m: must be > 0".into());
        }
        if !self.quadratic_drag().iter().all(|c| c.is_finite() && *c >= 0.0) {
            return Err("vehicle.drag_quadratic_xy_n_s2_per_m2 / drag_quadratic_z_n_s2_per_m2: must be >= 0".into());
        }
        Ok(())
    }
}

fn binomial(n: usize, k: usize) -> f64 {
    (1..=k).fold(1.0, |acc, i| acc * (n + 1 - i) as f64 / i as f64)
}

/// The modelled self-induced rotor drag −R A Rᵀ v (NED, N) at velocity `v` and attitude `q`.
pub fn self_drag(a: &Matrix3<f64>, q: &UnitQuaternion<f64>, v: &V3) -> V3 {
    -(q * (a * (q.inverse() * v)))
}

/// The observer's state.
#[derive(Debug, Clone)]
pub struct WindObserver {
    gains: Vec<f64>,
    window: Option<usize>,
    mass: f64,
    drag: Matrix3<f64>,
    quadratic: V3,
    coordinates: Coordinates,
    /// The integrals J_1..J_n (force or wind units, see `Coordinates`).
    ints: Vec<V3>,
    /// I1 = m v − ξ at the previous sample (wind coordinates map its increments).
    i1_prev: V3,
    /// Past increments Δt·I_j of each integrated level, for the sliding window.
    hist: Vec<VecDeque<V3>>,
    xi: Option<V3>,
    f_hat: V3,
    /// Prior force estimate the integrals correct (zero unless set): F̂ = prior + Σ c_j I_j;
    /// in wind coordinates it is mapped to a wind prior at the first sample's attitude.
    prior: V3,
    prior_wind: Option<V3>,
}

impl WindObserver {
    /// Start from a prior estimate (e.g. a hover estimate) instead of zero, which keeps a
    /// high-order observer's start-up transient small.
    pub fn with_prior(mut self, f0: V3) -> Self {
        self.prior = f0;
        self.f_hat = f0;
        self
    }

    /// `nominal_dt` (s) sets the window length in samples.
    pub fn new(cfg: &ObserverConfig, mass_kg: f64, nominal_dt: f64) -> Self {
        let gains = cfg.gain_vector();
        let n = gains.len();
        WindObserver {
            window: cfg.window_s.map(|w| (w / nominal_dt).round() as usize),
            gains,
            mass: mass_kg,
            drag: cfg.drag_matrix(),
            quadratic: cfg.quadratic_drag(),
            coordinates: cfg.coordinates,
            ints: vec![V3::zeros(); n],
            i1_prev: V3::zeros(),
            hist: vec![VecDeque::new(); n.saturating_sub(1)],
            xi: None,
            f_hat: V3::zeros(),
            prior: V3::zeros(),
            prior_wind: None,
        }
    }

    /// The latest disturbance-force estimate (NED, N).
    pub fn force(&self) -> V3 {
        self.f_hat
    }

    /// Wind estimate (NED, m/s) at attitude `q` and velocity `v`: with a linear drag
    /// v̂_w = R A⁻¹ Rᵀ F̂. F̂ is the whole drag less the modelled linear self-drag, so with a
    /// quadratic part the body airspeed a solves (A + C ‖a‖) a = A Rᵀv − Rᵀ F̂; then
    /// v̂_w = v − R a. Fixed-point iteration: C ‖a‖ is small beside A (0.005 · 5 against 0.6
    /// N s/m on the default vehicle), so it contracts fast.
    pub fn wind(&self, q: &UnitQuaternion<f64>, v: &V3) -> V3 {
        let linear = self.world_drag(q).try_inverse().unwrap_or_else(Matrix3::zeros) * self.f_hat;
        if self.quadratic == V3::zeros() {
            return linear;
        }
        let a_diag = self.drag.diagonal();
        let r = a_diag.component_mul(&(q.inverse() * (v - linear)));
        let mut a = r.component_div(&a_diag);
        for _ in 0..8 {
            let k = a.norm();
            a = r.component_div(&(a_diag + self.quadratic * k));
        }
        if a.iter().all(|x| x.is_finite()) {
            v - q * a
        } else {
            linear
        }
    }

    /// R A Rᵀ: the world-frame drag of a unit airspeed at attitude `q` (N s/m).
    fn world_drag(&self, q: &UnitQuaternion<f64>) -> Matrix3<f64> {
        let r = q.to_rotation_matrix();
        r.matrix() * self.drag * r.matrix().transpose()
    }

    /// The known part of the force: thrust, gravity and the modelled self-induced drag.
    pub fn known_force(&self, v: &V3, q: &UnitQuaternion<f64>, thrust_n: f64) -> V3 {
        -thrust_n * (q * V3::z()) + V3::new(0.0, 0.0, self.mass * crate::frames::GRAVITY) + self_drag(&self.drag, q, v)
    }

    /// Step 1 of a sample: the estimate F̂ (NED, N) from the velocity and attitude now. `dt` is
    /// the time since the previous sample (it weights the window integrals).
    pub fn estimate(&mut self, v: &V3, q: &UnitQuaternion<f64>, dt: f64) -> V3 {
        let mv = self.mass * v;
        let xi = *self.xi.get_or_insert(mv);
        let i1 = mv - xi;
        let m = self.world_drag(q);
        match self.coordinates {
            Coordinates::Force => self.ints[0] = i1,
            Coordinates::Wind => {
                let m_inv = m.try_inverse().unwrap_or_else(Matrix3::zeros);
                self.ints[0] += m_inv * (i1 - self.i1_prev);
            }
        }
        self.i1_prev = i1;
        for j in 1..self.ints.len() {
            let inc = self.ints[j - 1] * dt;
            self.ints[j] += inc;
            if let Some(nw) = self.window {
                let h = &mut self.hist[j - 1];
                h.push_back(inc);
                if h.len() > nw {
                    self.ints[j] -= h.pop_front().unwrap_or_else(V3::zeros);
                }
            }
        }
        let sum = self.gains.iter().zip(&self.ints).map(|(c, i)| i * *c).sum::<V3>();
        self.f_hat = match self.coordinates {
            Coordinates::Force => self.prior + sum,
            Coordinates::Wind => {
                let prior = *self
                    .prior_wind
                    .get_or_insert_with(|| m.try_inverse().unwrap_or_else(Matrix3::zeros) * self.prior);
                m * (prior + sum)
            }
        };
        self.f_hat
    }

    /// Step 2, once the command is decided: predict the momentum over the next `dt` with the
    /// known force `u_n` that command applies.
    pub fn predict(&mut self, u_n: &V3, dt: f64) {
        if let Some(xi) = self.xi.as_mut() {
            *xi += (u_n + self.f_hat) * dt;
        }
    }

    /// Step 2 with the known force built from the commanded thrust (N) at attitude `q`.
    pub fn predict_with_thrust(&mut self, v: &V3, q: &UnitQuaternion<f64>, thrust_n: f64, dt: f64) {
        let u_n = self.known_force(v, q, thrust_n);
        self.predict(&u_n, dt);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_gains_are_the_repeated_root() {
        let g = ObserverConfig::paper_iwso().gain_vector();
        assert_eq!(g, vec![1.5, 0.75, 0.125]);
        assert_eq!(ObserverConfig::paper_wso().gain_vector(), vec![0.5]);
    }

    /// Worst east-force error over the last 10 s of 30 s in a steady 5 m/s east wind while the
    /// vehicle rocks ±20° in roll at 0.5 Hz (m v' = u + R A Rᵀ v_w, u = −F̂ − 2 m v known).
    fn rocking_error(coordinates: Coordinates) -> f64 {
        let cfg = ObserverConfig {
            coordinates,
            ..ObserverConfig::paper_iwso()
        };
        let (m, dt) = (1.5, 0.01);
        let mut obs = WindObserver::new(&cfg, m, dt);
        let wind = V3::new(0.0, 5.0, 0.0);
        let mut v = V3::zeros();
        let mut worst = 0.0f64;
        for k in 0..3000 {
            let t = k as f64 * dt;
            let q =
                UnitQuaternion::from_euler_angles((20f64.to_radians()) * (std::f64::consts::PI * t).sin(), 0.0, 0.0);
            let r = q.to_rotation_matrix();
            let f = r.matrix() * cfg.drag_matrix() * r.matrix().transpose() * wind;
            let f_hat = obs.estimate(&v, &q, dt);
            if t >= 20.0 {
                worst = worst.max((f - f_hat).y.abs());
            }
            let u = -f_hat - 2.0 * m * v;
            obs.predict(&u, dt);
            v += dt * (u + f) / m;
        }
        worst
    }

    #[test]
    fn wind_coordinates_follow_a_steady_wind_through_a_changing_attitude() {
        // The force swings with the roll (the axial drag is 2x the lateral), the wind does not.
        let (wind, force) = (rocking_error(Coordinates::Wind), rocking_error(Coordinates::Force));
        assert!(
            wind < 0.02 && force > 0.15,
            "wind coordinates {wind} N, force coordinates {force} N"
        );
    }

    #[test]
    fn a_quadratic_drag_is_inverted_to_the_wind_that_caused_it() {
        // The default vehicle's parasitic drag, tilted into 6 m/s of wind while drifting.
        let cfg = ObserverConfig {
            drag_quadratic_xy_n_s2_per_m2: 0.005,
            drag_quadratic_z_n_s2_per_m2: 0.01,
            ..ObserverConfig::paper_iwso()
        };
        let (q, v, w) = (
            UnitQuaternion::from_euler_angles(0.05, -0.2, 0.7),
            V3::new(0.4, -0.3, 0.1),
            V3::new(1.0, 6.0, 0.0),
        );
        let a = q.inverse() * (v - w);
        let drag = -(q * (cfg.drag_matrix() * a + cfg.quadratic_drag().component_mul(&a) * a.norm()));
        let f = drag - self_drag(&cfg.drag_matrix(), &q, &v);
        let quadratic = WindObserver::new(&cfg, 1.5, 0.01).with_prior(f);
        assert!((quadratic.wind(&q, &v) - w).norm() < 1e-6, "{}", quadratic.wind(&q, &v));
        // The linear model reads the same force as a stronger wind: 0.3 m/s too much here.
        let linear = ObserverConfig {
            drag_quadratic_xy_n_s2_per_m2: 0.0,
            drag_quadratic_z_n_s2_per_m2: 0.0,
            ..cfg
        };
        let over = WindObserver::new(&linear, 1.5, 0.01).with_prior(f).wind(&q, &v).norm() - w.norm();
        assert!(over > 0.2, "{over}");
    }
}
