//! One agent's decision at one conflict zone, from a shared snapshot.
//!
//! [`decide`] is what makes "same view, same order" work: it is a pure
//! function of the observed states (the beacons of one tick, including the
//! deciding agent's own *published* state), so every agent that sees the
//! same snapshot computes the same coupled group, the same committed prefix
//! and the same order, bit for bit. Nothing here remembers anything between
//! calls; a rule fed by private memory (hysteresis, how long one has waited)
//! would make agents disagree.
//!
//! - **The point** is a [`ConflictPoint`]: a conflict zone where two or
//!   more routes cross or join, each route with its own entry and exit (the
//!   geometry sizes them) and a *class*: routes that share the path into the
//!   point are one class, one file — the solver's lane. Two routes of one
//!   entry lane before their split, or the circulating routes at a
//!   roundabout's entry, are never in conflict with each other, only
//!   car-following.
//! - **Candidates**: vehicles on the point's routes whose rear has not left
//!   the zone, within `horizon_m` of the point; at most [`MAX_COUPLED`] of
//!   them, nearest first (so the group is a set of lane prefixes, as the
//!   solver needs). The solver's lanes are *files* ([`ConflictPoint::file_of`]):
//!   a class, split further while its vehicles are still on different
//!   branches upstream (before a merge that joins them into the class's
//!   file), since vehicles on two branches can be side by side. A vehicle
//!   still before such a merge is ordered there, by the merge, and not
//!   here until it has merged (or is committed): the merge fixes the order
//!   on the whole shared sub-path. Each one's distance is measured to
//!   its own entry; the solver sees one zone of [`ConflictPoint::half_m`]
//!   for all, which keeps every entry exact and no occupancy shorter than
//!   it is.
//! - **Committed**: a vehicle that can no longer comfortably stop before its
//!   stop line (`v²/(2·b_comf) ≥ x`; the line is the zone's entry, or the
//!   entry of the first zone of the chain the zone belongs to on its route),
//!   is moving on within [`crate::shield::PROVABLE_REST_M`] of it and
//!   due there within [`COMMIT_WITHIN_S`], or is inside; and everything ahead
//!   of a committed vehicle on its lane. Committed vehicles are a fixed
//!   prefix of the order, by expected entry (then id), lane order kept.
//! - **Order**: least action (the exact DP) or first-come-first-served:
//!   by the time each vehicle entered the network (`entered_at`, in every
//!   beacon), lane order kept, with the same planner. (Ordering by the
//!   *current* free entry time instead would let moving cars pass a queue
//!   of stopped ones — least action in disguise, not first come.)

use serde::{Deserialize, Serialize};

use crate::planner::Plan;
use crate::solver::{Candidate, Method, Problem, Solution};
use crate::{Params, VehicleId};

/// Most vehicles coupled at one point; the nearest are kept.
pub const MAX_COUPLED: usize = 10;

/// A vehicle this close (s) to its zone entry is committed.
pub const COMMIT_WITHIN_S: f64 = 1.0;

/// How an agent orders the coupled vehicles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// The least-action order (the model).
    LeastAction,
    /// First come, first served by network entry time (the baseline).
    Fcfs,
    /// The control group: least action with every decision said out loud.
    /// Each agent also publishes the order it chose at each zone
    /// ([`crate::wire::Announce`]), and gives up its last chance to stop
    /// before a zone only when every coupled vehicle's latest announced
    /// order there places the two of them as its own does. The order it
    /// computes is least action's.
    Announce,
    /// The control group that hands decisions to infrastructure: an
    /// intersection manager per junction grants reservations first come,
    /// first served, as in AIM ([`crate::reservation`]). No vehicle orders
    /// anything itself.
    Reservation,
}

impl Policy {
    /// The name on the command line and in the record.
    pub fn name(self) -> &'static str {
        match self {
            Self::LeastAction => "least-action",
            Self::Fcfs => "fcfs",
            Self::Announce => "announce",
            Self::Reservation => "reservation",
        }
    }
}

/// A vehicle ahead of another on that one's path ([`Observed::ahead`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Ahead {
    /// Its front as a route distance (m) on the other's route.
    pub front_m: f64,
    /// When it entered the network (s).
    pub entered_at: f64,
    /// Its route.
    pub route: usize,
    /// It stands: slower than [`STANDING_MPS`].
    pub standing: bool,
    /// Where its front would come to rest (m, on the other's route) if it
    /// kept braking as its beacon says: its front if it stands, infinity
    /// if it does not brake by [`BRAKING_MPS2`] or more.
    pub stop_m: f64,
}

/// A vehicle braking by this much (m/s²) or more is projected to rest
/// where its present braking would stop it, for the room beyond a zone
/// ([`Observed::braking_ahead`]).
pub const BRAKING_MPS2: f64 = 0.5;

/// Below this speed (m/s) a vehicle stands, for [`Ahead::standing`].
pub const STANDING_MPS: f64 = 0.05;

/// A vehicle as observed in a snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct Observed {
    /// Who.
    pub id: VehicleId,
    /// Route index.
    pub route: usize,
    /// Route distance of the front (m).
    pub s: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Acceleration (m/s²), as its beacon says.
    pub a: f64,
    /// When it entered the network (s), as its beacons say.
    pub entered_at: f64,
    /// Other vehicles ahead of it on its path ([`set_ahead`]): every one
    /// once someone has waited `max_wait_s`, else only those standing.
    /// The max-wait rule does not serve it before those queued ahead of it
    /// before its line, and no zone orders it while one stands there that
    /// the zone does not order. Empty: nobody ahead.
    pub ahead: Vec<Ahead>,
    /// The vehicles ahead of it on its path that are not in
    /// [`Observed::ahead`] and brake by [`BRAKING_MPS2`] or more: where
    /// they will stand decides whether there is room beyond a zone.
    pub braking_ahead: Vec<Ahead>,
    /// Its hazard lights are on: it is disabled.
    pub hazard: bool,
    /// The slack ξ the deciding agent gives it: its own ξ for itself, the
    /// population's mean for every other, plus the impatience everyone
    /// computes alike ([`crate::scenario::Drivers::slack`]).
    pub xi: f64,
}

/// A conflict zone: one place where two or more routes cross or join, as
/// every process derives it from the geometry ([`crate::run::RunRoad`]).
///
/// Each route through the point is a [`Member`] with its own stretch of
/// protected road: a vehicle on it occupies the zone while its front is past
/// [`Member::entry`] and its rear is not yet past [`Member::exit`]. Members
/// whose paths coincide just before the point are one *class*: one file,
/// car-following, never in conflict with each other here (two routes of one
/// entry lane before their split, the circulating routes at a roundabout's
/// entry, the lanes that already merged upstream of a lane drop).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConflictPoint {
    /// The point (m), for subscriptions and reports.
    pub x: f64,
    /// The point (m).
    pub y: f64,
    /// Whether paths join here (a merge) rather than only cross.
    pub merge: bool,
    /// The routes through the point, ascending by route index.
    pub members: Vec<Member>,
    /// The merges upstream of the point on its routes, nearest the start
    /// first: where files join before they reach the point.
    pub joins: Vec<Join>,
    /// Half-width (m) of the zone as the solver sees it: the largest
    /// `(entry-to-exit length)/2` over the members. Every member's entry is
    /// kept exact and its occupancy is taken as `2·half_m + L`, which is no
    /// shorter than its real one.
    pub half_m: f64,
}

/// One route through a [`ConflictPoint`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Member {
    /// Route index.
    pub route: usize,
    /// Route distance (m) of the point.
    pub at: f64,
    /// The member's class at the point: members of one class share the
    /// path into it (one file).
    pub class: usize,
    /// Route distance (m) at which the front enters the zone.
    pub entry: f64,
    /// Route distance (m) the rear must pass to have left the zone.
    pub exit: f64,
    /// Route distance (m) of the stop line: the entry of the first zone of
    /// the chain this zone belongs to on this route. Zones a vehicle cannot
    /// wait between (too little room to stop with its rear out of the one
    /// and its front before the other) form a chain, and a vehicle that may
    /// not enter one of them must wait before the first.
    pub line: f64,
    /// Route distance (m) the rear must pass to have left every zone of
    /// that chain: a vehicle past the line stops next only beyond it.
    pub clear: f64,
}

/// A merge upstream of a [`ConflictPoint`] on one of its routes: until a
/// vehicle's front is past it, the vehicle is on a branch, not yet in its
/// class's file at the point, and files separately there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Join {
    /// Route index.
    pub route: usize,
    /// Route distance (m) of the join point on it.
    pub at: f64,
    /// The join's own zone (an index of [`crate::run::RunRoad::points`]).
    pub zone: usize,
    /// The route's class at that zone.
    pub class: usize,
}

impl ConflictPoint {
    /// The member on `route`, if the point is on it.
    pub fn member(&self, route: usize) -> Option<&Member> {
        self.members.iter().find(|m| m.route == route)
    }

    /// The point's route distance on `route`, if the point is on it.
    pub fn at_on(&self, route: usize) -> Option<f64> {
        self.member(route).map(|m| m.at)
    }

    /// The file a vehicle at `s` on `route` is in, towards the point: its
    /// class there, and, while it is still on a branch, the first merge
    /// ahead of it (its zone) and its class at that merge. Vehicles with the
    /// same file are one queue; vehicles of one class on different branches
    /// are not, and may be side by side.
    pub fn file_of(&self, route: usize, s: f64) -> Option<(usize, Option<(usize, usize)>)> {
        let m = self.member(route)?;
        let branch = self
            .joins
            .iter()
            .filter(|j| j.route == route && j.at > s)
            .min_by(|a, b| a.at.total_cmp(&b.at))
            .map(|j| (j.zone, j.class));
        Some((m.class, branch))
    }

    /// A two-route point with the default zone half-width `z` about the
    /// point on both routes, as the paper's cross has it.
    pub fn pair(routes: [usize; 2], at: [f64; 2], z: f64) -> Self {
        let members = (0..2)
            .map(|k| Member {
                route: routes[k],
                at: at[k],
                class: k,
                entry: at[k] - z,
                exit: at[k] + z,
                line: at[k] - z,
                clear: at[k] + z,
            })
            .collect();
        Self {
            x: 0.0,
            y: 0.0,
            merge: false,
            members,
            joins: Vec::new(),
            half_m: z,
        }
    }
}

/// The outcome of one decision.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The coupled vehicles, nearest first.
    pub coupled: Vec<VehicleId>,
    /// How many of `order`'s first vehicles were committed (a fixed prefix).
    pub committed: usize,
    /// The chosen order, first to cross first.
    pub order: Vec<VehicleId>,
    /// Its cost `J̃`.
    pub cost: f64,
    /// The runner-up's cost, if another order is feasible.
    pub runner_up_cost: Option<f64>,
    /// The deciding vehicle's plan, relative to the snapshot time.
    pub plan: Plan,
    /// Whether the deciding vehicle is itself committed.
    pub me_committed: bool,
    /// The earliest entry (s, relative to the snapshot time) that the order
    /// requires of the deciding vehicle: its predecessors' exits plus the
    /// headway, and its lane leader's entry plus the follow headway.
    pub t_req: f64,
    /// How many vehicles after the committed ones were placed by the
    /// max-wait rule.
    pub overdue: usize,
}

/// Whether a vehicle `x` m from its stop line at `v` m/s is committed:
/// inside, unable to stop comfortably before the line, or moving on within
/// [`crate::shield::PROVABLE_REST_M`] of it and due there within
/// [`COMMIT_WITHIN_S`]. (A vehicle only moves into that band when it means
/// to enter: one that waits rests behind it. Applied further out, the time
/// test called a vehicle braking for its turn "committed" for a tick while
/// it still passed [`COMMIT_WITHIN_S`], and its claim did not hold.)
pub fn is_committed(x: f64, v: f64, p: &Params) -> bool {
    x <= 0.0
        || v * v / (2.0 * p.b_comf_mps2) >= x
        || (v > 0.0 && x <= crate::shield::PROVABLE_REST_M && x / v <= COMMIT_WITHIN_S)
}

/// Decides the order at `point` for vehicle `me`, from `observed` (which
/// must include `me`) stamped at time `t` (s). `None` when `me` is not a
/// candidate at the point (not on its routes, already out, beyond the
/// horizon, or still on a branch that joins the point's file upstream) or
/// when no feasible order exists (the caller's shield then stops the
/// vehicle). Computes the runner-up order too; see [`decide_at`].
pub fn decide(
    me: &VehicleId,
    t: f64,
    observed: &[Observed],
    point: &ConflictPoint,
    horizon_m: f64,
    params: &Params,
    policy: Policy,
) -> Option<Decision> {
    decide_at(
        me,
        t,
        observed,
        point,
        horizon_m,
        params,
        policy,
        true,
        Method::Dp,
    )
}

/// [`decide`], computing the runner-up order only if `runner_up` (it costs
/// one more constrained solve per coupled vehicle and only feeds the audit),
/// with the given solver: the DP in production, brute force as the
/// reference the tests compare it with.
#[allow(clippy::too_many_arguments)]
pub fn decide_at(
    me: &VehicleId,
    t: f64,
    observed: &[Observed],
    point: &ConflictPoint,
    horizon_m: f64,
    params: &Params,
    policy: Policy,
    runner_up_wanted: bool,
    method: Method,
) -> Option<Decision> {
    // The solver sees one zone of half-width `half_m` for everyone; each
    // candidate's distance is set so that its entry is its member's own.
    let zone = Params {
        zone_half_m: point.half_m,
        ..*params
    };
    let half = point.half_m;
    // A disabled vehicle that has not entered the zone will not take its
    // turn, and neither will anything queued behind it in its file: leave
    // them out of the order (the shield still watches them).
    type File = (usize, Option<(usize, usize)>);
    let stuck_behind: Vec<(File, f64)> = observed
        .iter()
        .filter(|o| o.hazard)
        .filter_map(|o| {
            let m = point.member(o.route)?;
            let file = point.file_of(o.route, o.s)?;
            (o.s < m.entry).then_some((file, m.entry - o.s))
        })
        .collect();
    // The solver's lanes are the files, numbered in their order.
    let mut files: Vec<File> = observed
        .iter()
        .filter_map(|o| point.file_of(o.route, o.s))
        .collect();
    files.sort_unstable();
    files.dedup();
    // (candidate, its stop line's distance before its entry, and whether
    // its front is past that line as observed)
    let mut cands: Vec<(Candidate, f64, bool)> = observed
        .iter()
        .filter_map(|o| {
            let m = point.member(o.route)?;
            let file = point.file_of(o.route, o.s)?;
            let to_entry = m.entry - o.s;
            let stuck = stuck_behind
                .iter()
                .any(|&(f, x)| f == file && to_entry >= x);
            let inside = o.s - params.length_m < m.exit - 1e-6;
            // A vehicle still before a merge that joins it into the point's
            // file is ordered there, by the merge, not here: the merge fixes
            // the order on the whole shared sub-path (DESIGN). Ordered here
            // too, two vehicles of one merge were first at the merge and
            // second here the other way round, each waiting for the other
            // at a merge chained to a crossing (too close to wait between),
            // for good. Only a committed one, which can no longer stop
            // before its line, is ordered here before it has merged.
            let merged = file.1.is_none() || is_committed(m.line - o.s, o.v.max(0.0), params);
            // Queued behind a vehicle that stands before this one's line
            // and that this point does not order (it leaves the path
            // before the point, bound at a zone of its own), it cannot take
            // a turn here before that one moves: left out, as behind a
            // disabled vehicle. Ordered here, it came first where the head
            // of another road then waited for it, while the one it stood
            // behind waited at its own zone for a vehicle queued behind
            // that head: four roads' worth of a cycle at `b3d/jnc02`
            // (seed 4, impatience 0.02), standing for good.
            let held = o
                .ahead
                .iter()
                .any(|a| a.standing && a.front_m < m.line && point.member(a.route).is_none());
            // No room beyond: a vehicle ahead on its path, wholly past its
            // line, stands (or brakes to stand) short of where this one
            // could wait with its rear clear of the chain (a length and
            // the minimum gap behind that one). Gone in, it could not get
            // out, and would hold the zone for the others; so until that
            // one moves on, a vehicle that can still stop has no turn
            // here, as behind a disabled vehicle. Without it the 4 × 4
            // grid at 9 600 veh/h locked up: from 241 s on, 41 vehicles
            // stood inside 42 zones, 227 of the 234 in the network at
            // rest. Judged on standing vehicles alone, a heavier
            // `grid-small` still jammed: a vehicle went in behind one that
            // was braking to a stop beyond the zone, and stood in it.
            let no_room = !is_committed(m.line - o.s, o.v.max(0.0), params)
                && o.ahead.iter().chain(&o.braking_ahead).any(|a| {
                    let rear = a.front_m - params.length_m;
                    let rear_at_rest = a.stop_m - params.length_m;
                    rear >= m.line && rear_at_rest < m.clear + params.length_m + params.gap_min_m
                });
            (!stuck && !held && !no_room && merged && inside && m.at - o.s <= horizon_m).then(
                || {
                    (
                        Candidate {
                            id: o.id.clone(),
                            lane: files.binary_search(&file).unwrap_or(0),
                            distance_m: to_entry + half,
                            speed_mps: o.v.clamp(0.0, params.v_max_mps),
                            xi: o.xi,
                        },
                        m.entry - m.line,
                        o.s >= m.line,
                    )
                },
            )
        })
        .collect();
    cands.sort_by(|(a, ..), (b, ..)| {
        a.distance_m
            .total_cmp(&b.distance_m)
            .then_with(|| a.id.cmp(&b.id))
    });
    cands.truncate(MAX_COUPLED);
    if !cands.iter().any(|(c, ..)| &c.id == me) {
        return None;
    }
    let line_back: Vec<(VehicleId, f64, bool)> = cands
        .iter()
        .map(|(c, b, past)| (c.id.clone(), *b, *past))
        .collect();
    let pb = Problem::new(cands.into_iter().map(|(c, ..)| c).collect(), zone).ok()?;
    let params = &zone;
    let cs = pb.candidates();
    let n = cs.len();
    // Committed vehicles (judged at their stop line, so that a vehicle
    // committed to the first zone of a chain is committed to all of it),
    // closed under "everything ahead on my lane". A front past its line
    // is committed as observed, before the solver's rounding: rounded to
    // 0.1 m, one that had crept 1 cm over its line and stopped sat back on
    // it, uncommitted, and was ordered after a vehicle that then had to
    // wait for it to leave the zone (`b3d/jnc02`, seed 4, for good).
    let mut committed = vec![false; n];
    for (i, c) in cs.iter().enumerate() {
        let (back, past) = line_back
            .iter()
            .find(|(id, ..)| *id == c.id)
            .map_or((0.0, false), |(_, b, past)| (*b, *past));
        if past
            || is_committed(
                c.distance_m - params.zone_half_m - back,
                c.speed_mps,
                params,
            )
        {
            committed[i] = true;
            for (j, o) in cs.iter().enumerate() {
                if o.lane == c.lane && o.distance_m < c.distance_m {
                    committed[j] = true;
                }
            }
        }
    }
    let eta = |i: usize| {
        let x = cs[i].distance_m - params.zone_half_m;
        if x <= 0.0 {
            x - 1e6
        } else {
            x / cs[i].speed_mps.max(0.1)
        }
    };
    let mut prefix = lane_consistent_by(
        &pb,
        &(0..n).filter(|&i| committed[i]).collect::<Vec<_>>(),
        eta,
    );
    // The max-wait rule: overdue vehicles (and everything ahead of them on
    // their lane) come next, longest waiting first. Everyone computes it
    // from the same beacons, `entered_at` included. Waiting counts from
    // `served_after`: a vehicle is not overdue before the vehicles queued
    // ahead of it on its path are, nor served before them.
    let observed_of = |i: usize| observed.iter().find(|o| o.id == cs[i].id);
    let entered = |i: usize| observed_of(i).map_or(f64::INFINITY, |o| o.entered_at);
    let served_after = |i: usize| {
        observed_of(i).map_or(f64::INFINITY, |o| {
            let line = point.member(o.route).map_or(f64::INFINITY, |m| m.line);
            queue::served_after(o, line)
        })
    };
    let mut overdue = vec![false; n];
    for i in 0..n {
        if !committed[i] && t - served_after(i) >= params.max_wait_s {
            for (j, o) in cs.iter().enumerate() {
                if !committed[j] && o.lane == cs[i].lane && o.distance_m <= cs[i].distance_m {
                    overdue[j] = true;
                }
            }
        }
    }
    let late = lane_consistent_by(
        &pb,
        &(0..n).filter(|&i| overdue[i]).collect::<Vec<_>>(),
        served_after,
    );
    let n_overdue = late.len();
    prefix.extend(late);
    let (best, second) = match policy {
        // (under reservation no agent decides an order; asked, it computes
        // least action's, for the record)
        Policy::LeastAction | Policy::Announce | Policy::Reservation => {
            let (best, second) = if runner_up_wanted {
                pb.solve_best_two(method, &prefix)
            } else {
                (pb.solve_constrained(method, &prefix, None), None)
            };
            match best {
                Some(best) => (best, second),
                // No order keeps the prefix: the best of all, and the
                // runner-up among those that share its first vehicles.
                None => {
                    let best = pb.solve(method)?;
                    let second = runner_up_wanted
                        .then(|| runner_up(&pb, &best, prefix.len(), method))
                        .flatten();
                    (best, second)
                }
            }
        }
        Policy::Fcfs => {
            let all: Vec<usize> = (0..n).collect();
            let rest: Vec<usize> = lane_consistent_by(&pb, &all, entered)
                .into_iter()
                .filter(|i| !prefix.contains(i))
                .collect();
            let order: Vec<usize> = prefix.iter().chain(&rest).copied().collect();
            let best = pb.evaluate(&order).or_else(|| pb.solve(method))?;
            (best, None)
        }
    };
    let me_index = best.order.iter().position(|&i| &cs[i].id == me)?;
    let me_i = best.order[me_index];
    let h = params.headway_s;
    let t_req = best.order[..me_index]
        .iter()
        .zip(&best.plans)
        .map(|(&j, pj)| {
            if cs[j].lane == cs[me_i].lane {
                pj.t_in + params.follow_headway_s
            } else {
                pj.t_out + h
            }
        })
        .fold(f64::NEG_INFINITY, f64::max);
    Some(Decision {
        coupled: cs.iter().map(|c| c.id.clone()).collect(),
        committed: prefix.len(),
        order: best.order.iter().map(|&i| cs[i].id.clone()).collect(),
        cost: pb.cost_value(best.cost_q),
        runner_up_cost: second.map(|s| pb.cost_value(s.cost_q)),
        plan: best.plans[me_index],
        me_committed: committed[me_i],
        t_req,
        overdue: n_overdue,
    })
}

/// The runner-up among orders that keep the best's first `fixed` vehicles
/// (the committed prefix): the second of the two best orders with that
/// prefix, which the DP finds in one run.
fn runner_up(pb: &Problem, best: &Solution, fixed: usize, method: Method) -> Option<Solution> {
    pb.solve_best_two(method, &best.order[..fixed]).1
}

/// `subset` ordered by `key` (then id), keeping every lane's queue order:
/// repeatedly take the lane head with the smallest key.
fn lane_consistent_by(pb: &Problem, subset: &[usize], key: impl Fn(usize) -> f64) -> Vec<usize> {
    let cs = pb.candidates();
    let mut left: Vec<usize> = subset.to_vec();
    let mut out = Vec::with_capacity(left.len());
    while !left.is_empty() {
        // lane heads: no other remaining vehicle of the same lane is nearer
        let head = left
            .iter()
            .copied()
            .filter(|&i| {
                !left
                    .iter()
                    .any(|&j| cs[j].lane == cs[i].lane && cs[j].distance_m < cs[i].distance_m)
            })
            .min_by(|&a, &b| {
                key(a)
                    .total_cmp(&key(b))
                    .then_with(|| cs[a].id.cmp(&cs[b].id))
            });
        let Some(h) = head else { break };
        out.push(h);
        left.retain(|&i| i != h);
    }
    out
}

mod queue;
pub use queue::set_ahead;

#[cfg(test)]
mod tests;
