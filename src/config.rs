//! The companion's configuration (`config/companion.toml`): its own model of the vehicle, link
//! settings, controller gains. Every field carries its unit in its name.

use crate::control::ControlGains;
use crate::estimation::observer::ObserverConfig;
use crate::planning::planner::PlannerConfig;
use serde::Deserialize;
use std::path::Path;
use wind_common::config_file::{ConfigError, check_range, load_with, parse_toml};
use wind_common::world::{World, WorldFile};

/// The companion's belief about the vehicle (not the simulator's truth).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleModel {
    pub mass_kg: f64,
    /// Normalised thrust that holds a hover; when absent it is read from the autopilot
    /// (PX4 MPC_THR_HOVER, ArduPilot MOT_THST_HOVER).
    pub hover_throttle: Option<f64>,
    /// Rotor-drag model A = diag(xy, xy, z), body frame (N s/m): the drag force is −R A Rᵀ v_air.
    pub drag_xy_n_s_per_m: f64,
    pub drag_z_n_s_per_m: f64,
    /// Quadratic (parasitic) drag C = diag(xy, xy, z), body frame (N s²/m²): the drag force is
    /// −R (A + C ‖v_b‖) v_b, v_b = Rᵀ v_air. Absent = 0 (linear). The wind estimate uses it.
    #[serde(default)]
    pub drag_quadratic_xy_n_s2_per_m2: f64,
    #[serde(default)]
    pub drag_quadratic_z_n_s2_per_m2: f64,
}

impl VehicleModel {
    /// `obs` with this vehicle's drag model: the observer always works with the companion's
    /// own model of the vehicle.
    pub fn observer_with_drag(&self, obs: &ObserverConfig) -> ObserverConfig {
        ObserverConfig {
            drag_xy_n_s_per_m: self.drag_xy_n_s_per_m,
            drag_z_n_s_per_m: self.drag_z_n_s_per_m,
            drag_quadratic_xy_n_s2_per_m2: self.drag_quadratic_xy_n_s2_per_m2,
            drag_quadratic_z_n_s2_per_m2: self.drag_quadratic_z_n_s2_per_m2,
            ..obs.clone()
        }
    }
}

/// Link and state settings.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinkSettings {
    /// MAVLink system id of the autopilot to command.
    pub target_system: u8,
    /// Component id of the autopilot.
    pub target_component: u8,
    /// Our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component_id: u8,
    /// A state sample older than this is stale (s): no command is computed from it.
    pub state_max_age_s: f64,
    /// State stale this long after engagement means the link is lost: the companion lets go (s).
    /// Shorter stale spells (a radio's burst of loss) only pause the commands.
    #[serde(default = "default_state_lost_s")]
    pub state_lost_s: f64,
    /// Requested ATTITUDE_QUATERNION rate (Hz).
    pub attitude_rate_hz: f64,
    /// Requested LOCAL_POSITION_NED rate (Hz).
    pub position_rate_hz: f64,
    /// No HEARTBEAT from the autopilot for this long means the link is lost (s).
    pub heartbeat_timeout_s: f64,
    /// What the link carries (bytes/s), when it is a radio the URL does not show (a telemetry
    /// radio behind a UDP bridge). A `serial:PATH:BAUD` under 921600 baud counts baud / 10.
    /// The attitude and position rates are lowered to fit (`link::budget`).
    #[serde(default)]
    pub link_bytes_per_s: Option<f64>,
    /// MAVLink 2 signing: a file of 64 hexadecimal characters (the 32-byte key), readable by
    /// its owner alone; relative to the config file's folder. Without it the link is unsigned.
    #[serde(default)]
    pub signing_key_file: Option<std::path::PathBuf>,
    /// The link id the companion's signatures carry (0..255).
    #[serde(default)]
    pub signing_link_id: u8,
    /// The key, read from `signing_key_file` when the file is loaded (never printed).
    #[serde(skip)]
    pub signing_key: Option<crate::link::signing::SigningKey>,
}

fn default_state_lost_s() -> f64 {
    1.0
}

/// The `[safety]` table: where the vehicle goes when the companion lets go, and the geofence.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySettings {
    /// Mode PX4 is handed back to on SIGINT/SIGTERM/SIGHUP or a fence breach, as QGC names it
    /// (Hold, Land, Return, Position, Altitude).
    pub hand_back_px4: String,
    /// The same for ArduCopter (LAND, LOITER, RTL, BRAKE, POSHOLD, ALT_HOLD, SMART_RTL).
    pub hand_back_ardupilot: String,
    /// Largest horizontal distance from the takeoff point (m).
    pub fence_max_distance_m: f64,
    /// Highest altitude above the takeoff point (m).
    pub fence_max_altitude_m: f64,
    /// Lowest altitude above the takeoff point for a waypoint, and in flight once the takeoff
    /// has climbed past it until the landing begins (m).
    pub fence_min_altitude_m: f64,
}

impl Default for SafetySettings {
    fn default() -> Self {
        SafetySettings {
            hand_back_px4: "Hold".into(),
            hand_back_ardupilot: "LAND".into(),
            fence_max_distance_m: 100.0,
            fence_max_altitude_m: 30.0,
            fence_min_altitude_m: 0.5,
        }
    }
}

/// The whole file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CompanionConfig {
    pub vehicle: VehicleModel,
    pub link: LinkSettings,
    pub control: ControlGains,
    pub observer: ObserverSettings,
    /// The planner, used when a world is given (`fly --world`, `demo --world`).
    #[serde(default)]
    pub planner: PlannerConfig,
    #[serde(default)]
    pub safety: SafetySettings,
}

/// The `[observer]` table: the observer and whether its estimate feeds the controller.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObserverSettings {
    /// Subtract the estimated disturbance force in the controller.
    pub feedforward: bool,
    /// The EKF velocity's slow error is taken from the reported position over this time (s),
    /// for the observer and the controller; 0 = the EKF's velocity as it is.
    #[serde(default = "default_velocity_from_position_tau_s")]
    pub velocity_from_position_tau_s: f64,
    /// The slow wind product (planner, replans, WIND_COV, logs) averages the observer's over
    /// this time (s); 0 = the observer's own.
    #[serde(default = "default_wind_filter_tau_s")]
    pub wind_filter_tau_s: f64,
    #[serde(flatten)]
    pub observer: ObserverConfig,
}

fn default_velocity_from_position_tau_s() -> f64 {
    0.25
}
fn default_wind_filter_tau_s() -> f64 {
    10.0
}

impl ObserverSettings {
    /// The control step's conditioning and wind filter.
    pub fn smoothing(&self) -> crate::control::step::Smoothing {
        crate::control::step::Smoothing {
            velocity_from_position_tau_s: self.velocity_from_position_tau_s,
            wind_filter_tau_s: self.wind_filter_tau_s,
        }
    }
}

const DEFAULT_CONFIG: &str = include_str!("../config/companion.toml");
const PAPER_CONFIG: &str = include_str!("../config/companion-paper.toml");

impl CompanionConfig {
    /// The bundled configuration (1.5 kg vehicle).
    pub fn bundled() -> Self {
        Self::from_toml("config/companion.toml", DEFAULT_CONFIG).expect("bundled config is valid")
    }

    /// The bundled configuration with the paper's IWSO gains (roots −0.5 /s, t_w = 3 s): what
    /// the experiments reproducing the paper use unless given `--config`.
    pub fn paper() -> Self {
        Self::from_toml("config/companion-paper.toml", PAPER_CONFIG).expect("paper config is valid")
    }

    /// The bundled configuration's text (what `identify` writes its model into by default).
    pub fn bundled_text() -> &'static str {
        DEFAULT_CONFIG
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        load_with(path, Self::from_toml)
    }

    pub fn from_toml(file: &str, text: &str) -> Result<Self, ConfigError> {
        let mut c: CompanionConfig = parse_toml(file, text)?;
        check_vehicle(file, &c.vehicle)?;
        c.observer.observer = c.vehicle.observer_with_drag(&c.observer.observer);
        check_link(file, &c.link)?;
        if let Some(k) = &c.link.signing_key_file {
            c.link.signing_key = Some(load_signing_key(file, k)?);
        }
        check_control(file, &c.control)?;
        check_planner(file, &c.planner)?;
        check_safety(file, &c.safety)?;
        check_observer(file, &c.observer.observer)?;
        check_range(
            file,
            "observer.velocity_from_position_tau_s",
            &[c.observer.velocity_from_position_tau_s],
            0.0,
            60.0,
        )?;
        check_range(
            file,
            "observer.wind_filter_tau_s",
            &[c.observer.wind_filter_tau_s],
            0.0,
            600.0,
        )?;
        if let Some(why) = c
            .vehicle
            .hover_throttle
            .and_then(|h| crate::control::position::thrust_limit_problem(c.control.thrust_max_weights, h))
        {
            return Err(ConfigError::invalid(file, "vehicle.hover_throttle", why));
        }
        Ok(c)
    }
}

/// The `[vehicle]` table's ranges: mass, hover throttle, drag.
fn check_vehicle(file: &str, v: &VehicleModel) -> Result<(), ConfigError> {
    check_range(file, "vehicle.mass_kg", &[v.mass_kg], 0.01, 1000.0)?;
    if let Some(h) = v.hover_throttle {
        check_range(file, "vehicle.hover_throttle", &[h], 0.05, 0.95)?;
    }
    check_range(file, "vehicle.drag_xy_n_s_per_m", &[v.drag_xy_n_s_per_m], 0.001, 100.0)?;
    check_range(file, "vehicle.drag_z_n_s_per_m", &[v.drag_z_n_s_per_m], 0.001, 100.0)?;
    let (qxy, qz) = (v.drag_quadratic_xy_n_s2_per_m2, v.drag_quadratic_z_n_s2_per_m2);
    check_range(file, "vehicle.drag_quadratic_xy_n_s2_per_m2", &[qxy], 0.0, 10.0)?;
    check_range(file, "vehicle.drag_quadratic_z_n_s2_per_m2", &[qz], 0.0, 10.0)
}

/// The `[link]` table's ranges: state ages, stream rates, heartbeat timeout, link budget.
fn check_link(file: &str, l: &LinkSettings) -> Result<(), ConfigError> {
    check_range(file, "link.state_max_age_s", &[l.state_max_age_s], 0.01, 10.0)?;
    check_range(file, "link.state_lost_s", &[l.state_lost_s], l.state_max_age_s, 10.0)?;
    check_range(file, "link.attitude_rate_hz", &[l.attitude_rate_hz], 10.0, 1000.0)?;
    check_range(file, "link.position_rate_hz", &[l.position_rate_hz], 10.0, 1000.0)?;
    check_range(file, "link.heartbeat_timeout_s", &[l.heartbeat_timeout_s], 0.5, 60.0)?;
    if let Some(b) = l.link_bytes_per_s {
        check_range(file, "link.link_bytes_per_s", &[b], 100.0, 1e9)?;
    }
    Ok(())
}

/// The signing key in `key_file` (relative to the config file's folder), read and checked.
fn load_signing_key(file: &str, key_file: &Path) -> Result<crate::link::signing::SigningKey, ConfigError> {
    let path = match Path::new(file).parent() {
        Some(dir) if key_file.is_relative() => dir.join(key_file),
        _ => key_file.to_path_buf(),
    };
    crate::link::signing::SigningKey::load(&path).map_err(|e| ConfigError::invalid(file, "link.signing_key_file", e))
}

/// The `[control]` table's ranges: gains, tilt, thrust and integral limits.
fn check_control(file: &str, g: &ControlGains) -> Result<(), ConfigError> {
    check_range(file, "control.kp_pos_per_s", &g.kp_pos_per_s, 0.0, 50.0)?;
    check_range(file, "control.kp_vel_per_s", &g.kp_vel_per_s, 0.0, 50.0)?;
    check_range(file, "control.ki_vel_per_s2", &g.ki_vel_per_s2, 0.0, 50.0)?;
    check_range(file, "control.kd_vel", &g.kd_vel, 0.0, 10.0)?;
    check_range(file, "control.tilt_max_deg", &[g.tilt_max_deg], 1.0, 80.0)?;
    check_range(
        file,
        "control.thrust_max_weights",
        &[g.thrust_max_weights],
        crate::control::position::HOVER_MARGIN_WEIGHTS,
        10.0,
    )?;
    check_range(file, "control.integral_max_m_s2", &[g.integral_max_m_s2], 0.0, 20.0)
}

/// The `[planner]` table's ranges: grid, risk and optimiser weights, limits, replanning.
fn check_planner(file: &str, p: &PlannerConfig) -> Result<(), ConfigError> {
    check_range(file, "planner.resolution_m", &[p.resolution_m], 0.02, 2.0)?;
    check_range(file, "planner.vehicle_radius_m", &[p.vehicle_radius_m], 0.01, 5.0)?;
    check_range(file, "planner.margin_m", &[p.margin_m], 0.0, 5.0)?;
    check_range(
        file,
        "planner.position_uncertainty_m",
        &[p.position_uncertainty_m],
        0.0,
        5.0,
    )?;
    check_range(file, "planner.tube_initial_m", &[p.tube_initial_m], 0.0, 5.0)?;
    check_range(file, "planner.tube_window_s", &[p.tube_window_s], 1.0, 600.0)?;
    check_range(file, "planner.world_margin_m", &[p.world_margin_m], 0.0, 100.0)?;
    check_range(file, "planner.k5", &[p.k5], 0.0, 1e3)?;
    check_range(file, "planner.k6", &[p.k6], 0.0, 10.0)?;
    check_range(file, "planner.k7", &[p.k7], 0.0, 1e3)?;
    check_range(file, "planner.k_e", &[p.k_e], 0.0, 1e4)?;
    check_range(file, "planner.k_f", &[p.k_f], 0.0, 1e4)?;
    check_range(file, "planner.k_c", &[p.k_c], 0.0, 1e4)?;
    check_range(file, "planner.a_max_m_s2", &[p.a_max_m_s2], 0.1, 30.0)?;
    check_range(
        file,
        "planner.nominal_speed_max_m_s",
        &[p.nominal_speed_max_m_s],
        0.2,
        30.0,
    )?;
    check_range(file, "planner.horizon_m", &[p.horizon_m], 1.0, 1000.0)?;
    check_range(file, "planner.replan_hz", &[p.replan_hz], 0.1, 50.0)?;
    check_range(
        file,
        "planner.replan_wind_change_m_s",
        &[p.replan_wind_change_m_s],
        0.05,
        20.0,
    )?;
    check_range(
        file,
        "planner.replan_tracking_error_m",
        &[p.replan_tracking_error_m],
        0.05,
        20.0,
    )?;
    check_range(file, "planner.switch_margin", &[p.switch_margin], 0.0, 1.0)?;
    check_range(
        file,
        "planner.solver_max_iterations",
        &[f64::from(p.solver_max_iterations)],
        10.0,
        10_000.0,
    )
}

/// The `[safety]` table: hand-back modes that exist, and the geofence's ranges.
fn check_safety(file: &str, s: &SafetySettings) -> Result<(), ConfigError> {
    if crate::link::modes::px4_mode_by_name(&s.hand_back_px4).is_none() {
        return Err(ConfigError::invalid(
            file,
            "safety.hand_back_px4",
            format!(
                "`{}` is not a mode to hand back to (Hold, Land, Return, Position, Altitude)",
                s.hand_back_px4
            ),
        ));
    }
    if crate::link::modes::copter_mode_by_name(&s.hand_back_ardupilot).is_none() {
        return Err(ConfigError::invalid(
            file,
            "safety.hand_back_ardupilot",
            format!(
                "`{}` is not a mode to hand back to (LAND, LOITER, RTL, BRAKE, POSHOLD, ALT_HOLD, SMART_RTL)",
                s.hand_back_ardupilot
            ),
        ));
    }
    check_range(
        file,
        "safety.fence_max_distance_m",
        &[s.fence_max_distance_m],
        1.0,
        100_000.0,
    )?;
    check_range(
        file,
        "safety.fence_max_altitude_m",
        &[s.fence_max_altitude_m],
        1.0,
        10_000.0,
    )?;
    check_range(
        file,
        "safety.fence_min_altitude_m",
        &[s.fence_min_altitude_m],
        0.0,
        s.fence_max_altitude_m,
    )
}

/// The `[observer]` table, checked by the observer; the error names the field its message starts with.
fn check_observer(file: &str, o: &ObserverConfig) -> Result<(), ConfigError> {
    o.validate().map_err(|m| {
        let field = m
            .split_whitespace()
            .next()
            .unwrap_or("observer")
            .trim_end_matches(':')
            .to_string();
        ConfigError::invalid(file, &field, m)
    })
}

/// A world file (obstacles and bounds, ENU relative to the takeoff point), checked as the
/// simulator checks it; a bad field is named.
pub fn load_world(path: &Path) -> Result<WorldFile, String> {
    let w: WorldFile = wind_common::config_file::load_toml(path).map_err(|e| e.to_string())?;
    World::from_file(&path.display().to_string(), &w).map_err(|e| e.to_string())?;
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn signing_key_file_is_read_beside_the_config_and_checked() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("wd-cfg-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let key = dir.join("link.key");
        std::fs::write(&key, "ab".repeat(32)).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
        let cfg = dir.join("c.toml");
        let text = DEFAULT_CONFIG.replace("[link]\n", "[link]\nsigning_key_file = \"link.key\"\n");
        std::fs::write(&cfg, text).unwrap();
        let e = CompanionConfig::load(&cfg).unwrap_err().to_string();
        assert!(
            e.contains("link.signing_key_file") && e.contains("chmod 600") && !e.contains('\n'),
            "{e}"
        );
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
        let c = CompanionConfig::load(&cfg).unwrap();
        assert_eq!(
            c.link.signing_key,
            Some(crate::link::signing::SigningKey::parse(&"ab".repeat(32)).unwrap())
        );
        // The key is never in what the configuration prints.
        let printed = format!("{c:?}");
        assert!(
            printed.contains("<redacted>") && !printed.contains("171, 171"),
            "{printed}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_hover_throttle_that_leaves_no_thrust_margin_is_refused() {
        let text = DEFAULT_CONFIG.replace("# hover_throttle = 0.5", "hover_throttle = 0.9");
        let e = CompanionConfig::from_toml("c.toml", &text).unwrap_err().to_string();
        assert!(
            e.contains("vehicle.hover_throttle") && e.contains("margin") && !e.contains('\n'),
            "{e}"
        );
        let text = DEFAULT_CONFIG.replace("# hover_throttle = 0.5", "hover_throttle = 0.75");
        assert!(CompanionConfig::from_toml("c.toml", &text).is_ok());
        let text = DEFAULT_CONFIG.replace("thrust_max_weights = 1.8", "thrust_max_weights = 1.1");
        let e = CompanionConfig::from_toml("c.toml", &text).unwrap_err().to_string();
        assert!(e.contains("control.thrust_max_weights"), "{e}");
    }

    #[test]
    fn bundled_loads_and_bad_gain_is_named() {
        let c = CompanionConfig::bundled();
        assert_eq!(c.vehicle.mass_kg, 1.5);
        let text = DEFAULT_CONFIG.replace("tilt_max_deg = 35.0", "tilt_max_deg = 95.0");
        let e = CompanionConfig::from_toml("c.toml", &text).unwrap_err().to_string();
        assert!(e.contains("control.tilt_max_deg") && !e.contains('\n'), "{e}");
    }

    #[test]
    fn the_nominal_speed_keeps_its_old_name_and_is_checked_under_its_new_one() {
        let old = DEFAULT_CONFIG.replace("nominal_speed_max_m_s = 3.0", "v_max_m_s = 2.5");
        assert_ne!(old, DEFAULT_CONFIG);
        let c = CompanionConfig::from_toml("c.toml", &old).unwrap();
        assert_eq!(c.planner.nominal_speed_max_m_s, 2.5);
        let bad = DEFAULT_CONFIG.replace("nominal_speed_max_m_s = 3.0", "nominal_speed_max_m_s = 99.0");
        let e = CompanionConfig::from_toml("c.toml", &bad).unwrap_err().to_string();
        assert!(e.contains("planner.nominal_speed_max_m_s") && !e.contains('\n'), "{e}");
    }

    #[test]
    fn the_paper_file_is_the_default_with_the_papers_observer_gains() {
        let (paper, default) = (CompanionConfig::paper(), CompanionConfig::bundled());
        let o = &paper.observer.observer;
        assert_eq!((o.order, o.root_per_s, o.window_s), (3, 0.5, Some(3.0)));
        let d = &default.observer.observer;
        assert_eq!((d.order, d.root_per_s, d.window_s), (3, 3.0, Some(0.5)));
        let mut same = paper.clone();
        same.observer.observer.root_per_s = d.root_per_s;
        same.observer.observer.window_s = d.window_s;
        // The planner's clearances: the paper's are exact-state ones, and its a_max is the
        // paper's 3 m/s^2.
        let (pp, dp) = (&paper.planner, &default.planner);
        assert_eq!(
            (pp.margin_m, pp.position_uncertainty_m, pp.tube_initial_m, pp.a_max_m_s2),
            (0.15, 0.0, 0.0, 3.0)
        );
        assert_eq!(
            (dp.margin_m, dp.position_uncertainty_m, dp.tube_initial_m, dp.a_max_m_s2),
            (0.3, 0.3, 0.2, 4.0)
        );
        same.planner = default.planner.clone();
        assert_eq!(
            format!("{same:?}"),
            format!("{default:?}"),
            "only the observer's root and window and the planner's clearances and a_max differ"
        );
    }

    #[test]
    fn the_drag_model_comes_from_the_vehicle_and_is_checked() {
        let c = CompanionConfig::bundled();
        assert_eq!(c.observer.observer.drag_matrix()[(2, 2)], c.vehicle.drag_z_n_s_per_m);
        let text = DEFAULT_CONFIG.replace("drag_xy_n_s_per_m = 0.615", "drag_xy_n_s_per_m = -1");
        let e = CompanionConfig::from_toml("c.toml", &text).unwrap_err().to_string();
        assert!(e.contains("vehicle.drag_xy_n_s_per_m") && !e.contains('\n'), "{e}");
        let text = DEFAULT_CONFIG.replace("coordinates = \"wind\"", "coordinates = \"sideways\"");
        let e = CompanionConfig::from_toml("c.toml", &text).unwrap_err().to_string();
        assert!(
            e.contains("observer.coordinates `sideways`") && !e.contains('\n'),
            "{e}"
        );
    }
}
