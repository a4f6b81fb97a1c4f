//! Physical parameters of a simulated quadrotor, loaded from `config/vehicles/*.toml`.

use crate::config_file::{ConfigError, check_range, load_with, parse_toml};
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use std::path::Path;

/// One vehicle file. Units are in the field names; frames are body FLU.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Human-readable name.
    pub name: String,
    pub mass_kg: f64,
    /// Principal moments of inertia (Ixx, Iyy, Izz).
    #[serde(deserialize_with = "wind_common::config_file::exact")]
    pub inertia_kg_m2: [f64; 3],
    /// Products of inertia (Ixy, Ixz, Iyz).
    #[serde(default)]
    #[serde(deserialize_with = "wind_common::config_file::exact")]
    pub inertia_products_kg_m2: [f64; 3],
    /// Rotor hub positions in the body frame.
    pub rotor_positions_m: [[f64; 3]; 4],
    /// Sign of each rotor's reaction torque about body +z.
    pub rotor_directions: [i8; 4],
    pub thrust_coeff_n_s2: f64,
    pub yaw_moment_coeff_nm_s2: f64,
    pub rotor_drag_xy_kg_per_rad: f64,
    pub rotor_drag_z_kg_per_rad: f64,
    pub translational_lift_n_s2_per_m2: f64,
    #[serde(default)]
    pub flap_moment_coeff: f64,
    #[serde(deserialize_with = "wind_common::config_file::exact")]
    pub parasitic_drag_n_s2_per_m2: [f64; 3],
    pub rotor_speed_min_rad_s: f64,
    pub rotor_speed_max_rad_s: f64,
    pub motor_time_constant_s: f64,
    pub collision_radius_m: f64,
    /// Coulomb friction coefficient between the legs and the ground (dimensionless): the
    /// ground holds the vehicle while the horizontal force is below this times the weight the
    /// rotors do not carry. Spinning up in wind, the rotors' drag grows as the normal force
    /// falls, so near hover thrust a vehicle on the ground skids.
    #[serde(default = "default_ground_friction")]
    pub ground_friction_coeff: f64,
}

/// Rubber-tipped legs on short grass or concrete.
fn default_ground_friction() -> f64 {
    0.5
}

const DEFAULT_TOML: &str = include_str!("../../../config/vehicles/default.toml");
const HUMMINGBIRD_TOML: &str = include_str!("../../../config/vehicles/hummingbird.toml");

impl VehicleParams {
    /// The 1.5 kg default vehicle (compiled in, so the binary runs from any folder).
    pub fn default_1_5kg() -> Self {
        Self::from_toml("config/vehicles/default.toml", DEFAULT_TOML).expect("bundled vehicle file is valid")
    }

    /// RotorPy's Hummingbird, for cross-checks.
    pub fn hummingbird() -> Self {
        Self::from_toml("config/vehicles/hummingbird.toml", HUMMINGBIRD_TOML).expect("bundled vehicle file is valid")
    }

    /// A bundled vehicle by name (`default`, `hummingbird`) or a path to a TOML file.
    pub fn load(name_or_path: &str) -> Result<Self, ConfigError> {
        match name_or_path {
            "default" => Ok(Self::default_1_5kg()),
            "hummingbird" => Ok(Self::hummingbird()),
            p => load_with(Path::new(p), Self::from_toml),
        }
    }

    /// Parse and validate a vehicle file's text.
    pub fn from_toml(file: &str, text: &str) -> Result<Self, ConfigError> {
        let p: VehicleParams = parse_toml(file, text)?;
        p.validate(file)?;
        Ok(p)
    }

    fn validate(&self, file: &str) -> Result<(), ConfigError> {
        check_range(file, "mass_kg", &[self.mass_kg], 1e-3, 1e3)?;
        check_range(file, "inertia_kg_m2", &self.inertia_kg_m2, 1e-7, 1e3)?;
        check_range(file, "inertia_products_kg_m2", &self.inertia_products_kg_m2, -1e3, 1e3)?;
        for r in &self.rotor_positions_m {
            check_range(file, "rotor_positions_m", r, -10.0, 10.0)?;
        }
        if self.rotor_directions.iter().any(|d| d.abs() != 1) {
            return Err(ConfigError::invalid(
                file,
                "rotor_directions",
                "each entry must be 1 or -1",
            ));
        }
        check_range(file, "thrust_coeff_n_s2", &[self.thrust_coeff_n_s2], 1e-12, 1.0)?;
        check_range(file, "yaw_moment_coeff_nm_s2", &[self.yaw_moment_coeff_nm_s2], 0.0, 1.0)?;
        check_range(
            file,
            "rotor_drag_xy_kg_per_rad",
            &[self.rotor_drag_xy_kg_per_rad],
            0.0,
            1.0,
        )?;
        check_range(
            file,
            "rotor_drag_z_kg_per_rad",
            &[self.rotor_drag_z_kg_per_rad],
            0.0,
            1.0,
        )?;
        check_range(
            file,
            "translational_lift_n_s2_per_m2",
            &[self.translational_lift_n_s2_per_m2],
            0.0,
            10.0,
        )?;
        check_range(file, "flap_moment_coeff", &[self.flap_moment_coeff], 0.0, 10.0)?;
        check_range(
            file,
            "parasitic_drag_n_s2_per_m2",
            &self.parasitic_drag_n_s2_per_m2,
            0.0,
            100.0,
        )?;
        check_range(file, "rotor_speed_min_rad_s", &[self.rotor_speed_min_rad_s], 0.0, 1e5)?;
        check_range(file, "rotor_speed_max_rad_s", &[self.rotor_speed_max_rad_s], 1.0, 1e5)?;
        if self.rotor_speed_max_rad_s <= self.rotor_speed_min_rad_s {
            return Err(ConfigError::invalid(
                file,
                "rotor_speed_max_rad_s",
                "must exceed rotor_speed_min_rad_s",
            ));
        }
        check_range(file, "motor_time_constant_s", &[self.motor_time_constant_s], 1e-4, 1.0)?;
        check_range(file, "collision_radius_m", &[self.collision_radius_m], 0.0, 10.0)?;
        check_range(file, "ground_friction_coeff", &[self.ground_friction_coeff], 0.0, 10.0)?;
        let weight = self.mass_kg * 9.81;
        if self.max_total_thrust_n() <= weight {
            return Err(ConfigError::invalid(
                file,
                "rotor_speed_max_rad_s",
                format!(
                    "full thrust {:.2} N cannot lift the weight {weight:.2} N",
                    self.max_total_thrust_n()
                ),
            ));
        }
        Ok(())
    }

    /// Inertia tensor (body frame).
    pub fn inertia(&self) -> Matrix3<f64> {
        let [ixx, iyy, izz] = self.inertia_kg_m2;
        let [ixy, ixz, iyz] = self.inertia_products_kg_m2;
        Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
    }

    /// Hub positions as vectors.
    pub fn rotor_positions(&self) -> [Vector3<f64>; 4] {
        self.rotor_positions_m.map(|r| Vector3::new(r[0], r[1], r[2]))
    }

    /// Thrust of all rotors at full speed, in still air (N).
    pub fn max_total_thrust_n(&self) -> f64 {
        4.0 * self.thrust_coeff_n_s2 * self.rotor_speed_max_rad_s.powi(2)
    }

    /// Rotor speed that holds a hover in still air (rad/s).
    pub fn hover_rotor_speed(&self, g: f64) -> f64 {
        (self.mass_kg * g / (4.0 * self.thrust_coeff_n_s2)).sqrt()
    }

    /// The rotor-drag matrix at hover, A0 = 4 omega_hover diag(kw, kw, kz) (N s/m).
    pub fn hover_drag_matrix(&self, g: f64) -> Matrix3<f64> {
        let s = 4.0 * self.hover_rotor_speed(g);
        Matrix3::from_diagonal(&Vector3::new(
            s * self.rotor_drag_xy_kg_per_rad,
            s * self.rotor_drag_xy_kg_per_rad,
            s * self.rotor_drag_z_kg_per_rad,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_vehicles_load() {
        let d = VehicleParams::default_1_5kg();
        assert!((d.hover_rotor_speed(9.81) - 656.0).abs() < 1.0);
        // The calibration of docs/maths.md §2.3: A_xx ~ 0.615 N s/m at hover.
        assert!((d.hover_drag_matrix(9.81)[(0, 0)] - 0.615).abs() < 0.005);
        let h = VehicleParams::hummingbird();
        assert_eq!(h.mass_kg, 0.5);
    }

    #[test]
    fn bad_values_name_the_field() {
        let text = DEFAULT_TOML.replace("mass_kg = 1.5", "mass_kg = -1.5");
        let err = VehicleParams::from_toml("x.toml", &text).unwrap_err().to_string();
        assert!(err.contains("`mass_kg`"), "{err}");
        let text = DEFAULT_TOML.replace("rotor_directions = [1, -1, 1, -1]", "rotor_directions = [1, 2, 1, -1]");
        let err = VehicleParams::from_toml("x.toml", &text).unwrap_err().to_string();
        assert!(err.contains("rotor_directions"), "{err}");
        let err = VehicleParams::from_toml("x.toml", "name = 3").unwrap_err().to_string();
        assert!(err.contains("name"), "{err}");
    }
}
