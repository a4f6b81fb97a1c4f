//! When the vehicle is in the air as far as the wind observer is concerned: from the takeoff's
//! end to the first sign of touchdown. On the ground the observer would take the ground's support
//! for a wind force, and its feed-forward would cut the thrust that was to lift the vehicle off.
//! Started at 0.2 m up (on the estimate, after the liftoff's floor) it cut the drift in the first
//! 0.5 m of a climb in 8 m/s from a median 0.86 to 0.78 m (16 lockstep flights, `gps`): too little
//! for the risk of a fast observer's start transient (12 m/s read in 8) a few dm above the ground.

use super::engage::Streaming;
use super::runtime::Runtime;
use crate::control::step::ObserverChange;
use crate::estimation::state::VehicleState;
use crate::link::{self, messages};

impl Runtime {
    /// The observer runs once airborne: from the end of the takeoff until the vehicle touches
    /// down. Each start (with its prior) and stop goes on the wire as a DEBUG_VECT, so that a
    /// replay of the recording runs the observer over exactly the same samples.
    pub(super) fn gate_observer(&mut self, s: &VehicleState, streaming: Streaming, link: &link::Link) {
        let airborne = match (&self.mission, streaming) {
            (Some((_, t0, takeoff)), Streaming::Mission) => s.t - t0 >= *takeoff,
            // Off at the first sign of touchdown, and not back on in this landing: a fast observer
            // takes the ground's push for wind, and evidence that comes and goes on the ground
            // had restarted it there (5 m/s of wind error on one seed).
            (_, Streaming::Land) => !self.touch_seen,
            _ => false,
        };
        match self.step.set_airborne(airborne) {
            Some(ObserverChange::Started(prior)) => link.send(messages::observer_marker(s.t, Some(&prior))),
            Some(ObserverChange::Stopped) => link.send(messages::observer_marker(s.t, None)),
            None => {}
        }
    }
}
