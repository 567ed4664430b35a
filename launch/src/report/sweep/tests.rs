//! Tests of the sweep's parsing, aggregation and heat maps.

use super::*;

/// A sweep written before the per-tick agreement: `order_agreement`.
const OLD: &str = "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m,extra\n\
    0,0,1,0,1.0,540,10.0,2.0,x\n\
    0,0,2,0,0.5,560,12.0,1.5,x\n\
    0.3,5,1,2,,500,20.0,0.5,x\n";

/// A sweep with the per-tick agreement.
const NEW: &str = "drop,delay,seed,violations,commit_agreement,pairwise_agreement,group_agreement,grant_agreement,disagreement_episodes,throughput_veh_h,mean_delay_s,p95_delay_s,min_separation_m,decision_msgs_per_veh_s\n\
    0,0,1,0,1.0,1.0,1.0,1.0,0,540,10.0,20.0,2.0,0\n\
    0,0,2,0,1.0,1.0,1.0,1.0,0,560,12.0,22.0,1.5,0\n\
    0.3,5,1,0,1.0,0.99,0.95,0.96,3,500,20.0,40.0,1.9,0\n\
    0.3,5,2,0,1.0,0.97,0.93,0.92,5,480,22.0,44.0,1.8,0\n";

/// The index of the metric named `name`.
fn at(name: &str) -> usize {
    METRICS.iter().position(|m| m.name() == name).unwrap()
}

#[test]
fn cells_combine_their_seeds() {
    let sweep = parse_sweep(OLD, Path::new("sweep.csv")).unwrap();
    assert_eq!(sweep.rows.len(), 3);
    let cells = aggregate(&sweep.rows);
    let a = &cells[&(0f64.to_bits(), 0f64.to_bits())];
    assert_eq!(a.seeds, 2);
    assert_eq!(a.values[at("violations")], Some(0.0));
    assert_eq!(
        a.values[at("commit_agreement")],
        Some(0.75),
        "read from order_agreement"
    );
    assert_eq!(a.values[at("throughput_veh_h")], Some(550.0));
    assert_eq!(a.values[at("min_separation_m")], Some(1.5));
    let b = &cells[&(0.3f64.to_bits(), 5f64.to_bits())];
    assert_eq!(
        b.values[at("commit_agreement")],
        None,
        "an empty agreement is missing, not zero"
    );
    assert_eq!(b.values[at("violations")], Some(2.0));
}

#[test]
fn per_tick_agreement_shows_its_mean_and_least_seed() {
    let sweep = parse_sweep(NEW, Path::new("sweep.csv")).unwrap();
    assert!(sweep.columns.iter().all(|&c| c), "every column is there");
    let cells = aggregate(&sweep.rows);
    let c = &cells[&(0.3f64.to_bits(), 5f64.to_bits())];
    let p = at("pairwise_agreement");
    assert!((c.values[p].unwrap() - 0.98).abs() < 1e-12);
    assert_eq!(c.least[p], Some(0.97));
    assert_eq!(c.least[at("group_agreement")], Some(0.93));
    assert_eq!(c.least[at("grant_agreement")], Some(0.92));
    assert_eq!(c.values[at("disagreement_episodes")], Some(8.0), "summed");
    assert_eq!(c.least[at("throughput_veh_h")], None, "a plain mean");
    let page = render_sweep(&sweep, Path::new("sweeps/x"));
    for name in [
        "pairwise_agreement",
        "group_agreement",
        "grant_agreement",
        "commit_agreement",
    ] {
        assert!(page.contains(&format!(r#"id="heat-{name}""#)), "{name}");
    }
    assert!(
        page.contains("min 0.9700") && page.contains("min 0.9300"),
        "the least seed"
    );
    assert!(page.contains("8 disagreement episodes"), "in the tooltip");
    assert!(page.contains("0.9800 / 0.9700"), "the table: mean / min");
    assert!(page.contains("<th>disagreement_episodes</th>"));
}

#[test]
fn the_page_has_a_heat_map_per_metric_and_no_external_reference() {
    let sweep = parse_sweep(OLD, Path::new("sweep.csv")).unwrap();
    let page = render_sweep(&sweep, Path::new("sweeps/x"));
    for name in [
        "violations",
        "commit_agreement",
        "throughput_veh_h",
        "mean_delay_s",
        "min_separation_m",
    ] {
        assert!(page.contains(&format!(r#"id="heat-{name}""#)), "{name}");
    }
    // an old sweep has no per-tick agreement: no map, no column
    assert!(!page.contains("heat-pairwise_agreement"));
    assert!(!page.contains("heat-group_agreement"));
    assert!(!page.contains("disagreement_episodes"));
    assert!(!page.contains("http://") && !page.contains("https://"));
}

#[test]
fn a_policy_maps_only_the_metrics_it_has() {
    let csv = "policy,drop,delay,seed,violations,commit_agreement,pairwise_agreement,grant_agreement,throughput_veh_h,mean_delay_s,min_separation_m\n\
               least-action,0,0,1,0,1.0,0.99,,800,10.0,2.0\n\
               reservation,0,0,1,0,,,0.97,500,30.0,1.5\n";
    let sweep = parse_sweep(csv, Path::new("sweep.csv")).unwrap();
    let page = render_sweep(&sweep, Path::new("sweeps/x"));
    for (map, shown) in [
        ("pairwise_agreement-least-action", true),
        ("pairwise_agreement-reservation", false),
        ("grant_agreement-reservation", true),
        ("grant_agreement-least-action", false),
        ("throughput_veh_h-reservation", true),
    ] {
        assert_eq!(
            page.contains(&format!(r#"id="heat-{map}""#)),
            shown,
            "{map}"
        );
    }
}

#[test]
fn quoted_fields_and_failed_runs_read() {
    let text = "drop,delay,seed,violations,commit_agreement,throughput_veh_h,mean_delay_s,min_separation_m,error,run_dir\n\
        0,0,1,0,1,540,10,2,,runs/a\n\
        0,0,2,,,,,,\"world exited, code 2: \"\"x\"\"\",runs/b\n";
    let sweep = parse_sweep(text, Path::new("sweep.csv")).unwrap();
    let rows = &sweep.rows;
    assert_eq!(rows.len(), 2);
    assert!(!rows[0].failed && rows[1].failed);
    assert_eq!(rows[1].metrics, [None; METRICS.len()]);
    let cells = aggregate(rows);
    let c = &cells[&(0f64.to_bits(), 0f64.to_bits())];
    assert_eq!((c.seeds, c.failed), (2, 1));
    assert_eq!(c.values[at("throughput_veh_h")], Some(540.0));
    assert_eq!(
        csv_fields(r#"a, "b,c" ,"d""e""#).unwrap(),
        vec!["a", "b,c", r#"d"e"#]
    );
    assert!(csv_fields(r#"a,"b"#).is_err());
}

#[test]
fn bad_sweeps_name_the_file_line_and_column() {
    for (text, needle) in [
        ("", "no header"),
        ("drop,delay,seed\n", "lacks column `violations`"),
        (
            "drop,delay,seed,violations,throughput_veh_h,mean_delay_s,min_separation_m\n",
            "lacks column `commit_agreement`",
        ),
        (
            "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m\n0,0,1,0,1,5\n",
            "sweep.csv:2: 6 fields",
        ),
        (
            "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m\n0,0,x,0,1,5,1,1\n",
            "column `seed`",
        ),
        (
            "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m\nlots,0,1,0,1,5,1,1\n",
            "column `drop`",
        ),
        (
            "drop,delay,seed,violations,commit_agreement,pairwise_agreement,throughput_veh_h,mean_delay_s,min_separation_m\n0,0,1,0,1,most,5,1,1\n",
            "column `pairwise_agreement`",
        ),
    ] {
        let e = parse_sweep(text, Path::new("d/sweep.csv")).unwrap_err().to_string();
        assert!(e.contains("d/sweep.csv") && e.contains(needle), "{text:?}: {e}");
    }
}
