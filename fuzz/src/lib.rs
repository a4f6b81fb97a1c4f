//! Fuzz targets: everything that comes from outside, as bytes. Each target takes any input and
//! must return (never panic, never hang, never allocate without bound); where the input could
//! become a command, the command is checked. The `fuzz` binary mutates the committed corpus
//! (`fuzz/corpus/TARGET/`) millions of times; `tests/corpus.rs` replays the corpus in `cargo test`;
//! `seeds` writes the corpus.

pub mod seeds;

use mavlink::dialects::ardupilotmega::MavMessage;
use wind_common::world::{World, WorldFile};
use wind_driver::config::CompanionConfig;
use wind_driver::control::step::{ControlStep, Demand};
use wind_driver::control::{PositionController, Reference};
use wind_driver::estimation::state::StateAssembler;
use wind_driver::flight::mission::Mission;
use wind_driver::link::sources::SourceCheck;

/// The targets by name.
pub const TARGETS: [&str; 6] = ["frame", "tlog", "config", "mission", "world", "sim-commands"];

/// Run `input` through the target `name`. Err: the input broke a property (a command that is
/// not finite or out of range); a panic is a crash.
pub fn run(name: &str, input: &[u8]) -> Result<(), String> {
    match name {
        "frame" => frame(input),
        "tlog" => {
            let c = wind_driver::link::tlog::read(input, |e| {
                std::hint::black_box(&e.msg);
            });
            (c.messages as usize <= input.len())
                .then_some(())
                .ok_or("more messages than bytes".into())
        }
        "config" => {
            let _ = CompanionConfig::from_toml("fuzz", &String::from_utf8_lossy(input));
            Ok(())
        }
        "mission" => {
            if let Ok(m) = Mission::from_toml("fuzz", &String::from_utf8_lossy(input)) {
                // A mission that parses is flown as a reference: it must be finite everywhere.
                mission_reference(&m)?;
            }
            Ok(())
        }
        "world" => {
            let text = String::from_utf8_lossy(input);
            if let Ok(w) = wind_common::config_file::parse_toml::<WorldFile>("fuzz", &text)
                && World::from_file("fuzz", &w).is_ok()
            {
                let _ = wind_driver::planning::world::obstacle_map(&w, 0.5, 30.0);
            }
            Ok(())
        }
        "sim-commands" => sim_commands(input),
        other => Err(format!("no fuzz target `{other}` ({})", TARGETS.join(", "))),
    }
}

/// The frames of a datagram and their messages, parsed as the companion's link parses them.
/// Each frame also goes through both signing checks, the companion's and the simulator's
/// (their verdicts are not used: most fuzzed frames are unsigned).
fn frames(input: &[u8]) -> Vec<(mavlink::MavHeader, MavMessage)> {
    let raws = wind_driver::link::udpin::frames(input);
    let key = wind_driver::link::signing::SigningKey::parse(&"5a".repeat(32)).expect("a valid key");
    let companion = wind_driver::link::signing::Signing::new(key.clone(), 0);
    let mut vehicle = wind_sitl::server::signing::VehicleSigning::new(Some(*key.bytes()));
    for r in &raws {
        companion.admit(r);
        vehicle.admit(r);
        if let Some((_, m)) = wind_driver::link::connection::decode(r)
            && let Some(setup) = wind_sitl::server::signing::setup_signing_of(&m, 1)
        {
            vehicle.setup(setup, false);
        }
    }
    raws.iter().filter_map(wind_driver::link::connection::decode).collect()
}

/// The companion's receive path: frames -> state assembly (rejecting what is bad) -> the
/// control step -> the SET_ATTITUDE_TARGET it would send, which must be finite and in range.
fn frame(input: &[u8]) -> Result<(), String> {
    static CONFIG: std::sync::OnceLock<CompanionConfig> = std::sync::OnceLock::new();
    let cfg = CONFIG.get_or_init(CompanionConfig::bundled);
    let mut asm = StateAssembler::new(cfg.link.state_max_age_s);
    let ctrl = PositionController::new(cfg.control.clone(), cfg.vehicle.mass_kg);
    let mut step = ControlStep::new(
        ctrl,
        cfg.observer.observer.clone(),
        true,
        0.01,
        None,
        cfg.observer.smoothing(),
    );
    let _ = step.set_airborne(true);
    let mut sources = SourceCheck::default();
    let reference = Reference {
        position: nalgebra::Vector3::new(0.0, 0.0, -2.0),
        ..Default::default()
    };
    for (h, m) in frames(input) {
        let _ = sources.on_frame(h.sequence, wind_driver::link::sources::fingerprint(&m), 0.0);
        if let MavMessage::PARAM_VALUE(p) = &m
            && let Some(h) = wind_driver::link::messages::hover_throttle_param(p)
        {
            step.report_hover_throttle(h);
        }
        if asm.on_message(&m, 0.0).is_none() {
            continue;
        }
        let Some(s) = asm.current(0.0) else { continue };
        let sample = step.on_sample(&s);
        let out = step.step(
            &sample,
            Demand::Track {
                reference,
                integrate: true,
            },
        );
        let msg = step.attitude_target((1, 1), 0, &out.command);
        if let MavMessage::SET_ATTITUDE_TARGET(c) = msg {
            let q_ok = c.q.iter().all(|x| x.is_finite()) && (c.q.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-3;
            if !(q_ok && (0.0..=1.0).contains(&c.thrust)) {
                return Err(format!("command out of range: q {:?} thrust {}", c.q, c.thrust));
            }
        }
    }
    Ok(())
}

/// A parsed mission's reference, sampled: finite positions.
fn mission_reference(m: &Mission) -> Result<(), String> {
    let (tr, _) = m.flight(nalgebra::Vector3::zeros(), 0.0);
    let d = tr.duration();
    if !(d.is_finite() && d >= 0.0) {
        return Err(format!("mission duration {d}"));
    }
    for k in 0..=50 {
        let r = tr.sample(d * f64::from(k) / 50.0);
        if !r.position.iter().all(|x| x.is_finite()) {
            return Err(format!("reference not finite at {k}/50: {:?}", r.position));
        }
    }
    Ok(())
}

/// The simulator's command handling: every frame handed to a vehicle, then 5 ms of physics;
/// the state must stay finite.
fn sim_commands(input: &[u8]) -> Result<(), String> {
    use wind_sitl::autopilot::Personality;
    use wind_sitl::vehicle::{SimConfig, SimVehicle};
    let p = if input.first().is_some_and(|b| b & 1 == 1) {
        Personality::ArduPilot
    } else {
        Personality::Px4
    };
    let mut v = SimVehicle::new(SimConfig::new(p));
    for (h, m) in frames(input) {
        v.handle(&h, &m);
        v.step();
    }
    for _ in 0..5 {
        v.step();
    }
    v.outbox.clear();
    let s = &v.state;
    if !(s.position.iter().chain(s.velocity.iter()).all(|x| x.is_finite())) {
        return Err(format!("the simulated state is not finite: {:?}", s.position));
    }
    Ok(())
}
