//! The zones an agent decides at together, and the plan that satisfies
//! all their orders: the next conflict zone on its route that it has not
//! yet left, and every zone after it that comes too soon to wait between.

use etiquette_common::consensus::Decision;
use etiquette_common::planner::{self, Approach, Plan};
use etiquette_common::run::{RouteZone, RunRoad, PARK_ROOM_M};
use etiquette_common::shield;
use etiquette_common::wire::Beacon;
use etiquette_common::Params;

/// Most zones of one chain an agent decides at each tick (each is one
/// exact solve); zones further along the chain are left to the shield.
const MAX_CHAIN: usize = 6;

/// For a vehicle whose front is at route distance `s` (m), moving at `v`
/// (m/s), along `zones` (its route's, in order): the index of the next zone
/// it has not yet left, and the chain that starts there.
pub(crate) fn next_chain<'z>(
    zones: &'z [RouteZone],
    s: f64,
    v: f64,
    p: &Params,
) -> (Option<usize>, &'z [RouteZone]) {
    // decide at the next zone not yet left, and at every zone chained to
    // it (zones it cannot wait between): its plan must satisfy each one's
    // order
    let next = zones.iter().position(|z| s - p.length_m < z.member.exit);
    // ... and at the zones after it that come too soon to wait for
    // comfortably: less room than the planner's shortest comfortable
    // stop from the speed it will cross at (its braking phase peaks at
    // (2/3)·v²/length, so it needs (2/3)·v²/b_comf, not the v²/(2·b_comf)
    // of a constant deceleration: judged by the latter, a vehicle left a
    // merge with a plan that could no longer wait at the next one).
    // Their orders delay its plan as a chain's do; its stop line stays
    // where the geometry puts it.
    let v_ref = v.max(p.v_cross_mps);
    let soon = PARK_ROOM_M + (2.0 / 3.0) * v_ref * v_ref / p.b_comf_mps2;
    let chain: &'z [RouteZone] = match next {
        Some(i) => {
            let mut j = i + 1;
            let mut exit = zones[i].member.exit;
            while j < zones.len() && j < i + MAX_CHAIN {
                let z = &zones[j].member;
                let room = (z.entry - shield::STOP_MARGIN_M) - (exit + p.length_m);
                if !zones[j].chained && room >= soon {
                    break;
                }
                exit = exit.max(z.exit);
                j += 1;
            }
            &zones[i..j]
        }
        None => &[],
    };
    (next, chain)
}

/// The head's plan under the orders `decisions` at `chain`'s zones, from
/// the vehicle's own published state `own`, delayed if a later zone of the
/// chain requires it. The shield lets a vehicle past zone j's stop line
/// only once those ahead of it there are out, so the plan must not reach
/// that line before t_req_j: the head entered no earlier than t_req_j −
/// (from the head's entry to zone j's line)/v_max. For a zone chained to
/// the head (one line for both) that is t_req_j itself.
///
/// The plan, its required entry (s, relative to the snapshot), whether it
/// is delayed, and whether a later zone of the chain holds it back further
/// than the head's own order does; `None` without an order at the head or
/// a feasible plan.
/// The parameters of head zone `h` (its own half-length) and the
/// vehicle's approach to it from its published state `own`.
pub(crate) fn head_approach(
    h: &RouteZone,
    own: &Beacon,
    road: &RunRoad,
    p: &Params,
) -> (Params, Approach) {
    let zone_p = Params {
        zone_half_m: road.points[h.zone].half_m,
        ..*p
    };
    let ap = Approach {
        entry_m: h.member.entry - own.s,
        speed_mps: own.v.clamp(0.0, p.v_max_mps),
    };
    (zone_p, ap)
}

pub(crate) fn ordered_plan(
    chain: &[RouteZone],
    decisions: &[(RouteZone, Decision)],
    own: Option<&Beacon>,
    road: &RunRoad,
    p: &Params,
) -> Option<(Plan, f64, bool, bool)> {
    let h = chain.first()?;
    let (hz, hd) = decisions.first().filter(|(z, _)| z.zone == h.zone)?;
    let own = own?;
    let need = decisions
        .iter()
        .map(|(z, d)| d.t_req - (z.member.line - hz.member.entry).max(0.0) / p.v_max_mps)
        .fold(hd.t_req, f64::max);
    let (zone_p, ap) = head_approach(hz, own, road, p);
    let plan = if need <= hd.plan.t_in + 1e-9 {
        hd.plan
    } else {
        planner::plan(&ap, need, None, &zone_p)?
    };
    let delayed = plan.t_in > planner::free_entry(&ap, &zone_p).t_in + 0.05;
    // a later zone of the chain holds the vehicle back further than
    // the head's own order does
    let held_by_chain = need > hd.t_req.max(hd.plan.t_in) + 1e-6;
    Some((plan, need, delayed, held_by_chain))
}
