//! What the agents send the world: commands and liveliness tokens, and
//! what they do to the vehicles.

use std::collections::{BTreeMap, BTreeSet};

use etiquette_common::VehicleId;
use serde_json::json;
use tokio::sync::mpsc;

use crate::record::Record;
use crate::{Status, Vehicle, WorldReport};

/// Agents' liveliness tokens: those up now, and those that vanished before
/// their vehicle entered the network (it enters lost, see [`run`]).
///
/// [`run`]: crate::run
#[derive(Debug, Default)]
pub(crate) struct Tokens {
    pub(crate) up: BTreeSet<VehicleId>,
    pub(crate) gone_before_entry: BTreeSet<VehicleId>,
    /// Reservation managers (`--policy reservation`) whose token is up, and
    /// the last tick each said it handled.
    pub(crate) managers: BTreeMap<usize, Option<u64>>,
    /// Managers whose token vanished, and when (tick).
    pub(crate) managers_gone: BTreeMap<usize, u64>,
}

pub(crate) enum Inbound {
    Command(VehicleId, u64, f64),
    Rejected(&'static str),
    Alive(VehicleId, bool),
    /// A manager's word that it handled a tick.
    Ready(usize, u64),
    /// A manager's token, up or gone.
    ManagerAlive(usize, bool),
}

pub(crate) fn drain(
    rx: &mut mpsc::UnboundedReceiver<Inbound>,
    tokens: &mut Tokens,
    vehicles: &mut [Vehicle],
    index: &BTreeMap<VehicleId, usize>,
    report: &mut WorldReport,
    k: u64,
    mut rec: Option<&mut Record>,
) {
    while let Ok(msg) = rx.try_recv() {
        apply(msg, tokens, vehicles, index, report, k, rec.as_deref_mut());
    }
}

pub(crate) fn apply(
    msg: Inbound,
    tokens: &mut Tokens,
    vehicles: &mut [Vehicle],
    index: &BTreeMap<VehicleId, usize>,
    report: &mut WorldReport,
    k: u64,
    rec: Option<&mut Record>,
) {
    match msg {
        Inbound::Command(id, ck, u) => {
            if let Some(v) = index.get(&id).and_then(|&i| vehicles.get_mut(i)) {
                if v.status == Status::Active && v.cmd.is_none_or(|(old, _)| ck >= old) {
                    v.cmd = Some((ck, u));
                }
            }
        }
        Inbound::Ready(j, ready_k) => {
            if let Some(last) = tokens.managers.get_mut(&j) {
                *last = Some(last.map_or(ready_k, |l| l.max(ready_k)));
            }
        }
        Inbound::ManagerAlive(j, up) => {
            if up {
                if !tokens.managers_gone.contains_key(&j) {
                    tokens.managers.entry(j).or_insert(None);
                }
            } else if tokens.managers.remove(&j).is_some() {
                tokens.managers_gone.insert(j, k);
                report.managers_lost.push(j);
                tracing::warn!(junction = j, "reservation manager lost");
                if let Some(rec) = rec {
                    let t = k as f64 * rec.dt;
                    let _ = rec.event(k, t, "manager_lost", json!({"junction": j}));
                }
            }
        }
        Inbound::Rejected(cause) => {
            *report
                .rejected_messages
                .entry(cause.to_owned())
                .or_default() += 1
        }
        Inbound::Alive(id, up) => {
            if up {
                tokens.up.insert(id);
            } else {
                tokens.up.remove(&id);
                match index.get(&id).and_then(|&i| vehicles.get_mut(i)) {
                    None => {
                        tokens.gone_before_entry.insert(id);
                    }
                    Some(v) if v.status == Status::Active => {
                        v.status = Status::Lost;
                        report.lost.push(id.to_string());
                        tracing::warn!(id = %id, "agent lost: braking its vehicle");
                        if let Some(rec) = rec {
                            let t = k as f64 * rec.dt;
                            let _ = rec.event(
                                k,
                                t,
                                "agent_lost",
                                json!({"id": id, "s": v.state.s, "v": v.state.v}),
                            );
                        }
                    }
                    Some(_) => {}
                }
            }
        }
    }
}
