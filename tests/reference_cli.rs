//! `mpsdf reference uniform-flow` through the real binary: JSON output
//! against MODEL.md §5.5, and one-line input errors with exit code 2.

use assert_cmd::Command;
use predicates::prelude::*;
use serde_json::Value;

fn mpsdf() -> Command {
    let mut c = Command::cargo_bin("mpsdf").expect("the mpsdf binary is built");
    c.env_remove("MPSDF_LOG").env("NO_COLOR", "1");
    c
}

/// Runs `mpsdf reference uniform-flow ARGS --json` and parses stdout.
fn json(args: &[&str]) -> Value {
    let out = mpsdf()
        .args(["reference", "uniform-flow"])
        .args(args)
        .arg("--json")
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    serde_json::from_slice(&out).expect("stdout is one JSON object")
}

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("`{key}` is a number in {v}"))
}

fn array(v: &Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("`{key}` is an array"))
        .iter()
        .map(|x| x.as_f64().expect("numbers"))
        .collect()
}

/// MODEL.md §5.5, 18°, σ/ρ = 2.65: c̄ = 0.4185, c_t = 0.3785.
#[test]
fn erodible_bed_json_at_18_degrees() {
    let v = json(&["--slope", "18"]);
    assert!((num(&v, "c_mean") - 0.4185).abs() <= 5e-5, "c_mean {}", v["c_mean"]);
    assert!((num(&v, "c_t") - 0.3785).abs() <= 5e-5, "c_t {}", v["c_t"]);
    assert_eq!(v["rigid"], Value::Bool(false));
    assert_eq!(num(&v, "slope_deg"), 18.0);
    assert_eq!(num(&v, "sigma"), 2650.0);
    let (z, c, u) = (array(&v, "zeta"), array(&v, "c"), array(&v, "u_star"));
    assert_eq!(z.len(), 21);
    assert_eq!(c.len(), z.len());
    assert_eq!(u.len(), z.len());
    assert_eq!((z[0], z[20]), (0.0, 1.0));
    assert!((z[10] - 0.5).abs() < 1e-15);
    // Table of §5.5 at ζ = 0.5: c = 0.4149, u* = 0.2143.
    assert!((c[10] - 0.4149).abs() <= 2e-4 && (u[10] - 0.2143).abs() <= 2e-4, "c {} u* {}", c[10], u[10]);
    assert!(v.get("u").is_none(), "no dimensional output without --depth/--diameter");
}

/// MODEL.md §5.5 rigid bed, c = 0.349, 18°: u*(1) = (2/3)√(K'/f) = (2/3) 0.66334.
#[test]
fn rigid_bed_json_surface_velocity() {
    let v = json(&["--rigid", "--c", "0.349", "--slope", "18"]);
    let u = array(&v, "u_star");
    let want = 2.0 / 3.0 * 0.66334;
    assert!((u[u.len() - 1] - want).abs() <= 1e-4, "u*(1) = {}", u[u.len() - 1]);
    assert_eq!(u[0], 0.0);
    assert_eq!(v["rigid"], Value::Bool(true));
    assert_eq!((num(&v, "c_mean"), num(&v, "c_t")), (0.349, 0.349));
    assert!((num(&v, "k_prime") - 0.096073).abs() <= 1e-6);
    assert!(array(&v, "c").iter().all(|c| *c == 0.349));
}

/// --depth/--diameter add u (m/s) and q (m²/s): 18°, h = 2 cm, d = 0.342 cm → q ≈ 106 cm²/s (§5.5).
#[test]
fn dimensional_output() {
    let v = json(&["--slope", "18", "--depth", "0.02", "--diameter", "0.00342", "--points", "11"]);
    let u = array(&v, "u");
    assert_eq!(u.len(), 11);
    assert!((u[10] - 0.98).abs() < 0.005, "u_surf {}", u[10]);
    assert!((num(&v, "q") * 1e4 - 106.0).abs() < 0.5, "q {}", v["q"]);
}

#[test]
fn text_output_has_header_and_table() {
    mpsdf().args(["reference", "uniform-flow", "--slope", "15", "--sigma", "2640"]).assert().success().stdout(
        predicate::str::contains("c_mean 0.3097")
            .and(predicate::str::contains("c_t 0.2452"))
            .and(predicate::str::contains("1.0000  0.0000")),
    );
}

/// Bad input: one line on stderr naming the option, exit code 2.
#[test]
fn bad_input_exits_2_with_one_line() {
    for (args, needle) in [
        (&["--slope", "45"][..], "--slope"),
        (&["--slope", "0"][..], "--slope"),
        (&["--slope", "-5"][..], "--slope"),
        (&["--slope", "25"][..], "--slope"),
        (&["--slope", "18", "--rigid"][..], "--c"),
        (&["--slope", "18", "--rigid", "--c", "0.7"][..], "--c"),
        (&["--slope", "10", "--rigid", "--c", "0.6"][..], "K'"),
        (&["--slope", "18", "--depth", "0.02"][..], "--diameter"),
    ] {
        let out = mpsdf().args(["reference", "uniform-flow"]).args(args).assert().code(2).get_output().clone();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?} printed to stdout");
    }
}
