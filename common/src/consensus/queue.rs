//! Whom a vehicle can be served after: the max-wait rule's key.
//!
//! The max-wait rule serves overdue vehicles longest waiting first, by the
//! time each entered the network. A vehicle that turned into a road joins
//! its queue behind vehicles that may have entered later, and it cannot
//! reach its line before they have passed it. Ordered by its own entry
//! alone, it came first at a zone where a vehicle of another road had to
//! wait for it, while the vehicles ahead of it waited for that very
//! vehicle at a zone of their own: a cycle of eight vehicles across two
//! junctions of `load/grid-4x4`, standing for good.

use super::{Ahead, Observed, BRAKING_MPS2, STANDING_MPS};
use crate::run::RunRoad;
use crate::Params;

/// Sets every vehicle's [`Observed::ahead`] for decisions at time `t`
/// (s): other vehicles ahead of it on its path ([`RunRoad::gap_ahead`]),
/// each with its front as a route distance on this one's route, when it
/// entered the network, its route and whether it stands. Every agent
/// computes it from the same beacons and the same road, so alike.
///
/// The max-wait rule reads every one, and nobody is overdue before its own
/// entry is `max_wait_s` old; until someone's is, only the standing ones
/// are searched for (what [`super::decide_at`] leaves a vehicle out of a
/// zone's order for), which in moving traffic is few.
pub fn set_ahead(observed: &mut [Observed], road: &RunRoad, t: f64, params: &Params) {
    let all = observed
        .iter()
        .any(|o| t - o.entered_at >= params.max_wait_s);
    let length_m = params.length_m;
    let ahead: Vec<(Vec<Ahead>, Vec<Ahead>)> = observed
        .iter()
        .map(|o| {
            let (mut queued, mut braking_ahead) = (Vec::new(), Vec::new());
            for q in observed.iter().filter(|q| q.id != o.id) {
                let standing = q.v < STANDING_MPS;
                let brakes = !standing && q.a <= -BRAKING_MPS2;
                let queue = all || standing;
                if !queue && !brakes {
                    continue;
                }
                let Some(gap) = road.gap_ahead(o.route, o.s, q.route, q.s, length_m) else {
                    continue;
                };
                let front_m = o.s + gap + length_m;
                // where it comes to rest at its present braking
                let stop_m = match (standing, brakes) {
                    (true, _) => front_m,
                    (false, true) => front_m + q.v * q.v / (2.0 * -q.a),
                    (false, false) => f64::INFINITY,
                };
                let a = Ahead {
                    front_m,
                    entered_at: q.entered_at,
                    route: q.route,
                    standing,
                    stop_m,
                };
                if queue {
                    queued.push(a);
                } else {
                    braking_ahead.push(a);
                }
            }
            (queued, braking_ahead)
        })
        .collect();
    for (o, (a, b)) in observed.iter_mut().zip(ahead) {
        o.ahead = a;
        o.braking_ahead = b;
    }
}

/// When `o` can be served at the earliest, for the max-wait rule at a
/// zone whose stop line is at route distance `line` on its route: the
/// latest entry among it and the vehicles queued ahead of it whose fronts
/// are still before that line.
pub(super) fn served_after(o: &Observed, line: f64) -> f64 {
    o.ahead
        .iter()
        .filter(|a| a.front_m < line)
        .map(|a| a.entered_at)
        .fold(o.entered_at, f64::max)
}
