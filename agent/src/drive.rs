//! The agent loop, [`run`]: its declarations in order, then one decision
//! per odometry message (the crate's documentation gives the phases and
//! why they are safe).

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::future::Future;
use std::io::{BufWriter, Write};
use std::panic::AssertUnwindSafe;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use etiquette_common::consensus::{
    decide_at, set_ahead, Decision, Observed, Policy, COMMIT_WITHIN_S,
};
use etiquette_common::keys::{cell_of, cells_within, Keys};
use etiquette_common::planner::PlanKind;
use etiquette_common::reservation::PROMISE_ACCEL_MPS2;
use etiquette_common::run::{ClockMode, RouteZone, RunRoad};
use etiquette_common::shield;
use etiquette_common::solver::Method;
use etiquette_common::turns::{next_line, Binding, Turns, BIND_MARK_M};
use etiquette_common::wire::{Announce, Beacon, Command, Message};
use etiquette_common::{Params, VehicleId};
use serde_json::json;
use zenoh::Session;

use crate::announcements::Announcements;
use crate::bus::{self, bus, publish, Sent, Watched};
use crate::chain::{next_chain, ordered_plan};
use crate::sense::{Known, Sensor};
use crate::{guard, record, reserve, usage, AgentConfig, AgentError};

/// The plan being tracked, anchored where and when it was made.
#[derive(Debug)]
struct Tracked {
    /// Route distance (m) and time (s) of the snapshot it was planned from.
    s0: f64,
    t0: f64,
    /// Its entry time (s), absolute.
    t_in_abs: f64,
    /// Its motion, relative to `(s0, t0)`.
    trajectory: etiquette_common::trajectory::Trajectory,
    /// The orders it belongs to, per zone of the chain.
    orders: Vec<(usize, Vec<VehicleId>)>,
}

/// Ticks without any delivered beacon (one's own echo included) after
/// which an agent counts itself blind and the shield forbids committing.
const BLIND_TICKS: u64 = 10;

/// Oldest beacon (ticks) the consensus still uses, carried forward at its
/// speed; older ones count only for the shield. So with every beacon more
/// than 10 ticks late nobody couples, and the run's agreement is not
/// measured (the verdict says so). Measured at 30 (cross-paper seed 1,
/// `--delay 12`): the agents do couple, on snapshots of different ages
/// (their own fresh, the others' 12 ticks old), and disagree — pairwise
/// 0.964 with 122 episodes, commit agreement 0.54 — and throughput fell
/// from 763 to 309 veh/h (36 of 77 left), decisions p99 4.99 → 107 ms.
const CONSENSUS_MAX_AGE: u64 = 10;

/// Ticks a realtime command may lag behind the tick it was computed for.
const REALTIME_LAG_TICKS: u64 = 3;

/// Speed recovery after a zone: gain (1/s) on the speed error and the
/// largest acceleration (m/s²) it asks for (gentle, below `a_max`).
const RECOVER_GAIN: f64 = 0.5;
pub(crate) const RECOVER_ACCEL: f64 = 1.5;

/// An entry speed (m/s) below which a plan that is due now is a crawl, not
/// a crossing: see "pulling away from the line" in [`run`].
const CRAWL_MPS: f64 = 0.5;

/// Ticks of a standoff of staleness (a vehicle at a zone ahead unproven
/// only for the age of its beacon) after which a slow vehicle creeps up to
/// its line's binding mark, to be bound by its turn there
/// ([`etiquette_common::turns`]).
const STALE_TICKS: u64 = 5;

/// Seconds at rest after which a driver gives up its private slack and
/// decides with the population's mean ξ, as every other agent already
/// assumes for it. Two defensive drivers who each think the other goes
/// first would otherwise both wait at their lines until the max-wait rule
/// (120 s); two aggressive ones are kept apart by the shield but wait the
/// same. Each agent knows its own time at rest exactly, and the others
/// need not know it: they never used its private ξ.
const PRIVATE_XI_AT_REST_S: f64 = 3.0;

/// Below this speed (m/s) a vehicle counts as at rest for
/// [`PRIVATE_XI_AT_REST_S`]: a vehicle waiting on a plan creeps at µm/s.
const AT_REST_MPS: f64 = 0.05;

/// How hard (m/s²) a vehicle creeps up to its binding mark.
const CREEP_ACCEL: f64 = 0.5;

/// Tracking gains: position (1/s²) and speed (1/s) errors to acceleration.
const KP: f64 = 1.0;
const KV: f64 = 2.0;

/// Runs one agent until its vehicle is done or `shutdown` resolves.
pub async fn run(
    cfg: AgentConfig,
    session: Session,
    shutdown: impl Future<Output = ()>,
) -> Result<(), AgentError> {
    let m = &cfg.manifest;
    let keys = Keys::new(&m.prefix);
    let me = cfg.id.clone();
    let arrival = m
        .demand
        .iter()
        .find(|a| a.id == me)
        .ok_or_else(|| AgentError::UnknownVehicle(me.to_string()))?;
    let road = RunRoad::new(&m.scenario).map_err(AgentError::Road)?;
    let route = arrival.route_index;
    let path = road
        .routes
        .get(route)
        .ok_or_else(|| AgentError::Road(format!("no route {route}")))?
        .path
        .clone();
    let p: Params = m.scenario.params;
    let sensing = m.scenario.sensing;
    let drivers = &m.scenario.drivers;
    let others_xi = drivers.mean_xi(p.xi);
    let my_zones: Vec<RouteZone> = road.zones_on(route).to_vec();
    // The speed it cruises at when nothing holds it back: its arrival
    // speed, at least the crossing speed.
    let v_des = arrival.speed_mps.clamp(p.v_cross_mps, p.v_max_mps);
    tracing::info!(id = %me, route, seed = m.seed, "agent starting");

    // 1. Beacon subscriptions: the disc about the vehicle, and the cells
    // about each conflict point of its route from `horizon_m + radius_m`
    // before the point until its rear has left that point's zone
    // (`watched`).
    let sensor = Arc::new(Mutex::new(Sensor::new(me.clone(), m, road.routes.clone())));
    let zone_cells: Vec<(&RouteZone, Vec<(i64, i64)>)> = my_zones
        .iter()
        .map(|z| {
            let pt = &road.points[z.zone];
            let cells = cells_within(pt.x, pt.y, sensing.horizon_m, sensing.cell_m);
            (z, cells)
        })
        .collect();
    let listen_from = sensing.horizon_m + sensing.radius_m;
    let watched = |s: f64| {
        let at = path.pose_at(s).position;
        let mut cells: BTreeSet<(i64, i64)> =
            cells_within(at.x, at.y, sensing.radius_m, sensing.cell_m)
                .into_iter()
                .collect();
        for (z, zc) in &zone_cells {
            if z.member.at - s <= listen_from && s - p.length_m < z.member.exit {
                cells.extend(zc.iter().copied());
            }
        }
        cells
    };
    let mut cells = Watched::default();
    cells
        .update(
            &session,
            &keys,
            &sensor,
            &watched(0.0),
            None,
            sensing.cell_m,
        )
        .await?;

    // The world's clock, so that beacons stamped far from now can be told
    // apart even before this vehicle's first odometry, and so that what is
    // due is delivered (and the held queue stays short) while the vehicle
    // still queues outside the network. Delivery is a function of the tick
    // alone, so delivering here and again at the odometry is the same.
    let _clock_sub = bus::subscribe_clock(&session, &keys, &sensor).await?;
    // 2. Odometry.
    let (_odom_sub, mut orx) = bus::subscribe_odometry(&session, &keys, &me).await?;
    // Under `--policy announce`, the others' decisions at this route's
    // zones; under every other policy nothing of the kind is subscribed.
    let announced = (m.policy == Policy::Announce)
        .then(|| Arc::new(Mutex::new(Announcements::new(me.clone(), m))));
    let _announce_subs = match &announced {
        Some(an) => bus::subscribe_announcements(&session, &keys, an, &my_zones).await?,
        None => Vec::new(),
    };
    // Under `--policy reservation`, its reservations and the managers'
    // replies to it.
    let reserver = (m.policy == Policy::Reservation).then(|| {
        Arc::new(Mutex::new(reserve::Reserver::new(
            me.clone(),
            m,
            &road,
            route,
        )))
    });
    let _reply_subs = match &reserver {
        Some(rs) => bus::subscribe_replies(&session, &keys, rs, &me).await?,
        None => Vec::new(),
    };
    // 3. The audit files, before the token: an agent that cannot keep
    // its audit never takes the road (it exits, and its vehicle enters
    // lost).
    std::fs::create_dir_all(cfg.run_dir.join("agents"))?;
    let mut audit = BufWriter::new(File::create(
        cfg.run_dir.join("agents").join(format!("{me}.jsonl")),
    )?);
    // Per zone: the last order logged and whether this vehicle was
    // committed in it; the zones where its commit was logged.
    let mut last_logged: BTreeMap<usize, (Vec<VehicleId>, bool)> = BTreeMap::new();
    let mut committed_logged: BTreeSet<usize> = BTreeSet::new();
    let mut faults_out = BufWriter::new(File::create(
        cfg.run_dir
            .join("agents")
            .join(format!("{me}.faults.jsonl")),
    )?);
    // 4. Liveliness last: the world inserts the vehicle once it sees this.
    let _token = session
        .liveliness()
        .declare_token(keys.alive(&me))
        .await
        .map_err(bus)?;

    let mut shield_ticks: u64 = 0;
    let mut decisions_failed: u64 = 0;
    let mut ticks: u64 = 0;
    // each tick's decision time (µs): wall, and this thread's CPU; and
    // the slowest one's tick
    let mut decision_us: Vec<u32> = Vec::new();
    let mut decision_cpu_us: Vec<u32> = Vec::new();
    let mut slowest: Option<(u64, u32)> = None;
    // whether the shield held the vehicle back on the last tick
    let mut held_back = false;
    let mut own_last: Option<Beacon> = None;
    let turns = Turns::new(&road);
    let mut binding = Binding::default();
    let mut drained = guard::Drained::new(route, m, &road);
    let mut quiet = guard::Quiet::new(route, &road, sensing.cell_m);
    let mut withdrawal = guard::Withdrawal::default();
    // creeping on to withdraw its binding, and whether its release was
    // written to the audit
    let mut withdrawing = false;
    let mut withdrawn_logged = false;
    // consecutive ticks on which the shield found a standoff of staleness
    let mut stale_for: u64 = 0;
    // consecutive ticks at rest
    let mut at_rest_ticks: u64 = 0;
    let guard = guard::Shield {
        me: &me,
        road: &road,
        turns: &turns,
        lag: match m.mode {
            ClockMode::Lockstep => 1,
            ClockMode::Realtime => REALTIME_LAG_TICKS,
        },
        p: &p,
    };
    let mut plan: Option<Tracked> = None;
    let mut sent = Sent::new();
    let dt = p.tick_s;
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let odom = tokio::select! {
            o = orx.recv() => match o { Some(o) => o, None => break },
            _ = &mut shutdown => break,
        };
        if odom.done {
            break;
        }
        // a decision's time: from its odometry to its command
        let began = Instant::now();
        let cpu_began = usage::thread_cpu_us();
        let k = odom.k;
        let t = k as f64 * dt;
        ticks += 1;
        // 1. what was heard up to now; the snapshot of k − 1, own
        // published state included
        {
            let mut sn = sensor
                .lock()
                .map_err(|_| AgentError::Bus("sensor poisoned".into()))?;
            sn.enter(k, Instant::now());
            sn.deliver(k, Instant::now());
            record::write_faults(&mut faults_out, k, t, sn.take_faults(k))?;
        }
        // keep the disc and the zones not yet left subscribed as it moves:
        // before this tick's command, so that a new cell's subscriber
        // hears every beacon stamped after this tick
        let watching = watched(odom.s);
        cells
            .update(&session, &keys, &sensor, &watching, Some(k), sensing.cell_m)
            .await?;
        let (known, blind) = {
            let sn = sensor
                .lock()
                .map_err(|_| AgentError::Bus("sensor poisoned".into()))?;
            (sn.known(k), sn.blind(k, BLIND_TICKS))
        };
        if let Some(an) = &announced {
            let mut an = an
                .lock()
                .map_err(|_| AgentError::Bus("announcements poisoned".into()))?;
            an.deliver(k, Instant::now());
            record::write_faults(&mut faults_out, k, t, an.take_faults(k))?;
        }
        if let Some(rs) = &reserver {
            let mut rs = rs
                .lock()
                .map_err(|_| AgentError::Bus("reservations poisoned".into()))?;
            rs.deliver(k, Instant::now());
            record::write_faults(&mut faults_out, k, t, rs.take_log(k))?;
        }
        let t0 = (k - 1) as f64 * dt;
        at_rest_ticks = if odom.v < AT_REST_MPS {
            at_rest_ticks + 1
        } else {
            0
        };
        let own_xi = if at_rest_ticks as f64 * dt >= PRIVATE_XI_AT_REST_S {
            others_xi
        } else {
            cfg.xi
        };
        // the slack it gives each: its own private ξ, the population's mean
        // for the others, and the impatience all compute alike
        let slack = |xi: f64, entered_at: f64| drivers.slack(xi, entered_at, t0);
        // 2. decide at the next zone not yet left and at the zones chained
        // to it
        let (next, chain) = next_chain(&my_zones, odom.s, odom.v, &p);
        // Vehicles held by their turn: one bound at its line, out of its
        // turn until after this one could be through its next zones, and
        // the vehicles of its route queued behind it, cannot come first
        // there. An order that put them first would wait for a vehicle
        // that may not go: with turns of 50 s, two roads stood still for
        // 34 s (cross-paper, seed 2, delay 5, jitter 10), the head of one
        // first in the other's order and waiting for its turn. Left out of
        // the snapshot, they do not couple; the shield still proves them
        // (by their turn) before this vehicle may give up its chance to
        // stop. The bound vehicle itself sees its own state and is never
        // left out of its own snapshot.
        let through = chain
            .last()
            .map(|z| k + guard::ticks_to_drive(z.member.exit + p.length_m - odom.s, odom.v, &p));
        // (each other vehicle bound at its line, with the first tick it may
        // pass it: also for the withdrawal below)
        let waiting: Vec<(u64, &Known)> = known
            .iter()
            .filter(|kn| kn.beacon.id != me)
            .filter_map(|kn| Some((guard.barred_until(kn, k)?, kn)))
            .collect();
        let barred: Vec<&Known> = waiting
            .iter()
            .filter(|&&(until, _)| through.is_some_and(|th| until > th))
            .map(|&(_, kn)| kn)
            .collect();
        // (and every vehicle queued in one file behind it, on its route or
        // another of its lane: jnc02's south-through queued behind a
        // south-left head bound at its line came first in the west arm's
        // order, and the west head waited for it by its order for 48 s)
        let held_by_turn = |kn: &Known| {
            barred.iter().any(|b| {
                let route = b.beacon.route as usize;
                guard::queued_behind(&road, kn, route, b.beacon.entered_at, b.beacon.s)
            })
        };
        let mut snapshot: Vec<Observed> = known
            .iter()
            .filter(|kn| kn.age <= CONSENSUS_MAX_AGE && !held_by_turn(kn))
            .map(|kn| Observed {
                id: kn.beacon.id.clone(),
                route: kn.beacon.route as usize,
                // a stale beacon is carried forward at its speed
                s: kn.beacon.s + kn.beacon.v * kn.age as f64 * dt,
                v: kn.beacon.v,
                a: kn.beacon.a,
                entered_at: kn.beacon.entered_at,
                ahead: Vec::new(),
                braking_ahead: Vec::new(),
                hazard: kn.beacon.hazard,
                xi: slack(others_xi, kn.beacon.entered_at),
            })
            .chain(own_last.iter().filter(|b| b.k + 1 == k).map(|b| Observed {
                id: b.id.clone(),
                route: b.route as usize,
                s: b.s,
                v: b.v,
                a: b.a,
                entered_at: b.entered_at,
                ahead: Vec::new(),
                braking_ahead: Vec::new(),
                hazard: false,
                xi: slack(own_xi, b.entered_at),
            }))
            .collect();
        // who is queued ahead of whom, for the max-wait rule
        set_ahead(&mut snapshot, &road, t0, &p);
        let have_self = own_last.as_ref().is_some_and(|b| b.k + 1 == k);
        // a standoff of staleness has lasted: creep up to be bound
        let to_bind = stale_for >= STALE_TICKS;
        // The decision at a zone, from this tick's snapshot; the runner-up
        // is for the audit alone (it never decides), computed below only
        // for the lines written.
        //
        // A decision that panics (a defect: a NaN plan once took nine agents
        // of the 4 × 4 grid down at one tick, and their vehicles with them)
        // is no decision: the vehicle holds before its line as when no plan
        // is feasible, the shield still guards, and the audit keeps the
        // snapshot that did it (`decision_failed`), to be replayed.
        let failed: RefCell<Vec<(usize, String)>> = RefCell::new(Vec::new());
        let decide = |z: &RouteZone, runner_up: bool| {
            let solve = || {
                decide_at(
                    &me,
                    t0,
                    &snapshot,
                    &road.points[z.zone],
                    sensing.horizon_m,
                    &p,
                    m.policy,
                    runner_up,
                    Method::Dp,
                )
            };
            std::panic::catch_unwind(AssertUnwindSafe(solve)).unwrap_or_else(|cause| {
                failed
                    .borrow_mut()
                    .push((z.zone, panic_text(cause.as_ref())));
                None
            })
        };
        // under `--policy reservation`: the standing with the managers,
        // from its own published state, and what to send them
        let (standing, to_managers) = match (&reserver, own_last.as_ref().filter(|b| b.k + 1 == k))
        {
            (Some(rs), Some(own)) => {
                let mut rs = rs
                    .lock()
                    .map_err(|_| AgentError::Bus("reservations poisoned".into()))?;
                let lead = odom.lead.map(|l| l.gap_m);
                let stepped = rs.step(k, t0, own.s, own.v, &p, sensing.horizon_m, lead);
                // its missed grants, timeouts and releases of this tick
                record::write_faults(&mut faults_out, k, t, rs.take_log(k))?;
                stepped
            }
            _ => (reserve::Standing::default(), Vec::new()),
        };
        // (no agent orders anything under reservation: the managers do)
        let decisions: Vec<(RouteZone, Decision)> = if have_self && reserver.is_none() {
            chain
                .iter()
                .filter_map(|z| decide(z, false).map(|d| (*z, d)))
                .collect()
        } else {
            Vec::new()
        };
        // The head's plan: under `--policy reservation` the grant's, under
        // every other policy the orders' at the whole chain.
        let granted_head = match (&reserver, chain.first(), &own_last) {
            (Some(rs), Some(h), Some(own)) => rs.lock().ok().and_then(|rs| {
                reserve::granted_plan(&standing, &rs.passages, h, own, t0, &road, &p)
            }),
            _ => None,
        };
        let head = if reserver.is_some() {
            granted_head
        } else {
            ordered_plan(chain, &decisions, own_last.as_ref(), &road, &p)
        };
        let orders: Vec<(usize, Vec<VehicleId>)> = decisions
            .iter()
            .map(|(z, d)| (z.zone, d.order.clone()))
            .collect();
        if let (Some((hplan, need, _, _)), Some(own)) = (&head, &own_last) {
            // Keep the current plan while the orders are unchanged, the new
            // plan would only enter later, and the current one still enters
            // no earlier than the orders require. Re-planning every tick
            // from rest would restart the energy-optimal start (zero initial
            // acceleration) forever and never move. Others predict our exit
            // from the new, later plan, so keeping the earlier one is safe
            // for those behind us; it still respects those ahead.
            // Inside the zone the fresh plan always wins: it holds speed or
            // speeds up to v_c, where a kept approach plan would go on at
            // whatever entry speed it was made with (a crawl, for one made
            // from rest at the line).
            let keep = hplan.kind != PlanKind::InZone
                && plan.as_ref().is_some_and(|old| {
                    old.orders == orders
                        && hplan.t_in + t0 >= old.t_in_abs - 1e-9
                        && old.t_in_abs >= need + t0 - 1e-9
                });
            if !keep {
                plan = Some(Tracked {
                    s0: own.s,
                    t0,
                    t_in_abs: hplan.t_in + t0,
                    trajectory: hplan.trajectory(),
                    orders: orders.clone(),
                });
            }
        }
        for (z, d) in &decisions {
            let key = (d.order.clone(), d.me_committed);
            // A commit is claimed (and judged by the summary) once the
            // vehicle is committed at the zone and no later zone of its
            // chain still holds it back: before that, the order of a later
            // zone can still make it wait, and the claim would not hold.
            let held = head.as_ref().is_none_or(|h| h.3);
            let first_commit = d.me_committed && !held && !committed_logged.contains(&z.zone);
            if last_logged.get(&z.zone) != Some(&key) || first_commit {
                // the margin of this decision: the runner-up's cost, from
                // the same snapshot (one solve more, on a logged line only)
                let runner_up_cost = decide(z, true).and_then(|r| r.runner_up_cost);
                record::write_decision(
                    &mut audit,
                    k,
                    t,
                    t0,
                    z.zone,
                    d,
                    runner_up_cost,
                    first_commit,
                    &snapshot,
                )?;
                if first_commit {
                    committed_logged.insert(z.zone);
                }
                last_logged.insert(z.zone, key);
            }
        }
        for (zone, cause) in failed.take() {
            tracing::error!(id = %me, k, zone, cause, "a decision failed: holding before the line");
            writeln!(
                faults_out,
                "{}",
                json!({"k": k, "t": t, "event": "decision_failed", "id": me, "point": zone,
                       "cause": cause, "t0": t0, "snapshot": record::snapshot_json(&snapshot)})
            )?;
            decisions_failed += 1;
        }
        // 3. command: track the plan, within the guards
        // Back to its own pace after a zone: the model's free approach
        // keeps whatever speed the vehicle left the last zone with (it has
        // no hurry term), which on a long road would crawl on at the
        // crossing speed. So once past a zone, and while no order delays
        // it and it is not inside the next, it accelerates gently back
        // towards its arrival speed (at least v_c).
        let recover = ((v_des - odom.v) * RECOVER_GAIN).clamp(0.0, RECOVER_ACCEL);
        let past_one = next.map_or(!my_zones.is_empty(), |i| i > 0);
        let mut u = match (&plan, chain.first()) {
            (Some(tr), Some(h)) => {
                let want = tr.trajectory.at(t - tr.t0);
                let track = want.a + KP * (tr.s0 + want.s - odom.s) + KV * (want.v - odom.v);
                let free = head.as_ref().is_some_and(|h| !h.2);
                if past_one && free && odom.s < h.member.entry {
                    track.max(recover)
                } else {
                    track
                }
            }
            // past every conflict zone
            (_, None) => recover,
            // no plan yet: the first tick, or the next zone still beyond
            // the horizon. Its own pace: holding speed instead left a
            // vehicle that had stopped in a queue there at rest for good
            // once the queue ahead had gone.
            (None, Some(_)) => recover,
        };
        if let Some(h) = chain.first() {
            let x = h.member.line.min(h.member.entry) - odom.s;
            // (beyond the horizon there is no order to have: the vehicle
            // goes on at its own pace; braking for "no order" there held a
            // vehicle at rest out of reach of its first zone for good)
            let in_reach = h.member.at - odom.s <= sensing.horizon_m;
            if head.is_none() && have_self && in_reach {
                // no feasible order: stop before the zone if we still can,
                // where the shield would hold it (the standoff, or else
                // where it can still be proven stoppable, or else the line)
                let stop = odom.v * odom.v / (2.0 * p.b_max_mps2);
                let back = [
                    shield::STANDOFF_M,
                    shield::PROVABLE_REST_M,
                    shield::STOP_MARGIN_M,
                ]
                .into_iter()
                .map(|b| x - b)
                .find(|&xb| xb > stop);
                if let Some(xb) = back {
                    u = u.min(-(odom.v * odom.v) / (2.0 * xb.max(0.1)));
                }
            }
            // Pulling away from the line: from rest within centimetres of it
            // the fastest reachable entry speed is all but 0, and so is the
            // crossing speed of the plan (one crossed a zone at 7e-8 m/s,
            // alone on the road, for good). A vehicle the orders let go now
            // pulls away gently instead; the others, who predicted that
            // crawl, only see it out sooner, and the shield below still
            // guards every zone.
            if let Some((hp, _, _, false)) = &head {
                if x <= shield::PROVABLE_REST_M && hp.t_in <= p.tick_s && hp.v_in < CRAWL_MPS {
                    u = u.max(RECOVER_ACCEL);
                }
            }
            // Parking: a vehicle that is not about to enter its next zone
            // rests no nearer its stop line than `PROVABLE_REST_M`, where the
            // others can still prove it stoppable. Creeping on into that
            // band on a slow plan, while the shield happened to allow it,
            // left two vehicles of different classes at rest within a few
            // centimetres of their lines of one merge, neither provable to
            // the other: held for good.
            let going = decisions.first().is_some_and(|(_, d)| d.me_committed)
                || (head.is_some()
                    && plan
                        .as_ref()
                        .is_some_and(|tr| tr.t_in_abs - t <= COMMIT_WITHIN_S));

            // A standoff of staleness: creep up to the binding mark, to be
            // bound by its turn there (the parking hold below stops it
            // at the mark, the shield after it at every line).
            if to_bind && !going && x > BIND_MARK_M + 0.05 {
                u = u.max(CREEP_ACCEL);
            }
            if x > 0.0 && !going {
                // (one that chose to be bound parks at its mark instead)
                let rest = if to_bind {
                    BIND_MARK_M
                } else {
                    shield::PROVABLE_REST_M
                };
                let back = x - (rest - shield::STOP_MARGIN_M);
                if let Some(parked) = shield::hold(back, odom.v, u, &p) {
                    u = u.min(parked);
                }
            }
        }
        // the shield, at every zone still ahead: give up the last chance to
        // stop before its line only when every vehicle of another class
        // there is proven out or proven stoppable — and, where it has
        // waited at that line, only in its turn
        binding.publish(k, odom.s, &my_zones);
        withdrawal.publish(k, binding.shows_bound(&my_zones));
        drained.observe(&known, &road, &p);
        quiet.observe(k, blind, &watching);
        // Bound at its next line out of its turn, at a quiet junction:
        // withdraw the binding by creeping on towards the line, and go
        // once nobody can still prove it stoppable by its turn
        // (`guard::Withdrawal`). Standing at an empty junction for its
        // turn, one arm's head stood 20–56 s in 5 of the 7 stuck runs of
        // jnc02's goal grid (long drain, at 59466db).
        let line = next_line(&my_zones, odom.s);
        let colours: Vec<usize> = line.map_or_else(Vec::new, |l| {
            my_zones
                .iter()
                .filter(|z| (z.member.line - l).abs() < 1e-9)
                .map(|z| turns.colour(z.zone, z.member.class))
                .collect()
        });
        let out_of_turn = line.is_some_and(|l| binding.bound_at(l))
            && colours.iter().any(|&c| !turns.in_turn(k, c));
        let room = line.map_or(0.0, |l| l - odom.s);
        // Not into a chain it could not leave: a vehicle ahead of it in its
        // lane whose next line is further on may still stop there, and
        // stopped there it would leave this one standing past its own
        // line, inside its zones. On jnc02 a right turn's line is 8 m
        // before the through line of the lane it shares: a right-turner
        // queued behind a through head bound at its line stood inside its
        // first zone, the left turn it merges with could prove it neither
        // out nor stoppable, and every vehicle stood for 21 s (drop 0.7,
        // delay 5, seed 1, long drain). So it keeps its chance to stop
        // before its line until that vehicle has passed its own.
        let boxed = match (chain.first(), &own_last) {
            (Some(h), Some(own)) => known.iter().any(|kn| {
                let r = kn.beacon.route as usize;
                (kn.beacon.entered_at, &kn.beacon.id) < (own.entered_at, &me)
                    && road.entry_lane(r) == road.entry_lane(route)
                    && next_line(road.zones_on(r), kn.beacon.s).is_some_and(|l| {
                        l <= road.one_file_until(route, r).unwrap_or(f64::NEG_INFINITY) && {
                            // where this one would stop behind it: past
                            // its line and not clear of its zones
                            let behind = l - kn.beacon.length.max(p.length_m) - p.gap_min_m;
                            let clear =
                                chain.last().map_or(h.member.exit, |z| z.member.exit) + p.length_m;
                            behind > h.member.line && behind < clear
                        }
                    })
            }),
            _ => false,
        };
        // Bound heads of other arms, each out of its turn, while a block
        // that none of theirs is runs on (nobody at all on its arm): the
        // one whose turn comes last withdraws, and goes proving the others
        // by theirs; the others keep their bindings (a tie goes by
        // `entered_at`, then id). Two arms' heads stood 20–27 s so on
        // jnc02 (drop 0 delay 5 seed 1, drop 0.7 delay 5 seed 1, 600 s
        // drain). Vehicles queued in one file behind such a head wait with
        // it.
        let my_turn = colours
            .iter()
            .map(|&c| turns.next_start(k + guard.lag, c))
            .max();
        let own_entered = own_last.as_ref().map_or(f64::INFINITY, |b| b.entered_at);
        let waits_sooner = |kn: &Known| {
            let Some(mine) = my_turn else { return false };
            waiting.iter().any(|&(until, w)| {
                let (route, entered) = (w.beacon.route as usize, w.beacon.entered_at);
                (until, entered, &w.beacon.id) < (mine, own_entered, &me)
                    && guard::queued_behind(&road, kn, route, entered, w.beacon.s)
            })
        };
        let withdrawn = withdrawal.released(k, guard.lag);
        let released = drained.released() || withdrawn;
        let was_withdrawing = withdrawing;
        withdrawing = out_of_turn
            && !boxed
            && !drained.released()
            && quiet.quiet(k, &known, &p, |kn| waits_sooner(kn))
            && room > guard::WITHDRAW_STOP_M
            && guard::Withdrawal::room(guard.lag, &p).is_some_and(|r| withdrawing || room >= r);
        // (the audit: where it began and ended, and when it was released)
        if withdrawing != was_withdrawing || (withdrawing && withdrawn && !withdrawn_logged) {
            let action = match (was_withdrawing, withdrawing) {
                (false, true) => "start",
                (true, false) => "stop",
                _ => "released",
            };
            withdrawn_logged = withdrawing && withdrawn;
            writeln!(
                faults_out,
                "{}",
                json!({"k": k, "t": t, "event": "withdrawal", "action": action, "id": me,
                       "room_m": room})
            )?;
        }
        if let (true, Some(creep)) = (
            withdrawing,
            guard::Withdrawal::command(odom.v, guard.lag, &p),
        ) {
            u = if released { u.max(creep) } else { creep };
        }
        if let (true, Some(h)) = (boxed, chain.first()) {
            let x = h.member.line - odom.s;
            let held = if to_bind {
                shield::hold(x - (BIND_MARK_M - shield::STOP_MARGIN_M), odom.v, u, &p)
                    .or_else(|| shield::hold_back(x, odom.v, u, &p))
            } else {
                shield::hold_back(x, odom.v, u, &p)
            };
            if let Some(held) = held {
                u = u.min(held);
            }
        }
        let ahead = next.map_or(&[][..], |i| &my_zones[i..]);
        let to_mark = to_bind && odom.v < CRAWL_MPS;
        // under `--policy announce`: where the others have not said the
        // order this agent holds, it keeps its chance to stop
        // (under `--policy reservation`, where it holds no grant)
        let unagreed = match (&announced, &reserver) {
            (Some(an), _) => an
                .lock()
                .map_err(|_| AgentError::Bus("announcements poisoned".into()))?
                .unagreed(&me, k, chain, &decisions, &snapshot, &road),
            (None, Some(rs)) => rs
                .lock()
                .map_err(|_| AgentError::Bus("reservations poisoned".into()))?
                .withheld(&standing, chain),
            (None, None) => BTreeMap::new(),
        };
        // a granted vehicle past its line keeps its promise: at least the
        // promised acceleration until it crosses at v_c
        if let Some(rs) = &reserver {
            let keeping = rs
                .lock()
                .is_ok_and(|rs| rs.keeping_promise(&standing, odom.s));
            if keeping && odom.v < p.v_cross_mps {
                u = u.max(PROMISE_ACCEL_MPS2);
            }
        }
        let shielded = guard.apply(
            k,
            &odom,
            u,
            ahead,
            &known,
            blind,
            &binding,
            released,
            to_mark,
            withdrawing,
            &unagreed,
        );
        stale_for = if shielded.stale { stale_for + 1 } else { 0 };
        u = shielded.u;
        let holds = shielded.holds;
        let holding = !holds.is_empty();
        if let (false, Some(h)) = (held_back, holds.first()) {
            // what the shield did, where, and about whom
            writeln!(
                faults_out,
                "{}",
                json!({"k": k, "t": t, "event": "shield", "action": "hold",
                       "id": me, "point": h.zone, "blind": blind, "unproven": h.unproven,
                       "out_of_turn": h.out_of_turn, "unagreed": h.unagreed})
            )?;
        }
        if holding {
            shield_ticks += 1;
        }
        if held_back && !holding {
            writeln!(
                faults_out,
                "{}",
                json!({"k": k, "t": t, "event": "shield", "action": "release", "id": me})
            )?;
        }
        held_back = holding;
        u = u.min(guard::follow_guard(&odom, u, &p));
        let u = u.clamp(-p.b_max_mps2, p.a_max_mps2);
        // 4. beacon, then command
        let pose = path.pose_at(odom.s);
        let beacon = Beacon {
            id: me.clone(),
            k,
            route: route as u32,
            s: odom.s,
            v: odom.v,
            a: odom.a,
            x: pose.position.x,
            y: pose.position.y,
            heading: pose.heading,
            length: p.length_m,
            entered_at: arrival.time_s,
            hazard: false,
        };
        // the decisions said out loud (`--policy announce` only), before
        // the beacon: each reaches the others before the next odometry
        if announced.is_some() {
            for (z, d) in &decisions {
                let said = Announce {
                    id: me.clone(),
                    k,
                    point: z.zone as u32,
                    order: d.order.clone(),
                };
                let key = keys.announce(z.zone, &me);
                publish(&session, &keys, &mut sent, key, &Message::Announce(said)).await?;
            }
        }
        // the request and the Done words (`--policy reservation` only),
        // before the beacon: they reach the manager before the clock of the
        // next tick
        for word in to_managers {
            let junction = match &word {
                Message::Request(r) => r.junction,
                Message::Done(d) => d.junction,
                _ => continue,
            };
            let key = keys.request(junction as usize, &me);
            publish(&session, &keys, &mut sent, key, &word).await?;
        }
        let (cx, cy) = cell_of(pose.position.x, pose.position.y, sensing.cell_m);
        let key = keys.beacon(cx, cy, &me);
        publish(
            &session,
            &keys,
            &mut sent,
            key,
            &Message::Beacon(beacon.clone()),
        )
        .await?;
        let command = Message::Command(Command { k, accel: u });
        publish(&session, &keys, &mut sent, keys.cmd(&me), &command).await?;
        // the CPU clock's window inside the wall clock's
        let cpu_ended = usage::thread_cpu_us();
        let took = u32::try_from(began.elapsed().as_micros()).unwrap_or(u32::MAX);
        if let (Some(a), Some(b)) = (cpu_began, cpu_ended) {
            decision_cpu_us.push(u32::try_from(b.saturating_sub(a)).unwrap_or(u32::MAX));
        }
        if slowest.is_none_or(|(_, us)| took > us) {
            slowest = Some((k, took));
        }
        decision_us.push(took);
        own_last = Some(beacon);
    }
    audit.flush()?;
    faults_out.flush()?;
    let counts = record::Counts {
        shield_ticks,
        decisions_failed,
        ticks,
        declarations: cells.declarations,
        peak_subscriptions: cells.peak,
        peak_cells: cells.peak_cells,
        decision_us,
        decision_cpu_us,
        slowest,
        sent,
    };
    record::write_counts(
        &cfg.run_dir.join("agents").join(format!("{me}.counts.json")),
        &counts,
        &sensor,
        announced.as_deref(),
        reserver.as_deref(),
    )?;
    Ok(())
}

/// What a caught panic said.
fn panic_text(cause: &(dyn std::any::Any + Send)) -> String {
    cause
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| cause.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_owned())
}
