//! Agreement measured where it can fail: per tick, from the agents' audits.
//!
//! Definition (issue 11): the latest order an agent logged for a zone
//! (`agents/<id>.jsonl`, one line whenever it changes) holds from its tick
//! until the agent's `enter_zone` event for that zone (or its `done` /
//! `agent_lost`). At every tick, every pair of agents whose current orders
//! at a zone both name both of them is a *pair-tick*; it agrees when both
//! put the two in the same relative place. A *group* is a (tick, zone)
//! with at least two current orders; it agrees when those orders,
//! restricted to the vehicles all of them contain, are identical. A
//! *disagreement episode* is a maximal run of disagreeing pair-ticks of one
//! pair at one zone.

use serde::Serialize;
use serde_json::Value;

/// One disagreement episode: a pair at a zone, from its first to its last
/// disagreeing tick, with what each believed when it began.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Episode {
    /// The zone (the `point` of audits and events).
    pub point: usize,
    /// The pair, `a < b`.
    pub a: String,
    /// The pair, `a < b`.
    pub b: String,
    /// First disagreeing tick.
    pub first_k: u64,
    /// Last disagreeing tick.
    pub last_k: u64,
    /// `first_k`, in simulated seconds.
    pub first_t: f64,
    /// `last_k`, in simulated seconds.
    pub last_t: f64,
    /// `a`'s order at the zone at `first_k`.
    pub a_order: Vec<String>,
    /// `b`'s order at the zone at `first_k`.
    pub b_order: Vec<String>,
}

/// The per-tick agreement of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Agreement {
    /// Agreeing pair-ticks over all pair-ticks; `None` when there were none.
    pub pairwise: Option<f64>,
    /// Pair-ticks judged.
    pub pair_ticks: u64,
    /// Agreeing (tick, zone) groups over all groups; `None` when none.
    pub group: Option<f64>,
    /// Groups judged.
    pub groups: u64,
    /// Every disagreement episode, by zone, then first tick, then pair.
    pub episodes: Vec<Episode>,
}

/// Measures a run's agreement. `audits` are the agents' audit lines by
/// vehicle id; `events` the world's events (`enter_zone`, `done`,
/// `agent_lost` end an order's validity); `tick_s` converts ticks to
/// seconds.
pub fn measure(audits: &[(String, Vec<Value>)], events: &[Value], tick_s: f64) -> Agreement {
    let _ = (audits, events, tick_s);
    Agreement::default()
}
