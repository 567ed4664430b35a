//! One run over three "hosts": a router and a shard (`--shard I/3`) per
//! host, the routers linked, is the run of the same seed on one host, byte
//! for byte, even with a shard started late; and a shard that never comes
//! is reported, never silently missing vehicles.
//!
//! The hosts are network namespaces this test creates (`ip netns`, veth
//! pairs between host 0 and each other host), deleted afterwards. Where
//! they cannot be made (not root, no `ip`), the hosts are three routers on
//! distinct loopback ports instead, and the test says so on stderr.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use support::{etiquette, free_port, leftovers, repo, scratch, summary, BIN, RUN_DEADLINE};

/// How long a router may take to say it listens, or a shard to start.
const UP_DEADLINE: Duration = Duration::from_secs(60);

/// Three hosts: how to run a command on each, and the endpoints.
struct Hosts {
    /// Namespace names, when the hosts are namespaces.
    netns: Option<Vec<String>>,
    /// Per host: what its router listens on, and links to.
    routers: Vec<(Vec<String>, Vec<String>)>,
    /// Per host: what its shard connects to (its own router).
    local: Vec<String>,
}

impl Hosts {
    /// Namespaces if they can be made, loopback ports otherwise.
    fn new() -> Self {
        match Self::namespaces() {
            Ok(h) => {
                eprintln!("hosts: three network namespaces joined by veth pairs");
                h
            }
            Err(why) => {
                eprintln!(
                    "hosts: three routers on distinct loopback ports (network namespaces unavailable: {why})"
                );
                let ports: Vec<u16> = (0..3).map(|_| free_port()).collect();
                let ep = |p: u16| format!("tcp/127.0.0.1:{p}");
                Hosts {
                    netns: None,
                    routers: vec![
                        (vec![ep(ports[0])], vec![]),
                        (vec![ep(ports[1])], vec![ep(ports[0])]),
                        (vec![ep(ports[2])], vec![ep(ports[0])]),
                    ],
                    local: ports.iter().map(|&p| ep(p)).collect(),
                }
            }
        }
    }

    fn namespaces() -> Result<Self, String> {
        // unique per test of this process, whose tests run side by side
        static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let tag = (std::process::id() % 100_000) * 10 + n % 10;
        let names: Vec<String> = (0..3).map(|i| format!("etq{tag}h{i}")).collect();
        let ip = |args: &[&str]| -> Result<(), String> {
            let out = Command::new("ip")
                .args(args)
                .output()
                .map_err(|e| format!("ip: {e}"))?;
            if out.status.success() {
                Ok(())
            } else {
                Err(format!(
                    "ip {}: {}",
                    args.join(" "),
                    String::from_utf8_lossy(&out.stderr).trim()
                ))
            }
        };
        // one test at a time: `ip netns add` sets up /run/netns on first use,
        // and two doing so at once can leave a namespace `ip netns exec`
        // cannot enter
        static SETUP: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _one = SETUP
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let mut made = Vec::new();
        let result = (|| {
            for n in &names {
                ip(&["netns", "add", n])?;
                made.push(n.clone());
                ip(&["-n", n, "link", "set", "lo", "up"])?;
            }
            // host 0 ⇄ host i over 10.77.i.0/30
            for i in 1..3 {
                let (a, b) = (format!("etq{tag}a{i}"), format!("etq{tag}b{i}"));
                ip(&[
                    "link", "add", &a, "netns", &names[0], "type", "veth", "peer", "name", &b,
                    "netns", &names[i],
                ])?;
                ip(&[
                    "-n",
                    &names[0],
                    "addr",
                    "add",
                    &format!("10.77.{i}.1/30"),
                    "dev",
                    &a,
                ])?;
                ip(&[
                    "-n",
                    &names[i],
                    "addr",
                    "add",
                    &format!("10.77.{i}.2/30"),
                    "dev",
                    &b,
                ])?;
                ip(&["-n", &names[0], "link", "set", &a, "up"])?;
                ip(&["-n", &names[i], "link", "set", &b, "up"])?;
            }
            Ok(())
        })();
        if let Err(e) = result {
            for n in &made {
                let _ = ip(&["netns", "delete", n]);
            }
            return Err(e);
        }
        let local = "tcp/127.0.0.1:7447".to_owned();
        Ok(Hosts {
            netns: Some(names),
            routers: vec![
                (
                    vec![
                        local.clone(),
                        "tcp/10.77.1.1:7447".into(),
                        "tcp/10.77.2.1:7447".into(),
                    ],
                    vec![],
                ),
                (vec![local.clone()], vec!["tcp/10.77.1.1:7447".into()]),
                (vec![local.clone()], vec!["tcp/10.77.2.1:7447".into()]),
            ],
            local: vec![local; 3],
        })
    }

    /// `etiquette args…` on host `h`.
    fn command(&self, h: usize, args: &[String]) -> Command {
        let mut c = match &self.netns {
            Some(names) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", &names[h], BIN]);
                c
            }
            None => Command::new(BIN),
        };
        c.args(args).current_dir(repo());
        c
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        if let Some(names) = &self.netns {
            for n in names {
                let _ = Command::new("ip").args(["netns", "delete", n]).status();
            }
        }
    }
}

/// A child that is killed (by its PID) and reaped when dropped.
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts host `h`'s router and waits for its line.
fn router(hosts: &Hosts, h: usize, extra: &[&str]) -> Reaped {
    let (listen, connect) = &hosts.routers[h];
    let mut args = vec!["router".to_owned()];
    args.extend(extra.iter().map(|s| s.to_string()));
    for l in listen {
        args.extend(["--listen".into(), l.clone()]);
    }
    for c in connect {
        args.extend(["--connect".into(), c.clone()]);
    }
    let mut child = hosts
        .command(h, &args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let stderr = child.stderr.take().unwrap();
    let child = Reaped(child);
    // what it says on stderr, for the failure message
    let (etx, erx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = etx.send(line);
        }
    });
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let line = rx.recv_timeout(UP_DEADLINE);
    assert!(
        line.as_ref()
            .is_ok_and(|l| l.starts_with("router listening on")),
        "host {h}'s router: {line:?} {:?}",
        erx.try_iter().collect::<Vec<_>>()
    );
    child
}

/// Starts shard `h` of the run `id`; its stderr lines come on the channel.
fn shard(
    hosts: &Hosts,
    h: usize,
    scenario: &Path,
    id: &str,
    out: &Path,
    extra: &[&str],
) -> (Reaped, mpsc::Receiver<String>) {
    let mut args: Vec<String> = [
        "run",
        scenario.to_str().unwrap(),
        "--shard",
        &format!("{h}/3"),
        "--run-id",
        id,
        "--connect",
        &hosts.local[h],
        "--out",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut child = hosts
        .command(h, &args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (stdout, stderr) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let (tx, rx) = mpsc::channel();
    let tx2 = tx.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx2.send(line);
        }
    });
    (Reaped(child), rx)
}

/// Waits for a shard to exit, with a deadline; its exit code.
fn finish(mut s: Reaped, what: &str) -> Option<i32> {
    let pid = s.0.id();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(s.0.wait().map(|st| st.code()));
    });
    match rx.recv_timeout(RUN_DEADLINE) {
        Ok(code) => code.unwrap(),
        Err(_) => {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            panic!("{what} did not finish within {RUN_DEADLINE:?}");
        }
    }
}

/// The paper's four-way `jnc02`, with 40 s of arrivals (11 vehicles over
/// its entry lanes, so that each of three shards has some).
fn short_jnc02(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("scenarios/b3d/jnc02.toml")).unwrap();
    assert_eq!(text.matches("duration_s = 180.0").count(), 1);
    let path = dir.join("jnc02-short.toml");
    std::fs::write(
        &path,
        text.replace("duration_s = 180.0", "duration_s = 40.0"),
    )
    .unwrap();
    path
}

/// The same scenario and seed on one host (the embedded router): the run
/// directory.
fn one_host(dir: &Path, scenario: &Path) -> PathBuf {
    let one = dir.join("one");
    let out = etiquette(
        &[
            "run",
            scenario.to_str().unwrap(),
            "--out",
            one.to_str().unwrap(),
        ],
        RUN_DEADLINE,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    one
}

fn trajectories(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("trajectories.csv")).unwrap()
}

#[test]
fn a_run_over_three_hosts_is_the_run_on_one() {
    let dir = scratch("hosts");
    let scenario = short_jnc02(&dir);
    let one = one_host(&dir, &scenario);

    let hosts = Hosts::new();
    let _routers: Vec<Reaped> = (0..3).map(|h| router(&hosts, h, &[])).collect();
    let id = format!("hosts-{}", std::process::id());
    let parts: Vec<PathBuf> = (0..3).map(|h| dir.join(format!("shard{h}"))).collect();
    let open = ["--insecure"];
    let (s0, rx0) = shard(&hosts, 0, &scenario, &id, &parts[0], &open);
    let (s1, _rx1) = shard(&hosts, 1, &scenario, &id, &parts[1], &open);
    // shard 2 starts late: once shard 0 has started its world (which then
    // waits for shard 2's first vehicle, as for any agent)
    let world_up = (|| {
        while let Ok(line) = rx0.recv_timeout(UP_DEADLINE) {
            if line.contains("world started") {
                return true;
            }
        }
        false
    })();
    assert!(world_up, "shard 0 did not start its world");
    let (s2, _rx2) = shard(&hosts, 2, &scenario, &id, &parts[2], &open);
    let codes = [
        finish(s2, "shard 2"),
        finish(s1, "shard 1"),
        finish(s0, "shard 0"),
    ];
    assert_eq!(codes, [Some(0); 3], "exit codes of shards 2, 1, 0");
    let s = summary(&parts[0]);
    assert_eq!(s["outcome"], "ok", "{s}");
    assert!(
        trajectories(&parts[0]) == trajectories(&one),
        "three hosts gave another run than one"
    );
    // every shard ran some vehicles, and shard 0 holds every agent's audit
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(parts[0].join("manifest.json")).unwrap()).unwrap();
    for (h, part) in parts.iter().enumerate() {
        let audits = std::fs::read_dir(part.join("agents")).map_or(0, |rd| {
            rd.flatten()
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.ends_with(".jsonl") && !n.ends_with(".faults.jsonl")
                })
                .count()
        });
        assert!(audits > 0, "shard {h} ran no agent");
    }
    for a in m["demand"].as_array().unwrap() {
        let id = a["id"].as_str().unwrap();
        assert!(
            parts[0].join("agents").join(format!("{id}.jsonl")).exists(),
            "{id}'s audit is not in shard 0's record"
        );
    }
    assert_eq!(s["pairwise_agreement"], summary(&one)["pairwise_agreement"]);
}

#[test]
fn a_shard_that_never_comes_is_reported() {
    let dir = scratch("hosts-missing");
    let scenario = short_jnc02(&dir);
    let hosts = Hosts::new();
    let _routers: Vec<Reaped> = (0..3).map(|h| router(&hosts, h, &[])).collect();
    let id = format!("hosts-missing-{}", std::process::id());
    let parts: Vec<PathBuf> = (0..3).map(|h| dir.join(format!("shard{h}"))).collect();
    let quick = ["--agent-timeout-s", "1", "--insecure"];
    let (s0, rx0) = shard(&hosts, 0, &scenario, &id, &parts[0], &quick);
    let (s1, _rx1) = shard(&hosts, 1, &scenario, &id, &parts[1], &quick);
    // shard 2 never starts
    assert_eq!(finish(s1, "shard 1"), Some(0));
    assert_eq!(
        finish(s0, "shard 0"),
        Some(2),
        "a missing shard is a process failure"
    );
    let said: Vec<String> = rx0.iter().collect();
    assert!(
        said.iter()
            .any(|l| l.contains("shard 2/3's record never arrived")),
        "shard 0 names the missing shard: {said:?}"
    );
    let s = summary(&parts[0]);
    let lost = s["lost"].as_array().unwrap();
    assert!(!lost.is_empty(), "shard 2's vehicles are named lost: {s}");
    for v in lost {
        let cause = s["lost_causes"][v.as_str().unwrap()].as_str().unwrap();
        assert!(cause.contains("never declared"), "{v}: {cause}");
    }
    assert!(parts[0].join("report.html").exists());
    // shard 2 comes after the run is over: it hears no world's clock, and
    // says so within three agent timeouts instead of waiting for ever
    let late = dir.join("shard2-late");
    let (s2, rx2) = shard(&hosts, 2, &scenario, &id, &late, &quick);
    assert_eq!(finish(s2, "late shard 2"), Some(2), "no run to join");
    let said: Vec<String> = rx2.iter().collect();
    assert!(
        said.iter().any(|l| l.contains("no clock from the world")
            && l.contains("is not on this bus, or its run has already ended")),
        "the late shard says why: {said:?}"
    );
    assert!(
        leftovers(late.to_str().unwrap()).is_empty(),
        "its agents were reaped"
    );
}

#[test]
fn a_secured_run_over_three_hosts_is_the_run_on_one_and_admits_no_stranger() {
    let dir = scratch("hosts-secured");
    let scenario = short_jnc02(&dir);
    let one = one_host(&dir, &scenario);
    let id = format!("hosts-secured-{}", std::process::id());
    let creds = dir.join("credentials");
    let out = etiquette(
        &[
            "credentials",
            scenario.to_str().unwrap(),
            "--run-id",
            &id,
            "--out",
            creds.to_str().unwrap(),
        ],
        RUN_DEADLINE,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let hosts = Hosts::new();
    let with = ["--credentials", creds.to_str().unwrap()];
    let _routers: Vec<Reaped> = (0..3)
        .map(|h| router(&hosts, h, &[with[0], with[1], "--host", &h.to_string()]))
        .collect();
    let parts: Vec<PathBuf> = (0..3).map(|h| dir.join(format!("shard{h}"))).collect();
    // a launcher without the run's credentials does not get on host 1's bus
    let (stranger, said) = shard(
        &hosts,
        1,
        &scenario,
        &id,
        &dir.join("stranger"),
        &["--insecure"],
    );
    assert_eq!(finish(stranger, "the stranger"), Some(2));
    let said: Vec<String> = said.iter().collect();
    assert!(
        said.iter()
            .any(|l| l.contains("cannot open the zenoh session")),
        "{said:?}"
    );
    let shards: Vec<_> = (0..3)
        .map(|h| shard(&hosts, h, &scenario, &id, &parts[h], &with))
        .collect();
    let mut codes = Vec::new();
    for (h, (s, _)) in shards.into_iter().enumerate().rev() {
        codes.push(finish(s, &format!("shard {h}")));
    }
    assert_eq!(codes, [Some(0); 3], "exit codes of shards 2, 1, 0");
    let s = summary(&parts[0]);
    assert_eq!(s["outcome"], "ok", "{s}");
    assert_eq!(s["bus"], "secured");
    assert!(
        trajectories(&parts[0]) == trajectories(&one),
        "three secured hosts gave another run than one"
    );
}
