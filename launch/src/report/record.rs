//! Reading a run directory back: the manifest, the trajectories, the events,
//! the summary and the agents' audits, each checked as it is read.
//!
//! Columns and fields are found by name, so a record that gains a column
//! still reads; one that lacks a column or field the report needs is an
//! error naming the file, the line and the field.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use etiquette_common::road::{EdgeId, RoadNetwork};
use etiquette_common::run::{Manifest, RunRoad};
use serde_json::{Map, Value};

use super::svg::route_colour;
use super::ReportError;

/// One row of `trajectories.csv`: a vehicle's state after tick `k`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Tick.
    pub k: u64,
    /// Simulated time (s).
    pub t: f64,
    /// The vehicle.
    pub id: String,
    /// Route index.
    pub route: usize,
    /// Route distance of the front (m).
    pub s: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Acceleration applied over the tick (m/s²): the agent's command as
    /// the world clamped it, or the world's braking for a lost or silent
    /// agent.
    pub a: f64,
    /// Front position east (m).
    pub x: f64,
    /// Front position north (m).
    pub y: f64,
    /// Heading (rad from east).
    pub heading: f64,
}

/// One line of `events.jsonl`.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// What happened: `spawn`, `enter_zone`, `exit_zone`, `done`,
    /// `violation`, `agent_lost`, `unresponsive`, or a fault.
    pub kind: String,
    /// Simulated time (s).
    pub t: f64,
    /// Tick, when the line has one.
    pub k: Option<u64>,
    /// The whole line.
    pub body: Map<String, Value>,
}

impl Event {
    /// A string field, if present.
    pub fn str(&self, key: &str) -> Option<&str> {
        self.body.get(key).and_then(Value::as_str)
    }

    /// A numeric field, if present.
    pub fn num(&self, key: &str) -> Option<f64> {
        self.body.get(key).and_then(Value::as_f64)
    }
}

/// A run record, read whole.
#[derive(Debug)]
pub struct RunRecord {
    /// The run directory.
    pub dir: PathBuf,
    /// `manifest.json`.
    pub manifest: Manifest,
    /// The road every process derived from the scenario.
    pub road: RunRoad,
    /// `summary.json`, in its own field order.
    pub summary: Map<String, Value>,
    /// `trajectories.csv`, in file order (by tick, then vehicle).
    pub samples: Vec<Sample>,
    /// `events.jsonl`, in file order; without its fault records unless read
    /// by [`RunRecord::read_with_faults`].
    pub events: Vec<Event>,
    /// `agents/<id>.jsonl`: each agent's decisions, by vehicle id (empty
    /// when the directory is absent).
    pub decisions: BTreeMap<String, Vec<Map<String, Value>>>,
    /// `drivers.json`: each vehicle's driver class and private ξ, which
    /// only its own agent knew (empty in records older than it).
    pub drivers: BTreeMap<String, (String, f64)>,
    /// The ξ every agent assumed for the others: the population's mean.
    pub assumed_xi: f64,
    /// Each route's approach: routes that start on the same edge come in
    /// by the same approach (the cross has one route per approach; a
    /// roundabout's arm starts several).
    pub approach_of: Vec<usize>,
    /// Each approach's name: its route's, or its first edge's when it
    /// starts several routes.
    pub approaches: Vec<String>,
}

/// Groups routes by their first edge: `(approach of each route, names)`.
fn approaches(road: &RunRoad, network: Option<&RoadNetwork>) -> (Vec<usize>, Vec<String>) {
    let mut first: Vec<Option<EdgeId>> = Vec::new();
    let mut of = Vec::with_capacity(road.routes.len());
    for r in &road.routes {
        let e = r.edges.first().copied();
        let i = first.iter().position(|x| *x == e).unwrap_or_else(|| {
            first.push(e);
            first.len() - 1
        });
        of.push(i);
    }
    let names = first
        .iter()
        .enumerate()
        .map(|(a, e)| {
            let members: Vec<usize> = (0..of.len()).filter(|&r| of[r] == a).collect();
            match (members.as_slice(), e.and_then(|e| network?.edge(e))) {
                ([r], _) => road.routes[*r].name.clone(),
                (_, Some(edge)) => format!("from {}", edge.name),
                _ => format!("approach {a}"),
            }
        })
        .collect();
    (of, names)
}

fn read_text(path: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(path).map_err(|e| ReportError::Read {
        path: path.to_owned(),
        message: e.to_string(),
    })
}

fn malformed(path: &Path, line: Option<usize>, message: impl Into<String>) -> ReportError {
    ReportError::Malformed {
        path: path.to_owned(),
        line,
        message: message.into(),
    }
}

/// A JSON object with its line number (1-based).
pub(crate) type NumberedObject = (usize, Map<String, Value>);

/// Reads a JSON-lines file: one object per non-blank line.
pub(crate) fn read_jsonl(path: &Path) -> Result<Vec<NumberedObject>, ReportError> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        out.push((i + 1, object_line(path, i + 1, line)?));
    }
    Ok(out)
}

/// Line `n` of `path` as a JSON object.
fn object_line(path: &Path, n: usize, line: &str) -> Result<Map<String, Value>, ReportError> {
    match serde_json::from_str::<Value>(line) {
        Ok(Value::Object(o)) => Ok(o),
        Ok(_) => Err(malformed(path, Some(n), "not a JSON object")),
        Err(e) => Err(malformed(path, Some(n), e.to_string())),
    }
}

fn read_json_object(path: &Path) -> Result<Map<String, Value>, ReportError> {
    match serde_json::from_str::<Value>(&read_text(path)?) {
        Ok(Value::Object(o)) => Ok(o),
        Ok(_) => Err(malformed(path, None, "not a JSON object")),
        Err(e) => Err(malformed(path, Some(e.line()), e.to_string())),
    }
}

/// Reads and validates `manifest.json`.
fn read_manifest(path: &Path) -> Result<Manifest, ReportError> {
    let m: Manifest = serde_json::from_str(&read_text(path)?)
        .map_err(|e| malformed(path, Some(e.line()), e.to_string()))?;
    m.scenario
        .validate(&path.display().to_string())
        .map_err(|e| malformed(path, None, e.to_string()))?;
    Ok(m)
}

/// The columns of `trajectories.csv` the report reads.
const COLUMNS: [&str; 10] = ["k", "t", "id", "route", "s", "v", "a", "x", "y", "heading"];

/// Parses `trajectories.csv` text; `path` names it in errors.
pub(crate) fn parse_trajectories(text: &str, path: &Path) -> Result<Vec<Sample>, ReportError> {
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = match lines.next() {
        Some((_, h)) => h.split(',').map(str::trim).collect(),
        None => return Err(malformed(path, Some(1), "empty file: no header")),
    };
    let mut col = [0usize; COLUMNS.len()];
    for (c, name) in col.iter_mut().zip(COLUMNS) {
        *c = header.iter().position(|h| *h == name).ok_or_else(|| {
            malformed(
                path,
                Some(1),
                format!("header lacks column `{name}` (has {})", header.join(",")),
            )
        })?;
    }
    let mut out = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != header.len() {
            return Err(malformed(
                path,
                Some(i + 1),
                format!("{} fields, the header has {}", cells.len(), header.len()),
            ));
        }
        let cell = |j: usize| cells[col[j]].trim();
        let num = |j: usize| -> Result<f64, ReportError> {
            match cell(j).parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                _ => Err(malformed(
                    path,
                    Some(i + 1),
                    format!(
                        "column `{}`: {:?} is not a finite number",
                        COLUMNS[j],
                        cell(j)
                    ),
                )),
            }
        };
        let int = |j: usize| -> Result<u64, ReportError> {
            cell(j).parse::<u64>().map_err(|_| {
                malformed(
                    path,
                    Some(i + 1),
                    format!(
                        "column `{}`: {:?} is not a non-negative integer",
                        COLUMNS[j],
                        cell(j)
                    ),
                )
            })
        };
        if cell(2).is_empty() {
            return Err(malformed(path, Some(i + 1), "column `id` is empty"));
        }
        out.push(Sample {
            k: int(0)?,
            t: num(1)?,
            id: cell(2).to_owned(),
            route: usize::try_from(int(3)?).unwrap_or(usize::MAX),
            s: num(4)?,
            v: num(5)?,
            a: num(6)?,
            x: num(7)?,
            y: num(8)?,
            heading: num(9)?,
        });
    }
    Ok(out)
}

/// Parses the events of `events.jsonl`; every line needs `event` and `t`.
/// Fault records (one per faulty message, hundreds of thousands in a faulty
/// run) are only checked to be JSON unless `with_faults`.
fn parse_events(path: &Path, with_faults: bool) -> Result<Vec<Event>, ReportError> {
    let text = read_text(path)?;
    let mut lines = Vec::new();
    for kept in crate::summary::kept_lines(&text, with_faults) {
        let (n, line) = kept.map_err(|(n, e)| malformed(path, Some(n), e.to_string()))?;
        lines.push((n, object_line(path, n, line)?));
    }
    lines
        .into_iter()
        .map(|(line, body)| {
            let kind = body
                .get("event")
                .and_then(Value::as_str)
                .ok_or_else(|| malformed(path, Some(line), "no string field `event`"))?
                .to_owned();
            let t = body
                .get("t")
                .and_then(Value::as_f64)
                .ok_or_else(|| malformed(path, Some(line), "no numeric field `t`"))?;
            let k = body.get("k").and_then(Value::as_u64);
            Ok(Event { kind, t, k, body })
        })
        .collect()
}

impl RunRecord {
    /// Reads the run directory `dir` but the fault records of its events,
    /// which the page does not show. Every file but `agents/` is required.
    pub fn read(dir: &Path) -> Result<Self, ReportError> {
        Self::read_with(dir, false)
    }

    /// Reads the run directory `dir`, every event included (for a lossless
    /// export such as MCAP).
    pub fn read_with_faults(dir: &Path) -> Result<Self, ReportError> {
        Self::read_with(dir, true)
    }

    fn read_with(dir: &Path, with_faults: bool) -> Result<Self, ReportError> {
        if !dir.is_dir() {
            return Err(ReportError::Read {
                path: dir.to_owned(),
                message: "not a directory".into(),
            });
        }
        let manifest_path = dir.join("manifest.json");
        let manifest = read_manifest(&manifest_path)?;
        let road =
            RunRoad::new(&manifest.scenario).map_err(|e| malformed(&manifest_path, None, e))?;
        let summary = read_json_object(&dir.join("summary.json"))?;
        let traj_path = dir.join("trajectories.csv");
        let samples = parse_trajectories(&read_text(&traj_path)?, &traj_path)?;
        let routes = road.routes.len();
        if let Some((i, bad)) = samples.iter().enumerate().find(|(_, s)| s.route >= routes) {
            return Err(malformed(
                &traj_path,
                Some(i + 2),
                format!(
                    "route {} does not exist: the network has {routes} routes",
                    bad.route
                ),
            ));
        }
        let events = parse_events(&dir.join("events.jsonl"), with_faults)?;
        let mut decisions = BTreeMap::new();
        let agents = dir.join("agents");
        if agents.is_dir() {
            let rd = std::fs::read_dir(&agents).map_err(|e| ReportError::Read {
                path: agents.clone(),
                message: e.to_string(),
            })?;
            let mut files: Vec<PathBuf> = rd
                .filter_map(Result::ok)
                .map(|e| e.path())
                // `<id>.jsonl` only: not `<id>.faults.jsonl` and the like.
                .filter(|p| crate::summary::is_audit(p))
                .collect();
            files.sort();
            for f in files {
                let id = f
                    .file_stem()
                    .and_then(|s| s.to_str())
                    .unwrap_or_default()
                    .to_owned();
                let lines = read_jsonl(&f)?.into_iter().map(|(_, o)| o).collect();
                decisions.insert(id, lines);
            }
        }
        let network = manifest.scenario.build_network().ok().map(|(n, _)| n);
        let (approach_of, approaches) = approaches(&road, network.as_ref());
        let drivers = read_drivers(&dir.join("drivers.json"))?;
        let assumed_xi = manifest
            .scenario
            .drivers
            .mean_xi(manifest.scenario.params.xi);
        Ok(Self {
            drivers,
            assumed_xi,
            approach_of,
            approaches,
            dir: dir.to_owned(),
            manifest,
            road,
            summary,
            samples,
            events,
            decisions,
        })
    }

    /// Vehicle `id`'s driver, if it is not what the others assumed: its
    /// class and private ξ.
    pub fn unlike(&self, id: &str) -> Option<(&str, f64)> {
        self.drivers
            .get(id)
            .filter(|(_, xi)| (xi - self.assumed_xi).abs() > 1e-9)
            .map(|(c, xi)| (c.as_str(), *xi))
    }

    /// The name of route `r` (its index when out of range).
    pub fn route_name(&self, r: usize) -> String {
        self.road
            .routes
            .get(r)
            .map_or_else(|| format!("route {r}"), |x| x.name.clone())
    }

    /// The approach of route `r` (0 when out of range).
    pub fn approach(&self, r: usize) -> usize {
        self.approach_of.get(r).copied().unwrap_or(0)
    }

    /// The colour of route `r`: its approach's.
    pub fn colour(&self, r: usize) -> &'static str {
        route_colour(self.approach(r))
    }

    /// The approaches that have vehicles in the demand.
    pub fn approaches_in_use(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self
            .manifest
            .demand
            .iter()
            .map(|a| self.approach(a.route_index))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Each vehicle's samples, by id, in tick order.
    pub fn tracks(&self) -> BTreeMap<&str, Vec<&Sample>> {
        let mut out: BTreeMap<&str, Vec<&Sample>> = BTreeMap::new();
        for s in &self.samples {
            out.entry(s.id.as_str()).or_default().push(s);
        }
        out
    }

    /// Events of one kind, in file order.
    pub fn events_of<'a>(&'a self, kind: &'a str) -> impl Iterator<Item = &'a Event> + 'a {
        self.events.iter().filter(move |e| e.kind == kind)
    }
}

/// `drivers.json` (`{"drivers": [{"id", "class", "xi"}, ...]}`): absent in
/// records older than it (then empty); malformed, an error naming it.
fn read_drivers(path: &Path) -> Result<BTreeMap<String, (String, f64)>, ReportError> {
    if !path.exists() {
        return Ok(BTreeMap::new());
    }
    let v: Value = serde_json::from_str(&read_text(path)?)
        .map_err(|e| malformed(path, None, e.to_string()))?;
    let list = v
        .get("drivers")
        .and_then(Value::as_array)
        .ok_or_else(|| malformed(path, None, "no `drivers` array"))?;
    let mut out = BTreeMap::new();
    for (i, d) in list.iter().enumerate() {
        let field = |f: &str| malformed(path, None, format!("drivers[{i}]: no `{f}`"));
        let id = d
            .get("id")
            .and_then(Value::as_str)
            .ok_or_else(|| field("id"))?;
        let class = d.get("class").and_then(Value::as_str).unwrap_or("");
        let xi = d
            .get("xi")
            .and_then(Value::as_f64)
            .ok_or_else(|| field("xi"))?;
        out.insert(id.to_owned(), (class.to_owned(), xi));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trajectories_parse_by_column_name() {
        let text =
            "k,t,id,route,s,v,a,x,y,heading,extra\n1,0.10,v1,0,0.3,3.0,0.0,-1.75,19.7,-1.5708,z\n";
        let s = parse_trajectories(text, Path::new("t.csv")).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].id, "v1");
        assert_eq!(s[0].y, 19.7);
    }

    #[test]
    fn malformed_trajectories_name_the_file_line_and_column() {
        for (text, needle) in [
            ("", "no header"),
            ("k,t,id,route,s,v,a,x,y\n", "lacks column `heading`"),
            (
                "k,t,id,route,s,v,a,x,y,heading\n1,0.1,v1,0,0.3\n",
                "5 fields",
            ),
            (
                "k,t,id,route,s,v,a,x,y,heading\n1,0.1,v1,0,abc,3,0,0,0,0\n",
                "column `s`",
            ),
            (
                "k,t,id,route,s,v,a,x,y,heading\n1,0.1,v1,0,NaN,3,0,0,0,0\n",
                "finite",
            ),
            (
                "k,t,id,route,s,v,a,x,y,heading\n-1,0.1,v1,0,1,3,0,0,0,0\n",
                "column `k`",
            ),
        ] {
            let e = parse_trajectories(text, Path::new("run/trajectories.csv"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("run/trajectories.csv") && e.contains(needle),
                "{text:?}: {e}"
            );
        }
        let e = parse_trajectories(
            "k,t,id,route,s,v,a,x,y,heading\n1,0.1,v1,0,1,3,0,0,0,0\n2,x,v1,0,1,3,0,0,0,0\n",
            Path::new("t.csv"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("t.csv:3"), "{e}");
    }
}
