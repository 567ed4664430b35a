//! The launcher's children: started with their credential, killed and
//! reaped; and the launcher's own CPU time.

use std::path::Path;
use std::process::Stdio;

use tokio::process::{Child, Command};

use super::RunError;
use crate::security::Credential;

/// The zenoh runtime of every child: one app worker, every other zenoh
/// pool handed over to it — 2 threads of zenoh's per client instead of 6
/// (DESIGN.md, "Zenoh across hosts and at scale"). A `ZENOH_RUNTIME` in the
/// launcher's environment is passed on unchanged instead.
pub const CHILD_ZENOH_RUNTIME: &str =
    "(app: (worker_threads: 1), rx: (handover: app), tx: (handover: app), acc: (handover: app), net: (handover: app))";

fn zenoh_runtime() -> String {
    std::env::var("ZENOH_RUNTIME").unwrap_or_else(|_| CHILD_ZENOH_RUNTIME.to_owned())
}

/// Starts a child with its credential, if any, in its environment: never
/// on its command line, which other users can read.
pub(super) fn spawn_child(
    exe: &Path,
    args: &[String],
    log: &Path,
    credential: Option<&Credential>,
) -> Result<Child, RunError> {
    let log_file =
        std::fs::File::create(log).map_err(|e| format!("cannot create {}: {e}", log.display()))?;
    let mut command = Command::new(exe);
    if let Some(c) = credential {
        command.envs(c.env());
    }
    command
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::from(log_file))
        .env("ZENOH_RUNTIME", zenoh_runtime())
        .kill_on_drop(true)
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))
}

/// Waits for the world; forever on a shard without one.
pub(super) async fn wait_world(
    world: &mut Option<Child>,
) -> std::io::Result<std::process::ExitStatus> {
    match world {
        Some(w) => w.wait().await,
        None => std::future::pending().await,
    }
}

/// Kills and reaps the world, if this launcher runs it.
pub(super) async fn stop_world(world: &mut Option<Child>) {
    if let Some(w) = world {
        let _ = w.start_kill();
        let _ = w.wait().await;
    }
}

/// Kills and reaps every child still running.
pub(super) async fn kill_all(children: &mut Vec<(String, Child)>) {
    for (_, c) in children.iter_mut() {
        let _ = c.start_kill();
    }
    for (_, c) in children.iter_mut() {
        let _ = c.wait().await;
    }
    children.clear();
}

/// The `agent_died` event of an agent that ended on its own at simulated
/// time `t` (the launcher's latest clock tick).
pub(super) fn died_event(t: f64, tick_s: f64, id: &str, cause: &str) -> serde_json::Value {
    let k = (t / tick_s).round() as u64;
    serde_json::json!({"k": k, "t": t, "event": "agent_died", "id": id, "cause": cause})
}

/// This process's CPU time so far (s, user and system), from
/// `/proc/self/stat` (fields 14 and 15, in the kernel's fixed user-space
/// tick of 1/100 s); `None` where that does not exist.
pub(super) fn own_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // the command name, in parentheses, may hold spaces: count from after it
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i)?.parse::<u64>().ok();
    Some((ticks(11)? + ticks(12)?) as f64 / 100.0)
}

/// Ends the reservation managers (`--policy reservation`) once the world
/// has and the launcher has said so (`over`, which each manager hears and
/// ends on, writing its counts); kills any still running after `grace`. A
/// manager that had already ended died during the run: its failure, by
/// name (`manager-<j>`).
pub(super) async fn stop_managers(
    managers: &mut Vec<(String, Child)>,
    grace: std::time::Duration,
) -> Vec<String> {
    let mut failures = Vec::new();
    let deadline = tokio::time::Instant::now() + grace;
    for (j, c) in managers.iter_mut() {
        match tokio::time::timeout_at(deadline, c.wait()).await {
            Ok(Ok(status)) if status.success() => {}
            Ok(Ok(status)) => failures.push(format!("{j} exited with {status}")),
            _ => {
                failures.push(format!("{j} did not end when the run was over; killed"));
                let _ = c.start_kill();
                let _ = c.wait().await;
            }
        }
    }
    managers.clear();
    failures
}
