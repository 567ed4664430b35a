//! Merging a run's record into `summary.json`.
//!
//! - `agents`: the agents' own records (audits, fault records, counts),
//!   merged and summed.
//! - `delays`: each vehicle's delay against its free pace, and the
//!   delays per route and per driver class.
//! - `lines`: `events.jsonl` read line by line, its per-message fault
//!   records skipped unbuilt.
//!
//! This module holds the [`Summary`] and [`summarize`], which merges the
//! world's report, its events and the agents' records into it.

use std::collections::BTreeMap;
use std::path::Path;

use etiquette_common::run::{Manifest, RunRoad};
use serde::Serialize;
use serde_json::{json, Value};

mod agents;
mod delays;
mod lines;

pub(crate) use agents::is_audit;
use agents::{decision_times, read_audits};
pub use agents::{merge_agent_records, AgentCounts};
use delays::{delay_groups, mean, p95_of};
pub use delays::{free_pace_delays, route_delays, DelayGroup};
pub(crate) use lines::kept_lines;

/// The run's summary. Field names are part of the interface.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Vehicles in the drawn demand.
    pub vehicles: usize,
    /// Vehicles that left the network.
    pub completed: usize,
    /// Pair-ticks closer than ε.
    pub violations: u64,
    /// Minimum footprint distance seen (m).
    pub min_separation_m: Option<f64>,
    /// Fraction of commit decisions (one per vehicle and conflict zone)
    /// that agreed with every other agent's at that zone and with the
    /// realized crossing order there; `null` when none was made.
    pub commit_agreement: Option<f64>,
    /// Commit decisions judged.
    pub decisions: usize,
    /// Agreeing pair-ticks over all pair-ticks ([`crate::agreement`]);
    /// `null` when no two agents ever held orders naming each other.
    pub pairwise_agreement: Option<f64>,
    /// Pair-ticks judged.
    pub pair_ticks: u64,
    /// Agreeing (tick, zone) groups over all groups; `null` when none.
    /// The groups judged are `groups` in `summary.json`, and audit lines
    /// the measure skipped for lacking a field are `audit_lines_skipped`
    /// (absent when none); both go into [`Summary::extra`].
    pub group_agreement: Option<f64>,
    /// Every disagreement episode.
    pub disagreement_episodes: Vec<crate::agreement::Episode>,
    /// Under `--policy reservation`: the vehicle-ticks on which a vehicle
    /// and its manager held the same grant, over those on which either held
    /// one ([`crate::agreement::measure_grants`]); `null` when none was
    /// judged (every other policy). The disagreeing ticks by kind are
    /// `grant_disagreement` in [`Summary::extra`].
    pub grant_agreement: Option<f64>,
    /// Vehicle-ticks judged for `grant_agreement`.
    pub grant_ticks: u64,
    /// How the run ended ([`crate::outcome`]).
    pub outcome: crate::outcome::Outcome,
    /// Vehicles that left the network, per hour of simulated time.
    pub throughput_veh_h: f64,
    /// Delay (s) at the end of the route against the vehicle's free pace
    /// over the whole route from its arrival, queueing outside the arm
    /// included; over the vehicles that left the network.
    pub mean_delay_s: f64,
    /// 95th percentile of the delay (s).
    pub p95_delay_s: f64,
    /// Largest delay (s).
    pub max_delay_s: f64,
    /// The delays per route and per driver class.
    pub delay_groups: Vec<DelayGroup>,
    /// Mean run length of consecutive same-approach crossings (same class:
    /// same file into the point), over all conflict zones.
    pub mean_batch_length: f64,
    /// Per conflict zone: crossings, batches, agreement.
    pub points: Vec<PointSummary>,
    /// Standstills of [`etiquette_world::DEADLOCK_S`] or more (vehicles in
    /// the network, none moving): each a `deadlock` event.
    pub deadlocks: u64,
    /// Longest standstill (s).
    pub longest_standstill_s: f64,
    /// Wall-clock seconds of the run.
    pub wall_s: f64,
    /// Simulated seconds.
    pub sim_s: f64,
    /// The seed.
    pub seed: u64,
    /// `least-action`, `fcfs`, `announce` or `reservation`.
    pub policy: Value,
    /// `lockstep` or `realtime`.
    pub mode: Value,
    /// Vehicles whose agent was lost.
    pub lost: Vec<String>,
    /// Of the `lost`, those whose agent never declared its liveliness token
    /// (`world.json`): they entered the network lost.
    pub never_up: Vec<String>,
    /// Vehicles that did not complete because a lost vehicle stopped ahead
    /// of them on their route (it stays there, an obstacle).
    pub blocked: Vec<String>,
    /// Ticks on which an agent was unresponsive.
    pub unresponsive_ticks: u64,
    /// Rejected messages by cause.
    pub rejected_messages: BTreeMap<String, u64>,
    /// Of the `deadlocks`, those made only of lost vehicles and vehicles
    /// stopped behind one (`world.json`).
    pub deadlocks_behind_lost: u64,
    /// Longest time (s) with vehicles driven by their agents in the network
    /// and none leaving (`world.json`).
    pub longest_no_progress_s: f64,
    /// When the last vehicle left (s); `null` if none did.
    pub last_done_s: Option<f64>,
    /// Vehicles still queued outside the network when the run ended.
    pub queued_outside_at_end: usize,
    /// Most vehicles queued outside the network at once.
    pub peak_queued_outside: usize,
    /// Vehicles still in the network (driven or lost) when the run ended.
    pub in_network_at_end: usize,
    /// Most vehicles in the network at once (`world.json`).
    pub peak_in_network: usize,
    /// Most agent processes up at once for vehicles still queued outside
    /// the network: at most `AGENTS_QUEUED_PER_LANE` per entry lane, however
    /// long the queue (set by the launcher).
    pub peak_agents_queued: usize,
    /// Why each lost vehicle was lost (set by the launcher, which saw its
    /// agent end): `injected crash (SIGKILL) at 20.0 s`, `exited with signal: 9
    /// (SIGKILL)`, ...
    pub lost_causes: BTreeMap<String, String>,
    /// What the agents put on the wire, per key family (`cell`, `cmd`,
    /// `announce`, ...), per vehicle per second of driving: the control
    /// policies' price in messages and payload bytes.
    pub wire_per_vehicle_s: BTreeMap<String, WireRate>,
    /// Anything else the launcher measured.
    #[serde(flatten)]
    pub extra: BTreeMap<String, Value>,
}

/// Traffic of one key family, per vehicle per second of driving.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WireRate {
    /// Messages.
    pub messages: f64,
    /// Payload bytes (zenoh adds its framing and the key to each).
    pub bytes: f64,
}

impl Summary {
    /// Messages and bytes per vehicle per second of the families that
    /// carry decisions (`announce`; `request` and `reply`): zero under the
    /// default policies. (A manager's `ready` is the lockstep's
    /// bookkeeping, as the clock is, and is not counted here.)
    pub fn decision_traffic(&self) -> WireRate {
        let mut r = WireRate {
            messages: 0.0,
            bytes: 0.0,
        };
        for (family, w) in &self.wire_per_vehicle_s {
            if DECISION_FAMILIES.contains(&family.as_str()) {
                r.messages += w.messages;
                r.bytes += w.bytes;
            }
        }
        r
    }
}

/// The key families that carry decisions, only under a control policy.
pub const DECISION_FAMILIES: [&str; 3] = ["announce", "request", "reply"];

/// One conflict zone's share of the summary.
#[derive(Debug, Clone, Serialize)]
pub struct PointSummary {
    /// Index of the zone (the `point` of its events and audits).
    pub point: usize,
    /// Where it is (m).
    pub x: f64,
    /// Where it is (m).
    pub y: f64,
    /// Whether paths join there.
    pub merge: bool,
    /// Vehicles that entered it.
    pub crossings: usize,
    /// Mean run length of consecutive crossings from the same class.
    pub mean_batch_length: f64,
    /// Agreement of the commit decisions made there; `null` if none.
    pub commit_agreement: Option<f64>,
    /// Commit decisions made there.
    pub decisions: usize,
}

fn read_jsonl(path: &Path) -> Result<Vec<Value>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).map_err(|e| format!("{}: {e}", path.display())))
        .collect()
}

/// The strings of a JSON array (none if it is not one).
/// Each reservation manager's book (`managers/<j>.jsonl`), by junction;
/// none when the run had no manager.
fn read_manager_books(run_dir: &Path) -> Result<Vec<(usize, Vec<Value>)>, String> {
    let Ok(rd) = std::fs::read_dir(run_dir.join("managers")) else {
        return Ok(Vec::new());
    };
    let mut books = Vec::new();
    for path in rd.filter_map(Result::ok).map(|e| e.path()) {
        let junction = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_suffix(".jsonl"))
            .and_then(|j| j.parse::<usize>().ok());
        if let Some(j) = junction {
            books.push((j, read_jsonl(&path)?));
        }
    }
    books.sort_by_key(|(j, _)| *j);
    Ok(books)
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

/// The median (the upper one of an even count) and the largest of `v`;
/// `None` when empty.
fn median_and_max(v: &[u64]) -> Option<(u64, u64)> {
    let mut v = v.to_vec();
    v.sort_unstable();
    Some((*v.get(v.len() / 2)?, *v.last()?))
}

/// Merges the world's report, its events and the agents' audits.
pub fn summarize(
    run_dir: &Path,
    m: &Manifest,
    wall_s: f64,
    extra: BTreeMap<String, Value>,
) -> Result<Summary, String> {
    let world: Value = serde_json::from_slice(
        &std::fs::read(run_dir.join("world.json")).map_err(|e| format!("world.json: {e}"))?,
    )
    .map_err(|e| format!("world.json: {e}"))?;
    let counts = merge_agent_records(run_dir)?;
    // the fault records were counted as they were merged (`counts.faults`)
    let events = lines::read_events(&run_dir.join("events.jsonl"))?;
    let road = RunRoad::new(&m.scenario)?;
    let str_of = |v: &Value, k: &str| v.get(k).and_then(Value::as_str).unwrap_or("").to_owned();
    let num = |v: &Value, k: &str| v.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);

    // Realized entries per point: (t, id, route).
    let mut entries: BTreeMap<u64, Vec<(f64, String, u64)>> = BTreeMap::new();
    let mut done: BTreeMap<String, f64> = BTreeMap::new();
    for e in &events {
        match e.get("event").and_then(Value::as_str) {
            Some("enter_zone") => entries
                .entry(e["point"].as_u64().unwrap_or(0))
                .or_default()
                .push((
                    num(e, "t"),
                    str_of(e, "id"),
                    e["route"].as_u64().unwrap_or(0),
                )),
            Some("done") => {
                done.insert(str_of(e, "id"), num(e, "t"));
            }
            _ => {}
        }
    }
    let per_vehicle = route_delays(m, &road, &done);
    let mut delays: Vec<f64> = per_vehicle.iter().map(|&(_, d)| d).collect();
    delays.sort_by(f64::total_cmp);
    let p95 = p95_of(&delays);
    // the same per route, and per driver class (the record's
    // `drivers.json`, absent from runs older than it)
    let classes: BTreeMap<String, String> = std::fs::read(run_dir.join("drivers.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
        .and_then(|v| v["drivers"].as_array().cloned())
        .unwrap_or_default()
        .iter()
        .map(|d| (str_of(d, "id"), str_of(d, "class")))
        .collect();
    let delay_groups = delay_groups(&per_vehicle, &classes);
    // Batches: runs of consecutive same-class crossings at each point.
    let class_of = |pt: u64, route: u64| {
        road.points
            .get(pt as usize)
            .and_then(|z| z.member(route as usize))
            .map_or(route as usize, |mb| mb.class)
    };
    let (mut crossings, mut runs) = (0usize, 0usize);
    let mut per_point: BTreeMap<u64, (usize, usize)> = BTreeMap::new();
    let mut enter_t: BTreeMap<(String, u64), f64> = BTreeMap::new();
    for (&pt, list) in entries.iter_mut() {
        list.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
        let mut last: Option<usize> = None;
        let here = per_point.entry(pt).or_default();
        for (t, id, r) in list.iter() {
            let c = class_of(pt, *r);
            crossings += 1;
            here.0 += 1;
            if last != Some(c) {
                runs += 1;
                here.1 += 1;
            }
            last = Some(c);
            enter_t.insert((id.clone(), pt), *t);
        }
    }
    // Agreement of commit decisions: each vehicle's first commit at each
    // point.
    let audits = read_audits(&run_dir.join("agents"))?;
    let mut decisions: Vec<(String, u64, Vec<String>)> = Vec::new();
    for (me, lines) in &audits {
        let mut seen = std::collections::BTreeSet::new();
        for line in lines {
            let pt = line.get("point").and_then(Value::as_u64).unwrap_or(0);
            if line.get("commit").and_then(Value::as_bool) == Some(true) && seen.insert(pt) {
                decisions.push((me.clone(), pt, strings(&line["order"])));
            }
        }
    }
    let per_tick = crate::agreement::measure(&audits, &events, m.scenario.params.tick_s);
    let grants = crate::agreement::measure_grants(&read_manager_books(run_dir)?, &events);
    let pos = |o: &[String], id: &str| o.iter().position(|x| x == id);
    let agrees = |(me, pt, order): &(String, u64, Vec<String>)| {
        let Some(pm) = pos(order, me) else {
            return false;
        };
        order
            .iter()
            .enumerate()
            .filter(|(_, x)| *x != me)
            .all(|(px, x)| {
                let before = px < pm;
                let realized = match (
                    enter_t.get(&(x.clone(), *pt)),
                    enter_t.get(&(me.clone(), *pt)),
                ) {
                    (Some(tx), Some(tm)) => (tx < tm) == before,
                    _ => true,
                };
                // A commit claims its owner's place relative to the
                // others; it says nothing binding about two others.
                let others = decisions
                    .iter()
                    .filter(|(owner, p2, _)| owner == x && p2 == pt)
                    .all(|(_, _, o2)| match (pos(o2, x), pos(o2, me)) {
                        (Some(a), Some(b)) => (a < b) == before,
                        _ => true,
                    });
                realized && others
            })
    };
    let verdicts: Vec<(u64, bool)> = decisions.iter().map(|d| (d.1, agrees(d))).collect();
    let agreeing = verdicts.iter().filter(|v| v.1).count();
    let points: Vec<PointSummary> = road
        .points
        .iter()
        .enumerate()
        .map(|(i, z)| {
            let (n, r) = per_point.get(&(i as u64)).copied().unwrap_or((0, 0));
            let mine: Vec<bool> = verdicts
                .iter()
                .filter(|v| v.0 == i as u64)
                .map(|v| v.1)
                .collect();
            PointSummary {
                point: i,
                x: (z.x * 100.0).round() / 100.0,
                y: (z.y * 100.0).round() / 100.0,
                merge: z.merge,
                crossings: n,
                mean_batch_length: if r > 0 { n as f64 / r as f64 } else { 0.0 },
                commit_agreement: (!mine.is_empty())
                    .then(|| mine.iter().filter(|&&a| a).count() as f64 / mine.len() as f64),
                decisions: mine.len(),
            }
        })
        .collect();
    let sim_s = num(&world, "sim_s");
    let lost = strings(&world["lost"]);
    let blocked: Vec<String> = m
        .demand
        .iter()
        .filter(|a| !done.contains_key(a.id.as_str()) && !lost.iter().any(|l| l == a.id.as_str()))
        .filter(|a| {
            m.demand.iter().any(|l| {
                lost.iter().any(|x| x == l.id.as_str())
                    && !done.contains_key(l.id.as_str())
                    && l.route_index == a.route_index
                    && l.time_s < a.time_s
            })
        })
        .map(|a| a.id.to_string())
        .collect();
    let mut extra = extra;
    extra.insert("groups".into(), per_tick.groups.into());
    if per_tick.skipped > 0 {
        extra.insert("audit_lines_skipped".into(), per_tick.skipped.into());
    }
    if grants.ticks > 0 {
        extra.insert(
            "grant_disagreement".into(),
            json!({"unbooked_grant_ticks": grants.unbooked_grant_ticks,
                   "unknown_booking_ticks": grants.unknown_booking_ticks}),
        );
    }
    if grants.skipped > 0 {
        extra.insert("manager_lines_skipped".into(), grants.skipped.into());
    }
    extra.insert("faults_injected".into(), counts.faults.into());
    extra.insert("shield_ticks".into(), counts.shield_ticks.into());
    extra.insert("decisions_failed".into(), counts.decisions_failed.into());
    if counts.agent_ticks > 0 {
        let per_tick = counts.received as f64 / counts.agent_ticks as f64;
        extra.insert(
            "beacons_per_agent_tick".into(),
            ((per_tick * 100.0).round() / 100.0).into(),
        );
        // of which from cells the hearer does not watch (its blocks' others)
        let outside = counts.outside_cells as f64 / counts.agent_ticks as f64;
        extra.insert(
            "beacons_outside_cells_per_agent_tick".into(),
            ((outside * 100.0).round() / 100.0).into(),
        );
    }
    extra.extend(decision_times(&counts));
    // the world's tick, phase by phase (ms per tick)
    if let Some(phases) = world
        .get("tick_ms")
        .filter(|v| v.as_object().is_some_and(|o| !o.is_empty()))
    {
        extra.insert("world_tick_ms".into(), phases.clone());
    }
    // agent memory (MB): the peak resident set, which counts the binary's
    // code each process maps from the one file; and at the end its own
    // (anonymous) part and its proportional share of the shared pages
    for (name, kb) in [
        ("agent_peak_rss_mb", &counts.peak_rss_kb),
        ("agent_rss_anon_mb", &counts.rss_anon_kb),
        ("agent_pss_mb", &counts.pss_kb),
    ] {
        if let Some((median, max)) = median_and_max(kb) {
            let mb = |kb: u64| (kb as f64 / 1024.0 * 10.0).round() / 10.0;
            extra.insert(format!("{name}_max"), mb(max).into());
            extra.insert(format!("{name}_median"), mb(median).into());
        }
    }
    // what the agents listened to: block subscribers and cells watched at
    // once (each agent's peak), and declarations per agent per simulated
    // second
    if let Some((median, max)) = median_and_max(&counts.peak_subscriptions) {
        extra.insert("subscriptions_per_agent_max".into(), max.into());
        extra.insert("subscriptions_per_agent_median".into(), median.into());
    }
    if let Some((median, max)) = median_and_max(&counts.peak_cells) {
        extra.insert("cells_per_agent_max".into(), max.into());
        extra.insert("cells_per_agent_median".into(), median.into());
    }
    let agent_s = counts.agent_ticks as f64 * m.scenario.params.tick_s;
    if agent_s > 0.0 {
        let rate = counts.declarations as f64 / agent_s;
        extra.insert(
            "declarations_per_agent_s".into(),
            ((rate * 1000.0).round() / 1000.0).into(),
        );
    }
    if !counts.reservations.is_empty() {
        let n = |k: &str| counts.reservations.get(k).copied().unwrap_or(0);
        let kept = (n("grants") > 0)
            .then(|| 1.0 - n("missed") as f64 / n("grants") as f64)
            .map(|x| (x * 10_000.0).round() / 10_000.0);
        let mut r = json!(counts.reservations);
        r["grants_kept"] = json!(kept);
        extra.insert("reservations".into(), r);
    }
    if let Some(lost) = world
        .get("managers_lost")
        .filter(|v| v.as_array().is_some_and(|a| !a.is_empty()))
    {
        extra.insert("managers_lost".into(), lost.clone());
    }
    let round3 = |x: f64| (x * 1000.0).round() / 1000.0;
    let wire_per_vehicle_s = if agent_s > 0.0 {
        counts
            .sent
            .iter()
            .map(|(family, &(n, bytes))| {
                let rate = WireRate {
                    messages: round3(n as f64 / agent_s),
                    bytes: round3(bytes as f64 / agent_s),
                };
                (family.clone(), rate)
            })
            .collect()
    } else {
        BTreeMap::new()
    };
    let mut rejected: BTreeMap<String, u64> = world
        .get("rejected_messages")
        .and_then(Value::as_object)
        .map(|o| {
            o.iter()
                .map(|(k, v)| (k.clone(), v.as_u64().unwrap_or(0)))
                .collect()
        })
        .unwrap_or_default();
    for (cause, n) in counts.rejected {
        *rejected.entry(cause).or_default() += n;
    }
    Ok(Summary {
        vehicles: m.demand.len(),
        completed: world["completed"].as_u64().unwrap_or(0) as usize,
        violations: world["violations"].as_u64().unwrap_or(0),
        min_separation_m: world["min_separation_m"].as_f64(),
        commit_agreement: (!decisions.is_empty()).then(|| agreeing as f64 / decisions.len() as f64),
        decisions: decisions.len(),
        pairwise_agreement: per_tick.pairwise,
        pair_ticks: per_tick.pair_ticks,
        group_agreement: per_tick.group,
        disagreement_episodes: per_tick.episodes,
        grant_agreement: grants.share,
        grant_ticks: grants.ticks,
        outcome: crate::outcome::Outcome::Ok,
        throughput_veh_h: if sim_s > 0.0 {
            done.len() as f64 / sim_s * 3600.0
        } else {
            0.0
        },
        mean_delay_s: mean(&delays),
        p95_delay_s: p95,
        max_delay_s: delays.last().copied().unwrap_or(0.0),
        delay_groups,
        mean_batch_length: if runs > 0 {
            crossings as f64 / runs as f64
        } else {
            0.0
        },
        points,
        deadlocks: world["deadlocks"].as_u64().unwrap_or(0),
        longest_standstill_s: world["longest_standstill_s"].as_f64().unwrap_or(0.0),
        wall_s,
        sim_s,
        seed: m.seed,
        policy: serde_json::to_value(m.policy).unwrap_or(Value::Null),
        mode: serde_json::to_value(m.mode).unwrap_or(Value::Null),
        lost,
        never_up: world["never_up"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(str::to_owned))
                    .collect()
            })
            .unwrap_or_default(),
        blocked,
        unresponsive_ticks: world["unresponsive"].as_u64().unwrap_or(0),
        rejected_messages: rejected,
        deadlocks_behind_lost: world["deadlocks_behind_lost"].as_u64().unwrap_or(0),
        longest_no_progress_s: world["longest_no_progress_s"].as_f64().unwrap_or(0.0),
        last_done_s: world["last_done_s"].as_f64(),
        queued_outside_at_end: world["queued_outside_at_end"].as_u64().unwrap_or(0) as usize,
        peak_queued_outside: world["peak_queued_outside"].as_u64().unwrap_or(0) as usize,
        in_network_at_end: world["in_network_at_end"].as_u64().unwrap_or(0) as usize,
        peak_in_network: world["peak_in_network"].as_u64().unwrap_or(0) as usize,
        peak_agents_queued: 0,
        lost_causes: BTreeMap::new(),
        wire_per_vehicle_s,
        extra,
    })
}
