use super::*;

#[test]
fn shards_take_contiguous_blocks_of_entry_lanes_and_share_none() {
    let text = include_str!("../../../scenarios/grid-small.toml");
    let scenario = Scenario::parse_toml(text, "grid-small").expect("scenario");
    let road = RunRoad::new(&scenario).expect("road");
    let lanes: std::collections::BTreeSet<usize> =
        (0..road.routes.len()).map(|r| road.entry_lane(r)).collect();
    for count in 1..=lanes.len().min(5) {
        let of = road.shards_of_routes(count).expect("shards");
        assert_eq!(of.len(), road.routes.len());
        // the routes of one entry lane are on one shard, every shard has
        // a lane, and the blocks differ in size by one at most
        let mut per_shard = vec![std::collections::BTreeSet::new(); count];
        for (r, &sh) in of.iter().enumerate() {
            assert!(sh < count);
            per_shard[sh].insert(road.entry_lane(r));
        }
        for (r, &sh) in of.iter().enumerate() {
            for (q, &sq) in of.iter().enumerate() {
                if road.entry_lane(r) == road.entry_lane(q) {
                    assert_eq!(sh, sq, "routes {r} and {q} share a lane");
                }
            }
        }
        let sizes: Vec<usize> = per_shard.iter().map(|s| s.len()).collect();
        let (lo, hi) = (sizes.iter().min(), sizes.iter().max());
        assert!(
            lo >= Some(&1) && hi.zip(lo).is_some_and(|(h, l)| h - l <= 1),
            "{sizes:?}"
        );
        // and it is a function of the scenario alone
        assert_eq!(road.shards_of_routes(count).expect("again"), of);
    }
    assert!(road.shards_of_routes(lanes.len() + 1).is_err());
    assert!(road.shards_of_routes(0).is_err());
}

#[test]
fn the_routes_of_one_entry_lane_keep_one_file_past_their_lines() {
    let text = include_str!("../../../scenarios/b3d/jnc02.toml");
    let scenario = Scenario::parse_toml(text, "jnc02").expect("scenario");
    let road = RunRoad::new(&scenario).expect("road");
    let lane = |r: usize| road.entry_lane(r);
    for a in 0..road.layout.routes.len() {
        assert_eq!(road.one_file_until(a, a), Some(f64::INFINITY));
        for b in 0..road.layout.routes.len() {
            let until = road.one_file_until(a, b);
            if lane(a) != lane(b) {
                assert_eq!(until, None, "{a} {b}");
                continue;
            }
            let until = until.expect("one lane, one file");
            // the split (at the mouth), then the tail where the two
            // are still too close to be side by side, which reaches
            // past the first stop line of each: a vehicle waiting
            // there is still ahead on the other's range sensor
            let split = road
                .layout
                .split(a, b)
                .map_or(f64::INFINITY, |s| s.shared_m);
            assert!(until >= split - 1e-9, "{a} {b}: {until} < {split}");
            let first_line = |r: usize| {
                road.zones_on(r)
                    .iter()
                    .map(|z| z.member.line)
                    .fold(f64::INFINITY, f64::min)
            };
            assert!(
                first_line(b) - scenario.params.length_m < until,
                "{a} {b}: {until} vs line {}",
                first_line(b)
            );
        }
    }
}

#[test]
fn every_zone_of_a_chain_is_cleared_at_the_chains_last_exit() {
    let mut chains_seen = 0;
    for (text, name) in [
        (
            include_str!("../../../scenarios/grid-small.toml"),
            "grid-small",
        ),
        (include_str!("../../../scenarios/b3d/jnc02.toml"), "jnc02"),
    ] {
        let scenario = Scenario::parse_toml(text, name).expect("scenario");
        let road = RunRoad::new(&scenario).expect("road");
        for r in 0..road.routes.len() {
            let zones = road.zones_on(r);
            // split the route's zones into chains: each starts at an
            // unchained zone
            let mut start = 0;
            for end in 1..=zones.len() {
                if end < zones.len() && zones[end].chained {
                    continue;
                }
                let chain = &zones[start..end];
                chains_seen += usize::from(chain.len() > 1);
                let last = chain
                    .iter()
                    .map(|z| z.member.exit)
                    .fold(f64::NEG_INFINITY, f64::max);
                for z in chain {
                    assert_eq!(z.member.clear, last, "{name} route {r} zone {}", z.zone);
                    // and the conflict point the consensus reads agrees
                    let at_point = road.points[z.zone].member(r).expect("a member");
                    assert_eq!(at_point.clear, last, "{name} route {r} zone {}", z.zone);
                }
                start = end;
            }
        }
    }
    assert!(chains_seen > 0, "no chain of two or more zones was checked");
}
