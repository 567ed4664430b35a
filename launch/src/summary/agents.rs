//! The agents' own records: their decision audits (`agents/<id>.jsonl`),
//! their fault records, moved into `events.jsonl`, and their counts, summed
//! over the run (with the reservation managers' traffic).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use serde_json::{json, Value};

use super::lines::Head;
use super::read_jsonl;

/// An agent's decision audit, `agents/<id>.jsonl` (not its fault record;
/// a file: whatever else is at that path is not an audit).
pub(crate) fn is_audit(f: &Path) -> bool {
    f.is_file()
        && f.extension().is_some_and(|e| e == "jsonl")
        && f.file_stem()
            .and_then(|s| s.to_str())
            .is_some_and(|s| !s.contains('.'))
}

/// Every agent's decision audit in `agents_dir` (none when it is absent),
/// by vehicle id, in id order. A line that is not JSON is an error naming
/// the file.
pub(super) fn read_audits(agents_dir: &Path) -> Result<Vec<(String, Vec<Value>)>, String> {
    let Ok(rd) = std::fs::read_dir(agents_dir) else {
        return Ok(Vec::new());
    };
    let mut files: Vec<_> = rd
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|f| is_audit(f))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|f| {
            let me = f.file_stem().and_then(|s| s.to_str()).unwrap_or("");
            Ok((me.to_owned(), read_jsonl(&f)?))
        })
        .collect()
}

/// What the agents recorded besides their decisions: injected faults and
/// the shield's holds and releases (`agents/<id>.faults.jsonl`, moved into
/// `events.jsonl` in tick order) and
/// counts (`agents/<id>.counts.json`: rejected beacons by cause, ticks on
/// which the shield held the vehicle back).
#[derive(Debug, Default)]
pub struct AgentCounts {
    /// Rejected beacons by cause, over all agents.
    pub rejected: BTreeMap<String, u64>,
    /// Ticks on which a shield held a vehicle back, over all agents.
    pub shield_ticks: u64,
    /// Decisions that failed (a defect caught: the vehicle held instead),
    /// over all agents.
    pub decisions_failed: u64,
    /// Faults injected, over all agents.
    pub faults: u64,
    /// Beacon-key payloads the agents heard, over all agents.
    pub received: u64,
    /// Of those, the ones from cells the hearer did not watch (its block
    /// subscribers' other cells), over all agents.
    pub outside_cells: u64,
    /// Ticks the agents drove, over all agents.
    pub agent_ticks: u64,
    /// Each agent's peak resident memory (kB).
    pub peak_rss_kb: Vec<u64>,
    /// Each agent's resident anonymous memory at its end (kB): its own.
    pub rss_anon_kb: Vec<u64>,
    /// Each agent's proportional set size at its end (kB): its own plus
    /// its share of the pages all the run's processes map (the binary).
    pub pss_kb: Vec<u64>,
    /// Beacon subscriber (block) declarations, over all agents.
    pub declarations: u64,
    /// Each agent's most beacon subscribers (blocks) at once.
    pub peak_subscriptions: Vec<u64>,
    /// Each agent's most cells watched at once.
    pub peak_cells: Vec<u64>,
    /// Every tick's decision time (µs, from odometry to command), over all
    /// agents.
    pub decision_us: Vec<u32>,
    /// The same decisions' CPU time (µs) on the deciding thread, over all
    /// agents (empty where the agents could not read the clock).
    pub decision_cpu_us: Vec<u32>,
    /// The slowest decision: its time (µs), vehicle and tick.
    pub slowest_decision: Option<(u32, String, u64)>,
    /// What the agents (and the reservation managers) put on the bus, per
    /// key family: messages and payload bytes.
    pub sent: BTreeMap<String, (u64, u64)>,
    /// Under `--policy reservation`: the agents' requests, grants,
    /// rejections, missed grants and timeouts, summed.
    pub reservations: BTreeMap<String, u64>,
}

/// Adds a counts file's `sent` (per family: messages, bytes) to `into`.
fn add_sent(into: &mut BTreeMap<String, (u64, u64)>, counts: &Value) {
    if let Some(o) = counts.get("sent").and_then(Value::as_object) {
        for (family, t) in o {
            let tally = into.entry(family.clone()).or_default();
            tally.0 += t["messages"].as_u64().unwrap_or(0);
            tally.1 += t["bytes"].as_u64().unwrap_or(0);
        }
    }
}

/// Merges the agents' fault records into `events.jsonl` (once: the merged
/// files are removed) and sums their counts.
pub fn merge_agent_records(run_dir: &Path) -> Result<AgentCounts, String> {
    let dir = run_dir.join("agents");
    let mut out = AgentCounts::default();
    let Ok(rd) = std::fs::read_dir(&dir) else {
        return Ok(out);
    };
    let mut files: Vec<_> = rd.filter_map(Result::ok).map(|e| e.path()).collect();
    files.sort();
    // Every fault file's text, whole: its lines are merged by tick as
    // slices of it (a faulty run has hundreds of thousands of them).
    let mut fault_texts: Vec<(&Path, String)> = Vec::new();
    for f in &files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.ends_with(".faults.jsonl") {
            let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
            fault_texts.push((f, text));
        } else if name.ends_with(".counts.json") {
            let v: Value = serde_json::from_slice(
                &std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?,
            )
            .map_err(|e| format!("{}: {e}", f.display()))?;
            if let Some(o) = v.get("rejected").and_then(Value::as_object) {
                for (cause, n) in o {
                    *out.rejected.entry(cause.clone()).or_default() += n.as_u64().unwrap_or(0);
                }
            }
            // announcements (`--policy announce`) rejected, by cause
            if let Some(o) = v["announcements"]["rejected"].as_object() {
                for (cause, n) in o {
                    *out.rejected.entry(format!("announce:{cause}")).or_default() +=
                        n.as_u64().unwrap_or(0);
                }
            }
            add_sent(&mut out.sent, &v);
            if let Some(r) = v.get("reservations").and_then(Value::as_object) {
                for (what, n) in r {
                    if let Some(n) = n.as_u64() {
                        *out.reservations.entry(what.clone()).or_default() += n;
                    }
                }
            }
            let n = |k: &str| v.get(k).and_then(Value::as_u64);
            out.shield_ticks += n("shield_ticks").unwrap_or(0);
            out.decisions_failed += n("decisions_failed").unwrap_or(0);
            out.received += n("received").unwrap_or(0);
            out.outside_cells += n("outside_cells").unwrap_or(0);
            out.agent_ticks += n("ticks").unwrap_or(0);
            out.peak_rss_kb.extend(n("peak_rss_kb"));
            out.rss_anon_kb.extend(n("rss_anon_kb"));
            out.pss_kb.extend(n("pss_kb"));
            out.declarations += n("declarations").unwrap_or(0);
            out.peak_subscriptions.extend(n("peak_subscriptions"));
            out.peak_cells.extend(n("peak_cells"));
            let times = |key: &str, into: &mut Vec<u32>| {
                if let Some(a) = v.get(key).and_then(Value::as_array) {
                    into.extend(
                        a.iter()
                            .filter_map(Value::as_u64)
                            .map(|us| us.min(u32::MAX as u64) as u32),
                    );
                }
            };
            times("decision_us", &mut out.decision_us);
            times("decision_cpu_us", &mut out.decision_cpu_us);
            let slow = v.get("slowest_decision");
            let us = slow.and_then(|s| s.get("us")).and_then(Value::as_u64);
            let k = slow.and_then(|s| s.get("k")).and_then(Value::as_u64);
            if let (Some(us), Some(k)) = (us, k) {
                let us = us.min(u32::MAX as u64) as u32;
                if out
                    .slowest_decision
                    .as_ref()
                    .is_none_or(|(m, _, _)| us > *m)
                {
                    let id = name.trim_end_matches(".counts.json").to_string();
                    out.slowest_decision = Some((us, id, k));
                }
            }
        }
    }
    // the reservation managers' traffic (`managers/<j>.json`)
    if let Ok(rd) = std::fs::read_dir(run_dir.join("managers")) {
        let mut files: Vec<_> = rd.filter_map(Result::ok).map(|e| e.path()).collect();
        files.sort();
        for f in files
            .iter()
            .filter(|f| f.extension().is_some_and(|x| x == "json"))
        {
            let v: Value = serde_json::from_slice(
                &std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?,
            )
            .map_err(|e| format!("{}: {e}", f.display()))?;
            add_sent(&mut out.sent, &v);
        }
    }
    // (tick, line) of every fault record, each line as its agent wrote it
    let mut faults: Vec<(u64, &str)> = Vec::new();
    for (f, text) in &fault_texts {
        for (i, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let head =
                Head::of(line).map_err(|e| format!("{} line {}: {e}", f.display(), i + 1))?;
            out.faults += u64::from(head.is_any_fault());
            faults.push((head.tick().unwrap_or(0), line));
        }
    }
    if !faults.is_empty() {
        // stable: records of one tick stay in agent order
        faults.sort_by_key(|(k, _)| *k);
        let path = run_dir.join("events.jsonl");
        let failed = |e: std::io::Error| format!("{}: {e}", path.display());
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(failed)?;
        let mut w = std::io::BufWriter::new(file);
        for (_, line) in &faults {
            writeln!(w, "{line}").map_err(failed)?;
        }
        w.flush().map_err(failed)?;
    }
    for f in files.iter().filter(|f| {
        f.file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.ends_with(".faults.jsonl"))
    }) {
        std::fs::remove_file(f).map_err(|e| format!("{}: {e}", f.display()))?;
    }
    Ok(out)
}

/// The tail of the agents' decision times: `decision_ms_p50`, `_p99` and
/// `_max` over every tick of every agent, the same of their CPU time
/// (`decision_cpu_ms_…`), and the slowest decision's vehicle and tick
/// (nothing when no agent decided).
pub(super) fn decision_times(counts: &AgentCounts) -> Vec<(String, Value)> {
    if counts.decision_us.is_empty() {
        return Vec::new();
    }
    let mut out = Vec::new();
    for (name, times) in [
        ("decision_ms", &counts.decision_us),
        ("decision_cpu_ms", &counts.decision_cpu_us),
    ] {
        if times.is_empty() {
            continue;
        }
        let mut us = times.clone();
        us.sort_unstable();
        // nearest rank, in ms to the µs
        let ms = |q: f64| us[((us.len() - 1) as f64 * q).round() as usize] as f64 / 1000.0;
        out.push((format!("{name}_p50"), ms(0.5).into()));
        out.push((format!("{name}_p99"), ms(0.99).into()));
        out.push((format!("{name}_max"), ms(1.0).into()));
    }
    if let Some((_, id, k)) = &counts.slowest_decision {
        out.push((
            "slowest_decision".to_string(),
            json!({"vehicle": id, "k": k}),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_records_are_merged_by_tick_as_written_and_counted_once() {
        let run = std::env::temp_dir().join(format!("etq-merge-{}", std::process::id()));
        let agents = run.join("agents");
        std::fs::create_dir_all(&agents).unwrap();
        std::fs::write(
            run.join("events.jsonl"),
            "{\"event\":\"spawn\",\"k\":1,\"t\":0.1}\n",
        )
        .unwrap();
        // a's records at ticks 2 and 5, b's at 2, 3 and a shield hold at 4;
        // the float is kept as written (a JSON round trip would print 1.4)
        std::fs::write(
            agents.join("a.faults.jsonl"),
            "{\"event\":\"fault\",\"k\":2,\"receiver\":\"a1\"}\n{\"event\":\"fault\",\"k\":5,\"receiver\":\"a\",\"t\":1.4000000000000001}\n",
        )
        .unwrap();
        std::fs::write(
            agents.join("b.faults.jsonl"),
            "{\"event\":\"fault\",\"k\":2,\"receiver\":\"b1\"}\n\n{\"event\":\"fault\",\"k\":3,\"fault\":\"crash\",\"vehicle\":\"b\"}\n{\"event\":\"shield\",\"k\":4}\n",
        )
        .unwrap();
        let counts = merge_agent_records(&run).unwrap();
        assert_eq!(
            counts.faults, 4,
            "a crash is counted, the shield line merged only"
        );
        let text = std::fs::read_to_string(run.join("events.jsonl")).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                "{\"event\":\"spawn\",\"k\":1,\"t\":0.1}",
                "{\"event\":\"fault\",\"k\":2,\"receiver\":\"a1\"}",
                "{\"event\":\"fault\",\"k\":2,\"receiver\":\"b1\"}",
                "{\"event\":\"fault\",\"k\":3,\"fault\":\"crash\",\"vehicle\":\"b\"}",
                "{\"event\":\"shield\",\"k\":4}",
                "{\"event\":\"fault\",\"k\":5,\"receiver\":\"a\",\"t\":1.4000000000000001}",
            ]
        );
        assert!(!agents.join("a.faults.jsonl").exists());
        // once: a second merge finds nothing more to move
        assert_eq!(merge_agent_records(&run).unwrap().faults, 0);
        assert_eq!(
            std::fs::read_to_string(run.join("events.jsonl")).unwrap(),
            text
        );

        // a broken record is an error naming its file and line
        std::fs::write(agents.join("c.faults.jsonl"), "{\"k\":1}\n{\"k\":\n").unwrap();
        let e = merge_agent_records(&run).unwrap_err();
        assert!(e.contains("c.faults.jsonl line 2"), "{e}");
        std::fs::remove_dir_all(&run).unwrap();
    }
}
