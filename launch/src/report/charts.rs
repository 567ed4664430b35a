//! The report's charts, each a function of the run record that returns an
//! inline `<svg>` element with a fixed id (`timeline`, `time-space-<route>`,
//! `separation`, `speed-<route>`, `delay`).

use std::collections::BTreeMap;

use etiquette_common::separation::{check_separation_brute, Footprint};
use etiquette_common::VehicleId;

use super::record::{RunRecord, Sample};
use super::svg::{route_colour, Axis, Chart};
use crate::agreement::Episode;
use crate::summary::free_pace_delays;

/// Pale red of conflict-zone bands.
const ZONE_FILL: &str = "#f4a6a6";
/// Red of ε and of violations.
const ALARM: &str = "#c00000";

/// A disagreement episode one of whose pair drove by a private ξ other than
/// the one everybody assumed for it.
const UNLIKE_EPISODE: &str = "#ff7f00";

/// A driver more aggressive than the others assumed (ξ above the mean):
/// a filled badge; more defensive: a ring.
const UNLIKE_DRIVER: &str = "#6a3d9a";
/// Separation above this (m) is drawn at the top of its chart: what matters
/// is how close the closest pair came, not how far apart a lone pair was.
pub const SEPARATION_CAP_M: f64 = 25.0;

/// The last simulated time in the record (s).
pub fn end_time(rec: &RunRecord) -> f64 {
    let from_samples = rec.samples.iter().map(|s| s.t).fold(0.0, f64::max);
    let from_events = rec.events.iter().map(|e| e.t).fold(0.0, f64::max);
    let from_summary = rec
        .summary
        .get("sim_s")
        .and_then(serde_json::Value::as_f64)
        .unwrap_or(0.0);
    from_samples.max(from_events).max(from_summary).max(1.0)
}

fn time_axis(rec: &RunRecord) -> Axis {
    Axis::new(0.0, end_time(rec), "simulated time (s)")
}

/// The paper's timeline: network entry times on the top track, and below
/// it one track per conflict point with the times vehicles entered its zone
/// (the paper's single cross has one), one mark per vehicle and crossing,
/// coloured by approach, with a faint line joining each vehicle's network
/// entry to its first crossing.
pub fn timeline(rec: &RunRecord) -> String {
    let points = rec.road.points.len().max(1);
    // Tracks 26 px apart below the network-entry track, so that a road of
    // twenty points stays readable; the paper's cross keeps its 230 px.
    let height = (230.0 + 26.0 * (points as f64 - 1.0)).max(230.0);
    let track = |p: u64| points as f64 - 1.0 - p as f64;
    let mut rows = vec![(points as f64, "network entry".to_owned())];
    if rec.road.points.len() <= 1 {
        rows.push((0.0, "conflict-zone entry".to_owned()));
    } else {
        rows.extend(rec.road.points.iter().enumerate().map(|(i, z)| {
            let kind = if z.merge { "merge" } else { "crossing" };
            (track(i as u64), format!("point {i} ({kind})"))
        }));
    }
    let mut c = Chart::new(
        "timeline",
        time_axis(rec),
        Axis::new(-0.6, points as f64 + 0.6, ""),
    )
    .size(1100.0, height)
    .left_margin(150.0)
    .categories(rows)
    .time_cursor();
    // Marks as tall as the paper's on one track, shorter where tracks crowd.
    let half = if points == 1 { 11.0 } else { 9.0 };
    let spawn: BTreeMap<&str, f64> = rec
        .events_of("spawn")
        .filter_map(|e| Some((e.str("id")?, e.t)))
        .collect();
    let mut crossings: BTreeMap<&str, Vec<(f64, Option<u64>)>> = BTreeMap::new();
    for e in rec.events_of("enter_zone") {
        if let Some(id) = e.str("id") {
            let point = e.body.get("point").and_then(serde_json::Value::as_u64);
            crossings.entry(id).or_default().push((e.t, point));
        }
    }
    // Disagreement episodes first, under the vehicles' marks.
    let episodes = episodes(rec);
    let tick_s = rec.manifest.scenario.params.tick_s;
    let mut unlike_episodes = 0;
    for ep in episodes.iter().filter(|e| e.point < points) {
        // one of the pair drove by a ξ the other did not know
        let private: Vec<String> = [&ep.a, &ep.b]
            .into_iter()
            .filter_map(|id| {
                rec.unlike(id).map(|(class, xi)| {
                    format!(
                        "{id} drove as {} (private ξ {xi:+.2}; the others assumed {:+.2})",
                        class_name(class, xi, rec.assumed_xi),
                        rec.assumed_xi
                    )
                })
            })
            .collect();
        let (fill, class, tip) = if private.is_empty() {
            (ALARM, "episode", describe(ep))
        } else {
            unlike_episodes += 1;
            (
                UNLIKE_EPISODE,
                "episode heterogeneity",
                format!("{}; heterogeneity: {}", describe(ep), private.join("; ")),
            )
        };
        c.bar(
            ep.first_t,
            ep.last_t + tick_s,
            track(ep.point as u64),
            half + 3.0,
            fill,
            class,
            &tip,
        );
    }
    let (mut bolder, mut milder) = (0usize, 0usize);
    let mut per_approach: BTreeMap<usize, usize> = BTreeMap::new();
    for a in &rec.manifest.demand {
        let id = a.id.as_str();
        let colour = rec.colour(a.route_index);
        *per_approach.entry(rec.approach(a.route_index)).or_default() += 1;
        let first_cross = crossings.get(id).and_then(|v| v.first()).copied();
        let top = points as f64;
        // a driver unlike the others' assumption: named in every tooltip,
        // and a badge over each of its crossings
        let unlike = rec.unlike(id).map(|(class, xi)| {
            let bold = xi > rec.assumed_xi;
            if bold {
                bolder += 1;
            } else {
                milder += 1;
            }
            let name = class_name(class, xi, rec.assumed_xi);
            (bold, format!("; driver {name}, private ξ {xi:+.2}"))
        });
        let driver = unlike.as_ref().map_or("", |(_, d)| d.as_str());
        match spawn.get(id) {
            Some(&t) => {
                if let Some((tc, p)) = first_cross {
                    let y = track(p.unwrap_or(0));
                    c.line(
                        &[(t, top - 0.15), (tc, y + 0.15)],
                        &format!("{colour}55"),
                        0.8,
                        None,
                    );
                }
                c.tick_mark(
                    t,
                    top,
                    half,
                    colour,
                    id,
                    &format!(
                        "{id} ({}) entered at {t:.1} s (arrived {:.1} s, {:.2} m/s){driver}",
                        a.route, a.time_s, a.speed_mps
                    ),
                );
            }
            None => c.tick_mark(
                a.time_s,
                top,
                6.0,
                "#999999",
                id,
                &format!(
                    "{id} ({}) arrived at {:.1} s but never entered the network",
                    a.route, a.time_s
                ),
            ),
        }
        for &(t, point) in crossings.get(id).into_iter().flatten() {
            let at = point.map_or(String::new(), |p| format!(" of point {p}"));
            let tip = format!(
                "{id} ({}) entered the conflict zone{at} at {t:.1} s{driver}",
                a.route
            );
            let y = track(point.unwrap_or(0));
            c.tick_mark(t, y, half, colour, id, &tip);
            if let Some((bold, _)) = &unlike {
                let class = if *bold {
                    "driver bolder"
                } else {
                    "driver milder"
                };
                c.badge(t, y, half + 3.5, 2.6, UNLIKE_DRIVER, *bold, class, id, &tip);
            }
        }
    }
    for (ap, n) in per_approach {
        c.legend(
            route_colour(ap),
            &format!("{} ({n} vehicles)", rec.approaches[ap]),
        );
    }
    if !episodes.is_empty() {
        let plain = episodes.len() - unlike_episodes;
        c.legend(ALARM, &format!("disagreement episode ({plain})"));
    }
    if unlike_episodes > 0 {
        c.legend(
            UNLIKE_EPISODE,
            &format!("disagreement episode with a driver unlike the others' assumption ({unlike_episodes})"),
        );
    }
    if bolder > 0 {
        c.legend(
            UNLIKE_DRIVER,
            &format!(
                "● over a crossing: a driver bolder than assumed, ξ above the mean ({bolder})"
            ),
        );
    }
    if milder > 0 {
        c.legend(
            UNLIKE_DRIVER,
            &format!(
                "○ over a crossing: a driver milder than assumed, ξ below the mean ({milder})"
            ),
        );
    }
    if rec
        .manifest
        .demand
        .iter()
        .any(|a| !spawn.contains_key(a.id.as_str()))
    {
        c.legend("#999999", "never entered (queued at the end)");
    }
    c.finish()
}

/// A driver's name in the report: its class where the scenario names
/// classes, else whether it is bolder or milder than assumed.
fn class_name(class: &str, xi: f64, assumed: f64) -> String {
    match class {
        "" => (if xi > assumed {
            "bolder than assumed"
        } else {
            "milder than assumed"
        })
        .to_owned(),
        c => c.to_owned(),
    }
}

/// An episode's tooltip: the pair, the point, the time and the two
/// beliefs.
pub fn describe(ep: &Episode) -> String {
    let order = |o: &[String]| o.join(" → ");
    format!(
        "{} and {} disagreed at point {} from {:.1} s to {:.1} s: {} believed {}; {} believed {}",
        ep.a,
        ep.b,
        ep.point,
        ep.first_t,
        ep.last_t,
        ep.a,
        order(&ep.a_order),
        ep.b,
        order(&ep.b_order)
    )
}

/// The record's disagreement episodes (`disagreement_episodes`; none in
/// records older than them); an entry that is not an [`Episode`] is left
/// out.
pub fn episodes(rec: &RunRecord) -> Vec<Episode> {
    rec.summary
        .get("disagreement_episodes")
        .and_then(serde_json::Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(|e| serde_json::from_value(e.clone()).ok())
        .collect()
}

/// A time–space diagram of approach `ap`: each vehicle's front distance to
/// its route's first conflict point against time, the conflict zones as
/// bands.
pub fn time_space(rec: &RunRecord, ap: usize) -> String {
    let p = rec.manifest.scenario.params;
    let routes: Vec<usize> = (0..rec.road.routes.len())
        .filter(|&r| rec.approach(r) == ap)
        .collect();
    // Per route: the distance of its first conflict point (0 without one).
    let mut d0 = vec![0.0; rec.road.routes.len()];
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut bands: BTreeMap<(i64, i64), Vec<usize>> = BTreeMap::new();
    for &r in &routes {
        let points = rec.road.points_on(r);
        d0[r] = points.first().map_or(0.0, |x| x.1);
        let len = rec.road.routes[r].path.length();
        lo = lo.min(d0[r] - (len + p.length_m + 1.0));
        hi = hi.max(d0[r] + 1.0);
        for z in rec.road.zones_on(r) {
            let i = z.zone;
            // The zone as this route's vehicles see it: the front in
            // [entry, exit + L]; the same band from several routes once.
            let key = |x: f64| (x * 10.0).round() as i64;
            let band = (
                key(d0[r] - (z.member.exit + p.length_m)),
                key(d0[r] - z.member.entry),
            );
            let at = bands.entry(band).or_default();
            if !at.contains(&i) {
                at.push(i);
            }
        }
    }
    let has_points = !bands.is_empty();
    let label = if has_points {
        "distance to the conflict point (m)"
    } else {
        "minus the distance travelled (m)"
    };
    let y = Axis::new(lo, hi, label);
    let mut c = Chart::new(&format!("time-space-{ap}"), time_axis(rec), y).time_cursor();
    for ((y0, y1), points) in &bands {
        let names: Vec<String> = points.iter().map(|i| i.to_string()).collect();
        let label = match points.len() {
            1 => format!("conflict zone of point {}", names[0]),
            2..=4 => format!("conflict zone of points {}", names.join(", ")),
            n => format!("conflict zone of {n} points"),
        };
        c.hband(*y0 as f64 / 10.0, *y1 as f64 / 10.0, ZONE_FILL, &label);
    }
    if has_points {
        c.hline(0.0, "#555555", true, "first conflict point");
    }
    approach_lines(&mut c, rec, ap, 1.2, |s| {
        d0.get(s.route).copied().unwrap_or(0.0) - s.s
    });
    c.legend(ZONE_FILL, "conflict zone (front inside the zone's reach)");
    c.finish()
}

/// One line against time per vehicle coming in by approach `ap`, of
/// `y(sample)`, in the approach's colour, and its legend entry.
fn approach_lines(
    c: &mut Chart,
    rec: &RunRecord,
    ap: usize,
    width: f64,
    y: impl Fn(&Sample) -> f64,
) {
    let colour = route_colour(ap);
    let mut n = 0;
    for (id, track) in rec.tracks() {
        if track.first().is_none_or(|s| rec.approach(s.route) != ap) {
            continue;
        }
        n += 1;
        let pts: Vec<(f64, f64)> = track.iter().map(|s| (s.t, y(s))).collect();
        c.line(&pts, colour, width, Some(id));
    }
    c.legend(colour, &format!("{n} vehicles from {}", rec.approaches[ap]));
}

/// The closest pair's footprint distance at every tick (m), with the ε line
/// and the recorded violations.
pub fn separation(rec: &RunRecord) -> String {
    let p = rec.manifest.scenario.params;
    let series = min_separation_series(rec);
    let top = series
        .iter()
        .map(|x| x.1)
        .fold(p.epsilon_m * 2.0, f64::max)
        .min(SEPARATION_CAP_M);
    let y = Axis::new(
        0.0,
        top * 1.05,
        format!("closest pair's distance (m, capped at {SEPARATION_CAP_M})"),
    );
    let mut c = Chart::new("separation", time_axis(rec), y).time_cursor();
    // One polyline per run of consecutive ticks with two or more vehicles.
    let dt = p.tick_s;
    let mut run: Vec<(f64, f64)> = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    for &(t, d) in &series {
        if t - last_t > 1.5 * dt && !run.is_empty() {
            c.line(&run, "#333333", 1.2, Some("closest pair"));
            run.clear();
        }
        run.push((t, d.min(top * 1.04)));
        last_t = t;
    }
    c.line(&run, "#333333", 1.2, Some("closest pair"));
    c.hline(p.epsilon_m, ALARM, true, &format!("ε = {} m", p.epsilon_m));
    let mut violations = 0;
    for e in rec.events_of("violation") {
        violations += 1;
        let d = e.num("distance_m").unwrap_or(0.0);
        let title = format!(
            "violation at {:.1} s: {} and {} {d:.2} m apart",
            e.t,
            e.str("a").unwrap_or("?"),
            e.str("b").unwrap_or("?")
        );
        c.dot(e.t, d, 3.5, ALARM, &title);
    }
    if let Some(&(t, d)) = series.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
        c.dot(
            t,
            d,
            4.0,
            "#0072b2",
            &format!("minimum {d:.2} m at {t:.1} s"),
        );
        c.legend("#0072b2", &format!("minimum {d:.2} m at {t:.1} s"));
    }
    c.legend("#333333", "closest pair of vehicles");
    c.legend(ALARM, &format!("ε and violations ({violations})"));
    c.finish()
}

/// `(t, d)`: at each tick with two or more vehicles, the least footprint
/// distance (m) between any two of them, computed as the world computes it.
pub fn min_separation_series(rec: &RunRecord) -> Vec<(f64, f64)> {
    let p = rec.manifest.scenario.params;
    let mut out = Vec::new();
    let mut i = 0;
    let samples = &rec.samples;
    while i < samples.len() {
        let k = samples[i].k;
        let mut j = i;
        let mut present: Vec<(VehicleId, Footprint)> = Vec::new();
        while j < samples.len() && samples[j].k == k {
            let s = &samples[j];
            if let Some(route) = rec.road.routes.get(s.route) {
                present.push((
                    VehicleId::new(s.id.clone()),
                    Footprint::on_route(&route.path, s.s, p.length_m, p.width_m),
                ));
            }
            j += 1;
        }
        if let Some(min) = check_separation_brute(&present, p.epsilon_m).min {
            out.push((samples[i].t, min.distance_m));
        }
        i = j;
    }
    out
}

/// Speed profiles of the vehicles of approach `ap` (m/s against s).
pub fn speed(rec: &RunRecord, ap: usize) -> String {
    let p = rec.manifest.scenario.params;
    let y = Axis::new(0.0, p.v_max_mps * 1.08, "speed (m/s)");
    let mut c = Chart::new(&format!("speed-{ap}"), time_axis(rec), y)
        .size(1100.0, 280.0)
        .time_cursor();
    c.hline(p.v_max_mps, "#555555", true, "v_max");
    c.hline(p.v_cross_mps, "#555555", true, "v_c: least crossing speed");
    approach_lines(&mut c, rec, ap, 1.0, |s| s.v);
    c.finish()
}

/// Each vehicle's delay (s) as `summary.json` defines it, by approach.
pub fn delays_by_approach(rec: &RunRecord) -> BTreeMap<usize, Vec<f64>> {
    let mut exits: BTreeMap<String, f64> = BTreeMap::new();
    for e in rec.events_of("exit_zone") {
        if let Some(id) = e.str("id") {
            exits.insert(id.to_owned(), e.t);
        }
    }
    let mut out: BTreeMap<usize, Vec<f64>> = rec
        .approaches_in_use()
        .into_iter()
        .map(|ap| (ap, Vec::new()))
        .collect();
    for (a, d) in free_pace_delays(&rec.manifest, &rec.road, &exits) {
        out.entry(rec.approach(a.route_index)).or_default().push(d);
    }
    out
}

/// The delay distribution per approach: a histogram with one bar per
/// approach in each bin.
pub fn delay(rec: &RunRecord) -> String {
    let by_approach = delays_by_approach(rec);
    let max = by_approach
        .values()
        .flatten()
        .fold(1.0, |a: f64, &b| a.max(b));
    let (_, step) = Axis::new(0.0, max, "").ticks(14);
    let bins = ((max / step).floor() as usize + 1).max(1);
    let mut counts: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (&r, ds) in &by_approach {
        let mut h = vec![0usize; bins];
        for &d in ds {
            h[((d / step).floor() as usize).min(bins - 1)] += 1;
        }
        counts.insert(r, h);
    }
    let top = counts.values().flatten().copied().max().unwrap_or(1).max(1);
    let y = Axis::new(0.0, top as f64 * 1.1, "vehicles");
    let x = Axis::new(
        0.0,
        bins as f64 * step,
        "delay at the zone exit against the free pace from arrival (s)",
    );
    let mut c = Chart::new("delay", x, y).size(1100.0, 300.0);
    let groups = counts.len().max(1) as f64;
    for (g, (&r, h)) in counts.iter().enumerate() {
        let colour = route_colour(r);
        for (b, &n) in h.iter().enumerate() {
            if n == 0 {
                continue;
            }
            let x0 = b as f64 * step + step * (0.08 + 0.84 * g as f64 / groups);
            let x1 = x0 + step * 0.84 / groups;
            let title = format!(
                "{}: {n} vehicle{} delayed {:.1}–{:.1} s",
                rec.approaches[r],
                if n == 1 { "" } else { "s" },
                b as f64 * step,
                (b + 1) as f64 * step
            );
            c.rect(x0, x1, 0.0, n as f64, colour, &title);
        }
        let ds = &by_approach[&r];
        let mean = if ds.is_empty() {
            0.0
        } else {
            ds.iter().sum::<f64>() / ds.len() as f64
        };
        let missing = rec
            .manifest
            .demand
            .iter()
            .filter(|a| rec.approach(a.route_index) == r)
            .count()
            - ds.len();
        let mut label = format!(
            "{}: {} vehicles, mean {mean:.1} s",
            rec.approaches[r],
            ds.len()
        );
        if missing > 0 {
            label.push_str(&format!(", {missing} never crossed"));
        }
        c.legend(colour, &label);
    }
    c.finish()
}
