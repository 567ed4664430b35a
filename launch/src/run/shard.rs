//! One run over several hosts: `etiquette run … --shard I/N --run-id ID
//! --connect <this host's router>`.
//!
//! Every shard's launcher reads the same scenario and seed and draws the
//! same demand and manifest (the run id is the key prefix). Shard `I` starts
//! the agents of the vehicles whose entry lane is its own
//! ([`etiquette_common::run::RunRoad::shards_of_routes`]); shard 0 also runs
//! the world. The routers of the hosts are linked to each other (`etiquette
//! router --connect`), so every process hears the others as on one host,
//! and a lockstep run is the same run. When the world has released its
//! vehicles, each other shard sends its agents' record files to shard 0
//! (`record/<I>/<file>`, then `part/<I>`); shard 0 writes them beside its
//! own and merges the whole record. A shard whose record does not arrive
//! is named: the run is judged on what arrived and exits as a process
//! failure.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use etiquette_common::keys::{Family, Keys};
use tokio::sync::mpsc;
use zenoh::qos::CongestionControl;

/// This launcher's part of a sharded run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// `I`, from 0.
    pub index: usize,
    /// `N`.
    pub count: usize,
}

impl Shard {
    /// `I/N` with `0 ≤ I < N`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected I/N, as 0/3"))?;
        let (index, count) = match (i.trim().parse::<usize>(), n.trim().parse::<usize>()) {
            (Ok(i), Ok(n)) if i < n => (i, n),
            _ => return Err(format!("{s:?}: expected I/N with 0 ≤ I < N, as 0/3")),
        };
        Ok(Self { index, count })
    }

    /// Shard 0 runs the world and merges the record.
    pub fn runs_the_world(&self) -> bool {
        self.index == 0
    }
}

/// Sends this shard's agents' record (every file of `agents/`) to shard 0,
/// then its word that the record is complete; returns the files sent.
/// Blocking congestion control: a record is never dropped for a full queue.
pub async fn send_record(
    session: &zenoh::Session,
    keys: &Keys,
    shard: usize,
    run_dir: &Path,
) -> Result<usize, String> {
    let dir = run_dir.join("agents");
    let mut files = Vec::new();
    if let Ok(rd) = std::fs::read_dir(&dir) {
        for e in rd.flatten() {
            if let Some(name) = e.file_name().to_str() {
                files.push(name.to_owned());
            }
        }
    }
    files.sort();
    for name in &files {
        let path = dir.join(name);
        let bytes =
            std::fs::read(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        session
            .put(keys.record(shard, name), bytes)
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| format!("zenoh: sending {}: {e}", path.display()))?;
    }
    let word = serde_json::json!({ "files": files.len() }).to_string();
    session
        .put(keys.part(shard), word)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| format!("zenoh: {e}"))?;
    Ok(files.len())
}

/// Shard 0's word to the others that the world has ended: their agents are
/// reaped and their records sent.
pub async fn say_over(session: &zenoh::Session, keys: &Keys) -> Result<(), String> {
    session
        .put(keys.over(), Vec::<u8>::new())
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| format!("zenoh: telling the other shards the run is over: {e}"))
}

/// What shard 0 hears of the other shards' records.
enum Heard {
    File(usize, String, Vec<u8>),
    Done(usize, usize),
}

/// Shard 0's collector of the other shards' records, declared when the
/// run starts (before any shard can send).
pub struct Collector {
    rx: mpsc::UnboundedReceiver<Heard>,
    _files: zenoh::pubsub::Subscriber<()>,
    _parts: zenoh::pubsub::Subscriber<()>,
    agents_dir: PathBuf,
}

impl std::fmt::Debug for Collector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Collector")
            .field("agents_dir", &self.agents_dir)
            .finish()
    }
}

impl Collector {
    /// Subscribes to every shard's record files and words.
    pub async fn new(
        session: &zenoh::Session,
        keys: &Keys,
        run_dir: &Path,
    ) -> Result<Self, String> {
        let (tx, rx) = mpsc::unbounded_channel();
        let (k1, k2) = (keys.clone(), keys.clone());
        let t1 = tx.clone();
        let files = session
            .declare_subscriber(keys.record_all())
            .callback(move |s| {
                if let Some(Family::Record(shard, file)) = k1.family(s.key_expr().as_str()) {
                    let _ = t1.send(Heard::File(shard, file, s.payload().to_bytes().to_vec()));
                }
            })
            .await
            .map_err(|e| format!("zenoh: {e}"))?;
        let parts = session
            .declare_subscriber(keys.part_all())
            .callback(move |s| {
                let Some(Family::Part(shard)) = k2.family(s.key_expr().as_str()) else {
                    return;
                };
                let files = serde_json::from_slice::<serde_json::Value>(&s.payload().to_bytes())
                    .ok()
                    .and_then(|v| v["files"].as_u64());
                if let Some(n) = files {
                    let _ = tx.send(Heard::Done(shard, n as usize));
                }
            })
            .await
            .map_err(|e| format!("zenoh: {e}"))?;
        Ok(Self {
            rx,
            _files: files,
            _parts: parts,
            agents_dir: run_dir.join("agents"),
        })
    }

    /// Writes the files of shards `1..count` into `agents/` as they come,
    /// until each has said its record is complete or `wait` has passed;
    /// the shards whose record is missing or short, each with why.
    pub async fn collect(&mut self, count: usize, wait: Duration) -> Vec<String> {
        let mut got: BTreeMap<usize, usize> = BTreeMap::new();
        let mut done: BTreeMap<usize, usize> = BTreeMap::new();
        let mut problems = Vec::new();
        let deadline = tokio::time::Instant::now() + wait;
        let complete = |got: &BTreeMap<usize, usize>, done: &BTreeMap<usize, usize>| {
            (1..count).all(|i| {
                done.get(&i)
                    .is_some_and(|&n| got.get(&i).copied().unwrap_or(0) >= n)
            })
        };
        while !complete(&got, &done) {
            match tokio::time::timeout_at(deadline, self.rx.recv()).await {
                Ok(Some(Heard::File(shard, file, bytes))) if (1..count).contains(&shard) => {
                    let path = self.agents_dir.join(&file);
                    let written = std::fs::create_dir_all(&self.agents_dir)
                        .and_then(|()| std::fs::write(&path, bytes));
                    match written {
                        Ok(()) => *got.entry(shard).or_default() += 1,
                        Err(e) => problems.push(format!(
                            "shard {shard}'s {file}: cannot write {}: {e}",
                            path.display()
                        )),
                    }
                }
                Ok(Some(Heard::Done(shard, n))) if (1..count).contains(&shard) => {
                    done.insert(shard, n);
                }
                Ok(Some(_)) => {}
                Ok(None) | Err(_) => break,
            }
        }
        for i in 1..count {
            let n = got.get(&i).copied().unwrap_or(0);
            match done.get(&i) {
                Some(&want) if n >= want => {}
                Some(&want) => problems.push(format!(
                    "shard {i}/{count}'s record is short: {n} of its {want} files arrived"
                )),
                None => problems.push(format!(
                    "shard {i}/{count}'s record never arrived within {:.0} s ({n} files): its agents' audits are missing",
                    wait.as_secs_f64()
                )),
            }
        }
        problems
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shard_is_i_of_n() {
        assert_eq!(Shard::parse("2/3"), Ok(Shard { index: 2, count: 3 }));
        for bad in ["3/3", "1", "a/3", "-1/3", "0/0", ""] {
            assert!(Shard::parse(bad).is_err(), "{bad:?}");
        }
    }
}
