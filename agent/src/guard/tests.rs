//! The guards' tests: the releases from a turn and the bindings relied on.
use etiquette_common::wire::Beacon;

use etiquette_common::turns::TURN_CYCLE_TICKS;

use super::*;
use crate::test_run as run;

/// `id` of the demand of `m` at `s` m along its route.
fn at(m: &Manifest, id: &VehicleId, s: f64) -> Known {
    let a = m
        .demand
        .iter()
        .find(|a| a.id == *id)
        .expect("in the demand");
    Known {
        beacon: Beacon {
            id: id.clone(),
            k: 100,
            route: a.route_index as u32,
            s,
            v: 3.0,
            a: 0.0,
            x: 0.0,
            y: 0.0,
            heading: 0.0,
            length: m.scenario.params.length_m,
            entered_at: a.time_s,
            hazard: false,
        },
        age: 0,
        still_since: 100,
    }
}

/// The last and the second last vehicles of `route` in the demand.
fn last_two(m: &Manifest, route: usize) -> (VehicleId, VehicleId) {
    let mut of: Vec<&VehicleId> = m
        .demand
        .iter()
        .filter(|a| a.route_index == route)
        .map(|a| &a.id)
        .collect();
    let last = of.pop().expect("a vehicle").clone();
    (last, of.pop().expect("two vehicles").clone())
}

#[test]
fn a_bound_head_is_released_once_the_last_vehicle_of_the_other_road_is_out() {
    let (m, road) = run(
        include_str!("../../../scenarios/cross-paper.toml"),
        "cross-paper",
    );
    let p = m.scenario.params;
    let exit = road.zones_on(0)[0].member.exit;
    let mut d = Drained::new(1, &m, &road);
    assert!(!d.released(), "nobody seen out yet");
    let (last, before) = last_two(&m, 0);
    // any vehicle but the last, out: not enough (one may come after it)
    d.observe(&[at(&m, &before, exit + p.length_m + 5.0)], &road, &p);
    assert!(!d.released());
    // the last one in the zone, its rear not out yet
    d.observe(&[at(&m, &last, exit + p.length_m - 0.01)], &road, &p);
    assert!(!d.released());
    // its rear past the exit: every vehicle of that road has crossed
    d.observe(&[at(&m, &last, exit + p.length_m)], &road, &p);
    assert!(d.released());
    // and it stays released when that vehicle is forgotten
    d.observe(&[], &road, &p);
    assert!(d.released());
    // the other road's head is not released by its own road's drain
    let mut other = Drained::new(0, &m, &road);
    let (own_last, _) = last_two(&m, 1);
    other.observe(&[at(&m, &last, 1e3), at(&m, &own_last, 1e3)], &road, &p);
    assert!(other.released());
    let mut other = Drained::new(0, &m, &road);
    other.observe(&[at(&m, &last, 1e3)], &road, &p);
    assert!(!other.released());
}

#[test]
fn a_route_of_two_lines_waits_for_the_zones_past_its_line_too() {
    // hwy06's route 2 meets route 3 at its first line and route 1 at a
    // later one; a follower behind the bound head may be proven
    // stoppable through it at the later line, so that zone must be
    // drained as well before the head is released at the first
    let (m, road) = run(include_str!("../../../scenarios/b3d/hwy06.toml"), "hwy06");
    let p = m.scenario.params;
    let zones = road.zones_on(2);
    let lines: BTreeSet<u64> = zones.iter().map(|z| z.member.line.to_bits()).collect();
    assert!(lines.len() >= 2, "route 2 has two lines: {zones:?}");
    let (last3, _) = last_two(&m, 3);
    let (last1, _) = last_two(&m, 1);
    let mut d = Drained::new(2, &m, &road);
    d.observe(&[at(&m, &last3, 1e4)], &road, &p);
    assert!(!d.released(), "route 1 still comes through the later zone");
    d.observe(&[at(&m, &last1, 1e4)], &road, &p);
    assert!(d.released());
}

#[test]
fn a_route_that_shares_its_entry_lane_waits_for_the_lanes_other_routes_too() {
    // jnc02: through, left and right turns share their entry lanes; a
    // vehicle behind on another route of the lane could be proven
    // through the bound one at a line of its own route, so the zones
    // of those routes must be drained as well
    let (m, road) = run(include_str!("../../../scenarios/b3d/jnc02.toml"), "jnc02");
    let p = m.scenario.params;
    let lane = |r: usize| -> Vec<usize> {
        (0..road.routes.len())
            .filter(|&b| b != r && road.entry_lane(b) == road.entry_lane(r))
            .collect()
    };
    let shared = (0..road.routes.len())
        .find(|&r| !lane(r).is_empty())
        .expect("jnc02 has routes that share a lane");
    let conflicting = |r: usize| -> BTreeSet<usize> {
        road.zones_on(r)
            .iter()
            .flat_map(|z| {
                road.points[z.zone]
                    .members
                    .iter()
                    .filter(|om| om.class != z.member.class)
                    .map(|om| om.route)
            })
            .collect()
    };
    let own = conflicting(shared);
    // routes in the way of a lane-mate only, not of this route
    let lanes: BTreeSet<usize> = lane(shared)
        .into_iter()
        .flat_map(conflicting)
        .filter(|r| !own.contains(r))
        .collect();
    assert!(!lanes.is_empty(), "jnc02's lanes split to other conflicts");
    let out = |routes: &mut dyn Iterator<Item = usize>| -> Vec<Known> {
        routes
            .filter_map(|r| m.demand.iter().rfind(|a| a.route_index == r))
            .map(|a| at(&m, &a.id, 1e4))
            .collect()
    };
    let mut d = Drained::new(shared, &m, &road);
    d.observe(&out(&mut own.iter().copied()), &road, &p);
    assert!(
        !d.released(),
        "its own conflicts are drained, those of its lane-mates are not"
    );
    d.observe(&out(&mut lanes.iter().copied()), &road, &p);
    assert!(d.released());
    // and everyone out releases it too
    let mut all = Drained::new(shared, &m, &road);
    let everyone: Vec<Known> = m.demand.iter().map(|a| at(&m, &a.id, 1e4)).collect();
    all.observe(&everyone, &road, &p);
    assert!(all.released());
}

/// Every vehicle of the demand of `m` past the end of its route.
fn everyone_out(m: &Manifest) -> Vec<Known> {
    m.demand.iter().map(|a| at(m, &a.id, 1e4)).collect()
}

#[test]
fn a_quiet_junction_releases_only_after_hearing_it_long_enough() {
    let (m, road) = run(
        include_str!("../../../scenarios/cross-paper.toml"),
        "cross-paper",
    );
    let p = m.scenario.params;
    let cell_m = m.scenario.sensing.cell_m;
    let mut q = Quiet::new(1, &road, cell_m);
    let all: BTreeSet<(i64, i64)> = q.cells.iter().copied().collect();
    assert!(!all.is_empty(), "route 0's path to its zone has cells");
    assert_eq!(
        q.trusts_from(),
        u64::MAX,
        "trusts no binding before it hears"
    );
    // heard from tick 10 on, every cell of the other road watched
    for k in 10..=110 {
        q.observe(k, false, &all);
        assert_eq!(q.trusts_from(), 10 + FORGET_TICKS);
        assert_eq!(
            q.released(k, &[], &p),
            k >= 10 + FORGET_TICKS,
            "tick {k}: quiet for {} ticks",
            k - 10
        );
    }
    // a vehicle of the other road before the zone holds it; one out
    // of the zone, or of its own road, does not
    let id = |r: usize| {
        m.demand
            .iter()
            .find(|a| a.route_index == r)
            .expect("a vehicle on the route")
            .id
            .clone()
    };
    let exit = road.zones_on(0)[0].member.exit;
    let before = at(&m, &id(0), exit + p.length_m - 0.01);
    let out = at(&m, &id(0), exit + p.length_m);
    let own = at(&m, &id(1), 0.0);
    assert!(!q.released(110, &[before], &p));
    assert!(q.released(110, &[out, own], &p));
    // blind for a tick: it has to hear for as long again
    q.observe(111, true, &all);
    assert_eq!(q.trusts_from(), u64::MAX);
    assert!(!q.released(111, &[], &p));
    for k in 112..212 {
        q.observe(k, false, &all);
        assert!(!q.released(k, &[], &p), "tick {k}");
    }
    q.observe(212, false, &all);
    assert!(q.released(212, &[], &p));
    // a cell of the scope not watched: it might not have heard
    // somebody there
    let mut short = all.clone();
    let first = *short.iter().next().expect("a cell");
    short.remove(&first);
    q.observe(213, false, &short);
    assert!(!q.released(213, &[], &p));
    assert_eq!(q.trusts_from(), 112 + FORGET_TICKS, "still hearing");
}

#[test]
fn a_quiet_release_covers_the_lanes_other_routes_on_jnc02() {
    // the same scope as the drain's: on jnc02 a head's lane-mates turn
    // across every other arm, so a vehicle anywhere on another arm
    // before its zones holds it
    let (m, road) = run(include_str!("../../../scenarios/b3d/jnc02.toml"), "jnc02");
    let p = m.scenario.params;
    let mut q = Quiet::new(0, &road, m.scenario.sensing.cell_m);
    let cells = q.cells.clone();
    for k in 0..=FORGET_TICKS {
        q.observe(k, false, &cells);
    }
    assert!(q.released(FORGET_TICKS, &everyone_out(&m), &p));
    let lane = road.entry_lane(0);
    for a in &m.demand {
        let just_in = at(&m, &a.id, 0.5);
        let mine = road.entry_lane(a.route_index) == lane;
        assert_eq!(
            q.released(FORGET_TICKS, &[just_in], &p),
            mine,
            "a vehicle entering route {} (own lane: {mine})",
            a.route_index
        );
    }
}

#[test]
fn a_binding_counts_only_from_a_beacon_the_agent_has_settled_long_enough_for() {
    // cross-paper: this vehicle on route 0 drives at its line; the
    // other road's head is bound at its own, heard 20 ticks late, out
    // of its turn. Its binding proves it stoppable, so the shield lets
    // this one go — unless the beacon is older than this agent's
    // settling allows.
    let (m, road) = run(
        include_str!("../../../scenarios/cross-paper.toml"),
        "cross-paper",
    );
    let p = m.scenario.params;
    let turns = Turns::new(&road);
    let zone = road.zones_on(1)[0];
    let colour = turns.colour(zone.zone, zone.member.class);
    // a tick just before the other head's turn begins
    let k = turns.next_start(2 * TURN_CYCLE_TICKS, colour) - 5;
    let me = m
        .demand
        .iter()
        .find(|a| a.route_index == 0)
        .expect("route 0");
    let other = m
        .demand
        .iter()
        .find(|a| a.route_index == 1)
        .expect("route 1");
    let mut head = at(&m, &other.id, zone.member.line - BIND_MARK_M);
    head.beacon.k = k - 20;
    head.beacon.v = 0.0;
    head.still_since = k - 20 - 2 * BIND_TICKS;
    head.age = 19;
    let line = road.zones_on(0)[0].member.line;
    let odom = Odometry {
        k,
        s: line - 2.5,
        v: 2.0,
        a: 0.0,
        done: false,
        lead: None,
    };
    let shield = Shield {
        me: &me.id,
        road: &road,
        turns: &turns,
        lag: 1,
        p: &p,
    };
    let go = |trusts_from: u64| {
        shield.apply(
            k,
            &odom,
            p.a_max_mps2,
            road.zones_on(0),
            std::slice::from_ref(&head),
            false,
            &Binding::default(),
            false,
            trusts_from,
            false,
            &BTreeMap::new(),
        )
    };
    let trusted = go(head.beacon.k);
    assert!(trusted.holds.is_empty(), "proven by its turn: {trusted:?}");
    let untrusted = go(head.beacon.k + 1);
    assert_eq!(
        untrusted.holds.first().map(|h| h.unproven.clone()),
        Some(vec![other.id.clone()]),
        "{untrusted:?}"
    );
}
