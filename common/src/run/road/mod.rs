//! The road of a run, derived alike by every process from the scenario.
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

use crate::consensus::{ConflictPoint, Join, Member};
use crate::road::{Point, RoadLayout, Route};
use crate::scenario::Scenario;
use crate::shield;

mod near;

use near::{contacts, shared_stretches, Boxed};

/// Added (m) to the clearance two centre lines need for vehicles on them to
/// be side by side, for rounding and for the sampling of the paths.
pub const CLEARANCE_MARGIN_M: f64 = 0.1;

/// How far (m) a footprint sticks out beyond `width/2` from its route's
/// centre line where the route curves at radius `radius_m` (m): the
/// rectangle is tangent to the curve at its centre, so its outer corners
/// stand off the curve by `√((R + W/2)² + (L/2)²) − (R + W/2)`; 0.35 m on a
/// 6.25 m right turn, 0.24 m on a 9.75 m left turn, 0 on a straight.
pub fn footprint_bulge_m(radius_m: f64, length_m: f64, width_m: f64) -> f64 {
    if !radius_m.is_finite() {
        return 0.0;
    }
    let outer = radius_m + 0.5 * width_m;
    outer.hypot(0.5 * length_m) - outer
}

/// Where each route bends: per route, its inner vertices' route distances
/// (m) and the radius (m) the path turns at there (segment length per
/// radian of turn).
#[derive(Clone, Debug)]
struct Bends(Vec<Vec<(f64, f64)>>);

impl Bends {
    fn new(routes: &[Route]) -> Self {
        Self(
            routes
                .iter()
                .map(|r| {
                    let pts = r.path.points();
                    let mut s = 0.0;
                    let mut out = Vec::new();
                    for w in pts.windows(3) {
                        let (a, b) = (w[1] - w[0], w[2] - w[1]);
                        s += a.norm();
                        let turn = (a.x * b.y - a.y * b.x).atan2(a.dot(&b)).abs();
                        if turn > 1e-9 {
                            out.push((s, 0.5 * (a.norm() + b.norm()) / turn));
                        }
                    }
                    out
                })
                .collect(),
        )
    }

    /// The tightest radius (m) of `route` within `reach` (m) of route
    /// distance `s`: infinite where it runs straight.
    fn radius_near(&self, route: usize, s: f64, reach: f64) -> f64 {
        self.0.get(route).map_or(f64::INFINITY, |v| {
            let lo = v.partition_point(|&(x, _)| x < s - reach);
            v[lo..]
                .iter()
                .take_while(|&&(x, _)| x <= s + reach)
                .map(|&(_, r)| r)
                .fold(f64::INFINITY, f64::min)
        })
    }
}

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
    /// The entry lane of `route`: routes that start at the same point
    /// share one, and one queue outside the network.
    pub fn entry_lane(&self, route: usize) -> usize {
        self.layout.lane_of(route).unwrap_or(route)
    }

    /// Which of `count` shards (`--shard I/N`) runs the vehicles of each
    /// route, by index: the network's entry lanes, sorted by where they
    /// begin (west to east, then south to north), cut into `count`
    /// contiguous blocks of nearly equal size, so that lanes entering near
    /// each other share a host. Every process computes it alike from the
    /// scenario. An error when there are fewer entry lanes than shards.
    pub fn shards_of_routes(&self, count: usize) -> Result<Vec<usize>, String> {
        let mut lanes: Vec<(usize, Point)> = Vec::new();
        for (r, route) in self.routes.iter().enumerate() {
            let lane = self.entry_lane(r);
            if !lanes.iter().any(|(l, _)| *l == lane) {
                lanes.push((lane, route.path.pose_at(0.0).position));
            }
        }
        if count == 0 || count > lanes.len() {
            return Err(format!(
                "{count} shards for {} entry lanes: each shard needs a lane of its own",
                lanes.len()
            ));
        }
        lanes.sort_by(|(la, a), (lb, b)| {
            a.x.total_cmp(&b.x)
                .then(a.y.total_cmp(&b.y))
                .then(la.cmp(lb))
        });
        let shard_of_lane = |lane: usize| {
            let rank = lanes.iter().position(|(l, _)| *l == lane).unwrap_or(0);
            rank * count / lanes.len()
        };
        Ok((0..self.routes.len())
            .map(|r| shard_of_lane(self.entry_lane(r)))
            .collect())
    }

    /// Builds the network, finds its conflicts and sizes the zones; errors
    /// when the network cannot be built, a route passes one point twice, or
    /// a flow's vehicles would enter too close to their first zone to stop.
    pub fn new(scenario: &Scenario) -> Result<Self, String> {
        let (_, routes) = scenario.build_network().map_err(|e| e.to_string())?;
        let p = &scenario.params;
        let layout = RoadLayout::new(routes.clone());
        // How near two centre lines may come, at route distances `sa` on
        // `a` and `sb` on `b`, with vehicles side by side on them: width, ε,
        // and what each footprint sticks out where its route bends.
        let bends = Bends::new(&routes);
        let clearance = |a: usize, sa: f64, b: usize, sb: f64| {
            let bulge = |r: usize, s: f64| {
                footprint_bulge_m(
                    bends.radius_near(r, s, 0.5 * p.length_m),
                    p.length_m,
                    p.width_m,
                )
            };
            p.width_m + p.epsilon_m + CLEARANCE_MARGIN_M + bulge(a, sa) + bulge(b, sb)
        };
        // no pair needs more: the tightest bend's bulge on both sides
        let clearance_max = p.width_m
            + p.epsilon_m
            + CLEARANCE_MARGIN_M
            + 2.0 * footprint_bulge_m(0.0, p.length_m, p.width_m);
        let paths: Vec<Boxed<'_>> = layout.routes.iter().map(|r| Boxed::new(&r.path)).collect();
        let shared = shared_stretches(&layout, &paths, &clearance);
        let cs = contacts(&layout, &paths, &shared, &clearance, clearance_max);

        // Group the pairwise contacts by place.
        let mut group: Vec<usize> = (0..cs.len()).collect();
        fn root(g: &mut [usize], mut i: usize) -> usize {
            while g[i] != i {
                g[i] = g[g[i]];
                i = g[i];
            }
            i
        }
        // (a component's root is its least index, whatever the order of
        // the unions: so pairs may be taken in order of x, and only those
        // less than SAME_POINT_M apart in x, with a margin for rounding)
        let mut by_x: Vec<usize> = (0..cs.len()).collect();
        by_x.sort_by(|&i, &j| cs[i].point.x.total_cmp(&cs[j].point.x));
        for (n, &i) in by_x.iter().enumerate() {
            for &j in by_x[n + 1..]
                .iter()
                .take_while(|&&j| cs[j].point.x - cs[i].point.x <= SAME_POINT_M + 1e-9)
            {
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
                merge |= c.merge;
                x += c.point.x / list.len() as f64;
                y += c.point.y / list.len() as f64;
                for (k, side) in c.extent.iter().enumerate() {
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
                        clear: at + after,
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
                joins: Vec::new(),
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
            for (i, z) in list.iter_mut().enumerate() {
                let m = z.member;
                let room = (m.entry - shield::STOP_MARGIN_M) - (chain_exit + p.length_m);
                let chained = i > 0 && room < PARK_ROOM_M;
                if !chained {
                    line = m.entry;
                    chain_exit = m.exit;
                } else {
                    chain_exit = chain_exit.max(m.exit);
                }
                z.chained = chained;
                z.member.line = line;
            }
            // every zone of a chain is cleared where its last exit is:
            // backwards, up to each chain's first zone
            let mut clear = f64::NEG_INFINITY;
            for z in list.iter_mut().rev() {
                clear = clear.max(z.member.exit);
                z.member.clear = clear;
                if !z.chained {
                    clear = f64::NEG_INFINITY;
                }
            }
            for (i, z) in list.iter().enumerate() {
                let joins: Vec<Join> = list[..i]
                    .iter()
                    .filter(|u| points[u.zone].merge && u.member.at < z.member.at - SAME_POINT_M)
                    .map(|u| Join {
                        route: r,
                        at: u.member.at,
                        zone: u.zone,
                        class: u.member.class,
                    })
                    .collect();
                let pt = &mut points[z.zone];
                if let Some(m) = pt.members.iter_mut().find(|m| m.route == r) {
                    *m = z.member;
                }
                pt.joins.extend(joins);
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

    /// How far (m of route distance from their common start) a vehicle on
    /// route `a` keeps one file behind vehicles on route `b`: without end on
    /// one route; for two routes of one entry lane, to the end of the
    /// stretch they share from their start, the tail past their split
    /// included, where its range sensor still sees a vehicle on `b` ahead
    /// ([`RunRoad::gap_ahead`]); `None` for routes of different lanes.
    /// Within it, the two routes measure route distance alike, and a
    /// vehicle on `a` never overtakes one on `b` that entered before it.
    pub fn one_file_until(&self, a: usize, b: usize) -> Option<f64> {
        if a == b {
            return Some(f64::INFINITY);
        }
        // (the lane test first: the shield asks this of every pair of
        // vehicles it judges, and most are of different lanes)
        if self.layout.lane_of(a)? != self.layout.lane_of(b)? {
            return None;
        }
        self.layout.split(a, b)?;
        self.shared(a, b)
            .iter()
            .find(|st| st.lo.abs() < 1e-9 && st.offset.abs() < 1e-9)
            .map(|st| st.hi + st.tail)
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
