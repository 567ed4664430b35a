//! What each vehicle's forward range sensor sees ([`ahead`]).

use etiquette_common::run::RunRoad;
use etiquette_common::wire::LEAD_RANGE_M;

use crate::{Status, Vehicle};

/// What each vehicle's forward range sensor sees (as the gap and the index
/// of the vehicle seen): the nearest vehicle
/// still on the road ahead of it on its path, within [`LEAD_RANGE_M`]. Its
/// path is its route, and anything on another route that shares the stretch
/// ahead: one entry lane before its split (and just after, while the two
/// paths are still too close to be side by side), or the sub-path after a
/// merge ([`RunRoad::gap_ahead`]). A vehicle still converging on a merge
/// from the other branch is not ahead on the path; the merge's zone keeps
/// the two apart until it has joined.
pub(crate) fn ahead(
    vehicles: &[Vehicle],
    road: &RunRoad,
    p: &etiquette_common::Params,
) -> Vec<Option<(f64, usize)>> {
    let present: Vec<usize> = (0..vehicles.len())
        .filter(|&i| vehicles[i].status != Status::Done)
        .collect();
    let mut out = vec![None; vehicles.len()];
    for &i in &present {
        let me = &vehicles[i];
        let mut best: Option<(f64, usize)> = None;
        for &j in &present {
            if j == i {
                continue;
            }
            let o = &vehicles[j];
            let Some(gap) = road.gap_ahead(me.route, me.state.s, o.route, o.state.s, p.length_m)
            else {
                continue;
            };
            if gap <= LEAD_RANGE_M && best.is_none_or(|(g, k)| gap < g || (gap == g && j < k)) {
                best = Some((gap, j));
            }
        }
        out[i] = best;
    }
    out
}
