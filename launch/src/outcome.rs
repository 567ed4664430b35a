//! How a run ended, in words and as an exit code.
//!
//! Safety first, then liveness, then agreement: a run is judged by the
//! worst thing that happened in it. [`classify`] is a pure function of the
//! run's [`Evidence`] (taken from its summary); the rules, in order of
//! precedence — the first that holds is the outcome:
//!
//! 1. **unsafe** (exit 1): a separation violation (a pair closer than ε at
//!    some tick).
//! 2. **stuck** (exit 3): traffic stood still, or made no progress for a
//!    long time, and the loss of an agent does not explain it:
//!    - a standstill of [`etiquette_world::DEADLOCK_S`] (20 s) or more —
//!      vehicles in the network, none moving, a `deadlock` event — that is
//!      *not* made only of lost vehicles and vehicles stopped behind one;
//!    - or [`NO_PROGRESS_S`] (180 s) or more during which vehicles driven
//!      by their agents were in the network and none of them left.
//! 3. **lost** (exit 5): an agent was lost — killed by an injected
//!    `--crash`, or dead on its own (then `etiquette run` exits 2 after the
//!    verdict, a process failure) — or a vehicle was blocked behind a lost
//!    one. A standstill made only of such vehicles is lost, not stuck.
//! 4. **saturated** (exit 4): traffic kept flowing (none of the above), but
//!    vehicles were still queued outside the network or still in it when
//!    the drain ended: demand exceeds what the junction serves in the time
//!    given (`scenarios/cross-saturated.toml`).
//! 5. **disagreed** (exit 6): safe, live and complete, but at some tick two
//!    agents held orders that put each other the other way round (pairwise
//!    agreement below 1, [`crate::agreement`]); under `--policy
//!    reservation`, at some tick a vehicle and its manager did not hold the
//!    same grant (grant agreement below 1,
//!    [`crate::agreement::measure_grants`]).
//! 6. **ok** (exit 0): none of these.
//!
//! Exit 2 stays bad input or a process failure.

use serde::{Deserialize, Serialize};

use crate::summary::Summary;

/// Longest time (s of simulated time) that vehicles driven by their agents
/// may be in the network with none of them leaving before the run is
/// *stuck*, even if something still moves (a creep, a crawl up to a line
/// and back to rest). 180 s: above the max-wait rule's 120 s (after which
/// a waiting vehicle goes first at every zone) plus the time a long route
/// takes, so that a run that merely waits its turn never trips it.
/// Measured in clean runs (seed 1): 13.3 s on `cross-paper` and
/// `cross-saturated`, 28.0 s on `b3d/jnc02`, 35.7 s on `b3d/jnc07`, 52.5 s
/// on `b3d/hwy09` (its first vehicle's way along the road).
pub const NO_PROGRESS_S: f64 = 180.0;

/// The outcome of a run. Each has its own words in the verdict and its own
/// exit code (`README.md`, `ARCHITECTURE.md`, "Exit codes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Safe, every vehicle left, the agents agreed at every tick. Exit 0.
    Ok,
    /// A separation violation. Exit 1.
    Unsafe,
    /// Traffic stood still (a standstill, or no progress for a long time)
    /// and vehicles never left. Exit 3.
    Stuck,
    /// Traffic flowed to the end, but vehicles were still queued when the
    /// drain ended: demand exceeds capacity. Exit 4.
    Saturated,
    /// Vehicles were lost (their agent died) or blocked behind a lost one.
    /// Exit 5.
    Lost,
    /// Safe and live, but agents disagreed at some tick (pairwise
    /// agreement below 1). Exit 6.
    Disagreed,
}

impl Outcome {
    /// The process exit code.
    pub fn exit_code(self) -> u8 {
        match self {
            Self::Ok => 0,
            Self::Unsafe => 1,
            Self::Stuck => 3,
            Self::Saturated => 4,
            Self::Lost => 5,
            Self::Disagreed => 6,
        }
    }

    /// The verdict's first words.
    pub fn headline(self) -> &'static str {
        match self {
            Self::Ok => "SAFE and AGREED",
            Self::Unsafe => "UNSAFE: separation violated",
            Self::Stuck => "STUCK: traffic stood still",
            Self::Saturated => "SATURATED: vehicles still queued when the drain ended",
            Self::Lost => "LOST: vehicles lost their agent",
            Self::Disagreed => "SAFE, but agents DISAGREED",
        }
    }

    /// The name in `summary.json` and `sweep.csv` (`stuck`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::Unsafe => "unsafe",
            Self::Stuck => "stuck",
            Self::Saturated => "saturated",
            Self::Lost => "lost",
            Self::Disagreed => "disagreed",
        }
    }
}

/// What a run's outcome is decided from (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Evidence {
    /// Separation violations (pair-ticks below ε).
    pub violations: u64,
    /// Standstills of `DEADLOCK_S` or more not made only of lost vehicles
    /// and those stopped behind them.
    pub standstills: u64,
    /// Longest time (s) with vehicles driven by their agents in the
    /// network and none leaving.
    pub longest_no_progress_s: f64,
    /// Vehicles whose agent was lost.
    pub lost: usize,
    /// Vehicles blocked behind a lost one.
    pub blocked: usize,
    /// Vehicles that never left: still queued outside or in the network
    /// when the run ended.
    pub left_behind: usize,
    /// Pairwise agreement; `None` when no pair-tick was judged.
    pub pairwise_agreement: Option<f64>,
    /// Agreement with the managers' grants; `None` when no vehicle-tick
    /// was judged (no reservation).
    pub grant_agreement: Option<f64>,
}

impl Evidence {
    /// The evidence in a run's summary.
    pub fn of(s: &Summary) -> Self {
        Self {
            violations: s.violations,
            standstills: s.deadlocks.saturating_sub(s.deadlocks_behind_lost),
            longest_no_progress_s: s.longest_no_progress_s,
            lost: s.lost.len(),
            blocked: s.blocked.len(),
            left_behind: s.vehicles.saturating_sub(s.completed),
            pairwise_agreement: s.pairwise_agreement,
            grant_agreement: s.grant_agreement,
        }
    }
}

/// The outcome of a run: the first rule of the module doc that holds.
pub fn classify(e: &Evidence) -> Outcome {
    if e.violations > 0 {
        Outcome::Unsafe
    } else if e.standstills > 0 || e.longest_no_progress_s >= NO_PROGRESS_S {
        Outcome::Stuck
    } else if e.lost > 0 || e.blocked > 0 {
        Outcome::Lost
    } else if e.left_behind > 0 {
        Outcome::Saturated
    } else if e.pairwise_agreement.is_some_and(|a| a < 1.0)
        || e.grant_agreement.is_some_and(|a| a < 1.0)
    {
        Outcome::Disagreed
    } else {
        Outcome::Ok
    }
}

fn ratio(x: Option<f64>, decimals: usize) -> String {
    x.map_or("n/a".into(), |a| format!("{a:.decimals$}"))
}

/// Why the outcome is what it is, in a few words; empty for ok, unsafe and
/// disagreed, whose figures follow in the verdict anyway.
fn reason(s: &Summary) -> String {
    match s.outcome {
        Outcome::Stuck => {
            let standstills = s.deadlocks.saturating_sub(s.deadlocks_behind_lost);
            let mut why = Vec::new();
            if standstills > 0 {
                why.push(format!(
                    "{standstills} standstill{} of {:.0} s or more, the longest {:.1} s",
                    if standstills == 1 { "" } else { "s" },
                    etiquette_world::DEADLOCK_S,
                    s.longest_standstill_s
                ));
            }
            why.push(format!(
                "no vehicle left for {:.1} s",
                s.longest_no_progress_s
            ));
            why.push(format!(
                "{} never left",
                s.vehicles.saturating_sub(s.completed)
            ));
            why.extend(managers_lost(s));
            format!(" ({})", why.join("; "))
        }
        Outcome::Saturated => format!(
            " ({} still queued outside (peak {}) and {} in the network at {:.0} s; the last left at {})",
            s.queued_outside_at_end,
            s.peak_queued_outside,
            s.in_network_at_end,
            s.sim_s,
            s.last_done_s.map_or("n/a".into(), |t| format!("{t:.1} s"))
        ),
        Outcome::Lost => {
            let who: Vec<String> = s
                .lost
                .iter()
                .map(|id| match s.lost_causes.get(id) {
                    Some(c) => format!("{id}: {c}"),
                    None => id.clone(),
                })
                .collect();
            format!(
                " ({} lost — {} — and {} blocked behind)",
                s.lost.len(),
                who.join(", "),
                s.blocked.len()
            )
        }
        Outcome::Ok | Outcome::Unsafe | Outcome::Disagreed => {
            let lost = managers_lost(s);
            if lost.is_empty() {
                String::new()
            } else {
                format!(" ({})", lost.join("; "))
            }
        }
    }
}

/// Under `--policy reservation`: each junction whose manager was lost,
/// and why its vehicles then waited (none passes its line without a grant).
fn managers_lost(s: &Summary) -> Vec<String> {
    s.extra
        .get("managers_lost")
        .and_then(serde_json::Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(serde_json::Value::as_u64)
        .map(|j| {
            format!("the reservation manager of junction {j} was lost: its vehicles had no grant to pass their lines")
        })
        .collect()
}

/// The verdict's first words: the outcome's, except that a safe and live
/// run of several vehicles in which no two agents ever held orders naming
/// each other (every beacon too late for the consensus, say) agreed on
/// nothing, so it does not read as agreed.
pub(crate) fn headline(
    outcome: Outcome,
    pairwise: Option<f64>,
    vehicles: usize,
    policy: &str,
) -> &'static str {
    match outcome {
        // no agent orders anything: the managers do
        Outcome::Ok if policy == "reservation" => {
            "SAFE, every crossing granted by its manager, every grant agreed"
        }
        Outcome::Disagreed if policy == "reservation" => {
            "SAFE, but vehicles and their managers DISAGREED on grants"
        }
        Outcome::Ok if pairwise.is_none() && vehicles > 1 => {
            "SAFE, agreement NOT MEASURED (no two agents' orders named each other)"
        }
        o => o.headline(),
    }
}

/// The verdict line `etiquette run` prints: the outcome's words, why, and
/// the key figures.
pub fn verdict(s: &Summary) -> String {
    let policy = s.policy.as_str().unwrap_or("");
    let headline = headline(s.outcome, s.pairwise_agreement, s.vehicles, policy);
    let policy_note = match policy {
        "least-action" | "" => String::new(),
        p => format!(", policy {p}{}", grants(s)),
    };
    format!(
        "{}{}: {} vehicles, {} completed, {} violations{}, min separation {}, pairwise agreement {} ({} episodes), group {}, commit agreement {}, throughput {:.0} veh/h, mean delay {:.2} s, mean batch {:.2} (seed {}{policy_note}{}, {:.1} s wall for {:.1} s simulated{})",
        headline,
        reason(s),
        s.vehicles,
        s.completed,
        s.violations,
        failed_decisions(s),
        s.min_separation_m.map_or("n/a".into(), |m| format!("{m:.2} m")),
        ratio(s.pairwise_agreement, 4),
        s.disagreement_episodes.len(),
        ratio(s.group_agreement, 4),
        ratio(s.commit_agreement, 3),
        s.throughput_veh_h,
        s.mean_delay_s,
        s.mean_batch_length,
        s.seed,
        bus_mode(s),
        s.wall_s,
        s.sim_s,
        decision_tail(s)
    )
}

/// `, N DECISIONS FAILED (…)` when an agent's decision panicked and was
/// taken as none: a defect the run survived, never to be read past.
fn failed_decisions(s: &Summary) -> String {
    match s.extra.get("decisions_failed").and_then(serde_json::Value::as_u64) {
        Some(n) if n > 0 => format!(
            ", {n} DECISIONS FAILED (a defect: the vehicle held instead; `decision_failed` in events.jsonl has the snapshot)"
        ),
        _ => String::new(),
    }
}

/// ` (grants N, rejections N, missed N)` under `--policy reservation`.
fn grants(s: &Summary) -> String {
    let Some(r) = s.extra.get("reservations") else {
        return String::new();
    };
    let n = |k: &str| r.get(k).and_then(serde_json::Value::as_u64).unwrap_or(0);
    let d = |k: &str| {
        s.extra
            .get("grant_disagreement")
            .and_then(|g| g.get(k))
            .and_then(serde_json::Value::as_u64)
            .unwrap_or(0)
    };
    format!(
        ": {} grants, {} rejections, {} missed; grant agreement {} over {} vehicle-ticks ({} with a grant its manager did not book, {} with a booking its vehicle did not know)",
        n("grants"),
        n("rejections"),
        n("missed"),
        ratio(s.grant_agreement, 4),
        s.grant_ticks,
        d("unbooked_grant_ticks"),
        d("unknown_booking_ticks")
    )
}

/// `, bus secured` or `, bus insecure`, as the run recorded it.
fn bus_mode(s: &Summary) -> String {
    s.extra
        .get("bus")
        .and_then(serde_json::Value::as_str)
        .map_or(String::new(), |b| format!(", bus {b}"))
}

/// `, decisions p99 … ms, max … ms` when the agents timed theirs.
fn decision_tail(s: &Summary) -> String {
    let ms = |k: &str| s.extra.get(k).and_then(serde_json::Value::as_f64);
    let cpu = match (ms("decision_cpu_ms_p99"), ms("decision_cpu_ms_max")) {
        (Some(p99), Some(max)) => format!(" (CPU p99 {p99:.2} ms, max {max:.2} ms)"),
        _ => String::new(),
    };
    match (ms("decision_ms_p99"), ms("decision_ms_max")) {
        (Some(p99), Some(max)) => format!(", decisions p99 {p99:.2} ms, max {max:.2} ms{cpu}"),
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clean, complete, agreed run.
    fn clean() -> Evidence {
        Evidence {
            pairwise_agreement: Some(1.0),
            ..Evidence::default()
        }
    }

    #[test]
    fn a_run_without_pair_ticks_does_not_read_as_agreed() {
        let la = "least-action";
        assert_eq!(headline(Outcome::Ok, Some(1.0), 77, la), "SAFE and AGREED");
        let unmeasured = headline(Outcome::Ok, None, 77, la);
        assert!(!unmeasured.contains("AGREED") && unmeasured.contains("NOT MEASURED"));
        // one vehicle alone has nobody to agree with
        assert_eq!(headline(Outcome::Ok, None, 1, la), "SAFE and AGREED");
        assert_eq!(
            headline(Outcome::Stuck, None, 77, la),
            Outcome::Stuck.headline()
        );
        // under reservation nobody orders: no agreement to measure
        let granted = headline(Outcome::Ok, None, 77, "reservation");
        assert!(!granted.contains("AGREED") && granted.contains("granted"));
        // but vehicles and managers can disagree on the grants
        let split = headline(Outcome::Disagreed, None, 77, "reservation");
        assert!(split.contains("DISAGREED") && split.contains("grants"));
    }

    #[test]
    fn a_clean_run_is_ok_and_exits_0() {
        assert_eq!(classify(&clean()), Outcome::Ok);
        assert_eq!(Outcome::Ok.exit_code(), 0);
        // no pair-tick judged (one vehicle alone): nothing disagreed
        let alone = Evidence {
            pairwise_agreement: None,
            ..clean()
        };
        assert_eq!(classify(&alone), Outcome::Ok);
    }

    #[test]
    fn each_rule_alone_gives_its_outcome() {
        let cases = [
            (
                Evidence {
                    violations: 1,
                    ..clean()
                },
                Outcome::Unsafe,
            ),
            (
                Evidence {
                    standstills: 1,
                    left_behind: 71,
                    ..clean()
                },
                Outcome::Stuck,
            ),
            (
                Evidence {
                    longest_no_progress_s: NO_PROGRESS_S,
                    ..clean()
                },
                Outcome::Stuck,
            ),
            (Evidence { lost: 1, ..clean() }, Outcome::Lost),
            (
                Evidence {
                    blocked: 2,
                    ..clean()
                },
                Outcome::Lost,
            ),
            (
                Evidence {
                    left_behind: 12,
                    ..clean()
                },
                Outcome::Saturated,
            ),
            (
                Evidence {
                    pairwise_agreement: Some(0.9953),
                    ..clean()
                },
                Outcome::Disagreed,
            ),
            (
                Evidence {
                    pairwise_agreement: None,
                    grant_agreement: Some(0.98),
                    ..clean()
                },
                Outcome::Disagreed,
            ),
            (
                Evidence {
                    pairwise_agreement: None,
                    grant_agreement: Some(1.0),
                    ..clean()
                },
                Outcome::Ok,
            ),
        ];
        for (e, want) in cases {
            assert_eq!(classify(&e), want, "{e:?}");
        }
    }

    #[test]
    fn just_under_the_no_progress_threshold_is_not_stuck() {
        let e = Evidence {
            longest_no_progress_s: NO_PROGRESS_S - 0.1,
            ..clean()
        };
        assert_eq!(classify(&e), Outcome::Ok);
    }

    #[test]
    fn precedence_is_unsafe_stuck_lost_saturated_disagreed() {
        let all = Evidence {
            violations: 3,
            standstills: 1,
            longest_no_progress_s: 400.0,
            lost: 1,
            blocked: 2,
            left_behind: 20,
            pairwise_agreement: Some(0.5),
            grant_agreement: Some(0.5),
        };
        assert_eq!(classify(&all), Outcome::Unsafe);
        let e = Evidence {
            violations: 0,
            ..all
        };
        assert_eq!(classify(&e), Outcome::Stuck);
        let e = Evidence {
            standstills: 0,
            longest_no_progress_s: 0.0,
            ..e
        };
        assert_eq!(classify(&e), Outcome::Lost);
        let e = Evidence {
            lost: 0,
            blocked: 0,
            ..e
        };
        assert_eq!(classify(&e), Outcome::Saturated);
        let e = Evidence {
            left_behind: 0,
            ..e
        };
        assert_eq!(classify(&e), Outcome::Disagreed);
    }

    #[test]
    fn a_standstill_behind_a_lost_vehicle_is_lost_not_stuck() {
        // the summary's standstills exclude those made only of lost
        // vehicles and the vehicles stopped behind them
        let e = Evidence {
            standstills: 0,
            lost: 1,
            blocked: 3,
            left_behind: 4,
            ..clean()
        };
        assert_eq!(classify(&e), Outcome::Lost);
    }

    #[test]
    fn exit_codes_are_distinct_and_never_2() {
        let all = [
            Outcome::Ok,
            Outcome::Unsafe,
            Outcome::Stuck,
            Outcome::Saturated,
            Outcome::Lost,
            Outcome::Disagreed,
        ];
        let codes: std::collections::BTreeSet<u8> = all.iter().map(|o| o.exit_code()).collect();
        assert_eq!(codes.len(), all.len());
        assert!(!codes.contains(&crate::cli::EXIT_BAD_INPUT));
        // only ok says "SAFE and AGREED"; the names are what serde writes
        for o in all {
            assert_eq!(o.headline().contains("SAFE and AGREED"), o == Outcome::Ok);
            assert_eq!(
                serde_json::to_value(o).ok(),
                Some(serde_json::Value::from(o.name()))
            );
        }
    }
}
