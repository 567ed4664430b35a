//! The guards on an agent's command, after its plan: the shield at every
//! zone still ahead (with the turns of [`etiquette_common::turns`]) and
//! car-following on the range sensor.

use std::collections::BTreeMap;

use etiquette_common::run::{RouteZone, RunRoad};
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
    /// stoppable, and, where it is bound by its turn, only in its turn.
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
            let out_of_turn = binding.bound_at(z.member.line) && !self.turns.in_turn(k, colour);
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
