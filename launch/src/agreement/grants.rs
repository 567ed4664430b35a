//! Agreement with the managers' grants (`--policy reservation`), per tick.
//!
//! Under reservation no agent orders anything, so the pairwise figure has
//! nothing to judge. What can disagree is a vehicle and its manager: the
//! manager's book says one thing about the vehicle's reservation, the
//! vehicle believes another. This measure puts the two side by side at
//! every tick.
//!
//! Definition:
//!
//! - **The manager's book** (`managers/<j>.jsonl`): after it handles a
//!   request at tick `m`, the vehicle holds the booking of that request
//!   (`granted: true`) or none (a rejection cancels the earlier booking);
//!   a `done` line (its vehicle said it is out) or an `expired` one (overdue
//!   for long) ends the booking at `m`. The book as it stands
//!   after tick `m` is what the vehicle can know at `m + 1` at the
//!   earliest (a reply of `m` is due at `m + 1`, [`crate::agreement`]'s
//!   ticks are the agents'), so it is judged against the vehicle at
//!   `m + 1`.
//! - **The vehicle's belief** (its `reservation` events): from a
//!   `granted` at tick `k` it holds the grant of that request; a
//!   `rejected`, `missed` or `timeout` leaves it holding none; a `released`
//!   (it is out of the junction) ends what there is to agree on there.
//! - **Judged**: every (tick, vehicle, junction) before its release, its
//!   `done` or `agent_lost`, and the end of the record, at which the
//!   manager books it or it holds a grant. It **agrees** when both hold
//!   the same request's. Otherwise it is an **unbooked grant** (the
//!   vehicle holds a grant its manager does not book: a reservation it
//!   believes in that protects nobody, the kind that could cost
//!   separation were it not for the shield) or an **unknown booking** (the
//!   manager holds a slot for a vehicle that does not know it has it: a
//!   lost or late reply, a grant the vehicle gave up; it costs the others
//!   time).
//!
//! Lines without an integer `k`, an `id`, or (for a vehicle's event) an
//! integer `junction` are skipped and counted.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::Value;

/// The run's agreement with its managers' grants.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GrantAgreement {
    /// Agreeing vehicle-ticks over all judged; `None` when none was.
    pub share: Option<f64>,
    /// Vehicle-ticks judged.
    pub ticks: u64,
    /// Vehicle-ticks on which the vehicle held a grant its manager did not
    /// book (or booked another request's).
    pub unbooked_grant_ticks: u64,
    /// Vehicle-ticks on which the manager booked a vehicle that held no
    /// grant.
    pub unknown_booking_ticks: u64,
    /// Lines left out for lacking a field.
    pub skipped: u64,
}

/// What one side holds from a tick on.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Holds {
    /// The booking (grant) of the request of this tick.
    Request(u64),
    /// Nothing.
    Nothing,
    /// The vehicle is out of the junction: nothing left to judge.
    Out,
}

/// Changes of one side, `(tick, what it holds from then)`, in file order.
type Changes = Vec<(u64, Holds)>;

/// What a side holds at tick `k`: the last change at or before `k`.
fn at(changes: &[(u64, Holds)], k: u64) -> Holds {
    changes
        .iter()
        .take_while(|(from, _)| *from <= k)
        .last()
        .map_or(Holds::Nothing, |&(_, h)| h)
}

/// The measure (see the module doc): `managers` holds each junction's
/// lines, `events` the run's events (the vehicles' `reservation` events,
/// `done` and `agent_lost`).
pub fn measure_grants(managers: &[(usize, Vec<Value>)], events: &[Value]) -> GrantAgreement {
    let mut out = GrantAgreement::default();
    let u = |v: &Value, f: &str| v.get(f).and_then(Value::as_u64);
    let mut book: BTreeMap<(String, usize), Changes> = BTreeMap::new();
    let mut belief: BTreeMap<(String, usize), Changes> = BTreeMap::new();
    let mut gone: BTreeMap<String, u64> = BTreeMap::new();
    let mut last_k = 0u64;
    for (j, lines) in managers {
        for l in lines {
            let (Some(k), Some(id)) = (u(l, "k"), l.get("id").and_then(Value::as_str)) else {
                out.skipped += 1;
                continue;
            };
            last_k = last_k.max(k);
            let flag = |f: &str| l.get(f).and_then(Value::as_bool) == Some(true);
            let holds = if flag("expired") || flag("done") {
                Holds::Nothing
            } else {
                match (l.get("granted").and_then(Value::as_bool), u(l, "request_k")) {
                    (Some(true), Some(r)) => Holds::Request(r),
                    (Some(false), _) => Holds::Nothing,
                    _ => {
                        out.skipped += 1;
                        continue;
                    }
                }
            };
            book.entry((id.to_owned(), *j))
                .or_default()
                .push((k + 1, holds));
        }
    }
    for e in events {
        let k = u(e, "k");
        last_k = last_k.max(k.unwrap_or(0));
        let event = e.get("event").and_then(Value::as_str);
        let (Some(k), Some(id)) = (k, e.get("id").and_then(Value::as_str)) else {
            if event == Some("reservation") {
                out.skipped += 1;
            }
            continue;
        };
        match event {
            Some("done" | "agent_lost") => {
                let at = gone.entry(id.to_owned()).or_insert(k);
                *at = (*at).min(k);
            }
            Some("reservation") => {
                let Some(j) = u(e, "junction").and_then(|j| usize::try_from(j).ok()) else {
                    out.skipped += 1;
                    continue;
                };
                let holds = match e.get("action").and_then(Value::as_str) {
                    Some("granted") => match u(e, "request_k") {
                        Some(r) => Holds::Request(r),
                        None => {
                            out.skipped += 1;
                            continue;
                        }
                    },
                    Some("released") => Holds::Out,
                    _ => Holds::Nothing,
                };
                belief
                    .entry((id.to_owned(), j))
                    .or_default()
                    .push((k, holds));
            }
            _ => {}
        }
    }
    let record_end = last_k.saturating_add(1);
    let none: Changes = Vec::new();
    let mut pairs: Vec<&(String, usize)> = book.keys().chain(belief.keys()).collect();
    pairs.sort();
    pairs.dedup();
    let (mut agree, mut ticks) = (0u64, 0u64);
    for key in pairs {
        let b = book.get(key).unwrap_or(&none);
        let v = belief.get(key).unwrap_or(&none);
        let end = gone
            .get(&key.0)
            .copied()
            .unwrap_or(record_end)
            .min(record_end);
        // the segments between changes, over which both sides stand still
        let mut cuts: Vec<u64> = b
            .iter()
            .chain(v)
            .map(|&(k, _)| k)
            .filter(|&k| k < end)
            .collect();
        cuts.push(end);
        cuts.sort_unstable();
        cuts.dedup();
        for w in cuts.windows(2) {
            let (from, to) = (w[0], w[1]);
            let n = to - from;
            match (at(b, from), at(v, from)) {
                (_, Holds::Out) | (Holds::Nothing | Holds::Out, Holds::Nothing) => {}
                (mine, Holds::Request(r)) => {
                    ticks += n;
                    if mine == Holds::Request(r) {
                        agree += n;
                    } else {
                        out.unbooked_grant_ticks += n;
                    }
                }
                (Holds::Request(_), Holds::Nothing) => {
                    ticks += n;
                    out.unknown_booking_ticks += n;
                }
            }
        }
    }
    out.ticks = ticks;
    out.share = (ticks > 0).then(|| agree as f64 / ticks as f64);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn grant(k: u64, id: &str, request_k: u64, granted: bool) -> Value {
        json!({"k": k, "id": id, "request_k": request_k, "granted": granted})
    }

    fn belief(k: u64, id: &str, action: &str, request_k: u64) -> Value {
        json!({"k": k, "event": "reservation", "id": id, "junction": 0,
               "action": action, "request_k": request_k})
    }

    #[test]
    fn a_grant_heard_on_the_next_tick_and_released_agrees_throughout() {
        // asked at 8, granted at 9, heard at 10, out of the junction at 40;
        // the manager's booking outlives the vehicle's passage
        let m = vec![(
            0,
            vec![
                grant(9, "a", 8, true),
                json!({"k": 60, "id": "a", "expired": true}),
            ],
        )];
        let ev = vec![
            belief(10, "a", "granted", 8),
            belief(40, "a", "released", 8),
            json!({"k": 70, "event": "done", "id": "a"}),
        ];
        let g = measure_grants(&m, &ev);
        assert_eq!(g.ticks, 30, "ticks 10..40");
        assert_eq!(g.share, Some(1.0));
        assert_eq!(g.unknown_booking_ticks + g.unbooked_grant_ticks, 0);
    }

    #[test]
    fn a_lost_grant_is_an_unknown_booking_until_the_vehicle_asks_again() {
        // granted at 9 (reply lost); the vehicle times out at 18, asks
        // again at 18, the manager handles it at 19 (rejected: cancels)
        let m = vec![(0, vec![grant(9, "a", 8, true), grant(19, "a", 18, false)])];
        let ev = vec![
            belief(18, "a", "timeout", 8),
            belief(20, "a", "rejected", 18),
            json!({"k": 30, "event": "done", "id": "a"}),
        ];
        let g = measure_grants(&m, &ev);
        assert_eq!(g.ticks, 10, "booked over 10..20, nothing after");
        assert_eq!(g.unknown_booking_ticks, 10);
        assert_eq!(g.share, Some(0.0));
    }

    #[test]
    fn a_vehicle_still_in_the_junction_after_its_booking_expired_holds_an_unbooked_grant() {
        let m = vec![(
            0,
            vec![
                grant(9, "a", 8, true),
                json!({"k": 29, "id": "a", "expired": true}),
            ],
        )];
        let ev = vec![
            belief(10, "a", "granted", 8),
            belief(40, "a", "released", 8),
        ];
        let g = measure_grants(&m, &ev);
        // agreed 10..30, unbooked 30..40
        assert_eq!((g.ticks, g.unbooked_grant_ticks), (30, 10));
        assert_eq!(g.share, Some(20.0 / 30.0));
    }

    #[test]
    fn a_grant_of_another_request_does_not_agree() {
        // the vehicle holds the grant of 8; the manager has since booked
        // its request of 12 (a duplicate request answered late)
        let m = vec![(0, vec![grant(9, "a", 8, true), grant(13, "a", 12, true)])];
        let ev = vec![
            belief(10, "a", "granted", 8),
            json!({"k": 20, "event": "agent_lost", "id": "a"}),
        ];
        let g = measure_grants(&m, &ev);
        assert_eq!((g.ticks, g.unbooked_grant_ticks), (10, 6), "14..20 differ");
    }

    #[test]
    fn no_reservation_at_all_is_not_measured_and_bad_lines_are_counted() {
        let g = measure_grants(&[], &[json!({"k": 3, "event": "done", "id": "a"})]);
        assert_eq!((g.share, g.ticks, g.skipped), (None, 0, 0));
        let m = vec![(0, vec![json!({"id": "a", "granted": true})])];
        let ev = vec![json!({"k": 1, "event": "reservation", "id": "a", "action": "granted"})];
        assert_eq!(measure_grants(&m, &ev).skipped, 2);
    }
}
