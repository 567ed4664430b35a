//! Where two routes cross or merge, and where routes with a common start
//! part: found from their paths alone ([`find_conflicts`]).

use nalgebra::Vector2;

use super::polyline::Segment;
use super::{Point, Polyline, Route, TOLERANCE_M};

/// How two routes meet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConflictKind {
    /// The paths cross at a point.
    Crossing,
    /// The paths join and then share a sub-path.
    Merge,
}

/// A place where two routes meet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conflict {
    /// Crossing or merge.
    pub kind: ConflictKind,
    /// Indices of the two routes in the slice given to [`find_conflicts`],
    /// lower first.
    pub routes: [usize; 2],
    /// Route distance (m) along each route of the conflict point: for a
    /// crossing the intersection point; for a merge the point where the two
    /// paths join.
    pub at: [f64; 2],
    /// For a merge, the length (m) of the shared sub-path; 0 for a crossing.
    /// Along route `routes[i]` the shared sub-path is
    /// `[at[i], at[i] + shared_m]`.
    pub shared_m: f64,
    /// The conflict point (m).
    pub point: Point,
}

impl Conflict {
    /// The conflict point's route distance (m) on `route`, if the conflict
    /// involves it.
    pub fn at_on(&self, route: usize) -> Option<f64> {
        self.routes
            .iter()
            .position(|&r| r == route)
            .map(|i| self.at[i])
    }

    /// The route this conflict pits `route` against, if it involves
    /// `route`.
    pub fn other(&self, route: usize) -> Option<usize> {
        match self.routes {
            [a, b] if a == route => Some(b),
            [a, b] if b == route => Some(a),
            _ => None,
        }
    }
}

/// Two routes that start at the same point (one [`EntryLane`]) and where
/// they part.
///
/// [`EntryLane`]: super::EntryLane
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Split {
    /// Indices of the two routes, lower first.
    pub routes: [usize; 2],
    /// Length (m) of the sub-path they share from their common start: 0 if
    /// they only share the start point. Up to this route distance (the same
    /// on both) they are one lane, and a vehicle on one cannot overtake a
    /// vehicle on the other.
    pub shared_m: f64,
    /// Where they part (m).
    pub point: Point,
}

/// A shared sub-path: route-distance intervals (m) along the two paths.
#[derive(Clone, Copy, Debug)]
struct Shared {
    a: [f64; 2],
    b: [f64; 2],
}

impl Shared {
    /// Whether the point at route distances `(sa, sb)` lies on this
    /// sub-path, its ends included.
    fn contains(&self, sa: f64, sb: f64) -> bool {
        let within = |s: f64, [lo, hi]: [f64; 2]| s >= lo - TOLERANCE_M && s <= hi + TOLERANCE_M;
        within(sa, self.a) && within(sb, self.b)
    }

    /// Whether it starts at both paths' starts.
    fn starts_at_both_starts(&self) -> bool {
        self.a[0] <= TOLERANCE_M && self.b[0] <= TOLERANCE_M
    }
}

/// Every conflict between every pair of `routes`, from their paths alone,
/// sorted by route indices, then by route distance along the first route,
/// then along the second.
///
/// - A **crossing** is a point where the two paths meet that is not on a
///   shared sub-path. Besides proper crossings this conservatively includes
///   touches (a route ending on another's path); points met at two
///   segments' common vertex are reported once.
/// - A **merge** is a maximal shared sub-path (collinear overlapping
///   segments travelled in the same direction, such as common edges),
///   reported once, at its start; the points where the paths join and
///   split are not crossings.
///
/// Not conflicts: a diverge (the paths share a sub-path from both their
/// starts, or only their common start point, then split; see [`Split`]),
/// and collinear overlaps travelled in opposite directions (lanes are
/// directed; a network should not contain them). Centre lines that pass
/// close to each other without meeting are not conflicts either: a network
/// must keep such lanes far enough apart for the vehicles' width.
/// Routes are compared pairwise, segment by segment, skipping segments
/// whose bounding boxes are apart: fine for the tens of routes and
/// hundreds of segments of a scenario.
pub fn find_conflicts(routes: &[Route]) -> Vec<Conflict> {
    relate(routes).0
}

/// The conflicts ([`find_conflicts`]) and the splits of routes with a
/// common start, in one pass over the pairs.
pub(super) fn relate(routes: &[Route]) -> (Vec<Conflict>, Vec<Split>) {
    let mut conflicts = Vec::new();
    let mut splits = Vec::new();
    for (i, a) in routes.iter().enumerate() {
        for (j, b) in routes.iter().enumerate().skip(i + 1) {
            if let Some(split) = path_conflicts(&a.path, &b.path, [i, j], &mut conflicts) {
                splits.push(split);
            }
        }
    }
    conflicts.sort_by(|x, y| {
        x.routes
            .cmp(&y.routes)
            .then(x.at[0].total_cmp(&y.at[0]))
            .then(x.at[1].total_cmp(&y.at[1]))
    });
    (conflicts, splits)
}

/// Appends the conflicts between paths `a` and `b` to `out`; returns where
/// they part if they start at the same point.
fn path_conflicts(
    a: &Polyline,
    b: &Polyline,
    routes: [usize; 2],
    out: &mut Vec<Conflict>,
) -> Option<Split> {
    let mut pieces = Vec::new();
    let mut points = Vec::new();
    let b_segments: Vec<(Segment, [Point; 2])> = b.segments().map(|s| (s, s.bounds())).collect();
    for sa in a.segments() {
        let [lo, hi] = sa.bounds();
        for (sb, [blo, bhi]) in &b_segments {
            let apart = blo.x > hi.x + TOLERANCE_M
                || bhi.x < lo.x - TOLERANCE_M
                || blo.y > hi.y + TOLERANCE_M
                || bhi.y < lo.y - TOLERANCE_M;
            if apart {
                continue;
            }
            if let Some(piece) = collinear_overlap(&sa, sb) {
                pieces.push(piece);
            } else if let Some(p) = intersection(&sa, sb) {
                points.push(p);
            }
        }
    }

    // Join the pieces into maximal shared sub-paths.
    pieces.sort_by(|x, y| x.a[0].total_cmp(&y.a[0]));
    let mut shared: Vec<Shared> = Vec::new();
    for p in pieces {
        match shared.last_mut() {
            Some(last)
                if (p.a[0] - last.a[1]).abs() <= TOLERANCE_M
                    && (p.b[0] - last.b[1]).abs() <= TOLERANCE_M =>
            {
                last.a[1] = p.a[1];
                last.b[1] = p.b[1];
            }
            _ => shared.push(p),
        }
    }
    for s in &shared {
        if !s.starts_at_both_starts() {
            out.push(Conflict {
                kind: ConflictKind::Merge,
                routes,
                at: [s.a[0], s.b[0]],
                shared_m: s.a[1] - s.a[0],
                point: a.pose_at(s.a[0]).position,
            });
        }
    }

    let at_start = |sa: f64, sb: f64| sa <= TOLERANCE_M && sb <= TOLERANCE_M;
    let mut crossings: Vec<(f64, f64, Point)> = Vec::new();
    for (sa, sb, point) in points {
        let near = |&(xa, xb, _): &(f64, f64, Point)| {
            (xa - sa).abs() <= TOLERANCE_M && (xb - sb).abs() <= TOLERANCE_M
        };
        if at_start(sa, sb)
            || shared.iter().any(|s| s.contains(sa, sb))
            || crossings.iter().any(near)
        {
            continue;
        }
        crossings.push((sa, sb, point));
    }
    out.extend(crossings.into_iter().map(|(sa, sb, point)| Conflict {
        kind: ConflictKind::Crossing,
        routes,
        at: [sa, sb],
        shared_m: 0.0,
        point,
    }));

    if (a.start() - b.start()).norm() > TOLERANCE_M {
        return None;
    }
    let shared_m = shared
        .iter()
        .find(|s| s.starts_at_both_starts())
        .map_or(0.0, |s| s.a[1] - s.a[0]);
    Some(Split {
        routes,
        shared_m,
        point: a.pose_at(shared_m).position,
    })
}

/// 2-D cross product.
fn cross(u: Vector2<f64>, v: Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

/// The stretch two segments share, if they lie on one line, point the same
/// way and overlap by more than [`TOLERANCE_M`].
fn collinear_overlap(a: &Segment, b: &Segment) -> Option<Shared> {
    let off_line = |p: Point| cross(a.dir, p - a.start).abs() > TOLERANCE_M;
    if a.dir.dot(&b.dir) <= 0.0 || off_line(b.start) || off_line(b.start + b.dir * b.len) {
        return None;
    }
    // b's start, in metres along a from a's start.
    let t0 = (b.start - a.start).dot(&a.dir);
    let lo = t0.max(0.0);
    let hi = (t0 + b.len).min(a.len);
    (hi - lo > TOLERANCE_M).then_some(Shared {
        a: [a.s0 + lo, a.s0 + hi],
        b: [b.s0 + lo - t0, b.s0 + hi - t0],
    })
}

/// Where two non-parallel segments meet: route distances (m) along each
/// path and the point.
fn intersection(a: &Segment, b: &Segment) -> Option<(f64, f64, Point)> {
    let sin = cross(a.dir, b.dir);
    if sin.abs() < 1e-12 {
        return None; // parallel: collinear overlaps are merges
    }
    let qp = b.start - a.start;
    let t = cross(qp, b.dir) / sin; // metres along a
    let u = cross(qp, a.dir) / sin; // metres along b
    let inside = |x: f64, len: f64| x >= -TOLERANCE_M && x <= len + TOLERANCE_M;
    if !(inside(t, a.len) && inside(u, b.len)) {
        return None;
    }
    let t = t.clamp(0.0, a.len);
    Some((a.s0 + t, b.s0 + u.clamp(0.0, b.len), a.start + a.dir * t))
}
