//! One receiving end of the run's fault model: what an accepted message
//! goes through before the agent may use it — dropped, delayed, held back
//! or duplicated, as the seed decides per link and stamp
//! ([`crate::faults::Faults::fate`]) — and its delivery when
//! its time comes. An agent's beacons and announced decisions, a
//! reservation manager's requests and an agent's replies each take one.
//! Pure: the caller hears the messages and says what time it is.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::faults::{BurstState, Fate, Faults};
use crate::run::{ClockMode, Manifest};
use crate::VehicleId;
use serde_json::{json, Map, Value};

/// When a held message becomes visible.
#[derive(Clone, Copy, Debug)]
enum Due {
    Tick(u64),
    Wall(Instant),
}

/// Messages of one kind on their way to one receiver.
#[derive(Debug)]
pub struct Channel<T> {
    me: VehicleId,
    seed: u64,
    faults: Faults,
    mode: ClockMode,
    tick_s: f64,
    bursts: BTreeMap<VehicleId, BurstState>,
    held: Vec<(Due, T)>,
    /// Fault records not yet written out.
    pub fault_log: Vec<Value>,
}

impl<T: Clone> Channel<T> {
    /// The channel into `me` (a vehicle's agent, or a manager) of the run
    /// `m`.
    pub fn new(me: VehicleId, m: &Manifest) -> Self {
        Self {
            me,
            seed: m.seed,
            faults: m.scenario.faults.clone(),
            mode: m.mode,
            tick_s: m.scenario.params.tick_s,
            bursts: BTreeMap::new(),
            held: Vec::new(),
            fault_log: Vec::new(),
        }
    }

    /// Passes `item`, which `sender` stamped `k` and which was heard at
    /// `now`, through the fault model of the link from `link` (the sender,
    /// or a link of its own for another kind of message) to this agent.
    /// In lockstep it is due at tick `k + 1 + delay`, in realtime `delay`
    /// ms after `now`. Every injected fault is recorded with `fields`.
    pub fn admit(
        &mut self,
        item: T,
        sender: &VehicleId,
        link: &VehicleId,
        k: u64,
        now: Instant,
        fields: Map<String, Value>,
    ) {
        let mode = self.mode;
        let due = |extra: u32| match mode {
            ClockMode::Lockstep => Due::Tick(k + 1 + u64::from(extra)),
            ClockMode::Realtime => Due::Wall(now + Duration::from_millis(u64::from(extra))),
        };
        if !self.faults.any_channel_fault() {
            self.held.push((due(0), item));
            return;
        }
        let t = k as f64 * self.tick_s;
        let burst = self.bursts.entry(link.clone()).or_default();
        let fate = self.faults.fate(self.seed, &self.me, link, k, t, burst);
        let mut record = |more: Value| {
            let mut e = json!({"event": "fault", "receiver": self.me, "sender": sender});
            if let (Some(e), Value::Object(more)) = (e.as_object_mut(), more) {
                e.extend(more);
                e.extend(fields.clone());
            }
            self.fault_log.push(e);
        };
        match fate {
            Fate::Dropped(cause) => record(json!({"fault": cause.name()})),
            Fate::Deliver {
                delay,
                reordered,
                duplicate_after,
            } => {
                if delay > 0 || reordered || duplicate_after.is_some() {
                    record(json!({
                        "fault": if reordered { "reorder" } else if delay > 0 { "delay" } else { "duplicate" },
                        "delay": delay, "duplicate": duplicate_after.is_some(),
                    }));
                }
                if let Some(after) = duplicate_after {
                    // in realtime a duplicate trails by the fixed delay, or 1 ms
                    let gap = match mode {
                        ClockMode::Lockstep => after,
                        ClockMode::Realtime => (self.faults.delay as u32).max(1),
                    };
                    self.held.push((due(delay + gap), item.clone()));
                }
                self.held.push((due(delay), item));
            }
        }
    }

    /// Takes everything due by tick `k` (lockstep) or by `now` (realtime).
    pub fn due(&mut self, k: u64, now: Instant) -> Vec<T> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < self.held.len() {
            let ready = match self.held[i].0 {
                Due::Tick(d) => d <= k,
                Due::Wall(w) => w <= now,
            };
            if ready {
                out.push(self.held.swap_remove(i).1);
            } else {
                i += 1;
            }
        }
        out
    }
}
