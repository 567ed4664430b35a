//! The templates' conflicts, worked out by hand.

use super::*;

/// A conflict as expected: route names, distances, kind, shared length.
#[derive(Clone, Debug)]
struct Expect {
    routes: [String; 2],
    at: [f64; 2],
    kind: ConflictKind,
    shared_m: f64,
}

fn crossing(a: &str, b: &str, at: [f64; 2]) -> Expect {
    Expect {
        routes: [a.into(), b.into()],
        at,
        kind: ConflictKind::Crossing,
        shared_m: 0.0,
    }
}

fn merge(a: &str, b: &str, at: [f64; 2], shared_m: f64) -> Expect {
    Expect {
        routes: [a.into(), b.into()],
        at,
        kind: ConflictKind::Merge,
        shared_m,
    }
}

/// Asserts that the geometry's conflicts are exactly `expected`, in any
/// order and with either route first.
fn assert_conflicts(routes: &[Route], expected: &[Expect]) {
    let found = find_conflicts(routes);
    let index = |name: &str| routes.iter().position(|r| r.name == name).unwrap();
    let mut unmatched: Vec<&Conflict> = found.iter().collect();
    for e in expected {
        let (mut ids, mut at) = ([index(&e.routes[0]), index(&e.routes[1])], e.at);
        if ids[0] > ids[1] {
            ids.swap(0, 1);
            at.swap(0, 1);
        }
        let hit = unmatched.iter().position(|c| {
            c.routes == ids
                && c.kind == e.kind
                && (c.at[0] - at[0]).abs() < TOL
                && (c.at[1] - at[1]).abs() < TOL
                && (c.shared_m - e.shared_m).abs() < TOL
        });
        let Some(hit) = hit else {
            let near: Vec<_> = found.iter().filter(|c| c.routes == ids).collect();
            panic!("expected {e:?} (ids {ids:?}, at {at:?}); that pair has {near:?}");
        };
        unmatched.remove(hit);
    }
    assert!(unmatched.is_empty(), "unexpected conflicts: {unmatched:?}");
    assert_eq!(found.len(), expected.len());
}

#[test]
fn right_angled_t_junction_conflicts_by_hand() {
    let t = TJunction::default();
    let (_, routes) = t.build().unwrap();
    let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, t.route_names());
    assert!(t.stop_distances().iter().all(|d| (d - 8.0).abs() < 1e-9));
    let (a, b) = (t.arm_m, 8.0);
    let approach = a - b;
    let (left, right) = (b + O, b - O); // turning radii
    let quarter = |r: f64| approach + r * FRAC_PI_2;
    // Where a left turn meets the lane 1.75 m off the far axis: the
    // circle about a corner, radius b + 1.75, crosses the line b - 1.75
    // from its centre.
    let phi = ((b - O) / left).asin();
    let reach = (left * left - (b - O).powi(2)).sqrt(); // = sqrt(56)
                                                        // The two left turns (centres (±b, −b)) cross on x = 0.
    let h = (left * left - b * b).sqrt();
    let psi = h.atan2(b); // from either centre, above the horizontal
    let expected = [
        merge(
            "east-through",
            "stem-left",
            [a + b, quarter(left)],
            approach,
        ),
        crossing(
            "east-left",
            "west-through",
            [approach + left * (FRAC_PI_2 - phi), a + b - reach],
        ),
        merge(
            "east-left",
            "west-right",
            [quarter(left), quarter(right)],
            approach,
        ),
        crossing(
            "east-left",
            "stem-left",
            [approach + left * (FRAC_PI_2 - psi), approach + left * psi],
        ),
        crossing(
            "west-through",
            "stem-left",
            [a - b + reach, approach + left * phi],
        ),
        merge(
            "west-through",
            "stem-right",
            [a + b, quarter(right)],
            approach,
        ),
    ];
    assert_conflicts(&routes, &expected);
}

/// A route's shape in closed form: straight pieces and circular arcs.
#[derive(Clone, Copy, Debug)]
enum Piece {
    Line(Point, Point),
    /// Centre, radius, start angle, sweep (rad, counter-clockwise).
    Arc(Point, f64, f64, f64),
}

impl Piece {
    fn length(&self) -> f64 {
        match *self {
            Self::Line(p, q) => (q - p).norm(),
            Self::Arc(_, r, _, sweep) => r * sweep.abs(),
        }
    }

    /// Distance (m) from `p` to the piece and the arc length along it
    /// of the nearest point.
    fn project(&self, p: Point) -> (f64, f64) {
        match *self {
            Self::Line(a, b) => {
                let u = (b - a) / (b - a).norm();
                let t = (p - a).dot(&u).clamp(0.0, (b - a).norm());
                ((a + u * t - p).norm(), t)
            }
            Self::Arc(c, r, from, sweep) => {
                let rel = (angle_of(p - c) - from) * sweep.signum();
                let rel = rel.rem_euclid(TAU).min(sweep.abs());
                let q = c + unit(from + rel * sweep.signum()) * r;
                ((q - p).norm(), r * rel)
            }
        }
    }
}

/// Distance from `p` to a shape and the route distance of its nearest
/// point.
fn project(shape: &[Piece], p: Point) -> (f64, f64) {
    let mut best = (f64::INFINITY, 0.0);
    let mut s0 = 0.0;
    for piece in shape {
        let (d, s) = piece.project(p);
        if d < best.0 {
            best = (d, s0 + s);
        }
        s0 += piece.length();
    }
    best
}

/// The closed-form shape of a junction movement: in lane, fillet (line,
/// arc, line), out lane.
fn movement_shape(arms: &[(Vector, f64)], arm_m: f64, from: usize, to: usize) -> Vec<Piece> {
    let (d1, stop1) = arms[from];
    let (d2, stop2) = arms[to];
    let far_in = Point::origin() + d1 * arm_m + right_of(-d1) * O;
    let p1 = Point::origin() + d1 * stop1 + right_of(-d1) * O;
    let p2 = Point::origin() + d2 * stop2 + right_of(d2) * O;
    let far_out = Point::origin() + d2 * arm_m + right_of(d2) * O;
    let (u1, u2) = (-d1, d2);
    let mut shape = vec![Piece::Line(far_in, p1)];
    let sin = cross(u1, u2);
    if sin.abs() < 1e-9 {
        shape.push(Piece::Line(p1, p2));
    } else {
        // The lines p1 + t u1 and p2 + s u2 meet at x.
        let t = cross(p2 - p1, u2) / sin;
        let x = p1 + u1 * t;
        let (l1, l2) = (t, (p2 - x).norm());
        let d = l1.min(l2);
        let phi = sin.atan2(u1.dot(&u2));
        let r = d / (phi.abs() / 2.0).tan();
        let (a, b) = (x - u1 * d, x + u2 * d);
        let c = a + left_of(u1) * (phi.signum() * r);
        shape.push(Piece::Line(p1, a));
        shape.push(Piece::Arc(c, r, angle_of(a - c), phi));
        shape.push(Piece::Line(b, p2));
    }
    shape.push(Piece::Line(p2, far_out));
    shape
}

#[test]
fn skewed_t_junction_conflicts_lie_on_the_closed_form_paths() {
    for angle in [30.0, 45.0, 60.0, 75.0, 90.0, 105.0, 120.0, 135.0, 150.0] {
        let t = TJunction {
            angle_deg: angle,
            ..TJunction::default()
        };
        let (net, routes) = t.build().unwrap();
        let [e, w, s] = t.stop_distances();
        let arms = [
            (unit(0.0), e),
            (unit(PI), w),
            (unit(-f64::to_radians(angle)), s),
        ];
        let shapes: Vec<Vec<Piece>> = T_MOVEMENTS
            .iter()
            .map(|m| movement_shape(&arms, t.arm_m, m.0, m.1))
            .collect();
        for (r, shape) in routes.iter().zip(&shapes) {
            let total: f64 = shape.iter().map(Piece::length).sum();
            assert!((r.path.length() - total).abs() < TOL, "{angle}° {}", r.name);
        }
        let conflicts = find_conflicts(&routes);
        assert_eq!(kinds(&routes), (3, 3), "{angle}°: {conflicts:?}");
        for c in &conflicts {
            for k in 0..2 {
                let (d, s) = project(&shapes[c.routes[k]], c.point);
                assert!(d < TOL, "{angle}°: {c:?} is {d} m off its path");
                assert!((s - c.at[k]).abs() < TOL, "{angle}°: {c:?}: {s}");
            }
            if c.kind == ConflictKind::Merge {
                // A merge is where two turns (or a turn and a through
                // movement) end: the exit lane's start; they share the
                // exit lane.
                let exit = net.edge(routes[c.routes[0]].edges[2]).unwrap();
                assert!((exit.path.start() - c.point).norm() < 1e-9, "{c:?}");
                assert!((c.shared_m - exit.path.length()).abs() < 1e-9, "{c:?}");
            }
        }
    }
}

/// The four-way's conflicts for the south arm's movements (and the
/// through pair south × west); the others are their rotations by 90°.
fn four_way_expected(f: &FourWay) -> Vec<Expect> {
    let (a, b) = (f.arm_m, f.stop_m());
    let approach = a - b;
    let (left, right) = (b + O, b - O);
    let quarter = |r: f64| approach + r * FRAC_PI_2;
    let phi = ((b - O) / left).asin(); // left turn meets a lane b − 1.75 off its centre
    let reach = (left * left - (b - O).powi(2)).sqrt();
    let h = (left * left - b * b).sqrt();
    let psi = b.atan2(h); // adjacent left turns meet on an axis
                          // Arms: north 0, east 1, south 2, west 3; rotating clockwise maps
                          // arm k to arm k + 1.
    let base = [
        // (from, movement), (from, movement), at, kind, shared
        ((2, "through"), (3, "through"), [a - O, a + O], false),
        (
            (2, "left"),
            (0, "through"),
            [approach + left * (FRAC_PI_2 - phi), a + b - reach],
            false,
        ),
        (
            (2, "left"),
            (3, "through"),
            [approach + left * phi, a - b + reach],
            false,
        ),
        (
            (2, "left"),
            (3, "left"),
            [approach + left * psi, approach + left * (FRAC_PI_2 - psi)],
            false,
        ),
        ((2, "left"), (1, "through"), [quarter(left), a + b], true),
        (
            (2, "left"),
            (0, "right"),
            [quarter(left), quarter(right)],
            true,
        ),
        ((2, "right"), (3, "through"), [quarter(right), a + b], true),
    ];
    let mut out = Vec::new();
    for k in 0..4 {
        for &((fa, ma), (fb, mb), at, is_merge) in &base {
            let name = |arm: usize, m: &str| format!("{}-{m}", FOUR_ARMS[(arm + k) % 4]);
            let (x, y) = (name(fa, ma), name(fb, mb));
            out.push(if is_merge {
                merge(&x, &y, at, approach)
            } else {
                crossing(&x, &y, at)
            });
        }
    }
    out
}

#[test]
fn four_way_conflicts_by_hand() {
    for corner in [1.0, 4.5, 12.0, 30.0] {
        let f = FourWay {
            corner_radius_m: corner,
            arm_m: 60.0,
        };
        let (_, routes) = f.build().unwrap();
        let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, f.route_names());
        assert_conflicts(&routes, &four_way_expected(&f));
        assert_eq!(kinds(&routes), (16, 12));
    }
    // A very tight box makes the opposing left turns cross twice.
    let tight = FourWay {
        corner_radius_m: 0.0,
        ..FourWay::default()
    };
    assert_eq!(kinds(&tight.build().unwrap().1), (20, 12));
}

/// The roundabout's merges by its rule: route `i → j` entering at arm
/// `i` merges with every route `k → l` that passes arm `i`'s entry on
/// the ring (arm `i` strictly between `k` and `l`, counter-clockwise).
fn roundabout_expected(r: &Roundabout) -> Vec<Expect> {
    let n = r.arms;
    let c = r.curves();
    let sector = TAU / n as f64;
    let to_merge = r.arm_m - c.entry_x_m + r.entry_radius_m * (FRAC_PI_2 - c.entry_angle_rad);
    let exit_tail = r.exit_radius_m * (FRAC_PI_2 - c.exit_angle_rad) + r.arm_m - c.exit_x_m;
    let routes: Vec<(usize, usize)> = (0..n).flat_map(|i| (1..n).map(move |s| (i, s))).collect();
    let name = |(i, s): (usize, usize)| format!("arm{}-to-arm{}", i + 1, (i + s) % n + 1);
    let mut out = Vec::new();
    for &(i, si) in &routes {
        for &(k, sk) in &routes {
            let passed = (i + n - k) % n; // sectors from k's entry to i's
            if passed == 0 || passed >= sk {
                continue;
            }
            // Shared from arm i's merge to the first of the two exits.
            let ring_to = |sectors: usize| {
                r.radius_m * (sector * sectors as f64 - c.entry_angle_rad - c.exit_angle_rad)
            };
            let (ei, ek) = (si, sk - passed);
            let shared = if ei == ek {
                ring_to(ei) + exit_tail
            } else {
                ring_to(ei.min(ek))
            };
            let at = [to_merge, to_merge + r.radius_m * sector * passed as f64];
            out.push(merge(&name((i, si)), &name((k, sk)), at, shared));
        }
    }
    out
}

#[test]
fn roundabout_conflicts_by_hand() {
    let wide = Roundabout {
        radius_m: 20.0,
        entry_radius_m: 10.0,
        exit_radius_m: 12.0,
        arm_m: 70.0,
        ..Roundabout::default()
    };
    let cases = [
        (
            Roundabout {
                arms: 3,
                ..Roundabout::default()
            },
            6,
        ),
        (Roundabout::default(), 36),
        (Roundabout { arms: 5, ..wide }, 120),
        (
            Roundabout {
                arms: 6,
                radius_m: 25.0,
                ..wide
            },
            300,
        ),
    ];
    for (r, merges) in cases {
        let (_, routes) = r.build().unwrap();
        let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, r.route_names());
        assert_eq!(routes.len(), r.arms * (r.arms - 1));
        assert_eq!(kinds(&routes), (0, merges), "{} arms", r.arms);
        assert_conflicts(&routes, &roundabout_expected(&r));
    }
}

/// The length (m) of a lane change over `taper_m`.
fn change(taper_m: f64) -> f64 {
    let phi = 2.0 * (LANE_WIDTH_M / taper_m).atan();
    taper_m * phi / phi.sin()
}

#[test]
fn lane_drop_conflicts_by_hand() {
    let d = LaneDrop::default();
    let (_, routes) = d.build().unwrap();
    let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["lane-1", "lane-2", "lane-3", "lane-4"]);
    let (u, t, s, down) = (d.upstream_m, d.taper_m, d.spacing_m, d.downstream_m);
    let lc = change(t);
    let weave = s - t;
    // Lane 4 changes into lane 3 ending at u + t; lane 3 into lane 2
    // ending s later.
    let (m4, m3) = (u + t, u + t + s);
    let expected = [
        merge("lane-3", "lane-4", [m4, u + lc], weave + lc + down),
        merge("lane-2", "lane-3", [m3, m4 + weave + lc], down),
        merge("lane-2", "lane-4", [m3, u + lc + weave + lc], down),
    ];
    assert_conflicts(&routes, &expected);
    assert!((routes[0].path.length() - (m3 + down)).abs() < 1e-9);
    assert!((routes[3].path.length() - (m3 + down + 2.0 * (lc - t))).abs() < TOL);
    // Every pair of routes that ends in the last kept lane merges once;
    // the other kept lanes have none.
    for lanes in 2..=6 {
        for kept in 1..lanes {
            let d = LaneDrop {
                lanes,
                kept_lanes: kept,
                ..LaneDrop::default()
            };
            let funnel = lanes - kept + 1;
            let (_, routes) = d.build().unwrap();
            assert_eq!(
                kinds(&routes),
                (0, funnel * (funnel - 1) / 2),
                "{lanes} → {kept}"
            );
        }
    }
}

#[test]
fn on_ramp_conflicts_by_hand() {
    let o = OnRamp::default();
    let (_, routes) = o.build().unwrap();
    let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(
        names,
        ["main-1", "main-2", "main-3", "main-4", "ramp-1", "ramp-2", "ramp-3"]
    );
    let psi = o.ramp_angle_deg.to_radians();
    // Ramp lane j's way to the gore: the straight and its bend.
    let ramp = |j: usize| o.ramp_m + (o.ramp_radius_m - LANE_WIDTH_M * j as f64) * psi;
    let lc = change(o.taper_m);
    let weave = o.spacing_m - o.taper_m;
    // Merge points from the gore: ramp 3 into ramp 2, ramp 2 into ramp 1,
    // ramp 1 into main 4.
    let m = |k: f64| o.parallel_m + o.taper_m + k * o.spacing_m;
    let (m32, m21, m1) = (m(0.0), m(1.0), m(2.0));
    let down = o.downstream_m;
    let r3 = ramp(2) + o.parallel_m + lc; // ramp 3 reaches ramp 2's lane
    let r2 = ramp(1) + m21 - o.taper_m + lc; // ramp 2 reaches ramp 1's lane
    let r1 = ramp(0) + m1 - o.taper_m + lc; // ramp 1 reaches main 4
    let expected = [
        merge(
            "ramp-2",
            "ramp-3",
            [ramp(1) + m32, r3],
            weave + lc + weave + lc + down,
        ),
        merge("ramp-1", "ramp-2", [ramp(0) + m21, r2], weave + lc + down),
        merge(
            "ramp-1",
            "ramp-3",
            [ramp(0) + m21, r3 + weave + lc],
            weave + lc + down,
        ),
        merge("main-4", "ramp-1", [o.upstream_m + m1, r1], down),
        merge(
            "main-4",
            "ramp-2",
            [o.upstream_m + m1, r2 + weave + lc],
            down,
        ),
        merge(
            "main-4",
            "ramp-3",
            [o.upstream_m + m1, r3 + 2.0 * (weave + lc)],
            down,
        ),
    ];
    assert_conflicts(&routes, &expected);
    for (main_lanes, ramp_lanes) in [(1, 1), (2, 1), (3, 2), (6, 4)] {
        let o = OnRamp {
            main_lanes,
            ramp_lanes,
            ramp_radius_m: 60.0,
            ..OnRamp::default()
        };
        let (_, routes) = o.build().unwrap();
        let funnel = ramp_lanes + 1;
        assert_eq!(kinds(&routes), (0, funnel * (funnel - 1) / 2));
    }
}
