use super::*;

fn obs(id: &str, route: usize, s: f64, v: f64) -> Observed {
    Observed {
        id: id.into(),
        route,
        s,
        v,
        a: 0.0,
        entered_at: 0.0,
        ahead: Vec::new(),
        braking_ahead: Vec::new(),
        hazard: false,
        xi: 0.0,
    }
}

fn point() -> ConflictPoint {
    ConflictPoint::pair([0, 1], [18.25, 21.75], Params::default().zone_half_m)
}

#[test]
fn every_agent_computes_the_same_order() {
    let snap = vec![
        obs("a", 0, 2.0, 3.0),
        obs("b", 1, 4.0, 2.0),
        obs("c", 0, -6.0, 3.5),
        obs("d", 1, -5.0, 4.0),
    ];
    let p = Params::default();
    let orders: Vec<Vec<VehicleId>> = ["a", "b", "c", "d"]
        .iter()
        .filter_map(|me| {
            decide(
                &(*me).into(),
                1.0,
                &snap,
                &point(),
                60.0,
                &p,
                Policy::LeastAction,
            )
        })
        .map(|d| d.order)
        .collect();
    assert!(orders.len() >= 3);
    assert!(orders.windows(2).all(|w| w[0] == w[1]), "{orders:?}");
}

#[test]
fn committed_vehicles_lead_and_fcfs_follows_arrival() {
    let p = Params::default();
    // "a" is 1.5 m from the zone at 4 m/s: it cannot stop comfortably.
    let snap = vec![obs("a", 0, 18.25 - 4.8 - 1.5, 4.0), obs("b", 1, 10.0, 0.0)];
    let d = decide(
        &"b".into(),
        1.0,
        &snap,
        &point(),
        60.0,
        &p,
        Policy::LeastAction,
    )
    .unwrap();
    assert_eq!(d.committed, 1);
    assert_eq!(d.order[0].as_str(), "a");
    let f = decide(&"b".into(), 1.0, &snap, &point(), 60.0, &p, Policy::Fcfs).unwrap();
    assert_eq!(f.order[0].as_str(), "a");
    // a vehicle beyond the horizon or past the zone is not a candidate
    assert!(decide(
        &"b".into(),
        1.0,
        &snap,
        &point(),
        5.0,
        &p,
        Policy::LeastAction
    )
    .is_none());
    assert!(decide(
        &"a".into(),
        1.0,
        &[obs("a", 0, 40.0, 3.0)],
        &point(),
        60.0,
        &p,
        Policy::LeastAction
    )
    .is_none());
}

#[test]
fn a_car_at_rest_just_past_its_line_is_committed_and_goes_first() {
    let p = Params::default();
    // "a" crept 1 cm past its line (the zone's entry) and stopped there;
    // "b" comes on at speed. Rounded to the solver's 0.1 m, "a" sat
    // back on its line, not committed, and "b" was put first at a zone
    // "a" already occupied: each then waited for the other (b3d/jnc02,
    // seed 4, for good).
    let entry = 18.25 - p.zone_half_m;
    let snap = vec![
        obs("a", 0, entry + 0.01, 0.0),
        obs("b", 1, 21.75 - p.zone_half_m - 12.0, 4.0),
    ];
    for me in ["a", "b"] {
        let d = decide(
            &me.into(),
            1.0,
            &snap,
            &point(),
            60.0,
            &p,
            Policy::LeastAction,
        )
        .expect("both are candidates");
        assert_eq!(d.committed, 1, "{me}: {d:?}");
        assert_eq!(d.order[0].as_str(), "a", "{me}: {d:?}");
    }
    // the same at a zone chained behind its line: 1 cm past the line,
    // 2.37 m before this zone's entry (7.17 m to the point, rounded out
    // to 7.2, 2 cm before the line), it is committed here as well
    let mut chained = point();
    chained.members[0].line = entry - 2.38;
    let snap = vec![
        obs("a", 0, entry - 2.37, 0.0),
        obs("b", 1, 21.75 - p.zone_half_m - 12.0, 4.0),
    ];
    let d = decide(
        &"a".into(),
        1.0,
        &snap,
        &chained,
        60.0,
        &p,
        Policy::LeastAction,
    )
    .expect("a candidate");
    assert!(d.me_committed && d.committed == 1, "{d:?}");
}

#[test]
fn the_max_wait_rule_serves_no_one_before_the_queue_ahead_of_it() {
    let p = Params::default();
    let line = |route: usize| point().member(route).expect("a member").line;
    // "a" entered first but turned in behind a vehicle that entered at 50 s
    // and still waits before a's line (bound elsewhere: no candidate here);
    // "b" entered at 10 s and waits at its line. Both are overdue at 200 s.
    let mut a = obs("a", 0, line(0) - 10.0, 0.0);
    a.entered_at = 0.0;
    let mut b = obs("b", 1, line(1) - 0.5, 0.0);
    b.entered_at = 10.0;
    let alone = vec![a.clone(), b.clone()];
    let d = decide(
        &"b".into(),
        200.0,
        &alone,
        &point(),
        60.0,
        &p,
        Policy::LeastAction,
    )
    .expect("a decision");
    assert_eq!(d.order[0].as_str(), "a", "by entry alone: {d:?}");
    let moving_ahead = |front_m: f64| Ahead {
        front_m,
        entered_at: 50.0,
        route: 0,
        standing: false,
        stop_m: f64::INFINITY,
    };
    a.ahead = vec![moving_ahead(line(0) - 3.0)];
    let queued = vec![a.clone(), b];
    for me in ["a", "b"] {
        let d = decide(
            &me.into(),
            200.0,
            &queued,
            &point(),
            60.0,
            &p,
            Policy::LeastAction,
        )
        .expect("a decision");
        assert_eq!(d.order[0].as_str(), "b", "{me}: {d:?}");
        assert_eq!(d.overdue, 2, "{me}: {d:?}");
    }
    // one ahead that has crossed the line already holds nobody back
    a.ahead = vec![moving_ahead(line(0) + 1.0)];
    assert_eq!(queue::served_after(&a, line(0)), 0.0);
}

/// `me`'s order at [`point`] from `snapshot`, at 10 s, least action.
fn order_of(snapshot: &[Observed], me: &str) -> Option<Vec<VehicleId>> {
    decide(
        &me.into(),
        10.0,
        snapshot,
        &point(),
        60.0,
        &Params::default(),
        Policy::LeastAction,
    )
    .map(|d| d.order)
}

#[test]
fn no_zone_orders_a_car_behind_one_that_stands_and_leaves_its_path_before_it() {
    let line = |route: usize| point().member(route).expect("a member").line;
    // "a" rests 10 m before its line, "b" arrives on the other road
    let a = obs("a", 0, line(0) - 10.0, 0.0);
    let b = obs("b", 1, line(1) - 20.0, 4.0);
    let order = |a: &Observed, me: &str| order_of(&[a.clone(), b.clone()], me);
    let both = order(&a, "b").expect("a decision");
    assert_eq!(both.len(), 2, "alone, a is ordered: {both:?}");
    // ahead of "a", 3 m before its line, a vehicle of route 2 (which does
    // not pass this point) stands
    let ahead = |standing: bool, front_m: f64, route: usize| Ahead {
        front_m,
        entered_at: 0.0,
        route,
        standing,
        stop_m: if standing { front_m } else { f64::INFINITY },
    };
    let mut held = a.clone();
    held.ahead = vec![ahead(true, line(0) - 3.0, 2)];
    assert_eq!(order(&held, "b"), Some(vec!["b".into()]), "b goes alone");
    assert_eq!(order(&held, "a"), None, "a has no turn here");
    // but not if that one moves, is past a's line, or is ordered here too
    for other in [
        ahead(false, line(0) - 3.0, 2),
        ahead(true, line(0) + 1.0, 2),
        ahead(true, line(0) - 3.0, 0),
    ] {
        let mut a = a.clone();
        a.ahead = vec![other];
        assert_eq!(order(&a, "b").map(|o| o.len()), Some(2), "{other:?}");
    }
}

#[test]
fn the_max_wait_rule_lets_a_long_waiting_car_go_first() {
    let p = Params::default();
    // "a" waits at rest on route 0; "b" arrives moving on route 1
    let mut a = obs("a", 0, 18.25 - 4.8 - 6.0, 0.0);
    a.entered_at = 0.0;
    let mut b = obs("b", 1, 21.75 - 4.8 - 12.0, 4.0);
    b.entered_at = 119.0;
    let snap = vec![a, b];
    let early = decide(
        &"a".into(),
        120.0 - 1.0,
        &snap,
        &point(),
        60.0,
        &p,
        Policy::LeastAction,
    )
    .unwrap();
    assert_eq!(
        early.order[0].as_str(),
        "b",
        "waiting is free for a stopped car"
    );
    assert_eq!(early.overdue, 0);
    let late = decide(
        &"a".into(),
        121.0,
        &snap,
        &point(),
        60.0,
        &p,
        Policy::LeastAction,
    )
    .unwrap();
    assert_eq!(late.order[0].as_str(), "a");
    assert_eq!(late.overdue, 1);
    // the deciding vehicle's required entry follows its predecessor's exit
    let other = decide(
        &"b".into(),
        121.0,
        &snap,
        &point(),
        60.0,
        &p,
        Policy::LeastAction,
    )
    .unwrap();
    assert_eq!(other.order, late.order);
    assert!(other.t_req >= late.plan.t_out + p.headway_s - 1e-9);
}

/// Every road shipped under `scenarios/b3d/`, built as the processes
/// build it.
fn b3d_roads() -> Vec<(String, crate::run::RunRoad, Params, f64)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/b3d");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("scenarios/b3d is readable")
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|f| {
            let sc = crate::scenario::Scenario::load(f).expect("shipped scenario parses");
            let road = crate::run::RunRoad::new(&sc).expect("shipped road builds");
            (sc.name.clone(), road, sc.params, sc.sensing.horizon_m)
        })
        .collect()
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(400))]

    /// On the roads of several conflict zones that ship (crossings and
    /// merges, files split by upstream branches, stop lines of chained
    /// zones, committed prefixes, overdue vehicles), every vehicle's
    /// decision at every zone is the same with the DP as with brute
    /// force: order, cost, runner-up, plan and required entry.
    #[test]
    fn decisions_at_every_zone_of_every_b3d_road_equal_brute_force(
        pick in 0usize..64,
        at in 0usize..64,
        vehicles in proptest::collection::vec(
            (0usize..64, proptest::option::weighted(0.25, 0usize..8), 0.0f64..1.0, 0u32..9, 0.0f64..150.0),
            1..=6,
        ),
    ) {
        thread_local! {
            static ROADS: Vec<(String, crate::run::RunRoad, Params, f64)> = b3d_roads();
        }
        ROADS.with(|roads| -> Result<(), proptest::test_runner::TestCaseError> {
            let (name, road, params, horizon) = &roads[pick % roads.len()];
            let t = 150.0;
            // Vehicles on the routes through one zone, each somewhere
            // from 40 m before that zone (or, for some, another zone of
            // its route) to its middle; same-route vehicles at least 6 m
            // apart.
            let hub = &road.points[at % road.points.len()];
            let mut observed: Vec<Observed> = Vec::new();
            for (k, &(r, other, frac, v, waited)) in vehicles.iter().enumerate() {
                let route = hub.members[r % hub.members.len()].route;
                let zones = road.zones_on(route);
                let m = match other {
                    Some(z) => zones[z % zones.len()].member,
                    None => hub.members[r % hub.members.len()],
                };
                let s = (m.entry - 40.0 * frac + 0.5 * (m.exit - m.entry) * (1.0 - frac)).max(0.0);
                if observed.iter().any(|o| o.route == route && (o.s - s).abs() < 6.0) {
                    continue;
                }
                observed.push(Observed {
                    id: format!("v{k}").as_str().into(),
                    route,
                    s,
                    v: f64::from(v) * 1.5,
                    a: 0.0,
                    entered_at: t - waited,
                    ahead: Vec::new(),
                    braking_ahead: Vec::new(),
                    hazard: false,
                    xi: 0.0,
                });
            }
            set_ahead(&mut observed, road, t, params);
            for point in &road.points {
                for me in &observed {
                    let by = |method| {
                        decide_at(&me.id, t, &observed, point, *horizon, params, Policy::LeastAction, true, method)
                    };
                    let (dp, bf) = (by(Method::Dp), by(Method::Brute));
                    proptest::prop_assert_eq!(dp, bf, "{} at ({}, {}) for {}", name, point.x, point.y, me.id);
                }
            }
            Ok(())
        })?;
    }
}

#[test]
fn no_zone_orders_a_car_that_could_not_get_out_beyond_it() {
    let p = Params::default();
    let m0 = *point().member(0).expect("a member");
    // "a" rests 5 m before its line, "b" arrives on the other road
    let a = obs("a", 0, m0.line - 5.0, 0.0);
    let b = obs(
        "b",
        1,
        point().member(1).expect("a member").line - 20.0,
        4.0,
    );
    let order = |a: &Observed, me: &str| order_of(&[a.clone(), b.clone()], me);
    assert_eq!(
        order(&a, "b").map(|o| o.len()),
        Some(2),
        "alone, a is ordered"
    );
    // ahead of "a" on its route, a vehicle stands with its rear where "a"
    // would fit beyond the zone only in part
    let past = |rear: f64, standing: bool| Ahead {
        front_m: rear + p.length_m,
        entered_at: 0.0,
        route: 0,
        standing,
        stop_m: if standing {
            rear + p.length_m
        } else {
            f64::INFINITY
        },
    };
    let room = m0.clear + p.length_m + p.gap_min_m;
    let mut boxed = a.clone();
    boxed.ahead = vec![past(room - 0.5, true)];
    assert_eq!(order(&boxed, "b"), Some(vec!["b".into()]), "b goes alone");
    assert_eq!(order(&boxed, "a"), None, "a has no turn here");
    // but it has one if that vehicle moves, leaves room, or is not yet
    // wholly past a's line
    for other in [
        past(room - 0.5, false),
        past(room + 0.1, true),
        past(m0.line - 0.5, true),
    ] {
        let mut a = a.clone();
        a.ahead = vec![other];
        assert_eq!(order(&a, "b").map(|o| o.len()), Some(2), "{other:?}");
    }
    // a vehicle still moving but braking to rest short of room holds it
    // back too; braking to rest beyond room, it does not
    let braking = |rear: f64, rest_rear: f64| Ahead {
        stop_m: rest_rear + p.length_m,
        ..past(rear, false)
    };
    let mut to_stop = a.clone();
    to_stop.braking_ahead = vec![braking(m0.line + 1.0, room - 0.5)];
    assert_eq!(order(&to_stop, "a"), None, "braking to rest in the way");
    to_stop.braking_ahead = vec![braking(m0.line + 1.0, room + 0.1)];
    assert_eq!(
        order(&to_stop, "b").map(|o| o.len()),
        Some(2),
        "room at rest"
    );
    to_stop.braking_ahead = vec![braking(m0.line - 0.5, room - 0.5)];
    assert_eq!(
        order(&to_stop, "b").map(|o| o.len()),
        Some(2),
        "not yet wholly past a's line"
    );
    // and a car that can no longer stop before its line is ordered as it is
    let mut late = obs("a", 0, m0.line - 1.0, 6.0);
    late.ahead = vec![past(room - 0.5, true)];
    assert_eq!(order(&late, "b").map(|o| o.len()), Some(2), "committed");
}

#[test]
fn set_ahead_projects_where_a_braking_vehicle_ahead_comes_to_rest() {
    let sc = crate::scenario::Scenario::parse_toml(
        include_str!("../../../scenarios/cross-smoke.toml"),
        "cross-smoke.toml",
    )
    .expect("the smoke scenario parses");
    let road = crate::run::RunRoad::new(&sc).expect("its road builds");
    let p = sc.params;
    // on route 0 (about 44 m long): "me" at 2 m, and ahead of it three
    // others, one behind another: one cruising, one braking, one standing
    let at = |id: &str, s: f64, v: f64, a: f64| Observed {
        a,
        ..obs(id, 0, s, v)
    };
    let mut observed = vec![
        at("me", 2.0, 8.0, 0.0),
        at("cruising", 10.0, 8.0, 0.0),
        at("braking", 18.0, 6.0, -2.0),
        at("standing", 30.0, 0.0, -1.0),
    ];
    set_ahead(&mut observed, &road, 10.0, &p);
    let me = &observed[0];
    assert_eq!(me.ahead.len(), 1, "only the standing one queues: {me:?}");
    assert!(me.ahead[0].standing && (me.ahead[0].front_m - 30.0).abs() < 1e-9);
    assert!(road.routes[0].path.length() > 35.0);
    assert_eq!(me.ahead[0].stop_m, me.ahead[0].front_m);
    assert_eq!(me.braking_ahead.len(), 1, "{me:?}");
    let b = &me.braking_ahead[0];
    assert!((b.front_m - 18.0).abs() < 1e-9, "{b:?}");
    assert!(
        (b.stop_m - (18.0 + 36.0 / 4.0)).abs() < 1e-9,
        "v²/2b beyond: {b:?}"
    );
    // the cruising one is in neither list, and nobody is ahead of the last
    assert!(observed[3].ahead.is_empty() && observed[3].braking_ahead.is_empty());
}
