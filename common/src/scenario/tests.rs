use std::path::Path;

use super::*;

const PAPER: &str = include_str!("../../../scenarios/cross-paper.toml");
const SATURATED: &str = include_str!("../../../scenarios/cross-saturated.toml");
const SMOKE: &str = include_str!("../../../scenarios/cross-smoke.toml");

fn paper() -> Scenario {
    Scenario::parse_toml(PAPER, "scenarios/cross-paper.toml").unwrap()
}

fn field_error(text: &str) -> (String, String, String) {
    match Scenario::parse_toml(text, "x.toml") {
        Err(ScenarioError::Field {
            field,
            value,
            allowed,
            ..
        }) => (field, value, allowed),
        other => panic!("expected a field error, got {other:?}"),
    }
}

#[test]
fn shipped_scenarios_parse() {
    let p = paper();
    assert_eq!(p.name, "cross-paper");
    assert_eq!(p.duration_s, 300.0);
    assert_eq!(p.seed, 1);
    assert_eq!(p.drain_s, 120.0);
    assert_eq!(p.network, NetworkSpec::Cross { arm_m: 20.0 });
    assert_eq!(p.sensing, Sensing::default());
    assert_eq!(p.params, Params::default());
    let routes: Vec<&str> = p.flows.iter().map(|f| f.route.as_str()).collect();
    assert_eq!(routes, ["southbound", "westbound"]);
    for f in &p.flows {
        assert_eq!(
            (f.rate_veh_h, f.speed_mean_mps, f.speed_sd_mps),
            (450.0, 3.0, 1.0)
        );
        assert_eq!((f.speed_min_mps, f.speed_max_mps), (0.0, 4.0));
    }

    let s = Scenario::parse_toml(SATURATED, "scenarios/cross-saturated.toml").unwrap();
    assert_eq!(s.name, "cross-saturated");
    assert!(s.flows.iter().all(|f| f.rate_veh_h == 900.0));
    // Otherwise the paper's experiment.
    let mut as_paper = s.clone();
    as_paper.name = p.name.clone();
    for f in &mut as_paper.flows {
        f.rate_veh_h = 450.0;
    }
    assert_eq!(as_paper, p);

    let m = Scenario::parse_toml(SMOKE, "scenarios/cross-smoke.toml").unwrap();
    assert_eq!(m.name, "cross-smoke");
    assert_eq!((m.duration_s, m.drain_s, m.seed), (40.0, 120.0, 7));
    assert!(m.flows.iter().all(|f| f.rate_veh_h == 450.0));
    assert!(!m.draw_demand(m.seed).is_empty());
}

#[test]
fn round_trips_through_json() {
    let p = paper();
    let json = serde_json::to_string(&p).unwrap();
    assert!(
        json.contains(r#""network":{"template":"cross","arm_m":20.0}"#),
        "{json}"
    );
    let back: Scenario = serde_json::from_str(&json).unwrap();
    assert_eq!(back, p);
    assert_eq!(back.validate("json"), Ok(()));
}

#[test]
fn route_names_match_the_built_network() {
    let p = paper();
    let (_, routes) = p.build_network().unwrap();
    let built: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(built, p.network.route_names());
}

#[test]
fn negative_rate_names_field_and_range() {
    // Make the second flow's rate negative.
    let mut text = PAPER.to_owned();
    let i = text.rfind("rate_veh_h = 450.0").unwrap();
    text.replace_range(i..i + "rate_veh_h = 450.0".len(), "rate_veh_h = -3.0");
    let e = Scenario::parse_toml(&text, "scenarios/x.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "scenarios/x.toml: flows[1].rate_veh_h = -3 is out of range: allowed [0, 20000]"
    );
}

#[test]
fn unknown_fields_carry_tomls_message() {
    for (from, to, unknown) in [
        ("seed = 1", "seed = 1\nspeed = 2", "speed"),
        ("arm_m = 20.0", "arm_m = 20.0\nlanes = 2", "lanes"),
        ("speed_sd_mps = 1.0", "speed_sd_mps = 1.0\nsd = 1.0", "sd"),
    ] {
        let text = PAPER.replacen(from, to, 1);
        let e = Scenario::parse_toml(&text, "scenarios/x.toml").unwrap_err();
        let ScenarioError::Parse { .. } = e else {
            panic!("expected a parse error, got {e:?}");
        };
        let m = e.to_string();
        assert!(m.starts_with("scenarios/x.toml: "), "{m}");
        assert!(m.contains(&format!("unknown field `{unknown}`")), "{m}");
        assert!(m.contains("line"), "{m}");
    }
    let text = PAPER.replacen("[network]", "[network]\n[sensing]\ncell = 3\n[x]", 1);
    let e = Scenario::parse_toml(&text, "x.toml").unwrap_err();
    assert!(matches!(e, ScenarioError::Parse { .. }), "{e}");
    let text = PAPER.replacen(r#"template = "cross""#, r#"template = "cloverleaf""#, 1);
    let e = Scenario::parse_toml(&text, "x.toml").unwrap_err();
    let m = e.to_string();
    assert!(m.contains("unknown variant `cloverleaf`"), "{m}");
    assert!(m.contains("`four-way`") && m.contains("`explicit`"), "{m}");
}

#[test]
fn unknown_and_duplicate_routes_are_named() {
    let text = PAPER.replacen(r#"route = "westbound""#, r#"route = "eastbound""#, 1);
    let (field, value, allowed) = field_error(&text);
    assert_eq!(field, "flows[1].route");
    assert_eq!(value, r#""eastbound""#);
    assert!(
        allowed.contains(r#""southbound", "westbound""#),
        "{allowed}"
    );

    let text = PAPER.replacen(r#"route = "westbound""#, r#"route = "southbound""#, 1);
    let (field, _, allowed) = field_error(&text);
    assert_eq!(field, "flows[1].route");
    assert!(allowed.contains("flows[0]"), "{allowed}");

    let start = PAPER.find("[[flows]]").unwrap();
    let (field, _, _) = field_error(&format!("flows = []\n{}", &PAPER[..start]));
    assert_eq!(field, "flows");
}

#[test]
fn bad_params_are_reported_as_params_fields() {
    let text = format!("{PAPER}\n[params]\nheadway_s = -1.0\n");
    let e = Scenario::parse_toml(&text, "x.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "x.toml: params.headway_s = -1 is out of range: allowed a finite number >= 0"
    );
    let text = format!("{PAPER}\n[params]\nheadway = 1.0\n");
    let e = Scenario::parse_toml(&text, "x.toml").unwrap_err();
    assert!(e.to_string().contains("unknown field `headway`"), "{e}");
    // Speed bounds are checked against the overridden speed limit.
    let text = format!("{PAPER}\n[params]\nv_max_mps = 3.5\nv_cross_mps = 3.0\n");
    let (field, value, allowed) = field_error(&text);
    assert_eq!(
        (field.as_str(), value.as_str()),
        ("flows[0].speed_max_mps", "4")
    );
    assert!(allowed.ends_with("[0, 3.5]"), "{allowed}");
}

#[test]
fn other_ranges_are_checked() {
    let cases = [
        ("name = \"cross-paper\"", "name = \"Cross Paper\"", "name"),
        ("duration_s = 300.0", "duration_s = 0.0", "duration_s"),
        ("duration_s = 300.0", "duration_s = nan", "duration_s"),
        ("arm_m = 20.0", "arm_m = 3.5", "network.arm_m"),
        ("arm_m = 20.0", "arm_m = inf", "network.arm_m"),
        (
            "speed_sd_mps = 1.0",
            "speed_sd_mps = -1.0",
            "flows[0].speed_sd_mps",
        ),
        (
            "speed_mean_mps = 3.0",
            "speed_mean_mps = 5.0",
            "flows[0].speed_mean_mps",
        ),
        (
            "speed_min_mps = 0.0",
            "speed_min_mps = -1.0",
            "flows[0].speed_min_mps",
        ),
    ];
    for (from, to, expected) in cases {
        let (field, _, _) = field_error(&PAPER.replacen(from, to, 1));
        assert_eq!(field, expected, "{to}");
    }
    let (field, _, allowed) =
        field_error(&PAPER.replacen("drain_s = 120.0", "drain_s = 4000.0", 1));
    assert_eq!((field.as_str(), allowed.as_str()), ("drain_s", "[0, 3600]"));
    let (field, _, allowed) = field_error(&format!("{PAPER}\n[sensing]\ncell_m = 1.0\n"));
    assert_eq!(
        (field.as_str(), allowed.as_str()),
        ("sensing.cell_m", "[5, 1000]")
    );
}

/// Every `.toml` file under `dir`, recursively, sorted.
fn toml_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(toml_files(&path));
        } else if path.extension().is_some_and(|e| e == "toml") {
            out.push(path);
        }
    }
    out.sort();
    out
}

#[test]
fn every_shipped_scenario_loads_and_builds() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let files = toml_files(&dir);
    let b3d = files
        .iter()
        .filter(|f| f.parent().unwrap().ends_with("b3d"));
    assert_eq!(b3d.count(), 14, "jnc00-07 and hwy06-11: {files:?}");
    let mut names = std::collections::BTreeSet::new();
    for file in &files {
        let s = Scenario::load(file).unwrap_or_else(|e| panic!("{e}"));
        assert!(names.insert(s.name.clone()), "{}: name taken", s.name);
        let stem = file.file_stem().unwrap().to_str().unwrap();
        assert_eq!(s.name, stem, "a scenario is named after its file");
        let layout = s.road_layout().unwrap();
        let built: Vec<&str> = layout.routes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(built, s.network.route_names(), "{stem}");
        // A vehicle enters at its route's start with its front at 0: it
        // must then be outside every conflict zone on its way.
        for c in &layout.conflicts {
            for (k, &r) in c.routes.iter().enumerate() {
                assert!(
                    c.at[k] > s.params.zone_half_m,
                    "{stem}: {c:?} is within a zone of {}'s start",
                    layout.routes[r].name
                );
            }
        }
        let demand = s.draw_demand(s.seed);
        assert!(!demand.is_empty(), "{stem}");
        // a shipped scenario is a run one machine can hold; the largest,
        // `grid` (the scale scenario), draws about 600
        assert!(demand.len() < 1000, "{stem}: {} vehicles", demand.len());
        assert!(s.duration_s <= 300.0, "{stem}");
    }
}

#[test]
fn template_and_explicit_errors_name_the_network_field() {
    let four = PAPER
        .replacen(r#"template = "cross""#, r#"template = "four-way""#, 1)
        .replacen(r#"route = "southbound""#, r#"route = "south-left""#, 1)
        .replacen(r#"route = "westbound""#, r#"route = "west-through""#, 1);
    let s = Scenario::parse_toml(&four, "x.toml").unwrap();
    assert_eq!(s.network.template(), "four-way");
    let d = s.draw_demand(1);
    assert!(d
        .iter()
        .any(|v| v.route == "south-left" && v.route_index == 6));
    assert!(d
        .iter()
        .any(|v| v.route == "west-through" && v.route_index == 10));

    let e = Scenario::parse_toml(&four.replacen("arm_m = 20.0", "arm_m = 12.0", 1), "x.toml")
        .unwrap_err();
    assert!(
        e.to_string().starts_with(
            "x.toml: network.arm_m = 12 is out of range: allowed [18, 5000] (the approach"
        ),
        "{e}"
    );
    let (field, value, allowed) =
        field_error(&four.replacen(r#"route = "south-left""#, r#"route = "south-u-turn""#, 1));
    assert_eq!(
        (field.as_str(), value.as_str()),
        ("flows[0].route", r#""south-u-turn""#)
    );
    assert!(
        allowed.contains(r#""north-left", "north-through""#),
        "{allowed}"
    );

    let explicit = r#"
        name = "filmed"
        duration_s = 60.0
        seed = 3

        [network]
        template = "explicit"
        [[network.nodes]]
        id = "a"
        x = 0.0
        y = 0.0
        [[network.nodes]]
        id = "b"
        x = 50.0
        y = 0.0
        [[network.edges]]
        id = "ab"
        from = "a"
        to = "b"
        [[network.routes]]
        name = "eastbound"
        edges = ["ab"]

        [[flows]]
        route = "eastbound"
        rate_veh_h = 300.0
        speed_mean_mps = 3.0
        speed_sd_mps = 1.0
        speed_min_mps = 0.0
        speed_max_mps = 4.0
    "#;
    let s = Scenario::parse_toml(explicit, "filmed.toml").unwrap();
    assert_eq!(s.network.route_names(), ["eastbound"]);
    assert!(!s.draw_demand(3).is_empty());
    let json = serde_json::to_string(&s).unwrap();
    assert_eq!(serde_json::from_str::<Scenario>(&json).unwrap(), s);
    let e = Scenario::parse_toml(
        &explicit.replacen(r#"to = "b""#, r#"to = "c""#, 1),
        "f.toml",
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        r#"f.toml: network.edges[0].to = "c" is out of range: allowed a node id: one of "a", "b""#
    );
}

#[test]
fn missing_file_names_path_and_os_error() {
    let path = Path::new("/nonexistent/etiquette/none.toml");
    let e = Scenario::load(path).unwrap_err();
    assert!(matches!(
        e,
        ScenarioError::Io {
            kind: std::io::ErrorKind::NotFound,
            ..
        }
    ));
    let m = e.to_string();
    assert!(
        m.starts_with("/nonexistent/etiquette/none.toml: cannot read: "),
        "{m}"
    );
    assert!(m.contains("No such file"), "{m}");
}

#[test]
fn load_reads_a_shipped_file() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/cross-smoke.toml");
    assert_eq!(Scenario::load(&path).unwrap().name, "cross-smoke");
}

#[test]
fn demand_is_deterministic_and_seeded() {
    let p = paper();
    let a = p.draw_demand(1);
    assert_eq!(a, p.draw_demand(1));
    assert_ne!(a, p.draw_demand(2));
    assert!(!a.is_empty());
    for (i, v) in a.iter().enumerate() {
        assert_eq!(v.id.as_str(), format!("v{:04}", i + 1));
        assert!(v.time_s >= 0.0 && v.time_s < p.duration_s);
        assert_eq!(v.route, p.network.route_names()[v.route_index]);
    }
    assert!(a.windows(2).all(|w| w[0].time_s <= w[1].time_s));
    assert!(a.iter().any(|v| v.route == "southbound"));
    assert!(a.iter().any(|v| v.route == "westbound"));
}

#[test]
fn adding_a_flow_leaves_the_others_alone() {
    let mut one = paper();
    one.flows.truncate(1);
    let both = paper();
    let only: Vec<(f64, f64)> = one
        .draw_demand(5)
        .iter()
        .map(|v| (v.time_s, v.speed_mps))
        .collect();
    let same: Vec<(f64, f64)> = both
        .draw_demand(5)
        .iter()
        .filter(|v| v.route_index == 0)
        .map(|v| (v.time_s, v.speed_mps))
        .collect();
    assert_eq!(only, same);
}

#[test]
fn zero_rate_and_zero_sd() {
    let mut p = paper();
    p.flows[0].rate_veh_h = 0.0;
    p.flows[1].speed_sd_mps = 0.0;
    p.flows[1].speed_mean_mps = 2.5;
    let d = p.draw_demand(3);
    assert!(!d.is_empty());
    assert!(d
        .iter()
        .all(|v| v.route == "westbound" && v.speed_mps == 2.5));
}

/// The mean of `N(mu, sd)` truncated to `[a, b]`, by Simpson's rule.
fn truncated_mean(mu: f64, sd: f64, a: f64, b: f64) -> f64 {
    let n = 10_000;
    let h = (b - a) / n as f64;
    let (mut mass, mut moment) = (0.0, 0.0);
    for i in 0..=n {
        let x = a + h * i as f64;
        let w = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let pdf = (-0.5 * ((x - mu) / sd).powi(2)).exp();
        mass += w * pdf;
        moment += w * pdf * x;
    }
    moment / mass
}

#[test]
fn long_draw_matches_rate_and_truncated_speed() {
    let mut p = paper();
    p.duration_s = DURATION_MAX_S;
    let d = p.draw_demand(11);
    // More than 9999 vehicles: ids widen to keep sorting numerically.
    assert!(d.len() > 9_999);
    assert_eq!(d[0].id.as_str(), "v00001");
    assert!(d.windows(2).all(|w| w[0].id < w[1].id));
    for (k, flow) in p.flows.iter().enumerate() {
        let mine: Vec<&Arrival> = d.iter().filter(|v| v.route_index == k).collect();
        let expected = flow.rate_veh_h * p.duration_s / 3600.0;
        let n = mine.len() as f64;
        assert!((n - expected).abs() < 0.05 * expected, "{n} vs {expected}");
        assert!(mine
            .iter()
            .all(|v| (flow.speed_min_mps..=flow.speed_max_mps).contains(&v.speed_mps)));
        let mean = mine.iter().map(|v| v.speed_mps).sum::<f64>() / n;
        let target = truncated_mean(3.0, 1.0, 0.0, 4.0);
        assert!((target - 2.717).abs() < 1e-3, "{target}");
        assert!((mean - target).abs() < 0.02, "{mean} vs {target}");
    }
}

#[test]
fn narrow_speed_range_falls_back_to_clamping() {
    let mut p = paper();
    for f in &mut p.flows {
        f.speed_min_mps = 3.0;
        f.speed_max_mps = 3.0 + 1e-9;
        f.speed_mean_mps = 3.0;
    }
    assert_eq!(p.validate("x"), Ok(()));
    let d = p.draw_demand(1);
    assert!(d.iter().all(|v| (3.0..=3.0 + 1e-9).contains(&v.speed_mps)));
}

#[test]
fn flow_seeds_differ() {
    let seeds: Vec<u64> = (0..4).map(|k| flow_seed(1, k)).collect();
    for i in 0..seeds.len() {
        for j in 0..i {
            assert_ne!(seeds[i], seeds[j]);
        }
    }
    assert_ne!(flow_seed(1, 0), flow_seed(2, 0));
    // SplitMix64's published first output for seed 0.
    assert_eq!(flow_seed(0, 0), 0xE220_A839_7B1D_CDAF);
}

const MIXED: &str = include_str!("../../../scenarios/cross-mixed.toml");

#[test]
fn drivers_parse_and_the_paper_has_none() {
    assert!(paper().drivers.is_paper());
    let m = Scenario::parse_toml(MIXED, "scenarios/cross-mixed.toml").unwrap();
    let names: Vec<&str> = m.drivers.classes.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["defensive", "normal", "aggressive"]);
    assert_eq!(m.drivers.impatience_per_s, 0.02);
    assert_eq!(m.drivers.mean_xi(m.params.xi), 0.0);
    // a scenario of the paper's serializes without the section
    let text = serde_json::to_string(&paper()).unwrap();
    assert!(!text.contains("drivers"), "{text}");
}

#[test]
fn drivers_errors_name_the_field() {
    let with = |extra: &str| format!("{PAPER}\n{extra}");
    let cases = [
        ("[drivers]\nxi_sd = -1.0", "drivers.xi_sd"),
        ("[drivers]\nimpatience_per_s = 11.0", "drivers.impatience_per_s"),
        (
            "[drivers]\nxi_sd = 0.5\n[[drivers.classes]]\nname = \"a\"\nshare = 1.0\nxi = 0.0",
            "drivers.xi_sd",
        ),
        (
            "[[drivers.classes]]\nname = \"Bad Name\"\nshare = 1.0\nxi = 0.0",
            "drivers.classes[0].name",
        ),
        (
            "[[drivers.classes]]\nname = \"a\"\nshare = 0.5\nxi = 0.0\n[[drivers.classes]]\nname = \"a\"\nshare = 0.5\nxi = 1.0",
            "drivers.classes[1].name",
        ),
        (
            "[[drivers.classes]]\nname = \"a\"\nshare = 0.0\nxi = 0.0",
            "drivers.classes[0].share",
        ),
        (
            "[[drivers.classes]]\nname = \"a\"\nshare = 1.0\nxi = 1000.0",
            "drivers.classes[0].xi",
        ),
        (
            "[[drivers.classes]]\nname = \"a\"\nshare = 0.5\nxi = 0.0",
            "drivers.classes",
        ),
    ];
    for (extra, field) in cases {
        let (f, _, allowed) = field_error(&with(extra));
        assert_eq!(f, field, "{extra}: {allowed}");
    }
    // classes fix the mean: params.xi must stay at 0
    let (f, _, _) = field_error(&with(
        "[params]\nxi = 0.5\n[[drivers.classes]]\nname = \"a\"\nshare = 1.0\nxi = 0.0",
    ));
    assert_eq!(f, "params.xi");
    // an unknown field is a parse error naming it
    match Scenario::parse_toml(&with("[drivers]\nxi_mean = 1.0"), "x.toml") {
        Err(ScenarioError::Parse { message, .. }) => {
            assert!(message.contains("xi_mean"), "{message}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn drivers_are_drawn_from_the_seed_and_leave_the_demand_alone() {
    let m = Scenario::parse_toml(MIXED, "x").unwrap();
    let demand = m.draw_demand(3);
    // the demand is that of the same flows without drivers
    assert_eq!(demand, paper().draw_demand(3));
    let a = m.drivers.draw(3, &demand, 0.0);
    assert_eq!(a, m.drivers.draw(3, &demand, 0.0), "reproducible");
    assert_ne!(a, m.drivers.draw(4, &demand, 0.0), "seeded");
    assert_eq!(a.len(), demand.len());
    for (d, v) in a.iter().zip(&demand) {
        assert_eq!(d.id, v.id);
        let class = m
            .drivers
            .classes
            .iter()
            .find(|c| c.name == d.class)
            .unwrap();
        assert_eq!(d.xi, class.xi);
    }
    // shares, roughly, over many vehicles
    let many: Vec<Arrival> = (0..4000)
        .map(|i| Arrival {
            id: VehicleId(format!("v{i}")),
            route: String::new(),
            route_index: 0,
            time_s: 0.0,
            speed_mps: 3.0,
        })
        .collect();
    let drawn = m.drivers.draw(1, &many, 0.0);
    let share = |name: &str| drawn.iter().filter(|d| d.class == name).count() as f64 / 4000.0;
    assert!(
        (share("defensive") - 0.25).abs() < 0.03,
        "{}",
        share("defensive")
    );
    assert!((share("normal") - 0.5).abs() < 0.03, "{}", share("normal"));
    // a normal spread around params.xi
    let normal = Drivers {
        xi_sd: 0.5,
        ..Drivers::default()
    };
    let xs: Vec<f64> = normal.draw(1, &many, 1.0).iter().map(|d| d.xi).collect();
    let mean = xs.iter().sum::<f64>() / xs.len() as f64;
    let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
    assert!(
        (mean - 1.0).abs() < 0.05 && (sd - 0.5).abs() < 0.05,
        "{mean} {sd}"
    );
    // and alike drivers are the paper's
    assert!(Drivers::default()
        .draw(1, &many, 0.0)
        .iter()
        .all(|d| d.xi == 0.0));
}

#[test]
fn impatience_is_the_time_in_the_network_and_nothing_private() {
    let d = Drivers {
        impatience_per_s: 0.05,
        ..Drivers::default()
    };
    // two agents, assuming 0 and knowing 0.7, differ by the private part
    // alone, at every time
    for t in [0.0, 10.0, 95.5] {
        let theirs = d.slack(0.0, 3.0, t);
        let own = d.slack(0.7, 3.0, t);
        assert!((own - theirs - 0.7).abs() < 1e-12);
        assert!((theirs - 0.05 * (t - 3.0_f64).max(0.0)).abs() < 1e-12);
    }
    assert_eq!(Drivers::default().slack(0.3, 0.0, 100.0), 0.3);
}
