//! The top-down replay: the road network drawn from its edges' polylines,
//! the vehicles drawn to scale as the footprints the world checks, from the
//! recorded trajectories; play, pause, scrub and speed in inline script.
//!
//! The page carries each vehicle's route distance per tick (cm, integers)
//! and the route polylines; the script places a vehicle's `L × W`
//! rectangle centred at `s − L/2` along its route, as
//! [`Footprint::on_route`](etiquette_common::separation::Footprint::on_route)
//! does, so any network draws, not only the cross.

use serde_json::{json, Value};

use super::record::RunRecord;
use super::svg::{esc, route_colour};
use super::ReportError;

/// The replay's script (inline in the page).
const SCRIPT: &str = include_str!("replay.js");

/// Width of a lane as the replay draws it (m): the cross's 3.5 m lanes.
const LANE_W_M: f64 = 2.0 * etiquette_common::road::LANE_OFFSET_M;

/// Rounds to `1/per` (`per` a power of ten), so that a file holds no
/// digits beyond what the record has.
pub(crate) fn round(x: f64, per: f64) -> f64 {
    (x * per).round() / per
}

/// The replay's data, as one JSON value.
pub fn data(rec: &RunRecord) -> Result<Value, ReportError> {
    let p = rec.manifest.scenario.params;
    let (network, _) =
        rec.manifest
            .scenario
            .build_network()
            .map_err(|e| ReportError::Malformed {
                path: rec.dir.join("manifest.json"),
                line: None,
                message: e.to_string(),
            })?;
    let pts = |line: &etiquette_common::road::Polyline| -> Vec<[f64; 2]> {
        line.points()
            .iter()
            .map(|q| [round(q.x, 1e3), round(q.y, 1e3)])
            .collect()
    };
    let edges: Vec<Value> = network
        .edges()
        .iter()
        .map(|e| json!(pts(&e.path)))
        .collect();
    let routes: Vec<Value> = rec
        .road
        .routes
        .iter()
        .enumerate()
        .map(|(i, r)| json!({"name": r.name, "colour": rec.colour(i), "pts": pts(&r.path)}))
        .collect();
    let points: Vec<Value> = rec
        .road
        .points
        .iter()
        .map(|c| {
            let col = |f: &dyn Fn(&etiquette_common::consensus::Member) -> f64| -> Vec<f64> {
                c.members.iter().map(f).collect()
            };
            json!({
                "routes": c.members.iter().map(|m| m.route).collect::<Vec<_>>(),
                "at": col(&|m| m.at),
                "entry": col(&|m| m.entry),
                "exit": col(&|m| m.exit),
            })
        })
        .collect();
    let mut vehicles = Vec::new();
    for (id, track) in rec.tracks() {
        let (Some(first), Some(last)) = (track.first(), track.last()) else {
            continue;
        };
        // One slot per tick from the first to the last; gaps stay null.
        let mut s: Vec<Value> = vec![Value::Null; (last.k - first.k + 1) as usize];
        for x in &track {
            if let Some(slot) = s.get_mut((x.k - first.k) as usize) {
                *slot = json!((x.s * 100.0).round() as i64);
            }
        }
        vehicles.push(json!({"id": id, "r": first.route, "k0": first.k, "s": s}));
    }
    let violations: Vec<Value> = rec
        .events_of("violation")
        .map(|e| json!([e.k, e.str("a"), e.str("b")]))
        .collect();
    let lost: Vec<Value> = rec
        .events_of("agent_lost")
        .map(|e| json!([e.k, e.str("id")]))
        .collect();
    let k_min = rec.samples.iter().map(|s| s.k).min().unwrap_or(0);
    let k_max = rec.samples.iter().map(|s| s.k).max().unwrap_or(0);
    Ok(json!({
        "dt": p.tick_s,
        "k0": k_min,
        "k1": k_max,
        "length": p.length_m,
        "width": p.width_m,
        "zone_half": p.zone_half_m,
        "lane_w": LANE_W_M,
        "edges": edges,
        "routes": routes,
        "points": points,
        "vehicles": vehicles,
        "violations": violations,
        "lost": lost,
    }))
}

/// JSON that is safe inside a `<script>` element: no `<` at all (it can
/// only occur inside strings, where `\u003c` means the same).
fn script_json(v: &Value) -> String {
    v.to_string().replace('<', "\\u003c")
}

/// The replay's HTML: canvas, controls, legend, data and script.
pub fn html(rec: &RunRecord) -> Result<String, ReportError> {
    let data = data(rec)?;
    let mut legend = String::new();
    for (ap, name) in rec.approaches.iter().enumerate() {
        legend.push_str(&format!(
            r#"<li><span class="swatch" style="background:{}"></span>{}</li>"#,
            route_colour(ap),
            esc(name)
        ));
    }
    Ok(format!(
        r##"<div class="replay-box">
<canvas id="replay" width="620" height="620" aria-label="top-down replay"></canvas>
<div class="replay-side">
<p class="clock"><span id="replay-time">t = 0.0 s</span><br><span id="replay-count"></span></p>
<p><button id="replay-play" type="button">Play</button>
<label>speed <select id="replay-speed"><option value="1">1×</option><option value="2">2×</option><option value="5" selected>5×</option><option value="10">10×</option><option value="20">20×</option><option value="50">50×</option></select></label></p>
<p><input id="replay-scrub" type="range" min="0" max="0" step="1" value="0" aria-label="time"></p>
<p><label><input id="replay-labels" type="checkbox" checked> vehicle ids</label></p>
<ul class="keys">{legend}<li><span class="swatch zone"></span>conflict zone</li><li><span class="swatch bad"></span>in a violation this tick</li><li><span class="swatch lost"></span>agent lost</li></ul>
<p class="note">Vehicles are their {l} m × {w} m footprints, to scale. Keys: space plays or pauses, ← → step a tick.</p>
</div>
</div>
<script type="application/json" id="replay-data">{json}</script>
<script>{SCRIPT}</script>"##,
        l = rec.manifest.scenario.params.length_m,
        w = rec.manifest.scenario.params.width_m,
        json = script_json(&data),
    ))
}
