//! `etiquette run`: the launcher.
//!
//! Validates the scenario, draws the demand from the seed, writes the
//! manifest, opens the embedded zenoh router (unless `--connect` names
//! external ones), starts `etiquette world` and one `etiquette agent` per
//! vehicle shortly before its arrival, reaps every child, merges the run
//! record into `summary.json`, judges its [`Outcome`] and returns it.
//! Children are spawned with `kill_on_drop`, and on Ctrl-C or any failure
//! every child still running is killed and reaped: no orphans.
//!
//! An agent that dies on its own (a signal, a panic, an abort, a non-zero
//! exit) is treated like one killed by an injected `--crash`: the world
//! brakes its vehicle when its liveliness token vanishes and the run goes
//! on; the launcher records an `agent_died` event and the cause in
//! `summary.lost_causes`, writes `summary.json` and `report.html`, and
//! returns the outcome with the failure in [`RunOutcome::failures`] (the
//! command then exits 2 after the verdict). Only a failure of the world
//! (or of a spawn) leaves no record.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::future::Future;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use etiquette_common::consensus::Policy;
use etiquette_common::keys::{valid_run_prefix, Keys};
use etiquette_common::run::{
    agent_ready_lead_s, agent_wanted, BusSecurity, ClockMode, Manifest, RunRoad,
    AGENTS_QUEUED_PER_LANE,
};
use etiquette_common::scenario::Scenario;
use etiquette_common::wire::{self, Message};
use tokio::process::Child;
use tokio::sync::mpsc;

use crate::bus::{self, BusMode};
use crate::outcome::{classify, Evidence};
use crate::security::RunSecurity;
use crate::summary::summarize;
use progress::Progress;
pub use shard::Shard;

mod children;
mod options;
mod progress;
mod shard;

pub use children::CHILD_ZENOH_RUNTIME;
use children::{
    died_event, kill_all, own_cpu_s, spawn_child, stop_managers, stop_world, wait_world,
};
pub use options::{
    DriverOverrides, FaultOverrides, Finished, PartOutcome, RunError, RunOptions, RunOutcome,
    Security,
};

/// How many ports of its own choosing the launcher tries for its router.
const PORT_ATTEMPTS: u32 = 5;

/// Simulated seconds by which an agent is started before the world needs
/// it up (`agent_ready_lead_s` before its arrival).
pub const SPAWN_MARGIN_S: f64 = 1.0;

/// Runs a scenario as processes; see the module doc.
pub async fn run(
    opts: RunOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<Finished, RunError> {
    let mut scenario = Scenario::load(&opts.scenario).map_err(|e| e.to_string())?;
    scenario.faults = opts.faults.apply(&scenario.faults);
    let origin = opts.scenario.display();
    if let Some(drain_s) = opts.drain_s {
        scenario.drain_s = drain_s;
        scenario
            .validate(&format!("{origin} (--drain-s)"))
            .map_err(|e| e.to_string())?;
    }
    scenario
        .faults
        .validate()
        .map_err(|e| format!("{origin}: {e}"))?;
    if opts.mode == ClockMode::Lockstep {
        scenario
            .faults
            .validate_lockstep()
            .map_err(|e| format!("{origin}: {e}"))?;
    }
    scenario.drivers = opts.drivers.apply(&scenario.drivers);
    scenario
        .drivers
        .validate(scenario.params.xi)
        .map_err(|e| format!("{origin}: {} = {}: allowed {}", e.field, e.value, e.allowed))?;
    let seed = opts.seed.unwrap_or(scenario.seed);
    let demand = scenario.draw_demand(seed);
    // every driver's private ξ: the record keeps it (`drivers.json`), each
    // agent gets its own alone, and none is in the manifest
    let drivers = scenario.drivers.draw(seed, &demand, scenario.params.xi);
    for (i, c) in scenario.faults.crash.iter().enumerate() {
        if !demand.iter().any(|a| a.id == c.vehicle) {
            return Err(format!(
                "{origin}: faults.crash[{i}].vehicle = {}: not a vehicle of this run's demand (seed {seed}: {} vehicles, v0001..)",
                c.vehicle,
                demand.len()
            ));
        }
    }
    tracing::info!(scenario = %scenario.name, seed, vehicles = demand.len(), "run starting");
    if let Some(s) = opts.shard {
        if opts.run_id.is_none() || opts.connect.is_empty() {
            return Err(format!(
                "--shard {}/{}: needs --run-id (the same on every shard) and --connect (this host's router)",
                s.index, s.count
            ));
        }
    }
    match (&opts.security, opts.connect.is_empty()) {
        (Security::Secured { .. }, false) => {
            return Err("--connect: a run on external routers cannot be secured by the launcher alone (their dictionary and access list are not its own); give it --credentials DIR drawn by `etiquette credentials` (and the routers the same), or add --insecure".into());
        }
        (Security::Given(_), true) => {
            return Err("--credentials: only for a run on external routers (--connect); the embedded router draws its own".into());
        }
        _ => {}
    }
    let policy_tag = match opts.policy {
        Policy::LeastAction => String::new(),
        other => format!("-{}", other.name()),
    };
    let run_dir = opts.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("{}-{seed}{policy_tag}", scenario.name))
    });
    // an earlier run's agents' logs and credentials are not this run's
    let old_bus = if matches!(opts.security, Security::Given(_)) {
        None
    } else {
        Some("bus")
    };
    for old in std::iter::once("agents").chain(old_bus) {
        if run_dir.join(old).exists() {
            std::fs::remove_dir_all(run_dir.join(old))
                .map_err(|e| format!("cannot clear {}: {e}", run_dir.display()))?;
        }
    }
    std::fs::create_dir_all(run_dir.join("logs"))
        .map_err(|e| format!("cannot create {}: {e}", run_dir.display()))?;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let prefix = match &opts.run_id {
        Some(id) if valid_run_prefix(id) => id.clone(),
        Some(id) => {
            return Err(format!(
                "--run-id {id:?}: not a key chunk (no '/', '*', '$', '#', '?', and not empty)"
            ))
        }
        None => format!("{}-{seed}-{}-{nanos}", scenario.name, std::process::id()),
    };
    if !valid_run_prefix(&prefix) {
        return Err(format!(
            "scenario name {:?} makes an invalid key prefix",
            scenario.name
        ));
    }
    let manifest = Manifest {
        scenario: scenario.clone(),
        seed,
        demand: demand.clone(),
        policy: opts.policy,
        mode: opts.mode,
        prefix: prefix.clone(),
        version: env!("CARGO_PKG_VERSION").to_owned(),
        bus: match opts.security {
            Security::Secured { .. } | Security::Given(_) => BusSecurity::Secured,
            Security::Insecure => BusSecurity::Insecure,
        },
    };
    let drivers_path = run_dir.join("drivers.json");
    std::fs::write(
        &drivers_path,
        serde_json::to_vec_pretty(&serde_json::json!({
            "mean_xi": scenario.drivers.mean_xi(scenario.params.xi),
            "impatience_per_s": scenario.drivers.impatience_per_s,
            "drivers": drivers,
        }))
        .map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("cannot write {}: {e}", drivers_path.display()))?;
    let manifest_path = run_dir.join("manifest.json");
    std::fs::write(
        &manifest_path,
        serde_json::to_vec_pretty(&manifest).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("cannot write {}: {e}", manifest_path.display()))?;

    let keys = Keys::new(&prefix);
    let ids: Vec<_> = demand.iter().map(|a| a.id.clone()).collect();
    let road = RunRoad::new(&scenario).map_err(|e| format!("road: {e}"))?;
    // under `--policy reservation`, a manager process per junction, run
    // by the launcher that runs the world
    let managers = match opts.policy {
        Policy::Reservation => etiquette_common::reservation::junction_count(&road),
        _ => 0,
    };
    let secrets = match &opts.security {
        Security::Secured { observer } => Some(RunSecurity::create(
            &run_dir.join("bus"),
            &keys,
            &ids,
            observer.clone(),
            0,
            opts.policy,
            managers,
        )?),
        Security::Given(dir) => {
            let s = RunSecurity::load(dir).map_err(|e| format!("--credentials: {e}"))?;
            s.check(&keys, &ids, opts.policy)
                .map_err(|e| format!("--credentials: {e}"))?;
            Some(s)
        }
        Security::Insecure => None,
    };
    // The bus: an embedded router, or external ones. A port of our own
    // choosing can be taken by another process between finding it free and
    // binding it (a sweep beside a test suite lost a run to that): then
    // choose again, a few times.
    let own_port = opts.connect.is_empty() && opts.listen.is_none();
    let mut attempt = 0;
    let (endpoints, session) = loop {
        attempt += 1;
        let endpoints = if opts.connect.is_empty() {
            let listen = match &opts.listen {
                Some(l) => l.clone(),
                None => format!("tcp/127.0.0.1:{}", bus::free_loopback_port()?),
            };
            vec![listen]
        } else {
            opts.connect.clone()
        };
        let mode = if opts.connect.is_empty() {
            BusMode::Router {
                listen: endpoints.clone(),
                connect: Vec::new(),
            }
        } else {
            BusMode::Client(endpoints.clone())
        };
        let mut config = bus::config(&mode)?;
        match (&secrets, &opts.security) {
            // a client of its host's router, as the launcher
            (Some(s), Security::Given(_)) => bus::authenticate(&mut config, &s.launcher)?,
            (Some(s), _) => bus::guard(&mut config, &s.dictionary, &s.acl)?,
            (None, _) => {}
        }
        match bus::open_config(config).await {
            Ok(session) => break (endpoints, session),
            Err(e)
                if own_port && attempt < PORT_ATTEMPTS && e.contains("Address already in use") =>
            {
                tracing::warn!(endpoint = %endpoints.join(" "), attempt, "the router's port was taken: choosing another");
            }
            Err(e) => return Err(e),
        }
    };
    if let (Some(s), Security::Secured { .. }, true) = (&secrets, &opts.security, opts.progress) {
        // the one place a generated password is shown
        let password = if s.observer_generated {
            format!(" password {}", s.observer.password())
        } else {
            String::new()
        };
        eprintln!(
            "bus secured: attach an outside tool to {} as user {}{password} (also in {}, 0600)",
            endpoints.join(" "),
            s.observer.user,
            s.observer_file.display()
        );
    }
    let (ttx, mut trx) = mpsc::unbounded_channel::<f64>();
    let _clock = session
        .declare_subscriber(keys.clock())
        .callback(move |s| {
            if let Ok(Message::Tick(t)) = wire::decode(&s.payload().to_bytes()) {
                let _ = ttx.send(t.t);
            }
        })
        .await
        .map_err(|e| format!("zenoh: {e}"))?;

    let exe =
        std::env::current_exe().map_err(|e| format!("cannot locate the etiquette binary: {e}"))?;
    let common_args = |sub: &str| -> Vec<String> {
        let mut a = vec![
            sub.to_owned(),
            "--run-dir".into(),
            run_dir.display().to_string(),
        ];
        for ep in &endpoints {
            a.push("--connect".into());
            a.push(ep.clone());
        }
        a
    };
    // this launcher's vehicles: all of them, or its shard's
    let mine: Vec<bool> = match opts.shard {
        Some(sh) => {
            let of_route = road
                .shards_of_routes(sh.count)
                .map_err(|e| format!("--shard {}/{}: {e}", sh.index, sh.count))?;
            demand
                .iter()
                .map(|a| of_route[a.route_index] == sh.index)
                .collect()
        }
        None => vec![true; demand.len()],
    };
    // shard 0 hears the others' records from the start
    let mut collector = match opts.shard {
        Some(sh) if sh.runs_the_world() && sh.count > 1 => {
            Some(shard::Collector::new(&session, &keys, &run_dir).await?)
        }
        _ => None,
    };
    let (over_tx, mut over_rx) = mpsc::unbounded_channel::<()>();
    let _over = session
        .declare_subscriber(keys.over())
        .callback(move |_| {
            let _ = over_tx.send(());
        })
        .await
        .map_err(|e| format!("zenoh: {e}"))?;
    let started = Instant::now();
    let mut world = if opts.shard.is_none_or(|sh| sh.runs_the_world()) {
        let mut world_args = common_args("world");
        world_args.push("--agent-timeout-s".into());
        world_args.push(opts.agent_timeout.as_secs_f64().to_string());
        let w = spawn_child(
            &exe,
            &world_args,
            &run_dir.join("logs").join("world.log"),
            secrets.as_ref().map(|s| &s.world),
        )?;
        tracing::info!(pid = w.id(), "world started");
        Some(w)
    } else {
        None
    };
    let mut manager_children: Vec<(String, Child)> = Vec::new();
    if world.is_some() {
        for j in 0..managers {
            let mut args = common_args("manager");
            args.push("--junction".into());
            args.push(j.to_string());
            let credential = match &secrets {
                Some(s) => Some(s.manager(j)?),
                None => None,
            };
            let name = etiquette_common::reservation::manager_name(j);
            let log = run_dir.join("logs").join(format!("{name}.log"));
            match spawn_child(&exe, &args, &log, credential) {
                Ok(c) => manager_children.push((name, c)),
                Err(e) => {
                    stop_world(&mut world).await;
                    kill_all(&mut manager_children).await;
                    return Err(e);
                }
            }
        }
        if managers > 0 {
            tracing::info!(managers, "reservation managers started");
        }
    }
    let mut agents: Vec<(String, Child)> = Vec::new();
    // Each entry lane's queue outside the network, as indices into the
    // demand in arrival order, as the world queues them; a vehicle leaves
    // it at its first odometry (the world has inserted it). Only the first
    // `AGENTS_QUEUED_PER_LANE` of each hold a process.
    let mut queues: Vec<VecDeque<usize>> = Vec::new();
    let mut lane_of_arrival: Vec<usize> = Vec::with_capacity(demand.len());
    for (i, a) in demand.iter().enumerate() {
        let lane = road.entry_lane(a.route_index);
        if queues.len() <= lane {
            queues.resize_with(lane + 1, Default::default);
        }
        queues[lane].push_back(i);
        lane_of_arrival.push(lane);
    }
    let index_of: BTreeMap<String, usize> = demand
        .iter()
        .enumerate()
        .map(|(i, a)| (a.id.to_string(), i))
        .collect();
    let mut spawned = vec![false; demand.len()];
    let mut spawned_count = 0usize;
    let (itx, mut irx) = mpsc::unbounded_channel::<String>();
    let seen = std::sync::Mutex::new(BTreeSet::<String>::new());
    let _inserted = session
        .declare_subscriber(keys.odom_all())
        .callback(move |s| {
            let id = Keys::last_chunk(s.key_expr().as_str()).to_owned();
            if let Ok(Message::Odometry(o)) = wire::decode(&s.payload().to_bytes()) {
                // the release at the end (`done`) of a vehicle still queued
                // is not an insertion
                let first = !o.done && seen.lock().is_ok_and(|mut seen| seen.insert(id.clone()));
                if first {
                    let _ = itx.send(id);
                }
            }
        })
        .await
        .map_err(|e| format!("zenoh: {e}"))?;
    // (vehicle, asked for at, due at): a crash asked for before its
    // vehicle arrives is due when it has (its token is then up, and the
    // world takes its vehicle over as lost)
    // (a crash of another shard's vehicle is that shard's to inject)
    let mut crash: Vec<(String, f64, f64)> = scenario
        .faults
        .crash
        .iter()
        .filter(|c| {
            demand
                .iter()
                .zip(&mine)
                .any(|(a, &m)| m && a.id == c.vehicle)
        })
        .map(|c| {
            let arrival = demand
                .iter()
                .find(|a| a.id == c.vehicle)
                .map_or(0.0, |a| a.time_s);
            (c.vehicle.to_string(), c.at_s, c.at_s.max(arrival))
        })
        .collect();
    let crashed = |id: &str| {
        scenario
            .faults
            .crash
            .iter()
            .any(|c| c.vehicle.as_str() == id)
    };
    let mut fault_events: Vec<serde_json::Value> = Vec::new();
    let mut failures: Vec<String> = Vec::new();
    // Agents that died on their own: id → cause; and why injected crashes
    // were lost.
    let mut died: BTreeMap<String, String> = BTreeMap::new();
    let mut crash_causes: BTreeMap<String, String> = BTreeMap::new();
    let mut last_t = 0.0_f64;
    let mut peak = 0usize;
    // agents started for vehicles still outside the network
    let agents_queued = |queues: &[VecDeque<usize>], spawned: &[bool]| {
        // only a queue's first few are ever spawned
        queues
            .iter()
            .flat_map(|q| q.iter().take(AGENTS_QUEUED_PER_LANE))
            .filter(|&&i| spawned[i])
            .count()
    };
    let mut peak_queued = 0usize;
    let mut shutdown = std::pin::pin!(shutdown);
    let spawn_lead_s = agent_ready_lead_s(&manifest) + SPAWN_MARGIN_S;
    let end_s = scenario.end_s();
    // the agents the world will want up, a margin early: the same rule
    let spawn_due = |t: f64,
                     queues: &[VecDeque<usize>],
                     agents: &mut Vec<(String, Child)>,
                     spawned: &mut [bool],
                     spawned_count: &mut usize|
     -> Result<(), RunError> {
        // The world's last tick releases every vehicle still queued: an
        // agent spawned on it would never hear its release (one was,
        // 0.1 s after the world was done, and was killed as "did not
        // exit": a process failure in a sweep cell).
        if t >= end_s - 1e-9 {
            return Ok(());
        }
        for q in queues {
            for (ahead, &i) in q.iter().enumerate().take(AGENTS_QUEUED_PER_LANE) {
                if spawned[i] || !mine[i] || !agent_wanted(demand[i].time_s, ahead, t, spawn_lead_s)
                {
                    continue;
                }
                let id = demand[i].id.to_string();
                let mut args = common_args("agent");
                args.push("--id".into());
                args.push(id.clone());
                args.push("--xi".into());
                args.push(drivers[i].xi.to_string());
                let credential = match &secrets {
                    Some(s) => Some(s.vehicle(&demand[i].id)?),
                    None => None,
                };
                let log = run_dir.join("logs").join(format!("{id}.log"));
                let child = spawn_child(&exe, &args, &log, credential)?;
                agents.push((id, child));
                spawned[i] = true;
                *spawned_count += 1;
            }
        }
        Ok(())
    };
    if let Err(e) = spawn_due(0.0, &queues, &mut agents, &mut spawned, &mut spawned_count) {
        stop_world(&mut world).await;
        kill_all(&mut agents).await;
        kill_all(&mut manager_children).await;
        return Err(e);
    }
    // reap finished agents: one that ended badly, not by an injected
    // crash, died on its own and its vehicle is lost
    let reap = |t: f64,
                agents: &mut Vec<(String, Child)>,
                fault_events: &mut Vec<serde_json::Value>,
                died: &mut BTreeMap<String, String>| {
        let mut k = 0;
        while k < agents.len() {
            match agents[k].1.try_wait() {
                Ok(Some(status)) => {
                    let (id, _) = agents.remove(k);
                    if !status.success() && !crashed(&id) {
                        tracing::warn!(id = %id, t, %status, "agent died: its vehicle is lost");
                        let cause = format!("exited with {status}");
                        fault_events.push(died_event(t, scenario.params.tick_s, &id, &cause));
                        died.insert(id, cause);
                    }
                }
                _ => k += 1,
            }
        }
    };
    let mut inserted_open = true;
    let mut reap_timer = tokio::time::interval(std::time::Duration::from_millis(250));
    reap_timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let own = mine.iter().filter(|&&m| m).count();
    let mut progress = Progress::new(scenario.end_s(), own, opts.progress);
    // a shard without the world waits this long for the world's clock: the
    // world waits as long as the agent timeout for every first agent, on
    // every shard, so the shards start within that of each other
    let clock_wait = opts.agent_timeout * 3;
    let no_clock_by = tokio::time::Instant::now() + clock_wait;
    let mut heard_clock = false;
    let world_status = loop {
        tokio::select! {
            status = wait_world(&mut world) => break status.map_err(|e| e.to_string()),
            t = trx.recv() => {
                let Some(t) = t else { continue };
                heard_clock = true;
                last_t = t;
                progress.update(t, agents.len(), spawned_count - agents.len(), &run_dir);
                if let Err(e) = spawn_due(t, &queues, &mut agents, &mut spawned, &mut spawned_count) {
                    failures.push(e);
                    break Err("spawn failed".into());
                }
                // crash faults: SIGKILL the named agents when due, once
                // spawned (a vehicle queued far back has no process yet);
                // never silently dropped: one spawned and not running when
                // due has exited
                let mut i = 0;
                while i < crash.len() {
                    let not_yet = index_of.get(&crash[i].0).is_none_or(|&j| !spawned[j]);
                    if crash[i].2 > t || not_yet {
                        i += 1;
                        continue;
                    }
                    let (id, at_s, due) = crash.remove(i);
                    let k = (t / scenario.params.tick_s).round() as u64;
                    let mut e = serde_json::json!({
                        "k": k, "t": t, "event": "fault", "fault": "crash", "vehicle": id,
                    });
                    if at_s < due {
                        e["asked_at_s"] = at_s.into();
                    }
                    if let Some((_, c)) = agents.iter_mut().find(|(a, _)| *a == id) {
                        tracing::warn!(id = %id, t, "crash fault: killing agent");
                        let _ = c.start_kill();
                        crash_causes.insert(id, format!("injected crash (SIGKILL) at {t:.1} s"));
                    } else {
                        tracing::warn!(id = %id, t, "crash fault: agent already exited, nothing to kill");
                        e["event"] = "fault_skipped".into();
                        e["why"] = "its agent had already exited".into();
                    }
                    fault_events.push(e);
                }
                reap(t, &mut agents, &mut fault_events, &mut died);
                peak = peak.max(agents.len() + 1);
                peak_queued = peak_queued.max(agents_queued(&queues, &spawned));
            }
            // a vehicle inserted: its lane's queue moves up, and the world,
            // which may be waiting for the agent next in line, wants it
            id = irx.recv(), if inserted_open => {
                let Some(id) = id else {
                    // the subscriber is gone: nothing more will come
                    inserted_open = false;
                    continue;
                };
                let Some(&i) = index_of.get(&id) else { continue };
                queues[lane_of_arrival[i]].retain(|&j| j != i);
                if let Err(e) = spawn_due(last_t, &queues, &mut agents, &mut spawned, &mut spawned_count) {
                    failures.push(e);
                    break Err("spawn failed".into());
                }
                peak = peak.max(agents.len() + 1);
                peak_queued = peak_queued.max(agents_queued(&queues, &spawned));
            }
            // also while the clock stands (the world waiting for an agent
            // that died before it came up): a death is seen when it happens
            _ = reap_timer.tick() => reap(last_t, &mut agents, &mut fault_events, &mut died),
            // a shard without the world: shard 0 says when the world ended
            _ = over_rx.recv(), if world.is_none() => break Ok(std::process::ExitStatus::default()),
            // ... and one that never hears the world's clock has no run to
            // join (shard 0 not on this bus, or its run already over)
            _ = tokio::time::sleep_until(no_clock_by), if world.is_none() && !heard_clock => {
                kill_all(&mut agents).await;
                break Err(format!(
                    "no clock from the world within {:.0} s (three times the agent timeout): shard 0 of run {:?} is not on this bus, or its run has already ended",
                    clock_wait.as_secs_f64(),
                    prefix
                ));
            }
            _ = &mut shutdown => {
                stop_world(&mut world).await;
                kill_all(&mut agents).await;
                kill_all(&mut manager_children).await;
                let _ = session.close().await;
                return Err("interrupted".into());
            }
        }
    };
    progress.finish();
    if collector.is_some() || !manager_children.is_empty() {
        // the other shards' agents and the managers may go: the world has
        // ended
        if let Err(e) = shard::say_over(&session, &keys).await {
            failures.push(e);
        }
    }
    failures.extend(stop_managers(&mut manager_children, opts.agent_timeout).await);
    // crashes whose time (or vehicle) never came before the run ended
    for (id, at_s, _) in crash.drain(..) {
        tracing::warn!(id = %id, at_s, "crash fault: the run ended first");
        fault_events.push(serde_json::json!({
            "k": (last_t / scenario.params.tick_s).round() as u64, "t": last_t,
            "event": "fault_skipped", "fault": "crash", "vehicle": id, "asked_at_s": at_s,
            "why": "the run ended before its time or its vehicle came",
        }));
    }
    if world_status.is_err() {
        // a spawn failed while the world ran: stop it before the agents
        stop_world(&mut world).await;
    }
    // The world is done: every agent was released; reap them, killing any
    // that do not exit within the timeout. An agent whose vehicle was still
    // queued outside the network may have come up after the world's last
    // word, and would wait for a clock that never comes: it never drove,
    // so it is stopped, not counted as a failure.
    let never_entered = |id: &str| {
        index_of
            .get(id)
            .is_some_and(|i| queues.iter().flatten().any(|j| j == i))
    };
    let deadline = tokio::time::Instant::now() + opts.agent_timeout;
    for (id, c) in agents.iter_mut() {
        match tokio::time::timeout_at(deadline, c.wait()).await {
            Ok(Ok(status)) if status.success() || crashed(id) => {}
            Ok(Ok(status)) => {
                let cause = format!("exited with {status}");
                fault_events.push(died_event(last_t, scenario.params.tick_s, id, &cause));
                died.insert(id.clone(), cause);
            }
            _ if never_entered(id) => {
                tracing::info!(id = %id, "the agent of a vehicle still queued outside missed the end of the run: stopped");
            }
            _ => {
                failures.push(format!("agent {id} did not exit; killed"));
            }
        }
    }
    kill_all(&mut agents).await;
    for (id, cause) in &died {
        failures.push(format!("agent {id} {cause}"));
    }
    let world_status = match world_status {
        Ok(status) => status,
        Err(e) => {
            failures.push(e);
            let _ = session.close().await;
            return Err(format!("process failure: {}", failures.join("; ")));
        }
    };
    if !world_status.success() {
        let log =
            std::fs::read_to_string(run_dir.join("logs").join("world.log")).unwrap_or_default();
        let tail: Vec<&str> = log.lines().rev().take(5).collect();
        failures.push(format!(
            "world exited with {world_status}: {}",
            tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
        ));
        // no world.json: nothing to merge
        let _ = session.close().await;
        return Err(format!("process failure: {}", failures.join("; ")));
    }
    // a shard's launcher events keep a name of their own in shard 0's record
    let part = opts.shard.filter(|sh| !sh.runs_the_world());
    if !fault_events.is_empty() {
        let text: String = fault_events.iter().map(|e| format!("{e}\n")).collect();
        let name = match part {
            Some(sh) => format!("launcher-shard{}.faults.jsonl", sh.index),
            None => "launcher.faults.jsonl".into(),
        };
        let path = run_dir.join("agents").join(name);
        std::fs::create_dir_all(run_dir.join("agents"))
            .and_then(|()| std::fs::write(&path, text))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    if let Some(sh) = part {
        let sent = shard::send_record(&session, &keys, sh.index, &run_dir).await;
        let _ = session.close().await;
        let files = match sent {
            Ok(n) => n,
            Err(e) => {
                failures.push(format!("the record did not reach shard 0: {e}"));
                0
            }
        };
        return Ok(Finished::Part(PartOutcome {
            shard: sh,
            run_dir,
            agents: spawned_count,
            files,
            failures,
        }));
    }
    if let (Some(c), Some(sh)) = (collector.as_mut(), opts.shard) {
        // the other shards send theirs once their agents have exited: as
        // long as an agent may take to, and then some
        let wait = (opts.agent_timeout * 3).max(Duration::from_secs(30));
        failures.extend(c.collect(sh.count, wait).await);
    }
    let _ = session.close().await;
    let wall_s = started.elapsed().as_secs_f64();
    let mut extra = BTreeMap::new();
    extra.insert("peak_processes".to_owned(), serde_json::json!(peak + 1));
    extra.insert("bus".to_owned(), serde_json::json!(manifest.bus.as_str()));
    if let Some(cpu) = own_cpu_s() {
        // the launcher's own process: its embedded router, mostly
        extra.insert("launcher_cpu_s".to_owned(), serde_json::json!(cpu));
    }
    let mut summary = summarize(&run_dir, &manifest, wall_s, extra)
        .map_err(|e| format!("merging the run record: {e}"))?;
    summary.lost_causes = summary
        .lost
        .iter()
        .map(|id| {
            let cause = died
                .get(id)
                .or_else(|| crash_causes.get(id))
                .cloned()
                .unwrap_or_else(|| {
                    if summary.never_up.contains(id) {
                        format!(
                            "its agent never declared its liveliness token within {:.1} s",
                            opts.agent_timeout.as_secs_f64()
                        )
                    } else {
                        "its liveliness token vanished".into()
                    }
                });
            (id.clone(), cause)
        })
        .collect();
    summary.peak_agents_queued = peak_queued;
    summary.outcome = classify(&Evidence::of(&summary));
    std::fs::write(
        run_dir.join("summary.json"),
        serde_json::to_vec_pretty(&summary).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("cannot write summary.json: {e}"))?;
    // The report is a view of the record: a failure to write it is said,
    // and the run's verdict stands.
    if let Err(e) = crate::report::write_report(&run_dir) {
        eprintln!("error: cannot write the report: {e}");
    }
    Ok(Finished::Run(Box::new(RunOutcome {
        summary,
        run_dir,
        failures,
    })))
}
