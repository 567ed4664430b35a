use super::*;
use proptest::prelude::*;

fn cand(id: &str, lane: usize, distance_m: f64, speed_mps: f64) -> Candidate {
    Candidate {
        id: id.into(),
        lane,
        distance_m,
        speed_mps,
        xi: 0.0,
    }
}

fn ids(pb: &Problem, s: &Solution) -> Vec<String> {
    s.order
        .iter()
        .map(|&i| pb.candidates()[i].id.to_string())
        .collect()
}

#[test]
fn slow_vehicle_near_the_point_yields_to_fast_one_far_away() {
    let pb = Problem::new(
        vec![cand("slow", 0, 8.0, 0.3), cand("fast", 1, 30.0, 8.0)],
        Params::default(),
    )
    .unwrap();
    let best = pb.solve(Method::Dp).unwrap();
    assert_eq!(ids(&pb, &best), ["fast", "slow"]);
    // and it is the expensive alternative that is avoided, not a tie
    let other = pb.evaluate(&[0, 1]).unwrap();
    assert!(other.cost_q > best.cost_q + (1.0 / pb.params().cost_quantum) as i64);
}

#[test]
fn vehicle_inside_the_zone_goes_first() {
    let pb = Problem::new(
        vec![cand("fast", 1, 30.0, 6.0), cand("inside", 0, 3.0, 1.0)],
        Params::default(),
    )
    .unwrap();
    assert_eq!(ids(&pb, &pb.solve(Method::Dp).unwrap()), ["inside", "fast"]);
    // the other order is infeasible: an occupant cannot be made to wait
    assert!(pb.evaluate(&[0, 1]).is_none());
}

#[test]
fn symmetric_tie_breaks_on_id() {
    let pb = Problem::new(
        vec![cand("b", 0, 20.0, 3.0), cand("a", 1, 20.0, 3.0)],
        Params::default(),
    )
    .unwrap();
    let (best, second) = pb.solve_with_runner_up(Method::Dp);
    let (best, second) = (best.unwrap(), second.unwrap());
    assert_eq!(best.cost_q, second.cost_q, "a real tie");
    assert_eq!(ids(&pb, &best), ["a", "b"]);
}

#[test]
fn bad_candidates_are_rejected_with_names() {
    let e = Problem::new(
        vec![cand("a", 0, 10.0, 3.0), cand("a", 1, 10.0, 3.0)],
        Params::default(),
    )
    .unwrap_err();
    assert_eq!(e, SolveError::DuplicateId("a".into()));
    let e = Problem::new(vec![cand("a", 0, -10.0, 3.0)], Params::default()).unwrap_err();
    assert!(e.to_string().contains("distance_m = -10"), "{e}");
    let e = Problem::new(vec![cand("a", 0, 1.0, f64::NAN)], Params::default()).unwrap_err();
    assert!(e.to_string().contains("speed_mps = NaN"), "{e}");
    let e = Problem::new(
        vec![cand("a", 0, 10.0, 3.0), cand("b", 0, 12.0, 3.0)],
        Params::default(),
    )
    .unwrap_err();
    assert!(matches!(e, SolveError::Overlap { .. }), "{e}");
}

/// Random snapshots: up to `max_n` vehicles on up to 4 lanes, values on
/// a coarse grid so that exact ties (equal vehicles on different lanes)
/// are frequent.
fn problem(max_n: usize) -> impl Strategy<Value = Problem> {
    let vehicle = (0usize..4, 0u32..8, 0u32..9, prop::bool::weighted(0.3));
    prop::collection::vec(vehicle, 1..=max_n).prop_map(|vs| {
        let mut per_lane = [0.0f64; 4];
        let cands = vs
            .into_iter()
            .enumerate()
            .map(|(k, (lane, gap, speed, coarse))| {
                // Same-lane vehicles queue 6..20 m apart; the first of a
                // lane is 2..30 m from the point.
                let step = if coarse {
                    2.0 * (gap / 2) as f64
                } else {
                    gap as f64 * 1.7
                };
                let d = if per_lane[lane] == 0.0 {
                    2.0 + step * 4.0
                } else {
                    per_lane[lane] + 6.0 + step * 2.0
                };
                per_lane[lane] = d;
                let v = if coarse {
                    (speed / 3 * 3) as f64
                } else {
                    speed as f64 * 0.9
                };
                cand(&format!("v{k}"), lane, d, v)
            })
            .collect();
        Problem::new(cands, Params::default()).expect("generated problems are valid")
    })
}

/// `problem`, with every vehicle's ξ drawn from a few values of either
/// sign, so that the DP's slack bound is exercised.
fn problem_with_slack(max_n: usize) -> impl Strategy<Value = Problem> {
    (problem(max_n), prop::collection::vec(-2i32..=3, max_n)).prop_map(|(pb, xs)| {
        let mut cands = pb.candidates().to_vec();
        for (c, x) in cands.iter_mut().zip(xs) {
            c.xi = f64::from(x) * 0.5;
        }
        Problem::new(cands, *pb.params()).expect("still valid")
    })
}

/// The DP's order and cost equal brute force's, including the
/// tie-break, and so does the runner-up against the full enumeration.
fn dp_matches_enumeration(pb: &Problem) -> Result<(), TestCaseError> {
    let (dp, dp2) = pb.solve_with_runner_up(Method::Dp);
    let bf = pb.solve(Method::Brute);
    prop_assert_eq!(
        dp.as_ref().map(|s| (&s.order, s.cost_q)),
        bf.as_ref().map(|s| (&s.order, s.cost_q))
    );
    // The full enumeration, sorted, is the reference for both places.
    let all = pb.all_orders();
    let feasible: Vec<(Vec<usize>, i64)> = all
        .into_iter()
        .filter_map(|(o, s)| s.map(|s| (o, s.cost_q)))
        .take(2)
        .collect();
    prop_assert_eq!(dp.map(|s| (s.order, s.cost_q)), feasible.first().cloned());
    prop_assert_eq!(dp2.map(|s| (s.order, s.cost_q)), feasible.get(1).cloned());
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// The DP's order and cost equal brute force's, including the
    /// tie-break, and so does the runner-up.
    #[test]
    fn dp_equals_brute_force(pb in problem(7)) {
        dp_matches_enumeration(&pb)?;
    }
}

/// The two best orders that keep `prefix`, by the full enumeration sorted
/// as brute force ranks them: cost, then the tie-break on (`T_free`, id).
fn two_best_by_enumeration(pb: &Problem, prefix: &[usize]) -> Vec<(Vec<usize>, i64)> {
    pb.all_orders()
        .into_iter()
        .filter(|(o, _)| o.starts_with(prefix))
        .filter_map(|(o, s)| s.map(|s| (o, s.cost_q)))
        .take(2)
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    /// The DP's best and runner-up after a forced prefix (as the consensus
    /// asks for them, behind the committed vehicles) equal the first two
    /// of the enumeration, order and cost: ties, instances with one
    /// feasible order or none, and infeasible prefixes included.
    #[test]
    fn best_two_after_a_prefix_equal_enumeration(
        pb in problem_with_slack(7),
        pick in any::<prop::sample::Index>(),
        cut in 0usize..4,
    ) {
        let orders = pb.lane_consistent_orders();
        let order = pick.get(&orders);
        let prefix = &order[..cut.min(order.len())];
        let (best, second) = pb.solve_best_two(Method::Dp, prefix);
        let want = two_best_by_enumeration(&pb, prefix);
        prop_assert_eq!(best.map(|s| (s.order, s.cost_q)), want.first().cloned());
        prop_assert_eq!(second.map(|s| (s.order, s.cost_q)), want.get(1).cloned());
        let (bb, bs) = pb.solve_best_two(Method::Brute, prefix);
        prop_assert_eq!(bb.map(|s| (s.order, s.cost_q)), want.first().cloned());
        prop_assert_eq!(bs.map(|s| (s.order, s.cost_q)), want.get(1).cloned());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// The same with slack of either sign, which the DP's lower bound
    /// must account for.
    #[test]
    fn dp_equals_brute_force_with_slack(pb in problem_with_slack(7)) {
        dp_matches_enumeration(&pb)?;
    }

    /// What the DP relies on behind a fixed leader: a later required
    /// entry never gives a cheaper plan, an earlier exit, or feasibility
    /// back (its lower bound and its dead-label rule); and a later one
    /// whose grid index is still below the entry found for the earlier
    /// one gives the very same plan (its memo of followers' plans).
    #[test]
    fn follower_plans_are_monotone_and_reusable(
        lead_x in 0.5f64..30.0,
        lead_v in 0.0f64..8.0,
        lead_req in 0.0f64..15.0,
        spacing in 4.5f64..20.0,
        v in 0.0f64..8.0,
        r1 in 0.0f64..30.0,
        dr in prop_oneof![0.0f64..0.3, 0.0f64..10.0],
    ) {
        let p = Params::default();
        let la = Approach { entry_m: lead_x, speed_mps: lead_v };
        let Some(lead) = plan(&la, lead_req, None, &p) else { return Ok(()) };
        let fa = Approach { entry_m: lead_x + spacing, speed_mps: v };
        let leader = Some(Leader { plan: &lead, offset_m: spacing });
        let r2 = r1 + dr;
        match (plan(&fa, r1, leader, &p), plan(&fa, r2, leader, &p)) {
            (None, Some(_)) => prop_assert!(false, "feasible at {} but not at {}", r2, r1),
            (Some(a), Some(b)) => {
                prop_assert!(a.energy <= b.energy, "E({})={} > E({})={}", r1, a.energy, r2, b.energy);
                prop_assert!(a.t_out <= b.t_out);
                let q = p.entry_time_quantum_s;
                if (r2 / q).ceil() < (a.t_in / q).round() {
                    prop_assert_eq!(a, b);
                }
            }
            _ => {}
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Raising one vehicle's ξ can only move it earlier.
    #[test]
    fn more_slack_never_moves_a_vehicle_later(pb in problem(6), pick in 0usize..6, xi in 0.01f64..5.0) {
        let i = pick % pb.candidates().len();
        let Some(base) = pb.solve(Method::Dp) else { return Ok(()) };
        let mut cands = pb.candidates().to_vec();
        cands[i].xi += xi;
        let raised = Problem::new(cands, *pb.params()).unwrap();
        let new = raised.solve(Method::Dp).expect("same feasibility");
        let pos = |s: &Solution| s.order.iter().position(|&k| k == i);
        prop_assert!(pos(&new) <= pos(&base), "{:?} -> {:?}", base.order, new.order);
    }

    /// A follower never overtakes its leader, and keeps the gap at
    /// every instant of its plan.
    #[test]
    fn followers_never_overtake(pb in problem(6)) {
        let Some(best) = pb.solve(Method::Dp) else { return Ok(()) };
        prop_assert!(pb.is_lane_consistent(&best.order));
        let p = pb.params();
        for (k, &f) in best.order.iter().enumerate() {
            let lane = pb.candidates()[f].lane;
            let Some(lk) = best.order[..k].iter().rposition(|&j| pb.candidates()[j].lane == lane) else { continue };
            let l = best.order[lk];
            let offset = pb.candidates()[f].distance_m - pb.candidates()[l].distance_m;
            let (lt, ft) = (best.plans[lk].trajectory(), best.plans[k].trajectory());
            let need = p.gap_min_m.min(offset - p.length_m) - 1e-6;
            let t_end = best.plans[k].t_out + 5.0;
            for s in 0..=2000 {
                let t = t_end * s as f64 / 2000.0;
                let gap = lt.at(t).s + offset - ft.at(t).s - p.length_m;
                prop_assert!(gap >= need, "gap {} < {} at t={}", gap, need, t);
            }
        }
    }
}
