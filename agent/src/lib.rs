//! The agent process: one vehicle's driver.
//!
//! [`run`] declares, in this order: one beacon subscriber per visible cell
//! (the disc around the vehicle and the neighbourhood of every conflict
//! point on its route, plus a margin of one cell), its odometry subscriber,
//! and then its liveliness token — so that by the time the world sees the
//! token and inserts the vehicle, the agent already hears its neighbours.
//!
//! On each odometry message for tick `k` it:
//! 1. takes the snapshot of beacons stamped `k − 1` (its own included: it
//!    decides from the state it *published*, the same one the others see);
//! 2. decides the order at the next conflict zone on its route that it has
//!    not yet left, and at every zone chained to it — zones it cannot wait
//!    between ([`etiquette_common::run::PARK_ROOM_M`])
//!    ([`etiquette_common::consensus::decide_at`]) — never sending any of it
//!    anywhere, and writes each zone's decision to `agents/<id>.jsonl` when
//!    it changes. Its plan is the next zone's, entering late enough for
//!    every chained zone's order too (a later zone's required entry, less
//!    the distance between the entries at `v_max`); it waits, if it must,
//!    before the chain's first zone;
//! 3. tracks its plan with its fresh odometry, bounded by a car-following
//!    guard on the vehicle ahead on its path (the world's range sensor, which
//!    sees across routes that share the road ahead), by a stop-before-the-zone
//!    fallback when no feasible order exists, and by the shield at *every*
//!    zone still ahead ([`etiquette_common::shield`]); once past a zone and
//!    not delayed by the next one's order, it regains its own pace;
//! 4. publishes its beacon for `k` on its cell's key, *then* its command.
//!
//! Deciding one zone (one chain) at a time does not make the orders of
//! different zones jointly acyclic: three vehicles at three crossings of a
//! junction can each be first at one and second at another, and then each
//! waits for the next. Safety never depends on it (the shield holds every
//! vehicle stoppable at every zone another may occupy), only progress. What
//! breaks such a cycle is that no order is remembered: every tick each zone
//! is solved afresh from the vehicles' states, and committed vehicles (which
//! can no longer stop comfortably) are a fixed prefix, so the first one to
//! reach its line gets through; and, as a last resort, the max-wait rule,
//! which orders overdue vehicles at every zone by the same key (the time
//! they entered the network) and so cannot be cyclic among them. The world
//! reports a standstill of every vehicle for
//! `etiquette_world::DEADLOCK_S` as a `deadlock` event.
//!
//! Why the snapshot of `k − 1` is complete in lockstep: every agent
//! publishes its beacon before its command; the world starts tick `k` (sends
//! odometry `k`) only after it has every command of `k − 1`; with one
//! router, Zenoh's per-link FIFO and a single priority for all messages, a
//! beacon of `k − 1` therefore reaches every subscriber before the odometry
//! of `k` does. This holds only for subscriptions that existed when the
//! beacon was sent, which is why cells are subscribed with a margin and
//! before the token.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::future::Future;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use announcements::Announcements;
use etiquette_common::consensus::{decide_at, Decision, Observed, Policy, COMMIT_WITHIN_S};
use etiquette_common::keys::{cell_of, cells_within, Keys};
use etiquette_common::planner::{self, Approach, PlanKind};
use etiquette_common::reservation::PROMISE_ACCEL_MPS2;
use etiquette_common::run::{ClockMode, Manifest, RouteZone, RunRoad, PARK_ROOM_M};
use etiquette_common::shield;
use etiquette_common::solver::Method;
use etiquette_common::turns::{Binding, Turns, BIND_MARK_M};
use etiquette_common::wire::{self, Announce, Beacon, Command, Message};
use etiquette_common::{Params, VehicleId};
use sense::Sensor;
use serde_json::json;
use tokio::sync::mpsc;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::Session;

pub mod announcements;
pub mod guard;
pub mod reserve;
pub mod sense;
pub mod usage;

/// The agent's configuration.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    /// The run's inputs.
    pub manifest: Manifest,
    /// Which vehicle this agent drives.
    pub id: VehicleId,
    /// The run directory (the audit goes to `agents/<id>.jsonl`).
    pub run_dir: PathBuf,
    /// Its driver's private slack ξ, which no other agent knows: for every
    /// other vehicle it assumes the population's mean
    /// ([`etiquette_common::scenario::Drivers::mean_xi`]).
    pub xi: f64,
}

/// Why an agent stopped early.
#[derive(Debug)]
pub enum AgentError {
    /// The vehicle is not in the manifest's demand.
    UnknownVehicle(String),
    /// The road could not be built.
    Road(String),
    /// A zenoh operation failed.
    Bus(String),
    /// The audit file could not be written.
    Io(std::io::Error),
}

impl std::fmt::Display for AgentError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownVehicle(id) => write!(f, "vehicle {id} is not in the run's demand"),
            Self::Road(e) => write!(f, "road: {e}"),
            Self::Bus(e) => write!(f, "zenoh: {e}"),
            Self::Io(e) => write!(f, "writing the audit file: {e}"),
        }
    }
}

impl std::error::Error for AgentError {}

impl From<std::io::Error> for AgentError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

fn bus<E: std::fmt::Display>(e: E) -> AgentError {
    AgentError::Bus(e.to_string())
}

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

/// What an agent put on the bus, per key family: messages and payload
/// bytes (zenoh adds its framing and the key to each).
type Sent = BTreeMap<&'static str, (u64, u64)>;

/// One message on the bus, blocking rather than dropping when congested:
/// lockstep relies on every beacon and command arriving. Counted in
/// `sent` by its key's family.
async fn publish(
    session: &Session,
    keys: &Keys,
    sent: &mut Sent,
    key: String,
    msg: &Message,
) -> Result<(), AgentError> {
    let payload = wire::encode(msg);
    let family = keys.family(&key).map_or("other", |f| f.name());
    let tally = sent.entry(family).or_default();
    tally.0 += 1;
    tally.1 += payload.len() as u64;
    session
        .put(key, payload)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(bus)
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

/// Most zones of one chain an agent decides at each tick (each is one
/// exact solve); zones further along the chain are left to the shield.
const MAX_CHAIN: usize = 6;

/// Ticks a realtime command may lag behind the tick it was computed for.
const REALTIME_LAG_TICKS: u64 = 3;

/// Speed recovery after a zone: gain (1/s) on the speed error and the
/// largest acceleration (m/s²) it asks for (gentle, below `a_max`).
const RECOVER_GAIN: f64 = 0.5;
const RECOVER_ACCEL: f64 = 1.5;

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

    // 1. Beacon subscriptions: the zone-centred cells are fixed for the run.
    let sensor = Arc::new(Mutex::new(Sensor::new(me.clone(), m, road.routes.clone())));
    let mut fixed_cells: BTreeSet<(i64, i64)> = BTreeSet::new();
    for z in &my_zones {
        let pt = &road.points[z.zone];
        fixed_cells.extend(cells_within(pt.x, pt.y, sensing.horizon_m, sensing.cell_m));
    }
    let mut subs: BTreeMap<(i64, i64), Subscriber<()>> = BTreeMap::new();
    let start = path.pose_at(0.0).position;
    let mut wanted = fixed_cells.clone();
    wanted.extend(cells_within(
        start.x,
        start.y,
        sensing.radius_m,
        sensing.cell_m,
    ));
    // subscriber declarations so far, and the most cells watched at once
    let mut declarations = resubscribe(&session, &keys, &sensor, &mut subs, &wanted).await?;
    let mut peak_subscriptions = subs.len();

    // The world's clock, so that beacons stamped far from now can be told
    // apart even before this vehicle's first odometry, and so that what is
    // due is delivered (and the held queue stays short) while the vehicle
    // still queues outside the network. Delivery is a function of the tick
    // alone, so delivering here and again at the odometry is the same.
    let sn = Arc::clone(&sensor);
    let _clock_sub = session
        .declare_subscriber(keys.clock())
        .callback(move |sample| {
            if let Ok(Message::Tick(tick)) = wire::decode(&sample.payload().to_bytes()) {
                if let Ok(mut sn) = sn.lock() {
                    sn.deliver(tick.k, Instant::now());
                }
            }
        })
        .await
        .map_err(bus)?;
    // 2. Odometry.
    let (otx, mut orx) = mpsc::unbounded_channel();
    let _odom_sub = session
        .declare_subscriber(keys.odom(&me))
        .callback(move |sample| {
            if let Ok(Message::Odometry(o)) = wire::decode(&sample.payload().to_bytes()) {
                let _ = otx.send(o);
            }
        })
        .await
        .map_err(bus)?;
    // Under `--policy announce`, the others' decisions at this route's
    // zones; under every other policy nothing of the kind is subscribed.
    let announced = (m.policy == Policy::Announce)
        .then(|| Arc::new(Mutex::new(Announcements::new(me.clone(), m))));
    let mut _announce_subs = Vec::new();
    if let Some(an) = &announced {
        let points: BTreeSet<usize> = my_zones.iter().map(|z| z.zone).collect();
        for point in points {
            let an = Arc::clone(an);
            _announce_subs.push(
                session
                    .declare_subscriber(keys.announce_at(point))
                    .callback(move |sample| {
                        if let Ok(mut an) = an.lock() {
                            let bytes = sample.payload().to_bytes();
                            an.receive(sample.key_expr().as_str(), &bytes, Instant::now());
                        }
                    })
                    .await
                    .map_err(bus)?,
            );
        }
    }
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
    let mut _reply_subs = Vec::new();
    if let Some(rs) = &reserver {
        let js = rs.lock().map(|rs| rs.junctions()).unwrap_or_default();
        for j in js {
            let rs = Arc::clone(rs);
            _reply_subs.push(
                session
                    .declare_subscriber(keys.reply(j, &me))
                    .callback(move |sample| {
                        if let Ok(mut rs) = rs.lock() {
                            let bytes = sample.payload().to_bytes();
                            rs.receive(sample.key_expr().as_str(), &bytes, Instant::now());
                        }
                    })
                    .await
                    .map_err(bus)?,
            );
        }
    }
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
        let (known, blind) = {
            let mut sn = sensor
                .lock()
                .map_err(|_| AgentError::Bus("sensor poisoned".into()))?;
            sn.deliver(k, Instant::now());
            for mut f in sn.take_faults() {
                f["k"] = json!(k);
                f["t"] = json!(t);
                writeln!(faults_out, "{f}")?;
            }
            (sn.known(k), sn.blind(k, BLIND_TICKS))
        };
        if let Some(an) = &announced {
            let mut an = an
                .lock()
                .map_err(|_| AgentError::Bus("announcements poisoned".into()))?;
            an.deliver(k, Instant::now());
            for mut f in an.take_faults() {
                f["k"] = json!(k);
                f["t"] = json!(t);
                writeln!(faults_out, "{f}")?;
            }
        }
        if let Some(rs) = &reserver {
            let mut rs = rs
                .lock()
                .map_err(|_| AgentError::Bus("reservations poisoned".into()))?;
            rs.deliver(k, Instant::now());
            for mut f in rs.take_log() {
                f["k"] = json!(k);
                f["t"] = json!(t);
                writeln!(faults_out, "{f}")?;
            }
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
        let snapshot: Vec<Observed> = known
            .iter()
            .filter(|kn| kn.age <= CONSENSUS_MAX_AGE)
            .map(|kn| Observed {
                id: kn.beacon.id.clone(),
                route: kn.beacon.route as usize,
                // a stale beacon is carried forward at its speed
                s: kn.beacon.s + kn.beacon.v * kn.age as f64 * dt,
                v: kn.beacon.v,
                entered_at: kn.beacon.entered_at,
                hazard: kn.beacon.hazard,
                xi: slack(others_xi, kn.beacon.entered_at),
            })
            .chain(own_last.iter().filter(|b| b.k + 1 == k).map(|b| Observed {
                id: b.id.clone(),
                route: b.route as usize,
                s: b.s,
                v: b.v,
                entered_at: b.entered_at,
                hazard: false,
                xi: slack(own_xi, b.entered_at),
            }))
            .collect();
        let have_self = own_last.as_ref().is_some_and(|b| b.k + 1 == k);
        // a standoff of staleness has lasted: creep up to be bound
        let to_bind = stale_for >= STALE_TICKS;
        // 2. decide at the next zone not yet left, and at every zone
        // chained to it (zones it cannot wait between): its plan must
        // satisfy each one's order
        let next = my_zones
            .iter()
            .position(|z| odom.s - p.length_m < z.member.exit);
        // ... and at the zones after it that come too soon to wait for
        // comfortably: less room than the planner's shortest comfortable
        // stop from the speed it will cross at (its braking phase peaks at
        // (2/3)·v²/length, so it needs (2/3)·v²/b_comf, not the v²/(2·b_comf)
        // of a constant deceleration: judged by the latter, a vehicle left a
        // merge with a plan that could no longer wait at the next one).
        // Their orders delay its plan as a chain's do; its stop line stays
        // where the geometry puts it.
        let v_ref = odom.v.max(p.v_cross_mps);
        let soon = PARK_ROOM_M + (2.0 / 3.0) * v_ref * v_ref / p.b_comf_mps2;
        let chain: &[RouteZone] = match next {
            Some(i) => {
                let mut j = i + 1;
                let mut exit = my_zones[i].member.exit;
                while j < my_zones.len() && j < i + MAX_CHAIN {
                    let z = &my_zones[j].member;
                    let room = (z.entry - shield::STOP_MARGIN_M) - (exit + p.length_m);
                    if !my_zones[j].chained && room >= soon {
                        break;
                    }
                    exit = exit.max(z.exit);
                    j += 1;
                }
                &my_zones[i..j]
            }
            None => &[],
        };
        // The decision at a zone, from this tick's snapshot; the runner-up
        // is for the audit alone (it never decides), computed below only
        // for the lines written.
        let decide = |z: &RouteZone, runner_up: bool| {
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
        // under `--policy reservation`: the standing with the managers,
        // from its own published state, and the request to send
        let (standing, request) = match (&reserver, own_last.as_ref().filter(|b| b.k + 1 == k)) {
            (Some(rs), Some(own)) => {
                let mut rs = rs
                    .lock()
                    .map_err(|_| AgentError::Bus("reservations poisoned".into()))?;
                let lead = odom.lead.map(|l| l.gap_m);
                rs.step(k, t0, own.s, own.v, &p, sensing.horizon_m, lead)
            }
            _ => (reserve::Standing::default(), None),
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
        // The head's plan, delayed if a later zone of the chain requires it.
        // The shield lets a vehicle past zone j's stop line only once those
        // ahead of it there are out, so the plan must not reach that line
        // before t_req_j: the head entered no earlier than t_req_j − (from
        // the head's entry to zone j's line)/v_max. For a zone chained to
        // the head (one line for both) that is t_req_j itself.
        let granted_head = match (&reserver, chain.first(), &own_last) {
            (Some(rs), Some(h), Some(own)) => rs.lock().ok().and_then(|rs| {
                reserve::granted_plan(&standing, &rs.passages, h, own, t0, &road, &p)
            }),
            _ => None,
        };
        let head = if reserver.is_some() {
            granted_head
        } else {
            chain.first().and_then(|h| {
                let (hz, hd) = decisions.first().filter(|(z, _)| z.zone == h.zone)?;
                let own = own_last.as_ref()?;
                let need = decisions
                    .iter()
                    .map(|(z, d)| {
                        d.t_req - (z.member.line - hz.member.entry).max(0.0) / p.v_max_mps
                    })
                    .fold(hd.t_req, f64::max);
                let zone_p = Params {
                    zone_half_m: road.points[hz.zone].half_m,
                    ..p
                };
                let ap = Approach {
                    entry_m: hz.member.entry - own.s,
                    speed_mps: own.v.clamp(0.0, p.v_max_mps),
                };
                let plan = if need <= hd.plan.t_in + 1e-9 {
                    hd.plan
                } else {
                    planner::plan(&ap, need, None, &zone_p)?
                };
                let delayed = plan.t_in > planner::free_entry(&ap, &zone_p).t_in + 0.05;
                // a later zone of the chain holds the vehicle back further than
                // the head's own order does
                let held_by_chain = need > hd.t_req.max(hd.plan.t_in) + 1e-6;
                Some((plan, need, delayed, held_by_chain))
            })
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
                writeln!(
                    audit,
                    "{}",
                    json!({
                        "k": k, "t": t, "snapshot_k": k - 1, "point": z.zone,
                        "coupled": d.coupled, "order": d.order, "committed_prefix": d.committed,
                        "cost": d.cost, "runner_up_cost": runner_up_cost,
                        "me_committed": d.me_committed, "overdue": d.overdue, "commit": first_commit,
                        "t_in": d.plan.t_in + t0, "t_out": d.plan.t_out + t0,
                        // the slack it gave each coupled vehicle
                        "slack": d.coupled.iter().map(|id| {
                            snapshot.iter().find(|o| &o.id == id).map_or(0.0, |o| o.xi)
                        }).collect::<Vec<f64>>(),
                    })
                )?;
                if first_commit {
                    committed_logged.insert(z.zone);
                }
                last_logged.insert(z.zone, key);
            }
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
            k, &odom, u, ahead, &known, blind, &binding, to_mark, &unagreed,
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
        // the request (`--policy reservation` only), before the beacon: it
        // reaches the manager before the clock of the next tick
        if let Some(req) = request {
            let key = keys.request(req.junction as usize, &me);
            publish(&session, &keys, &mut sent, key, &Message::Request(req)).await?;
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
        // keep the disc around the vehicle subscribed as it moves
        let mut wanted = fixed_cells.clone();
        wanted.extend(cells_within(
            pose.position.x,
            pose.position.y,
            sensing.radius_m,
            sensing.cell_m,
        ));
        if wanted.len() != subs.len() || !wanted.iter().all(|c| subs.contains_key(c)) {
            declarations += resubscribe(&session, &keys, &sensor, &mut subs, &wanted).await?;
            peak_subscriptions = peak_subscriptions.max(subs.len());
        }
    }
    audit.flush()?;
    faults_out.flush()?;
    let (rejected, received) = sensor
        .lock()
        .map(|sn| (sn.rejected.clone(), sn.received))
        .unwrap_or_default();
    let reservations = reserver.as_ref().and_then(|rs| {
        rs.lock().ok().map(|rs| {
            let t = rs.tally;
            json!({"requests": t.requests, "grants": t.grants, "rejections": t.rejections,
                   "missed": t.missed, "timeouts": t.timeouts,
                   "received": rs.received, "rejected": rs.rejected})
        })
    });
    let announcements = announced.as_ref().and_then(|an| {
        an.lock()
            .ok()
            .map(|an| json!({"received": an.received, "rejected": an.rejected}))
    });
    std::fs::write(
        cfg.run_dir.join("agents").join(format!("{me}.counts.json")),
        json!({
            "rejected": rejected, "shield_ticks": shield_ticks,
            "received": received, "ticks": ticks, "peak_rss_kb": usage::peak_rss_kb(),
            "declarations": declarations, "peak_subscriptions": peak_subscriptions,
            "decision_us": decision_us,
            "decision_cpu_us": decision_cpu_us,
            "slowest_decision": slowest.map(|(k, us)| json!({"k": k, "us": us})),
            "sent": sent.iter().map(|(f, (n, b))| ((*f).to_owned(), json!({"messages": n, "bytes": b})))
                .collect::<serde_json::Map<String, serde_json::Value>>(),
            "announcements": announcements,
            "reservations": reservations,
        })
        .to_string(),
    )?;
    Ok(())
}

async fn resubscribe(
    session: &Session,
    keys: &Keys,
    sensor: &Arc<Mutex<Sensor>>,
    subs: &mut BTreeMap<(i64, i64), Subscriber<()>>,
    wanted: &BTreeSet<(i64, i64)>,
) -> Result<usize, AgentError> {
    let mut declared = 0;
    subs.retain(|c, _| wanted.contains(c));
    for &(cx, cy) in wanted {
        if subs.contains_key(&(cx, cy)) {
            continue;
        }
        let sn = Arc::clone(sensor);
        let sub = session
            .declare_subscriber(keys.cell(cx, cy))
            .callback(move |sample| {
                if let Ok(mut sn) = sn.lock() {
                    let bytes = sample.payload().to_bytes();
                    sn.receive(sample.key_expr().as_str(), &bytes, Instant::now());
                }
            })
            .await
            .map_err(bus)?;
        subs.insert((cx, cy), sub);
        declared += 1;
    }
    Ok(declared)
}
