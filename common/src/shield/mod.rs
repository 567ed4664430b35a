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
use crate::turns::Turns;
use crate::wire::Lead;
use crate::Params;

/// How far before the zone entry (m) a stoppable vehicle can come to rest.
pub const STOP_MARGIN_M: f64 = 0.2;

/// Where (m before the zone entry) a vehicle the shield holds back waits.
/// From rest there, a vehicle needs about 0.028·n² m to lose stoppability
/// in `n` ticks of full acceleration (0.1 s ticks), so the others can prove
/// it stoppable from beacons up to about 8 ticks old: two vehicles held
/// at their lines never block each other for good.
pub const STANDOFF_M: f64 = 2.0;

/// Below this speed (m/s) a vehicle counts as at rest for [`stoppable`]:
/// it stops within `v²/(2·b_max)` (under 0.1 µm), so it needs no
/// [`STOP_MARGIN_M`]. A hold approaches its mark asymptotically and leaves
/// a vehicle "stopped" at speeds such as 3·10⁻⁹ m/s that never reach 0;
/// judged as moving, one left so within the margin of its line — bound
/// there, 0.15 m back — was unprovable to everyone, even outside its turn,
/// and froze a junction of `scenarios/grid.toml` for good.
pub const REST_MPS: f64 = 1e-3;

/// Whether a vehicle `x` m before the zone entry at `v` m/s can still stop
/// [`STOP_MARGIN_M`] before it at `b_max` — or is at rest before it (below
/// [`REST_MPS`], able to stop before it at all). Monotone: stoppable at
/// `(x, v)`, it is at any `x' ≥ x` and `v' ≤ v`.
pub fn stoppable(x: f64, v: f64, p: &Params) -> bool {
    with_margin(x, v, p) || at_rest_before(x, v, REST_MPS, p)
}

/// Whether a vehicle can stop [`STOP_MARGIN_M`] before the zone entry:
/// what every vehicle not at rest must keep.
fn with_margin(x: f64, v: f64, p: &Params) -> bool {
    x - STOP_MARGIN_M > 0.0 && v * v / (2.0 * p.b_max_mps2) < x - STOP_MARGIN_M
}

/// Whether a vehicle `x` m before the zone entry is at rest before it: at
/// `v` no faster than `rest` m/s, and able to stop before it.
fn at_rest_before(x: f64, v: f64, rest: f64, p: &Params) -> bool {
    v <= rest && x > 0.0 && v * v / (2.0 * p.b_max_mps2) < x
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
    /// Whether its beacons show it bound by its turn at this zone's line
    /// ([`crate::turns`]) from the stamp on, and its colour there.
    pub bound: Option<Bound>,
    /// Its place in its route's queue: its route and when it entered the
    /// network. Vehicles of one route enter one after the other and never
    /// overtake (car-following on the range sensor), so the one that
    /// entered earlier is ahead; `None` when not known.
    pub queue: Option<(usize, f64)>,
}

/// A vehicle bound by its turn at a zone, as its beacons show it: it stood
/// still for [`crate::turns::BIND_TICKS`] before the zone's line, which was
/// the next on its route, by the stamp of the beacon judged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bound {
    /// Its turn colour at the zone.
    pub colour: usize,
    /// The stamp of the beacon judged.
    pub stamp: u64,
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

    /// Bound by its turn, stoppable at the stamp, and with no tick of its
    /// turn from the stamp to the judged moment: it is still stoppable
    /// then, however old the beacon ([`crate::turns`], "The proof it
    /// adds").
    pub fn proven_by_turn(&self, turns: &Turns, p: &Params) -> bool {
        self.bound.is_some_and(|b| {
            stoppable(self.line_m - self.s, self.v, p)
                && !turns.any_turn(b.stamp, b.stamp + self.ticks, b.colour)
        })
    }

    /// Proven out, or proven stoppable by either proof.
    pub fn proven(&self, turns: &Turns, p: &Params) -> bool {
        self.out(p) || self.proven_stoppable(p) || self.proven_by_turn(turns, p)
    }
}

/// A vehicle proven stoppable before a stop line of its own at the judged
/// moment (by its beacons, flat out since, or by its turn there): whoever
/// follows it in one file is stoppable behind it ([`proofs`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leader {
    /// Its route.
    pub route: usize,
    /// When it entered the network (its place in its entry lane's queue).
    pub entered: f64,
    /// The nearest stop line ahead of it (m of route distance) before
    /// which it is proven stoppable.
    pub line_m: f64,
}

/// Which of `others` are proven out or stoppable: by their own beacons
/// ([`Seen::proven`]), or as followers — behind a vehicle of their own
/// file that is proven stoppable before a line no further on than their
/// own. A follower keeps itself able to stop behind the point where the
/// vehicle ahead would stop at `b_max` (car-following on the range
/// sensor, which sees every vehicle of its file within
/// [`crate::wire::LEAD_RANGE_M`], far more than any stopping distance), and
/// that point, down the file, is behind where the leader would stop:
/// before the leader's line, so before the follower's own. So the follower
/// is stoppable whenever its leader is. The leaders are two kinds:
///
/// - one of `others` on the follower's own route, proven at this zone (its
///   line is the follower's line);
/// - one of `leaders`, entered before it on a route that keeps one file
///   with the follower's (`one_file`,
///   [`crate::run::RunRoad::one_file_until`]) for as far as the leader's
///   rear can get, stopped before its line; and with the point the
///   follower stops at behind that rear no further on than the
///   follower's line here. Routes of one file measure route distance
///   alike, so the two compare as they stand: the follower stops behind
///   the leader's rear, `gap_min` back less the [`STOP_MARGIN_M`] a
///   vehicle at rest may creep into ([`follow`]). Counted without that
///   gap, a right-turner queued straight behind a head bound at the
///   through line (`b3d/jnc02`: its line 6 m before the through line, it
///   stood 0.55 m before it) was unprovable from beacons older than 4
///   ticks, and held every conflicting head for good (`--seed 4 --delay 5
///   --jitter 10`: 13 of 46 vehicles never left). This is what proves a queue
///   behind a leader that turns elsewhere, or that is of the judging
///   vehicle's own class here. Each vehicle known to queue between
///   the two (`queue`: every known vehicle's route and `entered_at`; those
///   entered between them, on a route that keeps one file with both, and
///   with each other such, for as far as the leader's rear can get) stops
///   a length and that gap further back, so with `n` of them the
///   leader's rear may be `n · length + (n + 1) · (gap_min −
///   STOP_MARGIN_M)` beyond the follower's line. Without this, a right turn's queue, whose line is 8 m before
///   the through lane's, was unprovable behind a leader waiting at the
///   later line three vehicles ahead.
///
/// Without this, a queue behind a vehicle waiting at its line is
/// unprovable from stale beacons (at rest 5 m back, from a beacon 1.6 s
/// old), and holds the other road for as long as it stands.
pub fn proofs(
    others: &[Seen],
    leaders: &[Leader],
    queue: &[(usize, f64)],
    one_file: impl Fn(usize, usize) -> Option<f64>,
    turns: &Turns,
    p: &Params,
) -> Vec<bool> {
    let own: Vec<bool> = others.iter().map(|o| o.proven(turns, p)).collect();
    // each of a file stops `gap_min` behind the one ahead, less the margin
    // a vehicle at rest may creep into (`follow`)
    let link = p.gap_min_m - STOP_MARGIN_M;
    others
        .iter()
        .enumerate()
        .map(|(i, f)| {
            own[i]
                || f.queue.is_some_and(|(route, entered)| {
                    others.iter().enumerate().any(|(j, h)| {
                        own[j]
                            && !h.out(p)
                            && h.queue.is_some_and(|(r, e)| r == route && e < entered)
                    }) || leaders.iter().any(|h| {
                        // its rear, stopped before its line
                        let rear = h.line_m - p.length_m;
                        let along = |a: usize, b: usize| one_file(a, b).is_some_and(|u| rear < u);
                        if !(h.entered < entered && along(route, h.route)) {
                            return false;
                        }
                        // the vehicles known to queue between them, on
                        // the file wherever they are behind the leader
                        let mut chain: Vec<usize> = vec![h.route, route];
                        let mut between = 0.0;
                        for &(r, e) in queue {
                            if h.entered < e
                                && e < entered
                                && chain.iter().all(|&c| along(r, c) && along(c, r))
                            {
                                chain.push(r);
                                between += 1.0;
                            }
                        }
                        rear - (between + 1.0) * link - between * p.length_m <= f.line_m
                    })
                })
        })
        .collect()
}

/// Whether a vehicle may become unstoppable, given the vehicles on the
/// other routes through the zone (see the module documentation).
pub fn may_commit(others: &[Seen], blind: bool, turns: &Turns, p: &Params) -> bool {
    !blind
        && proofs(others, &[], &[], |_, _| None, turns, p)
            .into_iter()
            .all(|x| x)
}

/// The largest acceleration `≤ u` (m/s²) that keeps a vehicle at `v` m/s
/// able to stop, at `b_max`, `gap_min` behind the point where the vehicle
/// its range sensor sees ahead (`lead`) would stop at `b_max`; infinite
/// without one. The agents' car following, and the world's for a vehicle
/// whose agent is lost.
pub fn follow(lead: Option<Lead>, v: f64, u: f64, p: &Params) -> f64 {
    let Some(lead) = lead else {
        return f64::INFINITY;
    };
    let room = lead.gap_m + lead.v * lead.v / (2.0 * p.b_max_mps2) - p.gap_min_m;
    hold(room + STOP_MARGIN_M, v, u, p).unwrap_or(-p.b_max_mps2)
}

/// The largest acceleration `≤ u` that leaves a vehicle `x` m before the
/// zone entry at `v` m/s stoppable after one tick. `None` if it is not
/// stoppable now (then nothing can make it so).
///
/// It keeps the [`STOP_MARGIN_M`] wherever the vehicle moves; at rest
/// within the margin (below [`REST_MPS`]) it only lets the speed at least
/// halve each tick, so a held vehicle never creeps on at the speed that
/// counts as rest (it creeps less than `2·v·dt` in all).
pub fn hold(x: f64, v: f64, u: f64, p: &Params) -> Option<f64> {
    if !stoppable(x, v, p) {
        return None;
    }
    // A hair stricter than `stoppable`, so that rounding in the next
    // ticks' full braking (which keeps the slack exactly, in reals) cannot
    // tip the vehicle over.
    let after = |a: f64| {
        let st = step(VehicleState { s: 0.0, v, a: 0.0 }, a, p.tick_s, p);
        let x = x - st.s - 1e-9;
        with_margin(x, st.v, p) || at_rest_before(x, st.v, REST_MPS.min(0.5 * v), p)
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
mod tests;
