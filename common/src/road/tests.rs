use super::*;

fn line(points: &[(f64, f64)]) -> Polyline {
    Polyline::new(points.iter().map(|&(x, y)| Point::new(x, y)).collect()).expect("valid polyline")
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

/// A network with one edge per polyline, nodes named after positions.
fn network(edges: &[(&str, &[(f64, f64)])]) -> RoadNetwork {
    let mut net = RoadNetwork::new();
    let node = |net: &mut RoadNetwork, (x, y): (f64, f64)| {
        let name = format!("{x},{y}");
        net.node_id(&name)
            .unwrap_or_else(|| net.add_node(name, Point::new(x, y)).expect("node"))
    };
    for &(name, pts) in edges {
        let from = node(&mut net, pts[0]);
        let to = node(&mut net, pts[pts.len() - 1]);
        net.add_edge(name, from, to, line(pts)).expect("edge");
    }
    net
}

#[test]
fn polyline_rejects_bad_input() {
    assert_eq!(
        Polyline::new(vec![Point::origin()]),
        Err(RoadError::TooFewPoints { count: 1 })
    );
    assert_eq!(
        Polyline::new(vec![Point::origin(), Point::new(f64::NAN, 0.0)]),
        Err(RoadError::NonFinitePoint { index: 1 })
    );
    assert_eq!(
        Polyline::new(vec![
            Point::origin(),
            Point::new(1.0, 0.0),
            Point::new(1.0, 0.0)
        ]),
        Err(RoadError::ZeroLengthSegment { index: 1 })
    );
}

#[test]
fn pose_follows_and_extrapolates() {
    let l = line(&[(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)]);
    assert!(close(l.length(), 20.0));
    let cases = [
        (-2.0, (-2.0, 0.0), 0.0),
        (5.0, (5.0, 0.0), 0.0),
        (10.0, (10.0, 0.0), std::f64::consts::FRAC_PI_2),
        (15.0, (10.0, 5.0), std::f64::consts::FRAC_PI_2),
        (23.0, (10.0, 13.0), std::f64::consts::FRAC_PI_2),
    ];
    for (s, (x, y), heading) in cases {
        let p = l.pose_at(s);
        assert!(
            close(p.position.x, x) && close(p.position.y, y),
            "s={s}: {p:?}"
        );
        assert!(close(p.heading, heading), "s={s}: {p:?}");
    }
}

#[test]
fn concat_drops_the_joint_and_rejects_gaps() {
    let a = line(&[(0.0, 0.0), (1.0, 0.0)]);
    let b = line(&[(1.0, 0.0), (1.0, 2.0)]);
    let c = line(&[(5.0, 5.0), (6.0, 5.0)]);
    let ab = Polyline::concat([&a, &b]).expect("connected");
    assert_eq!(ab.points().len(), 3);
    assert!(close(ab.length(), 3.0));
    assert!(matches!(
        Polyline::concat([&a, &b, &c]),
        Err(RoadError::Disjoint { part: 2, .. })
    ));
}

#[test]
fn network_rejects_bad_edges() {
    let mut net = RoadNetwork::new();
    let a = net.add_node("a", Point::origin()).expect("a");
    let b = net.add_node("b", Point::new(1.0, 0.0)).expect("b");
    assert!(matches!(
        net.add_node("a", Point::origin()),
        Err(RoadError::DuplicateNode { .. })
    ));
    let ab = line(&[(0.0, 0.0), (1.0, 0.0)]);
    assert!(matches!(
        net.add_edge("ba", b, a, ab.clone()),
        Err(RoadError::EndpointMismatch { ref node, .. }) if node == "b"
    ));
    assert!(matches!(
        net.add_edge("ax", a, NodeId(7), ab.clone()),
        Err(RoadError::UnknownNode {
            node: NodeId(7),
            ..
        })
    ));
    let near = line(&[(0.0, 5e-7), (1.0, 0.0)]);
    let id = net.add_edge("ab", a, b, near).expect("within tolerance");
    assert_eq!(net.edge(id).map(|e| e.path.start()), Some(Point::origin()));
    assert_eq!(net.edge_id("ab"), Some(id));
    assert_eq!(net.node(a).map(|n| n.name.as_str()), Some("a"));
    assert!(matches!(
        net.add_edge("ab", a, b, ab),
        Err(RoadError::DuplicateEdge { .. })
    ));
}

#[test]
fn route_errors_name_the_route_and_edge() {
    let net = network(&[
        ("e1", &[(0.0, 0.0), (1.0, 0.0)]),
        ("e2", &[(1.0, 0.0), (2.0, 0.0)]),
        ("e3", &[(5.0, 0.0), (6.0, 0.0)]),
    ]);
    let r = net.route("r", &["e1", "e2"]).expect("connected");
    assert_eq!(r.edges.len(), 2);
    assert!(close(r.path.length(), 2.0));
    assert_eq!(
        net.route("r", &["e1", "nope"]),
        Err(RoadError::UnknownEdge {
            route: "r".into(),
            edge: "nope".into()
        })
    );
    assert_eq!(
        net.route("r", &["e1", "e3"]),
        Err(RoadError::Disconnected {
            route: "r".into(),
            edge: "e3".into(),
            previous: "e1".into()
        })
    );
    assert_eq!(
        net.route("r", &[]),
        Err(RoadError::EmptyRoute { route: "r".into() })
    );
}

#[test]
fn cross_intersection_routes_cross_once_where_computed() {
    let arm = 20.0;
    let (net, routes) = cross_intersection(arm).expect("valid arm");
    assert_eq!(net.edges().len(), 12);
    assert_eq!(routes[0].name, "southbound");
    assert_eq!(routes[1].name, "westbound");
    for r in &routes {
        assert!(close(r.path.length(), 2.0 * arm), "{}", r.name);
    }
    // Southbound runs down x = -1.75 from y = 20; westbound along
    // y = 1.75 from x = 20. They meet at (-1.75, 1.75): 20 - 1.75 m and
    // 20 + 1.75 m from their starts.
    let conflicts = find_conflicts(&routes);
    assert_eq!(conflicts.len(), 1, "{conflicts:?}");
    let c = conflicts[0];
    assert_eq!(c.kind, ConflictKind::Crossing);
    assert_eq!(c.routes, [0, 1]);
    assert!(close(c.at[0], 18.25) && close(c.at[1], 21.75), "{c:?}");
    assert!(close(c.point.x, -1.75) && close(c.point.y, 1.75), "{c:?}");
    assert_eq!(c.shared_m, 0.0);
    assert!(matches!(
        cross_intersection(3.0),
        Err(RoadError::ArmTooShort { .. })
    ));
    assert!(cross_intersection(f64::NAN).is_err());
}

#[test]
fn shared_final_edge_is_one_merge() {
    // Two approaches join at the origin, then share a two-segment edge.
    let net = network(&[
        ("a_in", &[(-10.0, 0.0), (0.0, 0.0)]),
        ("b_in", &[(-3.0, -6.0), (0.0, -6.0), (0.0, 0.0)]),
        ("shared", &[(0.0, 0.0), (4.0, 0.0), (10.0, 3.0)]),
    ]);
    let routes = [
        net.route("a", &["a_in", "shared"]).expect("a"),
        net.route("b", &["b_in", "shared"]).expect("b"),
    ];
    let conflicts = find_conflicts(&routes);
    assert_eq!(conflicts.len(), 1, "{conflicts:?}");
    let c = conflicts[0];
    assert_eq!(c.kind, ConflictKind::Merge);
    assert!(close(c.at[0], 10.0) && close(c.at[1], 9.0), "{c:?}");
    assert!(close(c.shared_m, 4.0 + 45f64.sqrt()), "{c:?}");
    assert!(close(c.point.x, 0.0) && close(c.point.y, 0.0));
}

#[test]
fn diverge_is_not_a_conflict() {
    let net = network(&[
        ("common", &[(0.0, 0.0), (5.0, 0.0)]),
        ("left", &[(5.0, 0.0), (5.0, 5.0)]),
        ("right", &[(5.0, 0.0), (5.0, -5.0)]),
    ]);
    let split = [
        net.route("l", &["common", "left"]).expect("l"),
        net.route("r", &["common", "right"]).expect("r"),
    ];
    assert_eq!(find_conflicts(&split), []);
    // Only a common start point.
    let fork = [
        net.route("l2", &["left"]).expect("l2"),
        net.route("r2", &["right"]).expect("r2"),
    ];
    assert_eq!(find_conflicts(&fork), []);
}

#[test]
fn route_crossing_two_others_gives_two_conflicts() {
    // The crossing with `s1` falls on a vertex of `w` and of `s1`.
    let net = network(&[
        ("w", &[(10.0, 0.0), (-5.0, 0.0), (-10.0, 0.0)]),
        ("s1", &[(-5.0, 10.0), (-5.0, 0.0), (-5.0, -10.0)]),
        ("s2", &[(5.0, 10.0), (5.0, -10.0)]),
    ]);
    let routes = [
        net.route("w", &["w"]).expect("w"),
        net.route("s1", &["s1"]).expect("s1"),
        net.route("s2", &["s2"]).expect("s2"),
    ];
    let conflicts = find_conflicts(&routes);
    let got: Vec<_> = conflicts.iter().map(|c| (c.routes, c.at)).collect();
    assert_eq!(got.len(), 2, "{conflicts:?}");
    assert_eq!(got[0].0, [0, 1]);
    assert!(close(got[0].1[0], 15.0) && close(got[0].1[1], 10.0));
    assert_eq!(got[1].0, [0, 2]);
    assert!(close(got[1].1[0], 5.0) && close(got[1].1[1], 10.0));
}

#[test]
fn layout_relates_lanes_and_extents() {
    // Two roads crossing at 30° at the origin, and a third route that
    // shares the first one's start and then turns off.
    let (c30, s30) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let net = network(&[
        ("a", &[(-20.0, 0.0), (0.0, 0.0), (20.0, 0.0)]),
        ("b", &[(-20.0 * c30, -20.0 * s30), (20.0 * c30, 20.0 * s30)]),
        ("c", &[(0.0, 0.0), (0.0, -20.0)]),
    ]);
    let routes = vec![
        net.route("a", &["a"]).expect("a"),
        net.route("b", &["b"]).expect("b"),
    ];
    let layout = RoadLayout::new(routes);
    assert_eq!(layout.conflicts.len(), 1);
    assert_eq!(layout.lanes.len(), 2);
    let [ea, eb] = layout.extent(0, 2.8).expect("a conflict");
    let half = 2.8 / s30;
    for e in [ea, eb] {
        assert!((e[0] - (20.0 - half)).abs() < 2e-3 && (e[1] - (20.0 + half)).abs() < 2e-3);
    }
    assert_eq!(layout.extent(1, 2.8), None);
    assert_eq!(layout.extent(0, 0.0), None);
    assert_eq!(layout.extent(0, f64::NAN), None);

    // Same start: one entry lane, split where `c` turns off.
    let mut net = net;
    let o = net.node_id("0,0").expect("node");
    let w = net.node_id("-20,0").expect("node");
    let line2 = line(&[(-20.0, 0.0), (0.0, 0.0)]);
    net.add_edge("a1", w, o, line2).expect("a1");
    let routes = vec![
        net.route("a", &["a"]).expect("a"),
        net.route("turn", &["a1", "c"]).expect("turn"),
    ];
    let layout = RoadLayout::new(routes);
    assert!(layout.conflicts.is_empty(), "{:?}", layout.conflicts);
    assert_eq!(layout.lanes.len(), 1);
    assert_eq!(layout.lane_of(1), Some(0));
    assert_eq!(layout.lane_of(2), None);
    let split = layout.split(1, 0).expect("split");
    assert!(close(split.shared_m, 20.0) && close(split.point.x, 0.0));
    let c = Conflict {
        kind: ConflictKind::Merge,
        routes: [2, 5],
        at: [1.0, 2.0],
        shared_m: 3.0,
        point: Point::origin(),
    };
    assert_eq!(
        (c.at_on(5), c.at_on(3), c.other(2), c.other(4)),
        (Some(2.0), None, Some(5), None)
    );
}

#[test]
fn several_crossings_of_one_pair_are_ordered() {
    let net = network(&[
        ("straight", &[(0.0, 0.0), (30.0, 0.0)]),
        ("zigzag", &[(0.0, 5.0), (10.0, -5.0), (20.0, 5.0)]),
    ]);
    let routes = [
        net.route("s", &["straight"]).expect("s"),
        net.route("z", &["zigzag"]).expect("z"),
    ];
    let at: Vec<_> = find_conflicts(&routes).iter().map(|c| c.at).collect();
    let leg = 50f64.sqrt();
    assert_eq!(at.len(), 2, "{at:?}");
    assert!(close(at[0][0], 5.0) && close(at[0][1], leg));
    assert!(close(at[1][0], 15.0) && close(at[1][1], 3.0 * leg));
}
