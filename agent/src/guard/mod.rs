//! The guards on an agent's command, after its plan: the shield at every
//! zone still ahead (with the turns of [`etiquette_common::turns`]) and
//! car-following on the range sensor.

use std::collections::{BTreeMap, BTreeSet};

use etiquette_common::keys::cell_of;
use etiquette_common::run::{Manifest, RouteZone, RunRoad};
use etiquette_common::shield::{self, Bound, Leader, Seen};
use etiquette_common::turns::{
    in_band, next_line, Binding, Turns, BIND_MARK_M, BIND_TICKS, STILL_M,
};
use etiquette_common::wire::Odometry;
use etiquette_common::{Params, VehicleId};

use crate::drive::RECOVER_ACCEL;
use crate::sense::{Known, FORGET_TICKS};

/// Whether `kn`'s beacons show it bound by its turn at `line`, its next
/// stop line: still for [`BIND_TICKS`] up to its stamp, within the band
/// before that line ([`etiquette_common::turns`]).
fn waiting_at(kn: &Known, line: f64) -> bool {
    kn.beacon.k >= kn.still_since + BIND_TICKS && in_band(line, kn.beacon.s)
}

/// What the shield needs to know of the road and the run, fixed for it.
#[derive(Debug)]
pub struct Shield<'a> {
    /// This vehicle.
    pub me: &'a VehicleId,
    /// The road.
    pub road: &'a RunRoad,
    /// The turns of its zones.
    pub turns: &'a Turns,
    /// Ticks a command may lag behind the tick it was computed for (1 in
    /// lockstep): the moment judged is `k + lag`.
    pub lag: u64,
    /// The parameters.
    pub p: &'a Params,
}

/// Why the shield held a vehicle back at a zone.
#[derive(Debug, Clone, PartialEq)]
pub struct Hold {
    /// The zone.
    pub zone: usize,
    /// Vehicles of another class there that it could prove neither out nor
    /// stoppable.
    pub unproven: Vec<VehicleId>,
    /// Whether its own turn held it: it is bound at the zone's line and
    /// the tick is not in its turn.
    pub out_of_turn: bool,
    /// Under `--policy announce`: the vehicles whose announced order there
    /// does not (yet) agree with its own.
    pub unagreed: Vec<VehicleId>,
}

/// What the shield found this tick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Shielded {
    /// The command.
    pub u: f64,
    /// Where it held the vehicle back, first zone first.
    pub holds: Vec<Hold>,
    /// Whether some vehicle of another class at a zone ahead is unproven
    /// though at rest, or only for the age of its beacon: the sign of a
    /// standoff that staleness, not a crossing, makes.
    pub stale: bool,
}

impl Shield<'_> {
    /// How `kn` is seen at `zone` (when it is of another class than this
    /// vehicle's `class` there), judged at the moment `k + lag`.
    fn seen(&self, zone: usize, class: usize, kn: &Known, k: u64) -> Option<Seen> {
        let route = kn.beacon.route as usize;
        let om = self.road.points[zone].member(route)?;
        if om.class == class {
            return None;
        }
        let stamp = kn.beacon.k;
        // bound there once it stood still for BIND_TICKS before the
        // zone's line, the next line on its route
        let waiting = next_line(self.road.zones_on(route), kn.beacon.s)
            .is_some_and(|l| (l - om.line).abs() < 1e-9)
            && waiting_at(kn, om.line);
        Some(Seen {
            line_m: om.line,
            exit_m: om.exit,
            s: kn.beacon.s,
            v: kn.beacon.v,
            ticks: (k + self.lag).saturating_sub(stamp),
            bound: waiting.then(|| Bound {
                colour: self.turns.colour(zone, om.class),
                stamp,
            }),
            queue: Some((route, kn.beacon.entered_at)),
        })
    }

    /// `kn` as a leader of its file: the nearest stop line ahead of it
    /// before which it is proven stoppable at the moment `k + lag` — flat
    /// out since its beacon, or by its turn at its next line — if any.
    fn leader(&self, kn: &Known, k: u64) -> Option<Leader> {
        let route = kn.beacon.route as usize;
        let zones = self.road.zones_on(route);
        let (s, stamp) = (kn.beacon.s, kn.beacon.k);
        let next = next_line(zones, s)?;
        let waiting = waiting_at(kn, next);
        let mut lines: Vec<&RouteZone> = zones.iter().filter(|z| z.member.line > s).collect();
        lines.sort_by(|a, b| a.member.line.total_cmp(&b.member.line));
        lines.into_iter().find_map(|z| {
            let line = z.member.line;
            let at_next = (line - next).abs() < 1e-9;
            let seen = Seen {
                line_m: line,
                exit_m: z.member.exit,
                s,
                v: kn.beacon.v,
                ticks: (k + self.lag).saturating_sub(stamp),
                bound: (waiting && at_next).then(|| Bound {
                    colour: self.turns.colour(z.zone, z.member.class),
                    stamp,
                }),
                queue: None,
            };
            (seen.proven_stoppable(self.p) || seen.proven_by_turn(self.turns, self.p)).then_some(
                Leader {
                    route,
                    entered: kn.beacon.entered_at,
                    line_m: line,
                },
            )
        })
    }

    /// The first tick at which `kn` may pass its next stop line, when its
    /// beacons show it bound by its turn there and no tick of its turn
    /// lies between their stamp and the moment `k + lag`: bound, it is
    /// still before that line, and it gives up its chance to stop there
    /// no sooner than its next turn ([`Turns::next_start`]). `None` when it
    /// is not bound, or may go in its turn now or has since the stamp.
    pub fn barred_until(&self, kn: &Known, k: u64) -> Option<u64> {
        let route = kn.beacon.route as usize;
        let zones = self.road.zones_on(route);
        let (s, stamp) = (kn.beacon.s, kn.beacon.k);
        let line = next_line(zones, s)?;
        if !waiting_at(kn, line) {
            return None;
        }
        let mut colours = zones
            .iter()
            .filter(|z| (z.member.line - line).abs() < 1e-9)
            .map(|z| self.turns.colour(z.zone, z.member.class));
        let colour = colours.next()?;
        if colours.any(|c| c != colour) || self.turns.any_turn(stamp, k + self.lag, colour) {
            return None;
        }
        Some(self.turns.next_start(k + self.lag, colour))
    }

    /// The command `u` bounded by the shield at every zone in `ahead`:
    /// the vehicle gives up its last chance to stop before a zone's line
    /// only when every vehicle of another class there is proven out or
    /// stoppable, and, where it is bound by its turn, only in its turn or
    /// once `released` from it ([`Drained`], [`Withdrawal`]).
    /// Held, it waits at the standoff — or, when `to_mark`, creeps up to
    /// [`BIND_MARK_M`] to be bound there, or, when `withdrawing`, creeps on
    /// towards its line to withdraw its binding ([`Withdrawal`]).
    #[allow(clippy::too_many_arguments)]
    pub fn apply(
        &self,
        k: u64,
        odom: &Odometry,
        mut u: f64,
        ahead: &[RouteZone],
        known: &[Known],
        blind: bool,
        binding: &Binding,
        released: bool,
        to_mark: bool,
        withdrawing: bool,
        unagreed: &BTreeMap<usize, Vec<VehicleId>>,
    ) -> Shielded {
        let p = self.p;
        let mut holds = Vec::new();
        let mut stale = false;
        let leaders: Vec<Leader> = known
            .iter()
            .filter(|kn| kn.beacon.id != *self.me)
            .filter_map(|kn| self.leader(kn, k))
            .collect();
        let queue: Vec<(usize, f64)> = known
            .iter()
            .filter(|kn| kn.beacon.id != *self.me)
            .map(|kn| (kn.beacon.route as usize, kn.beacon.entered_at))
            .collect();
        let one_file = |a: usize, b: usize| self.road.one_file_until(a, b);
        for z in ahead {
            let others: Vec<(&VehicleId, Seen)> = known
                .iter()
                .filter(|kn| kn.beacon.id != *self.me)
                .filter_map(|kn| Some((&kn.beacon.id, self.seen(z.zone, z.member.class, kn, k)?)))
                .collect();
            let seen: Vec<Seen> = others.iter().map(|(_, s)| *s).collect();
            // a standoff: someone unproven who is at rest (waiting for
            // this vehicle to become provable) or would be proven from a
            // fresh beacon — staleness, not a crossing
            let proven = shield::proofs(&seen, &leaders, &queue, one_file, self.turns, p);
            stale |= seen.iter().zip(&proven).any(|(o, &proven)| {
                !proven
                    && (o.v <= shield::REST_MPS
                        || Seen {
                            ticks: self.lag + 1,
                            ..*o
                        }
                        .proven_stoppable(p))
            });
            let colour = self.turns.colour(z.zone, z.member.class);
            let out_of_turn =
                binding.bound_at(z.member.line) && !self.turns.in_turn(k, colour) && !released;
            // the shield's rule (`shield::may_commit`), from the proofs
            // above; and under `--policy announce`, the others' word
            let unsaid = unagreed.get(&z.zone);
            if !out_of_turn && !blind && proven.iter().all(|&x| x) && unsaid.is_none() {
                continue;
            }
            let x = z.member.line - odom.s;
            let held = if withdrawing {
                // at rest (below REST_MPS) it is stoppable anywhere before
                // its line; the creep keeps it there
                Withdrawal::command(odom.v, self.lag, p)
                    .filter(|_| x > WITHDRAW_STOP_M)
                    .map(|creep| u.min(creep))
                    .or_else(|| shield::hold_back(x, odom.v, u, p))
            } else if to_mark {
                shield::hold(x - (BIND_MARK_M - shield::STOP_MARGIN_M), odom.v, u, p)
                    .or_else(|| shield::hold_back(x, odom.v, u, p))
            } else {
                shield::hold_back(x, odom.v, u, p)
            };
            if let Some(held) = held {
                if held < u - 1e-12 {
                    holds.push(Hold {
                        zone: z.zone,
                        unproven: others
                            .iter()
                            .zip(&proven)
                            .filter(|(_, &proven)| !proven)
                            .map(|((id, _), _)| (*id).clone())
                            .collect(),
                        out_of_turn,
                        unagreed: unsaid.cloned().unwrap_or_default(),
                    });
                }
                u = held;
            }
        }
        Shielded { u, holds, stale }
    }
}

/// Whether `kn` is queued in one file behind a vehicle on `route` that
/// entered the network at `entered` and stands at `s`: on its route or
/// another of its entry lane, entered no earlier, with `s` still within
/// the stretch the two keep one file ([`RunRoad::one_file_until`]: without
/// end on one route, `None` across lanes), so it cannot pass that vehicle.
pub fn queued_behind(road: &RunRoad, kn: &Known, route: usize, entered: f64, s: f64) -> bool {
    kn.beacon.entered_at >= entered
        && road
            .one_file_until(kn.beacon.route as usize, route)
            .is_some_and(|until| s <= until)
}

/// Where a vehicle bound by its turn is released from it: at a line past
/// which nobody can ever again be in its way, because the last vehicle of
/// every route that conflicts with it there has crossed.
///
/// Sound without a word to anyone, and without changing anybody's proofs:
/// a vehicle proves a bound one stoppable by its turn only to cross a zone
/// where the two conflict, before it has crossed; released, the bound
/// vehicle gives up its chance to stop only once every such vehicle is out.
/// The demand — every vehicle, its route and its order — is in the
/// manifest each agent reads, and a route's vehicles enter in the order of
/// the demand (one queue per entry lane) and never overtake, so the last
/// one seen out means all are. It covers the proofs by a leader too
/// (`shield::proofs`): a vehicle behind the bound one on its route may be
/// proven stoppable through it at any zone of that route, earlier or
/// later lines alike (a leader's proof bounds the follower's line from
/// below only), so every zone of the route must be drained; a vehicle of
/// another route in its lane could be proven through it at a line of that
/// route, so every zone of every route that keeps one file with it must be
/// drained as well. The rule
/// is for the drain of a run, where a head bound at its line otherwise
/// waited up to a block (50 s on a cross) at an empty junction:
/// `ARCHITECTURE.md`, "Released when the road is drained".
#[derive(Debug)]
pub struct Drained {
    /// The (zone, route) pairs that must be drained ([`release_scope`]).
    scope: Vec<(usize, usize)>,
    /// The last vehicle of each route in the demand (none drawn: absent).
    last: BTreeMap<usize, VehicleId>,
    /// (zone, route): that route's last vehicle has been seen out of it.
    out: BTreeSet<(usize, usize)>,
}

/// Where the vehicle on `route` is in the way of another once it gives up
/// its turn: every (zone, route of another class there) at every zone of
/// every route of its entry lane, its own included (they keep one file from
/// their start, [`RunRoad::one_file_until`]: a vehicle on any of them may
/// be proven stoppable through this one), with that route's exit there.
fn release_scope(route: usize, road: &RunRoad) -> Vec<(usize, usize, f64)> {
    let lane = road.entry_lane(route);
    let mut scope: Vec<(usize, usize, f64)> = (0..road.routes.len())
        .filter(|&b| road.entry_lane(b) == lane)
        .flat_map(|b| road.zones_on(b))
        .flat_map(|z| {
            road.points[z.zone]
                .members
                .iter()
                .filter(|om| om.class != z.member.class)
                .map(|om| (z.zone, om.route, om.exit))
        })
        .collect();
    scope.sort_by_key(|&(zone, route, _)| (zone, route));
    scope.dedup_by(|a, b| (a.0, a.1) == (b.0, b.1));
    scope
}

impl Drained {
    /// For the vehicle on `route` of the run `m` on `road`.
    pub fn new(route: usize, m: &Manifest, road: &RunRoad) -> Self {
        let scope = release_scope(route, road)
            .into_iter()
            .map(|(zone, route, _)| (zone, route))
            .collect();
        let last = m
            .demand
            .iter()
            .map(|a| (a.route_index, a.id.clone()))
            .collect();
        Self {
            scope,
            last,
            out: BTreeSet::new(),
        }
    }

    /// Notes every last vehicle of its route that `known` shows out of a
    /// zone (its rear past the zone's exit: beacons only lag, so it is).
    pub fn observe(&mut self, known: &[Known], road: &RunRoad, p: &Params) {
        for kn in known {
            let route = kn.beacon.route as usize;
            if self.last.get(&route) != Some(&kn.beacon.id) {
                continue;
            }
            for z in road.zones_on(route) {
                if kn.beacon.s - p.length_m >= z.member.exit {
                    self.out.insert((z.zone, route));
                }
            }
        }
    }

    /// Whether this vehicle, bound by its turn, is released from it: at
    /// every zone of its route and of every route that keeps one file with
    /// it, every route of another class has no vehicle or its last one is
    /// out.
    pub fn released(&self) -> bool {
        self.scope.iter().all(|(zone, route)| {
            !self.last.contains_key(route) || self.out.contains(&(*zone, *route))
        })
    }
}

/// A bound vehicle's withdrawal from its binding, by its motion: it creeps
/// on towards its line, [`STILL_M`] and half as much again every
/// [`BIND_TICKS`] but slower than [`shield::REST_MPS`] — at rest, so
/// stoppable wherever it is before its line, as its binding requires — so
/// that none of its beacons shows it bound any more; once none has for
/// [`FORGET_TICKS`] (and the lag of a command), it is released from its
/// turn. Where [`Drained`] waits to *see* each route's last vehicle go (and
/// a head that came after it had gone never does), a withdrawal needs
/// nobody's history.
///
/// Sound under the assumption the sensor's forgetting already rests on
/// ([`crate::sense::FORGET_TICKS`]): a vehicle that is still there has
/// some beacon of every [`FORGET_TICKS`] ticks reach every agent that
/// watches it, or that agent forgets it and proves nothing from it at all.
/// Another vehicle proves this one stoppable by its turn only from its
/// freshest beacon of it (`Known`), stamped at most [`FORGET_TICKS`] before
/// its snapshot; every beacon stamped after the withdrawal began shows this
/// one unbound (speed is never negative, so two beacons a binding's span
/// apart are more than [`STILL_M`] apart, whichever of them arrived); so
/// once [`FORGET_TICKS`] and the lag have passed, nobody can still prove it
/// stoppable by its turn, and giving up its chance to stop out of turn
/// breaks no proof. Until then it never gives that chance up: creeping
/// below [`shield::REST_MPS`] it counts as at rest, and the shield holds it
/// as it holds any bound vehicle out of its turn. Unbound, it is an
/// ordinary vehicle: it goes only when it proves every other one out or
/// stoppable. It withdraws only from a quiet junction ([`Quiet`]), where
/// nobody waits for its turn to pass, and stops as soon as anybody comes:
/// standing still again, it is bound again.
#[derive(Debug, Default)]
pub struct Withdrawal {
    /// First tick of the present stretch of its published beacons none of
    /// which shows it bound.
    unbound_since: Option<u64>,
}

/// How far (m) before its line a withdrawing vehicle stops creeping.
pub const WITHDRAW_STOP_M: f64 = 0.01;

impl Withdrawal {
    /// Records whether the beacon it publishes at tick `k` shows it bound
    /// ([`Binding::shows_bound`]).
    pub fn publish(&mut self, k: u64, shows_bound: bool) {
        self.unbound_since = if shows_bound {
            None
        } else {
            self.unbound_since.or(Some(k))
        };
    }

    /// Whether, at tick `k` with commands `lag` ticks late, nobody can any
    /// longer prove it stoppable by its turn.
    pub fn released(&self, k: u64, lag: u64) -> bool {
        self.unbound_since
            .is_some_and(|u| k >= u + FORGET_TICKS + 1 + lag)
    }

    /// The speed (m/s) it creeps at: [`STILL_M`] and half as much again
    /// over [`BIND_TICKS`] — `None` where that is not below
    /// [`shield::REST_MPS`] (ticks shorter than 75 ms): there it cannot
    /// withdraw.
    pub fn speed(p: &Params) -> Option<f64> {
        let v = 1.5 * STILL_M / (BIND_TICKS as f64 * p.tick_s);
        (v < shield::REST_MPS).then_some(v)
    }

    /// The command (m/s²) that creeps on from `v`: to [`Self::speed`] in a
    /// tick, where a command is applied for one tick (lockstep, `lag` 1);
    /// where it may be applied for up to `lag` ticks (real time: the world
    /// keeps the latest it has), gently enough that it never passes
    /// [`shield::REST_MPS`] meanwhile.
    pub fn command(v: f64, lag: u64, p: &Params) -> Option<f64> {
        let speed = Self::speed(p)?;
        let u = (speed - v) / p.tick_s;
        Some(if lag > 1 {
            let most = 0.9 * (shield::REST_MPS - speed) / ((lag - 1) as f64 * p.tick_s);
            u.clamp(-most, most)
        } else {
            u.clamp(-p.b_max_mps2, p.a_max_mps2)
        })
    }

    /// The room (m before its line) it needs to start: the creep until it
    /// is released, a binding's span more, and [`WITHDRAW_STOP_M`]; `None`
    /// where it cannot withdraw.
    pub fn room(lag: u64, p: &Params) -> Option<f64> {
        let ticks = FORGET_TICKS + 1 + lag + 2 * BIND_TICKS;
        Some(Self::speed(p)? * ticks as f64 * p.tick_s + WITHDRAW_STOP_M)
    }
}

/// A junction quiet for a bound vehicle: every vehicle it knows on the
/// routes of its [`release_scope`] is out of the zones there, and it has
/// heard, for [`FORGET_TICKS`], everything a vehicle there would beacon —
/// in the network and never blind, its subscriptions covering every path
/// of the scope from the network's entrance to the zone. Where it is quiet,
/// nobody waits for its turn, and it may withdraw its binding
/// ([`Withdrawal`]); liveness only, never safety.
#[derive(Debug)]
pub struct Quiet {
    /// (zone, route, that route's exit there).
    scope: Vec<(usize, usize, f64)>,
    /// Every cell a path of the scope passes through, from its start to
    /// its exit at the zone.
    cells: BTreeSet<(i64, i64)>,
    /// First tick of the present stretch in the network without being
    /// blind.
    settled: Option<u64>,
    /// First tick of the present stretch with every cell of `cells`
    /// watched.
    covered: Option<u64>,
}

impl Quiet {
    /// For the vehicle on `route` of `road`, whose beacons go to cells of
    /// side `cell_m`.
    pub fn new(route: usize, road: &RunRoad, cell_m: f64) -> Self {
        let scope = release_scope(route, road);
        let mut cells = BTreeSet::new();
        let step = cell_m / 4.0;
        for &(_, r, exit) in &scope {
            let path = &road.routes[r].path;
            let end = exit.min(path.length());
            let n = (end / step).ceil() as usize;
            for i in 0..=n {
                let at = path.pose_at((i as f64 * step).min(end)).position;
                cells.insert(cell_of(at.x, at.y, cell_m));
            }
        }
        Self {
            scope,
            cells,
            settled: None,
            covered: None,
        }
    }

    /// What this agent heard at tick `k`: whether it was `blind`, and the
    /// cells it watched.
    pub fn observe(&mut self, k: u64, blind: bool, watched: &BTreeSet<(i64, i64)>) {
        self.settled = if blind {
            None
        } else {
            self.settled.or(Some(k))
        };
        self.covered = if self.cells.is_subset(watched) {
            self.covered.or(Some(k))
        } else {
            None
        };
    }

    /// Whether the junction is quiet at tick `k`: settled and watching the
    /// scope for [`FORGET_TICKS`], and every vehicle it knows on a route of
    /// the scope out of the zones there, or one that `waits` says waits for
    /// a turn that comes before this vehicle's.
    pub fn quiet(
        &self,
        k: u64,
        known: &[Known],
        p: &Params,
        waits: impl Fn(&Known) -> bool,
    ) -> bool {
        let long = |since: Option<u64>| since.is_some_and(|s| s + FORGET_TICKS <= k);
        long(self.settled)
            && long(self.covered)
            && known.iter().all(|kn| {
                let route = kn.beacon.route as usize;
                let rear = kn.beacon.s - kn.beacon.length.max(p.length_m);
                let out = self
                    .scope
                    .iter()
                    .filter(|(_, r, _)| *r == route)
                    .all(|(_, _, exit)| rear >= *exit);
                out || waits(kn)
            })
    }
}

/// About how many ticks a vehicle at `v` m/s needs to drive `d` m, gaining
/// speed gently (at `RECOVER_ACCEL`, its recovery after a zone) up to the
/// crossing speed, or keeping a faster one: what a plan from rest at its
/// line takes to clear a zone. An estimate for liveness, never for safety.
pub fn ticks_to_drive(d: f64, v: f64, p: &Params) -> u64 {
    if d <= 0.0 {
        return 0;
    }
    let a = RECOVER_ACCEL;
    let vt = v.max(p.v_cross_mps);
    let t1 = (vt - v) / a;
    let d1 = 0.5 * (v + vt) * t1;
    let t = if d1 >= d {
        (-v + (v * v + 2.0 * a * d).sqrt()) / a
    } else {
        t1 + (d - d1) / vt
    };
    (t / p.tick_s).ceil() as u64
}

/// The largest acceleration `≤ u` (m/s²) that keeps this vehicle able to
/// stop, at `b_max`, `gap_min` behind the point where the vehicle ahead
/// would stop at `b_max`. The vehicle ahead is what the range sensor sees:
/// exact and fresh, also when that vehicle's beacons are lost (a stale
/// beacon would only be more cautious, but a vehicle that was never heard,
/// or has left without its last beacon arriving, would be missed or
/// haunt the lane).
pub fn follow_guard(odom: &Odometry, u: f64, p: &Params) -> f64 {
    shield::follow(odom.lead, odom.v, u, p)
}

#[cfg(test)]
mod tests;
