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
    all.observe(&everyone_out(&m), &road, &p);
    assert!(all.released());
}

/// Every vehicle of the demand of `m` past the end of its route.
fn everyone_out(m: &Manifest) -> Vec<Known> {
    m.demand.iter().map(|a| at(m, &a.id, 1e4)).collect()
}

#[test]
fn a_junction_is_quiet_only_after_hearing_it_long_enough() {
    let (m, road) = run(
        include_str!("../../../scenarios/cross-paper.toml"),
        "cross-paper",
    );
    let p = m.scenario.params;
    let cell_m = m.scenario.sensing.cell_m;
    let mut q = Quiet::new(1, &road, cell_m);
    let all = q.cells.clone();
    assert!(!all.is_empty(), "route 0's path to its zone has cells");
    // heard from tick 10 on, every cell of the other road watched
    for k in 10..=110 {
        q.observe(k, false, &all);
        assert_eq!(
            q.quiet(k, &[], &p, |_| false),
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
    assert!(!q.quiet(110, &[before], &p, |_| false));
    assert!(q.quiet(110, &[out, own], &p, |_| false));
    // blind for a tick: it has to hear for as long again
    q.observe(111, true, &all);
    assert!(!q.quiet(111, &[], &p, |_| false));
    for k in 112..212 {
        q.observe(k, false, &all);
        assert!(!q.quiet(k, &[], &p, |_| false), "tick {k}");
    }
    q.observe(212, false, &all);
    assert!(q.quiet(212, &[], &p, |_| false));
    // a cell of the scope not watched: it might not have heard
    // somebody there
    let mut short = all.clone();
    let first = *short.iter().next().expect("a cell");
    short.remove(&first);
    q.observe(213, false, &short);
    assert!(!q.quiet(213, &[], &p, |_| false));
}

#[test]
fn a_quiet_junction_covers_the_lanes_other_routes_on_jnc02() {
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
    assert!(q.quiet(FORGET_TICKS, &everyone_out(&m), &p, |_| false));
    let lane = road.entry_lane(0);
    for a in &m.demand {
        let just_in = at(&m, &a.id, 0.5);
        let mine = road.entry_lane(a.route_index) == lane;
        assert_eq!(
            q.quiet(FORGET_TICKS, &[just_in], &p, |_| false),
            mine,
            "a vehicle entering route {} (own lane: {mine})",
            a.route_index
        );
    }
}

#[test]
fn a_withdrawal_releases_only_once_no_beacon_for_the_forgetting_span_shows_it_bound() {
    let lag = 1;
    let mut w = Withdrawal::default();
    assert!(!w.released(1000, lag), "never unbound");
    for k in 0..50 {
        w.publish(k, true);
    }
    // unbound from tick 50 on: released once every beacon a vehicle could
    // still know it by, with the command's lag, is one of those
    for k in 50..400 {
        w.publish(k, false);
        assert_eq!(
            w.released(k, lag),
            k >= 50 + FORGET_TICKS + 1 + lag,
            "tick {k}"
        );
    }
    // standing still again, bound again: the release ends at once
    w.publish(400, true);
    assert!(!w.released(400, lag));
    w.publish(401, false);
    assert!(!w.released(401 + FORGET_TICKS, lag));
    assert!(w.released(401 + FORGET_TICKS + 1 + lag, lag));
}

#[test]
fn a_withdrawing_vehicle_shows_itself_unbound_within_the_room_it_has() {
    // the creep moves it more than STILL_M over every binding's span, and
    // the whole withdrawal fits between its mark and its line
    let (m, road) = run(include_str!("../../../scenarios/b3d/jnc02.toml"), "jnc02");
    let p = m.scenario.params;
    let v = Withdrawal::speed(&p).expect("ticks of 0.1 s let it withdraw");
    assert!(v * BIND_TICKS as f64 * p.tick_s > STILL_M);
    // creeping, it counts as at rest: stoppable wherever it is before its
    // line, so it never gives up its chance to stop before it is released
    assert!(v < shield::REST_MPS);
    assert!(shield::stoppable(WITHDRAW_STOP_M, v, &p));
    for lag in [1, 3] {
        let room = Withdrawal::room(lag, &p).expect("room");
        // applied for up to `lag` ticks, a creep command never passes
        // REST_MPS
        let mut speed = 0.0_f64;
        for _ in 0..200 {
            let u = Withdrawal::command(speed, lag, &p).expect("a command");
            for _ in 0..lag {
                speed = (speed + u * p.tick_s).max(0.0);
                assert!(speed < shield::REST_MPS, "lag {lag}: {speed} m/s");
            }
        }
        assert!(
            room < 0.1 * BIND_MARK_M,
            "lag {lag}: {room} m from the line"
        );
    }
    // a vehicle creeping at that speed before its line is shown unbound
    // from a binding's span on; standing, it is bound again
    let zones = road.zones_on(0);
    let line = zones[0].member.line;
    let mut b = Binding::default();
    let mut s = line - BIND_MARK_M;
    for k in 0..20 {
        b.publish(k, s, zones);
    }
    assert!(b.shows_bound(zones) && b.bound_at(line));
    for k in 20..150 {
        s += v * p.tick_s;
        b.publish(k, s, zones);
        if k >= 20 + BIND_TICKS {
            assert!(!b.shows_bound(zones), "tick {k}: a binding's span of creep");
        }
        assert!(b.bound_at(line), "its own latch holds until it passes");
    }
    assert!(line - s > WITHDRAW_STOP_M);
    for k in 150..150 + BIND_TICKS {
        b.publish(k, s, zones);
    }
    assert!(b.shows_bound(zones));
}

#[test]
fn ticks_too_short_for_a_creep_below_rest_allow_no_withdrawal() {
    let (m, _) = run(include_str!("../../../scenarios/b3d/jnc02.toml"), "jnc02");
    let mut p = m.scenario.params;
    p.tick_s = 0.05;
    assert_eq!(Withdrawal::speed(&p), None);
    assert_eq!(Withdrawal::room(1, &p), None);
    p.tick_s = 0.08;
    assert!(Withdrawal::speed(&p).is_some_and(|v| v < shield::REST_MPS));
}
