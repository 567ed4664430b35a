use super::*;
use proptest::prelude::*;

fn p() -> Params {
    Params::default()
}

/// Numerically integrates a plan's acceleration with a fine explicit
/// scheme, independently of the closed forms: returns (s, v, ∫u²) at
/// `t_end` and the extreme speeds and accelerations seen.
fn integrate(plan: &Plan, t_end: f64) -> (f64, f64, f64, f64, f64, f64, f64) {
    let n = 50_000;
    let dt = t_end / n as f64;
    let tr = plan.trajectory();
    let (mut s, mut v, mut e) = (0.0, plan.v0, 0.0);
    let (mut vmin, mut vmax, mut umin, mut umax) = (v, v, f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        let tm = (i as f64 + 0.5) * dt;
        let u = tr.at(tm).a;
        // midpoint rule for u, exact for the quadratic s increment
        s += v * dt + 0.5 * u * dt * dt;
        v += u * dt;
        e += u * u * dt;
        vmin = vmin.min(v);
        vmax = vmax.max(v);
        umin = umin.min(u);
        umax = umax.max(u);
    }
    (s, v, e, vmin, vmax, umin, umax)
}

#[test]
fn cruising_vehicle_is_free() {
    let a = Approach {
        entry_m: 15.0,
        speed_mps: 5.0,
    };
    let pl = plan(&a, f64::NEG_INFINITY, None, &p()).unwrap();
    assert_eq!(pl.kind, PlanKind::Direct);
    assert!(pl.energy.abs() < 1e-12);
    assert!((pl.t_in - 3.0).abs() < 1e-12);
    assert!((pl.t_out - (3.0 + p().occupancy_m() / 5.0)).abs() < 1e-12);
}

#[test]
fn closed_forms_match_design() {
    // Free time from v0 to v1 over x: E* = (4/9)(v1^{3/2} − v0^{3/2})²/x.
    let a = Approach {
        entry_m: 10.0,
        speed_mps: 1.0,
    };
    let pl = plan(&a, f64::NEG_INFINITY, None, &p()).unwrap();
    let want = (4.0 / 9.0) * (3f64.powf(1.5) - 1.0).powi(2) / 10.0;
    assert!((pl.energy - want).abs() < 1e-9, "{} vs {want}", pl.energy);
    // Stop-and-go: E = (4/9)(v0^{3/2} + v1^{3/2})²/x when the split is free.
    let a = Approach {
        entry_m: 20.0,
        speed_mps: 3.0,
    };
    let pl = plan(&a, 60.0, None, &p()).unwrap();
    assert_eq!(pl.kind, PlanKind::StopAndGo);
    let want = (4.0 / 9.0) * (2.0 * 3f64.powf(1.5)).powi(2) / 20.0;
    assert!((pl.energy - want).abs() < 1e-9, "{} vs {want}", pl.energy);
    // Fixed time, both end speeds: E = 4(v0²+v0v1+v1²)/T − 12x(v0+v1)/T² + 12x²/T³.
    let a = Approach {
        entry_m: 20.0,
        speed_mps: 4.0,
    };
    let pl = plan(&a, 6.0, None, &p()).unwrap();
    assert_eq!(pl.kind, PlanKind::Direct);
    let (v0, v1, t, x) = (4.0, pl.v_in, pl.t_in, 20.0);
    let want = 4.0 * (v0 * v0 + v0 * v1 + v1 * v1) / t - 12.0 * x * (v0 + v1) / (t * t)
        + 12.0 * x * x / t.powi(3);
    assert!((pl.energy - want).abs() < 1e-9, "{} vs {want}", pl.energy);
}

#[test]
fn in_zone_vehicle_cannot_wait() {
    let a = Approach {
        entry_m: -1.0,
        speed_mps: 2.0,
    };
    assert!(plan(&a, 0.5, None, &p()).is_none());
    let pl = plan(&a, f64::NEG_INFINITY, None, &p()).unwrap();
    assert_eq!(pl.kind, PlanKind::InZone);
    let tr = pl.trajectory();
    assert!((tr.at(pl.t_out).s - (-1.0 + p().occupancy_m())).abs() < 1e-9);
}

fn approach() -> impl Strategy<Value = Approach> {
    (0.5f64..40.0, 0.0f64..8.0).prop_map(|(x, v)| Approach {
        entry_m: x,
        speed_mps: v,
    })
}

/// A follower's plan by bisection and by checking every candidate,
/// behind a leader that entered with `lead_req` from `(lead_x, lead_v)`.
fn both_searches(
    (lead_x, lead_v, lead_req): (f64, f64, f64),
    (spacing, v, t_req): (f64, f64, f64),
) -> Option<(Option<Plan>, Option<Plan>)> {
    let params = p();
    let la = Approach {
        entry_m: lead_x,
        speed_mps: lead_v,
    };
    let lead = plan(&la, lead_req, None, &params)?;
    let fa = Approach {
        entry_m: lead_x + spacing,
        speed_mps: v,
    };
    let leader = Some(Leader {
        plan: &lead,
        offset_m: spacing,
    });
    let planner = Planner::new(&fa, leader, &params);
    Some((
        planner.search(t_req, Search::Bisect),
        planner.search(t_req, Search::Every),
    ))
}

/// The bisection over stop-and-go candidates answers exactly what
/// checking every one does, on a fixed grid of leaders and followers
/// that has infeasible searches and stop-and-go answers in it (counted,
/// so that the comparison cannot pass by never meeting them).
#[test]
fn bisected_follower_search_equals_checking_every_candidate() {
    let (mut infeasible, mut stop_and_go, mut cases) = (0, 0, 0);
    for lead_x in [1.0, 6.0, 15.0, 30.0] {
        for lead_v in [0.0, 2.0, 6.0] {
            for lead_req in [0.0, 4.0, 12.0] {
                for spacing in [4.6, 5.5, 8.0, 15.0] {
                    for v in [0.0, 3.0, 7.0] {
                        for t_req in [0.0, 3.0, 9.0] {
                            let lead = (lead_x, lead_v, lead_req);
                            let Some((b, e)) = both_searches(lead, (spacing, v, t_req)) else {
                                continue;
                            };
                            assert_eq!(b, e, "leader {lead:?}, follower {spacing} {v} {t_req}");
                            cases += 1;
                            infeasible += usize::from(e.is_none());
                            stop_and_go +=
                                usize::from(e.is_some_and(|pl| pl.kind == PlanKind::StopAndGo));
                        }
                    }
                }
            }
        }
    }
    assert!(
        infeasible > 10 && stop_and_go > 10,
        "{cases} cases: {infeasible} infeasible, {stop_and_go} stop-and-go"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    /// The same on random leaders and followers.
    #[test]
    fn bisected_follower_search_equals_checking_every_candidate_at_random(
        lead_x in 0.5f64..30.0,
        lead_v in 0.0f64..8.0,
        lead_req in 0.0f64..15.0,
        spacing in 4.5f64..20.0,
        v in 0.0f64..8.0,
        t_req in 0.0f64..30.0,
    ) {
        if let Some((b, e)) = both_searches((lead_x, lead_v, lead_req), (spacing, v, t_req)) {
            prop_assert_eq!(b, e);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// The closed forms agree with a numerical integration of the
    /// returned plan: it reaches the entry at `t_in` with speed `v_in`,
    /// its energy is `∫u²`, and it keeps every bound on the way.
    #[test]
    fn plan_matches_numerical_integration(a in approach(), delay in 0.0f64..30.0) {
        let params = p();
        let free = free_entry(&a, &params);
        if let Some(pl) = plan(&a, free.t_in + delay, None, &params) {
            prop_assert!(pl.t_in + 1e-9 >= free.t_in + delay || delay == 0.0);
            let (s, v, e, vmin, vmax, umin, umax) = integrate(&pl, pl.t_in);
            let tol_s = 1e-3 * (1.0 + a.entry_m);
            prop_assert!((s - a.entry_m).abs() < tol_s, "s {} vs x {}", s, a.entry_m);
            prop_assert!((v - pl.v_in).abs() < 1e-3, "v {} vs v_in {}", v, pl.v_in);
            prop_assert!((e - pl.energy).abs() < 1e-3 * (1.0 + pl.energy), "E {} vs {}", e, pl.energy);
            prop_assert!(vmin >= -1e-6 && vmax <= params.v_max_mps + 1e-6);
            prop_assert!(umin >= -params.b_comf_mps2 - 1e-6 && umax <= params.a_max_mps2 + 1e-6);
            // The entry-speed floor, except after a stop with no room to
            // brake to rest and pull away to it: then what the vehicle
            // reaches from rest in the room its braking leaves.
            let from_rest = (1.5 * params.a_max_mps2
                * (a.entry_m - (2.0 / 3.0) * a.speed_mps * a.speed_mps / params.b_comf_mps2).max(0.0))
            .sqrt();
            let floor = free.v_lo.min(params.v_cross_mps);
            let floor = if pl.kind == PlanKind::StopAndGo { floor.min(from_rest) } else { floor };
            prop_assert!(pl.v_in > 0.0 && pl.v_in + 1e-9 >= floor, "v_in {} below {}", pl.v_in, floor);
            // constant speed through the zone
            let tr = pl.trajectory();
            let inside = tr.at(0.5 * (pl.t_in + pl.t_out));
            prop_assert!((inside.v - pl.v_in).abs() < 1e-9 && inside.a == 0.0);
            prop_assert!((tr.at(pl.t_out).s - (a.entry_m + params.occupancy_m())).abs() < 1e-6);
        }
    }

    /// Waiting never gets cheaper, and never lets the vehicle out
    /// earlier: the monotonicity the dynamic program relies on.
    #[test]
    fn later_requirement_never_cheaper(a in approach(), r1 in 0.0f64..40.0, r2 in 0.0f64..40.0) {
        let params = p();
        let (lo, hi) = if r1 <= r2 { (r1, r2) } else { (r2, r1) };
        let early = plan(&a, lo, None, &params);
        let late = plan(&a, hi, None, &params);
        match (early, late) {
            (Some(e), Some(l)) => {
                prop_assert!(e.energy <= l.energy + 1e-9, "E({lo})={} > E({hi})={}", e.energy, l.energy);
                prop_assert!(e.t_out <= l.t_out + 1e-9);
            }
            (None, Some(_)) => prop_assert!(false, "feasible later but not earlier"),
            _ => {}
        }
    }
}

#[test]
fn follower_keeps_gap_at_every_instant() {
    let params = p();
    // Leader close to the zone must wait; follower 8 m behind, faster.
    let la = Approach {
        entry_m: 6.0,
        speed_mps: 3.0,
    };
    let lead = plan(&la, 8.0, None, &params).unwrap();
    let fa = Approach {
        entry_m: 14.0,
        speed_mps: 4.0,
    };
    let leader = Leader {
        plan: &lead,
        offset_m: 8.0,
    };
    let fol = plan(&fa, lead.t_out + params.headway_s, Some(leader), &params).unwrap();
    let (lt, ft) = (lead.trajectory(), fol.trajectory());
    for i in 0..=10_000 {
        let t = fol.t_out * i as f64 / 10_000.0;
        let gap = lt.at(t).s + 8.0 - ft.at(t).s - params.length_m;
        assert!(
            gap >= params.gap_min_m.min(8.0 - params.length_m) - 1e-6,
            "gap {gap} at {t}"
        );
    }
    assert!(fol.v_in <= lead.v_in + 1e-12);
}

/// A distance to the entry (m) or a speed (m/s) drawn with its edge cases:
/// exactly zero, a hair either side of it, and the ordinary range.
fn edgy(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), Just(1e-12), Just(-1e-12), Just(1e-9), lo..hi,]
}

/// A required entry (s): none, unbounded, now, or an ordinary one.
fn entry() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NEG_INFINITY),
        Just(f64::INFINITY),
        Just(1e300),
        Just(0.0),
        0.0f64..40.0,
    ]
}

/// Every piece of a plan has a finite, non-negative duration and finite
/// motion: what every gap check downstream (`Trajectory::at`) relies on.
fn finite(pl: &Plan) -> bool {
    let tr = pl.trajectory();
    [pl.t_in, pl.t_out, pl.v_in, pl.energy]
        .iter()
        .all(|x| !x.is_nan())
        && tr
            .segments()
            .iter()
            .all(|s| s.dur.is_finite() && s.dur >= 0.0 && s.v0.is_finite() && s.a0.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]

    /// Planning never yields a NaN: for any approach, at rest or not,
    /// before or inside its zone (and exactly at its entry), down a chain of
    /// three on one lane at any spacing, and for any required entry,
    /// unbounded ones included. A NaN piece once panicked nine agents of the
    /// 4 × 4 grid at one tick (behind a queue standing inside a zone); the
    /// input that did it was not kept, and this has not found it.
    #[test]
    fn no_plan_is_nan_down_a_chain_of_three(
        x0 in edgy(-30.0, 30.0),
        v0 in edgy(0.0, 8.0).prop_map(f64::abs),
        r0 in entry(),
        sp1 in prop_oneof![Just(0.0), Just(4.5), Just(6.5), -2.0f64..20.0],
        v1 in edgy(0.0, 8.0).prop_map(f64::abs),
        r1 in entry(),
        sp2 in prop_oneof![Just(0.0), Just(4.5), Just(6.5), -2.0f64..20.0],
        v2 in edgy(0.0, 8.0).prop_map(f64::abs),
        r2 in entry(),
    ) {
        let params = p();
        let a0 = Approach { entry_m: x0, speed_mps: v0 };
        let Some(l0) = plan(&a0, r0, None, &params) else { return Ok(()) };
        prop_assert!(finite(&l0), "l0 {l0:?}");
        let a1 = Approach { entry_m: x0 + sp1, speed_mps: v1 };
        let planner = Planner::new(&a1, Some(Leader { plan: &l0, offset_m: sp1 }), &params);
        let Some(l1) = planner.search(r1, Search::Bisect) else { return Ok(()) };
        prop_assert!(finite(&l1), "l1 {l1:?} behind {l0:?}");
        if let Some(every) = planner.search(r1, Search::Every) {
            prop_assert!(finite(&every), "l1 (every) {every:?} behind {l0:?}");
        }
        let a2 = Approach { entry_m: x0 + sp1 + sp2, speed_mps: v2 };
        if let Some(l2) = plan(&a2, r2, Some(Leader { plan: &l1, offset_m: sp2 }), &params) {
            prop_assert!(finite(&l2), "l2 {l2:?} behind {l1:?}");
        }
    }
}

/// At rest behind a leader that enters at rest, the free time never comes
/// (`x / 0`): no plan, at once. This search once ran its grid from
/// `i64::MAX`, wrapped, and did not end (a property test hung on it).
#[test]
fn no_free_time_means_no_plan_not_a_search_for_ever() {
    let params = p();
    let a = Approach {
        entry_m: 10.0,
        speed_mps: 0.0,
    };
    let mut pl = Planner::new(&a, None, &params);
    pl.v_lo = 0.0;
    pl.v_hi = 0.0;
    pl.t_start = f64::INFINITY;
    pl.horizon = f64::INFINITY;
    assert!(pl.search(5.0, Search::Every).is_none());
    assert!(pl.search(f64::INFINITY, Search::Bisect).is_none());
}
