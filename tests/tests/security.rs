//! A secured run (the default) admits only its own processes and lets each
//! vehicle speak only as itself; an observer hears everything and says
//! nothing; and the run is the run it would have been, open or attacked.
//!
//! Every client here is its own zenoh session with its own link to the
//! run's router, which judges each link by its credential: a session's
//! own puts reach its own subscribers without the router (and so without
//! the access list), so no session here judges what it sent itself.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use etiquette_common::keys::{Family, Keys, ROOT};
use etiquette_common::run::Manifest;
use etiquette_common::wire::{decode, encode, Command, Message, Odometry, Tick};
use etiquette_common::VehicleId;
use support::{etiquette, free_port, repo, scratch, summary, BIN, RUN_DEADLINE};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::sync::mpsc::{unbounded_channel, UnboundedReceiver};

/// How long to wait for one expected event (a line, a sample).
const EVENT_DEADLINE: Duration = Duration::from_secs(120);

/// A client session of `endpoint`, with a credential or none.
async fn client(endpoint: &str, cred: Option<(&str, &str)>) -> zenoh::Result<zenoh::Session> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    c.insert_json5("listen/endpoints", "[]").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    if let Some((user, password)) = cred {
        let v = serde_json::json!({"user": user, "password": password});
        c.insert_json5("transport/auth/usrpwd", &v.to_string())
            .unwrap();
    }
    zenoh::open(c).await
}

/// Every sample of `key_expr` on `session`, as (key, payload).
async fn listen(
    session: &zenoh::Session,
    key_expr: String,
) -> (
    zenoh::pubsub::Subscriber<()>,
    UnboundedReceiver<(String, Vec<u8>)>,
) {
    let (tx, rx) = unbounded_channel();
    let sub = session
        .declare_subscriber(key_expr)
        .callback(move |s| {
            let _ = tx.send((
                s.key_expr().as_str().to_owned(),
                s.payload().to_bytes().to_vec(),
            ));
        })
        .await
        .unwrap();
    (sub, rx)
}

/// Receives until `wanted` holds for a sample; returns every sample seen
/// up to and including it.
async fn until(
    rx: &mut UnboundedReceiver<(String, Vec<u8>)>,
    what: &str,
    wanted: impl Fn(&str, &[u8]) -> bool,
) -> Vec<(String, Vec<u8>)> {
    let mut seen = Vec::new();
    let deadline = tokio::time::Instant::now() + EVENT_DEADLINE;
    loop {
        let s = tokio::time::timeout_at(deadline, rx.recv())
            .await
            .unwrap_or_else(|_| panic!("no {what} within {EVENT_DEADLINE:?}"))
            .unwrap_or_else(|| panic!("the subscriber closed before {what}"));
        let hit = wanted(&s.0, &s.1);
        seen.push(s);
        if hit {
            return seen;
        }
    }
}

/// The run's `user → password` dictionary.
fn dictionary(dir: &Path) -> BTreeMap<String, String> {
    std::fs::read_to_string(dir.join("bus").join("dictionary"))
        .unwrap()
        .lines()
        .filter_map(|l| l.split_once(':'))
        .map(|(u, p)| (u.to_owned(), p.to_owned()))
        .collect()
}

fn trajectories(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("trajectories.csv")).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_runs_own_processes_attach_and_each_speaks_only_as_itself() {
    let (attacked, clean) = (scratch("security-attacked"), scratch("security-clean"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let (watcher, watcher_pw) = ("watcher", "a-long-observer-password");
    let observer_arg = format!("{watcher}:{watcher_pw}");
    let start = |dir: &Path, extra: &[&str]| {
        let mut args = vec![
            "run",
            "scenarios/cross-paper.toml",
            "--seed",
            "3",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        tokio::process::Command::new(BIN)
            .args(args)
            .current_dir(repo())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .kill_on_drop(true)
            .spawn()
            .unwrap()
    };
    let clean_run = start(&clean, &[]);
    let mut run = start(
        &attacked,
        &["--listen", &endpoint, "--observer", &observer_arg],
    );
    // the launcher says once, on stderr, that its secured router is up
    let mut lines = BufReader::new(run.stderr.take().unwrap()).lines();
    let announced = tokio::time::timeout(EVENT_DEADLINE, async {
        while let Some(line) = lines.next_line().await.unwrap() {
            if line.starts_with("bus secured:") {
                return line;
            }
        }
        panic!("the run ended without saying its bus is secured");
    })
    .await
    .expect("the run's router within the deadline");
    assert!(announced.contains(&endpoint) && announced.contains(watcher));
    assert!(
        !announced.contains(watcher_pw),
        "a given password is not echoed: {announced}"
    );
    // the rest of its stderr, drained so that it never blocks
    let stderr_rest = tokio::spawn(async move {
        let mut rest = Vec::new();
        while let Ok(Some(l)) = lines.next_line().await {
            rest.push(l);
        }
        rest
    });
    let m: Manifest =
        serde_json::from_slice(&std::fs::read(attacked.join("manifest.json")).unwrap()).unwrap();
    let keys = Keys::new(&m.prefix);
    let dict = dictionary(&attacked);
    let (v3, v4, v5): (VehicleId, VehicleId, VehicleId) =
        ("v0003".into(), "v0004".into(), "v0005".into());

    // 1. Nobody attaches without the run's credentials.
    for (who, cred) in [
        ("no credential", None),
        (
            "the observer with a wrong password",
            Some((watcher, "wrong")),
        ),
        ("vehicle 3 with a wrong password", Some(("v0003", "wrong"))),
        (
            "a user the run does not know",
            Some(("intruder", watcher_pw)),
        ),
    ] {
        assert!(
            client(&endpoint, cred).await.is_err(),
            "{who} attached to a secured run"
        );
    }

    // 2. The observer attaches and hears the run's beacons.
    let observer = client(&endpoint, Some((watcher, watcher_pw)))
        .await
        .expect("the observer attaches");
    // as an outside tool would: the whole root, not knowing the prefix
    let (_all, mut heard) = listen(&observer, format!("{ROOT}/**")).await;
    let before = until(&mut heard, "beacon heard by the observer", |k, _| {
        matches!(keys.family(k), Some(Family::Cell(..)))
    })
    .await;
    let tick = before.iter().rev().find_map(|(_, p)| match decode(p) {
        Ok(Message::Tick(t)) => Some(t),
        _ => None,
    });
    let k = tick.map_or(1, |t| t.k + 1);

    // 3. Vehicle 3's credential speaks as vehicle 3 only: a beacon as
    //    vehicle 5, a clock tick, vehicle 5's odometry (its release) and
    //    its commands (full braking) are dropped at the router; then its
    //    own beacon, in a cell no vehicle watches, passes. The link is in
    //    order: once the observer hears the last, the others were judged.
    let attacker = client(&endpoint, Some(("v0003", &dict["v0003"])))
        .await
        .expect("vehicle 3's credential attaches");
    let (_, real_beacon) = before.last().unwrap();
    let Ok(Message::Beacon(mut as_v5)) = decode(real_beacon) else {
        panic!("the observer's first beacon does not decode");
    };
    as_v5.id = v5.clone();
    as_v5.s += 1.0;
    let forged: Vec<(String, Vec<u8>)> = vec![
        (keys.beacon(0, 0, &v5), encode(&Message::Beacon(as_v5))),
        (
            keys.clock(),
            // the next tick, but at a time the world never says
            encode(&Message::Tick(Tick { k, t: -1.0 })),
        ),
        (
            keys.odom(&v5),
            encode(&Message::Odometry(Odometry {
                k,
                s: 0.0,
                v: 0.0,
                a: 0.0,
                done: true,
                lead: None,
            })),
        ),
        (
            keys.cmd(&v5),
            encode(&Message::Command(Command { k, accel: -7.5 })),
        ),
    ];
    for (key, payload) in &forged {
        attacker.put(key, payload.clone()).await.unwrap();
    }
    let marker = b"vehicle 3, as itself".to_vec();
    attacker
        .put(keys.beacon(9999, 9999, &v3), marker.clone())
        .await
        .unwrap();
    let seen = until(&mut heard, "vehicle 3's own beacon", |k, p| {
        k == keys.beacon(9999, 9999, &v3) && p == marker.as_slice()
    })
    .await;
    for f in &forged {
        assert!(
            !seen.contains(f),
            "the router passed vehicle 3's forgery on {}",
            f.0
        );
    }

    // 4. The observer says nothing. A judge (vehicle 3's credential)
    //    hears the cell and the clock the observer sends to, and the cell
    //    of a witness (vehicle 4) that keeps beaconing; once the judge
    //    hears the witness, the router has its subscriptions. Then the
    //    observer's second session, which hears nothing yet, sends, and
    //    subscribes to the witness: the first witness beacon it hears was
    //    routed after its sends were judged, and reaches the judge after
    //    them too (one link, in order).
    let (_j1, mut judged) = listen(&attacker, keys.cell(9999, 9999)).await;
    let (_j2, mut judged_clock) = listen(&attacker, keys.clock()).await;
    let (_j3, mut judged_witness) = listen(&attacker, keys.cell(9998, 9998)).await;
    let witness = client(&endpoint, Some(("v0004", &dict["v0004"])))
        .await
        .expect("vehicle 4's credential attaches");
    let beaconing = {
        let key = keys.beacon(9998, 9998, &v4);
        tokio::spawn(async move {
            for n in 0u64.. {
                witness.put(&key, n.to_le_bytes().to_vec()).await.unwrap();
                // a beacon's pace, not a wait for anything
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
    };
    let number = |p: &[u8]| p.try_into().map(u64::from_le_bytes).ok();
    until(
        &mut judged_witness,
        "the witness's beacon at the judge",
        |_, p| number(p).is_some(),
    )
    .await;
    let quiet = client(&endpoint, Some((watcher, watcher_pw)))
        .await
        .expect("the observer attaches twice");
    let said = b"the observer, as vehicle 4".to_vec();
    let said_tick = encode(&Message::Tick(Tick {
        k: k + 1_000_000,
        t: 0.0,
    }));
    quiet
        .put(keys.beacon(9999, 9999, &v4), said.clone())
        .await
        .unwrap();
    quiet.put(keys.clock(), said_tick.clone()).await.unwrap();
    quiet
        .put(
            keys.cmd(&v5),
            encode(&Message::Command(Command { k, accel: -7.5 })),
        )
        .await
        .unwrap();
    let (_late, mut late) = listen(&quiet, keys.cell(9998, 9998)).await;
    let first = until(&mut late, "the witness's beacon at the observer", |_, _| {
        true
    })
    .await;
    let n_star = number(&first[0].1).unwrap();
    until(
        &mut judged_witness,
        "the same witness beacon at the judge",
        |_, p| number(p).is_some_and(|n| n >= n_star),
    )
    .await;
    beaconing.abort();
    while let Ok((key, payload)) = judged.try_recv() {
        assert!(
            payload != said,
            "the router passed the observer's put on {key}"
        );
    }
    while let Ok((_, payload)) = judged_clock.try_recv() {
        assert!(
            payload != said_tick,
            "the router passed the observer's clock tick"
        );
    }

    for s in [observer, attacker, quiet] {
        s.close().await.unwrap();
    }
    let out = tokio::time::timeout(RUN_DEADLINE, run.wait_with_output())
        .await
        .expect("the attacked run finished in time")
        .unwrap();
    let rest = stderr_rest.await.unwrap();
    assert!(out.status.success(), "attacked run: {}", rest.join("\n"));
    let out = tokio::time::timeout(RUN_DEADLINE, clean_run.wait_with_output())
        .await
        .expect("the clean run finished in time")
        .unwrap();
    assert!(
        out.status.success(),
        "clean run: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary(&attacked)["bus"], "secured");
    assert!(
        trajectories(&attacked) == trajectories(&clean),
        "the attacked run is not the clean run of the same seed"
    );
}

#[test]
fn a_secured_run_is_the_open_run_and_its_credentials_stay_in_its_dictionary() {
    let (secured, open) = (scratch("security-secured"), scratch("security-open"));
    let run = |dir: &Path, extra: &[&str]| {
        let mut args = vec![
            "run",
            "scenarios/cross-smoke.toml",
            "--seed",
            "11",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        etiquette(&args, RUN_DEADLINE)
    };
    let out = run(&secured, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let verdict = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(verdict.contains(", bus secured,"), "{verdict}");
    // a generated observer credential is printed once, on stderr
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let dict = dictionary(&secured);
    assert_eq!(stderr.matches(&dict["observer"]).count(), 1, "{stderr}");
    let out = run(&open, &["--insecure"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains(", bus insecure,"));
    assert!(
        trajectories(&secured) == trajectories(&open),
        "a secured run differs from the open run of the same seed"
    );
    let manifest = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("manifest.json")).unwrap()).unwrap()
    };
    assert_eq!(manifest(&secured)["bus"], "secured");
    assert_eq!(manifest(&open)["bus"], "insecure");
    assert!(!open.join("bus").exists(), "an open run has no credentials");

    // one per process of the run (the world, the observer, each vehicle;
    // and the shards' launchers and the routers of a run over several
    // hosts), each private to its owner
    let m: Manifest = serde_json::from_value(manifest(&secured)).unwrap();
    assert_eq!(dict.len(), m.demand.len() + 4, "{:?}", dict.keys());
    use std::os::unix::fs::PermissionsExt as _;
    for f in ["dictionary", "observer"] {
        let mode = std::fs::metadata(secured.join("bus").join(f))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600, "bus/{f}");
    }
    // and no password anywhere else in the run directory: logs, manifest,
    // summary, report, audits
    let mut files = vec![secured.clone()];
    let mut checked = 0;
    while let Some(p) = files.pop() {
        if p.is_dir() {
            if p != secured.join("bus") {
                files.extend(std::fs::read_dir(&p).unwrap().map(|e| e.unwrap().path()));
            }
            continue;
        }
        let text = String::from_utf8_lossy(&std::fs::read(&p).unwrap()).into_owned();
        for (user, password) in &dict {
            assert!(
                !text.contains(password.as_str()),
                "{user}'s password is in {}",
                p.display()
            );
        }
        checked += 1;
    }
    assert!(checked > m.demand.len(), "only {checked} files looked at");
}

#[test]
fn what_cannot_be_secured_is_refused_naming_the_flag() {
    for (args, needle) in [
        (
            &[
                "run",
                "scenarios/cross-smoke.toml",
                "--connect",
                "tcp/127.0.0.1:9",
            ][..],
            "--insecure",
        ),
        (
            &[
                "run",
                "scenarios/cross-smoke.toml",
                "--observer",
                "nopassword",
            ][..],
            "--observer",
        ),
        (
            &[
                "run",
                "scenarios/cross-smoke.toml",
                "--insecure",
                "--observer",
                "a:b",
            ][..],
            "--observer",
        ),
    ] {
        let out = etiquette(args, RUN_DEADLINE);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}
