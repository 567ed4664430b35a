//! `etiquette router`: a router process of our own binary. A run whose
//! processes reach it (`--connect`) is the same run, byte for byte, as one
//! on the launcher's embedded router; it stops on SIGTERM with exit 0, and
//! a port already taken is a clear error.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use support::{etiquette, free_port, leftovers, scratch, summary, RUN_DEADLINE};

/// How long a router may take to say it listens.
const UP_DEADLINE: Duration = Duration::from_secs(60);

#[test]
fn a_run_through_an_etiquette_router_is_the_run_on_the_embedded_one() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut router = Command::new(support::BIN)
        .args(["router", "--listen", &endpoint])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = router.id();
    // wait for its line, not for a while
    let stdout = router.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let line = rx.recv_timeout(UP_DEADLINE);
    if line.as_deref() != Ok(format!("router listening on {endpoint}").as_str()) {
        let _ = router.kill();
        let _ = router.wait();
        panic!("the router's first line within 60 s: {line:?}");
    }

    let (ext, emb) = (scratch("router-ext"), scratch("router-emb"));
    let run = |dir: &std::path::Path, connect: &[&str]| {
        let mut args = vec![
            "run",
            "scenarios/cross-smoke.toml",
            "--seed",
            "11",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(connect);
        etiquette(&args, RUN_DEADLINE)
    };
    // external routers are open (the launcher secures only its own)
    let out = run(&ext, &["--connect", &endpoint, "--insecure"]);
    // the router outlives the run; it is stopped as a service is
    let _ = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    let (etx, erx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = etx.send(router.wait());
    });
    let stopped = erx.recv_timeout(UP_DEADLINE);
    if stopped.is_err() {
        let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
    }
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let status = stopped
        .expect("the router did not stop within 60 s of SIGTERM")
        .unwrap();
    assert_eq!(status.code(), Some(0), "router exit");
    let s = summary(&ext);
    assert_eq!(s["outcome"], "ok", "{s}");
    assert!(leftovers(ext.to_str().unwrap()).is_empty());

    let out = run(&emb, &[]);
    assert!(out.status.success());
    let trajectories = |d: &std::path::Path| std::fs::read(d.join("trajectories.csv")).unwrap();
    assert!(
        trajectories(&ext) == trajectories(&emb),
        "the same seed through our router and the embedded one gave different runs"
    );
}

#[test]
fn a_router_on_a_port_already_taken_exits_2_naming_it() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let endpoint = format!("tcp/{}", taken.local_addr().unwrap());
    let out = etiquette(&["router", "--listen", &endpoint], UP_DEADLINE);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("error: cannot open the zenoh session") && stderr.contains(&endpoint),
        "{stderr}"
    );
    drop(taken);
}
