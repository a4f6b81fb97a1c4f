//! The flight battery: a 4S lithium-polymer pack drained by the rotors' shaft power, so that a
//! ground station sees the voltage sag, the current and the charge used that a real vehicle
//! reports (SYS_STATUS, BATTERY_STATUS).
//!
//! Shaft power per rotor is its drag torque times its speed, `k_q ω³`; the electrical power is
//! that over the motor and ESC efficiency, plus the avionics. The terminal voltage is the
//! open-circuit voltage of the remaining charge less the pack's internal resistance drop.

/// Cells in series.
pub const CELLS: usize = 4;
/// Rated capacity (mAh).
pub const CAPACITY_MAH: f64 = 5000.0;
/// Motor and ESC efficiency, shaft power over electrical power.
const EFFICIENCY: f64 = 0.75;
/// Flight controller, receiver, telemetry radio and companion (W).
const AVIONICS_W: f64 = 6.0;
/// Internal resistance of the pack (ohm).
const RESISTANCE_OHM: f64 = 0.06;

/// The open-circuit voltage of one cell at a state of charge in 0..1: a lithium-polymer curve
/// (3.3 V empty, a plateau near 3.8 V, 4.2 V full).
fn cell_ocv(soc: f64) -> f64 {
    const CURVE: [(f64, f64); 7] = [
        (0.0, 3.3),
        (0.05, 3.55),
        (0.2, 3.7),
        (0.5, 3.82),
        (0.8, 3.98),
        (0.95, 4.12),
        (1.0, 4.2),
    ];
    let soc = soc.clamp(0.0, 1.0);
    let i = CURVE
        .iter()
        .position(|(s, _)| *s >= soc)
        .unwrap_or(CURVE.len() - 1)
        .max(1);
    let ((s0, v0), (s1, v1)) = (CURVE[i - 1], CURVE[i]);
    v0 + (v1 - v0) * (soc - s0) / (s1 - s0)
}

#[derive(Debug, Clone)]
pub struct Battery {
    /// Charge used since boot (mAh).
    pub consumed_mah: f64,
    /// Energy used since boot (J).
    pub consumed_j: f64,
    /// Current now (A).
    pub current_a: f64,
    /// Terminal voltage now (V).
    pub voltage_v: f64,
}

impl Default for Battery {
    fn default() -> Self {
        Battery {
            consumed_mah: 0.0,
            consumed_j: 0.0,
            current_a: 0.0,
            voltage_v: CELLS as f64 * cell_ocv(1.0),
        }
    }
}

impl Battery {
    /// State of charge, 0..1.
    pub fn remaining(&self) -> f64 {
        (1.0 - self.consumed_mah / CAPACITY_MAH).clamp(0.0, 1.0)
    }

    /// Drain for `dt` seconds at these rotor speeds (rad/s), drag-torque coefficient `k_q`
    /// (N m per (rad/s)²).
    pub fn drain(&mut self, dt: f64, rotor_speeds: &[f64; 4], k_q: f64) {
        let shaft_w: f64 = rotor_speeds.iter().map(|w| k_q * w.abs().powi(3)).sum();
        let power_w = shaft_w / EFFICIENCY + AVIONICS_W;
        let ocv = CELLS as f64 * cell_ocv(self.remaining());
        // P = V I with V = ocv - R I: the smaller root of R I² - ocv I + P = 0.
        let disc = (ocv * ocv - 4.0 * RESISTANCE_OHM * power_w).max(0.0);
        self.current_a = (ocv - disc.sqrt()) / (2.0 * RESISTANCE_OHM);
        self.voltage_v = ocv - RESISTANCE_OHM * self.current_a;
        self.consumed_mah += self.current_a * dt / 3.6;
        self.consumed_j += power_w * dt;
    }

    /// Seconds left at the present current.
    pub fn time_remaining_s(&self) -> f64 {
        if self.current_a <= 0.0 {
            return 0.0;
        }
        self.remaining() * CAPACITY_MAH * 3.6 / self.current_a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_draws_a_plausible_current_and_the_voltage_sags() {
        let mut b = Battery::default();
        assert!((b.voltage_v - 16.8).abs() < 1e-9);
        // Hover of the default 1.5 kg vehicle: 656 rad/s on each rotor, k_q = 1.37e-7.
        for _ in 0..1000 {
            b.drain(0.001, &[656.0; 4], 1.37e-7);
        }
        println!("hover: {:.1} A at {:.2} V", b.current_a, b.voltage_v);
        assert!((10.0..16.0).contains(&b.current_a), "{} A", b.current_a);
        assert!(b.voltage_v < 16.8 - 0.5, "sag under load: {} V", b.voltage_v);
        // A minute of hover uses current × 60 s.
        let used = b.consumed_mah;
        for _ in 0..60_000 {
            b.drain(0.001, &[656.0; 4], 1.37e-7);
        }
        let per_min = b.consumed_mah - used;
        assert!((per_min - b.current_a * 1000.0 / 60.0).abs() < 5.0, "{per_min} mAh/min");
        let t = b.time_remaining_s() / 60.0;
        assert!((15.0..30.0).contains(&t), "{t} min left");
        // Idle: avionics only.
        b.drain(0.001, &[0.0; 4], 1.37e-7);
        assert!(b.current_a < 0.5);
        assert!(cell_ocv(0.0) < cell_ocv(0.5) && cell_ocv(0.5) < cell_ocv(1.0));
    }
}
