//! A run record as an MCAP file that Foxglove opens as it is.
//!
//! Every channel is JSON-encoded with a JSON-schema schema, and every
//! message's log time is its simulated time (ns from the run's start):
//!
//! | topic | schema | one message per |
//! | --- | --- | --- |
//! | `/vehicles/<id>/state` | `etiquette.VehicleState` | tick the vehicle is on the road |
//! | `/scene` | `foxglove.SceneUpdate` | tick: every vehicle as a to-scale cube, labelled |
//! | `/road` | `foxglove.SceneUpdate` | run: the network's edges as lane-wide lines |
//! | `/events` | `etiquette.Event` | line of `events.jsonl` |
//! | `/agents/<id>/decisions` | `etiquette.Decision` | line of `agents/<id>.jsonl` |
//!
//! The world does not record the commands themselves; a state's `a` is the
//! acceleration the world applied over the tick, which is the agent's
//! command as integrated (or the world's braking for a lost or silent
//! agent), and the decisions behind the commands are on the agents' topics.

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use etiquette_common::separation::Footprint;
use serde_json::{json, Map, Value};

use crate::report::replay::round;
use crate::report::{ReportError, RunRecord};

/// Simulated seconds to nanoseconds of log time (negative and non-finite
/// times are clamped to 0).
fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

fn time(t: f64) -> Value {
    let ns = nanos(t);
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn state_schema() -> Value {
    let num = |d: &str| json!({"type": "number", "description": d});
    json!({
        "title": "etiquette.VehicleState",
        "description": "A vehicle's state after a tick, from trajectories.csv.",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "k": {"type": "integer", "description": "tick"},
            "t": num("simulated time (s)"),
            "id": {"type": "string"},
            "route": {"type": "integer", "description": "route index"},
            "route_name": {"type": "string"},
            "s": num("route distance of the front (m)"),
            "v": num("speed (m/s)"),
            "a": num("acceleration applied over the tick (m/s^2)"),
            "x": num("front position east (m)"),
            "y": num("front position north (m)"),
            "heading": num("heading (rad from east)")
        },
        "required": ["k", "t", "id", "route", "s", "v", "a", "x", "y", "heading"]
    })
}

fn open_schema(title: &str, description: &str) -> Value {
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": {"t": {"type": "number", "description": "simulated time (s)"}},
        "additionalProperties": true
    })
}

/// The parts of `foxglove.SceneUpdate` this file uses.
fn scene_schema() -> Value {
    let vec3 = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
    let color = json!({"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}});
    json!({
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {"type": "object"}},
            "entities": {"type": "array", "items": {
                "type": "object",
                "properties": {
                    "timestamp": {"type": "object"},
                    "frame_id": {"type": "string"},
                    "id": {"type": "string"},
                    "lifetime": {"type": "object"},
                    "frame_locked": {"type": "boolean"},
                    "cubes": {"type": "array", "items": {"type": "object", "properties": {"size": vec3, "color": color}}},
                    "lines": {"type": "array", "items": {"type": "object"}},
                    "texts": {"type": "array", "items": {"type": "object"}}
                }
            }}
        }
    })
}

/// An entity with every primitive list present (Foxglove reads them all).
fn entity(t: f64, id: &str, lifetime_s: f64) -> Map<String, Value> {
    let mut e = Map::new();
    e.insert("timestamp".into(), time(t));
    e.insert("frame_id".into(), json!("map"));
    e.insert("id".into(), json!(id));
    e.insert("lifetime".into(), time(lifetime_s));
    e.insert("frame_locked".into(), json!(false));
    e.insert("metadata".into(), json!([]));
    for list in [
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ] {
        e.insert(list.into(), json!([]));
    }
    e
}

fn rgba(hex: &str, a: f64) -> Value {
    let c = |i: usize| {
        u8::from_str_radix(hex.get(i..i + 2).unwrap_or("80"), 16).unwrap_or(128) as f64 / 255.0
    };
    json!({"r": c(1), "g": c(3), "b": c(5), "a": a})
}

fn pose(x: f64, y: f64, z: f64, heading: f64) -> Value {
    let (s, c) = (heading / 2.0).sin_cos();
    json!({
        "position": {"x": round(x, 1e3), "y": round(y, 1e3), "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": round(s, 1e6), "w": round(c, 1e6)},
    })
}

/// One message before sorting: (log time, channel, payload).
type Pending = (u64, u16, Vec<u8>);

/// Writes `rec` as MCAP to `path`.
pub fn write_mcap(rec: &RunRecord, path: &Path) -> Result<(), ReportError> {
    let file = std::fs::File::create(path).map_err(|e| ReportError::Write {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    write_mcap_to(rec, BufWriter::new(file)).map_err(|message| ReportError::Write {
        path: path.to_owned(),
        message,
    })
}

/// Writes `rec` as MCAP to `w`.
pub fn write_mcap_to<W: Write + Seek>(rec: &RunRecord, w: W) -> Result<(), String> {
    let err = |e: mcap::McapError| e.to_string();
    let p = rec.manifest.scenario.params;
    let options = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .library(format!("etiquette {}", env!("CARGO_PKG_VERSION")));
    let mut out = options.create(w).map_err(err)?;
    let schema = |out: &mut mcap::Writer<W>, v: Value| -> Result<u16, String> {
        let name = v["title"].as_str().unwrap_or("").to_owned();
        out.add_schema(&name, "jsonschema", v.to_string().as_bytes())
            .map_err(err)
    };
    let no_meta = BTreeMap::new();
    let state_s = schema(&mut out, state_schema())?;
    let scene_s = schema(&mut out, scene_schema())?;
    let event_s = schema(
        &mut out,
        open_schema("etiquette.Event", "One line of events.jsonl."),
    )?;
    let decision_s = schema(
        &mut out,
        open_schema(
            "etiquette.Decision",
            "One decision of an agent, from agents/<id>.jsonl.",
        ),
    )?;
    let mut pending: Vec<Pending> = Vec::new();
    let payload = |v: &Value| v.to_string().into_bytes();

    // Vehicle states, and the scene per tick.
    let mut state_ch: BTreeMap<&str, u16> = BTreeMap::new();
    for s in &rec.samples {
        if !state_ch.contains_key(s.id.as_str()) {
            let ch = out
                .add_channel(
                    state_s,
                    &format!("/vehicles/{}/state", s.id),
                    "json",
                    &no_meta,
                )
                .map_err(err)?;
            state_ch.insert(s.id.as_str(), ch);
        }
    }
    let scene_ch = out
        .add_channel(scene_s, "/scene", "json", &no_meta)
        .map_err(err)?;
    let mut scene: BTreeMap<u64, (f64, Vec<Value>)> = BTreeMap::new();
    for s in &rec.samples {
        let msg = json!({
            "timestamp": time(s.t), "k": s.k, "t": s.t, "id": s.id, "route": s.route,
            "route_name": rec.route_name(s.route), "s": s.s, "v": s.v, "a": s.a,
            "x": s.x, "y": s.y, "heading": s.heading,
        });
        pending.push((nanos(s.t), state_ch[s.id.as_str()], payload(&msg)));
        let Some(route) = rec.road.routes.get(s.route) else {
            continue;
        };
        let f = Footprint::on_route(&route.path, s.s, p.length_m, p.width_m);
        let mut e = entity(s.t, &s.id, 1.5 * p.tick_s);
        let colour = rec.colour(s.route);
        e.insert(
            "cubes".into(),
            json!([{
                "pose": pose(f.center.x, f.center.y, 0.75, f.heading),
                "size": {"x": p.length_m, "y": p.width_m, "z": 1.5},
                "color": rgba(colour, 0.9),
            }]),
        );
        e.insert(
            "texts".into(),
            json!([{
                "pose": pose(f.center.x, f.center.y, 2.2, 0.0),
                "billboard": true, "font_size": 14.0, "scale_invariant": true,
                "color": rgba("#111111", 1.0), "text": s.id,
            }]),
        );
        scene
            .entry(s.k)
            .or_insert_with(|| (s.t, Vec::new()))
            .1
            .push(Value::Object(e));
    }
    for (t, entities) in scene.into_values() {
        let msg = json!({"deletions": [], "entities": entities});
        pending.push((nanos(t), scene_ch, payload(&msg)));
    }

    // The road, once, for the whole run.
    let road_ch = out
        .add_channel(scene_s, "/road", "json", &no_meta)
        .map_err(err)?;
    if let Ok((network, _)) = rec.manifest.scenario.build_network() {
        let mut e = entity(0.0, "road", 0.0);
        let lines: Vec<Value> = network
            .edges()
            .iter()
            .map(|edge| {
                let pts: Vec<Value> = edge
                    .path
                    .points()
                    .iter()
                    .map(|q| json!({"x": q.x, "y": q.y, "z": 0.0}))
                    .collect();
                json!({
                    "type": 0, "pose": pose(0.0, 0.0, 0.0, 0.0),
                    "thickness": 2.0 * etiquette_common::road::LANE_OFFSET_M,
                    "scale_invariant": false, "points": pts,
                    "color": rgba("#9a9a9a", 1.0), "colors": [], "indices": [],
                })
            })
            .collect();
        e.insert("lines".into(), Value::Array(lines));
        let msg = json!({"deletions": [], "entities": [Value::Object(e)]});
        pending.push((0, road_ch, payload(&msg)));
    }

    // Events and decisions.
    let events_ch = out
        .add_channel(event_s, "/events", "json", &no_meta)
        .map_err(err)?;
    for e in &rec.events {
        pending.push((
            nanos(e.t),
            events_ch,
            payload(&Value::Object(e.body.clone())),
        ));
    }
    for (id, lines) in &rec.decisions {
        let ch = out
            .add_channel(
                decision_s,
                &format!("/agents/{id}/decisions"),
                "json",
                &no_meta,
            )
            .map_err(err)?;
        for d in lines {
            let t = d.get("t").and_then(Value::as_f64).unwrap_or(0.0);
            pending.push((nanos(t), ch, payload(&Value::Object(d.clone()))));
        }
    }

    // In log-time order, each channel's messages numbered from 1.
    pending.sort_by_key(|m| m.0);
    let mut sequence: BTreeMap<u16, u32> = BTreeMap::new();
    for (log_time, channel_id, data) in pending {
        let seq = sequence.entry(channel_id).or_insert(0);
        *seq += 1;
        out.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: *seq,
                log_time,
                publish_time: log_time,
            },
            &data,
        )
        .map_err(err)?;
    }
    out.finish().map_err(err)?;
    Ok(())
}
