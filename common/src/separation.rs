//! Vehicle footprints and the ε-separation check.
//!
//! A vehicle's [`Footprint`] is an `L × W` rectangle (m) centred on its
//! route, oriented along the route's heading (rad). The separation of two
//! vehicles is the Euclidean distance between their footprints
//! ([`footprint_distance`]); the invariant is that it stays at least ε for
//! every pair. [`check_separation`] finds every pair closer than ε with a
//! uniform-grid spatial hash, in time linear in the number of vehicles for
//! a bounded density; [`check_separation_brute`] is its O(N²) reference.

use std::collections::HashMap;

use nalgebra::Vector2;

use crate::road::{Point, Polyline};
use crate::VehicleId;

/// Added to the grid's cell size (m) so that rounding can never hide a
/// violation at a cell boundary.
const ROUNDING_M: f64 = 1e-6;

/// A vehicle's outline: a rectangle oriented along its heading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// Centre of the rectangle (m).
    pub center: Point,
    /// Direction of the long axis (rad from the x axis).
    pub heading: f64,
    /// Extent along the heading (m, ≥ 0).
    pub length: f64,
    /// Extent across the heading (m, ≥ 0).
    pub width: f64,
}

impl Footprint {
    /// The footprint of a vehicle of `length` × `width` (m) whose front is
    /// at route distance `front_s` (m) along `path`: centred at
    /// `front_s − length/2` on the path, with the path's heading there
    /// (extrapolated before the path's start and past its end).
    pub fn on_route(path: &Polyline, front_s: f64, length: f64, width: f64) -> Self {
        let pose = path.pose_at(front_s - length / 2.0);
        Self {
            center: pose.position,
            heading: pose.heading,
            length,
            width,
        }
    }

    /// The rectangle's diagonal (m).
    fn diagonal(&self) -> f64 {
        self.length.hypot(self.width)
    }

    /// Unit vectors along and across the heading, scaled by the half
    /// extents (m).
    fn half_axes(&self) -> (Vector2<f64>, Vector2<f64>) {
        let (sin, cos) = self.heading.sin_cos();
        (
            Vector2::new(cos, sin) * (self.length.abs() / 2.0),
            Vector2::new(-sin, cos) * (self.width.abs() / 2.0),
        )
    }

    /// The corners (m), in order round the rectangle.
    fn corners(&self) -> [Point; 4] {
        let (u, n) = self.half_axes();
        let c = self.center;
        [c + u + n, c - u + n, c - u - n, c + u - n]
    }
}

/// The largest gap (m) between the two rectangles' projections onto the
/// four candidate separating axes (each rectangle's two axes): positive iff
/// the rectangles are disjoint (separating-axis theorem), and always a lower
/// bound on their distance.
fn sat_gap(a: &Footprint, b: &Footprint) -> f64 {
    let (ua, na) = a.half_axes();
    let (ub, nb) = b.half_axes();
    let d = b.center - a.center;
    let (sin_a, cos_a) = a.heading.sin_cos();
    let (sin_b, cos_b) = b.heading.sin_cos();
    [
        Vector2::new(cos_a, sin_a),
        Vector2::new(-sin_a, cos_a),
        Vector2::new(cos_b, sin_b),
        Vector2::new(-sin_b, cos_b),
    ]
    .iter()
    .map(|axis| {
        let radius = |u: Vector2<f64>, n: Vector2<f64>| u.dot(axis).abs() + n.dot(axis).abs();
        // One sum, so that swapping a and b gives the same bits.
        d.dot(axis).abs() - (radius(ua, na) + radius(ub, nb))
    })
    .fold(f64::NEG_INFINITY, f64::max)
}

/// Distance (m) from `p` to the segment from `a` to `b`.
fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// The Euclidean distance (m) between two footprints: 0 when they overlap
/// or touch.
///
/// Overlap is decided by the separating-axis test. Otherwise the closest
/// points lie on the boundaries, and since the edges of disjoint rectangles
/// do not cross, the distance between two edges is the least distance from
/// an end of one to the other: the minimum of those over all edge pairs is
/// exact. (It is raised to the separating-axis gap, a lower bound, so that
/// rounding can never report 0 for rectangles the test found disjoint.)
pub fn footprint_distance(a: &Footprint, b: &Footprint) -> f64 {
    let gap = sat_gap(a, b);
    // A NaN coordinate counts as an overlap: a broken position must show
    // up as a violation, not vanish.
    if gap.is_nan() || gap <= 0.0 {
        return 0.0;
    }
    let (ca, cb) = (a.corners(), b.corners());
    let mut best = f64::INFINITY;
    for (from, to) in [(&ca, &cb), (&cb, &ca)] {
        for &p in from {
            for k in 0..4 {
                best = best.min(point_segment_distance(p, to[k], to[(k + 1) % 4]));
            }
        }
    }
    best.max(gap)
}

/// The distance between two vehicles, named in id order (`a ≤ b`).
#[derive(Clone, Debug, PartialEq)]
pub struct PairDistance {
    /// The lower id.
    pub a: VehicleId,
    /// The higher id.
    pub b: VehicleId,
    /// Distance between their footprints (m).
    pub distance_m: f64,
}

/// The result of a separation check.
#[derive(Clone, Debug, PartialEq)]
pub struct SeparationReport {
    /// The closest pair, when it is provably the closest of all. The grid
    /// check only measures pairs in neighbouring cells; every other pair is
    /// farther apart than `cell − d_max` (cell size minus the largest
    /// diagonal), so the closest measured pair is reported only when it is
    /// no farther than that. `None` otherwise, and with fewer than two
    /// vehicles; see `lower_bound_m`.
    pub min: Option<PairDistance>,
    /// Every pair closer than ε, sorted by `(a, b)`. Exact, whatever `min`.
    pub violations: Vec<PairDistance>,
    /// No two footprints are closer than this (m): `min`'s distance when
    /// `min` is known, else the grid's reach `cell − d_max`; infinite with
    /// fewer than two vehicles.
    pub lower_bound_m: f64,
}

/// Collects the pairs as they are measured.
struct Tally<'a> {
    vehicles: &'a [(VehicleId, Footprint)],
    epsilon_m: f64,
    violations: Vec<PairDistance>,
    best: Option<PairDistance>,
}

impl<'a> Tally<'a> {
    fn new(vehicles: &'a [(VehicleId, Footprint)], epsilon_m: f64) -> Self {
        Self {
            vehicles,
            epsilon_m,
            violations: Vec::new(),
            best: None,
        }
    }

    /// Measures vehicles `i < j`.
    fn measure(&mut self, i: usize, j: usize) {
        let ((id_i, fi), (id_j, fj)) = (&self.vehicles[i], &self.vehicles[j]);
        let d = footprint_distance(fi, fj);
        let (a, b) = if id_i <= id_j {
            (id_i, id_j)
        } else {
            (id_j, id_i)
        };
        let better = match &self.best {
            None => !d.is_nan(),
            Some(best) => {
                d < best.distance_m || (d == best.distance_m && (a, b) < (&best.a, &best.b))
            }
        };
        if !(better || d < self.epsilon_m) {
            return;
        }
        let pair = PairDistance {
            a: a.clone(),
            b: b.clone(),
            distance_m: d,
        };
        if d < self.epsilon_m {
            self.violations.push(pair.clone());
        }
        if better {
            self.best = Some(pair);
        }
    }

    /// The report, trusting `min` up to `reach_m` (m).
    fn finish(mut self, reach_m: f64) -> SeparationReport {
        self.violations.sort_by(|x, y| {
            (&x.a, &x.b)
                .cmp(&(&y.a, &y.b))
                .then(x.distance_m.total_cmp(&y.distance_m))
        });
        let reach_m = if self.vehicles.len() < 2 {
            f64::INFINITY
        } else {
            reach_m
        };
        let min = self.best.filter(|b| b.distance_m <= reach_m);
        SeparationReport {
            lower_bound_m: min.as_ref().map_or(reach_m, |b| b.distance_m),
            min,
            violations: self.violations,
        }
    }
}

/// Checks every pair of `vehicles` for a footprint distance below
/// `epsilon_m` (m), using a uniform grid of square cells of side `cell_m`
/// (m) keyed by footprint centre: only vehicles in the same or adjacent
/// cells are measured.
///
/// That finds every violation as long as a cell is at least the largest
/// footprint diagonal `d_max` plus ε (two footprints closer than ε have
/// centres closer than that); a smaller `cell_m` is raised to this minimum.
/// Pairs that are not measured are farther apart than `cell − d_max`, which
/// is what [`SeparationReport::min`] and
/// [`SeparationReport::lower_bound_m`] rely on. Output is deterministic and
/// equals [`check_separation_brute`]'s, except that `min` may be `None`
/// and `lower_bound_m` smaller.
pub fn check_separation(
    vehicles: &[(VehicleId, Footprint)],
    epsilon_m: f64,
    cell_m: f64,
) -> SeparationReport {
    let d_max = vehicles
        .iter()
        .map(|(_, f)| f.diagonal())
        .fold(0.0, f64::max);
    let cell = cell_m.max(d_max + epsilon_m.max(0.0) + ROUNDING_M);
    // Saturating float-to-int casts: far-off or NaN centres land in edge
    // cells, never panic.
    let key = |f: &Footprint| {
        (
            (f.center.x / cell).floor() as i64,
            (f.center.y / cell).floor() as i64,
        )
    };
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, (_, f)) in vehicles.iter().enumerate() {
        grid.entry(key(f)).or_default().push(i);
    }
    let mut tally = Tally::new(vehicles, epsilon_m);
    let mut cells = Vec::with_capacity(9);
    for (i, (_, f)) in vehicles.iter().enumerate() {
        let (cx, cy) = key(f);
        cells.clear();
        for dx in -1..=1 {
            for dy in -1..=1 {
                cells.push((cx.saturating_add(dx), cy.saturating_add(dy)));
            }
        }
        // At the saturated edges two offsets can name one cell.
        cells.sort_unstable();
        cells.dedup();
        for c in &cells {
            for &j in grid.get(c).into_iter().flatten() {
                if j > i {
                    tally.measure(i, j);
                }
            }
        }
    }
    tally.finish(cell - d_max - ROUNDING_M)
}

/// [`check_separation`] by measuring all N(N−1)/2 pairs: the reference for
/// tests. `min` is always known when there are two or more vehicles.
pub fn check_separation_brute(
    vehicles: &[(VehicleId, Footprint)],
    epsilon_m: f64,
) -> SeparationReport {
    let mut tally = Tally::new(vehicles, epsilon_m);
    for i in 0..vehicles.len() {
        for j in i + 1..vehicles.len() {
            tally.measure(i, j);
        }
    }
    tally.finish(f64::INFINITY)
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    use proptest::prelude::*;

    use super::*;

    fn fp(x: f64, y: f64, heading: f64, length: f64, width: f64) -> Footprint {
        Footprint {
            center: Point::new(x, y),
            heading,
            length,
            width,
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn on_route_centres_behind_the_front() {
        let path = Polyline::new(vec![Point::origin(), Point::new(0.0, 10.0)]).expect("path");
        let f = Footprint::on_route(&path, 5.0, 4.0, 2.0);
        assert!(close(f.center.x, 0.0) && close(f.center.y, 3.0));
        assert!(close(f.heading, FRAC_PI_2));
        let before = Footprint::on_route(&path, 1.0, 4.0, 2.0);
        assert!(close(before.center.y, -1.0));
    }

    #[test]
    fn distance_hand_cases() {
        let a = fp(0.0, 0.0, 0.0, 4.0, 2.0);
        let cases = [
            // Side by side: 5 − 1 − 1.
            (fp(0.0, 5.0, 0.0, 4.0, 2.0), 3.0),
            // Nose to tail: 10 − 2 − 2.
            (fp(10.0, 0.0, 0.0, 4.0, 2.0), 6.0),
            // Corner (2, 1) to corner (4, 3).
            (fp(6.0, 4.0, 0.0, 4.0, 2.0), 8f64.sqrt()),
            // Turned a quarter: spans x ∈ [9, 11], y ∈ [-2, 2].
            (fp(10.0, 0.0, FRAC_PI_2, 4.0, 2.0), 7.0),
            // A √2 square turned 45°: its corner at (3, 0) faces a's end.
            (fp(4.0, 0.0, FRAC_PI_4, 2f64.sqrt(), 2f64.sqrt()), 1.0),
            // The same, off to the side: corner (1, 2.5) vs edge y = 1.
            (fp(1.0, 3.5, FRAC_PI_4, 2f64.sqrt(), 2f64.sqrt()), 1.5),
            // Touching end to end, and side to side.
            (fp(4.0, 0.0, 0.0, 4.0, 2.0), 0.0),
            (fp(0.0, 2.0, PI, 4.0, 2.0), 0.0),
            // Overlapping, and one inside the other.
            (fp(1.0, 1.0, 0.3, 4.0, 2.0), 0.0),
            (fp(0.0, 0.0, 1.0, 1.0, 0.5), 0.0),
        ];
        for (b, want) in cases {
            let got = footprint_distance(&a, &b);
            assert!((got - want).abs() < 1e-9, "{b:?}: got {got}, want {want}");
        }
    }

    #[test]
    fn grid_reports_min_only_within_reach() {
        let ids = |v: &[Footprint]| -> Vec<(VehicleId, Footprint)> {
            v.iter()
                .enumerate()
                .map(|(i, f)| (VehicleId::new(format!("v{i}")), *f))
                .collect()
        };
        let far = ids(&[fp(0.0, 0.0, 0.0, 4.0, 2.0), fp(100.0, 0.0, 0.0, 4.0, 2.0)]);
        let r = check_separation(&far, 1.0, 10.0);
        assert_eq!(r.min, None);
        assert!(r.violations.is_empty());
        assert!(close(r.lower_bound_m, 10.0 - 20f64.sqrt() - ROUNDING_M));
        assert!(close(check_separation_brute(&far, 1.0).lower_bound_m, 96.0));

        let near = ids(&[fp(0.0, 0.0, 0.0, 4.0, 2.0), fp(4.5, 0.0, 0.0, 4.0, 2.0)]);
        let r = check_separation(&near, 1.0, 10.0);
        assert_eq!(r, check_separation_brute(&near, 1.0));
        assert_eq!(r.violations.len(), 1);
        assert_eq!(r.violations[0].a.as_str(), "v0");
        assert!(close(r.lower_bound_m, 0.5));

        assert_eq!(
            check_separation(&[], 1.0, 10.0).lower_bound_m,
            f64::INFINITY
        );
    }

    fn footprint(spread: f64) -> impl Strategy<Value = Footprint> {
        (
            -spread..spread,
            -spread..spread,
            -PI..PI,
            0.5..6.0,
            0.5..3.0,
        )
            .prop_map(|(x, y, h, l, w)| fp(x, y, h, l, w))
    }

    proptest! {
        #[test]
        fn grid_matches_brute_force(
            fps in prop::collection::vec(footprint(15.0), 0..40),
            epsilon in 0.0..3.0,
            cell in 0.0..20.0,
        ) {
            let vehicles: Vec<_> = fps
                .iter()
                .enumerate()
                .map(|(i, f)| (VehicleId::new(format!("v{:02}", 39 - i)), *f))
                .collect();
            let grid = check_separation(&vehicles, epsilon, cell);
            let brute = check_separation_brute(&vehicles, epsilon);
            prop_assert_eq!(&grid.violations, &brute.violations);
            if let Some(min) = &grid.min {
                prop_assert_eq!(Some(min), brute.min.as_ref());
            }
            prop_assert!(grid.lower_bound_m <= brute.lower_bound_m);
        }

        #[test]
        fn distance_is_symmetric_and_zero_iff_overlap(
            a in footprint(8.0),
            b in footprint(8.0),
        ) {
            let d = footprint_distance(&a, &b);
            prop_assert_eq!(d, footprint_distance(&b, &a));
            prop_assert!(d >= 0.0);
            prop_assert_eq!(d == 0.0, sat_gap(&a, &b) <= 0.0);
            // Bounded by the centres' distance and the half diagonals.
            let centres = (a.center - b.center).norm();
            prop_assert!(d <= centres + 1e-9);
            prop_assert!(d >= centres - (a.diagonal() + b.diagonal()) / 2.0 - 1e-9);
        }
    }
}
