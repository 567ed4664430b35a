//! What an agent writes to its run directory: a line per changed decision
//! in its audit (`agents/<id>.jsonl`), stamped lines in its faults log
//! (`agents/<id>.faults.jsonl`), and at the end its counts
//! (`agents/<id>.counts.json`).

use std::io::{self, Write};
use std::path::Path;
use std::sync::Mutex;

use etiquette_common::consensus::{Decision, Observed};
use serde_json::{json, Value};

use crate::announcements::Announcements;
use crate::bus::Sent;
use crate::reserve::Reserver;
use crate::sense::Sensor;
use crate::usage;

/// Writes one decision's line to the audit: decision `d` at conflict point
/// `point`, made on tick `k` (at `t`, s) from the snapshot of `k − 1` (at
/// `t0`, s, the time `d`'s plan is relative to); `runner_up_cost` is the
/// margin of it, `commit` whether this line claims the vehicle's commit
/// there, and `snapshot` gives the slack each coupled vehicle was given.
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_decision(
    audit: &mut impl Write,
    k: u64,
    t: f64,
    t0: f64,
    point: usize,
    d: &Decision,
    runner_up_cost: Option<f64>,
    commit: bool,
    snapshot: &[Observed],
) -> io::Result<()> {
    writeln!(
        audit,
        "{}",
        json!({
            "k": k, "t": t, "snapshot_k": k - 1, "point": point,
            "coupled": d.coupled, "order": d.order, "committed_prefix": d.committed,
            "cost": d.cost, "runner_up_cost": runner_up_cost,
            "me_committed": d.me_committed, "overdue": d.overdue, "commit": commit,
            "t_in": d.plan.t_in + t0, "t_out": d.plan.t_out + t0,
            // the slack it gave each coupled vehicle
            "slack": d.coupled.iter().map(|id| {
                snapshot.iter().find(|o| &o.id == id).map_or(0.0, |o| o.xi)
            }).collect::<Vec<f64>>(),
        })
    )
}

/// A snapshot as JSON, every field of every vehicle (floats to the bit:
/// serde_json writes the shortest text that reads back the same), so that
/// a failed decision can be replayed from its `decision_failed` line.
pub(crate) fn snapshot_json(snapshot: &[Observed]) -> Value {
    snapshot
        .iter()
        .map(|o| {
            json!({"id": o.id, "route": o.route, "s": o.s, "v": o.v, "entered_at": o.entered_at,
                   "ahead": o.ahead, "hazard": o.hazard, "xi": o.xi})
        })
        .collect()
}

/// Writes `lines` (faults heard, or a reserver's log) to the faults log,
/// each stamped with the tick `k` and its time `t` (s) unless it has a
/// tick of its own (the fault records, by `Channel::take_records`).
pub(crate) fn write_faults(
    out: &mut impl Write,
    k: u64,
    t: f64,
    lines: Vec<Value>,
) -> io::Result<()> {
    for mut f in lines {
        if f.get("k").is_none() {
            f["k"] = json!(k);
            f["t"] = json!(t);
        }
        writeln!(out, "{f}")?;
    }
    Ok(())
}

/// What the agent loop counted over a run, for its counts file.
#[derive(Debug)]
pub(crate) struct Counts {
    /// Ticks on which the shield held the vehicle back.
    pub shield_ticks: u64,
    /// Decisions that failed (panicked) and were taken as none.
    pub decisions_failed: u64,
    /// Ticks decided (odometry messages handled).
    pub ticks: u64,
    /// Beacon-block subscribers declared over the run.
    pub declarations: usize,
    /// The most beacon-block subscribers at once.
    pub peak_subscriptions: usize,
    /// The most beacon cells watched at once.
    pub peak_cells: usize,
    /// Each tick's decision time (µs), odometry in to command out: wall
    /// clock, and this thread's CPU time.
    pub decision_us: Vec<u32>,
    pub decision_cpu_us: Vec<u32>,
    /// The slowest decision: its tick and its wall time (µs).
    pub slowest: Option<(u64, u32)>,
    /// What it put on the bus, per key family.
    pub sent: Sent,
}

/// Writes the counts file at `path`: `counts`, the process's peak memory
/// and its memory at the end split into its own and the shared,
/// what `sensor` received, rejected, heard outside its cells' windows
/// (in flight while a subscription changed) and heard from cells it does
/// not watch (its blocks' other cells), and under `--policy announce` or
/// `--policy reservation` the same of the announcements or reservations.
pub(crate) fn write_counts(
    path: &Path,
    counts: &Counts,
    sensor: &Mutex<Sensor>,
    announced: Option<&Mutex<Announcements>>,
    reserver: Option<&Mutex<Reserver>>,
) -> io::Result<()> {
    let memory = usage::memory_now();
    let (rejected, received, unwatched, outside) = sensor
        .lock()
        .map(|sn| (sn.rejected.clone(), sn.received, sn.unwatched, sn.outside))
        .unwrap_or_default();
    let reservations = reserver.and_then(|rs| {
        rs.lock().ok().map(|rs| {
            let t = rs.tally;
            json!({"requests": t.requests, "grants": t.grants, "rejections": t.rejections,
                   "missed": t.missed, "timeouts": t.timeouts,
                   "received": rs.received, "rejected": rs.rejected})
        })
    });
    let announcements = announced.and_then(|an| {
        an.lock()
            .ok()
            .map(|an| json!({"received": an.received, "rejected": an.rejected}))
    });
    std::fs::write(
        path,
        json!({
            "rejected": rejected, "shield_ticks": counts.shield_ticks,
            "decisions_failed": counts.decisions_failed,
            "received": received, "unwatched": unwatched, "outside_cells": outside, "ticks": counts.ticks, "peak_rss_kb": usage::peak_rss_kb(),
            "rss_anon_kb": memory.rss_anon_kb, "rss_file_kb": memory.rss_file_kb, "pss_kb": memory.pss_kb,
            "declarations": counts.declarations, "peak_subscriptions": counts.peak_subscriptions,
            "peak_cells": counts.peak_cells,
            "decision_us": counts.decision_us,
            "decision_cpu_us": counts.decision_cpu_us,
            "slowest_decision": counts.slowest.map(|(k, us)| json!({"k": k, "us": us})),
            "sent": counts.sent.iter().map(|(f, (n, b))| ((*f).to_owned(), json!({"messages": n, "bytes": b})))
                .collect::<serde_json::Map<String, serde_json::Value>>(),
            "announcements": announcements,
            "reservations": reservations,
        })
        .to_string(),
    )
}
