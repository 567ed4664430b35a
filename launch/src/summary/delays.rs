//! Delays against the free pace: each vehicle's, and their spread per
//! route and per driver class.

use std::collections::BTreeMap;

use etiquette_common::planner::{free_entry, Approach};
use etiquette_common::run::{Manifest, RunRoad};
use etiquette_common::scenario::Arrival;
use etiquette_common::Params;
use serde::Serialize;

/// The time (s) a vehicle arriving at `speed_mps` takes at its free pace —
/// its own energy-optimal approach, entry speed at least `v_c`, no order
/// delaying it — to bring its front `x_m` (m) along its route.
fn free_time(x_m: f64, speed_mps: f64, p: &Params) -> f64 {
    let ap = Approach {
        entry_m: x_m,
        speed_mps: speed_mps.clamp(0.0, p.v_max_mps),
    };
    free_entry(&ap, p).t_in
}

/// Each vehicle's delay (s): its recorded zone exit time (`exits`, by id:
/// the last zone it left) against the time its free pace from its arrival
/// would have taken its rear out of the last zone on its route; queueing
/// outside the arm included. Vehicles that never exited, or whose route has
/// no conflict zone, have none. In demand order.
pub fn free_pace_delays<'m>(
    m: &'m Manifest,
    road: &RunRoad,
    exits: &BTreeMap<String, f64>,
) -> Vec<(&'m Arrival, f64)> {
    let p = m.scenario.params;
    let mut delays = Vec::new();
    for a in &m.demand {
        let Some(&t_exit) = exits.get(a.id.as_str()) else {
            continue;
        };
        let Some(last) = road
            .zones_on(a.route_index)
            .iter()
            .map(|z| z.member.exit)
            .reduce(f64::max)
        else {
            continue;
        };
        let free = free_time(last + p.length_m, a.speed_mps, &p);
        delays.push((a, (t_exit - (a.time_s + free)).max(0.0)));
    }
    delays
}

/// Each vehicle's delay (s) over its whole route: the time its rear left
/// the network (`done`, by id) against the time its free pace from its
/// arrival would have taken, queueing outside the arm included. Vehicles
/// that did not leave have none. In demand order.
pub fn route_delays<'m>(
    m: &'m Manifest,
    road: &RunRoad,
    done: &BTreeMap<String, f64>,
) -> Vec<(&'m Arrival, f64)> {
    let p = m.scenario.params;
    m.demand
        .iter()
        .filter_map(|a| {
            let t_done = done.get(a.id.as_str())?;
            let len = road.routes.get(a.route_index)?.path.length();
            let free = free_time(len + p.length_m, a.speed_mps, &p);
            Some((a, (t_done - (a.time_s + free)).max(0.0)))
        })
        .collect()
}

/// The delays of one group of the vehicles that left: those of one route,
/// or of one driver class.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DelayGroup {
    /// `route` or `drivers`.
    pub by: String,
    /// The route's name, or the driver class's (`normal` for a normal ξ).
    pub name: String,
    /// Vehicles of the group that left.
    pub vehicles: usize,
    /// Their mean delay (s).
    pub mean_delay_s: f64,
    /// Its 95th percentile (s).
    pub p95_delay_s: f64,
    /// The largest (s).
    pub max_delay_s: f64,
}

pub(super) fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// The 95th percentile of sorted `v` (nearest rank; 0 when empty).
pub(super) fn p95_of(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v[((v.len() as f64 * 0.95).ceil() as usize).clamp(1, v.len()) - 1]
    }
}

/// The delays of `per_vehicle` (each vehicle with its delay, s) per route
/// and per driver class (`classes`, by vehicle id: the record's
/// `drivers.json`; a vehicle without a class is only in its route's
/// group). The driver classes come first, then the routes, each in name
/// order.
pub(super) fn delay_groups(
    per_vehicle: &[(&Arrival, f64)],
    classes: &BTreeMap<String, String>,
) -> Vec<DelayGroup> {
    let mut groups: BTreeMap<(&str, String), Vec<f64>> = BTreeMap::new();
    for (a, d) in per_vehicle {
        groups
            .entry(("route", a.route.clone()))
            .or_default()
            .push(*d);
        if let Some(c) = classes.get(a.id.as_str()) {
            groups.entry(("drivers", c.clone())).or_default().push(*d);
        }
    }
    groups
        .into_iter()
        .map(|((by, name), mut v)| {
            v.sort_by(f64::total_cmp);
            DelayGroup {
                by: by.to_owned(),
                name,
                vehicles: v.len(),
                mean_delay_s: mean(&v),
                p95_delay_s: p95_of(&v),
                max_delay_s: v.last().copied().unwrap_or(0.0),
            }
        })
        .collect()
}
