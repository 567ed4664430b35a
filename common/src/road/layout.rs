//! How a scenario's routes relate ([`RoadLayout`]): conflicts per route,
//! entry lanes, splits, and the stretches about each conflict point.

use super::conflicts::relate;
use super::{Conflict, ConflictKind, Point, Route, Split, TOLERANCE_M};

/// Routes that start at the same point: vehicles enter them through one
/// queue, in one file, and keep that file until their paths split (see
/// [`Split`]).
#[derive(Clone, Debug, PartialEq)]
pub struct EntryLane {
    /// The common start point (m).
    pub start: Point,
    /// The routes' indices, ascending.
    pub routes: Vec<usize>,
}

/// One conflict as seen from one of its routes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RouteConflict {
    /// Index of the conflict in [`RoadLayout::conflicts`].
    pub conflict: usize,
    /// Crossing or merge.
    pub kind: ConflictKind,
    /// The conflict point's route distance (m) on this route.
    pub at_m: f64,
    /// The other route.
    pub other: usize,
    /// The conflict point's route distance (m) on the other route.
    pub other_at_m: f64,
    /// For a merge, the length (m) of the shared sub-path that follows the
    /// conflict point on both routes; 0 for a crossing.
    pub shared_m: f64,
}

/// How a scenario's routes relate, derived from their geometry once: the
/// conflicts between them, which routes share an entry lane, and where
/// routes of one entry lane part.
///
/// This is what a consumer of the road needs besides the routes' paths:
///
/// - [`RoadLayout::conflicts_on`]: a route's conflict points, in order
///   along it, each with the other route and its distance there. A merge
///   also gives the length of the sub-path shared after the join: the
///   merge's order holds on all of it (car-following).
/// - [`RoadLayout::lane_of`] and [`RoadLayout::lanes`]: routes that start at
///   the same point are one [`EntryLane`]. They are not in conflict with
///   each other: they form one queue at the entrance and one file until
///   their paths part, which [`RoadLayout::split`] says.
#[derive(Clone, Debug)]
pub struct RoadLayout {
    /// The routes, by index.
    pub routes: Vec<Route>,
    /// Every conflict, as [`find_conflicts`] returns them.
    ///
    /// [`find_conflicts`]: super::find_conflicts
    pub conflicts: Vec<Conflict>,
    /// Every pair of routes with a common start, sorted by route indices.
    pub splits: Vec<Split>,
    /// The entry lanes, ordered by their lowest route index.
    pub lanes: Vec<EntryLane>,
    /// Per route, its index in `lanes`.
    lane_of: Vec<usize>,
}

impl RoadLayout {
    /// Relates every pair of `routes` from their paths alone.
    pub fn new(routes: Vec<Route>) -> Self {
        let (conflicts, splits) = relate(&routes);
        let mut lanes: Vec<EntryLane> = Vec::new();
        let mut lane_of = Vec::with_capacity(routes.len());
        for (i, r) in routes.iter().enumerate() {
            let start = r.path.start();
            match lanes
                .iter()
                .position(|l| (l.start - start).norm() <= TOLERANCE_M)
            {
                Some(k) => {
                    lanes[k].routes.push(i);
                    lane_of.push(k);
                }
                None => {
                    lane_of.push(lanes.len());
                    lanes.push(EntryLane {
                        start,
                        routes: vec![i],
                    });
                }
            }
        }
        Self {
            routes,
            conflicts,
            splits,
            lanes,
            lane_of,
        }
    }

    /// The entry lane (an index in [`RoadLayout::lanes`]) of `route`, or
    /// `None` for a route index out of range.
    pub fn lane_of(&self, route: usize) -> Option<usize> {
        self.lane_of.get(route).copied()
    }

    /// Where routes `a` and `b` part, if they start at the same point.
    pub fn split(&self, a: usize, b: usize) -> Option<&Split> {
        let key = [a.min(b), a.max(b)];
        self.splits.iter().find(|s| s.routes == key)
    }

    /// The conflicts on `route`, in order along it (ties by conflict index).
    pub fn conflicts_on(&self, route: usize) -> Vec<RouteConflict> {
        let mut v: Vec<RouteConflict> = self
            .conflicts
            .iter()
            .enumerate()
            .filter_map(|(conflict, c)| {
                let side = c.routes.iter().position(|&r| r == route)?;
                Some(RouteConflict {
                    conflict,
                    kind: c.kind,
                    at_m: c.at[side],
                    other: c.routes[1 - side],
                    other_at_m: c.at[1 - side],
                    shared_m: c.shared_m,
                })
            })
            .collect();
        v.sort_by(|x, y| x.at_m.total_cmp(&y.at_m).then(x.conflict.cmp(&y.conflict)));
        v
    }
}

/// How far (m) [`RoadLayout::extent`] looks from a conflict point, each way.
pub const EXTENT_MAX_M: f64 = 200.0;

impl RoadLayout {
    /// The stretch of each of conflict `conflict`'s routes, about its
    /// conflict point, along which the other route's centre line is nearer
    /// than `clearance_m`: `[[from, to]; 2]` in route distance (m), in the
    /// order of [`Conflict::routes`]. `None` for an unknown conflict or a
    /// clearance that is not positive and finite.
    ///
    /// Two vehicles whose centre lines are nearer than their width plus
    /// the separation margin cannot be beside each other, so a consumer
    /// sizing a conflict zone should cover at least this stretch, which the
    /// conflict point alone does not show: a crossing at a shallow angle is
    /// near for longer than a right-angled one (`clearance_m / sin θ` each
    /// side), and on a merge the paths converge well before they join (a
    /// lane change is within 2.8 m of its target lane for the last ~40 m of
    /// a 60 m taper). For a merge the stretch ends at the join point; after
    /// it the routes share their path for [`Conflict::shared_m`].
    ///
    /// Found by marching 0.25 m steps from the point, then bisecting to
    /// 1 mm; it looks at most [`EXTENT_MAX_M`] each way, and only at the
    /// other route's path within that distance of its own conflict point.
    pub fn extent(&self, conflict: usize, clearance_m: f64) -> Option<[[f64; 2]; 2]> {
        let c = self.conflicts.get(conflict)?;
        if !(clearance_m.is_finite() && clearance_m > 0.0) {
            return None;
        }
        let mut out = [[0.0; 2]; 2];
        for (k, stretch) in out.iter_mut().enumerate() {
            let path = &self.routes.get(c.routes[k])?.path;
            let other = &self.routes.get(c.routes[1 - k])?.path;
            let at = c.at[k];
            let window = [
                c.at[1 - k] - EXTENT_MAX_M - clearance_m,
                c.at[1 - k] + EXTENT_MAX_M,
            ];
            let near =
                |s: f64| other.distance_within(path.pose_at(s).position, window) < clearance_m;
            let edge = |towards: f64| {
                let limit = (at + towards * EXTENT_MAX_M).clamp(0.0, path.length());
                let step = 0.25 * towards;
                let (mut inside, mut s) = (at, at + step);
                while (s - limit) * towards < 0.0 && near(s) {
                    inside = s;
                    s += step;
                }
                if (s - limit) * towards >= 0.0 {
                    if near(limit) {
                        return limit;
                    }
                    s = limit;
                }
                // `inside` is near, `s` is not: bisect.
                while (s - inside).abs() > 1e-3 {
                    let mid = 0.5 * (s + inside);
                    if near(mid) {
                        inside = mid;
                    } else {
                        s = mid;
                    }
                }
                inside
            };
            let to = match c.kind {
                ConflictKind::Crossing => edge(1.0),
                ConflictKind::Merge => at,
            };
            *stretch = [edge(-1.0), to];
        }
        Some(out)
    }
}
