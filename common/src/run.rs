//! What every process of a run shares: the manifest and the derived road.
//!
//! The launcher writes `manifest.json` into the run directory; the world and
//! every agent read it, so all of them build the same network, the same
//! routes and the same conflict zones from the same scenario.
//!
//! [`RunRoad::new`] turns the routes' pairwise conflicts
//! ([`crate::road::find_conflicts`]) into the zones every process uses:
//!
//! 1. **Zones by place.** Conflicts whose points lie within
//!    [`SAME_POINT_M`] of each other are one zone ([`ConflictPoint`]): the
//!    three movements that join one exit lane of a four-way, everything
//!    that enters a roundabout at one arm against everything circulating
//!    past it, two lanes merging into a third at one point.
//! 2. **Classes.** Routes of a zone whose paths coincide just before the
//!    point are one class (one file): they follow each other there, they do
//!    not conflict. That is how the same-lane case (routes of one entry
//!    lane before their split, lanes already merged upstream) becomes
//!    car-following.
//! 3. **Extent.** Each route's stretch of the zone covers where the other
//!    classes' centre lines are nearer than `width + ε +`
//!    [`CLEARANCE_MARGIN_M`] ([`RoadLayout::extent`]), at least
//!    `Params::zone_half_m` either side of the point, the same for all routes
//!    of a class: a crossing at a shallow angle is longer than a right-angled
//!    one, and a lane change's zone starts where the two lanes converge,
//!    tens of metres before the join.
//! 4. **Chains and stop lines.** Along a route, a zone that begins less than
//!    [`PARK_ROOM_M`] past the point where the rear leaves the previous one
//!    is chained to it: a vehicle cannot wait between them, so its stop line
//!    for both is the first one's entry.
//! 5. **Shared paths.** Per pair of routes, the stretches they share (entry
//!    lane before the split, sub-path after a merge) and how far past each
//!    end they are still too close to be side by side: what the world's
//!    range sensor sees across ([`RunRoad::gap_ahead`]).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::consensus::{ConflictPoint, Member, Policy};
use crate::road::{ConflictKind, RoadLayout, Route};
use crate::scenario::{Arrival, Scenario};
use crate::shield;

/// How the world's clock advances.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Wait for every active agent's command before each step: bit-exact
    /// reproducible.
    Lockstep,
    /// Tick at wall-clock rate with each vehicle's latest command.
    Realtime,
}

/// `manifest.json`: the run's inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The validated scenario.
    pub scenario: Scenario,
    /// The seed the demand was drawn from.
    pub seed: u64,
    /// The drawn demand, sorted by time.
    pub demand: Vec<Arrival>,
    /// The agents' ordering policy.
    pub policy: Policy,
    /// The clock mode.
    pub mode: ClockMode,
    /// The run's key prefix.
    pub prefix: String,
    /// Version of the software that ran it.
    pub version: String,
}

/// How long (s of simulated time) before its arrival an agent must be up —
/// its beacon subscriptions declared — before the world lets the clock pass
/// that point. A beacon can only be heard by subscriptions that existed
/// when it was sent, and an agent's first decision uses beacons up to the
/// largest injected delay old; so in lockstep the agent's first snapshot is
/// complete, and a faulty run replays exactly. At least 2 s.
pub fn agent_ready_lead_s(m: &Manifest) -> f64 {
    let f = &m.scenario.faults;
    let ticks = match m.mode {
        ClockMode::Lockstep => f.delay + f.jitter + 3.0 + 2.0,
        ClockMode::Realtime => 0.0,
    };
    (ticks * m.scenario.params.tick_s).max(2.0)
}

/// How much more than `width + ε` (m) apart two centre lines must be for
/// vehicles on them to be side by side: zones are sized from
/// [`RoadLayout::extent`] at this clearance. 0.5 m covers what the
/// centre-line distance does not see: a footprint is a rectangle tangent to
/// its route at its centre, whose ends stand off a curve (0.17 m on a 15 m
/// ring) and whose corners sweep further.
pub const CLEARANCE_MARGIN_M: f64 = 0.5;

/// Conflict points closer than this (m) are one zone: the three movements
/// that join one exit lane, the routes that enter a roundabout at one arm
/// and those circulating past it, lanes that merge at one point.
pub const SAME_POINT_M: f64 = 0.5;

/// Least room (m) between two zones on a route for a vehicle to wait
/// between them: from its rear out of the first to its front at the
/// second's stop line. A vehicle the shield holds before a zone comes to
/// rest [`shield::STANDOFF_M`] before it, and 0.5 m more is margin. Zones
/// with less room between them are a *chain*: one stop line, before the
/// first.
pub const PARK_ROOM_M: f64 = shield::STANDOFF_M + 0.5;

/// How far (m) past the end of a shared sub-path the range sensor keeps
/// looking along the other route for a vehicle that has just parted: as far
/// as the two centre lines stay nearer than the zone clearance.
const TAIL_MAX_M: f64 = 60.0;

/// A stretch along which route `q`'s path is route `r`'s, seen from `r`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stretch {
    /// Where it starts on `r` (m).
    pub lo: f64,
    /// Where it ends on `r` (m).
    pub hi: f64,
    /// `s_r = s_q + offset` on the stretch (m).
    pub offset: f64,
    /// How far past `hi` (m, along `r`) the two centre lines stay nearer
    /// than the zone clearance: a vehicle that has just parted is still in
    /// the way there.
    pub tail: f64,
}

/// One zone on a route, as that route sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RouteZone {
    /// Index in [`RunRoad::points`].
    pub zone: usize,
    /// The route's member of the zone: entry, exit, stop line, class.
    pub member: Member,
    /// Whether the zone is chained to the previous one on the route (too
    /// little room to wait between them: see [`PARK_ROOM_M`]).
    pub chained: bool,
}

/// The road of a run, as every process derives it.
#[derive(Clone, Debug)]
pub struct RunRoad {
    /// Routes by index.
    pub routes: Vec<Route>,
    /// How the routes relate (conflicts, entry lanes, splits).
    pub layout: RoadLayout,
    /// Every conflict zone: the routes' pairwise conflicts grouped by place.
    pub points: Vec<ConflictPoint>,
    /// Per route, its zones in order of entry.
    pub stops: Vec<Vec<RouteZone>>,
    /// Per ordered pair of routes `(r, q)`, where `q`'s path is `r`'s.
    shared: BTreeMap<(usize, usize), Vec<Stretch>>,
}

impl RunRoad {
    /// Builds the network, finds its conflicts and sizes the zones; errors
    /// when the network cannot be built, a route passes one point twice, or
    /// a flow's vehicles would enter too close to their first zone to stop.
    pub fn new(scenario: &Scenario) -> Result<Self, String> {
        let (_, routes) = scenario.build_network().map_err(|e| e.to_string())?;
        let p = &scenario.params;
        let layout = RoadLayout::new(routes.clone());
        let clearance = p.width_m + p.epsilon_m + CLEARANCE_MARGIN_M;
        let shared = shared_stretches(&layout, clearance);

        // Group the pairwise conflicts by place.
        let cs = &layout.conflicts;
        let mut group: Vec<usize> = (0..cs.len()).collect();
        fn root(g: &mut [usize], mut i: usize) -> usize {
            while g[i] != i {
                g[i] = g[g[i]];
                i = g[i];
            }
            i
        }
        for i in 0..cs.len() {
            for j in i + 1..cs.len() {
                if (cs[i].point - cs[j].point).norm() <= SAME_POINT_M {
                    let (a, b) = (root(&mut group, i), root(&mut group, j));
                    group[a.max(b)] = a.min(b);
                }
            }
        }
        let mut clusters: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for i in 0..cs.len() {
            let r = root(&mut group, i);
            clusters.entry(r).or_default().push(i);
        }

        let mut points = Vec::with_capacity(clusters.len());
        for list in clusters.values() {
            // route -> (at, before, after)
            let mut by_route: BTreeMap<usize, (f64, f64, f64)> = BTreeMap::new();
            let mut merge = false;
            let (mut x, mut y) = (0.0, 0.0);
            for &ci in list {
                let c = &cs[ci];
                merge |= c.kind == ConflictKind::Merge;
                x += c.point.x / list.len() as f64;
                y += c.point.y / list.len() as f64;
                let ext = layout
                    .extent(ci, clearance)
                    .unwrap_or([[c.at[0]; 2], [c.at[1]; 2]]);
                for (k, side) in ext.iter().enumerate() {
                    let (r, at) = (c.routes[k], c.at[k]);
                    let e = by_route.entry(r).or_insert((at, 0.0, 0.0));
                    if (e.0 - at).abs() > 2.0 * SAME_POINT_M {
                        return Err(format!(
                            "route {:?} passes the conflict point at ({:.2}, {:.2}) twice (at {:.2} m and {:.2} m): a route may not loop through a junction",
                            routes[r].name, c.point.x, c.point.y, e.0, at
                        ));
                    }
                    e.1 = e.1.max(at - side[0]);
                    e.2 = e.2.max(side[1] - at);
                }
            }
            let rs: Vec<usize> = by_route.keys().copied().collect();
            // Classes: members whose paths coincide just before the point.
            let mut class: Vec<usize> = (0..rs.len()).collect();
            for a in 0..rs.len() {
                for b in a + 1..rs.len() {
                    let (ra, rb) = (rs[a], rs[b]);
                    let (at_a, at_b) = (by_route[&ra].0, by_route[&rb].0);
                    let into = shared.get(&(ra, rb)).is_some_and(|v| {
                        v.iter().any(|st| {
                            st.lo < at_a - 1e-3
                                && st.hi >= at_a - 1e-3
                                && (at_b + st.offset - at_a).abs() <= SAME_POINT_M
                        })
                    });
                    if into {
                        let (x, y) = (root(&mut class, a), root(&mut class, b));
                        class[x.max(y)] = x.min(y);
                    }
                }
            }
            let roots: Vec<usize> = (0..rs.len()).map(|i| root(&mut class, i)).collect();
            let mut ids: Vec<usize> = roots.clone();
            ids.sort_unstable();
            ids.dedup();
            let class_of = |i: usize| ids.iter().position(|&c| c == roots[i]).unwrap_or(0);
            let mut reach = vec![(p.zone_half_m, p.zone_half_m); ids.len()];
            for (i, r) in rs.iter().enumerate() {
                let (_, before, after) = by_route[r];
                let c = &mut reach[class_of(i)];
                c.0 = c.0.max(before);
                c.1 = c.1.max(after);
            }
            let members: Vec<Member> = rs
                .iter()
                .enumerate()
                .map(|(i, &r)| {
                    let at = by_route[&r].0;
                    let (before, after) = reach[class_of(i)];
                    Member {
                        route: r,
                        at,
                        class: class_of(i),
                        entry: at - before,
                        exit: at + after,
                        line: at - before,
                        from: None,
                    }
                })
                .collect();
            let half_m = reach
                .iter()
                .map(|&(b, a)| 0.5 * (b + a))
                .fold(p.zone_half_m, f64::max);
            points.push(ConflictPoint {
                x,
                y,
                merge,
                members,
                half_m,
            });
        }

        // Per route: zones by entry, chains, stop lines, upstream joins.
        let mut stops: Vec<Vec<RouteZone>> = vec![Vec::new(); routes.len()];
        for (zi, pt) in points.iter().enumerate() {
            for m in &pt.members {
                stops[m.route].push(RouteZone {
                    zone: zi,
                    member: *m,
                    chained: false,
                });
            }
        }
        for (r, list) in stops.iter_mut().enumerate() {
            list.sort_by(|a, b| {
                a.member
                    .entry
                    .total_cmp(&b.member.entry)
                    .then(a.zone.cmp(&b.zone))
            });
            let mut chain_exit = f64::NEG_INFINITY;
            let mut line = f64::NEG_INFINITY;
            for i in 0..list.len() {
                let m = list[i].member;
                let room = (m.entry - shield::STOP_MARGIN_M) - (chain_exit + p.length_m);
                let chained = i > 0 && room < PARK_ROOM_M;
                if !chained {
                    line = m.entry;
                    chain_exit = m.exit;
                } else {
                    chain_exit = chain_exit.max(m.exit);
                }
                let from = list[..i]
                    .iter()
                    .filter(|z| points[z.zone].merge && z.member.at < m.at - SAME_POINT_M)
                    .map(|z| z.member.at)
                    .fold(None, |acc: Option<f64>, a| {
                        Some(acc.map_or(a, |b| b.max(a)))
                    });
                list[i].chained = chained;
                list[i].member.line = line;
                list[i].member.from = from;
            }
            for z in list.iter() {
                if let Some(m) = points[z.zone].members.iter_mut().find(|m| m.route == r) {
                    *m = z.member;
                }
            }
        }

        // Every vehicle must enter stoppable before its first zone.
        for (k, f) in scenario.flows.iter().enumerate() {
            let Some(r) = routes.iter().position(|x| x.name == f.route) else {
                continue;
            };
            if let Some(first) = stops[r].first() {
                let need = shield::STOP_MARGIN_M + f.speed_max_mps.powi(2) / (2.0 * p.b_max_mps2);
                if first.member.line <= need {
                    return Err(format!(
                        "flows[{k}]: route {:?}'s first conflict zone begins {:.2} m from its start, but a vehicle entering at speed_max_mps = {} needs {:.2} m to stop before it",
                        f.route, first.member.line, f.speed_max_mps, need
                    ));
                }
            }
        }
        Ok(Self {
            routes,
            layout,
            points,
            stops,
            shared,
        })
    }

    /// The conflict zones on `route` and the point's route distance there,
    /// in order along it.
    pub fn points_on(&self, route: usize) -> Vec<(usize, f64)> {
        let mut v: Vec<(usize, f64)> = self
            .stops
            .get(route)
            .map(|l| l.iter().map(|z| (z.zone, z.member.at)).collect())
            .unwrap_or_default();
        v.sort_by(|a, b| a.1.total_cmp(&b.1));
        v
    }

    /// The zones on `route` in order of entry (empty for an unknown route).
    pub fn zones_on(&self, route: usize) -> &[RouteZone] {
        self.stops.get(route).map_or(&[], Vec::as_slice)
    }

    /// The bumper-to-bumper gap (m) from a vehicle at `s` on route `r` to a
    /// vehicle of length `length` (m) at `s_other` on route `other`, if the
    /// other is ahead of it on its path: on the same route, or on a stretch
    /// the two routes share (one entry lane before its split, or the
    /// sub-path after a merge), including the stretch just past a split
    /// where the paths are still too close to be side by side. Negative
    /// when the two overlap. `None` when the other is behind or elsewhere.
    pub fn gap_ahead(
        &self,
        r: usize,
        s: f64,
        other: usize,
        s_other: f64,
        length: f64,
    ) -> Option<f64> {
        if r == other {
            return (s_other > s).then_some(s_other - length - s);
        }
        self.shared
            .get(&(r, other))?
            .iter()
            .filter_map(|st| {
                let front = s_other + st.offset;
                let end = st.hi + st.tail;
                let on = front >= st.lo - 1e-9 && front - length < end;
                (on && front > s && s <= end).then_some(front - length - s)
            })
            .min_by(f64::total_cmp)
    }

    /// The stretches along which `other`'s path is `r`'s.
    pub fn shared(&self, r: usize, other: usize) -> &[Stretch] {
        self.shared.get(&(r, other)).map_or(&[], Vec::as_slice)
    }
}

/// Every stretch two routes share (entry lanes before their split, merges'
/// shared sub-paths), both ways round, with the tail past each end where
/// the paths are still nearer than `clearance` (m).
fn shared_stretches(layout: &RoadLayout, clearance: f64) -> BTreeMap<(usize, usize), Vec<Stretch>> {
    let mut out: BTreeMap<(usize, usize), Vec<Stretch>> = BTreeMap::new();
    let mut add = |r: usize, q: usize, lo_r: f64, lo_q: f64, len: f64| {
        for (a, b, lo_a, lo_b) in [(r, q, lo_r, lo_q), (q, r, lo_q, lo_r)] {
            let (pa, pb) = (&layout.routes[a].path, &layout.routes[b].path);
            let hi_a = lo_a + len;
            let hi_b = lo_b + len;
            let window = [hi_b - 1.0, hi_b + TAIL_MAX_M + clearance];
            let mut tail = 0.0;
            while tail < TAIL_MAX_M && hi_a + tail + 0.25 <= pa.length() {
                let pos = pa.pose_at(hi_a + tail + 0.25).position;
                if pb.distance_within(pos, window) >= clearance {
                    break;
                }
                tail += 0.25;
            }
            out.entry((a, b)).or_default().push(Stretch {
                lo: lo_a,
                hi: hi_a,
                offset: lo_a - lo_b,
                tail,
            });
        }
    };
    for sp in &layout.splits {
        add(sp.routes[0], sp.routes[1], 0.0, 0.0, sp.shared_m);
    }
    for c in &layout.conflicts {
        if c.kind == ConflictKind::Merge {
            add(c.routes[0], c.routes[1], c.at[0], c.at[1], c.shared_m);
        }
    }
    out
}
