//! Replanning policy in flight: when to ask the replanner thread for a new leg, and whether its
//! answer replaces the flown one. Called from the flight loop; never waits.
//!
//! - Ask (at most `replan_hz`) when the slow wind product has stood `replan_wind_change_m_s` off
//!   the one the current leg was planned for during `WIND_HOLD_S`, or the tracking error exceeds `replan_tracking_error_m`,
//!   or the measured position is nearer an obstacle than the vehicle's radius plus half the grid
//!   margin (the path became unsafe); in the last two cases the new plan starts from the measured
//!   state instead of the reference.
//! - The new leg takes over at a switch time `replan_lead_s` ahead, from the reference state
//!   there, so position, velocity and acceleration are continuous. A leg not yet started is
//!   replaced whole, from rest at its first waypoint.
//! - Hysteresis: a candidate replaces the flown plan only if its W-A* cost under the new wind's
//!   risk (steps and risk cells, `Planner::trajectory_cost`) is lower by `switch_margin` than what
//!   the flown plan still has to fly, or the flown plan has become unsafe; a tracking replan must
//!   also be shorter by the margin. A kept plan takes the new wind as its own, so the wind must move
//!   a full `replan_wind_change_m_s` again before the next ask. A failed plan keeps the current one
//!   (which ends at rest at its waypoint, a hover, if nothing better comes). A late answer is
//!   dropped and the lead doubles; one with half the lead to spare halves it (`lead_after`). A
//!   whole-leg replacement that comes after its leg started is no failure: the next ask replans
//!   the leg mid-way.

use super::route::ReplanRequest;
use super::runtime::Runtime;
use crate::planning::back_end::EndState;
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// The wind must stand off the plan's this long (vehicle s) before a replan for it: the slow
/// product already averages 10 s, and this keeps a passing excursion from deciding a route.
pub const WIND_HOLD_S: f64 = 1.0;

/// How long (vehicle s) after the switch of a replan taken the tracking is judged again for a
/// replan from the measured state. Judged earlier, the error is the one the pending plan is
/// about to correct: a replan asked then starts from an offset the vehicle has since flown
/// out of, steps the reference by it, and the step asks for the next (a cascade of replans,
/// seen at 0.5 s intervals with errors of 8 m in forest flights before this wait).
pub const REPLAN_SETTLE_S: f64 = 1.0;

/// The replan lead's floor and ceiling (vehicle s): it doubles after a late answer and halves
/// after one that came with half of it to spare.
pub const LEAD_FLOOR_S: f64 = 1.0;
pub const LEAD_MAX_S: f64 = 8.0;

/// Plans kept for the plots (the first of each leg and the latest replans): a long flight
/// with many replans must not grow the route without bound.
pub const HISTORY_MAX: usize = 64;
/// A replan's start this near its leg's goal (m) has nothing left to plan.
const ARRIVED_M: f64 = 0.05;

/// What became of a replan's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    OnTime,
    /// A whole-leg replacement that came after its leg started.
    LegStarted,
    /// A mid-leg replan that came after its switch time.
    Late,
}

/// The lead after an answer that came `spare_s` before its switch (negative: after it): late
/// doubles it (at most `LEAD_MAX_S`), on time with half of it to spare halves it (at least
/// `LEAD_FLOOR_S`). A whole-leg replacement's switch is its leg's start, so it leaves the lead
/// alone.
pub fn lead_after(lead_s: f64, whole_leg: bool, spare_s: f64) -> (f64, Answer) {
    match (spare_s > 0.0, whole_leg) {
        (false, true) => (lead_s, Answer::LegStarted),
        (false, false) => ((lead_s * 2.0).min(LEAD_MAX_S), Answer::Late),
        (true, true) => (lead_s, Answer::OnTime),
        (true, false) if spare_s > 0.5 * lead_s => ((0.5 * lead_s).max(LEAD_FLOOR_S), Answer::OnTime),
        (true, false) => (lead_s, Answer::OnTime),
    }
}

/// A measured state (takeoff-relative) carried from now to the switch: the vehicle's offset
/// from the flown reference, in position and velocity, closes over the lead as the controller's
/// loop closes it (`error_after`), while that reference moves from `now_ref` to `at_ref`; its
/// acceleration is the reference's there. Carrying the whole offset instead started the new
/// plan where the vehicle no longer was, and that step asked for the next replan.
pub fn carried_to_switch(
    measured: &EndState,
    now_ref: &crate::control::position::Reference,
    at_ref: &crate::control::position::Reference,
    gains: &crate::control::position::ControlGains,
    lead_s: f64,
) -> EndState {
    let (e, de) = crate::control::position::error_after(
        gains,
        measured.p - now_ref.position,
        measured.v - now_ref.velocity,
        lead_s,
    );
    EndState {
        p: at_ref.position + e,
        v: at_ref.velocity + de,
        a: at_ref.acceleration,
    }
}

/// Add a plan to the plots' history, keeping at most `HISTORY_MAX`: the first `keep_first`
/// (each leg's first plan) stay, the oldest replan goes.
pub fn push_bounded(history: &mut Vec<Vec<V3>>, plan: Vec<V3>, keep_first: usize) {
    history.push(plan);
    if history.len() > HISTORY_MAX {
        history.remove(keep_first.min(HISTORY_MAX / 2));
    }
}

impl Runtime {
    /// One look at the replanner: take an answer if there is one, ask if needed.
    pub fn replan_step(&mut self) {
        self.take_replan();
        self.ask_replan();
    }

    fn take_replan(&mut self) {
        let Some(res) = self.replanner.as_mut().and_then(|r| r.poll()) else {
            return;
        };
        self.replan_ms.push(res.took_ms);
        let Some((tr, t0, takeoff)) = self.mission.clone() else {
            return;
        };
        let rel = self.vehicle_t - t0;
        let r = &res.request;
        let planned = match res.planned {
            Ok(p) => p,
            Err(e) => {
                self.summary.plan_failures += 1;
                tracing::warn!("replan of leg {} failed, keeping the current plan: {e}", r.leg);
                return;
            }
        };
        let spare_s = r.t_switch - rel;
        let (lead, answer) = lead_after(self.replan_lead_s, r.whole_leg, spare_s);
        self.replan_lead_s = lead;
        match answer {
            Answer::OnTime => {}
            Answer::LegStarted => {
                // The switch was the leg's start, not the lead: nothing failed, and the next
                // ask replans the leg mid-way.
                tracing::info!(
                    "replan of leg {} came after the leg started; asking again mid-leg",
                    r.leg
                );
                return;
            }
            Answer::Late => {
                self.summary.plan_failures += 1;
                tracing::warn!(
                    "replan of leg {} came {:.2} s late; lead now {:.1} s",
                    r.leg,
                    -spare_s,
                    self.replan_lead_s
                );
                return;
            }
        }
        let Some(route) = self.route.as_mut() else { return };
        let Some(leg) = route.legs.get(r.leg) else { return };
        // Hysteresis: the candidate must be cheaper by the margin under the new wind's risk, or
        // the flown plan must have become unsafe (nearer than the vehicle's radius: infinite
        // cost), or no longer be followed (a plan from the measured state).
        let margin = self.opts.config.planner.switch_margin;
        let keep = res.current_cost.is_finite() && res.candidate_cost >= res.current_cost * (1.0 - margin);
        if keep && !r.from_measured {
            tracing::info!(
                "replan of leg {} kept the flown plan: {:.1} cells against {:.1} (margin {:.0} %)",
                r.leg,
                res.candidate_cost,
                res.current_cost,
                margin * 100.0
            );
            if let Some(l) = route.legs.get_mut(r.leg) {
                // The flown plan is good for this wind too: do not ask again until it moves.
                l.planned.wind = r.wind;
            }
            return;
        }
        let new = route.respliced(&tr, r.leg, r.t_switch, &planned, self.origin);
        // Later legs start earlier or later by the change in this leg's end time.
        let old_end = self.leg_starts.get(r.leg).copied().unwrap_or(0.0) + leg.planned.plan.duration;
        let shift = r.t_switch + planned.plan.duration - old_end;
        for s in self.leg_starts.iter_mut().skip(r.leg + 1) {
            *s += shift;
        }
        if r.t_switch > self.leg_starts.get(r.leg).copied().unwrap_or(f64::INFINITY) {
            // Mid-leg: the leg now "starts" where the new plan does, so its duration stays the plan's.
            self.leg_starts[r.leg] = r.t_switch;
        }
        let first_plans = route.legs.len();
        push_bounded(
            &mut route.history,
            planned.plan.samples.iter().map(|s| s.p).collect(),
            first_plans,
        );
        route.legs[r.leg].planned = planned;
        self.mission = Some((new, t0, takeoff));
        self.last_switch_t = r.t_switch;
        self.summary.replans += 1;
        let p = &route.legs[r.leg].planned.plan;
        tracing::info!(
            "leg {} replanned{} for wind ({:.1}, {:.1}) m/s in {:.0} ms, from mission t = {:.1} s: {:.1} s, \
             max |a - F_w/m| {:.2} m/s^2 (soft), max thrust acceleration {:.2} m/s^2 at {:.1} deg tilt (hard limit)",
            r.leg,
            if r.from_measured {
                " from the measured state"
            } else {
                ""
            },
            r.wind.x,
            r.wind.y,
            res.took_ms,
            r.t_switch,
            p.duration,
            p.max_ctrl_acc,
            p.max_thrust_acc,
            p.max_tilt_deg
        );
    }

    /// The controller's thrust limit (weights), the hover throttle configured or reported: what
    /// a replan may plan with.
    fn thrust_limit_weights(&self) -> f64 {
        let max = self.opts.config.control.thrust_max_weights;
        crate::control::position::thrust_limit_weights(max, self.step.hover_throttle())
    }

    fn ask_replan(&mut self) {
        let cfg = &self.opts.config.planner;
        if !self.observing() || self.vehicle_t - self.last_replan_ask_t < 1.0 / cfg.replan_hz {
            return;
        }
        let (Some(route), Some((tr, t0, _))) = (self.route.as_ref(), self.mission.as_ref()) else {
            return;
        };
        if self.replanner.as_ref().is_none_or(|r| r.busy) {
            return;
        }
        let rel = self.vehicle_t - t0;
        let at = rel + self.replan_lead_s;
        // The leg running at `at`, or the next one to start.
        let Some(k) = (0..route.legs.len()).find(|&k| {
            let start = self.leg_starts.get(k).copied().unwrap_or(f64::INFINITY);
            at < start + route.legs[k].planned.plan.duration
        }) else {
            return;
        };
        let leg = &route.legs[k];
        let start_t = self.leg_starts.get(k).copied().unwrap_or(f64::INFINITY);
        let off = (self.wind_estimate - leg.planned.wind).xy().norm() >= cfg.replan_wind_change_m_s;
        if !off {
            self.wind_moved_since = None;
        } else if self.wind_moved_since.is_none() {
            self.wind_moved_since = Some(self.vehicle_t);
        }
        let wind_moved = self.wind_moved_since.is_some_and(|t| self.vehicle_t - t >= WIND_HOLD_S);
        let running = at > start_t;
        // Lost: tracking too poor, or the vehicle nearer an obstacle than the grid's inflation
        // (the plan in use no longer keeps it safe): replan from where it really is.
        let too_close = self.clearance < cfg.vehicle_radius_m + cfg.margin_m / 2.0;
        let settled = rel >= self.last_switch_t + REPLAN_SETTLE_S;
        let lost = running && settled && (self.tracking_error > cfg.replan_tracking_error_m || too_close);
        if !(wind_moved || lost) {
            return;
        }
        let at = route.snap(k, start_t, at);
        let from_measured = lost && running;
        let (t_switch, start) = if !running {
            (start_t, EndState::rest(leg.from))
        } else if lost {
            // Where the vehicle will be at the switch, not where it is now: the answer takes
            // over `lead` later, and meanwhile the vehicle flies on with the flown reference.
            // Both references takeoff-relative, as the measured state is.
            let relative = |mut r: crate::control::position::Reference| {
                r.position -= self.origin;
                r
            };
            let (now_ref, at_ref) = (relative(tr.sample(rel)), relative(tr.sample(at)));
            let gains = &self.opts.config.control;
            (
                at,
                carried_to_switch(&self.measured_relative(), &now_ref, &at_ref, gains, at - rel),
            )
        } else {
            let r = tr.sample(at);
            (
                at,
                EndState {
                    p: r.position - self.origin,
                    v: r.velocity,
                    a: r.acceleration,
                },
            )
        };
        if (start.p - leg.goal).norm() < ARRIVED_M {
            // The switch falls where the leg ends: nothing is left to plan (the planner would
            // refuse a start at its goal, and warn).
            return;
        }
        // The rest of the flown plan from the switch, takeoff-relative, every 5 cm or so.
        let end = start_t + leg.planned.plan.duration;
        let steps = ((end - t_switch) / 0.02).ceil().max(1.0) as usize;
        let current = (0..=steps)
            .map(|i| {
                tr.sample(t_switch + (end - t_switch) * i as f64 / steps as f64)
                    .position
                    - self.origin
            })
            .collect();
        let request = ReplanRequest {
            leg: k,
            t_switch,
            start,
            goal: leg.goal,
            wind: V3::new(self.wind_estimate.x, self.wind_estimate.y, 0.0),
            current,
            from_measured,
            tube_m: self.tube.p99_m().map_or(cfg.initial_tube_m(), |p| cfg.tube_for(p)),
            speed_hint: Some(leg.planned.plan.stats.v_nom),
            whole_leg: !running,
            thrust_limit_weights: self.thrust_limit_weights(),
        };
        if let Some(r) = self.replanner.as_mut()
            && r.request(request)
        {
            self.last_replan_ask_t = self.vehicle_t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CompanionConfig;
    use crate::flight::mission::Mission;
    use crate::flight::summary::FlyOptions;
    use wind_common::config_file::parse_toml;

    /// The forest with exact-state clearances (no tube), where the still-air route threads the
    /// trees and a wind moves it round their lee side.
    fn forest_runtime() -> Runtime {
        let mut config = CompanionConfig::bundled();
        config.planner = CompanionConfig::paper().planner;
        let opts = FlyOptions {
            connect: "udpin:127.0.0.1:9".into(),
            autopilot: None,
            config,
            mission: Mission::from_toml("forest.toml", include_str!("../../config/missions/forest.toml")).unwrap(),
            arm: true,
            linger_after_fault_s: 1.0,
            heartbeat_wait_s: 1.0,
            progress: false,
            world: Some(parse_toml("forest.toml", include_str!("../../config/worlds/forest.toml")).unwrap()),
            record: None,
            track_with_autopilot: false,
            lockstep: false,
        };
        let mut rt = Runtime::new(opts).unwrap();
        let route = rt.route.clone().unwrap();
        let (tr, takeoff, starts) = route.flight(&rt.opts.mission, V3::zeros(), 0.0);
        rt.mission = Some((tr, 0.0, takeoff));
        rt.vehicle_t = starts[0] + 1.0; // a second into the leg
        rt.leg_starts = starts;
        rt.start_observer();
        rt
    }

    fn settle(rt: &mut Runtime) {
        for _ in 0..500 {
            if !rt.replanner.as_ref().is_some_and(|r| r.busy) {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
            rt.take_replan();
        }
        panic!("the replanner did not answer in 5 s");
    }

    #[test]
    fn nothing_to_replan_in_steady_conditions() {
        let mut rt = forest_runtime();
        rt.replan_step();
        assert!(!rt.replanner.as_ref().unwrap().busy, "no trigger, no request");
        assert_eq!(rt.summary.replans, 0);
    }

    #[test]
    fn too_close_to_a_tree_replans_from_the_measured_state_whatever_the_cost() {
        let mut rt = forest_runtime();
        rt.clearance = 0.3; // under the 0.35 m radius + half the 0.3 m margin
        // Measured 10 cm east of the reference, at its speed.
        let r = rt.mission.as_ref().unwrap().0.sample(rt.vehicle_t);
        rt.last_pv = Some((r.position + V3::new(0.0, 0.1, 0.0), r.velocity));
        rt.replan_step();
        assert!(rt.replanner.as_ref().unwrap().busy, "a request is in flight");
        settle(&mut rt);
        assert_eq!(
            (rt.summary.replans, rt.summary.plan_failures),
            (1, 0),
            "{:?}",
            rt.summary
        );
    }

    #[test]
    fn a_wind_change_before_the_leg_replaces_it_and_a_small_one_does_not_ask() {
        let mut rt = forest_runtime();
        rt.vehicle_t = rt.leg_starts[0] - 3.0; // hovering before the leg
        rt.wind_estimate = V3::new(0.0, 0.6, 0.0);
        rt.replan_step();
        assert!(
            !rt.replanner.as_ref().unwrap().busy,
            "0.6 m/s is under the 1 m/s threshold"
        );
        rt.wind_estimate = V3::new(0.0, 6.0, 0.0);
        rt.replan_step();
        assert!(
            !rt.replanner.as_ref().unwrap().busy,
            "the wind must stand off the plan's for {WIND_HOLD_S} s first"
        );
        rt.vehicle_t += WIND_HOLD_S;
        rt.replan_step();
        settle(&mut rt);
        assert_eq!(rt.summary.replans, 1, "{:?}", rt.summary);
        let leg = &rt.route.as_ref().unwrap().legs[0];
        assert_eq!(leg.planned.wind, V3::new(0.0, 6.0, 0.0));
        // Round the lee (east) side of the forest now.
        assert!(leg.planned.plan.samples.iter().any(|s| s.p.y > 2.9));
    }

    #[test]
    fn the_lead_doubles_when_late_and_comes_back_when_answers_have_room() {
        let (l, a) = lead_after(1.0, false, -0.2);
        assert_eq!((l, a), (2.0, Answer::Late));
        let (l, _) = lead_after(l, false, -0.1);
        assert_eq!(l, 4.0);
        assert_eq!(lead_after(6.0, false, -1.0).0, LEAD_MAX_S);
        // On time with 3 of 4 s to spare: halves; with 1 of 4 s: stays; never under the floor.
        assert_eq!(lead_after(4.0, false, 3.0), (2.0, Answer::OnTime));
        assert_eq!(lead_after(4.0, false, 1.0), (4.0, Answer::OnTime));
        assert_eq!(lead_after(1.0, false, 0.9).0, LEAD_FLOOR_S);
        // A leg that started before its whole replacement came is no failure and moves nothing.
        assert_eq!(lead_after(2.0, true, -0.5), (2.0, Answer::LegStarted));
    }

    #[test]
    fn the_history_is_bounded_and_keeps_the_legs_first_plans() {
        let mut h: Vec<Vec<V3>> = (0..3).map(|k| vec![V3::new(k as f64, 0.0, 0.0)]).collect();
        for k in 0..1000 {
            push_bounded(&mut h, vec![V3::new(100.0 + k as f64, 0.0, 0.0)], 3);
        }
        assert_eq!(h.len(), HISTORY_MAX);
        assert_eq!((h[0][0].x, h[2][0].x), (0.0, 2.0));
        assert_eq!(h[HISTORY_MAX - 1][0].x, 1099.0);
        assert_eq!(h[3][0].x, 1100.0 - (HISTORY_MAX - 3) as f64);
    }

    #[test]
    fn a_replan_from_the_measured_state_starts_where_the_vehicle_will_be_at_the_switch() {
        use crate::control::position::Reference;
        // 1 m east of a reference that flies north at 2 m/s; the switch is 1 s ahead.
        let at = |t: f64| Reference {
            position: V3::new(2.0 * t, 0.0, -2.0),
            velocity: V3::new(2.0, 0.0, 0.0),
            ..Default::default()
        };
        let measured = EndState {
            p: V3::new(0.0, 1.0, -2.0),
            v: V3::new(1.5, 0.0, 0.0),
            a: V3::zeros(),
        };
        let gains = crate::control::position::ControlGains::default();
        let s = carried_to_switch(&measured, &at(0.0), &at(1.0), &gains, 1.0);
        // 2 m further north, with what is left of the offset after 1 s of the controller
        // closing it (default gains: e(1) = exp(-1.5) (cos 1.5 + sin 1.5) of a still offset,
        // 22 %): where the vehicle is then. Not 2 m behind it (starting from now's measurement),
        // nor the whole 1 m east (the offset kept, which stepped the reference by what the
        // vehicle had meanwhile flown out of).
        let (e, de) =
            crate::control::position::error_after(&gains, V3::new(0.0, 1.0, 0.0), V3::new(-0.5, 0.0, 0.0), 1.0);
        assert!((s.p - (V3::new(2.0, 0.0, -2.0) + e)).norm() < 1e-12);
        assert!((s.v - (V3::new(2.0, 0.0, 0.0) + de)).norm() < 1e-12);
        assert!((0.2..0.25).contains(&e.y), "east offset left {}", e.y);
        assert!(
            e.x.abs() < 0.2 && de.x.abs() < 0.5,
            "the slow 0.5 m/s closes too: {e} {de}"
        );
    }
}
