//! Where two routes come near each other: the stretches they share, their
//! contacts (conflicts and near misses) with the extent of each, sampled
//! along the paths ([`RunRoad::new`](super::RunRoad::new), steps 3 and 5).
//! Boxes about each path ([`Boxed`]) keep the sampling from projecting onto
//! a path where it is surely far.

use std::collections::BTreeMap;

use super::Stretch;
use crate::road::{ConflictKind, Point, Polyline, RoadLayout, EXTENT_MAX_M};

/// How far (m) past the end of a shared sub-path the range sensor keeps
/// looking along the other route for a vehicle that has just parted: as far
/// as the two centre lines stay nearer than the zone clearance.
const TAIL_MAX_M: f64 = 60.0;

/// Every stretch two routes share (entry lanes before their split, merges'
/// shared sub-paths), both ways round, with the tail past each end where
/// the paths are still nearer than `clearance` (m).
pub(super) fn shared_stretches(
    layout: &RoadLayout,
    paths: &[Boxed<'_>],
    clearance: &Clearance<'_>,
) -> BTreeMap<(usize, usize), Vec<Stretch>> {
    let mut out: BTreeMap<(usize, usize), Vec<Stretch>> = BTreeMap::new();
    let mut add = |r: usize, q: usize, lo_r: f64, lo_q: f64, len: f64| {
        for (a, b, lo_a, lo_b) in [(r, q, lo_r, lo_q), (q, r, lo_q, lo_r)] {
            let hi_a = lo_a + len;
            let tail = near_reach(paths, a, b, hi_a, 1.0, TAIL_MAX_M, clearance) - hi_a;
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

/// Two routes meeting: a conflict of [`crate::road::find_conflicts`] (a
/// crossing or a merge) or a near miss (the centre lines pass nearer than
/// the pair's clearance without meeting), with the stretch of each route
/// about the point along which the other is that near.
#[derive(Clone, Copy, Debug)]
pub(super) struct Contact {
    pub(super) routes: [usize; 2],
    pub(super) at: [f64; 2],
    pub(super) point: Point,
    pub(super) merge: bool,
    /// Per route, `[from, to]` in route distance (m).
    pub(super) extent: [[f64; 2]; 2],
}

/// How near (m) the centre lines of two routes may come at given route
/// distances on each: `(a, s_a, b, s_b)`.
pub(super) type Clearance<'a> = dyn Fn(usize, f64, usize, f64) -> f64 + 'a;

/// Sampling step (m) of the search for near misses.
const NEAR_STEP_M: f64 = 0.25;

/// Segments of a path under one box of [`Boxed`].
const BOX_SEGMENTS: usize = 8;

/// What a box's distance may fall short of the distance to a point of the
/// path it holds (m): the rounding of a point on a segment.
const BOX_SLACK_M: f64 = 1e-6;

/// An axis-aligned box (m).
#[derive(Clone, Copy, Debug)]
struct Aabb {
    lo: Point,
    hi: Point,
}

impl Aabb {
    fn around(points: &[Point]) -> Self {
        let mut b = Self {
            lo: Point::new(f64::INFINITY, f64::INFINITY),
            hi: Point::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        };
        for p in points {
            b.lo = Point::new(b.lo.x.min(p.x), b.lo.y.min(p.y));
            b.hi = Point::new(b.hi.x.max(p.x), b.hi.y.max(p.y));
        }
        b
    }

    /// The square of the least distance (m²) between a point of `self`
    /// and one of `o`.
    fn gap2(&self, o: &Self) -> f64 {
        let dx = (o.lo.x - self.hi.x).max(self.lo.x - o.hi.x).max(0.0);
        let dy = (o.lo.y - self.hi.y).max(self.lo.y - o.hi.y).max(0.0);
        dx * dx + dy * dy
    }

    /// Whether every point of `self` is farther than `c` (m) from every
    /// point of `o`, by more than [`BOX_SLACK_M`].
    fn farther_than(&self, o: &Self, c: f64) -> bool {
        let c = c + BOX_SLACK_M;
        self.gap2(o) > c * c
    }
}

/// A path with boxes about it: one about all of it, and one about each run
/// of [`BOX_SEGMENTS`] segments, with the route distance where the run
/// starts. No point of the path is nearer a point than the nearest box, so
/// a projection skips the runs whose box is farther than the best found,
/// and the search for near misses skips the samples every box is farther
/// from than any clearance: on a street grid, almost all of them.
pub(super) struct Boxed<'a> {
    path: &'a Polyline,
    all: Aabb,
    /// Per run: its box, and the route distance (m) of its first vertex,
    /// summed segment by segment as [`Boxed::project`] sums it.
    runs: Vec<(Aabb, f64)>,
}

impl<'a> Boxed<'a> {
    pub(super) fn new(path: &'a Polyline) -> Self {
        let pts = path.points();
        let mut runs = Vec::new();
        let mut s0 = 0.0;
        for (i, w) in pts.windows(2).enumerate() {
            if i % BOX_SEGMENTS == 0 {
                let end = (i + BOX_SEGMENTS + 1).min(pts.len());
                runs.push((Aabb::around(&pts[i..end]), s0));
            }
            s0 += (w[1] - w[0]).norm();
        }
        Self {
            path,
            all: Aabb::around(pts),
            runs,
        }
    }

    /// Whether every point of the path is farther than `c` (m) from `p`.
    fn farther_than(&self, p: Point, c: f64) -> bool {
        let at = Aabb { lo: p, hi: p };
        self.all.farther_than(&at, c) || self.runs.iter().all(|(b, _)| b.farther_than(&at, c))
    }

    /// The route distance (m) of the point of the path nearest `p`, and the
    /// distance (m) to it: of the nearest segments the first, as a scan of
    /// every segment in order finds it. Runs whose box is farther than a
    /// bound (the nearest box's segments) cannot hold it and are skipped.
    fn project(&self, p: Point) -> (f64, f64) {
        let at = Aabb { lo: p, hi: p };
        let pts = self.path.points();
        let segments = |k: usize| {
            let first = k * BOX_SEGMENTS;
            (first..(first + BOX_SEGMENTS).min(pts.len().saturating_sub(1)))
                .map(|i| (pts[i], pts[i + 1] - pts[i]))
        };
        // (the distance along the segment, the distance off it, its length)
        let on = |w0: Point, d: nalgebra::Vector2<f64>| {
            let len = d.norm();
            let t = ((p - w0).dot(&d) / (len * len)).clamp(0.0, 1.0);
            (t * len, (w0 + d * t - p).norm(), len)
        };
        let mut bound = f64::INFINITY;
        let nearest = (0..self.runs.len()).min_by(|&i, &j| {
            self.runs[i]
                .0
                .gap2(&at)
                .total_cmp(&self.runs[j].0.gap2(&at))
        });
        if let Some(k) = nearest {
            for (w0, d) in segments(k) {
                bound = bound.min(on(w0, d).1);
            }
        }
        let mut best = (0.0, f64::INFINITY);
        for (k, (b, s0)) in self.runs.iter().enumerate() {
            if b.farther_than(&at, bound.min(best.1)) {
                continue;
            }
            let mut s0 = *s0;
            for (w0, d) in segments(k) {
                let (along, dist, len) = on(w0, d);
                if dist < best.1 {
                    best = (s0 + along, dist);
                }
                s0 += len;
            }
        }
        best
    }
}

/// How far along route `a` from `from`, in direction `dir` (±1) and at
/// most `limit` (m), route `b` stays nearer than the clearance:
/// the route distance (m) of the last near sample, marching in
/// [`NEAR_STEP_M`] steps and across gaps of up to [`NEAR_GAP_M`] (where the
/// clearance steps up as a footprint's bulge comes in).
fn near_reach(
    paths: &[Boxed<'_>],
    a: usize,
    b: usize,
    from: f64,
    dir: f64,
    limit: f64,
    clearance: &Clearance<'_>,
) -> f64 {
    let (pa, pb) = (paths[a].path, &paths[b]);
    let mut last = from;
    let mut x = from;
    loop {
        x += dir * NEAR_STEP_M;
        if (x - from).abs() > limit
            || !(0.0..=pa.length()).contains(&x)
            || (x - last).abs() > NEAR_GAP_M
        {
            return last;
        }
        let (sb, d) = pb.project(pa.pose_at(x).position);
        if d < clearance(a, x, b, sb) {
            last = x;
        }
    }
}

/// Largest gap (m) [`near_reach`] steps across.
const NEAR_GAP_M: f64 = 2.0;

/// Every pair of routes' contacts: their conflicts, each with its extent at
/// the pair's clearance (as [`RoadLayout::extent`] measures it, with the
/// clearance taken where each footprint is), and their near misses:
/// stretches where the centre lines are nearer than the clearance that no
/// conflict's extent and no shared sub-path (with its tail) covers — the
/// opposing left turns of a four-way pass 3.1 m apart, close enough for
/// their footprints to come within ε on the curve.
pub(super) fn contacts(
    layout: &RoadLayout,
    paths: &[Boxed<'_>],
    shared: &BTreeMap<(usize, usize), Vec<Stretch>>,
    clearance: &Clearance<'_>,
    clearance_max: f64,
) -> Vec<Contact> {
    let mut out: Vec<Contact> = layout
        .conflicts
        .iter()
        .map(|c| Contact {
            routes: c.routes,
            at: c.at,
            point: c.point,
            merge: c.kind == ConflictKind::Merge,
            extent: [0, 1].map(|k| {
                let (a, b) = (c.routes[k], c.routes[1 - k]);
                let reach =
                    |dir: f64| near_reach(paths, a, b, c.at[k], dir, EXTENT_MAX_M, clearance);
                let to = match c.kind {
                    ConflictKind::Crossing => reach(1.0),
                    // after the join the two are one path: car-following
                    ConflictKind::Merge => c.at[k],
                };
                [reach(-1.0), to]
            }),
        })
        .collect();
    let n = layout.routes.len();
    let mut of_pair: BTreeMap<[usize; 2], Vec<usize>> = BTreeMap::new();
    for (i, c) in out.iter().enumerate() {
        of_pair.entry(c.routes).or_default().push(i);
    }
    let mut found = Vec::new();
    for r in 0..n {
        // Routes of one entry lane are one file until they part, and the
        // range sensor keeps the follower behind until the paths are apart
        // (the split's tail): never a conflict.
        for q in (r + 1..n).filter(|&q| layout.split(r, q).is_none()) {
            if paths[r].all.farther_than(&paths[q].all, clearance_max) {
                continue; // never near: no sample below would be
            }
            let (pr, pq) = (&layout.routes[r].path, &layout.routes[q].path);
            // stretches of `r` (or of `q`) already accounted for
            let mine = of_pair.get(&[r, q]).map_or(&[][..], Vec::as_slice);
            let covered = |route: usize, other: usize, s: f64| {
                mine.iter().any(|&i| {
                    let k = usize::from(route == q);
                    let e = out[i].extent[k];
                    s >= e[0] - NEAR_STEP_M && s <= e[1] + NEAR_STEP_M
                }) || shared.get(&(route, other)).is_some_and(|v| {
                    v.iter()
                        .any(|st| s >= st.lo - NEAR_STEP_M && s <= st.hi + st.tail + NEAR_STEP_M)
                })
            };
            let mut runs: Vec<(f64, f64, f64, f64)> = Vec::new(); // from, to, closest s, its distance
            let mut s = 0.0;
            while s <= pr.length() {
                let at = pr.pose_at(s).position;
                if paths[q].farther_than(at, clearance_max) {
                    s += NEAR_STEP_M;
                    continue;
                }
                let (sq, d) = paths[q].project(at);
                if d < clearance(r, s, q, sq) && !covered(r, q, s) {
                    match runs.last_mut() {
                        Some(run) if s - run.1 <= NEAR_STEP_M + 1e-9 => {
                            run.1 = s;
                            if d < run.3 {
                                run.2 = s;
                                run.3 = d;
                            }
                        }
                        _ => runs.push((s, s, s, d)),
                    }
                }
                s += NEAR_STEP_M;
            }
            for (from, to, closest, _) in runs {
                let pos = pr.pose_at(closest).position;
                let (sq, _) = paths[q].project(pos);
                let along_q = |dir: f64| {
                    let mut x = sq;
                    loop {
                        let next = x + dir * NEAR_STEP_M;
                        if !(0.0..=pq.length()).contains(&next) || covered(q, r, next) {
                            break x;
                        }
                        let (sr, d) = paths[r].project(pq.pose_at(next).position);
                        if d >= clearance(r, sr, q, next) {
                            break x;
                        }
                        x = next;
                    }
                };
                let at_q = pq.pose_at(sq).position;
                found.push(Contact {
                    routes: [r, q],
                    at: [closest, sq],
                    point: Point::new(0.5 * (pos.x + at_q.x), 0.5 * (pos.y + at_q.y)),
                    merge: false,
                    extent: [[from, to], [along_q(-1.0), along_q(1.0)]],
                });
            }
        }
    }
    out.extend(found);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;
    use proptest::prelude::*;

    /// The projection as a scan of every segment in order: what
    /// [`Boxed::project`] must equal to the bit.
    fn scan(path: &Polyline, p: Point) -> (f64, f64) {
        let mut best = (0.0, f64::INFINITY);
        let mut s0 = 0.0;
        for w in path.points().windows(2) {
            let d = w[1] - w[0];
            let len = d.norm();
            let t = ((p - w[0]).dot(&d) / (len * len)).clamp(0.0, 1.0);
            let dist = (w[0] + d * t - p).norm();
            if dist < best.1 {
                best = (s0 + t * len, dist);
            }
            s0 += len;
        }
        best
    }

    /// A path that wanders: `steps` of (length, turn).
    fn wander(steps: &[(f64, f64)]) -> Polyline {
        let (mut at, mut heading) = (Point::new(0.0, 0.0), 0.0_f64);
        let mut pts = vec![at];
        for &(len, turn) in steps {
            heading += turn;
            at += nalgebra::Vector2::new(heading.cos(), heading.sin()) * len;
            pts.push(at);
        }
        Polyline::new(pts).expect("a path of positive steps")
    }

    fn grid_paths() -> Vec<Polyline> {
        let text = include_str!("../../../../scenarios/grid-small.toml");
        let scenario = Scenario::parse_toml(text, "grid-small").expect("scenario");
        let (_, routes) = scenario.build_network().expect("network");
        routes.into_iter().map(|r| r.path).collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// On a wandering path, from anywhere about it: the same route
        /// distance and distance as the scan, and never "farther than"
        /// a clearance the scan finds the path within.
        #[test]
        fn the_boxed_projection_is_the_scan(
            steps in proptest::collection::vec((0.05_f64..25.0, -1.5_f64..1.5), 1..60),
            points in proptest::collection::vec((-150.0_f64..150.0, -150.0_f64..150.0), 1..20),
            c in 0.0_f64..10.0,
        ) {
            let path = wander(&steps);
            let boxed = Boxed::new(&path);
            for (x, y) in points {
                let p = Point::new(x, y);
                let (s, d) = scan(&path, p);
                let (bs, bd) = boxed.project(p);
                prop_assert_eq!(s.to_bits(), bs.to_bits(), "route distance at {:?}", p);
                prop_assert_eq!(d.to_bits(), bd.to_bits(), "distance at {:?}", p);
                if boxed.farther_than(p, c) {
                    prop_assert!(d > c, "{:?} is {} from the path, within {}", p, d, c);
                }
            }
        }

        /// The same on the street grid's routes, from points on and about
        /// them (where the near misses are sought).
        #[test]
        fn on_the_grid_the_boxed_projection_is_the_scan(
            r in 0_usize..36,
            q in 0_usize..36,
            at in 0.0_f64..1.0,
            off in (-4.0_f64..4.0, -4.0_f64..4.0),
        ) {
            let paths = grid_paths();
            let (pr, pq) = (&paths[r % paths.len()], &paths[q % paths.len()]);
            let on = pr.pose_at(at * pr.length()).position;
            let p = Point::new(on.x + off.0, on.y + off.1);
            let boxed = Boxed::new(pq);
            let (s, d) = scan(pq, p);
            let (bs, bd) = boxed.project(p);
            prop_assert_eq!((s.to_bits(), d.to_bits()), (bs.to_bits(), bd.to_bits()));
            prop_assert!(!boxed.farther_than(p, d + 1e-3));
        }
    }
}
