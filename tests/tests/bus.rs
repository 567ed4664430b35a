//! A listener on the whole key space for a whole run: it sees only the key
//! families of DESIGN.md's table, every payload decodes as the message
//! its family carries, and no driver's private ξ travels. Under the
//! default policy no decision travels at all; under the control policy
//! (`--policy announce`) the decisions travel on their own family and
//! nowhere else. The run uses the test's own router (`--connect`), so
//! the listener is up before the first message and hears nothing else.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use etiquette_common::keys::{Family, Keys, ROOT};
use etiquette_common::wire::{decode, Message};

/// A key and its payload, as heard.
type Heard = (String, Vec<u8>);

const BIN: &str = env!("CARGO_BIN_EXE_etiquette-under-test");

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free loopback port")
        .port()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_state_travels_on_the_bus() {
    let families = audit_the_wire(&[], "default").await;
    assert_eq!(
        families.keys().copied().collect::<Vec<_>>(),
        ["cell", "clock", "cmd", "odom"],
        "{families:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn announced_decisions_travel_only_on_their_own_family() {
    let families = audit_the_wire(&["--policy", "announce"], "announce").await;
    assert_eq!(
        families.keys().copied().collect::<Vec<_>>(),
        ["announce", "cell", "clock", "cmd", "odom"],
        "{families:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reservations_travel_only_on_their_own_families() {
    let families = audit_the_wire(&["--policy", "reservation"], "reservation").await;
    assert_eq!(
        families.keys().copied().collect::<Vec<_>>(),
        ["cell", "clock", "cmd", "done", "odom", "over", "ready", "reply", "request"],
        "{families:?}"
    );
}

/// Runs the smoke scenario with `flags` on a router of the test's own and
/// audits everything heard (see the module's documentation); the number
/// of messages per family.
async fn audit_the_wire(flags: &[&str], name: &str) -> BTreeMap<&'static str, usize> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"router\"").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("scouting/gossip/enabled", "false").unwrap();
    let session = zenoh::open(c).await.unwrap();
    let seen: Arc<Mutex<Vec<Heard>>> = Arc::default();
    let sink = Arc::clone(&seen);
    let _sub = session
        .declare_subscriber(format!("{ROOT}/**"))
        .callback(move |s| {
            sink.lock().unwrap().push((
                s.key_expr().as_str().to_owned(),
                s.payload().to_bytes().to_vec(),
            ))
        })
        .await
        .unwrap();
    let dir =
        std::env::temp_dir().join(format!("etiquette-test-bus-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    // The smoke run with two classes of drivers whose private ξ are
    // values no state has (and too small to change any decision: below
    // the solver's cost quantum): neither may travel, in any encoding.
    let private = [3.141_592_653e-7_f64, -2.718_281_828e-7_f64];
    let smoke = std::fs::read_to_string(repo.join("scenarios/cross-smoke.toml")).unwrap();
    let scenario = dir.join("smoke-drivers.toml");
    std::fs::write(
        &scenario,
        format!(
            "{smoke}\n[[drivers.classes]]\nname = \"a\"\nshare = 0.5\nxi = {:e}\n\n\
             [[drivers.classes]]\nname = \"b\"\nshare = 0.5\nxi = {:e}\n",
            private[0], private[1]
        ),
    )
    .unwrap();
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--connect",
        &endpoint,
        "--insecure",
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    let child = tokio::process::Command::new(BIN)
        .args(&args)
        .current_dir(&repo)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let out = tokio::time::timeout(Duration::from_secs(300), child.wait_with_output())
        .await
        .expect("run finished in time")
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    let keys = Keys::new(manifest["prefix"].as_str().unwrap());
    let seen = seen.lock().unwrap().clone();
    assert!(seen.len() > 100, "the listener heard the run");
    let mut families: BTreeMap<&'static str, usize> = BTreeMap::new();
    let drivers: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("drivers.json")).unwrap()).unwrap();
    let classes: Vec<&str> = drivers["drivers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["class"].as_str().unwrap())
        .collect();
    assert!(
        classes.contains(&"a") && classes.contains(&"b"),
        "{classes:?}"
    );
    let needles: Vec<[u8; 8]> = private
        .iter()
        .flat_map(|x| [x.to_le_bytes(), x.to_be_bytes()])
        .collect();
    for (key, payload) in seen.iter() {
        for n in &needles {
            assert!(
                !payload.windows(8).any(|w| w == n),
                "{key}: a private ξ on the wire"
            );
        }
        let family = keys
            .family(key)
            .unwrap_or_else(|| panic!("key outside the table: {key}"));
        // the launcher's word that the world has ended carries nothing
        if family == Family::Over {
            assert!(payload.is_empty(), "{key}: {payload:?}");
            *families.entry("over").or_default() += 1;
            continue;
        }
        let msg = decode(payload).unwrap_or_else(|e| panic!("{key}: payload does not decode: {e}"));
        let name = match (&family, &msg) {
            (Family::Clock, Message::Tick(_)) => "clock",
            (Family::Odometry(_), Message::Odometry(_)) => "odom",
            (Family::Command(_), Message::Command(_)) => "cmd",
            (Family::Cell(_, _, id), Message::Beacon(b)) if b.id.as_str() == id => "cell",
            (Family::Request(j, id), Message::Request(r))
                if r.id.as_str() == id && r.junction as usize == *j =>
            {
                "request"
            }
            // out of the junction: the vehicle's Done, on its request key
            (Family::Request(j, id), Message::Done(d))
                if d.id.as_str() == id && d.junction as usize == *j =>
            {
                "done"
            }
            (Family::Reply(j, id), Message::Reply(r))
                if r.id.as_str() == id && r.junction as usize == *j =>
            {
                "reply"
            }
            (Family::Ready(_), Message::Tick(_)) => "ready",
            (Family::Announce(point, id), Message::Announce(a))
                if a.id.as_str() == id && a.point as usize == *point && a.order.contains(&a.id) =>
            {
                "announce"
            }
            _ => panic!("{key} carries {msg:?}"),
        };
        *families.entry(name).or_default() += 1;
    }
    session.close().await.unwrap();
    families
}
