//! A mission over a known world: each waypoint becomes a goal the planner connects, before takeoff
//! (every leg must plan, or nothing is flown) and again in flight when the wind estimate changes
//! (the replanner thread; the control loop never waits for it).
//!
//! Frames: the world file and the mission are relative to the takeoff point, so the route is too
//! (local NED less the position where the mission started); the runtime adds that offset back.

use super::mission::Mission;
use crate::config::CompanionConfig;
use crate::control::trajectory::Trajectory;
use crate::planning::back_end::EndState;
use crate::planning::obstacles::ObstacleMap;
use crate::planning::planner::{Planned, Planner};
use crate::planning::world::obstacle_map;
use nalgebra::Vector3;
use std::sync::mpsc;
use std::time::Instant;
use wind_common::world::WorldFile;

type V3 = Vector3<f64>;

/// One leg: from the previous waypoint (or the top of the climb) to a waypoint, at rest at both ends.
#[derive(Debug, Clone)]
pub struct Leg {
    pub from: V3,
    pub goal: V3,
    pub hold_s: f64,
    pub planned: Planned,
}

/// The planned mission, relative to the takeoff point.
#[derive(Debug, Clone)]
pub struct Route {
    pub map: ObstacleMap,
    pub legs: Vec<Leg>,
    /// NED z of the planning layer (negative up).
    pub altitude_z: f64,
    /// Every plan made for this route in flight order, for plots (takeoff-relative NED).
    pub history: Vec<Vec<V3>>,
}

/// The planner for a mission's world, with the companion's vehicle limits.
pub fn planner_for(world: &WorldFile, mission: &Mission, config: &CompanionConfig) -> Result<Planner, String> {
    let p = &config.planner;
    let map = obstacle_map(world, p.world_margin_m, mission.takeoff_altitude_m + 1.0)?;
    let drag_per_mass = config.vehicle.drag_xy_n_s_per_m / config.vehicle.mass_kg;
    // The configured hover throttle, if any, caps it as it caps the controller; otherwise the
    // autopilot's, with each replan once it is read.
    let thrust = match config.vehicle.hover_throttle {
        Some(h) => crate::control::position::thrust_limit_weights(config.control.thrust_max_weights, h),
        None => config.control.thrust_max_weights,
    };
    Planner::new(
        map,
        p,
        -mission.takeoff_altitude_m,
        drag_per_mass,
        thrust,
        config.control.tilt_max_deg,
    )
}

impl Route {
    /// Plan every leg in still air (the wind is not known before takeoff); one line says which leg
    /// failed and why.
    pub fn plan(world: &WorldFile, mission: &Mission, config: &CompanionConfig) -> Result<(Route, Planner), String> {
        let mut planner = planner_for(world, mission, config)?;
        let z = -mission.takeoff_altitude_m;
        if mission.waypoints.is_empty() {
            return Err("the mission has no waypoints for the planner to connect".into());
        }
        let mut from = V3::new(0.0, 0.0, z);
        if !planner.map().inside_bounds(&from) {
            return Err("the takeoff point is outside the world's bounds".into());
        }
        let mut legs = Vec::new();
        for (i, w) in mission.waypoints.iter().enumerate() {
            if (w.alt_m - mission.takeoff_altitude_m).abs() > 1e-6 {
                return Err(format!(
                    "waypoint[{i}].alt_m = {} m: over a world every waypoint must be at takeoff_altitude_m = {} m (the planner flies one layer)",
                    w.alt_m, mission.takeoff_altitude_m
                ));
            }
            let goal = V3::new(w.north_m, w.east_m, z);
            let planned = planner
                .plan(EndState::rest(from), goal, V3::zeros())
                .map_err(|e| format!("waypoint[{i}]: {e}"))?;
            legs.push(Leg {
                from,
                goal,
                hold_s: w.hold_s,
                planned,
            });
            from = goal;
        }
        let history = legs.iter().map(|l| samples_path(&l.planned)).collect();
        let route = Route {
            map: planner.map().clone(),
            legs,
            altitude_z: z,
            history,
        };
        Ok((route, planner))
    }

    /// The mission's reference from `start` (local NED of the takeoff point) at heading `yaw`: the
    /// mission's own climb and hover, then the planned legs with their holds. Also returns when
    /// the climb ends and when each leg starts (s from the mission's start).
    pub fn flight(&self, mission: &Mission, start: V3, yaw: f64) -> (Trajectory, f64, Vec<f64>) {
        let mut t = Trajectory::new(start, yaw);
        t.move_to(
            start + V3::new(0.0, 0.0, self.altitude_z),
            mission.speed_m_s.min(1.0),
            mission.accel_m_s2,
        );
        let takeoff_done = t.duration();
        t.hold(mission.hover_s);
        let mut starts = Vec::new();
        for leg in &self.legs {
            starts.push(t.duration());
            t.follow(&shifted(&leg.planned, start), step_of(&leg.planned));
            t.hold(leg.hold_s);
        }
        (t, takeoff_done, starts)
    }

    /// The first time at or after `t` on leg `k`'s sample grid, the leg having started at
    /// `leg_start`: a switch there cuts the flown plan exactly at one of its samples.
    pub fn snap(&self, k: usize, leg_start: f64, t: f64) -> f64 {
        let step = self.legs.get(k).map_or(0.01, |l| step_of(&l.planned));
        if t <= leg_start {
            return leg_start;
        }
        leg_start + ((t - leg_start) / step - 1e-9).ceil() * step
    }

    /// `current` with leg `k` replaced from time `t_switch` by `planned` (which starts from the
    /// reference state there), the later legs unchanged but later or earlier in time.
    pub fn respliced(&self, current: &Trajectory, k: usize, t_switch: f64, planned: &Planned, start: V3) -> Trajectory {
        let mut t = current.truncated(t_switch);
        t.follow(&shifted(planned, start), step_of(planned));
        for (i, leg) in self.legs.iter().enumerate().skip(k) {
            if i > k {
                t.follow(&shifted(&leg.planned, start), step_of(&leg.planned));
            }
            t.hold(leg.hold_s);
        }
        t
    }
}

/// A plan's samples as (p, v, a), moved by `offset`.
fn shifted(p: &Planned, offset: V3) -> Vec<(V3, V3, V3)> {
    p.plan.samples.iter().map(|s| (s.p + offset, s.v, s.a)).collect()
}

fn step_of(p: &Planned) -> f64 {
    match p.plan.samples.as_slice() {
        [a, b, ..] => b.t - a.t,
        _ => 0.01,
    }
}

/// The positions of a plan (takeoff-relative).
pub fn samples_path(p: &Planned) -> Vec<V3> {
    p.plan.samples.iter().map(|s| s.p).collect()
}

/// A replan: leg `leg` from `start` (takeoff-relative) in the wind `wind`, to take over at
/// mission time `t_switch`.
#[derive(Debug, Clone)]
pub struct ReplanRequest {
    pub leg: usize,
    pub t_switch: f64,
    pub start: EndState,
    pub goal: V3,
    pub wind: V3,
    /// What the flown plan still has to fly from `t_switch` (takeoff-relative positions).
    pub current: Vec<V3>,
    /// The start is the measured state (tracking lost or too close): take the answer whatever
    /// it costs.
    pub from_measured: bool,
    /// The tube to keep beyond radius + margin (m): the tracking error measured in flight plus
    /// the position estimate's uncertainty.
    pub tube_m: f64,
    /// Where the time allocation starts: the flown plan's nominal speed (m/s).
    pub speed_hint: Option<f64>,
    /// A leg not yet started, replaced whole from its start (its switch is the leg's start,
    /// not the lead).
    pub whole_leg: bool,
    /// The hard thrust limit to plan with (weights): the controller's, hover throttle included.
    pub thrust_limit_weights: f64,
}

/// The answer, with how long the planner took (wall ms) and both costs under the request's wind
/// (cells, `Planner::trajectory_cost`): the candidate's and the rest of the flown plan's.
pub struct ReplanResult {
    pub request: ReplanRequest,
    pub planned: Result<Planned, String>,
    pub took_ms: f64,
    pub candidate_cost: f64,
    pub current_cost: f64,
}

/// The replanner: a thread of its own owning a `Planner`, fed one request at a time; or, on a
/// lockstep flight, the planner itself, answering in the control loop (no simulated time passes).
pub struct Replanner {
    how: Planning,
    pub busy: bool,
}

enum Planning {
    Thread {
        tx: mpsc::Sender<ReplanRequest>,
        rx: mpsc::Receiver<ReplanResult>,
    },
    Inline {
        planner: Box<Planner>,
        answer: Option<Box<ReplanResult>>,
    },
}

/// Plan `r` on `planner`, with its costs and the wall time it took.
fn answer(planner: &mut Planner, r: ReplanRequest) -> ReplanResult {
    let t0 = Instant::now();
    let planned = planner
        .set_tube(r.tube_m, &r.start.p)
        .and_then(|()| planner.set_thrust_limit(r.thrust_limit_weights))
        .and_then(|()| planner.plan_from_speed(r.start, r.goal, r.wind, r.speed_hint));
    let cost = |planner: &mut Planner, pts: &[V3]| planner.trajectory_cost(pts, r.wind).unwrap_or(f64::INFINITY);
    let candidate_cost = match &planned {
        Ok(p) => cost(planner, &samples_path(p)),
        Err(_) => f64::INFINITY,
    };
    let current_cost = cost(planner, &r.current);
    ReplanResult {
        took_ms: t0.elapsed().as_secs_f64() * 1e3,
        request: r,
        planned,
        candidate_cost,
        current_cost,
    }
}

impl Replanner {
    /// A replanner on a thread of its own, or (`inline`) one that plans when asked.
    pub fn start(mut planner: Planner, inline: bool) -> Self {
        if inline {
            let how = Planning::Inline {
                planner: Box::new(planner),
                answer: None,
            };
            return Replanner { how, busy: false };
        }
        let (tx, requests) = mpsc::channel::<ReplanRequest>();
        let (answers, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for r in requests {
                if answers.send(answer(&mut planner, r)).is_err() {
                    break;
                }
            }
        });
        Replanner {
            how: Planning::Thread { tx, rx },
            busy: false,
        }
    }

    /// Queue a request unless one is in flight.
    pub fn request(&mut self, r: ReplanRequest) -> bool {
        if self.busy {
            return false;
        }
        self.busy = match &mut self.how {
            Planning::Thread { tx, .. } => tx.send(r).is_ok(),
            Planning::Inline { planner, answer: a } => {
                *a = Some(Box::new(answer(planner, r)));
                true
            }
        };
        self.busy
    }

    /// A finished replan, if any (never blocks).
    pub fn poll(&mut self) -> Option<ReplanResult> {
        let r = match &mut self.how {
            Planning::Thread { rx, .. } => rx.try_recv().ok(),
            Planning::Inline { answer, .. } => answer.take().map(|b| *b),
        };
        if r.is_some() {
            self.busy = false;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wind_common::config_file::parse_toml;

    /// The forest, planned with exact-state clearances (the paper's: no tube), where the
    /// passages between the trees are open.
    fn forest() -> (WorldFile, Mission, CompanionConfig) {
        let w: WorldFile = parse_toml("forest.toml", include_str!("../../config/worlds/forest.toml")).unwrap();
        let m = Mission::from_toml("forest.toml", include_str!("../../config/missions/forest.toml")).unwrap();
        let mut c = CompanionConfig::bundled();
        c.planner = CompanionConfig::paper().planner;
        (w, m, c)
    }

    #[test]
    fn the_tube_widens_the_grid_and_a_start_inside_it_still_plans_out() {
        // The default's tube before any measurement: 0.2 m tracking + 0.3 m position, on top of
        // 0.35 m radius + 0.3 m margin: 1.15 m from every tree's surface.
        let (w, m, _) = forest();
        let c = CompanionConfig::bundled();
        let mut planner = planner_for(&w, &m, &c).unwrap();
        assert!((planner.tube_m() - 0.5).abs() < 1e-12);
        let z = -m.takeoff_altitude_m;
        let start = V3::new(0.0, 0.0, z);
        let goal = V3::new(12.0, 0.0, z);
        let wide = planner.plan(EndState::rest(start), goal, V3::zeros()).unwrap();
        let near = |planner: &Planner, p: &Planned| {
            p.plan
                .samples
                .iter()
                .map(|s| planner.map().distance(&s.p))
                .fold(f64::MAX, f64::min)
        };
        let wide_clear = near(&planner, &wide);
        // A measured 0.05 m of tracking narrows it: the plan may come nearer.
        planner.set_tube(c.planner.tube_for(0.05), &start).unwrap();
        assert!((planner.tube_m() - 0.35).abs() < 1e-12);
        let narrow = planner.plan(EndState::rest(start), goal, V3::zeros()).unwrap();
        let narrow_clear = near(&planner, &narrow);
        println!("nearest tree surface: tube 0.5 m {wide_clear:.2} m, tube 0.35 m {narrow_clear:.2} m");
        assert!(wide_clear >= 0.35 + 0.3, "{wide_clear}");
        assert!(narrow_clear >= 0.35 + 0.3, "{narrow_clear}");
        // Pushed to 0.8 m from the first tree's surface (inside radius + margin + tube = 1.15 m):
        // the grid shrinks to let it out rather than refusing the start.
        let pushed = V3::new(4.0 - 0.3 - 0.8, 0.0, z);
        planner.set_tube(0.5, &pushed).unwrap();
        assert!(planner.tube_m() < 0.5, "{}", planner.tube_m());
        assert!(planner.plan(EndState::rest(pushed), goal, V3::zeros()).is_ok());
    }

    #[test]
    fn a_mid_leg_replan_is_continuous_in_position_velocity_and_acceleration() {
        let (w, m, c) = forest();
        let (mut route, mut planner) = Route::plan(&w, &m, &c).unwrap();
        let origin = V3::new(1.0, -2.0, 0.0);
        // The leg as planned for a 6 m/s east wind (round the lee side of the forest).
        let windy = planner
            .plan(
                EndState::rest(route.legs[0].from),
                route.legs[0].goal,
                V3::new(0.0, 6.0, 0.0),
            )
            .unwrap();
        route.legs[0].planned = windy;
        let (tr, _, starts) = route.flight(&m, origin, 0.0);
        // Half-way through the leg the estimate reads 4.5 m/s: replan from the reference state.
        let t_switch = route.snap(0, starts[0], starts[0] + route.legs[0].planned.plan.duration / 2.0);
        let r = tr.sample(t_switch);
        let start = EndState {
            p: r.position - origin,
            v: r.velocity,
            a: r.acceleration,
        };
        // As the replanner does: a start inside the grid's inflation shrinks it to let it leave.
        let tube = planner.tube_m();
        planner.set_tube(tube, &start.p).unwrap();
        let planned = planner.plan(start, route.legs[0].goal, V3::new(0.0, 4.5, 0.0)).unwrap();
        let new = route.respliced(&tr, 0, t_switch, &planned, origin);
        let (before, after) = (new.sample(t_switch - 1e-6), new.sample(t_switch + 0.011));
        assert!(
            (before.position - r.position).norm() < 1e-3,
            "{:?} vs {:?}",
            before.position,
            r.position
        );
        assert!((after.position - before.position).norm() < 0.05, "{after:?} {before:?}");
        assert!((after.velocity - before.velocity).norm() < 0.1, "{after:?} {before:?}");
        assert!(
            (after.acceleration - before.acceleration).norm() < 0.5,
            "{after:?} {before:?}"
        );
        // It still ends at rest at the goal, then holds.
        let end = new.sample(new.duration() + 1.0);
        assert!(
            (end.position - origin - route.legs[0].goal).norm() < 1e-6,
            "{:?}",
            end.position
        );
        assert!(new.sample(new.duration() - 0.5).velocity.norm() < 1e-9);
    }

    #[test]
    fn without_wind_the_route_threads_the_forest_and_in_wind_it_goes_round_the_lee_side() {
        let (w, m, c) = forest();
        let (route, mut planner) = Route::plan(&w, &m, &c).unwrap();
        let still = &route.legs[0].planned;
        let windy = planner
            .plan(
                EndState::rest(route.legs[0].from),
                route.legs[0].goal,
                V3::new(0.0, 6.0, 0.0),
            )
            .unwrap();
        let widest = |p: &Planned| p.plan.samples.iter().map(|s| s.p.y).fold(f64::MIN, f64::max);
        assert!(
            widest(still) < 1.5,
            "still air: straight through, {:.2} m east at most",
            widest(still)
        );
        assert!(
            widest(&windy) > 2.9,
            "6 m/s east: east of every tree, {:.2} m",
            widest(&windy)
        );
        assert!(still.plan.min_clearance >= 0.35 && windy.plan.min_clearance >= 0.35);
        // The hysteresis' measure: in the wind the lee route is much cheaper than the still-air
        // one (which crosses the windward bands); in still air it is the other way round.
        let east = V3::new(0.0, 6.0, 0.0);
        let cost = |planner: &mut Planner, p: &Planned, w: V3| planner.trajectory_cost(&samples_path(p), w).unwrap();
        let (still_in_wind, windy_in_wind) = (cost(&mut planner, still, east), cost(&mut planner, &windy, east));
        let (still_calm, windy_calm) = (
            cost(&mut planner, still, V3::zeros()),
            cost(&mut planner, &windy, V3::zeros()),
        );
        println!(
            "in wind: still {still_in_wind:.1} windy {windy_in_wind:.1}; calm: still {still_calm:.1} windy {windy_calm:.1}"
        );
        assert!(windy_in_wind < 0.9 * still_in_wind);
        assert!(still_calm < 0.9 * windy_calm);
    }
    /// Every leg of the forest in a 6 m/s crosswind and a replan from half-way with the
    /// estimate moved, on the shipped planner: control points and durations.
    fn forest_plans() -> Vec<(Vec<V3>, f64, usize)> {
        let (w, m, _) = forest();
        let c = CompanionConfig::bundled();
        let mut planner = planner_for(&w, &m, &c).unwrap();
        let (route, _) = Route::plan(&w, &m, &c).unwrap();
        let mut out = vec![];
        for leg in &route.legs {
            let p = planner
                .plan(EndState::rest(leg.from), leg.goal, V3::new(0.0, 6.0, 0.0))
                .unwrap();
            let s = &p.plan.samples[p.plan.samples.len() / 2];
            let start = EndState { p: s.p, v: s.v, a: s.a };
            let tube = planner.tube_m();
            planner.set_tube(tube, &start.p).unwrap();
            let r = planner
                .plan_from_speed(start, leg.goal, V3::new(0.8, 5.2, 0.0), Some(p.plan.stats.v_nom))
                .unwrap();
            for q in [p, r] {
                let pts = q.plan.segments.iter().flat_map(|g| g.control_points.clone()).collect();
                out.push((pts, q.plan.duration, q.plan.stats.solves));
            }
        }
        out
    }

    #[test]
    fn the_same_inputs_give_the_same_plans_on_a_busy_computer() {
        // No solver time limit: a plan is a function of its inputs. Plan the forest alone, then
        // again with every core spinning (and twice as many threads as cores).
        let quiet = forest_plans();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        let hogs: Vec<_> = (0..2 * cores)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                    }
                })
            })
            .collect();
        let busy = forest_plans();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        hogs.into_iter().for_each(|h| h.join().unwrap());
        assert_eq!(quiet.len(), busy.len());
        for (k, (a, b)) in quiet.iter().zip(&busy).enumerate() {
            assert_eq!(a.0, b.0, "plan {k}: control points differ");
            assert_eq!((a.1, a.2), (b.1, b.2), "plan {k}: duration or solves differ");
        }
    }

    #[test]
    fn the_planner_keeps_the_controllers_thrust_limit_of_a_heavy_build() {
        // Hover throttle 0.8: full throttle is 1.25 weights, under thrust_max_weights 1.8.
        let (w, m, mut c) = forest();
        c.vehicle.hover_throttle = Some(0.8);
        let mut planner = planner_for(&w, &m, &c).unwrap();
        assert!(
            (planner.thrust_limit() - 1.25).abs() < 1e-12,
            "{}",
            planner.thrust_limit()
        );
        let (route, _) = Route::plan(&w, &m, &c).unwrap();
        // In a 6 m/s crosswind, as a replan asks it: the hard limit holds.
        planner.set_thrust_limit(1.25).unwrap();
        let p = planner
            .plan(
                EndState::rest(route.legs[0].from),
                route.legs[0].goal,
                V3::new(0.0, 6.0, 0.0),
            )
            .unwrap();
        assert!(
            p.plan.max_thrust_acc <= 1.25 * 9.81 * (1.0 + 1e-6),
            "{} m/s^2",
            p.plan.max_thrust_acc
        );
        assert!(planner.set_thrust_limit(f64::NAN).is_err() && planner.set_thrust_limit(0.9).is_err());
    }
}
