//! What the integration tests share: the binary under test, scratch
//! directories, a deadline-bounded run, the summary, and a check that no
//! process of a run outlived it.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::mpsc;
use std::time::Duration;

use serde_json::Value;

/// The `etiquette` binary, as the tests package builds it.
pub const BIN: &str = env!("CARGO_BIN_EXE_etiquette-under-test");

/// How long one run of a test scenario may take before it is killed.
pub const RUN_DEADLINE: Duration = Duration::from_secs(300);

/// The repository root (scenario paths are relative to it).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A fresh directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("etiquette-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// Runs the binary with a deadline; kills it by PID if it overruns.
pub fn etiquette(args: &[&str], deadline: Duration) -> Output {
    let child = Command::new(BIN)
        .args(args)
        .current_dir(repo())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start etiquette");
    let pid = child.id();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(deadline) {
        Ok(out) => out.expect("wait for etiquette"),
        Err(_) => {
            let _ = Command::new("kill").arg("-9").arg(pid.to_string()).status();
            panic!("etiquette {args:?} did not finish within {deadline:?}");
        }
    }
}

/// Runs the smoke scenario (seed 11) under `flags` into a fresh scratch
/// directory `name`; checks that no process of it outlived it. Its output,
/// summary and directory.
pub fn smoke_run(name: &str, flags: &[&str]) -> (Output, Value, PathBuf) {
    let dir = scratch(name);
    let d = dir.to_str().expect("a UTF-8 scratch path").to_owned();
    let mut args = vec![
        "run",
        "scenarios/cross-smoke.toml",
        "--seed",
        "11",
        "--out",
        &d,
    ];
    args.extend_from_slice(flags);
    let out = etiquette(&args, RUN_DEADLINE);
    let s = summary(&dir);
    assert!(leftovers(&d).is_empty(), "processes outlived the run");
    (out, s, dir)
}

/// `summary.json` of a run directory.
pub fn summary(dir: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).expect("summary.json"))
        .expect("summary is JSON")
}

/// Processes still running whose command line mentions `needle` (a run
/// directory) and `--run-dir`: the world and agents of that run.
pub fn leftovers(needle: &str) -> Vec<String> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
                let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
                if cmd.contains(needle) && cmd.contains("--run-dir") {
                    out.push(cmd);
                }
            }
        }
    }
    out
}

/// A zenoh router of the test's own, listening on `endpoint` (loopback),
/// scouting off.
pub async fn test_router(endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"router\"").expect("mode");
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .expect("listen");
    c.insert_json5("scouting/multicast/enabled", "false")
        .expect("multicast");
    c.insert_json5("scouting/gossip/enabled", "false")
        .expect("gossip");
    zenoh::open(c).await.expect("a test router")
}

/// A free TCP port on loopback.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free loopback port")
        .port()
}
