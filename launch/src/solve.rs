//! `etiquette solve`: the least-action order of one snapshot.

use std::path::Path;

use etiquette_common::snapshot::{Format, Snapshot};
use etiquette_common::solver::{Method, Problem, Solution};
use serde_json::{json, Value};

/// What `solve` prints and how it exits.
#[derive(Debug)]
pub struct SolveOutcome {
    /// Text for stdout.
    pub stdout: String,
    /// Whether a feasible order was found.
    pub solved: bool,
}

/// Options of `etiquette solve`.
#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    /// One JSON object on stdout instead of text.
    pub json: bool,
    /// Which solver.
    pub method: Method,
    /// Also list every lane-consistent order (by brute force).
    pub all_orders: bool,
}

/// Reads, validates and solves a snapshot file. `Err` is a bad input, with
/// a message naming the file and the field.
pub fn solve_file(path: &Path, opts: SolveOptions) -> Result<SolveOutcome, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read snapshot {}: {e}", path.display()))?;
    let snap = Snapshot::parse(&text, Format::from_path(path))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(solve_snapshot(&snap, opts))
}

fn names(pb: &Problem, order: &[usize]) -> Vec<String> {
    order
        .iter()
        .map(|&i| pb.candidates()[i].id.to_string())
        .collect()
}

fn method_name(m: Method) -> &'static str {
    match m {
        Method::Dp => "dp",
        Method::Brute => "brute",
    }
}

/// Solves a parsed snapshot.
pub fn solve_snapshot(snap: &Snapshot, opts: SolveOptions) -> SolveOutcome {
    let pb = &snap.problem;
    let (best, second) = pb.solve_with_runner_up(opts.method);
    let cost = |s: &Solution| pb.cost_value(s.cost_q);
    let plans = |s: &Solution| -> Vec<Value> {
        s.order
            .iter()
            .zip(&s.plans)
            .map(|(&i, p)| {
                let c = &pb.candidates()[i];
                json!({
                    "id": c.id.as_str(), "lane": snap.lanes[c.lane], "kind": p.kind,
                    "t_free": pb.free_entry_s(i), "t_in": p.t_in, "t_out": p.t_out,
                    "v_in": p.v_in, "energy": p.energy,
                })
            })
            .collect()
    };
    let alternatives: Option<Vec<(Vec<String>, Option<f64>)>> = opts.all_orders.then(|| {
        pb.all_orders()
            .into_iter()
            .map(|(o, s)| (names(pb, &o), s.map(|s| cost(&s))))
            .collect()
    });
    let stdout = if opts.json {
        let mut obj = json!({
            "order": best.as_ref().map(|s| names(pb, &s.order)),
            "cost": best.as_ref().map(cost),
            "method": method_name(opts.method),
            "runner_up": second.as_ref().map(|s| json!({
                "order": names(pb, &s.order),
                "cost": cost(s),
                "margin": best.as_ref().map(|b| cost(s) - cost(b)),
            })),
            "plans": best.as_ref().map(plans),
        });
        if let (Some(alts), Some(map)) = (&alternatives, obj.as_object_mut()) {
            let list: Vec<Value> = alts
                .iter()
                .map(|(o, c)| json!({"order": o, "cost": c}))
                .collect();
            map.insert("alternatives".into(), Value::Array(list));
        }
        format!("{obj}\n")
    } else {
        let mut out = String::new();
        match &best {
            None => out.push_str(
                "no feasible order: every order asks some vehicle for an impossible plan\n",
            ),
            Some(b) => {
                out.push_str(&format!(
                    "order      {}   cost {:.6} ({})\n",
                    names(pb, &b.order).join(" → "),
                    cost(b),
                    method_name(opts.method)
                ));
                match &second {
                    Some(s) => out.push_str(&format!(
                        "runner-up  {}   cost {:.6} (+{:.6})\n",
                        names(pb, &s.order).join(" → "),
                        cost(s),
                        cost(s) - cost(b)
                    )),
                    None => out.push_str("runner-up  none feasible\n"),
                }
                out.push_str("\n  vehicle  lane        plan          t_free    t_in     t_out    v_in      √E\n");
                for (&i, p) in b.order.iter().zip(&b.plans) {
                    let c = &pb.candidates()[i];
                    let kind = serde_json::to_value(p.kind)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_owned))
                        .unwrap_or_default();
                    out.push_str(&format!(
                        "  {:<8} {:<11} {:<12} {:>6.2} s {:>6.2} s {:>6.2} s {:>5.2} m/s {:>7.4}\n",
                        c.id.as_str(),
                        snap.lanes[c.lane],
                        kind,
                        pb.free_entry_s(i),
                        p.t_in,
                        p.t_out,
                        p.v_in,
                        p.energy.sqrt()
                    ));
                }
            }
        }
        if let Some(alts) = &alternatives {
            out.push_str("\nall lane-consistent orders:\n");
            for (o, c) in alts {
                let c = c.map_or_else(|| "infeasible".to_owned(), |c| format!("{c:.6}"));
                out.push_str(&format!("  {:<40} {c}\n", o.join(" → ")));
            }
        }
        out
    };
    SolveOutcome {
        stdout,
        solved: best.is_some(),
    }
}
