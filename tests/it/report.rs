//! `mpsdf report` on a tiny campaign through the real binary: metrics are
//! recorded when cases end, the report ranks them, compares them with the
//! finest case, classifies a diverged one and writes its CSV and charts.

use std::path::Path;

use assert_cmd::cargo::CommandCargoExt;
use tempfile::TempDir;

fn mpsdf(args: &[&str]) -> std::process::Output {
    let mut c = std::process::Command::cargo_bin("mpsdf").expect("binary");
    c.env_remove("MPSDF_LOG").env_remove("MPSDF_DB").env("NO_COLOR", "1").args(args);
    let o = c.output().expect("mpsdf runs");
    assert!(o.status.success(), "{:?}: {}", args, String::from_utf8_lossy(&o.stderr));
    o
}

#[test]
fn report_of_a_tiny_dam_break_campaign() {
    let dir = TempDir::new().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns").join("dam-break.toml");
    let manifest = dir.path().join("tiny.toml");
    std::fs::write(
        &manifest,
        format!(
            r#"[campaign]
name = "tiny"
scene = "{}"

[base]
solver.end_time = 0.12

[[sweep]]
scene.spacing = [0.0146, 0.0073]
solver.courant = [0.05, 0.1]

[[case]]
label = "speed-capped"
scene.spacing = 0.0146
solver.max_speed = 0.5            # m/s: the surge passes it, so the speed check fires
"#,
            scene.display()
        ),
    )
    .unwrap();
    let db = dir.path().join("mpsdf.db");
    let db_s = db.to_str().unwrap();
    mpsdf(&["submit", manifest.to_str().unwrap()]);
    let work = std::process::Command::cargo_bin("mpsdf")
        .unwrap()
        .args(["work", "--db", db_s, "--workers", "1", "--threads-per-worker", "2"])
        .output()
        .unwrap();
    // One case diverges on purpose: `work` reports it by its exit code.
    assert!(work.status.code().is_some(), "{}", String::from_utf8_lossy(&work.stderr));

    // The worker measured each case as it ended (before any report): `show` lists the figures.
    let status: serde_json::Value = serde_json::from_slice(&mpsdf(&["status", "--db", db_s, "--json"]).stdout).unwrap();
    for c in status.as_array().unwrap() {
        let shown: serde_json::Value =
            serde_json::from_slice(&mpsdf(&["show", c["case_id"].as_str().unwrap(), "--db", db_s, "--json"]).stdout)
                .unwrap();
        let metrics = shown["metrics"].as_array().unwrap();
        let verdict =
            metrics.iter().find(|m| m["name"] == "verdict").unwrap_or_else(|| panic!("no verdict recorded: {shown}"));
        let expected = if c["label"] == "speed-capped" { "diverged" } else { "done" };
        assert_eq!(verdict["text"], expected, "{}", c["label"]);
        assert!(metrics.iter().any(|m| m["name"] == "particle_steps" && m["value"].as_f64().unwrap() > 0.0));
    }
    let out = dir.path().join("report");
    let o = mpsdf(&["report", manifest.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 5);
    assert_eq!(r["error_kind"], "reference");
    assert!(r["error_name"].as_str().unwrap().starts_with("front_x relative L2 error vs Martin & Moyce"));
    let by_label = |l: &str| cases.iter().find(|c| c["label"] == l).unwrap_or_else(|| panic!("{l}"));
    let capped = by_label("speed-capped");
    assert_eq!(capped["verdict"], "diverged");
    assert_eq!(capped["check"], "speed_limit");
    for c in cases.iter().filter(|c| c["label"] != "speed-capped") {
        assert_eq!(c["verdict"], "done", "{c}");
        let m = &c["metrics"];
        for key in [
            "wall_seconds",
            "steps",
            "particle_steps",
            "mean_dt",
            "steps_bound.advective",
            "error.front_x.l2",
            "error.front_x.max",
        ] {
            assert!(m[key].as_f64().is_some_and(f64::is_finite), "{key}: {m}");
        }
        // Every step is bound by exactly one limit.
        let bound: f64 = ["advective", "acoustic", "viscous", "body_force", "ceiling"]
            .iter()
            .map(|l| m[format!("steps_bound.{l}")].as_f64().unwrap())
            .sum();
        assert_eq!(bound, m["steps"].as_f64().unwrap());
        let e = m["error.front_x.l2"].as_f64().unwrap();
        assert!(e > 0.0 && e < 0.5, "front error {e}");
    }
    // The finest finished case (l0 = L/20, C_u = 0.05) is the reference: no
    // error against itself, and every other finished case has one.
    let finest = by_label("spacing=0.0073,courant=0.05");
    assert!(finest["vs_case"].is_null());
    for l in ["spacing=0.0146,courant=0.05", "spacing=0.0146,courant=0.1", "spacing=0.0073,courant=0.1"] {
        let v = &by_label(l)["vs_case"];
        assert_eq!(v[0], "front_x", "{l}: {v}");
        assert!(v[1].as_f64().unwrap() > 0.0);
    }
    // Orders of convergence are fitted for both C_u groups (two spacings each).
    assert_eq!(r["order_in_spacing"].as_array().unwrap().len(), 2);
    let pick = r["budget_pick"].as_u64();
    let pareto = r["pareto"].as_array().unwrap();
    assert!(!pareto.is_empty());
    if let Some(k) = pick {
        assert!(r["error"][k as usize].as_f64().unwrap() <= 0.05);
    }
    // The CSV has one row per case, and the charts exist as PNG files.
    let csv = std::fs::read_to_string(out.join("report.csv")).unwrap();
    assert_eq!(csv.lines().count(), 6);
    assert!(csv.lines().next().unwrap().starts_with("case_id,label,state,verdict"));
    for stem in ["error_vs_wall", "error_vs_spacing", "error_vs_courant", "wall_vs_particles"] {
        let png = std::fs::read(out.join(format!("{stem}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG"), "{stem}.png is not a PNG");
    }
    // The results files carry the same figures under /metrics.
    let row = mpsdf(&["show", cases[0]["case_id"].as_str().unwrap(), "--db", db_s, "--json"]);
    let shown: serde_json::Value = serde_json::from_slice(&row.stdout).unwrap();
    let h5 = Path::new(shown["out_dir"].as_str().unwrap()).join("results.h5");
    let attrs = mpsdf::output::results::read_metrics(&h5).unwrap();
    assert!(attrs.iter().any(|(k, _)| k == "error.front_x.l2"));
    assert!(attrs.iter().any(|(k, _)| k == "vs_case.front_x.l2"));
}
