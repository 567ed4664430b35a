//! The tick loop ([`run`]): per tick, insertions, odometry and the clock,
//! commands, integration, the referee's checks and the trajectories.

use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::future::Future;
use std::io::{BufWriter, Write};
use std::time::Duration;

use etiquette_common::consensus::Policy;
use etiquette_common::dynamics::{step, VehicleState};
use etiquette_common::keys::{cell_of, Keys};
use etiquette_common::reservation::junction_count;
use etiquette_common::run::{agent_wanted, ClockMode, RunRoad, AGENTS_QUEUED_PER_LANE};
use etiquette_common::scenario::Arrival;
use etiquette_common::separation::{check_separation, Footprint};
use etiquette_common::wire::{self, Beacon, Lead, Message, Odometry, Tick};
use etiquette_common::VehicleId;
use serde_json::json;
use tokio::sync::mpsc;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Session;

use crate::inbound::{apply, drain, Inbound, Tokens};
use crate::lost::{behind_lost, lost_vehicle_accel};
use crate::record::Record;
use crate::report::PhaseClock;
use crate::sensor::ahead;
use crate::{
    bus, round6, Status, Vehicle, WorldConfig, WorldError, WorldReport, DEADLOCK_S, STILL_MPS,
};

/// A standstill being watched: since when (s), and whether it was recorded.
#[derive(Debug, Default)]
struct Stall {
    since: Option<f64>,
    recorded: bool,
}

/// One message on the bus, blocking rather than dropping when congested:
/// lockstep relies on every message arriving.
async fn publish(session: &Session, key: String, msg: &Message) -> Result<(), WorldError> {
    session
        .put(key, wire::encode(msg))
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(bus)
}

/// Runs the world until every vehicle has left, the scenario's time is up,
/// or `shutdown` resolves.
pub async fn run(
    cfg: WorldConfig,
    session: Session,
    shutdown: impl Future<Output = ()>,
) -> Result<WorldReport, WorldError> {
    let m = &cfg.manifest;
    let keys = Keys::new(&m.prefix);
    let road = RunRoad::new(&m.scenario).map_err(WorldError::Road)?;
    let p = m.scenario.params;
    let dt = p.tick_s;
    let end_t = m.scenario.end_s();
    let ready_lead_s = etiquette_common::run::agent_ready_lead_s(m);
    tracing::info!(seed = m.seed, prefix = %m.prefix, vehicles = m.demand.len(), "world starting");

    let (tx, mut rx) = mpsc::unbounded_channel::<Inbound>();
    let txc = tx.clone();
    let cmd_sub = session
        .declare_subscriber(keys.cmd_all())
        .callback(move |sample| {
            let id = VehicleId::new(Keys::last_chunk(sample.key_expr().as_str()));
            let msg = match wire::decode(&sample.payload().to_bytes()) {
                Ok(Message::Command(c)) => Inbound::Command(id, c.k, c.accel),
                Ok(_) => Inbound::Rejected("wrong_kind"),
                Err(e) => Inbound::Rejected(e.cause()),
            };
            let _ = txc.send(msg);
        })
        .await
        .map_err(bus)?;
    let txa = tx.clone();
    let alive_sub = session
        .liveliness()
        .declare_subscriber(keys.alive_all())
        .history(true)
        .callback(move |sample| {
            let id = VehicleId::new(Keys::last_chunk(sample.key_expr().as_str()));
            let _ = txa.send(Inbound::Alive(id, sample.kind() == SampleKind::Put));
        })
        .await
        .map_err(bus)?;

    // under `--policy reservation`, the junctions' managers: the clock
    // waits for each one's word every tick, while its token is up
    let managers = if m.policy == Policy::Reservation {
        junction_count(&road)
    } else {
        0
    };
    let mut manager_subs = Vec::new();
    if managers > 0 {
        let txr = tx.clone();
        manager_subs.push(
            session
                .declare_subscriber(keys.ready_all())
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    let j = key.rsplit('/').nth(1).and_then(|j| j.parse().ok());
                    match (j, wire::decode(&sample.payload().to_bytes())) {
                        (Some(j), Ok(Message::Tick(t))) => {
                            let _ = txr.send(Inbound::Ready(j, t.k));
                        }
                        _ => {
                            let _ = txr.send(Inbound::Rejected("bad_ready"));
                        }
                    }
                })
                .await
                .map_err(bus)?,
        );
    }
    let txm = tx.clone();
    let _manager_tokens = if managers > 0 {
        Some(
            session
                .liveliness()
                .declare_subscriber(keys.manager_alive_all())
                .history(true)
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    if let Some(j) = key.rsplit('/').nth(1).and_then(|j| j.parse().ok()) {
                        let _ =
                            txm.send(Inbound::ManagerAlive(j, sample.kind() == SampleKind::Put));
                    }
                })
                .await
                .map_err(bus)?,
        )
    } else {
        None
    };

    std::fs::create_dir_all(&cfg.run_dir)?;
    let mut rec = Record {
        traj: BufWriter::new(File::create(cfg.run_dir.join("trajectories.csv"))?),
        events: BufWriter::new(File::create(cfg.run_dir.join("events.jsonl"))?),
        dt,
    };
    writeln!(rec.traj, "k,t,id,route,s,v,a,x,y,heading")?;

    let mut report = WorldReport::default();
    let mut tokens = Tokens::default();
    let mut vehicles: Vec<Vehicle> = Vec::new();
    let mut index: BTreeMap<VehicleId, usize> = BTreeMap::new();
    // Arrivals not yet inserted, per entry lane (routes that start at the
    // same point share one queue), in time order.
    let lane_of = |r: usize| road.entry_lane(r);
    let mut queues: Vec<VecDeque<Arrival>> = vec![VecDeque::new(); road.layout.lanes.len()];
    // when (s) each queued vehicle's agent was first wanted up
    let mut wanted_since: BTreeMap<VehicleId, f64> = BTreeMap::new();
    for a in &m.demand {
        if let Some(q) = queues.get_mut(lane_of(a.route_index)) {
            q.push_back(a.clone());
        }
    }
    let mut stall = Stall::default();
    // since when (s) driven vehicles have been in the network and none left
    let mut no_progress_since: Option<f64> = None;
    let cell = (p.length_m.hypot(p.width_m) + p.epsilon_m).max(m.scenario.sensing.cell_m);
    let mut shutdown = std::pin::pin!(shutdown);
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(dt));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);

    // every manager up before the first tick, or known missing
    if managers > 0 {
        let deadline = tokio::time::Instant::now() + cfg.agent_timeout;
        while tokens.managers.len() < managers {
            tokio::select! {
                msg = rx.recv() => match msg {
                    Some(msg) => apply(msg, &mut tokens, &mut vehicles, &index, &mut report, 0, None),
                    None => return Err(WorldError::Bus("inbound channel closed".into())),
                },
                _ = tokio::time::sleep_until(deadline) => {
                    for j in (0..managers).filter(|j| !tokens.managers.contains_key(j)) {
                        tracing::warn!(junction = j, "reservation manager never came up");
                        rec.event(0, 0.0, "manager_lost", json!({"junction": j, "never_up": true}))?;
                        tokens.managers_gone.insert(j, 0);
                        report.managers_lost.push(j);
                    }
                    break;
                }
                _ = &mut shutdown => return Err(WorldError::Interrupted),
            }
        }
    }
    let mut k: u64 = 0;
    let mut clock = PhaseClock::default();
    loop {
        let t = k as f64 * dt;
        clock.lap("record");
        drain(
            &mut rx,
            &mut tokens,
            &mut vehicles,
            &index,
            &mut report,
            k,
            None,
        );
        // 0. every agent due soon must be up before the clock moves on
        // (`agent_ready_lead_s`): its subscriptions then hear every beacon
        // its first decisions use.
        // Only the first few of each lane's queue hold a process
        // (`AGENTS_QUEUED_PER_LANE`): the launcher spawns by the same rule.
        let wanted: Vec<&Arrival> = queues
            .iter()
            .flat_map(|q| {
                q.iter()
                    .enumerate()
                    .take(AGENTS_QUEUED_PER_LANE)
                    .filter(|&(ahead, a)| agent_wanted(a.time_s, ahead, t, ready_lead_s))
                    .map(|(_, a)| a)
            })
            .collect();
        for a in wanted {
            wanted_since.entry(a.id.clone()).or_insert(t);
            let deadline = tokio::time::Instant::now() + cfg.agent_timeout;
            // an agent that came up and died before its vehicle entered
            // does not hold the clock: its vehicle enters lost
            while !tokens.up.contains(&a.id) && !tokens.gone_before_entry.contains(&a.id) {
                tokio::select! {
                    msg = rx.recv() => match msg {
                        Some(msg) => apply(msg, &mut tokens, &mut vehicles, &index, &mut report, k, None),
                        None => return Err(WorldError::Bus("inbound channel closed".into())),
                    },
                    _ = tokio::time::sleep_until(deadline) => {
                        // it never came up (it died first, or hangs): its
                        // vehicle enters lost, as one whose agent died
                        // while it queued, and the run goes on
                        tracing::warn!(id = %a.id, "agent never declared its liveliness token: its vehicle enters lost");
                        rec.event(k, t, "agent_missing", json!({"id": a.id, "waited_s": round6(cfg.agent_timeout.as_secs_f64())}))?;
                        tokens.gone_before_entry.insert(a.id.clone());
                        report.never_up.push(a.id.to_string());
                    }
                    _ = &mut shutdown => return Err(WorldError::Interrupted),
                }
            }
        }
        clock.lap("ready");
        // 1. insertions
        for (lane, q) in queues.iter_mut().enumerate() {
            while let Some(a) = q.front() {
                if a.time_s > t + 1e-9 {
                    break;
                }
                let r = a.route_index;
                let clear = vehicles
                    .iter()
                    .filter(|v| lane_of(v.route) == lane && v.status != Status::Done)
                    .map(|v| v.state.s - p.length_m)
                    .fold(f64::INFINITY, f64::min);
                let need = p.gap_min_m + a.speed_mps * a.speed_mps / (2.0 * p.b_comf_mps2);
                // its agent must have been wanted up for the ready lead (a
                // tick's rounding allowed, so that a vehicle with nobody
                // queued ahead enters at its arrival, its agent up since
                // the first tick of its lead): it heard what its first
                // decisions use
                let ready = wanted_since
                    .get(&a.id)
                    .is_some_and(|&w| w <= (t - ready_lead_s + dt).max(0.0) + 1e-9);
                if clear < need || !ready {
                    break;
                }
                let zones = road
                    .zones_on(r)
                    .iter()
                    .map(|z| (z.zone, z.member, false, false))
                    .collect();
                // its agent came up and died while it queued: it enters
                // as any lost vehicle is, braked and beaconed by the world
                let lost = tokens.gone_before_entry.contains(&a.id);
                index.insert(a.id.clone(), vehicles.len());
                vehicles.push(Vehicle {
                    id: a.id.clone(),
                    route: r,
                    state: VehicleState {
                        s: 0.0,
                        v: a.speed_mps,
                        a: 0.0,
                    },
                    status: if lost { Status::Lost } else { Status::Active },
                    cmd: None,
                    zones,
                    done_sent: false,
                    arrival_s: a.time_s,
                });
                report.inserted += 1;
                rec.event(k, t, "spawn", json!({"id": a.id, "route": r, "arrival_s": a.time_s, "speed_mps": a.speed_mps}))?;
                if lost {
                    report.lost.push(a.id.to_string());
                    tracing::warn!(id = %a.id, "agent lost before its vehicle entered: braking it");
                    rec.event(
                        k,
                        t,
                        "agent_lost",
                        json!({"id": a.id, "s": 0.0, "v": a.speed_mps, "before_entry": true}),
                    )?;
                }
                wanted_since.remove(&a.id);
                q.pop_front();
            }
        }
        let queued_now = queues
            .iter()
            .flatten()
            .filter(|a| a.time_s <= t + 1e-9)
            .count();
        report.peak_queued_outside = report.peak_queued_outside.max(queued_now);
        let in_network = vehicles.iter().filter(|v| v.status != Status::Done).count();
        report.peak_in_network = report.peak_in_network.max(in_network);
        // 2. odometry, then the clock
        let ahead = ahead(&vehicles, &road, &p);
        let leads: Vec<Option<Lead>> = ahead
            .iter()
            .map(|a| {
                a.map(|(gap_m, j)| Lead {
                    gap_m,
                    v: vehicles[j].state.v,
                })
            })
            .collect();
        clock.lap("prepare");
        for (v, &lead) in vehicles.iter_mut().zip(&leads) {
            if v.status == Status::Done && v.done_sent {
                continue;
            }
            let done = v.status == Status::Done;
            let odom = Odometry {
                k,
                s: v.state.s,
                v: v.state.v,
                a: v.state.a,
                done,
                lead,
            };
            publish(&session, keys.odom(&v.id), &Message::Odometry(odom)).await?;
            v.done_sent = done;
        }
        // A vehicle whose agent is gone is still there to be seen: the
        // world stands in for the others' perception of it and keeps its
        // beacon going (same key, same message), before this tick's
        // commands, so that the lockstep snapshot argument still holds.
        for v in vehicles.iter().filter(|v| v.status == Status::Lost) {
            let pose = road.routes[v.route].path.pose_at(v.state.s);
            let beacon = Beacon {
                id: v.id.clone(),
                k,
                route: v.route as u32,
                s: v.state.s,
                v: v.state.v,
                a: v.state.a,
                x: pose.position.x,
                y: pose.position.y,
                heading: pose.heading,
                length: p.length_m,
                entered_at: v.arrival_s,
                hazard: true,
            };
            let (cx, cy) = cell_of(pose.position.x, pose.position.y, m.scenario.sensing.cell_m);
            publish(
                &session,
                keys.beacon(cx, cy, &v.id),
                &Message::Beacon(beacon),
            )
            .await?;
        }
        publish(&session, keys.clock(), &Message::Tick(Tick { k, t })).await?;
        let pending_arrivals = queues.iter().any(|q| !q.is_empty());
        if t >= end_t || (!pending_arrivals && vehicles.iter().all(|v| v.status != Status::Active))
        {
            // Time is up: release every agent still driving or still queued.
            let driving = vehicles
                .iter()
                .filter(|v| v.status == Status::Active)
                .map(|v| (v.id.clone(), v.state));
            let queued = queues
                .iter()
                .flatten()
                .map(|a| (a.id.clone(), VehicleState::default()));
            for (id, st) in driving.chain(queued).collect::<Vec<_>>() {
                let odom = Odometry {
                    k,
                    s: st.s,
                    v: st.v,
                    a: st.a,
                    done: true,
                    lead: None,
                };
                publish(&session, keys.odom(&id), &Message::Odometry(odom)).await?;
            }
            report.ticks = k;
            report.sim_s = round6(t);
            report.queued_outside_at_end = queues.iter().map(VecDeque::len).sum();
            report.in_network_at_end = vehicles.iter().filter(|v| v.status != Status::Done).count();
            clock.lap("publish");
            report.tick_ms = clock.per_tick_ms(k);
            break;
        }
        clock.lap("publish");
        // 3. commands
        match m.mode {
            ClockMode::Lockstep => {
                let deadline = tokio::time::Instant::now() + cfg.agent_timeout;
                loop {
                    let waiting = vehicles
                        .iter()
                        .any(|v| v.status == Status::Active && v.cmd.is_none_or(|(ck, _)| ck != k))
                        || tokens.managers.values().any(|r| r.is_none_or(|rk| rk < k));
                    if !waiting {
                        break;
                    }
                    tokio::select! {
                        msg = rx.recv() => match msg {
                            Some(msg) => apply(msg, &mut tokens, &mut vehicles, &index, &mut report, k, Some(&mut rec)),
                            None => return Err(WorldError::Bus("inbound channel closed".into())),
                        },
                        _ = tokio::time::sleep_until(deadline) => {
                            report.unresponsive += 1;
                            let mut silent: Vec<String> = vehicles.iter().filter(|v| v.status == Status::Active && v.cmd.is_none_or(|(ck, _)| ck != k)).map(|v| v.id.to_string()).collect();
                            silent.extend(tokens.managers.iter().filter(|(_, r)| r.is_none_or(|rk| rk < k)).map(|(j, _)| etiquette_common::reservation::manager_name(*j)));
                            rec.event(k, t, "unresponsive", json!({"ids": silent}))?;
                            break;
                        }
                        _ = &mut shutdown => return Err(WorldError::Interrupted),
                    }
                }
            }
            ClockMode::Realtime => {
                tokio::select! {
                    _ = ticker.tick() => {}
                    _ = &mut shutdown => return Err(WorldError::Interrupted),
                }
                drain(
                    &mut rx,
                    &mut tokens,
                    &mut vehicles,
                    &index,
                    &mut report,
                    k,
                    Some(&mut rec),
                );
            }
        }
        clock.lap("commands");
        // 4. integrate (a lost vehicle follows what its range sensor saw at
        // the tick's start, as an agent's command does)
        for (i, v) in vehicles.iter_mut().enumerate() {
            if v.status == Status::Done {
                continue;
            }
            let u = match (v.status, v.cmd) {
                (Status::Lost, _) => lost_vehicle_accel(v, leads.get(i).copied().flatten(), &p),
                (_, Some((ck, u))) if ck == k || m.mode == ClockMode::Realtime => u,
                _ => -p.b_max_mps2,
            };
            v.state = step(v.state, u, dt, &p);
        }
        let t1 = (k + 1) as f64 * dt;
        clock.lap("integrate");
        // 5. standstill, zone events, completions, separation
        let driven = vehicles.iter().any(|v| v.status == Status::Active);
        let moving = vehicles
            .iter()
            .any(|v| v.status != Status::Done && v.state.v > STILL_MPS);
        if driven && !moving {
            let since = *stall.since.get_or_insert(t1);
            report.longest_standstill_s = report.longest_standstill_s.max(round6(t1 - since));
            if !stall.recorded && t1 - since >= DEADLOCK_S - 1e-9 {
                stall.recorded = true;
                report.deadlocks += 1;
                // nothing moves: the chains of vehicles ahead are as they
                // were at the odometry
                let behind = behind_lost(&vehicles, &ahead);
                let only_lost = vehicles
                    .iter()
                    .zip(&behind)
                    .all(|(v, &b)| v.status != Status::Active || b);
                if only_lost {
                    report.deadlocks_behind_lost += 1;
                }
                let who: Vec<_> = vehicles
                    .iter()
                    .zip(&behind)
                    .filter(|(v, _)| v.status != Status::Done)
                    .map(|(v, &b)| json!({"id": v.id, "route": v.route, "s": round6(v.state.s), "lost": v.status == Status::Lost, "behind_lost": b}))
                    .collect();
                tracing::warn!(
                    t = t1,
                    vehicles = who.len(),
                    "deadlock: nothing has moved for {DEADLOCK_S} s"
                );
                rec.event(
                    k + 1,
                    t1,
                    "deadlock",
                    json!({"since": round6(since), "behind_lost": only_lost, "vehicles": who}),
                )?;
            }
        } else {
            stall = Stall::default();
        }
        let mut left = false;
        for v in vehicles.iter_mut() {
            if v.status == Status::Done {
                continue;
            }
            for z in v.zones.iter_mut() {
                if !z.2 && v.state.s >= z.1.entry {
                    z.2 = true;
                    rec.event(
                        k + 1,
                        t1,
                        "enter_zone",
                        json!({"id": v.id, "point": z.0, "route": v.route, "v": round6(v.state.v)}),
                    )?;
                }
                if z.2 && !z.3 && v.state.s - p.length_m >= z.1.exit {
                    z.3 = true;
                    rec.event(
                        k + 1,
                        t1,
                        "exit_zone",
                        json!({"id": v.id, "point": z.0, "route": v.route}),
                    )?;
                }
            }
            let len = road.routes[v.route].path.length();
            if v.state.s - p.length_m > len {
                v.status = Status::Done;
                report.completed += 1;
                report.last_done_s = Some(round6(t1));
                left = true;
                rec.event(k + 1, t1, "done", json!({"id": v.id}))?;
            }
        }
        // progress: the time since a vehicle last left, while vehicles
        // driven by their agents (not stopped behind a lost one) are in
        // the network
        let behind = behind_lost(&vehicles, &ahead);
        let waiting = vehicles
            .iter()
            .zip(&behind)
            .any(|(v, &b)| v.status == Status::Active && !b);
        no_progress_since = match (waiting, left) {
            (false, _) => None,
            (true, true) => Some(t1),
            (true, false) => Some(no_progress_since.unwrap_or(t1)),
        };
        if let Some(since) = no_progress_since {
            report.longest_no_progress_s = report.longest_no_progress_s.max(round6(t1 - since));
        }
        let present: Vec<(VehicleId, Footprint)> = vehicles
            .iter()
            .filter(|v| v.status != Status::Done)
            .map(|v| {
                (
                    v.id.clone(),
                    Footprint::on_route(
                        &road.routes[v.route].path,
                        v.state.s,
                        p.length_m,
                        p.width_m,
                    ),
                )
            })
            .collect();
        let sep = check_separation(&present, p.epsilon_m, cell);
        if let Some(min) = &sep.min {
            report.min_separation_m = Some(
                report
                    .min_separation_m
                    .map_or(min.distance_m, |m: f64| m.min(min.distance_m)),
            );
        }
        for viol in &sep.violations {
            report.violations += 1;
            rec.event(
                k + 1,
                t1,
                "violation",
                json!({"a": viol.a, "b": viol.b, "distance_m": round6(viol.distance_m)}),
            )?;
        }
        if !sep.violations.is_empty() {
            // visible at once to whoever watches the run (the progress line)
            rec.events.flush()?;
        }
        clock.lap("check");
        // 6. trajectories
        for v in vehicles.iter().filter(|v| v.status != Status::Done) {
            let pose = road.routes[v.route].path.pose_at(v.state.s);
            writeln!(
                rec.traj,
                "{},{:.2},{},{},{:.4},{:.4},{:.4},{:.3},{:.3},{:.4}",
                k + 1,
                t1,
                v.id,
                v.route,
                v.state.s,
                v.state.v,
                v.state.a,
                pose.position.x,
                pose.position.y,
                pose.heading
            )?;
        }
        k += 1;
    }
    rec.traj.flush()?;
    rec.events.flush()?;
    report.min_separation_m = report.min_separation_m.map(round6);
    std::fs::write(
        cfg.run_dir.join("world.json"),
        serde_json::to_vec_pretty(&report).unwrap_or_default(),
    )?;
    drop(cmd_sub);
    drop(alive_sub);
    drop(manager_subs);
    tracing::info!(
        ticks = report.ticks,
        violations = report.violations,
        "world done"
    );
    Ok(report)
}
