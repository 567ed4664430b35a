//! The shield's unit and property tests.

use super::*;
use proptest::prelude::*;

/// Where a vehicle `x` m before its line at `v` m/s, held back every
/// tick while it would rather accelerate, ends up: `(x, v)` after `ticks`.
fn held(mut x: f64, mut v: f64, ticks: usize, p: &Params) -> (f64, f64) {
    for _ in 0..ticks {
        let a = hold_back(x, v, p.a_max_mps2, p).unwrap();
        let st = step(VehicleState { s: 0.0, v, a: 0.0 }, a, p.tick_s, p);
        x -= st.s;
        v = st.v;
    }
    (x, v)
}

#[test]
fn a_held_vehicle_waits_at_the_standoff() {
    let p = Params::default();
    let (x, v) = held(30.0, 5.0, 200, &p);
    assert!(v < 1e-6, "{v}");
    assert!(x > STANDOFF_M - 0.01 && x < STANDOFF_M + 0.05, "{x}");
    // and there, fresh beacons prove it stoppable
    let seen = Seen {
        line_m: x,
        exit_m: x + 2.0 * p.zone_half_m,
        s: 0.0,
        v,
        ticks: 2,
        bound: None,
        queue: None,
    };
    assert!(seen.proven_stoppable(&p));
}

#[test]
fn a_stopped_car_at_the_line_does_not_block_the_other_road() {
    let p = Params::default();
    let none = Turns::with_colours(2);
    // 1 m before the entry, at rest, beacon two ticks old
    let j = Seen {
        line_m: 20.0 - p.zone_half_m,
        exit_m: 20.0 + p.zone_half_m,
        s: 20.0 - p.zone_half_m - 1.0,
        v: 0.0,
        ticks: 2,
        bound: None,
        queue: None,
    };
    assert!(j.proven_stoppable(&p));
    assert!(may_commit(&[j], false, &none, &p));
    assert!(
        !may_commit(&[j], true, &none, &p),
        "a blind vehicle never commits"
    );
    // the same car, heard long ago, could be anywhere by now
    let stale = Seen { ticks: 40, ..j };
    assert!(!may_commit(&[stale], false, &none, &p));
    // one that has left the zone never blocks again
    let gone = Seen {
        s: 20.0 + p.zone_half_m + p.length_m,
        ticks: 1000,
        ..j
    };
    assert!(may_commit(&[gone], false, &none, &p));
}

#[test]
fn a_vehicle_held_late_still_rests_where_it_can_be_proven_stoppable() {
    let p = Params::default();
    // too fast to make the standoff, not too fast to stop 0.5 m back
    assert!(!stoppable(2.4 - (STANDOFF_M - STOP_MARGIN_M), 3.0, &p));
    let (x, v) = held(2.4, 3.0, 100, &p);
    assert!(v < 1e-6, "{v}");
    assert!(
        (PROVABLE_REST_M - 0.01..PROVABLE_REST_M + 0.05).contains(&x),
        "{x}"
    );
    let seen = Seen {
        line_m: x,
        exit_m: x + 10.0,
        s: 0.0,
        v,
        ticks: 2,
        bound: None,
        queue: None,
    };
    assert!(seen.proven_stoppable(&p));
    // at the line itself it could not be
    let at_line = Seen {
        line_m: 0.25,
        ..seen
    };
    assert!(!at_line.proven_stoppable(&p));
}

#[test]
fn a_waiting_vehicle_heard_late_is_proven_by_its_turn() {
    let p = Params::default();
    let turns = Turns::with_colours(2);
    // at rest 2 m before its line, bound since the stamp, colour 1,
    // heard 3 s late: no flat-out proof, but no turn of colour 1 from
    // the stamp to the judged moment (its turns are the second block
    // of every cycle)
    let j = Seen {
        line_m: 20.0,
        exit_m: 30.0,
        s: 18.0,
        v: 0.0,
        ticks: turns.block() - 3,
        bound: Some(Bound {
            colour: 1,
            stamp: 2,
        }),
        queue: Some((0, 3.0)),
    };
    assert!(!j.proven_stoppable(&p));
    assert!(j.proven_by_turn(&turns, &p));
    assert!(may_commit(&[j], false, &turns, &p));
    // its turn came in between: it may have gone
    let later = Seen {
        ticks: turns.block() - 2,
        ..j
    };
    assert!(!later.proven_by_turn(&turns, &p));
    // not bound: nothing to conclude
    let free = Seen { bound: None, ..j };
    assert!(!free.proven_by_turn(&turns, &p));
    // past its line it was not stoppable at the stamp
    let past = Seen { s: 20.5, ..j };
    assert!(!past.proven_by_turn(&turns, &p));
    // its follower at rest 5 m back, as stale: proven behind it, and
    // only behind a leader of its own route that is proven
    let follower = Seen {
        s: 13.0,
        bound: None,
        queue: Some((0, 5.0)),
        ..j
    };
    assert!(!follower.proven(&turns, &p));
    assert_eq!(
        proofs(&[j, follower], &[], &[], |_, _| None, &turns, &p),
        vec![true, true]
    );
    let elsewhere = Seen {
        queue: Some((1, 5.0)),
        ..follower
    };
    assert_eq!(
        proofs(&[j, elsewhere], &[], &[], |_, _| None, &turns, &p),
        vec![true, false]
    );
    let ahead = Seen {
        queue: Some((0, 1.0)),
        ..follower
    };
    assert_eq!(
        proofs(&[j, ahead], &[], &[], |_, _| None, &turns, &p),
        vec![true, false]
    );
    assert_eq!(
        proofs(&[later, follower], &[], &[], |_, _| None, &turns, &p),
        vec![false, false]
    );
}

#[test]
fn a_vehicle_stopped_within_the_margin_of_its_line_is_at_rest() {
    let p = Params::default();
    let turns = Turns::with_colours(4);
    // as `v0453` stood in `scenarios/grid.toml` (seed 1, from 326 s):
    // bound 0.15 m before its line, its speed left at 3·10⁻⁹ m/s by
    // the hold that stopped it; beacon two ticks old, outside its turn
    // (stamped in the turn of colour 2)
    let stamp = turns.next_start(0, 2) + 99;
    let bound = Seen {
        line_m: 153.45,
        exit_m: 163.05,
        s: 153.300_016_540_321_42,
        v: 2.887_619_585_950_635_4e-9,
        ticks: 2,
        bound: Some(Bound { colour: 1, stamp }),
        queue: Some((67, 233.45)),
    };
    assert!(!turns.any_turn(stamp, stamp + 2, 1));
    assert!(bound.proven_by_turn(&turns, &p));
    assert!(may_commit(&[bound], false, &turns, &p));
    // not from the beacon alone: flat out it could reach its line
    assert!(!bound.proven_stoppable(&p));
    // and it can hold itself there
    let x = bound.line_m - bound.s;
    let a = hold(x, bound.v, p.a_max_mps2, &p).expect("stoppable");
    let st = step(
        VehicleState {
            s: 0.0,
            v: bound.v,
            a: 0.0,
        },
        a,
        p.tick_s,
        &p,
    );
    assert!(stoppable(x - st.s, st.v, &p));
    // a crawl is not rest: at 1 cm/s it needs the margin
    assert!(!stoppable(x, 0.01, &p));
    assert!(stoppable(x, REST_MPS, &p));
    assert!(!stoppable(0.0, 0.0, &p));
}

/// A bound vehicle `x` m before its line at `v` m/s, that obeys its
/// turns (gives up stoppability only in them, otherwise holds) while
/// it would rather do `wants`: whenever the turn proof from its beacon
/// at `stamp` names a moment, it is stoppable then.
fn turn_proof_holds(
    (mut x, mut v): (f64, f64),
    stamp: u64,
    colour: usize,
    wants: &[f64],
    turns: &Turns,
    p: &Params,
) -> Result<(), TestCaseError> {
    for (i, &u) in wants.iter().enumerate() {
        let k = stamp + i as u64;
        // the vehicle's own rule at decision tick k
        let u = if turns.in_turn(k, colour) {
            u
        } else {
            hold(x, v, u, p).unwrap_or(u)
        };
        let st = step(VehicleState { s: 0.0, v, a: 0.0 }, u, p.tick_s, p);
        x -= st.s;
        v = st.v;
        // judged at the moment k + 1 from the beacon at `stamp`, which
        // showed it at rest before its line
        let proof = Seen {
            line_m: 0.0,
            exit_m: 1.0,
            s: -1.0,
            v: 0.0,
            ticks: i as u64 + 1,
            bound: Some(Bound { colour, stamp }),
            queue: None,
        };
        if proof.proven_by_turn(turns, p) {
            prop_assert!(stoppable(x, v, p), "k={k} x={x} v={v}");
        }
    }
    Ok(())
}

#[test]
fn a_queue_behind_a_leader_bound_for_elsewhere_is_proven_behind_it() {
    let p = Params::default();
    let turns = Turns::with_colours(2);
    // at rest 7 m before its line on route 1, heard 3 s late: nobody
    // can prove it flat out
    let follower = Seen {
        line_m: 33.0,
        exit_m: 40.0,
        s: 26.0,
        v: 0.0,
        ticks: 30,
        bound: None,
        queue: Some((1, 5.0)),
    };
    assert!(!follower.proven(&turns, &p));
    // ahead of it in its entry lane, a vehicle on route 0 (which does
    // not pass this zone) proven stoppable before its own line, 0.7 m
    // further on than the follower's; the lane is one file to 34 m
    let leader = Leader {
        route: 0,
        entered: 3.0,
        line_m: 33.7,
    };
    let lane = |a: usize, b: usize| (a != b && a < 2 && b < 2).then_some(34.0);
    assert_eq!(
        proofs(&[follower], &[leader], &[], lane, &turns, &p),
        vec![true]
    );
    // not if it entered after the follower: it is behind, not ahead
    let behind = Leader {
        entered: 6.0,
        ..leader
    };
    assert_eq!(
        proofs(&[follower], &[behind], &[], lane, &turns, &p),
        vec![false]
    );
    // not from another lane
    assert_eq!(
        proofs(&[follower], &[leader], &[], |_, _| None, &turns, &p),
        vec![false]
    );
    // not where the leader's rear, stopped at its line, may be past
    // where the two are one file (the follower no longer follows it)
    let parted = |a: usize, b: usize| lane(a, b).map(|_| 28.0);
    assert_eq!(
        proofs(&[follower], &[leader], &[], parted, &turns, &p),
        vec![false]
    );
    // not when the leader may stop so far on that the follower behind
    // it could still pass its own line: it stops `gap_min` behind the
    // leader's rear, less the margin it may creep into at rest
    let link = p.gap_min_m - STOP_MARGIN_M;
    let at_rear = |rear: f64| Leader {
        line_m: rear + p.length_m,
        ..leader
    };
    let long = |a: usize, b: usize| (a < 2 && b < 2).then_some(60.0);
    assert_eq!(
        proofs(
            &[follower],
            &[at_rear(33.0 + link - 0.1)],
            &[],
            long,
            &turns,
            &p
        ),
        vec![true]
    );
    let far = at_rear(33.0 + link + 0.1);
    assert_eq!(
        proofs(&[follower], &[far], &[], long, &turns, &p),
        vec![false]
    );
    // unless vehicles queue between them: each stops a length and
    // gap_min further back; only those of the file count, and only
    // those that entered between the two
    let further = at_rear(33.0 + p.length_m + 2.0 * link - 0.1);
    assert_eq!(
        proofs(&[follower], &[further], &[], long, &turns, &p),
        vec![false]
    );
    assert_eq!(
        proofs(&[follower], &[further], &[(0, 4.0)], long, &turns, &p),
        vec![true]
    );
    let other_lane = |a: usize, b: usize| (a < 2 && b < 2).then_some(60.0);
    assert_eq!(
        proofs(&[follower], &[further], &[(2, 4.0)], other_lane, &turns, &p),
        vec![false]
    );
    assert_eq!(
        proofs(
            &[follower],
            &[further],
            &[(0, 6.0), (0, 2.0)],
            long,
            &turns,
            &p
        ),
        vec![false]
    );
    let two = at_rear(33.0 + 2.0 * p.length_m + 3.0 * link - 0.1);
    assert_eq!(
        proofs(&[follower], &[two], &[(0, 4.0)], long, &turns, &p),
        vec![false]
    );
    assert_eq!(
        proofs(&[follower], &[two], &[(0, 4.0), (1, 4.5)], long, &turns, &p),
        vec![true]
    );
}

proptest! {
    /// What the proof behind a leader counts on ([`proofs`]): a
    /// follower that keeps to its car-following ([`follow`]) behind a
    /// leader that brakes to rest, however it would rather drive, never
    /// comes nearer the leader's rear than `gap_min` less
    /// [`STOP_MARGIN_M`] once the leader is at rest. (While the leader
    /// still moves, the follower keeps its distance to where the leader
    /// will stop, and may be nearer its rear: 1.4 m behind a leader at
    /// 3.8 m/s, a case proptest found.)
    #[test]
    fn a_follower_stops_a_gap_less_the_margin_behind_its_leader(
        slack in 0.001f64..40.0,
        v in 0.0f64..5.0,
        lead_v in 0.0f64..4.0,
        lead_brake in 0.5f64..1.0,
        wants in prop::collection::vec(-6.0f64..3.5, 1..400),
    ) {
        let p = Params::default();
        let link = p.gap_min_m - STOP_MARGIN_M;
        // a follower that can still keep its gap to where the leader
        // would stop at b_max: `slack` beyond that
        let stop = |v: f64| v * v / (2.0 * p.b_max_mps2);
        let gap = (p.gap_min_m + stop(v) - stop(lead_v)).max(0.0) + slack;
        let (mut gap, mut v, mut lead_v) = (gap, v, lead_v);
        // 40 s: the leader stops within 1.4 s, and the follower's wishes
        // go round again after it has
        for &want in wants.iter().cycle().take(400) {
            let u = follow(Some(Lead { gap_m: gap, v: lead_v }), v, want, &p);
            let me = step(VehicleState { s: 0.0, v, a: 0.0 }, u, p.tick_s, &p);
            let lead = step(
                VehicleState { s: 0.0, v: lead_v, a: 0.0 },
                -lead_brake * p.b_max_mps2,
                p.tick_s,
                &p,
            );
            gap += lead.s - me.s;
            v = me.v;
            lead_v = lead.v;
            if lead_v <= 0.0 {
                prop_assert!(gap > link, "gap {gap} v {v} (the leader at rest)");
            }
        }
    }

    /// The soundness of the turn proof: a bound vehicle that obeys its
    /// turns — gives up stoppability only in them, otherwise holds —
    /// is stoppable at every moment the proof names, whatever it
    /// would rather do.
    #[test]
    fn proven_by_turn_is_sound(
        x in 0.3f64..20.0,
        stamp in 0u64..300,
        colour in 0usize..3,
        wants in prop::collection::vec(-6.0f64..3.5, 1..120),
    ) {
        let p = Params::default();
        turn_proof_holds((x, 0.0), stamp, colour, &wants, &Turns::with_colours(3), &p)?;
    }

    /// The same for a vehicle left at rest within the stop margin of
    /// its line, creeping below [`REST_MPS`].
    #[test]
    fn proven_by_turn_is_sound_at_rest_within_the_margin(
        x in 1e-6f64..STOP_MARGIN_M,
        v in 0.0f64..REST_MPS,
        stamp in 0u64..300,
        colour in 0usize..3,
        wants in prop::collection::vec(-6.0f64..3.5, 1..120),
    ) {
        let p = Params::default();
        prop_assume!(stoppable(x, v, &p));
        turn_proof_holds((x, v), stamp, colour, &wants, &Turns::with_colours(3), &p)?;
    }

    /// Stoppability is monotone: further back or slower, still
    /// stoppable.
    #[test]
    fn stoppable_is_monotone(
        x in -1.0f64..3.0,
        v in 0.0f64..2.0,
        tiny in 0.0f64..(2.0 * REST_MPS),
        dx in 0.0f64..1.0,
        slower in 0.0f64..1.0,
    ) {
        let p = Params::default();
        for v in [v, tiny] {
            if stoppable(x, v, &p) {
                prop_assert!(stoppable(x + dx, v, &p));
                prop_assert!(stoppable(x, v * slower, &p));
            }
        }
    }

    /// Holding keeps a stoppable vehicle stoppable, tick after tick.
    #[test]
    fn hold_keeps_the_vehicle_stoppable(x in 0.3f64..60.0, v in 0.0f64..8.0, u in -6.0f64..3.5) {
        let p = Params::default();
        prop_assume!(stoppable(x, v, &p));
        let (mut x, mut v) = (x, v);
        for _ in 0..100 {
            let a = hold(x, v, u, &p).unwrap();
            prop_assert!(a <= u.max(-p.b_max_mps2) + 1e-12);
            let st = step(VehicleState { s: 0.0, v, a: 0.0 }, a, p.tick_s, &p);
            x -= st.s;
            v = st.v;
            prop_assert!(stoppable(x, v, &p), "x={x} v={v}");
        }
    }

    /// Held at rest within the margin, a vehicle stays stoppable and
    /// creeps less than `2·v·dt` in all, whatever it would rather do.
    #[test]
    fn hold_at_rest_within_the_margin_does_not_creep(
        x in 1e-6f64..STOP_MARGIN_M,
        v in 0.0f64..REST_MPS,
        u in -6.0f64..3.5,
    ) {
        let p = Params::default();
        prop_assume!(stoppable(x, v, &p));
        let (x0, mut x, mut v) = (x, x, v);
        let bound = 2.0 * v * p.tick_s;
        for _ in 0..1000 {
            let a = hold(x, v, u, &p).unwrap();
            let st = step(VehicleState { s: 0.0, v, a: 0.0 }, a, p.tick_s, &p);
            x -= st.s;
            v = st.v;
            prop_assert!(stoppable(x, v, &p), "x={x} v={v}");
        }
        prop_assert!(x0 - x <= bound + 1e-12, "crept {} m", x0 - x);
    }

    /// The soundness the rule rests on: a vehicle proven stoppable
    /// `n` ticks ahead is stoppable after any commands in those ticks.
    #[test]
    fn proven_stoppable_is_sound(
        x in 0.0f64..40.0, v in 0.0f64..8.0,
        us in prop::collection::vec(-6.0f64..3.5, 1..30),
    ) {
        let p = Params::default();
        let seen = Seen { line_m: x, exit_m: x + 2.0 * p.zone_half_m, s: 0.0, v, ticks: us.len() as u64, bound: None, queue: None };
        if seen.proven_stoppable(&p) {
            let mut st = VehicleState { s: 0.0, v, a: 0.0 };
            for &u in &us {
                st = step(st, u, p.tick_s, &p);
            }
            prop_assert!(stoppable(x - st.s, st.v, &p));
        }
    }
}
