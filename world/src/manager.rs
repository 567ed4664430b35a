//! A junction's intersection manager (`--policy reservation`): a process of
//! its own, on the run's bus, like the world. See
//! [`etiquette_common::reservation`] for the protocol.
//!
//! [`run_manager`] declares its request subscriber and the clock's, then
//! its liveliness token (`reserve/<j>/alive`: the world waits for it
//! before the first tick, and stops waiting for the manager when it
//! vanishes). On each tick `k` of the clock it:
//! 1. takes the requests due by `k`, through the run's fault model (each
//!    vehicle's link to the manager, [`Channel`]) — in lockstep, those
//!    stamped `k − 1 − delay` and earlier;
//! 2. frees the bookings of the vehicles that said Done, forgets those
//!    overdue for long, and handles the requests in a fixed order (stamp,
//!    then vehicle), first come first served ([`Manager::handle`]);
//! 3. publishes each reply, then its word that tick `k` is handled
//!    (`reserve/<j>/ready`).
//!
//! Why this is deterministic in lockstep: a vehicle publishes its request
//! of tick `k − 1` before its command; the world publishes the clock of
//! `k` only after every command of `k − 1`; so, with one router and its
//! per-link FIFO, the request reaches the manager before the clock of `k`
//! does. The manager's replies of `k` go out before its word, and the world
//! sends the odometry of `k + 1` only after that word: a reply of `k`
//! reaches its vehicle before the vehicle's tick `k + 1`, where (its delay
//! permitting) it is due.
//!
//! Its record: every request and its answer, every booking freed by its
//! vehicle's Done (`"done": true`) and every one that expired
//! (`"expired": true`), in `managers/<j>.jsonl`, its
//! counts in `managers/<j>.json`, and the faults it injected on requests
//! in `agents/manager-<j>.faults.jsonl` (merged into the run's events with
//! the agents').

use std::collections::BTreeMap;
use std::fs::File;
use std::future::Future;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use etiquette_common::channel::Channel;
use etiquette_common::keys::{Family, Keys};
use etiquette_common::reservation::{junctions, manager_name, passages, Manager, Passage};
use etiquette_common::run::{Manifest, RunRoad};
use etiquette_common::wire::{self, Done, Message, Reply, Request, Tick};
use etiquette_common::VehicleId;
use serde_json::json;
use tokio::sync::mpsc;
use zenoh::qos::CongestionControl;
use zenoh::Session;

use crate::{bus, WorldError};

/// A manager's configuration.
#[derive(Debug, Clone)]
pub struct ManagerConfig {
    /// The run's inputs.
    pub manifest: Manifest,
    /// Its junction.
    pub junction: usize,
    /// The run directory.
    pub run_dir: PathBuf,
}

/// What the manager heard, before the fault model: requests that passed
/// the checks (each with its vehicle's passage), and the rejected ones by
/// cause.
struct Inbox {
    channel: Channel<Inbound>,
    rejected: BTreeMap<String, u64>,
    received: u64,
}

/// A vehicle's word to its manager that passed the checks.
#[derive(Clone, Debug)]
enum Inbound {
    /// A request, with the vehicle's passage.
    Ask(Request, Passage),
    /// Out of the junction.
    Done(Done),
}

/// Whether a message of vehicle `id` about `junction`, heard on `key`,
/// came on that vehicle's own request key of this manager's junction.
fn on_own_key(
    key: &str,
    id: &VehicleId,
    about: u32,
    keys: &Keys,
    junction: usize,
) -> Result<(), &'static str> {
    match keys.family(key) {
        Some(Family::Request(j, of))
            if j == junction && of == id.as_str() && about as usize == junction =>
        {
            Ok(())
        }
        _ => Err("forged_id"),
    }
}

/// Whether `req`, heard on `key`, is a request this manager can book: on
/// its own vehicle's key, of a vehicle of the run whose route passes the
/// junction, at a possible speed. The vehicle's passage, or the cause.
fn check<'a>(
    key: &str,
    req: &Request,
    keys: &Keys,
    junction: usize,
    route_of: &BTreeMap<VehicleId, usize>,
    passages: &'a [Vec<Passage>],
    v_max: f64,
) -> Result<&'a Passage, &'static str> {
    on_own_key(key, &req.id, req.junction, keys, junction)?;
    let route = *route_of.get(&req.id).ok_or("unknown_vehicle")?;
    let passage = passages
        .get(route)
        .and_then(|ps| ps.iter().find(|p| p.junction == junction))
        .ok_or("wrong_junction")?;
    if !(0.0..=v_max + 0.05).contains(&req.speed_mps) || req.arrive_s < 0.0 {
        return Err("impossible_request");
    }
    Ok(passage)
}

async fn publish(
    session: &Session,
    key: String,
    msg: &Message,
    sent: &mut wire::Sent,
    family: &'static str,
) -> Result<(), WorldError> {
    let payload = wire::encode_counted(msg, sent, family);
    session
        .put(key, payload)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(bus)
}

/// Runs junction `cfg.junction`'s manager until the launcher says the run
/// is over (`over`, once the world has ended) or `shutdown` resolves.
pub async fn run_manager(
    cfg: ManagerConfig,
    session: Session,
    shutdown: impl Future<Output = ()>,
) -> Result<(), WorldError> {
    let m = &cfg.manifest;
    let j = cfg.junction;
    let keys = Keys::new(&m.prefix);
    let road = RunRoad::new(&m.scenario).map_err(WorldError::Road)?;
    let of_point = junctions(&road);
    if !of_point.contains(&j) {
        return Err(WorldError::Road(format!(
            "no junction {j}: the road has {}",
            of_point.iter().max().map_or(0, |x| x + 1)
        )));
    }
    let passages = Arc::new(passages(&road, &of_point));
    let route_of: Arc<BTreeMap<VehicleId, usize>> = Arc::new(
        m.demand
            .iter()
            .map(|a| (a.id.clone(), a.route_index))
            .collect(),
    );
    let p = m.scenario.params;
    let me = VehicleId::new(manager_name(j));
    tracing::info!(junction = j, seed = m.seed, "manager starting");

    let inbox = Arc::new(Mutex::new(Inbox {
        channel: Channel::new(me.clone(), m),
        rejected: BTreeMap::new(),
        received: 0,
    }));
    let (ib, ks, ps, rs) = (
        Arc::clone(&inbox),
        keys.clone(),
        Arc::clone(&passages),
        Arc::clone(&route_of),
    );
    let _requests = session
        .declare_subscriber(keys.requests_to(j))
        .callback(move |sample| {
            let Ok(mut ib) = ib.lock() else { return };
            ib.received += 1;
            let key = sample.key_expr().as_str();
            let cause = match wire::decode(&sample.payload().to_bytes()) {
                Ok(Message::Request(req)) => {
                    match check(key, &req, &ks, j, &rs, &ps, p.v_max_mps) {
                        Ok(passage) => {
                            let (id, k, passage) = (req.id.clone(), req.k, passage.clone());
                            let link = VehicleId::new(format!("{id}@reserve"));
                            let mut fields = serde_json::Map::new();
                            fields.insert("message".into(), json!("request"));
                            fields.insert("request_k".into(), json!(k));
                            let ask = Inbound::Ask(req, passage);
                            ib.channel.admit(ask, &id, &link, k, Instant::now(), fields);
                            return;
                        }
                        Err(cause) => cause,
                    }
                }
                Ok(Message::Done(done)) => {
                    let known = rs.contains_key(&done.id);
                    match on_own_key(key, &done.id, done.junction, &ks, j) {
                        Ok(()) if known => {
                            let (id, k) = (done.id.clone(), done.k);
                            let link = VehicleId::new(format!("{id}@reserve"));
                            let mut fields = serde_json::Map::new();
                            fields.insert("message".into(), json!("done"));
                            fields.insert("done_k".into(), json!(k));
                            let word = Inbound::Done(done);
                            ib.channel
                                .admit(word, &id, &link, k, Instant::now(), fields);
                            return;
                        }
                        Ok(()) => "unknown_vehicle",
                        Err(cause) => cause,
                    }
                }
                Ok(_) => "wrong_kind",
                Err(e) => e.cause(),
            };
            *ib.rejected.entry(cause.to_owned()).or_default() += 1;
        })
        .await
        .map_err(bus)?;
    let (ctx, mut crx) = mpsc::unbounded_channel::<Tick>();
    let _clock = session
        .declare_subscriber(keys.clock())
        .callback(move |sample| {
            if let Ok(Message::Tick(t)) = wire::decode(&sample.payload().to_bytes()) {
                let _ = ctx.send(t);
            }
        })
        .await
        .map_err(bus)?;
    let (otx, mut orx) = mpsc::unbounded_channel::<()>();
    let _over = session
        .declare_subscriber(keys.over())
        .callback(move |_| {
            let _ = otx.send(());
        })
        .await
        .map_err(bus)?;
    let dir = cfg.run_dir.join("managers");
    std::fs::create_dir_all(&dir)?;
    std::fs::create_dir_all(cfg.run_dir.join("agents"))?;
    let mut audit = BufWriter::new(File::create(dir.join(format!("{j}.jsonl")))?);
    let mut faults_out = BufWriter::new(File::create(
        cfg.run_dir
            .join("agents")
            .join(format!("{}.faults.jsonl", manager_name(j))),
    )?);
    let _token = session
        .liveliness()
        .declare_token(keys.manager_alive(j))
        .await
        .map_err(bus)?;

    let mut book = Manager::new();
    let mut sent = wire::Sent::new();
    let (mut granted, mut rejected, mut ticks) = (0u64, 0u64, 0u64);
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let tick = tokio::select! {
            t = crx.recv() => match t { Some(t) => t, None => break },
            _ = orx.recv() => break,
            _ = &mut shutdown => break,
        };
        ticks += 1;
        let (due, faults) = {
            let mut ib = inbox
                .lock()
                .map_err(|_| WorldError::Bus("manager inbox poisoned".into()))?;
            let due = ib.channel.due(tick.k, Instant::now());
            (due, ib.channel.take_records(tick.k))
        };
        for f in faults {
            writeln!(faults_out, "{f}")?;
        }
        // first the Done words (in a fixed order), then the bookings
        // overdue for long, then the requests by (stamp, vehicle)
        let (mut dones, mut asks) = (Vec::new(), Vec::new());
        for word in due {
            match word {
                Inbound::Done(d) => dones.push(d),
                Inbound::Ask(req, passage) => asks.push((req, passage)),
            }
        }
        dones.sort_by(|a, b| a.k.cmp(&b.k).then_with(|| a.id.cmp(&b.id)));
        for d in dones {
            if book.done(&d.id, d.request_k) {
                writeln!(
                    audit,
                    "{}",
                    json!({"k": tick.k, "t": tick.t, "id": d.id, "request_k": d.request_k, "done": true})
                )?;
            }
        }
        asks.sort_by(|(a, _), (b, _)| a.k.cmp(&b.k).then_with(|| a.id.cmp(&b.id)));
        for id in book.expire(tick.t) {
            writeln!(
                audit,
                "{}",
                json!({"k": tick.k, "t": tick.t, "id": id, "expired": true})
            )?;
        }
        for (req, passage) in asks {
            let ok = book.handle(&req, &passage, tick.t, &p);
            if ok {
                granted += 1;
            } else {
                rejected += 1;
            }
            writeln!(
                audit,
                "{}",
                json!({"k": tick.k, "t": tick.t, "id": req.id, "request_k": req.k,
                       "arrive_s": req.arrive_s, "speed_mps": req.speed_mps, "granted": ok})
            )?;
            let reply = Reply {
                id: req.id.clone(),
                k: tick.k,
                junction: j as u32,
                request_k: req.k,
                granted: ok,
                arrive_s: req.arrive_s,
                speed_mps: req.speed_mps,
            };
            let key = keys.reply(j, &req.id);
            publish(&session, key, &Message::Reply(reply), &mut sent, "reply").await?;
        }
        audit.flush()?;
        faults_out.flush()?;
        let ready = Message::Tick(tick);
        publish(&session, keys.ready(j), &ready, &mut sent, "ready").await?;
    }
    write_counts(&cfg, j, &inbox, &sent, granted, rejected, ticks)?;
    Ok(())
}

fn write_counts(
    cfg: &ManagerConfig,
    j: usize,
    inbox: &Mutex<Inbox>,
    sent: &wire::Sent,
    granted: u64,
    rejected: u64,
    ticks: u64,
) -> Result<(), WorldError> {
    let (received, rejected_messages) = inbox
        .lock()
        .map(|ib| (ib.received, ib.rejected.clone()))
        .unwrap_or_default();
    let body = json!({
        "junction": j, "ticks": ticks, "granted": granted, "rejected": rejected,
        "received": received, "rejected_messages": rejected_messages,
        "sent": sent.iter().map(|(f, (n, b))| ((*f).to_owned(), json!({"messages": n, "bytes": b})))
            .collect::<serde_json::Map<String, serde_json::Value>>(),
    });
    let path = cfg.run_dir.join("managers").join(format!("{j}.json"));
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, body.to_string())?;
    std::fs::rename(&tmp, &path)?;
    Ok(())
}
