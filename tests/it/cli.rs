//! The command line as a user meets it: `run`, `bench`, `plot`, `--help`,
//! exit codes, error messages and the layout of `results.h5`.
//!
//! Every run here is tiny (dam break at l0 = L/10, 0.01 s simulated) so the
//! whole module takes a few seconds in release.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use hdf5::types::VarLenUnicode;
use mpsdf::output::hdf5::read_series;
use predicates::prelude::*;
use tempfile::TempDir;

/// Coarse dam break: L / 10.
const COARSE: &str = "scene.spacing=0.0146";
const SHORT: &str = "solver.end_time=0.01";

fn mpsdf() -> Command {
    let mut c = Command::cargo_bin("mpsdf").expect("the mpsdf binary is built");
    // Plain, predictable stderr: no colours, no progress bar noise from logs.
    c.env_remove("MPSDF_LOG").env("NO_COLOR", "1");
    c
}

fn campaign(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns").join(name)
}

fn dam_break_text() -> String {
    std::fs::read_to_string(campaign("dam-break.toml")).expect("campaigns/dam-break.toml is readable")
}

/// Runs the short coarse dam break (plus `extra` overrides) into `out`; returns the process output.
fn run_dam_break(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut c = mpsdf();
    c.arg("run").arg(campaign("dam-break.toml")).arg("--out").arg(out).args(["--threads", "2"]);
    for s in [SHORT, COARSE].iter().chain(extra) {
        c.args(["--set", s]);
    }
    c.output().expect("mpsdf runs")
}

fn text(o: &[u8]) -> String {
    String::from_utf8_lossy(o).into_owned()
}

fn attr_f64(loc: &hdf5::Location, name: &str) -> f64 {
    loc.attr(name)
        .unwrap_or_else(|e| panic!("attribute {name}: {e}"))
        .read_scalar::<f64>()
        .unwrap_or_else(|e| panic!("attribute {name} as f64: {e}"))
}

fn attr_i64(loc: &hdf5::Location, name: &str) -> i64 {
    loc.attr(name)
        .unwrap_or_else(|e| panic!("attribute {name}: {e}"))
        .read_scalar::<i64>()
        .unwrap_or_else(|e| panic!("attribute {name} as i64: {e}"))
}

fn attr_text(loc: &hdf5::Location, name: &str) -> String {
    loc.attr(name)
        .unwrap_or_else(|e| panic!("attribute {name}: {e}"))
        .read_scalar::<VarLenUnicode>()
        .unwrap_or_else(|e| panic!("attribute {name} as text: {e}"))
        .as_str()
        .to_string()
}

// ---------------------------------------------------------------- run

#[test]
fn run_writes_results_with_series_case_and_run_metadata() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let o = run_dam_break(&out, &[]);
    assert_eq!(o.status.code(), Some(0), "stdout: {}\nstderr: {}", text(&o.stdout), text(&o.stderr));
    let path = out.join("results.h5");
    assert!(path.is_file(), "{} was not written", path.display());

    let f = hdf5::File::open(&path).expect("results.h5 opens");
    let series = f.group("series").expect("/series exists");
    let expected_units = [
        ("t", "s"),
        ("dt", "s"),
        ("u_max", "m/s"),
        ("n_particles", "1"),
        ("total_fluid_volume", "m^2"),
        ("front_x", "m"),
    ];
    let n = read_series(&path, "t").expect("/series/t reads").len();
    assert!(n >= 2, "expected the t = 0 sample and at least one more, got {n}");
    for (name, units) in expected_units {
        let ds = series.dataset(name).unwrap_or_else(|e| panic!("/series/{name}: {e}"));
        assert_eq!(attr_text(&ds, "units"), units, "units of /series/{name}");
        let v = read_series(&path, name).unwrap_or_else(|e| panic!("read /series/{name}: {e}"));
        assert_eq!(v.len(), n, "/series/{name} has as many samples as /series/t");
    }
    let t = read_series(&path, "t").unwrap();
    assert_eq!(t[0], 0.0, "first sample at t = 0");
    assert!(t.windows(2).all(|w| w[1] > w[0]), "t increases: {t:?}");
    assert!(*t.last().unwrap() >= 0.01 - 1e-9, "the run reaches end_time 0.01 s: {t:?}");
    let np = read_series(&path, "n_particles").unwrap();
    assert!(np[0] > 0.0 && np.iter().all(|&x| x == np[0]), "fluid particle count is positive and constant: {np:?}");

    let case = f.group("case").expect("/case exists");
    let names = case.attr_names().unwrap();
    for a in ["scene.spacing", "solver.courant", "scene_toml", "git_commit", "program_version"] {
        assert!(names.iter().any(|n| n == a), "/case lacks attribute {a}; has {names:?}");
    }
    assert_eq!(attr_f64(&case, "scene.spacing"), 0.0146);
    assert_eq!(attr_f64(&case, "solver.courant"), 0.05, "shipped Courant number");
    assert_eq!(attr_f64(&case, "solver.end_time"), 0.01);
    assert_eq!(attr_text(&case, "scene_toml"), dam_break_text(), "the scene file text is stored verbatim");
    assert_eq!(attr_text(&case, "program_version"), env!("CARGO_PKG_VERSION"));
    assert!(!attr_text(&case, "git_commit").is_empty());

    let run = f.group("run").expect("/run exists");
    assert_eq!(attr_text(&run, "status"), "completed");
    let steps = attr_i64(&run, "steps");
    assert!(steps > 0);
    let step = read_series(&path, "step").unwrap();
    assert_eq!(*step.last().unwrap() as i64, steps, "last /series/step equals /run steps");
    f.group("particles/final").expect("/particles/final exists");
}

#[test]
fn run_json_prints_status_and_results_path() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let mut c = mpsdf();
    c.args(["run", "dam-break", "--json", "--threads", "2", "--set", SHORT, "--set", COARSE]).arg("--out").arg(&out);
    let o = c.output().unwrap();
    assert_eq!(o.status.code(), Some(0), "stderr: {}", text(&o.stderr));
    let stdout = text(&o.stdout);
    let v: serde_json::Value =
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("stdout is not one JSON value ({e}): {stdout}"));
    assert!(v.is_object(), "{v}");
    assert_eq!(v["status"], "completed", "{v}");
    let results = v["results"].as_str().unwrap_or_else(|| panic!("no `results` string in {v}"));
    assert_eq!(Path::new(results), out.join("results.h5"));
    assert!(Path::new(results).is_file(), "{results} does not exist");
    assert!(v["steps"].as_u64().is_some_and(|s| s > 0), "{v}");
}

#[test]
fn set_overrides_are_recorded_and_change_the_run() {
    let dir = TempDir::new().unwrap();
    let base = dir.path().join("base");
    let fine = dir.path().join("courant");
    let o = run_dam_break(&base, &[]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", text(&o.stderr));
    let o = run_dam_break(&fine, &["solver.courant=0.02", "scene.spacing=0.0125"]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", text(&o.stderr));

    let steps = |dir: &Path| {
        let f = hdf5::File::open(dir.join("results.h5")).unwrap();
        let case = f.group("case").unwrap();
        let run = f.group("run").unwrap();
        (
            attr_f64(&case, "solver.courant"),
            attr_f64(&case, "scene.spacing"),
            attr_text(&case, "overrides"),
            attr_i64(&run, "steps"),
        )
    };
    let (c0, l0, _, n0) = steps(&base);
    let (c1, l1, ov1, n1) = steps(&fine);
    assert_eq!((c0, l0), (0.05, 0.0146));
    assert_eq!(c1, 0.02, "--set solver.courant reaches /case");
    assert_eq!(l1, 0.0125, "--set scene.spacing reaches /case (the later --set wins)");
    assert!(ov1.contains("solver.courant=0.02"), "/case overrides: {ov1}");
    assert!(n1 > n0, "a smaller Courant number takes more steps: {n1} (C = 0.02) vs {n0} (C = 0.05)");

    // The spacing override changes the particle count.
    let p0 = read_series(&base.join("results.h5"), "n_particles").unwrap()[0];
    let p1 = read_series(&fine.join("results.h5"), "n_particles").unwrap()[0];
    assert!(p1 > p0, "finer spacing has more fluid particles: {p1} vs {p0}");
}

// ---------------------------------------------------------------- invalid input

/// Runs `scene` (a path or name) with `sets`, expects exit 2, a one-line
/// stderr containing every `needles`, and no output directory.
fn assert_invalid(scene: &str, sets: &[&str], needles: &[&str]) {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let mut c = mpsdf();
    c.current_dir(dir.path()).args(["run", scene]).arg("--out").arg(&out);
    for s in sets {
        c.args(["--set", s]);
    }
    let o = c.output().unwrap();
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{scene} {sets:?}: expected exit 2; stderr: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{scene} {sets:?}: stderr must be one line, got {lines:#?}");
    for n in needles {
        assert!(lines[0].contains(n), "{scene} {sets:?}: stderr `{}` does not mention `{n}`", lines[0]);
    }
    assert!(!out.exists(), "{scene} {sets:?}: invalid input created {}", out.display());
}

/// Writes `text` as `name` into a fresh tempdir (kept alive by the return value).
fn scene_file(name: &str, text: &str) -> (TempDir, String) {
    let d = TempDir::new().unwrap();
    let p = d.path().join(name);
    std::fs::write(&p, text).unwrap();
    (d, p.display().to_string())
}

#[test]
fn invalid_missing_field() {
    let t = dam_break_text();
    assert!(t.lines().any(|l| l.starts_with("spacing")));
    let broken: String = t.lines().filter(|l| !l.starts_with("spacing")).map(|l| format!("{l}\n")).collect();
    let (_d, p) = scene_file("no-spacing.toml", &broken);
    assert_invalid(&p, &[], &["spacing", "no-spacing.toml"]);
}

#[test]
fn invalid_negative_spacing() {
    let t = dam_break_text();
    let broken = t.replacen("spacing = 0.00365", "spacing = -0.01", 1);
    assert_ne!(broken, t);
    let (_d, p) = scene_file("negative.toml", &broken);
    assert_invalid(&p, &[], &["scene.spacing", "negative.toml"]);
}

#[test]
fn invalid_unknown_key() {
    let t = dam_break_text();
    let broken = t.replacen("spacing = 0.00365", "spacing = 0.00365\nspacingg = 0.01", 1);
    assert_ne!(broken, t);
    let (_d, p) = scene_file("typo.toml", &broken);
    assert_invalid(&p, &[], &["spacingg", "typo.toml"]);
}

#[test]
fn invalid_courant_override() {
    assert_invalid("dam-break", &["solver.courant=1.5"], &["solver.courant"]);
    let p = campaign("dam-break.toml").display().to_string();
    assert_invalid(&p, &["solver.courant=1.5"], &["solver.courant"]);
}

#[test]
fn invalid_missing_scene_file() {
    let d = TempDir::new().unwrap();
    let p = d.path().join("no-such-scene.toml").display().to_string();
    assert_invalid(&p, &[], &["no-such-scene.toml"]);
}

#[test]
fn invalid_toml_syntax() {
    let t = dam_break_text();
    let line = t.lines().position(|l| l.starts_with("courant = 0.05")).expect("dam-break.toml has a courant line") + 1;
    let broken = t.replacen("courant = 0.05", "courant = = 0.05", 1);
    let (_d, p) = scene_file("syntax.toml", &broken);
    assert_invalid(&p, &[], &["syntax.toml", &format!(":{line}:")]);
}

// ---------------------------------------------------------------- divergence

#[test]
fn diverged_run_exits_4_and_keeps_output() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let o = run_dam_break(&out, &["solver.max_speed=0.01"]);
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "stdout: {}\nstderr: {stderr}", text(&o.stdout));
    let re = predicate::str::is_match(r"diverged at step \d+, t = [0-9.eE+-]+ s").unwrap();
    assert!(re.eval(&stderr), "stderr names the step and time of divergence: {stderr}");

    let path = out.join("results.h5");
    assert!(path.is_file(), "a diverged run keeps {}", path.display());
    let f = hdf5::File::open(&path).expect("results.h5 of a diverged run opens");
    let run = f.group("run").expect("/run exists after divergence");
    assert_eq!(attr_text(&run, "status"), "diverged");
    let message = attr_text(&run, "message");
    assert!(stderr.contains(&message), "stderr `{stderr}` repeats /run message `{message}`");
    let t = read_series(&path, "t").unwrap();
    assert!(!t.is_empty() && t[0] == 0.0, "/series/t keeps the t = 0 sample: {t:?}");
    f.group("particles/final").expect("/particles/final exists after divergence");
}

#[test]
fn diverged_run_json_reports_diverged() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let mut c = mpsdf();
    c.args(["run", "dam-break", "--json", "--set", SHORT, "--set", COARSE, "--set", "solver.max_speed=0.01"])
        .arg("--out")
        .arg(&out);
    let o = c.output().unwrap();
    assert_eq!(o.status.code(), Some(4), "stderr: {}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).expect("stdout is one JSON object");
    assert_eq!(v["status"], "diverged", "{v}");
    assert!(v["message"].as_str().is_some_and(|m| m.contains("diverged")), "{v}");
    assert!(out.join("results.h5").is_file());
}

// ---------------------------------------------------------------- plot

#[test]
fn plot_lists_and_draws_series() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let o = run_dam_break(&out, &[]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", text(&o.stderr));
    let path = out.join("results.h5");

    let o = mpsdf().arg("plot").arg(&path).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "stderr: {}", text(&o.stderr));
    let listed = text(&o.stdout);
    let names: Vec<&str> = listed.lines().map(str::trim).collect();
    for n in ["t", "dt", "u_max", "n_particles", "total_fluid_volume", "front_x"] {
        assert!(names.contains(&n), "`plot FILE` does not list {n}: {listed}");
    }

    mpsdf()
        .arg("plot")
        .arg(&path)
        .args(["--series", "front_x"])
        .assert()
        .code(0)
        .stdout(predicate::str::contains("front_x").and(predicate::str::contains("*")));

    // A series that is not there is an error, not an empty plot.
    mpsdf().arg("plot").arg(&path).args(["--series", "no_such_series"]).assert().failure();
}

// ---------------------------------------------------------------- bench

fn bench_json(search: &str) {
    let o = mpsdf()
        .args([
            "bench",
            "--particles",
            "2000",
            "--steps",
            "5",
            "--warmup",
            "2",
            "--json",
            "--threads",
            "1",
            "--neighbor-search",
            search,
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "stderr: {}", text(&o.stderr));
    let stdout = text(&o.stdout);
    let lines: Vec<&str> = stdout.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "bench --json prints one line: {stdout}");
    let v: serde_json::Value = serde_json::from_str(lines[0]).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"));
    assert!(v.is_object(), "{v}");
    for k in [
        "particles",
        "steps",
        "threads",
        "neighbor_search",
        "particle_steps_per_second",
        "neighbors_per_particle",
        "stage_seconds",
    ] {
        assert!(v.get(k).is_some(), "bench JSON lacks `{k}`: {v}");
    }
    let particles = v["particles"].as_u64().expect("particles is an integer") as f64;
    assert!((particles - 2000.0).abs() <= 0.3 * 2000.0, "--particles 2000 gave {particles}");
    assert_eq!(v["steps"], 5, "{v}");
    assert_eq!(v["threads"], 1, "{v}");
    assert_eq!(v["neighbor_search"], search, "{v}");
    assert!(v["particle_steps_per_second"].as_f64().is_some_and(|x| x > 0.0), "{v}");
    assert!(v["neighbors_per_particle"].as_f64().is_some_and(|x| x > 1.0), "{v}");
    let stages = v["stage_seconds"].as_object().unwrap_or_else(|| panic!("stage_seconds is not an object: {v}"));
    assert!(!stages.is_empty() && stages.values().all(|x| x.as_f64().is_some_and(|s| s >= 0.0)), "{v}");
    let o = &v["overheads"];
    assert_eq!(o["samples"], mpsdf::bench::OVERHEAD_SAMPLES, "{v}");
    assert!(o["plain_ms"].as_f64().is_some_and(|x| x > 0.0), "{v}");
    assert!(o["list_build_ms"].as_f64().is_some_and(f64::is_finite), "{v}");
    assert!(o["removal_ms"].as_f64().is_some_and(f64::is_finite), "{v}");
    assert!(o["column_ms"].as_f64().is_some_and(f64::is_finite), "{v}");
    assert_eq!(o["bed_refresh_ms"], 0.0, "water keeps no fixed-set cache, so none is timed: {v}");
}

#[test]
fn bench_json_cells() {
    bench_json("cells");
}

#[test]
fn bench_json_brute() {
    bench_json("brute");
}

// ---------------------------------------------------------------- help

#[test]
fn help_of_every_subcommand_exits_0() {
    mpsdf().arg("--help").assert().code(0).stdout(predicate::str::contains("Usage"));
    for sub in ["run", "bench", "validate", "plot"] {
        mpsdf()
            .args([sub, "--help"])
            .assert()
            .code(0)
            .stdout(predicate::str::contains("Usage").and(predicate::str::contains(sub)));
    }
}

// ---------------------------------------------------------------- h5dump

#[test]
fn h5dump_reads_results() {
    let h5dump = ["/usr/bin/h5dump", "/usr/local/bin/h5dump"].into_iter().map(PathBuf::from).find(|p| p.is_file());
    let Some(h5dump) = h5dump else {
        eprintln!("h5dump is not installed; skipping the h5dump check");
        return;
    };
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let o = run_dam_break(&out, &[]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", text(&o.stderr));
    let o = std::process::Command::new(h5dump).arg("-H").arg(out.join("results.h5")).output().unwrap();
    assert!(o.status.success(), "h5dump -H failed: {}", text(&o.stderr));
    let header = text(&o.stdout);
    for n in ["series", "case", "run", "front_x"] {
        assert!(header.contains(n), "h5dump -H does not show {n}");
    }
}

/// `bench --project` refuses a history that is neither a results file nor a
/// saved history, a saved one with a bad field, and a `--save-history` it
/// cannot write, and `--set` may only change solver fields other than the
/// Courant number: each refusal names what is wrong, before anything is measured.
#[test]
fn bench_project_refuses_a_missing_or_bad_history() {
    let d = TempDir::new().unwrap();
    let bad = d.path().join("not-results.h5");
    std::fs::write(&bad, "not hdf5").unwrap();
    let o = mpsdf().args(["bench", "--project", "iwata", "--history"]).arg(&bad).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("not-results.h5"), "{}", text(&o.stderr));
    let saved = d.path().join("history.json");
    let history = r#"{"source":"x","spacing":0.01,"t":[0.0,1.0],"u_max":[0.0,1.0],"mobile":[5.0],"transitions":[0.0,0.0],"inflow":[0.0,0.0],"outflow":[0.0,0.0]}"#;
    std::fs::write(&saved, history).unwrap();
    let o = mpsdf().args(["bench", "--project", "iwata", "--history"]).arg(&saved).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("history.json: mobile: 1 samples, t has 2"), "{}", text(&o.stderr));
    // The built-in history, saved where no file can be written.
    let nowhere = d.path().join("no-such-dir").join("h.json");
    let o = mpsdf().args(["bench", "--project", "iwata", "--save-history"]).arg(&nowhere).output().unwrap();
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("no-such-dir/h.json"), "{}", text(&o.stderr));
    // Its scenes are built in: --set takes solver fields only, and no Courant number.
    for set in ["scene.spacing=0.01", "solver.courant=0.02", "solver.neighbor_skin=-1"] {
        let o =
            mpsdf().args(["bench", "--project", "iwata", "--history"]).arg(&bad).args(["--set", set]).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{set}: {}", text(&o.stderr));
        let key = set.split('=').next().unwrap();
        assert!(text(&o.stderr).contains(key), "{set}: {}", text(&o.stderr));
    }
}

/// `bench --window-from T`: the scene run to T, then the same simulated
/// span timed with both search methods on 1 and 2 threads, each run doing
/// the same steps from the same state.
#[test]
fn bench_window_times_the_same_span_in_every_configuration() {
    let out = mpsdf()
        .arg("bench")
        .arg("--scene")
        .arg(campaign("dam-break.toml"))
        .args(["--set", "scene.spacing=0.02"])
        .args(["--window-from", "0.02", "--window-span", "0.01", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["from"].as_f64().unwrap() >= 0.02);
    let runs = v["runs"].as_array().unwrap();
    let configs: Vec<(String, u64)> = runs
        .iter()
        .map(|r| (r["neighbor_search"].as_str().unwrap().to_string(), r["threads"].as_u64().unwrap()))
        .collect();
    assert_eq!(configs.len(), 4, "{configs:?}");
    let steps: Vec<u64> = runs.iter().map(|r| r["steps"].as_u64().unwrap()).collect();
    assert!(steps[0] > 0 && steps.iter().all(|&s| s == steps[0]), "the same work in every configuration: {steps:?}");
}
