//! The sensor's unit tests: forgetting, the cells' windows and the entry
//! floor.

use etiquette_common::run::RunRoad;

use super::*;

// small cells, so that two places of the short smoke arms fall in different ones
const CELL_M: f64 = 5.0;

/// A sensor for the first vehicle of the smoke scenario, and the road.
fn sensor() -> (Sensor, Manifest, RunRoad) {
    let (m, road) = crate::test_run(
        include_str!("../../../scenarios/cross-smoke.toml"),
        "cross-smoke.toml",
    );
    let me = m.demand[0].id.clone();
    (Sensor::new(me, &m, road.routes.clone()), m, road)
}

/// A sensor whose vehicle entered at tick 0 and that watches every
/// cell of the smoke scenario's roads from then on.
fn entered() -> (Sensor, Manifest, RunRoad) {
    let (mut sensor, m, road) = sensor();
    sensor.enter(0, Instant::now());
    for cell in every_cell(&road) {
        sensor.watch(cell, None);
    }
    (sensor, m, road)
}

/// Every cell the routes of `road` pass through.
fn every_cell(road: &RunRoad) -> BTreeSet<Cell> {
    road.routes
        .iter()
        .flat_map(|r| {
            let n = (r.path.length() / 0.5) as usize;
            (0..=n).map(move |i| {
                let at = r.path.pose_at(i as f64 * 0.5).position;
                cell_of(at.x, at.y, CELL_M)
            })
        })
        .collect()
}

/// Hands `sensor` a beacon of arrival `i` at rest `s` m along its route,
/// stamped `k`, on the key of its cell; returns that cell.
fn hear(sensor: &mut Sensor, m: &Manifest, road: &RunRoad, i: usize, s: f64, k: u64) -> (i64, i64) {
    let a = &m.demand[i];
    let pose = road.routes[a.route_index].path.pose_at(s);
    let b = Beacon {
        id: a.id.clone(),
        k,
        route: a.route_index as u32,
        s,
        v: 0.0,
        a: 0.0,
        x: pose.position.x,
        y: pose.position.y,
        heading: 0.0,
        length: m.scenario.params.length_m,
        entered_at: 0.0,
        hazard: false,
    };
    let cell = cell_of(b.x, b.y, CELL_M);
    let key = Keys::new(&m.prefix).beacon(cell.0, cell.1, &b.id);
    sensor.receive(&key, &wire::encode(&Message::Beacon(b)), Instant::now());
    cell
}

fn known_ids(sensor: &Sensor, k: u64) -> Vec<VehicleId> {
    sensor.known(k).into_iter().map(|kn| kn.beacon.id).collect()
}

#[test]
fn a_vehicle_last_heard_in_a_cell_no_longer_watched_is_forgotten() {
    let (mut sensor, m, road) = entered();
    let (near, far) = (m.demand[1].id.clone(), m.demand[2].id.clone());
    // the near one at its route's start, the far one near its end
    let far_s = road.routes[m.demand[2].route_index].path.length() - 8.0;
    let mut cells = (BTreeSet::new(), BTreeSet::new());
    for k in 1..=3 {
        cells.0.insert(hear(&mut sensor, &m, &road, 1, 1.0, k));
        cells.1.insert(hear(&mut sensor, &m, &road, 2, far_s, k));
        sensor.deliver(k, Instant::now());
    }
    assert!(
        cells.0.is_disjoint(&cells.1),
        "the two rest in different cells: {cells:?}, {far_s}"
    );
    assert_eq!(
        known_ids(&sensor, 4),
        vec![near.clone(), far.clone()],
        "rejected: {:?}",
        sensor.rejected
    );

    // watching every cell either was heard in forgets no one
    let all: BTreeSet<_> = cells.0.union(&cells.1).copied().collect();
    sensor.forget_outside(&all, CELL_M);
    assert_eq!(known_ids(&sensor, 4), vec![near.clone(), far.clone()]);

    // dropping the far one's cell forgets it, and only it
    sensor.forget_outside(&cells.0, CELL_M);
    assert_eq!(known_ids(&sensor, 4), vec![near.clone()]);

    // heard again there, it is known again
    for k in 4..=5 {
        hear(&mut sensor, &m, &road, 2, far_s, k);
        hear(&mut sensor, &m, &road, 1, 1.0, k);
        sensor.deliver(k, Instant::now());
    }
    assert_eq!(known_ids(&sensor, 6), vec![near, far]);
}

/// The stamp of arrival 1's freshest beacon that `sensor` knows for a
/// decision at tick `k`.
fn stamps_known(sensor: &Sensor, m: &Manifest, k: u64) -> Option<u64> {
    sensor
        .known(k)
        .into_iter()
        .find(|kn| kn.beacon.id == m.demand[1].id)
        .map(|kn| kn.beacon.k)
}

#[test]
fn a_cell_watched_at_a_tick_takes_the_stamps_after_it_and_none_before() {
    let (mut sensor, m, road) = sensor();
    sensor.enter(0, Instant::now());
    let cell = hear(&mut sensor, &m, &road, 1, 1.0, 1);
    sensor.deliver(2, Instant::now());
    assert_eq!(stamps_known(&sensor, &m, 3), None, "no cell is watched yet");
    // watched at tick 5 (its subscriber declared before the command of 5)
    sensor.watch(cell, Some(5));
    for k in 4..=7 {
        sensor.deliver(k, Instant::now());
        hear(&mut sensor, &m, &road, 1, 1.0, k);
    }
    sensor.deliver(8, Instant::now());
    // 4 and 5 may or may not have been heard, so neither is taken; the
    // first beacon of a stream waits for the next (6 for 7)
    assert_eq!(
        stamps_known(&sensor, &m, 9),
        Some(7),
        "{:?}",
        sensor.rejected
    );
    assert_eq!(
        stamps_known(&sensor, &m, 7),
        None,
        "6 only anchored the stream"
    );
    assert_eq!(sensor.unwatched, 2, "4 and 5 were outside the window");
    assert_eq!(
        sensor.outside, 1,
        "1 came from a cell not watched (as its block's subscriber brings)"
    );
}

#[test]
fn a_cell_dropped_after_a_tick_takes_its_stamps_up_to_it_in_any_order_of_arrival() {
    // Dropped at tick 3: the beacon stamped 3 may be heard before or
    // after the drop, and the one stamped 4 before or after the
    // subscriber goes at tick 4. The same knowledge every way.
    let outcome = |three_first: bool, four_first: bool| {
        let (mut sensor, m, road) = sensor();
        sensor.enter(0, Instant::now());
        let cell = hear(&mut sensor, &m, &road, 1, 1.0, 0);
        sensor.watch(cell, None);
        for k in 1..=2 {
            sensor.deliver(k, Instant::now());
            hear(&mut sensor, &m, &road, 1, 1.0, k);
        }
        sensor.deliver(3, Instant::now());
        if three_first {
            hear(&mut sensor, &m, &road, 1, 1.0, 3);
        }
        sensor.unwatch_after(cell, 3);
        if !three_first {
            hear(&mut sensor, &m, &road, 1, 1.0, 3);
        }
        if four_first {
            hear(&mut sensor, &m, &road, 1, 1.0, 4);
        }
        sensor.deliver(4, Instant::now());
        sensor.unwatch(cell);
        if !four_first {
            hear(&mut sensor, &m, &road, 1, 1.0, 4);
        }
        hear(&mut sensor, &m, &road, 1, 1.0, 5);
        sensor.deliver(6, Instant::now());
        (
            stamps_known(&sensor, &m, 7),
            sensor.unwatched + sensor.outside,
        )
    };
    // 0 was heard before the cell was watched; 4 and 5 after the drop (in
    // its window's end, or once the cell was let go, from a cell not
    // watched)
    for (three_first, four_first) in [(true, true), (true, false), (false, true), (false, false)] {
        assert_eq!(
            outcome(three_first, four_first),
            (Some(3), 3),
            "{three_first} {four_first}"
        );
    }
}

#[test]
fn before_its_vehicle_enters_an_agent_takes_only_the_stamps_from_its_entry_floor() {
    // The ready lead of the smoke scenario, clean: 2 s, 20 ticks. A
    // vehicle entering at 40 has a floor of 22.
    let (mut sensor, m, road) = sensor();
    assert_eq!(sensor.lead_ticks, 20);
    let cell = hear(&mut sensor, &m, &road, 1, 1.0, 0);
    sensor.watch(cell, None);
    // heard before entry, some perhaps by luck of scheduling: all kept
    // aside, those older than any entry floor dropped as the clock
    // moves on
    for k in 10..=26 {
        sensor.deliver(k, Instant::now());
        hear(&mut sensor, &m, &road, 1, 1.0, k);
    }
    assert_eq!(
        stamps_known(&sensor, &m, 27),
        None,
        "nothing is taken before entry"
    );
    assert_eq!(
        sensor.early.keys().next(),
        Some(&(10, m.demand[1].id.to_string()))
    );
    for k in 27..=38 {
        sensor.deliver(k, Instant::now());
    }
    hear(&mut sensor, &m, &road, 1, 1.0, 38);
    // by the clock at 38 the floor is at least 20
    assert_eq!(sensor.early.keys().next().map(|k| k.0), Some(20));
    sensor.enter(40, Instant::now());
    sensor.deliver(40, Instant::now());
    assert_eq!(sensor.entry_floor, Some(22));
    // stamps from 22 on were taken, 21 and before were not; 22 anchored
    // the stream
    let taken: Vec<u64> = sensor.heard[&m.demand[1].id].keys().copied().collect();
    assert_eq!(taken, vec![23, 24, 25, 26, 38], "{:?}", sensor.rejected);
    assert_eq!(stamps_known(&sensor, &m, 40), Some(38));
    assert!(sensor.early.is_empty());
}
