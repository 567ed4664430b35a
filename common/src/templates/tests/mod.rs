//! The templates' tests: the helpers and variants they share, and the
//! properties every template has; [`by_hand`] checks each one's conflicts.

use super::geometry::{angle_of, cross, left_of, right_of, rotate, unit};
use super::junction::{FOUR_ARMS, T_MOVEMENTS};
use super::*;
use crate::network::NetworkSpec;
use crate::road::{find_conflicts, Conflict, ConflictKind, RoadLayout};
use crate::road::{Point, Polyline, RoadError, Route, LANE_OFFSET_M};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

mod by_hand;

/// Tolerance (m) of distances along sampled curves against their
/// closed forms: the chords of a 2° step fall short of the arc by about
/// 5e-5 of its length, 1 mm on a 15 m quarter circle.
const TOL: f64 = 0.005;
const O: f64 = LANE_OFFSET_M;

fn kinds(routes: &[Route]) -> (usize, usize) {
    let c = find_conflicts(routes);
    let crossings = c
        .iter()
        .filter(|c| c.kind == ConflictKind::Crossing)
        .count();
    (crossings, c.len() - crossings)
}

/// Every template variant the tests exercise.
fn variants() -> Vec<(&'static str, NetworkSpec)> {
    let wide = Roundabout {
        arms: 5,
        radius_m: 20.0,
        entry_radius_m: 10.0,
        exit_radius_m: 12.0,
        ..Roundabout::default()
    };
    let skewed = |angle_deg| TJunction {
        angle_deg,
        ..TJunction::default()
    };
    vec![
        ("t", NetworkSpec::TJunction(TJunction::default())),
        ("t-30", NetworkSpec::TJunction(skewed(30.0))),
        ("t-135", NetworkSpec::TJunction(skewed(135.0))),
        ("four-way", NetworkSpec::FourWay(FourWay::default())),
        ("roundabout", NetworkSpec::Roundabout(Roundabout::default())),
        (
            "roundabout-3",
            NetworkSpec::Roundabout(Roundabout {
                arms: 3,
                ..Roundabout::default()
            }),
        ),
        ("roundabout-5", NetworkSpec::Roundabout(wide)),
        ("lane-drop", NetworkSpec::LaneDrop(LaneDrop::default())),
        (
            "lane-drop-6-1",
            NetworkSpec::LaneDrop(LaneDrop {
                lanes: 6,
                kept_lanes: 1,
                ..LaneDrop::default()
            }),
        ),
        ("on-ramp", NetworkSpec::OnRamp(OnRamp::default())),
        ("grid", NetworkSpec::Grid(Grid::default())),
        (
            "grid-1x3",
            NetworkSpec::Grid(Grid {
                rows: 1,
                cols: 3,
                turn_at: 1,
                ..Grid::default()
            }),
        ),
    ]
}

#[test]
fn a_grid_route_crosses_its_junctions_and_turns_where_asked() {
    let g = Grid::default();
    let (net, routes) = NetworkSpec::Grid(g).build().unwrap();
    assert_eq!(routes.len(), 48);
    let route = |n: &str| routes.iter().find(|r| r.name == n).unwrap();
    // in, then per junction a movement, streets between, and out
    assert_eq!(route("west2-through").edges.len(), 1 + 4 + 3 + 1);
    // straight across j2.1, left at j2.2, straight across j1.2, out north
    let left = route("west2-left");
    assert_eq!(left.edges.len(), 1 + 3 + 2 + 1);
    let names: Vec<&str> = left
        .edges
        .iter()
        .map(|&e| net.edge(e).unwrap().name.as_str())
        .collect();
    assert_eq!(names[3], "j2.2-west-north", "{names:?}");
    let end = *left.path.points().last().unwrap();
    assert!(
        (end.x - (60.0 + O)).abs() < 1e-9 && (end.y - 40.0).abs() < 1e-9,
        "{end:?}"
    );
    // a left turn and the opposing through movement cross at j2.2
    let (crossings, _) = kinds(&routes);
    assert!(crossings > 16 * 4, "{crossings} crossings in 16 junctions");
}

#[test]
fn grid_parameters_out_of_range_name_the_field() {
    for (g, field) in [
        (
            Grid {
                rows: 0,
                ..Grid::default()
            },
            "rows",
        ),
        (
            Grid {
                cols: 9,
                ..Grid::default()
            },
            "cols",
        ),
        (
            Grid {
                block_m: 20.0,
                ..Grid::default()
            },
            "block_m",
        ),
        (
            Grid {
                turn_at: 5,
                ..Grid::default()
            },
            "turn_at",
        ),
        (
            Grid {
                arm_m: 12.0,
                ..Grid::default()
            },
            "arm_m",
        ),
    ] {
        match g.validate() {
            Err(RoadError::Parameter { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}

#[test]
fn every_route_is_smooth() {
    // Consecutive segments turn by at most one arc step: no kinks where
    // a turn, a ring or a lane change meets a straight.
    for (name, spec) in variants() {
        let (_, routes) = spec.build().unwrap();
        for r in &routes {
            let p = r.path.points();
            for w in p.windows(3) {
                let (u, v) = (w[1] - w[0], w[2] - w[1]);
                let turn = cross(u, v).atan2(u.dot(&v)).abs();
                assert!(
                    turn <= ARC_MAX_STEP_RAD + 1e-9,
                    "{name} {}: {turn} at {:?}",
                    r.name,
                    w[1]
                );
            }
        }
    }
}

#[test]
fn entry_lanes_and_splits() {
    let f = FourWay::default();
    let layout = RoadLayout::new(f.build().unwrap().1);
    assert_eq!(layout.lanes.len(), 4);
    for (k, lane) in layout.lanes.iter().enumerate() {
        assert_eq!(lane.routes, [3 * k, 3 * k + 1, 3 * k + 2]);
    }
    assert_eq!(layout.lane_of(7), Some(2));
    assert_eq!(layout.splits.len(), 12);
    for s in &layout.splits {
        // One approach, then apart at its stop line.
        assert!((s.shared_m - (f.arm_m - f.stop_m())).abs() < 1e-9, "{s:?}");
    }
    // The south approach's left turn: its conflicts in order along it.
    let south_left = 6;
    let on: Vec<(f64, &str)> = layout
        .conflicts_on(south_left)
        .iter()
        .map(|c| (c.at_m, layout.routes[c.other].name.as_str()))
        .collect();
    assert_eq!(on.len(), 6, "{on:?}");
    assert!(on.windows(2).all(|w| w[0].0 <= w[1].0));
    // First the adjacent left turn from the east (at 37.9 m), then the
    // through lane from the west (38.8 m).
    assert_eq!(on[0].1, "east-left");
    assert_eq!(on[1].1, "west-through");

    // Roundabout: routes from one arm share the approach, the entry and
    // the ring up to the first exit.
    let r = Roundabout::default();
    let layout = RoadLayout::new(r.build().unwrap().1);
    let c = r.curves();
    let first_exit = r.arm_m - c.entry_x_m
        + r.entry_radius_m * (FRAC_PI_2 - c.entry_angle_rad)
        + r.radius_m * (FRAC_PI_2 - c.entry_angle_rad - c.exit_angle_rad);
    let s = layout.split(2, 0).unwrap();
    assert_eq!(s.routes, [0, 2]);
    assert!(
        (s.shared_m - first_exit).abs() < TOL,
        "{s:?} vs {first_exit}"
    );
    assert!(layout.split(0, 3).is_none());

    // Lane drop and on-ramp: every lane is its own entry.
    let layout = RoadLayout::new(OnRamp::default().build().unwrap().1);
    assert_eq!(layout.lanes.len(), 7);
    assert!(layout.splits.is_empty());
}

#[test]
fn extents_of_crossings_and_lane_changes() {
    let clearance = 2.8;
    // A right-angled crossing is near for the clearance either side.
    let f = FourWay::default();
    let layout = RoadLayout::new(f.build().unwrap().1);
    let (i, c) = layout
        .conflicts
        .iter()
        .enumerate()
        .find(|(_, c)| {
            c.kind == ConflictKind::Crossing && (c.point - Point::new(-O, O)).norm() < 1e-9
        })
        .unwrap();
    for (k, e) in layout.extent(i, clearance).unwrap().iter().enumerate() {
        assert!((e[0] - (c.at[k] - clearance)).abs() < 2e-3, "{e:?} {c:?}");
        assert!((e[1] - (c.at[k] + clearance)).abs() < 2e-3, "{e:?} {c:?}");
    }

    // Lane 4 changes into lane 3 over the taper from x = upstream_m: the
    // first arc of its reverse curve (radius r, centre r above lane 4's
    // line) comes within the clearance of lane 3's line once it has
    // risen w − c, and lane 3's line is within c of that arc once
    // |p − centre| = r − c.
    let d = LaneDrop::default();
    let layout = RoadLayout::new(d.build().unwrap().1);
    let (t, w) = (d.taper_m, LANE_WIDTH_M);
    let phi = 2.0 * (w / t).atan();
    let r = t / (2.0 * phi.sin());
    let dx_change = (r * r - (r - (w - clearance)).powi(2)).sqrt();
    let dx_lane = ((r - clearance).powi(2) - (r - w).powi(2)).sqrt();
    let i = layout
        .conflicts
        .iter()
        .position(|c| c.routes == [2, 3])
        .unwrap();
    let c = layout.conflicts[i];
    let [lane3, lane4] = layout.extent(i, clearance).unwrap();
    // The chords stray up to ARC_SAGITTA_M towards lane 3; at the
    // curve's slope there (about 4°) that moves the edge by up to 3 cm.
    let slope = (dx_change / r).asin().tan();
    let tol = ARC_SAGITTA_M / slope + 1e-3;
    assert!(
        (lane3[0] - (d.upstream_m + dx_lane)).abs() < tol,
        "{lane3:?}"
    );
    let along = d.upstream_m + r * (dx_change / r).asin();
    assert!((lane4[0] - along).abs() < tol, "{lane4:?}");
    assert_eq!([lane3[1], lane4[1]], c.at);
    // About 41 m of the 60 m taper is too near to ride beside.
    assert!((c.at[0] - lane3[0] - 41.0).abs() < 1.0, "{lane3:?}");

    // Every conflict of every variant has a finite stretch about it.
    for (name, spec) in variants() {
        let layout = RoadLayout::new(spec.build().unwrap().1);
        for i in 0..layout.conflicts.len() {
            let c = layout.conflicts[i];
            for (k, e) in layout.extent(i, clearance).unwrap().iter().enumerate() {
                assert!(e[0] <= c.at[k] && c.at[k] <= e[1], "{name}: {c:?} {e:?}");
                assert!(e[1] - e[0] < 100.0, "{name}: {c:?} {e:?}");
            }
        }
    }
}

fn field_of(e: RoadError) -> (String, String) {
    match e {
        RoadError::Parameter { field, allowed, .. } => (field, allowed),
        other => panic!("expected a parameter error, got {other:?}"),
    }
}

#[test]
fn bad_parameters_name_field_and_range() {
    let t = |f: fn(&mut TJunction)| {
        let mut t = TJunction::default();
        f(&mut t);
        field_of(t.build().unwrap_err())
    };
    assert_eq!(
        t(|t| t.angle_deg = 20.0),
        ("angle_deg".into(), "[30, 150]".into())
    );
    assert_eq!(t(|t| t.angle_deg = f64::NAN).0, "angle_deg");
    assert_eq!(t(|t| t.corner_radius_m = -1.0).0, "corner_radius_m");
    let (field, allowed) = t(|t| t.arm_m = 17.0);
    assert_eq!(field, "arm_m");
    assert!(allowed.starts_with("[18, 5000]"), "{allowed}");
    // A skewed stem's stop line is farther out; so is the shortest arm.
    let (_, allowed) = t(|t| {
        t.angle_deg = 30.0;
        t.arm_m = 30.0;
    });
    assert!(allowed.starts_with("[39.86, 5000]"), "{allowed}");

    let e = FourWay {
        arm_m: 10.0,
        ..FourWay::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!(field_of(e).0, "arm_m");

    let r = |f: fn(&mut Roundabout)| {
        let mut r = Roundabout::default();
        f(&mut r);
        field_of(r.build().unwrap_err())
    };
    let (field, allowed) = r(|r| r.arms = 5);
    assert_eq!(field, "arms");
    assert!(allowed.contains("at most 4 fit"), "{allowed}");
    assert_eq!(r(|r| r.arms = 2).0, "arms");
    assert_eq!(
        r(|r| r.radius_m = 1.0),
        ("radius_m".into(), "[5, 100]".into())
    );
    assert_eq!(r(|r| r.entry_radius_m = 0.0).0, "entry_radius_m");
    assert_eq!(r(|r| r.exit_radius_m = 1e9).0, "exit_radius_m");
    assert_eq!(r(|r| r.arm_m = 30.0).0, "arm_m");

    let d = |f: fn(&mut LaneDrop)| {
        let mut d = LaneDrop::default();
        f(&mut d);
        field_of(d.build().unwrap_err())
    };
    assert_eq!(d(|d| d.lanes = 1), ("lanes".into(), "[2, 8]".into()));
    assert_eq!(
        d(|d| d.kept_lanes = 4),
        ("kept_lanes".into(), "[1, 3]".into())
    );
    assert_eq!(d(|d| d.kept_lanes = 0).0, "kept_lanes");
    assert_eq!(d(|d| d.taper_m = 5.0).0, "taper_m");
    let (field, allowed) = d(|d| d.spacing_m = 65.0);
    assert_eq!(field, "spacing_m");
    assert_eq!(allowed, "[70, 5000] = [taper_m + 10, 5000]");
    assert_eq!(d(|d| d.upstream_m = 0.0).0, "upstream_m");
    assert_eq!(d(|d| d.downstream_m = f64::INFINITY).0, "downstream_m");

    let o = |f: fn(&mut OnRamp)| {
        let mut o = OnRamp::default();
        f(&mut o);
        field_of(o.build().unwrap_err())
    };
    assert_eq!(o(|o| o.main_lanes = 0).0, "main_lanes");
    assert_eq!(o(|o| o.ramp_lanes = 5).0, "ramp_lanes");
    assert_eq!(o(|o| o.ramp_angle_deg = 60.0).0, "ramp_angle_deg");
    let (field, allowed) = o(|o| o.ramp_radius_m = 15.0);
    assert_eq!(field, "ramp_radius_m");
    assert!(allowed.starts_with("[17, 5000]"), "{allowed}");
    assert_eq!(o(|o| o.parallel_m = 0.0).0, "parallel_m");
    assert_eq!(o(|o| o.ramp_m = 1.0).0, "ramp_m");
}

#[test]
fn every_angle_and_corner_builds() {
    for angle in (30..=150).step_by(5) {
        for corner in [0.0, 2.0, 4.5, 10.0, 30.0] {
            let t = TJunction {
                angle_deg: f64::from(angle),
                corner_radius_m: corner,
                arm_m: 200.0,
            };
            let (_, routes) = t.build().unwrap();
            assert_eq!(kinds(&routes), (3, 3), "{angle}° corner {corner}");
        }
    }
}

/// `route` moved rigidly: rotated by `angle` about the origin, then
/// shifted by `shift`.
fn moved(route: &Route, angle: f64, shift: Vector) -> Route {
    let pts = route
        .path
        .points()
        .iter()
        .map(|p| Point::origin() + rotate(p.coords, angle) + shift)
        .collect();
    Route {
        path: Polyline::new(pts).unwrap(),
        ..route.clone()
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// Conflicts are properties of the geometry, not of where the
    /// network sits: moving every route by one rigid motion moves the
    /// conflict points with them and leaves every route distance, kind
    /// and shared length as it was, and the entry lanes and splits too.
    #[test]
    fn conflicts_are_invariant_under_rigid_motions(
        which in 0usize..10,
        angle in -PI..PI,
        x in -5_000.0f64..5_000.0,
        y in -5_000.0f64..5_000.0,
    ) {
        let (_, routes) = variants()[which].1.build().unwrap();
        let shift = Vector::new(x, y);
        let moved_routes: Vec<Route> = routes.iter().map(|r| moved(r, angle, shift)).collect();
        let (a, b) = (RoadLayout::new(routes), RoadLayout::new(moved_routes));
        prop_assert_eq!(a.conflicts.len(), b.conflicts.len());
        let eps = 1e-6;
        for (c, d) in a.conflicts.iter().zip(&b.conflicts) {
            prop_assert_eq!((c.kind, c.routes), (d.kind, d.routes));
            prop_assert!((c.at[0] - d.at[0]).abs() < eps && (c.at[1] - d.at[1]).abs() < eps,
                "{:?} vs {:?}", c, d);
            prop_assert!((c.shared_m - d.shared_m).abs() < eps);
            let p = Point::origin() + rotate(c.point.coords, angle) + shift;
            prop_assert!((p - d.point).norm() < eps, "{:?} vs {:?}", p, d.point);
        }
        let lanes = |l: &RoadLayout| l.lanes.iter().map(|l| l.routes.clone()).collect::<Vec<_>>();
        prop_assert_eq!(lanes(&a), lanes(&b));
        prop_assert_eq!(a.splits.len(), b.splits.len());
        for (s, t) in a.splits.iter().zip(&b.splits) {
            prop_assert_eq!(s.routes, t.routes);
            prop_assert!((s.shared_m - t.shared_m).abs() < eps);
        }
    }
}
