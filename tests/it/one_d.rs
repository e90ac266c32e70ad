//! The 1D depth-averaged model (`scene.model = "1d"`, MODEL.md §9): its
//! verification against analytic solutions (Ritter, Stoker, the normal
//! depth of §9.2's friction law), the mapping of scene files, and the
//! engine contract it shares with the particle model (checkpoints and a
//! bit-identical resume, stop requests, the same gauges, the CLI).

use std::path::Path;

use assert_cmd::Command;
use mpsdf::checkpoint::policy::CheckpointPolicy;
use mpsdf::checkpoint::store::Store;
use mpsdf::engine::{self, Checkpointing, Control, Outcome, RunOptions, Start, StopReason};
use mpsdf::output::hdf5::read_series;
use mpsdf::output::{AttrValue, MemorySink};
use mpsdf::scene::Case;
use mpsdf::sim::egashira::Mixture;

const G: f64 = 9.81;

/// The binary, with HDF5 file locking off (tests share a temporary directory).
fn mpsdf() -> Command {
    let mut c = Command::cargo_bin("mpsdf").unwrap();
    c.env("HDF5_USE_FILE_LOCKING", "FALSE");
    c
}

/// `mpsdf run SCENE --out OUT --set S...` (each of `sets` a `key=value`), which must succeed; returns OUT/results.h5.
fn run_with(scene: &Path, out: &Path, sets: &[&str]) -> std::path::PathBuf {
    let mut cmd = mpsdf();
    cmd.arg("run").arg(scene).arg("--out").arg(out);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.assert().success();
    out.join("results.h5")
}

/// A frictionless water dam break on a horizontal floor from x = 0 to 4 m:
/// depth h0 for x < 1 m, `h_right` beyond (0: a dry bed).
fn dam_break(h0: f64, h_right: f64, dx: f64, end: f64) -> Case {
    let right = if h_right > 0.0 {
        format!("[[scene.fluid]]\nmin = [1.0, 0.0]\nmax = [4.0, {h_right}]\n")
    } else {
        String::new()
    };
    let text = format!(
        r#"
[scene]
name = "dam-break-1d"
spacing = 0.01
domain = {{ min = [-0.1, -0.1], max = [4.1, 1.0] }}
model = "1d"
one_d = {{ dx = {dx}, friction = false, courant = 0.2 }}
[scene.material]
[[scene.walls]]
points = [[0.0, 0.5], [0.0, 0.0], [4.0, 0.0], [4.0, 0.5]]
[[scene.fluid]]
min = [0.0, 0.0]
max = [1.0, {h0}]
{right}
[solver]
courant = 0.05
end_time = {end}
output_interval = {end}
"#
    );
    Case::from_text(&text, "dam-break-1d.toml", &[]).expect("the 1D dam break parses")
}

/// Runs a case to its end; the sink and the final `/profiles/one_d` (x, h) with its time.
fn run(case: &Case) -> (MemorySink, Vec<f64>, Vec<f64>, f64) {
    let mut sink = MemorySink::default();
    let s = engine::run(case, Start::Fresh, &RunOptions::default(), &mut sink, &mut |_| {}).expect("the run writes");
    assert_eq!(s.outcome, Outcome::Completed, "{:?}", s.outcome);
    let (x, h, t) = profile(&sink);
    (sink, x, h, t)
}

fn profile(sink: &MemorySink) -> (Vec<f64>, Vec<f64>, f64) {
    let (_, attrs, data) = sink.profiles.iter().find(|p| p.0 == "one_d").expect("/profiles/one_d");
    let get = |n: &str| data.iter().find(|d| d.0 == n).map(|d| d.2.clone()).expect(n);
    let t = attrs.iter().find_map(|(k, v)| match (k.as_str(), v) {
        ("time", AttrValue::Real(t)) => Some(*t),
        _ => None,
    });
    (get("x"), get("h"), t.expect("time attribute"))
}

/// Ritter (1892): depth of a dam break over a dry bed, dam at x0.
fn ritter(x: f64, t: f64, h0: f64, x0: f64) -> f64 {
    let c0 = (G * h0).sqrt();
    let xi = (x - x0) / t;
    if xi <= -c0 {
        h0
    } else if xi >= 2.0 * c0 {
        0.0
    } else {
        (2.0 * c0 - xi).powi(2) / (9.0 * G)
    }
}

/// Stoker (1957): dam break over a wet bed; the middle depth h_m solves
/// 2(c_l − c_m) = (h_m − h_r) √(g (h_m + h_r) / (2 h_m h_r)).
fn stoker(x: f64, t: f64, hl: f64, hr: f64, x0: f64) -> f64 {
    let cl = (G * hl).sqrt();
    let gap = |hm: f64| 2.0 * (cl - (G * hm).sqrt()) - (hm - hr) * (G * (hm + hr) / (2.0 * hm * hr)).sqrt();
    let (mut a, mut b) = (hr, hl);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if gap(m) > 0.0 {
            a = m
        } else {
            b = m
        }
    }
    let hm = 0.5 * (a + b);
    let um = 2.0 * (cl - (G * hm).sqrt());
    let shock = hm * um / (hm - hr);
    let xi = (x - x0) / t;
    if xi <= -cl {
        hl
    } else if xi <= um - (G * hm).sqrt() {
        (2.0 * cl - xi).powi(2) / (9.0 * G)
    } else if xi <= shock {
        hm
    } else {
        hr
    }
}

/// Σ|h − exact| Δx / Σ exact Δx.
fn l1(x: &[f64], h: &[f64], exact: impl Fn(f64) -> f64) -> f64 {
    let err: f64 = x.iter().zip(h).map(|(&x, &h)| (h - exact(x)).abs()).sum();
    let norm: f64 = x.iter().map(|&x| exact(x)).sum();
    err / norm
}

#[test]
fn ritter_dam_break_front_profile_and_observed_order() {
    let (h0, end) = (0.1, 0.5);
    let c0 = (G * h0).sqrt();
    let mut errors = Vec::new();
    let mut lags = Vec::new();
    for dx in [0.02, 0.01, 0.005] {
        let (sink, x, h, t) = run(&dam_break(h0, 0.0, dx, end));
        let e = l1(&x, &h, |x| ritter(x, t, h0, 1.0));
        // The wet front (h ≥ h_dry = 1e-9 m) against 2√(g h0) t.
        let front = *sink.series("front_position").unwrap().last().unwrap();
        let exact = 1.0 + 2.0 * c0 * t;
        let lag = (exact - front) / (exact - 1.0);
        println!(
            "Ritter dx = {dx}: L1 {e:.4}, front {front:.4} m vs 2√(gh0)t: {exact:.4} m (lag {:.1} % of the run-out)",
            100.0 * lag
        );
        errors.push(e);
        lags.push(lag);
    }
    // Measured: −5.0 %, +3.1 %, +7.2 % (the wet front's tip, where h → 0,
    // is where a first-order scheme is least accurate; the depth converges).
    assert!(lags.iter().all(|l| l.abs() < 0.08), "front off 2√(g h0) t by {lags:?} of the run-out");
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("Ritter L1 errors {errors:?}, observed orders {orders:?}");
    assert!(errors[2] < 0.01, "L1 error at dx = 5 mm: {}", errors[2]);
    assert!(orders.iter().all(|&p| p > 0.6), "observed order {orders:?}");
}

#[test]
fn stoker_dam_break_on_a_wet_bed() {
    let (hl, hr, end) = (0.1, 0.01, 0.5);
    let (_, x, h, t) = run(&dam_break(hl, hr, 0.005, end));
    let e = l1(&x, &h, |x| stoker(x, t, hl, hr, 1.0));
    // The middle state: the plateau between the rarefaction and the shock.
    let hm = stoker(1.0 + 0.55 * t, t, hl, hr, 1.0);
    let k = x.iter().position(|&x| x >= 1.0 + 0.55 * t).unwrap();
    println!("Stoker: L1 {e:.4}, plateau {:.5} m vs {hm:.5} m", h[k]);
    assert!(e < 0.02, "L1 error {e}");
    assert!((h[k] - hm).abs() < 0.02 * hm, "plateau {} vs {hm}", h[k]);
}

/// An 18° rigid flume fed with q and c_in, free outflow: the steady depth
/// against the root of g h sin θ ρ_m = τ_y + ρ f_b U², U = q/h (§9.2).
#[test]
fn steady_uniform_flow_reaches_the_normal_depth_of_the_friction_law() {
    let text = r#"
[scene]
name = "normal-depth-1d"
spacing = 0.0025
slope_deg = 18.0
domain = { min = [-0.05, -0.05], max = [3.05, 0.3] }
model = "1d"
one_d = { dx = 0.01 }
[scene.physics]
rheology = true
[scene.material]
sediment_density = 2650.0
grain_diameter = 0.00342
[[scene.walls]]
points = [[0.0, 0.2], [0.0, 0.0], [3.0, 0.0]]
[scene.inflow]
start = [0.0, 0.0]
discharge = 0.01273
concentration = 0.349
columns = 8
[scene.outflow]
x_end = 3.0
bed_y = 0.0
[solver]
courant = 0.05
end_time = 12.0
output_interval = 1.0
"#;
    let case = Case::from_text(text, "normal-depth.toml", &[]).unwrap();
    let (_, x, h, _) = run(&case);
    let (q, c, theta) = (0.01273, 0.349, 18f64.to_radians());
    let m = Mixture::seed_defaults(2650.0, 0.00342);
    let rho_m = m.rho + (m.sigma - m.rho) * c;
    let residual = |h: f64| {
        let u = q / h;
        let fb = (6.25 * m.f(c) * (m.d / h).powi(2)).max((6.0 + 2.5 * (h / m.d).ln()).powi(-2));
        let tau_y = (c / m.c_star).powf(0.2) * (m.sigma - m.rho) * c * G * h * theta.cos() * m.tan_phi;
        rho_m * G * h * theta.sin() - tau_y - m.rho * fb * u * u
    };
    let (mut a, mut b) = (1e-4, 0.2);
    for _ in 0..200 {
        let mid = 0.5 * (a + b);
        if residual(mid) < 0.0 {
            a = mid
        } else {
            b = mid
        }
    }
    let normal = 0.5 * (a + b);
    let mid: Vec<f64> = x.iter().zip(&h).filter(|(&x, _)| (1.0..2.0).contains(&x)).map(|(_, &h)| h).collect();
    let mean = mid.iter().sum::<f64>() / mid.len() as f64;
    println!("normal depth {normal:.5} m (MODEL.md §5.5: 0.01939 m), 1D steady depth {mean:.5} m");
    assert!((normal - 0.01939).abs() < 0.0001, "the friction law's root {normal}");
    assert!(((mean - normal) / normal).abs() < 0.01, "steady depth {mean} vs normal depth {normal}");
}

fn iwata(sets: &[(&str, &str)]) -> Case {
    let mut all: Vec<(String, String)> = vec![
        ("scene.model".into(), "1d".into()),
        ("scene.one_d.dx".into(), "0.02".into()),
        ("solver.end_time".into(), "4.0".into()),
    ];
    all.extend(sets.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    Case::from_text(include_str!("../../campaigns/iwata-2013-entrainment.toml"), "iwata-2013-entrainment.toml", &all)
        .unwrap()
}

fn bits(rows: &[Vec<f64>]) -> Vec<u64> {
    rows.iter().flatten().map(|v| v.to_bits()).collect()
}

#[test]
fn the_entrainment_scene_maps_and_resumes_bit_for_bit_through_the_engine() {
    let case = iwata(&[]);
    let mut straight = MemorySink::default();
    let s = engine::run(&case, Start::Fresh, &RunOptions::default(), &mut straight, &mut |_| {}).unwrap();
    assert_eq!(s.outcome, Outcome::Completed);
    // The same gauges as the particle model, and a closed budget.
    for name in [
        "downstream/q",
        "downstream/q_s",
        "downstream/c_t",
        "downstream/c_v",
        "x2m/q",
        "budget/closure",
        "front_position",
        "eroded_volume",
    ] {
        assert!(straight.series(name).is_some(), "series {name}");
    }
    let closure = straight.series("budget/closure").unwrap();
    assert!(
        closure.iter().all(|c| c.abs() < 1e-12),
        "budget closure {:?}",
        closure.iter().fold(0.0f64, |m, c| m.max(c.abs()))
    );
    assert!(straight.series("eroded_volume").unwrap().last().unwrap() > &0.0, "the bed erodes");
    let arrival = |sink: &MemorySink, k: &str| sink.run.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
    assert!(matches!(arrival(&straight, "arrival.x2m"), Some(AttrValue::Real(t)) if t > 0.0 && t < 4.0));

    // Stopped at its 20th sample by an interrupt, then resumed from the checkpoint.
    let dir = tempfile::tempdir().unwrap();
    let ck = Checkpointing {
        store: Store::open(dir.path()).unwrap(),
        policy: CheckpointPolicy { every_steps: 700, every_secs: 0.0, ..Default::default() },
        case_id: mpsdf::campaign::case_id(&case.file),
        params: mpsdf::campaign::canonical_params(&case.file).to_string(),
    };
    let control = Control::default();
    let mut first = MemorySink::default();
    let mut samples = 0;
    let options = RunOptions { checkpoints: Some(ck.clone()), control: control.clone(), ..Default::default() };
    let s = engine::run(&case, Start::Fresh, &options, &mut first, &mut |_| {
        samples += 1;
        if samples == 20 {
            control.request(StopReason::Interrupt);
        }
    })
    .unwrap();
    assert_eq!(s.outcome, Outcome::Stopped(StopReason::Interrupt));
    let start = engine::start_point(&ck, false).unwrap();
    assert!(matches!(start, Start::Resume { .. }));
    let mut resumed = MemorySink::default();
    let s = engine::run(
        &case,
        start,
        &RunOptions { checkpoints: Some(ck.clone()), ..Default::default() },
        &mut resumed,
        &mut |_| {},
    )
    .unwrap();
    assert!(s.resumed_from.is_some());
    assert_eq!(bits(&resumed.rows), bits(&straight.rows), "every series value, bit for bit");
    assert_eq!(resumed.profiles, straight.profiles, "the final profiles");
    assert!(matches!(engine::start_point(&ck, false).unwrap(), Start::Finished { .. }));

    // A particle case does not resume from a 1D checkpoint (even with --force).
    let mps = Case::from_text(include_str!("../../campaigns/iwata-2013-entrainment.toml"), "iwata.toml", &[]).unwrap();
    let err = engine::start_point(&Checkpointing { case_id: mpsdf::campaign::case_id(&mps.file), ..ck.clone() }, true)
        .and_then(|start| engine::run(&mps, start, &RunOptions::default(), &mut MemorySink::default(), &mut |_| {}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("1D model state"), "{err}");
}

#[test]
fn model_is_absent_from_case_ids_by_default_and_changes_them_when_1d() {
    let text = include_str!("../../campaigns/iwata-2013-entrainment.toml");
    let id = |sets: &[(&str, &str)]| {
        let o: Vec<(String, String)> = sets.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        mpsdf::campaign::case_id(&Case::from_text(text, "iwata.toml", &o).unwrap().file)
    };
    assert_eq!(id(&[]), id(&[("scene.model", "mps")]));
    assert_ne!(id(&[]), id(&[("scene.model", "1d")]));
    assert_ne!(id(&[("scene.model", "1d")]), id(&[("scene.model", "1d"), ("scene.one_d.dx", "0.005")]));
}

#[test]
fn unmappable_scenes_are_refused_naming_the_field() {
    let err = |text: &str, sets: &[(&str, &str)]| {
        let mut o: Vec<(String, String)> = vec![("scene.model".into(), "1d".into())];
        o.extend(sets.iter().map(|(k, v)| (k.to_string(), v.to_string())));
        Case::from_text(text, "s.toml", &o).unwrap_err().to_string()
    };
    let e = err(include_str!("../../campaigns/uniform-flow-rigid-18.toml"), &[]);
    assert!(e.contains("scene.periodic"), "{e}");
    // A bed that folds back: an S-shaped wall with two bed surfaces over x = 0.3–0.5 m.
    let e = err(
        include_str!("../../campaigns/dam-break.toml"),
        &[(
            "scene.walls.0.points",
            "[[0.0, 0.6], [0.0, 0.0], [0.5, 0.0], [0.5, 0.1], [0.3, 0.1], [0.3, 0.2], [0.584, 0.2]]",
        )],
    );
    assert!(e.contains("scene.walls.0.points") && e.contains("folds back"), "{e}");
    let e = err(include_str!("../../campaigns/dam-break.toml"), &[("scene.one_d.dx", "-1")]);
    assert!(e.contains("scene.one_d.dx"), "{e}");
    let e = err(include_str!("../../campaigns/dam-break.toml"), &[("solver.snapshot_interval", "0.1")]);
    assert!(e.contains("solver.snapshot_interval"), "{e}");
}

#[test]
fn a_diverging_1d_run_names_the_cell() {
    let case = Case::from_text(
        include_str!("../../campaigns/dam-break.toml"),
        "dam-break.toml",
        &[("scene.model".into(), "1d".into()), ("solver.max_speed".into(), "0.5".into())],
    )
    .unwrap();
    let mut sink = MemorySink::default();
    let s = engine::run(&case, Start::Fresh, &RunOptions::default(), &mut sink, &mut |_| {}).unwrap();
    let Outcome::DivergedCell(d) = s.outcome else { panic!("diverged: {:?}", s.outcome) };
    assert_eq!(d.check.code(), "speed_limit");
    assert!(d.to_string().contains(&format!("cell {}", d.cell)), "{d}");
    assert!(sink.run.iter().any(|(k, v)| k == "diverged_cell" && *v == AttrValue::Int(d.cell as i64)));
}

#[test]
fn mpsdf_run_writes_a_1d_case_with_the_same_layout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("iw");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/iwata-2013-entrainment.toml");
    let results = run_with(&scene, &out, &["scene.model=1d", "scene.one_d.dx=0.05", "solver.end_time=3"]);
    let q = read_series(&results, "x2m/q").unwrap();
    assert!(q.iter().any(|&q| q > 0.0), "the flow reaches x = 2 m");
    let f = hdf5::File::open(&results).unwrap();
    for name in ["x", "h", "U", "c_bar", "eta", "b"] {
        assert!(f.dataset(&format!("profiles/one_d/{name}")).is_ok(), "/profiles/one_d/{name}");
    }
    let units: hdf5::types::VarLenUnicode =
        f.dataset("series/x2m/q").unwrap().attr("units").unwrap().read_scalar().unwrap();
    assert_eq!(units.as_str(), "m^2/s");
}

/// Issue 14 item 4 from the command line: the deposition scene's deposit
/// gauge in two 1D runs (Δx = 2 cm and 1 cm, to 4 s), compared by
/// `mpsdf deposits` and drawn together by `mpsdf plot --profiles --vs`.
#[test]
fn deposits_of_two_runs_are_located_compared_and_drawn_together() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/takahama-2002-deposition.toml");
    let files: Vec<_> = ["0.02", "0.01"]
        .iter()
        .map(|dx| {
            let (model, grid) = ("scene.model=1d", format!("scene.one_d.dx={dx}"));
            let sets = [model, &grid, "scene.spacing=0.01", "scene.inflow.columns=2", "solver.end_time=4"];
            run_with(&scene, &dir.path().join(format!("dx{dx}")), &sets)
        })
        .collect();
    let json = mpsdf().arg("deposits").arg(&files[0]).arg("--vs").arg(&files[1]).arg("--json").output().unwrap();
    assert!(json.status.success(), "{}", String::from_utf8_lossy(&json.stderr));
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    // The gauge's times 0.5, 1 and 2.18 s after arrival fall before 4 s (arrival ≈ 1.5 s).
    for run in runs {
        let e = run["extents"].as_array().unwrap();
        assert_eq!(e.iter().map(|e| e["after_arrival"].as_f64().unwrap()).collect::<Vec<_>>(), [0.5, 1.0, 2.18]);
        for e in e {
            let (a, b) = (e["x_start"].as_f64().unwrap(), e["x_end"].as_f64().unwrap());
            assert!(a < 0.0 && 0.0 < b, "the deposit forms about the break (X = 0): {a} … {b} m");
            assert!(e["length"].as_f64().unwrap() > 0.1, "{e}");
        }
        let lengths: Vec<f64> = e.iter().map(|e| e["length"].as_f64().unwrap()).collect();
        assert!(lengths.windows(2).all(|w| w[1] > w[0]), "the deposit grows: {lengths:?}");
    }
    let d = v["differences"][0].as_array().unwrap();
    assert_eq!(d.len(), 3);
    for d in d {
        let r = d["length_ratio"].as_f64().unwrap();
        assert!((0.8..1.25).contains(&r), "halving Δx changes the deposit length by less than 25 %: {r}");
    }
    let png = dir.path().join("deposits.png");
    mpsdf()
        .arg("plot")
        .arg(&files[0])
        .args(["--profiles", "deposit", "--vs"])
        .arg(&files[1])
        .arg("--out")
        .arg(&png)
        .assert()
        .success();
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    // A file without the gauge: a one-line input error naming it.
    let bad = mpsdf().arg("deposits").arg(&files[0]).args(["--gauge", "nope"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/profiles/nope"));
}

/// Issue 12 item 5's measure from the command line: two 1D runs of the
/// entrainment scene (Δx = 5 cm and 10 cm, to 3 s) compared at the x = 2 m
/// window by `mpsdf compare`: the arrival difference and the errors of q,
/// q_s, c_t, c_v over the second after the first run's arrival.
#[test]
fn two_runs_are_compared_at_a_gauge_after_arrival() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/iwata-2013-entrainment.toml");
    let files: Vec<_> = ["0.05", "0.1"]
        .iter()
        .map(|dx| {
            let grid = format!("scene.one_d.dx={dx}");
            run_with(&scene, &dir.path().join(format!("dx{dx}")), &["scene.model=1d", &grid, "solver.end_time=3"])
        })
        .collect();
    let compare = |vs: &Path, gauge: &str| {
        mpsdf()
            .arg("compare")
            .arg(&files[0])
            .arg("--vs")
            .arg(vs)
            .args(["--gauge", gauge, "--span", "1", "--json"])
            .output()
            .unwrap()
    };
    let out = compare(&files[1], "x2m");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let base_arrival = v["base_arrival"].as_f64().unwrap();
    assert!((1.0..2.5).contains(&base_arrival), "the front reaches x = 2 m at {base_arrival} s");
    let run = &v["runs"][0];
    let lag = run["arrival_difference"].as_f64().unwrap();
    assert!(lag.abs() < 0.3, "halving Δx moves the arrival by {lag} s");
    let window = run["window"].as_array().unwrap();
    assert_eq!(window[0].as_f64().unwrap(), base_arrival);
    assert!((window[1].as_f64().unwrap() - (base_arrival + 1.0)).abs() < 1e-9);
    let names: Vec<&str> = run["quantities"].as_array().unwrap().iter().map(|q| q["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["q", "q_s", "c_t", "c_v"]);
    for q in run["quantities"].as_array().unwrap() {
        for key in ["same_time", "after_arrival"] {
            let l2 = q[key]["l2"].as_f64().unwrap_or_else(|| panic!("{q}"));
            assert!(l2.is_finite() && l2 > 0.0 && l2 < 1.0, "{}: {key} L2 {l2}", q["name"]);
        }
    }
    // A run against itself: no lag, no error.
    let same: serde_json::Value = serde_json::from_slice(&compare(&files[0], "x2m").stdout).unwrap();
    assert_eq!(same["runs"][0]["arrival_difference"].as_f64(), Some(0.0));
    assert!(same["runs"][0]["quantities"]
        .as_array()
        .unwrap()
        .iter()
        .all(|q| q["same_time"]["l2"].as_f64() == Some(0.0)));
    // The table says the same; a missing gauge is an input error that names it.
    let table =
        mpsdf().arg("compare").arg(&files[0]).arg("--vs").arg(&files[1]).args(["--gauge", "x2m"]).output().unwrap();
    assert!(String::from_utf8_lossy(&table.stdout).contains("L2 after arrival"));
    let bad = compare(&files[1], "nope");
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/series/nope/"), "{}", String::from_utf8_lossy(&bad.stderr));
}
