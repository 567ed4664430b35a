//! Agreement measured where it can fail: per tick, from the agents' audits.
//!
//! Definition (issue 11): the latest order an agent logged for a zone
//! (`agents/<id>.jsonl`, one line whenever it changes) holds from its tick
//! until the agent's `enter_zone` event for that zone (or its `done` /
//! `agent_lost`). At every tick, every pair of agents whose current orders
//! at a zone both name both of them is a *pair-tick*; it agrees when both
//! put the two in the same relative place. A *group* is a (tick, zone)
//! with at least two current orders; it agrees when those orders,
//! restricted to the vehicles all of them contain, are identical. A
//! *disagreement episode* is a maximal run of disagreeing pair-ticks of one
//! pair at one zone.
//!
//! The details this module decides:
//!
//! - **Validity is half-open.** A line logged at tick `k` holds at ticks
//!   `k, k+1, …` up to, *not* including, the tick of the next line for the
//!   same (agent, zone), of the agent's `enter_zone` for that zone, of its
//!   `done` and of its `agent_lost`, whichever comes first. From the tick
//!   its vehicle is in the zone an agent has nothing left to agree on
//!   there (what it logs for the zone from inside is ignored). An order
//!   with no such end holds to the last tick of the record (the largest
//!   `k` of any event or audit line).
//! - **Same tick, later line.** Lines are taken per (agent, zone) in tick
//!   order, file order within a tick: of two lines at one tick the later
//!   holds.
//! - **A group needs two common vehicles.** A (tick, zone) with two or more
//!   current orders counts as a group only if the vehicles every one of
//!   those orders names are at least two: with fewer there is no relative
//!   order to compare, so the group is neither agreeing nor disagreeing
//!   and is left out of [`Agreement::groups`].
//! - **Episodes** end at the last disagreeing tick: a tick on which the
//!   pair agrees, or is no longer counted (one of the two orders ended or
//!   stopped naming both), ends the run. The beliefs are the two orders at
//!   the first tick.
//! - **Bad lines are skipped and counted.** An audit line without an
//!   integer `k`, an integer `point` and an `order` array of strings is left
//!   out and counted in [`Agreement::skipped`] (the caller reads the files;
//!   a line that is not JSON at all is its error). Events without `id`,
//!   `k` (or `point`, for `enter_zone`) are ignored.
//!
//! The work is per zone and per *segment*: the ticks between two
//! consecutive starts or ends of an order's validity, over which the set of
//! current orders does not change. Each segment's pairs and group are
//! judged once and weighted by its length, so a run of 3 000 ticks and 80
//! agents costs what its order changes cost, not ticks × agents.

use std::collections::{BTreeMap, BTreeSet};

mod grants;
pub use grants::{measure_grants, GrantAgreement};

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// One disagreement episode: a pair at a zone, from its first to its last
/// disagreeing tick, with what each believed when it began. `summary.json`
/// holds it as it serializes; the report reads it back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// The zone (the `point` of audits and events).
    pub point: usize,
    /// The pair, `a < b`.
    pub a: String,
    /// The pair, `a < b`.
    pub b: String,
    /// First disagreeing tick.
    pub first_k: u64,
    /// Last disagreeing tick.
    pub last_k: u64,
    /// `first_k`, in simulated seconds.
    pub first_t: f64,
    /// `last_k`, in simulated seconds.
    pub last_t: f64,
    /// `a`'s order at the zone at `first_k`.
    pub a_order: Vec<String>,
    /// `b`'s order at the zone at `first_k`.
    pub b_order: Vec<String>,
}

/// The per-tick agreement of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Agreement {
    /// Agreeing pair-ticks over all pair-ticks; `None` when there were none.
    pub pairwise: Option<f64>,
    /// Pair-ticks judged.
    pub pair_ticks: u64,
    /// Agreeing (tick, zone) groups over all groups; `None` when none.
    pub group: Option<f64>,
    /// Groups judged.
    pub groups: u64,
    /// Every disagreement episode, by zone, then first tick, then pair.
    pub episodes: Vec<Episode>,
    /// Audit lines left out because they lack `k`, `point` or a string
    /// array `order`.
    pub skipped: u64,
}

/// A vehicle, interned: its index in the sorted list of every id seen, so
/// that comparing indices compares ids.
type Vid = u32;

/// One order's validity at one zone: `[from, to)` in ticks.
struct Span {
    agent: Vid,
    from: u64,
    to: u64,
    order: Vec<Vid>,
}

/// What the measure reads of an audit line.
struct Line<'a> {
    /// The tick it was logged at.
    k: u64,
    /// The zone.
    point: usize,
    /// The order, first to cross first.
    order: Vec<&'a str>,
}

/// An audit line's fields, or `None` when it lacks one.
fn audit_line(v: &Value) -> Option<Line<'_>> {
    let k = v.get("k")?.as_u64()?;
    let point = usize::try_from(v.get("point")?.as_u64()?).ok()?;
    let order = v
        .get("order")?
        .as_array()?
        .iter()
        .map(Value::as_str)
        .collect::<Option<Vec<_>>>()?;
    Some(Line { k, point, order })
}

/// Where `x` is in `order`.
fn pos(order: &[Vid], x: Vid) -> Option<usize> {
    order.iter().position(|&y| y == x)
}

/// Whether the orders of `a` and `b` put `a` and `b` the same way round;
/// `None` when one of them does not name both.
fn pair_agrees(oa: &[Vid], ob: &[Vid], a: Vid, b: Vid) -> Option<bool> {
    let (pa_a, pa_b) = (pos(oa, a)?, pos(oa, b)?);
    let (pb_a, pb_b) = (pos(ob, a)?, pos(ob, b)?);
    Some((pa_a < pa_b) == (pb_a < pb_b))
}

/// A group's verdict: `None` when its orders have fewer than two vehicles
/// in common, else whether they agree restricted to those.
fn group_agrees(orders: &[&[Vid]]) -> Option<bool> {
    let first = orders.first()?;
    let common: Vec<Vid> = first
        .iter()
        .copied()
        .filter(|&x| orders[1..].iter().all(|o| o.contains(&x)))
        .collect();
    if common.len() < 2 {
        return None;
    }
    let restricted =
        |o: &[Vid]| -> Vec<Vid> { o.iter().copied().filter(|x| common.contains(x)).collect() };
    let reference = restricted(first);
    Some(orders[1..].iter().all(|o| restricted(o) == reference))
}

/// An episode still growing: the pair's disagreement over `[first, end)`.
struct Open {
    first: u64,
    end: u64,
    a_order: Vec<Vid>,
    b_order: Vec<Vid>,
}

/// Tallies of one zone.
#[derive(Default)]
struct Tally {
    pair_ticks: u64,
    pair_agree: u64,
    groups: u64,
    group_agree: u64,
}

/// Judges one zone's spans, segment by segment; closed episodes go to
/// `closed` as `(a, b, open)`.
fn judge_zone(spans: &[Span], tally: &mut Tally, closed: &mut Vec<(Vid, Vid, Open)>) {
    let mut bounds: Vec<u64> = spans.iter().flat_map(|s| [s.from, s.to]).collect();
    bounds.sort_unstable();
    bounds.dedup();
    // Spans by start; the active ones by agent (an agent has at most one
    // at a time at a zone: its spans there are disjoint).
    let mut by_start: Vec<&Span> = spans.iter().collect();
    by_start.sort_by_key(|s| s.from);
    let mut next = 0;
    let mut active: BTreeMap<Vid, &Span> = BTreeMap::new();
    let mut open: BTreeMap<(Vid, Vid), Open> = BTreeMap::new();
    for w in bounds.windows(2) {
        let (s, e) = (w[0], w[1]);
        active.retain(|_, sp| sp.to > s);
        while next < by_start.len() && by_start[next].from <= s {
            let sp = by_start[next];
            if sp.to > s {
                active.insert(sp.agent, sp);
            }
            next += 1;
        }
        if active.len() < 2 {
            continue;
        }
        let len = e - s;
        let list: Vec<&Span> = active.values().copied().collect();
        for (i, sa) in list.iter().enumerate() {
            for sb in &list[i + 1..] {
                let (a, b) = (sa.agent, sb.agent);
                let Some(agree) = pair_agrees(&sa.order, &sb.order, a, b) else {
                    continue;
                };
                tally.pair_ticks += len;
                if agree {
                    tally.pair_agree += len;
                    continue;
                }
                match open.get_mut(&(a, b)) {
                    Some(ep) if ep.end == s => ep.end = e,
                    _ => {
                        let fresh = Open {
                            first: s,
                            end: e,
                            a_order: sa.order.clone(),
                            b_order: sb.order.clone(),
                        };
                        if let Some(old) = open.insert((a, b), fresh) {
                            closed.push((a, b, old));
                        }
                    }
                }
            }
        }
        let orders: Vec<&[Vid]> = list.iter().map(|sp| sp.order.as_slice()).collect();
        if let Some(agree) = group_agrees(&orders) {
            tally.groups += len;
            if agree {
                tally.group_agree += len;
            }
        }
    }
    closed.extend(open.into_iter().map(|((a, b), ep)| (a, b, ep)));
}

/// Measures a run's agreement. `audits` are the agents' audit lines by
/// vehicle id; `events` the world's events (`enter_zone`, `done`,
/// `agent_lost` end an order's validity); `tick_s` converts ticks to
/// seconds. The definitions are the module's.
pub fn measure(audits: &[(String, Vec<Value>)], events: &[Value], tick_s: f64) -> Agreement {
    let mut skipped = 0u64;
    let mut lines: Vec<(&str, Vec<Line>)> = Vec::new();
    for (id, ls) in audits {
        let mut ok = Vec::with_capacity(ls.len());
        for l in ls {
            match audit_line(l) {
                Some(x) => ok.push(x),
                None => skipped += 1,
            }
        }
        lines.push((id.as_str(), ok));
    }
    // Intern every id, sorted, so that index order is id order.
    let ids: Vec<&str> = lines
        .iter()
        .flat_map(|(id, ls)| {
            std::iter::once(*id).chain(ls.iter().flat_map(|l| l.order.iter().copied()))
        })
        .collect::<BTreeSet<&str>>()
        .into_iter()
        .collect();
    let vid = |s: &str| ids.binary_search(&s).map_or(Vid::MAX, |i| i as Vid);

    // Ends: per (agent, zone) its entry, per agent its done or loss.
    let mut entered: BTreeMap<(&str, usize), u64> = BTreeMap::new();
    let mut gone: BTreeMap<&str, u64> = BTreeMap::new();
    let mut last_k = 0u64;
    for e in events {
        let k = e.get("k").and_then(Value::as_u64);
        last_k = last_k.max(k.unwrap_or(0));
        let (Some(k), Some(id)) = (k, e.get("id").and_then(Value::as_str)) else {
            continue;
        };
        match e.get("event").and_then(Value::as_str) {
            Some("enter_zone") => {
                if let Some(p) = e.get("point").and_then(Value::as_u64) {
                    let p = usize::try_from(p).unwrap_or(usize::MAX);
                    let at = entered.entry((id, p)).or_insert(k);
                    *at = (*at).min(k);
                }
            }
            Some("done" | "agent_lost") => {
                let at = gone.entry(id).or_insert(k);
                *at = (*at).min(k);
            }
            _ => {}
        }
    }
    for (_, ls) in &lines {
        last_k = last_k.max(ls.iter().map(|l| l.k).max().unwrap_or(0));
    }
    let record_end = last_k.saturating_add(1);

    // Spans per zone.
    let mut zones: BTreeMap<usize, Vec<Span>> = BTreeMap::new();
    for (id, ls) in &lines {
        let me = vid(id);
        let mut per_zone: BTreeMap<usize, Vec<&Line>> = BTreeMap::new();
        for l in ls {
            per_zone.entry(l.point).or_default().push(l);
        }
        for (point, mut zl) in per_zone {
            zl.sort_by_key(|l| l.k); // stable: file order within a tick
            let end = [entered.get(&(*id, point)), gone.get(id)]
                .into_iter()
                .flatten()
                .copied()
                .fold(record_end, u64::min);
            for (i, l) in zl.iter().enumerate() {
                let to = zl.get(i + 1).map_or(end, |n| n.k).min(end);
                if to > l.k {
                    zones.entry(point).or_default().push(Span {
                        agent: me,
                        from: l.k,
                        to,
                        order: l.order.iter().map(|s| vid(s)).collect(),
                    });
                }
            }
        }
    }

    let mut tally = Tally::default();
    let mut episodes = Vec::new();
    for (&point, spans) in &zones {
        let mut closed = Vec::new();
        judge_zone(spans, &mut tally, &mut closed);
        let name = |v: Vid| ids.get(v as usize).copied().unwrap_or("?").to_owned();
        let names = |o: &[Vid]| o.iter().map(|&v| name(v)).collect::<Vec<_>>();
        episodes.extend(closed.into_iter().map(|(a, b, ep)| Episode {
            point,
            a: name(a),
            b: name(b),
            first_k: ep.first,
            last_k: ep.end - 1,
            first_t: round6(ep.first as f64 * tick_s),
            last_t: round6((ep.end - 1) as f64 * tick_s),
            a_order: names(&ep.a_order),
            b_order: names(&ep.b_order),
        }));
    }
    episodes
        .sort_by(|x, y| (x.point, x.first_k, &x.a, &x.b).cmp(&(y.point, y.first_k, &y.a, &y.b)));
    let share = |n: u64, d: u64| (d > 0).then(|| n as f64 / d as f64);
    Agreement {
        pairwise: share(tally.pair_agree, tally.pair_ticks),
        pair_ticks: tally.pair_ticks,
        group: share(tally.group_agree, tally.groups),
        groups: tally.groups,
        episodes,
        skipped,
    }
}

/// Rounds a time for the record, as the world does.
fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// An audit line: `id`'s order at `point` logged at tick `k`.
    fn line(k: u64, point: usize, order: &[&str]) -> Value {
        json!({"k": k, "t": k as f64 * 0.1, "point": point, "order": order, "commit": false})
    }

    fn enter(k: u64, id: &str, point: usize) -> Value {
        json!({"k": k, "t": k as f64 * 0.1, "event": "enter_zone", "id": id, "point": point})
    }

    fn audits(list: &[(&str, Vec<Value>)]) -> Vec<(String, Vec<Value>)> {
        list.iter()
            .map(|(id, ls)| ((*id).to_owned(), ls.clone()))
            .collect()
    }

    #[test]
    fn nothing_to_judge_is_none() {
        let a = measure(&[], &[], 0.1);
        assert_eq!(a, Agreement::default());
        assert_eq!((a.pairwise, a.group, a.pair_ticks), (None, None, 0));
        // audits, but nobody names anybody else
        let a = measure(
            &audits(&[
                ("a", vec![line(0, 0, &["a"])]),
                ("b", vec![line(0, 0, &["b"])]),
            ]),
            &[],
            0.1,
        );
        assert_eq!(
            (a.pairwise, a.group, a.pair_ticks, a.groups),
            (None, None, 0, 0)
        );
    }

    #[test]
    fn agents_that_agree_agree_at_every_tick() {
        let au = audits(&[
            ("a", vec![line(0, 0, &["a", "b"])]),
            ("b", vec![line(2, 0, &["a", "b"])]),
        ]);
        let a = measure(&au, &[enter(10, "a", 0), enter(20, "b", 0)], 0.1);
        // ticks 2..=9: both current
        assert_eq!(a.pair_ticks, 8);
        assert_eq!(a.pairwise, Some(1.0));
        assert_eq!((a.group, a.groups), (Some(1.0), 8));
        assert!(a.episodes.is_empty());
    }

    #[test]
    fn a_disagreement_is_counted_per_tick_with_its_episode() {
        let au = audits(&[
            ("a", vec![line(0, 0, &["a", "b"])]),
            ("b", vec![line(3, 0, &["b", "a"]), line(7, 0, &["a", "b"])]),
        ]);
        let a = measure(&au, &[enter(12, "a", 0), enter(20, "b", 0)], 0.1);
        // ticks 3..=11 judged, 3..=6 disagree
        assert_eq!(a.pair_ticks, 9);
        assert_eq!(a.pairwise, Some(5.0 / 9.0));
        assert_eq!(a.group, Some(5.0 / 9.0));
        assert_eq!(
            a.episodes,
            vec![Episode {
                point: 0,
                a: "a".into(),
                b: "b".into(),
                first_k: 3,
                last_k: 6,
                first_t: 0.3,
                last_t: 0.6,
                a_order: vec!["a".into(), "b".into()],
                b_order: vec!["b".into(), "a".into()],
            }]
        );
    }

    #[test]
    fn an_episode_goes_on_across_order_changes_and_ends_where_they_agree() {
        let au = audits(&[
            (
                "a",
                vec![
                    line(0, 1, &["a", "b"]),
                    line(4, 1, &["c", "a", "b"]), // still a before b
                    line(10, 1, &["b", "a"]),     // now agrees with b
                    line(14, 1, &["a", "b"]),     // disagrees again
                ],
            ),
            ("b", vec![line(2, 1, &["b", "a"])]),
        ]);
        let a = measure(&au, &[enter(16, "b", 1)], 0.5);
        let spans: Vec<(u64, u64)> = a.episodes.iter().map(|e| (e.first_k, e.last_k)).collect();
        assert_eq!(spans, vec![(2, 9), (14, 15)]);
        assert_eq!(
            a.episodes[0].a_order,
            vec!["a", "b"],
            "beliefs at the first tick"
        );
        assert_eq!(a.episodes[1].first_t, 7.0);
        assert_eq!(a.episodes[1].last_t, 7.5);
        // ticks 2..=15, of which 10..=13 agree
        assert_eq!(a.pair_ticks, 14);
        assert_eq!(a.pairwise, Some(4.0 / 14.0));
        assert!(a.episodes.iter().all(|e| e.point == 1));
    }

    #[test]
    fn an_order_ends_at_the_agents_zone_entry() {
        // a enters at 5: its order holds at ticks 0..=4 only; what it logs
        // for the zone from inside does not count.
        let au = |b_from: u64| {
            audits(&[
                ("a", vec![line(0, 0, &["a", "b"]), line(6, 0, &["b", "a"])]),
                ("b", vec![line(b_from, 0, &["b", "a"])]),
            ])
        };
        let ev = [enter(5, "a", 0)];
        let a = measure(&au(5), &ev, 0.1);
        assert_eq!((a.pair_ticks, a.pairwise), (0, None));
        assert!(a.episodes.is_empty());
        let a = measure(&au(4), &ev, 0.1);
        assert_eq!((a.pair_ticks, a.pairwise), (1, Some(0.0)));
        assert_eq!(
            a.episodes
                .iter()
                .map(|e| (e.first_k, e.last_k))
                .collect::<Vec<_>>(),
            vec![(4, 4)]
        );
        // entering another zone ends nothing here
        let a = measure(&au(4), &[enter(2, "a", 3)], 0.1);
        assert_eq!(a.pair_ticks, 3, "ticks 4..=6, to the record's last");
    }

    #[test]
    fn done_and_a_lost_agent_end_its_orders() {
        let au = audits(&[
            ("a", vec![line(0, 0, &["a", "b"])]),
            ("b", vec![line(0, 0, &["a", "b"])]),
        ]);
        for kind in ["done", "agent_lost"] {
            let ev = [
                json!({"k": 3, "t": 0.3, "event": kind, "id": "b"}),
                enter(9, "a", 0),
            ];
            assert_eq!(measure(&au, &ev, 0.1).pair_ticks, 3, "{kind}");
        }
        // with no end at all, an order holds to the record's last tick
        let ev = [json!({"k": 7, "t": 0.7, "event": "deadlock"})];
        assert_eq!(measure(&au, &ev, 0.1).pair_ticks, 8);
    }

    #[test]
    fn a_group_is_judged_on_the_vehicles_every_order_names() {
        // c is in a's order only: restricted to {a, b} the two agree.
        let au = audits(&[
            ("a", vec![line(0, 0, &["c", "a", "b"])]),
            ("b", vec![line(0, 0, &["a", "b"])]),
        ]);
        let a = measure(&au, &[enter(4, "a", 0), enter(4, "b", 0)], 0.1);
        assert_eq!((a.group, a.groups), (Some(1.0), 4));
        assert_eq!(a.pairwise, Some(1.0));
        // restricted to {a, b} the two differ
        let au = audits(&[
            ("a", vec![line(0, 0, &["b", "c", "a"])]),
            ("b", vec![line(0, 0, &["a", "b", "d"])]),
        ]);
        let a = measure(&au, &[enter(4, "a", 0), enter(4, "b", 0)], 0.1);
        assert_eq!((a.group, a.groups), (Some(0.0), 4));
        assert_eq!(a.pairwise, Some(0.0));
        assert_eq!(a.episodes.len(), 1);
    }

    #[test]
    fn a_group_with_fewer_than_two_common_vehicles_is_not_judged() {
        // a, b and c have only a in common: no group; of the pairs, b's
        // order never names c, so only (a, b) and (a, c) are judged.
        let au = audits(&[
            ("a", vec![line(0, 0, &["a", "b", "c"])]),
            ("b", vec![line(0, 0, &["a", "b"])]),
            ("c", vec![line(0, 0, &["c", "a"])]),
        ]);
        let ev = [enter(5, "a", 0), enter(5, "b", 0), enter(5, "c", 0)];
        let a = measure(&au, &ev, 0.1);
        assert_eq!((a.group, a.groups), (None, 0));
        assert_eq!(a.pair_ticks, 10);
        assert_eq!(a.pairwise, Some(0.5));
        let pairs: Vec<(&str, &str)> = a
            .episodes
            .iter()
            .map(|e| (e.a.as_str(), e.b.as_str()))
            .collect();
        assert_eq!(pairs, vec![("a", "c")]);
    }

    #[test]
    fn an_agent_whose_order_never_names_the_other_is_no_pair() {
        let au = audits(&[
            ("a", vec![line(0, 0, &["a"])]),
            ("b", vec![line(0, 0, &["b", "a"])]),
        ]);
        let a = measure(&au, &[enter(5, "a", 0), enter(5, "b", 0)], 0.1);
        assert_eq!((a.pairwise, a.pair_ticks), (None, 0));
        assert_eq!((a.group, a.groups), (None, 0));
        assert!(a.episodes.is_empty());
    }

    #[test]
    fn of_two_lines_at_one_tick_the_later_holds() {
        let au = audits(&[
            ("a", vec![line(0, 0, &["b", "a"]), line(0, 0, &["a", "b"])]),
            ("b", vec![line(0, 0, &["a", "b"])]),
        ]);
        let a = measure(&au, &[enter(5, "a", 0), enter(5, "b", 0)], 0.1);
        assert_eq!((a.pairwise, a.pair_ticks), (Some(1.0), 5));
        assert!(a.episodes.is_empty());
        // file order, not sorted order: a line logged later in the file at
        // an earlier tick still holds from its own tick
        let au = audits(&[
            ("a", vec![line(3, 0, &["b", "a"]), line(0, 0, &["a", "b"])]),
            ("b", vec![line(0, 0, &["a", "b"])]),
        ]);
        let a = measure(&au, &[enter(5, "a", 0), enter(5, "b", 0)], 0.1);
        assert_eq!((a.pair_ticks, a.pairwise), (5, Some(3.0 / 5.0)));
    }

    #[test]
    fn lines_without_their_fields_are_skipped_and_counted() {
        let au = audits(&[
            (
                "a",
                vec![
                    line(0, 0, &["a", "b"]),
                    json!({"k": 1, "point": 0}),
                    json!({"k": "x", "point": 0, "order": ["b", "a"]}),
                    json!({"k": 1, "point": 0, "order": ["b", 7]}),
                    json!("not an object"),
                ],
            ),
            ("b", vec![line(0, 0, &["a", "b"])]),
        ]);
        let a = measure(&au, &[enter(5, "a", 0), enter(5, "b", 0)], 0.1);
        assert_eq!(a.skipped, 4);
        assert_eq!((a.pairwise, a.pair_ticks), (Some(1.0), 5));
    }

    #[test]
    fn zones_are_judged_apart() {
        let au = audits(&[
            ("a", vec![line(0, 0, &["a", "b"]), line(0, 1, &["b", "a"])]),
            ("b", vec![line(0, 0, &["a", "b"]), line(0, 1, &["a", "b"])]),
        ]);
        let ev = [
            enter(4, "a", 0),
            enter(4, "b", 0),
            enter(6, "a", 1),
            enter(6, "b", 1),
        ];
        let a = measure(&au, &ev, 0.1);
        assert_eq!(a.pair_ticks, 10);
        assert_eq!(a.pairwise, Some(0.4));
        assert_eq!(a.groups, 10);
        assert_eq!(a.episodes.len(), 1);
        assert_eq!((a.episodes[0].point, a.episodes[0].last_k), (1, 5));
    }
}
