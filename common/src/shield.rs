//! The safety shield: when a vehicle may give up its last chance to stop.
//!
//! The consensus decides *who goes first*; the shield makes sure that a
//! wrong or stale decision costs time, never separation. It is independent
//! of the order and needs no agreement.
//!
//! A vehicle is **stoppable** at a conflict zone while it can still brake,
//! at `b_max`, to rest at least [`STOP_MARGIN_M`] before the zone's *stop
//! line*. The line is the zone's entry on the vehicle's route, or, when the
//! zone is chained to earlier ones (too little room to wait between them,
//! [`crate::run::PARK_ROOM_M`]), the entry of the chain's first zone: a
//! vehicle that must not enter a later zone of a chain has to wait before
//! the first, never inside one. Every process derives the lines from the
//! geometry alone ([`crate::run::RunRoad`]), so each vehicle judges the
//! others against the same lines they judge themselves by. Braking at
//! `b_max` keeps a stoppable vehicle stoppable, so stoppability is a state
//! the vehicle can hold as long as it likes; once lost, it never comes back
//! until the vehicle has left the zone (the predicate is monotone in
//! position and speed, and speed never goes negative).
//!
//! **The rule** ([`may_commit`]), applied at every zone still ahead on the
//! route, not only the next: a vehicle may make a move that leaves it
//! unstoppable at a zone only if every vehicle of another class there
//! (another file into the point; vehicles of one's own file are kept apart
//! by car-following) is either *proven out* (its rear was seen past its
//! exit) or *proven stoppable at that same moment* — still stoppable after
//! accelerating at `a_max` for every tick since its last beacon was
//! stamped, however old that beacon is.
//!
//! Why this keeps two conflicting vehicles out of the zone at the same time:
//! suppose `i` becomes unstoppable at tick `k + 1`. Then `i` proved `j`
//! stoppable at `k + 1`. Conversely `j`, deciding at tick `k` or later from
//! any beacon of `i` stamped `≤ k`, cannot prove `i` stoppable at `k + 1`
//! or later (it is not, and the proof is sound), so `j` keeps itself
//! stoppable — until it sees `i`'s rear past the zone. A lost, late or
//! duplicated beacon only makes the proofs harder: it costs time. A vehicle
//! that hears nothing at all (not even its own beacon echoed back) is
//! *blind* and does not commit either, which is what keeps a partitioned
//! vehicle — invisible to the others — out of the zone. The argument is per
//! zone; holding a vehicle stoppable at several zones at once is the least
//! of the accelerations each one allows, and each hold keeps its own zone's
//! invariant.
//!
//! Where a held vehicle stops: before the stop line, so outside every
//! zone, since zones it could not stop between are one chain. After a zone
//! it has crossed, the next one's line is at least
//! [`crate::run::PARK_ROOM_M`] past the point where its rear leaves, so
//! resting [`STANDOFF_M`] before that line leaves the zone behind clear.
//! (Car-following can still stop a vehicle inside a zone, behind a vehicle
//! that stopped ahead of it on its path: that costs the others time, since
//! a vehicle inside a zone is neither out nor stoppable, never separation.)
//!
//! What the shield does not cover: a vehicle nobody has ever heard (every
//! one of its beacons lost since it appeared). Vehicles appear at the arm
//! entrance, many ticks from being able to commit, and are subscribed to
//! before they appear; the residual risk is the probability that all of
//! those beacons are lost.

use crate::dynamics::{step, VehicleState};
use crate::Params;

/// How far before the zone entry (m) a stoppable vehicle can come to rest.
pub const STOP_MARGIN_M: f64 = 0.2;

/// Where (m before the zone entry) a vehicle the shield holds back waits.
/// From rest there, a vehicle needs about 0.028·n² m to lose stoppability
/// in `n` ticks of full acceleration (0.1 s ticks), so the others can prove
/// it stoppable from beacons up to about 8 ticks old: two vehicles held
/// at their lines never block each other for good.
pub const STANDOFF_M: f64 = 2.0;

/// Whether a vehicle `x` m before the zone entry at `v` m/s can still stop
/// [`STOP_MARGIN_M`] before it at `b_max` — or is at rest before it.
pub fn stoppable(x: f64, v: f64, p: &Params) -> bool {
    if v <= 0.0 {
        return x > 0.0;
    }
    x - STOP_MARGIN_M > 0.0 && v * v / (2.0 * p.b_max_mps2) < x - STOP_MARGIN_M
}

/// Where (m before the stop line) a held vehicle that can no longer make
/// the [`STANDOFF_M`] comes to rest, if it still can: far enough back that
/// the others can prove it stoppable from a beacon two ticks old (from rest
/// it would need to be within about 0.31 m of its line to be unprovable).
/// Two vehicles of different classes at rest nearer their lines than that
/// can never prove each other stoppable and would block each other for
/// good.
pub const PROVABLE_REST_M: f64 = 0.5;

/// [`hold`], aiming at [`STANDOFF_M`] before the line while that is still
/// possible, then at [`PROVABLE_REST_M`] before it, and at the line itself
/// after.
pub fn hold_back(x: f64, v: f64, u: f64, p: &Params) -> Option<f64> {
    [STANDOFF_M, PROVABLE_REST_M]
        .into_iter()
        .map(|rest| x - (rest - STOP_MARGIN_M))
        .find(|&back| stoppable(back, v, p))
        .map_or_else(|| hold(x, v, u, p), |back| hold(back, v, u, p))
}

/// The furthest a vehicle can be after `ticks` ticks from `(s, v)`: full
/// acceleration, exactly as the world integrates it.
pub fn fastest(s: f64, v: f64, ticks: u64, p: &Params) -> (f64, f64) {
    let mut st = VehicleState { s, v, a: 0.0 };
    for _ in 0..ticks {
        st = step(st, p.a_max_mps2, p.tick_s, p);
    }
    (st.s, st.v)
}

/// Another vehicle at the zone, as last heard.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seen {
    /// Its stop line for the zone (m of route distance on its route): the
    /// entry of the first zone of the chain this one belongs to there
    /// ([`crate::consensus::Member::line`]).
    pub line_m: f64,
    /// Where its rear has left the zone (m of route distance on its route).
    pub exit_m: f64,
    /// Its front's route distance (m) when its last beacon was stamped.
    pub s: f64,
    /// Its speed then (m/s).
    pub v: f64,
    /// Ticks from that stamp to the moment being judged.
    pub ticks: u64,
}

impl Seen {
    /// Its rear was past the zone: it will never occupy it again.
    pub fn out(&self, p: &Params) -> bool {
        self.s - p.length_m >= self.exit_m
    }

    /// However it drove since, it is still stoppable at the judged moment.
    pub fn proven_stoppable(&self, p: &Params) -> bool {
        let (s, v) = fastest(self.s, self.v, self.ticks, p);
        stoppable(self.line_m - s, v, p)
    }
}

/// Whether a vehicle may become unstoppable, given the vehicles on the
/// other routes through the zone (see the module documentation).
pub fn may_commit(others: &[Seen], blind: bool, p: &Params) -> bool {
    !blind && others.iter().all(|o| o.out(p) || o.proven_stoppable(p))
}

/// The largest acceleration `≤ u` that leaves a vehicle `x` m before the
/// zone entry at `v` m/s stoppable after one tick. `None` if it is not
/// stoppable now (then nothing can make it so).
pub fn hold(x: f64, v: f64, u: f64, p: &Params) -> Option<f64> {
    if !stoppable(x, v, p) {
        return None;
    }
    // A hair stricter than `stoppable`, so that rounding in the next
    // ticks' full braking (which keeps the slack exactly, in reals) cannot
    // tip the vehicle over.
    let after = |a: f64| {
        let st = step(VehicleState { s: 0.0, v, a: 0.0 }, a, p.tick_s, p);
        stoppable(x - st.s - 1e-9, st.v, p)
    };
    let u = u.clamp(-p.b_max_mps2, p.a_max_mps2);
    if after(u) {
        return Some(u);
    }
    // `after` is monotone in the acceleration; full braking always works.
    let (mut lo, mut hi) = (-p.b_max_mps2, u);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if after(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Where a vehicle `x` m before its line at `v` m/s, held back every
    /// tick while it would rather accelerate, ends up: `(x, v)` after `ticks`.
    fn held(mut x: f64, mut v: f64, ticks: usize, p: &Params) -> (f64, f64) {
        for _ in 0..ticks {
            let a = hold_back(x, v, p.a_max_mps2, p).unwrap();
            let st = step(VehicleState { s: 0.0, v, a: 0.0 }, a, p.tick_s, p);
            x -= st.s;
            v = st.v;
        }
        (x, v)
    }

    #[test]
    fn a_held_vehicle_waits_at_the_standoff() {
        let p = Params::default();
        let (x, v) = held(30.0, 5.0, 200, &p);
        assert!(v < 1e-6, "{v}");
        assert!(x > STANDOFF_M - 0.01 && x < STANDOFF_M + 0.05, "{x}");
        // and there, fresh beacons prove it stoppable
        let seen = Seen {
            line_m: x,
            exit_m: x + 2.0 * p.zone_half_m,
            s: 0.0,
            v,
            ticks: 2,
        };
        assert!(seen.proven_stoppable(&p));
    }

    #[test]
    fn a_stopped_car_at_the_line_does_not_block_the_other_road() {
        let p = Params::default();
        // 1 m before the entry, at rest, beacon two ticks old
        let j = Seen {
            line_m: 20.0 - p.zone_half_m,
            exit_m: 20.0 + p.zone_half_m,
            s: 20.0 - p.zone_half_m - 1.0,
            v: 0.0,
            ticks: 2,
        };
        assert!(j.proven_stoppable(&p));
        assert!(may_commit(&[j], false, &p));
        assert!(!may_commit(&[j], true, &p), "a blind vehicle never commits");
        // the same car, heard long ago, could be anywhere by now
        let stale = Seen { ticks: 40, ..j };
        assert!(!may_commit(&[stale], false, &p));
        // one that has left the zone never blocks again
        let gone = Seen {
            s: 20.0 + p.zone_half_m + p.length_m,
            ticks: 1000,
            ..j
        };
        assert!(may_commit(&[gone], false, &p));
    }

    #[test]
    fn a_vehicle_held_late_still_rests_where_it_can_be_proven_stoppable() {
        let p = Params::default();
        // too fast to make the standoff, not too fast to stop 0.5 m back
        assert!(!stoppable(2.4 - (STANDOFF_M - STOP_MARGIN_M), 3.0, &p));
        let (x, v) = held(2.4, 3.0, 100, &p);
        assert!(v < 1e-6, "{v}");
        assert!(
            (PROVABLE_REST_M - 0.01..PROVABLE_REST_M + 0.05).contains(&x),
            "{x}"
        );
        let seen = Seen {
            line_m: x,
            exit_m: x + 10.0,
            s: 0.0,
            v,
            ticks: 2,
        };
        assert!(seen.proven_stoppable(&p));
        // at the line itself it could not be
        let at_line = Seen {
            line_m: 0.25,
            ..seen
        };
        assert!(!at_line.proven_stoppable(&p));
    }

    proptest! {
        /// Holding keeps a stoppable vehicle stoppable, tick after tick.
        #[test]
        fn hold_keeps_the_vehicle_stoppable(x in 0.3f64..60.0, v in 0.0f64..8.0, u in -6.0f64..3.5) {
            let p = Params::default();
            prop_assume!(stoppable(x, v, &p));
            let (mut x, mut v) = (x, v);
            for _ in 0..100 {
                let a = hold(x, v, u, &p).unwrap();
                prop_assert!(a <= u.max(-p.b_max_mps2) + 1e-12);
                let st = step(VehicleState { s: 0.0, v, a: 0.0 }, a, p.tick_s, &p);
                x -= st.s;
                v = st.v;
                prop_assert!(stoppable(x, v, &p), "x={x} v={v}");
            }
        }

        /// The soundness the rule rests on: a vehicle proven stoppable
        /// `n` ticks ahead is stoppable after any commands in those ticks.
        #[test]
        fn proven_stoppable_is_sound(
            x in 0.0f64..40.0, v in 0.0f64..8.0,
            us in prop::collection::vec(-6.0f64..3.5, 1..30),
        ) {
            let p = Params::default();
            let seen = Seen { line_m: x, exit_m: x + 2.0 * p.zone_half_m, s: 0.0, v, ticks: us.len() as u64 };
            if seen.proven_stoppable(&p) {
                let mut st = VehicleState { s: 0.0, v, a: 0.0 };
                for &u in &us {
                    st = step(st, u, p.tick_s, &p);
                }
                prop_assert!(stoppable(x - st.s, st.v, &p));
            }
        }
    }
}
