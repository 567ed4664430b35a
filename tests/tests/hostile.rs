//! A second zenoh session that publishes garbage, broken and forged
//! payloads onto the run's beacon and command keys in the middle of a run:
//! every one is rejected and counted by cause, no process stops, and the
//! run is exactly the run it would have been without them.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use etiquette_common::keys::{cell_of, Keys, ROOT};
use etiquette_common::run::{Manifest, RunRoad};
use etiquette_common::wire::{decode, encode, Beacon, Message, Tick, SCHEMA_VERSION};
use etiquette_common::VehicleId;
use support::{free_port, repo, scratch, summary, test_router, BIN, RUN_DEADLINE};

/// What the attacker publishes at tick `k`: (key, payload) pairs.
fn attack(keys: &Keys, road: &RunRoad, real: Option<&Beacon>, k: u64) -> Vec<(String, Vec<u8>)> {
    let v1: VehicleId = "v0001".into();
    let fake = |id: &str, s: f64| {
        let pose = road.routes[0].path.pose_at(s);
        Beacon {
            id: id.into(),
            k,
            route: 0,
            s,
            v: 3.0,
            a: 0.0,
            x: pose.position.x,
            y: pose.position.y,
            heading: pose.heading,
            length: 4.5,
            entered_at: 0.0,
            hazard: false,
        }
    };
    let good = encode(&Message::Beacon(fake("v0001", 5.0)));
    let mut nan = fake("v0001", 5.0);
    nan.v = f64::NAN;
    let mut out = vec![
        // not a payload at all
        (
            keys.beacon(0, 0, &v1),
            vec![SCHEMA_VERSION, 4, 0xff, 0xfe, 0xfd],
        ),
        // a beacon cut short
        (keys.beacon(0, 0, &v1), good[..good.len() / 2].to_vec()),
        // a schema from the future
        (keys.beacon(0, 0, &v1), {
            let mut p = good.clone();
            p[0] = SCHEMA_VERSION + 1;
            p
        }),
        // NaN inside
        (keys.beacon(0, 0, &v1), encode(&Message::Beacon(nan))),
        // a vehicle that does not exist
        (
            keys.beacon(0, 0, &"v9999".into()),
            encode(&Message::Beacon(fake("v9999", 5.0))),
        ),
        // one vehicle's key claiming to be another
        (
            keys.beacon(0, 0, &v1),
            encode(&Message::Beacon(fake("v0002", 5.0))),
        ),
        // the wrong kind of message on a beacon key
        (
            keys.beacon(-1, 0, &v1),
            encode(&Message::Tick(Tick { k, t: 0.0 })),
        ),
        // garbage commands to the world
        (keys.cmd(&v1), vec![SCHEMA_VERSION, 3, 1]),
    ];
    // a real vehicle's next beacon, 50 m further on: a jump no car can make
    if let Some(b) = real {
        let mut j = b.clone();
        j.k = b.k + 1;
        j.s = b.s + 50.0;
        let pose = road.routes[b.route as usize].path.pose_at(j.s);
        j.x = pose.position.x;
        j.y = pose.position.y;
        let (cx, cy) = cell_of(b.x, b.y, 20.0);
        out.push((keys.beacon(cx, cy, &b.id), encode(&Message::Beacon(j))));
    }
    out
}

async fn run_once(dir: &std::path::Path, hostile: bool) -> std::process::Output {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let session = test_router(&endpoint).await;
    // per vehicle, the tick it was first heard and its latest real beacon,
    // to forge jumps from
    let real: Arc<Mutex<BTreeMap<String, (u64, Beacon)>>> = Arc::default();
    let sink = Arc::clone(&real);
    let _beacons = session
        .declare_subscriber(format!("{ROOT}/*/cell/**"))
        .callback(move |s| {
            if let Ok(Message::Beacon(b)) = decode(&s.payload().to_bytes()) {
                let mut m = sink.lock().unwrap();
                let first = m.get(b.id.as_str()).map_or(b.k, |e| e.0);
                m.insert(b.id.to_string(), (first, b));
            }
        })
        .await
        .unwrap();
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<(String, u64)>();
    let _clock = session
        .declare_subscriber(format!("{ROOT}/*/clock"))
        .callback(move |s| {
            if let Ok(Message::Tick(t)) = decode(&s.payload().to_bytes()) {
                let _ = tx.send((s.key_expr().as_str().to_owned(), t.k));
            }
        })
        .await
        .unwrap();
    let child = tokio::process::Command::new(BIN)
        .args([
            "run",
            "scenarios/cross-smoke.toml",
            "--seed",
            "11",
            "--connect",
            &endpoint,
            "--insecure",
            "--out",
            dir.to_str().unwrap(),
        ])
        .current_dir(repo())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let attacker = {
        let session = session.clone();
        let dir = dir.to_path_buf();
        async move {
            let mut ctx: Option<(Keys, RunRoad)> = None;
            while let Some((key, k)) = rx.recv().await {
                if !hostile || !(100..=600).contains(&k) || k % 5 != 0 {
                    continue;
                }
                if ctx.is_none() {
                    let m: Manifest =
                        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap())
                            .unwrap();
                    assert!(key.contains(&m.prefix));
                    ctx = Some((Keys::new(&m.prefix), RunRoad::new(&m.scenario).unwrap()));
                }
                let (keys, road) = ctx.as_ref().unwrap();
                // a vehicle everyone has heard for a while (beacons of
                // unauthenticated senders can be spoofed; the checks bound
                // what a forger can do to an established stream)
                let real = real
                    .lock()
                    .unwrap()
                    .values()
                    .find(|(first, b)| b.k + 1 >= k && b.k >= first + 30)
                    .map(|(_, b)| b.clone());
                for (key, payload) in attack(keys, road, real.as_ref(), k) {
                    session.put(key, payload).await.unwrap();
                }
            }
        }
    };
    let out = tokio::select! {
        out = tokio::time::timeout(RUN_DEADLINE, child.wait_with_output()) => out.expect("run finished in time").unwrap(),
        _ = attacker => panic!("the clock stopped before the run ended"),
    };
    session.close().await.unwrap();
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_payloads_are_rejected_and_change_nothing() {
    let clean = scratch("hostile-clean");
    let attacked = scratch("hostile-attacked");
    let out = run_once(&clean, false).await;
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run_once(&attacked, true).await;
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&attacked);
    assert_eq!(s["violations"], 0);
    let rejected = &s["rejected_messages"];
    for cause in [
        "malformed",
        "schema_version",
        "non_finite",
        "unknown_vehicle",
        "forged_id",
        "wrong_kind",
    ] {
        assert!(
            rejected[cause].as_u64().unwrap_or(0) > 0,
            "no {cause} in {rejected}"
        );
    }
    let jumps = rejected["impossible_jump"].as_u64().unwrap_or(0)
        + rejected["duplicate"].as_u64().unwrap_or(0);
    assert!(jumps > 0, "forged jumps were not rejected: {rejected}");
    assert_eq!(summary(&clean)["rejected_messages"], serde_json::json!({}));
    let read = |d: &std::path::Path| std::fs::read(d.join("trajectories.csv")).unwrap();
    assert!(
        read(&clean) == read(&attacked),
        "the attack changed the run"
    );
}
