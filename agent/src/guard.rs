//! The guards on an agent's command, after its plan: the shield at every
//! zone still ahead (with the turns of [`etiquette_common::turns`]) and
//! car-following on the range sensor.

use std::collections::{BTreeMap, BTreeSet};

use etiquette_common::run::{Manifest, RouteZone, RunRoad};
use etiquette_common::shield::{self, Bound, Leader, Seen};
use etiquette_common::turns::{in_band, next_line, Binding, Turns, BIND_MARK_M, BIND_TICKS};
use etiquette_common::wire::Odometry;
use etiquette_common::{Params, VehicleId};

use crate::drive::RECOVER_ACCEL;
use crate::sense::Known;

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
    /// once released from it ([`Drained`]).
    /// Held, it waits at the standoff — or, when `to_mark`, creeps up to
    /// [`BIND_MARK_M`] to be bound there.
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
        drained: &Drained,
        to_mark: bool,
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
            let out_of_turn = binding.bound_at(z.member.line)
                && !self.turns.in_turn(k, colour)
                && !drained.released(self.road);
            // the shield's rule (`shield::may_commit`), from the proofs
            // above; and under `--policy announce`, the others' word
            let unsaid = unagreed.get(&z.zone);
            if !out_of_turn && !blind && proven.iter().all(|&x| x) && unsaid.is_none() {
                continue;
            }
            let x = z.member.line - odom.s;
            let held = if to_mark {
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
    /// The routes of this vehicle's entry lane, its own included (they
    /// keep one file from their start, [`RunRoad::one_file_until`]): a
    /// vehicle on any of them may be proven stoppable through this one.
    files: Vec<usize>,
    /// The last vehicle of each route in the demand (none drawn: absent).
    last: BTreeMap<usize, VehicleId>,
    /// (zone, route): that route's last vehicle has been seen out of it.
    out: BTreeSet<(usize, usize)>,
}

impl Drained {
    /// For the vehicle on `route` of the run `m` on `road`.
    pub fn new(route: usize, m: &Manifest, road: &RunRoad) -> Self {
        let files = (0..road.routes.len())
            .filter(|&b| road.entry_lane(b) == road.entry_lane(route))
            .collect();
        let last = m
            .demand
            .iter()
            .map(|a| (a.route_index, a.id.clone()))
            .collect();
        Self {
            files,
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
    pub fn released(&self, road: &RunRoad) -> bool {
        self.files.iter().all(|&route| {
            road.zones_on(route).iter().all(|z| {
                road.points[z.zone]
                    .members
                    .iter()
                    .filter(|om| om.class != z.member.class)
                    .all(|om| {
                        !self.last.contains_key(&om.route) || self.out.contains(&(z.zone, om.route))
                    })
            })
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
mod tests {
    use etiquette_common::wire::Beacon;

    use super::*;
    use crate::test_run as run;

    /// `id` of the demand of `m` at `s` m along its route.
    fn at(m: &Manifest, id: &VehicleId, s: f64) -> Known {
        let a = m
            .demand
            .iter()
            .find(|a| a.id == *id)
            .expect("in the demand");
        Known {
            beacon: Beacon {
                id: id.clone(),
                k: 100,
                route: a.route_index as u32,
                s,
                v: 3.0,
                a: 0.0,
                x: 0.0,
                y: 0.0,
                heading: 0.0,
                length: m.scenario.params.length_m,
                entered_at: a.time_s,
                hazard: false,
            },
            age: 0,
            still_since: 100,
        }
    }

    /// The last and the second last vehicles of `route` in the demand.
    fn last_two(m: &Manifest, route: usize) -> (VehicleId, VehicleId) {
        let mut of: Vec<&VehicleId> = m
            .demand
            .iter()
            .filter(|a| a.route_index == route)
            .map(|a| &a.id)
            .collect();
        let last = of.pop().expect("a vehicle").clone();
        (last, of.pop().expect("two vehicles").clone())
    }

    #[test]
    fn a_bound_head_is_released_once_the_last_vehicle_of_the_other_road_is_out() {
        let (m, road) = run(
            include_str!("../../scenarios/cross-paper.toml"),
            "cross-paper",
        );
        let p = m.scenario.params;
        let exit = road.zones_on(0)[0].member.exit;
        let mut d = Drained::new(1, &m, &road);
        assert!(!d.released(&road), "nobody seen out yet");
        let (last, before) = last_two(&m, 0);
        // any vehicle but the last, out: not enough (one may come after it)
        d.observe(&[at(&m, &before, exit + p.length_m + 5.0)], &road, &p);
        assert!(!d.released(&road));
        // the last one in the zone, its rear not out yet
        d.observe(&[at(&m, &last, exit + p.length_m - 0.01)], &road, &p);
        assert!(!d.released(&road));
        // its rear past the exit: every vehicle of that road has crossed
        d.observe(&[at(&m, &last, exit + p.length_m)], &road, &p);
        assert!(d.released(&road));
        // and it stays released when that vehicle is forgotten
        d.observe(&[], &road, &p);
        assert!(d.released(&road));
        // the other road's head is not released by its own road's drain
        let mut other = Drained::new(0, &m, &road);
        let (own_last, _) = last_two(&m, 1);
        other.observe(&[at(&m, &last, 1e3), at(&m, &own_last, 1e3)], &road, &p);
        assert!(other.released(&road));
        let mut other = Drained::new(0, &m, &road);
        other.observe(&[at(&m, &last, 1e3)], &road, &p);
        assert!(!other.released(&road));
    }

    #[test]
    fn a_route_of_two_lines_waits_for_the_zones_past_its_line_too() {
        // hwy06's route 2 meets route 3 at its first line and route 1 at a
        // later one; a follower behind the bound head may be proven
        // stoppable through it at the later line, so that zone must be
        // drained as well before the head is released at the first
        let (m, road) = run(include_str!("../../scenarios/b3d/hwy06.toml"), "hwy06");
        let p = m.scenario.params;
        let zones = road.zones_on(2);
        let lines: BTreeSet<u64> = zones.iter().map(|z| z.member.line.to_bits()).collect();
        assert!(lines.len() >= 2, "route 2 has two lines: {zones:?}");
        let (last3, _) = last_two(&m, 3);
        let (last1, _) = last_two(&m, 1);
        let mut d = Drained::new(2, &m, &road);
        d.observe(&[at(&m, &last3, 1e4)], &road, &p);
        assert!(
            !d.released(&road),
            "route 1 still comes through the later zone"
        );
        d.observe(&[at(&m, &last1, 1e4)], &road, &p);
        assert!(d.released(&road));
    }

    #[test]
    fn a_route_that_shares_its_entry_lane_waits_for_the_lanes_other_routes_too() {
        // jnc02: through, left and right turns share their entry lanes; a
        // vehicle behind on another route of the lane could be proven
        // through the bound one at a line of its own route, so the zones
        // of those routes must be drained as well
        let (m, road) = run(include_str!("../../scenarios/b3d/jnc02.toml"), "jnc02");
        let p = m.scenario.params;
        let lane = |r: usize| -> Vec<usize> {
            (0..road.routes.len())
                .filter(|&b| b != r && road.entry_lane(b) == road.entry_lane(r))
                .collect()
        };
        let shared = (0..road.routes.len())
            .find(|&r| !lane(r).is_empty())
            .expect("jnc02 has routes that share a lane");
        let conflicting = |r: usize| -> BTreeSet<usize> {
            road.zones_on(r)
                .iter()
                .flat_map(|z| {
                    road.points[z.zone]
                        .members
                        .iter()
                        .filter(|om| om.class != z.member.class)
                        .map(|om| om.route)
                })
                .collect()
        };
        let own = conflicting(shared);
        // routes in the way of a lane-mate only, not of this route
        let lanes: BTreeSet<usize> = lane(shared)
            .into_iter()
            .flat_map(conflicting)
            .filter(|r| !own.contains(r))
            .collect();
        assert!(!lanes.is_empty(), "jnc02's lanes split to other conflicts");
        let out = |routes: &mut dyn Iterator<Item = usize>| -> Vec<Known> {
            routes
                .filter_map(|r| m.demand.iter().rfind(|a| a.route_index == r))
                .map(|a| at(&m, &a.id, 1e4))
                .collect()
        };
        let mut d = Drained::new(shared, &m, &road);
        d.observe(&out(&mut own.iter().copied()), &road, &p);
        assert!(
            !d.released(&road),
            "its own conflicts are drained, those of its lane-mates are not"
        );
        d.observe(&out(&mut lanes.iter().copied()), &road, &p);
        assert!(d.released(&road));
        // and everyone out releases it too
        let mut all = Drained::new(shared, &m, &road);
        let everyone: Vec<Known> = m.demand.iter().map(|a| at(&m, &a.id, 1e4)).collect();
        all.observe(&everyone, &road, &p);
        assert!(all.released(&road));
    }
}
