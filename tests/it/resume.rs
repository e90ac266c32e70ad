//! Checkpoint and resume through the real binary: a run killed with SIGKILL
//! at random points and resumed, again and again, ends with `results.h5`
//! identical in every dataset to an uninterrupted run; SIGTERM checkpoints
//! and exits 3; damaged checkpoints are skipped; a resume with other
//! parameters is refused with the parameter named.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use assert_cmd::cargo::CommandCargoExt;
use tempfile::TempDir;

/// Dam break at L/20, 0.25 s: about a second of work on 2 cores, long
/// enough to be killed mid-run, short enough to repeat.
pub const SETS: [&str; 2] = ["scene.spacing=0.0073", "solver.end_time=0.25"];

pub fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns").join("dam-break.toml")
}

fn command(out: &Path, extra: &[&str]) -> std::process::Command {
    let mut c = std::process::Command::cargo_bin("mpsdf").expect("binary");
    c.env_remove("MPSDF_LOG").env("NO_COLOR", "1");
    c.arg("run").arg(scene()).arg("--out").arg(out).args(["--threads", "2"]);
    for s in SETS {
        c.args(["--set", s]);
    }
    c.args(extra);
    c
}

fn run_to_end(out: &Path, extra: &[&str]) -> std::process::Output {
    command(out, extra).output().expect("mpsdf runs")
}

/// Every dataset under `/series` (subgroups too), `/profiles` and
/// `/particles/final`, as raw bits.
pub fn datasets(path: &Path) -> Vec<(String, Vec<u64>)> {
    let f = hdf5::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    fn walk(g: &hdf5::Group, prefix: &str, out: &mut Vec<(String, Vec<u64>)>) {
        for name in g.member_names().unwrap() {
            let full = format!("{prefix}/{name}");
            if let Ok(sub) = g.group(&name) {
                walk(&sub, &full, out);
                continue;
            }
            let ds = g.dataset(&name).unwrap();
            let bits: Vec<u64> = match ds.dtype().unwrap().size() {
                1 => ds.read_raw::<u8>().unwrap().into_iter().map(u64::from).collect(),
                _ if ds.dtype().unwrap().is::<i64>() => {
                    ds.read_raw::<i64>().unwrap().into_iter().map(|v| v as u64).collect()
                }
                _ if ds.dtype().unwrap().is::<u64>() => ds.read_raw::<u64>().unwrap(),
                _ => ds.read_raw::<f64>().unwrap().into_iter().map(f64::to_bits).collect(),
            };
            out.push((full, bits));
        }
    }
    let mut out = Vec::new();
    for group in ["series", "profiles", "particles/final"] {
        match f.group(group) {
            Ok(g) => walk(&g, group, &mut out),
            Err(_) if group == "profiles" => {}
            Err(e) => panic!("{group}: {e}"),
        }
    }
    out
}

pub fn assert_same_results(a: &Path, b: &Path) {
    let (da, db) = (datasets(a), datasets(b));
    assert_eq!(
        da.iter().map(|d| &d.0).collect::<Vec<_>>(),
        db.iter().map(|d| &d.0).collect::<Vec<_>>(),
        "same datasets"
    );
    for ((name, x), (_, y)) in da.iter().zip(&db) {
        assert_eq!(x.len(), y.len(), "{name}: length");
        if let Some(k) = x.iter().zip(y).position(|(p, q)| p != q) {
            panic!("{name}: differs first at index {k} of {}", x.len());
        }
    }
}

fn checkpoints(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(out.join("checkpoints"))
        .map(|d| d.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "zck")).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// A small deterministic generator for the kill times.
struct Lcg(u64);
impl Lcg {
    fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn reference() -> (TempDir, PathBuf) {
    let dir = TempDir::new().unwrap();
    let o = run_to_end(dir.path(), &["--checkpoint-every-secs", "0"]);
    assert!(o.status.success(), "reference run: {}", String::from_utf8_lossy(&o.stderr));
    let path = dir.path().join("results.h5");
    (dir, path)
}

#[test]
fn killed_at_random_points_and_resumed_gives_identical_results() {
    let (_ref_dir, reference) = reference();
    let steps = mpsdf::output::hdf5::read_series(&reference, "step").unwrap();
    let total = *steps.last().unwrap() as u64;
    assert!(total > 200, "a run of {total} steps");

    // Kill points at step counts (MPSDF_TEST_KILL_AT_STEP: the run kills
    // itself with SIGKILL at its first sample at or after that step, before
    // that step's checkpoint), drawn once and increasing, so every attempt
    // gets further and the test is the same on any machine.
    let mut rng = Lcg(0x5eed);
    let mut points: Vec<u64> = (0..6).map(|_| 1 + (rng.next_unit() * (total - 2) as f64) as u64).collect();
    points.sort_unstable();
    points.dedup();
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("killed");
    for &k in &points {
        let o = command(&out, &["--checkpoint-every-steps", "37", "--json"])
            .env("MPSDF_TEST_KILL_AT_STEP", k.to_string())
            .output()
            .unwrap();
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(
            o.status.signal(),
            Some(9),
            "killed at step {k} of {total}: {:?} {}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
        // The sample at or after k comes before its own step's checkpoint, so
        // only a kill past step 37 has one to resume from.
        assert!(k <= 37 || !checkpoints(&out).is_empty(), "killed at step {k}: a checkpoint to resume from");
    }
    let o = run_to_end(&out, &["--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["resumed_from_step"].as_u64().is_some_and(|s| s > 0 && s <= *points.last().unwrap()), "{v}");
    assert_same_results(&reference, &out.join("results.h5"));
}

/// A run killed after its final checkpoint but before `results.h5` was
/// finished (the random kills above can land there) leaves a results file
/// without `/particles/final`: rerunning must rebuild it from the finished
/// checkpoint, not report "already ended" over an incomplete file.
#[test]
fn a_results_file_left_unfinished_after_the_final_checkpoint_is_rebuilt() {
    let (_ref_dir, reference) = reference();
    let dir = TempDir::new().unwrap();
    let o = run_to_end(dir.path(), &["--checkpoint-every-secs", "0"]);
    assert!(o.status.success());
    // What a kill inside `finish` leaves: series, no run attributes, no final particles.
    let results = dir.path().join("results.h5");
    std::fs::remove_file(&results).unwrap();
    hdf5::File::create(&results).unwrap().create_group("series").unwrap();
    let o = run_to_end(dir.path(), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stdout).contains("already ended"), "{}", String::from_utf8_lossy(&o.stdout));
    assert_same_results(&reference, &results);
    // Now complete, a third run has nothing to do.
    let o = run_to_end(dir.path(), &[]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("already ended"), "{}", String::from_utf8_lossy(&o.stdout));
}

#[test]
fn sigterm_checkpoints_and_exits_3_then_resume_is_exact() {
    let (_ref_dir, reference) = reference();
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    let child =
        command(&out, &["--checkpoint-every-secs", "0"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    // Wait for the first sample to be on disk, then ask it to stop.
    let t0 = Instant::now();
    while !out.join("results.h5").exists() && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(150));
    let status = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "interrupted exit code; stderr: {stderr}");
    assert!(stderr.contains("checkpoint written"), "{stderr}");
    let ckpts = checkpoints(&out);
    assert_eq!(ckpts.len(), 1, "one checkpoint, written at the stop (periodic ones are off)");

    let o = run_to_end(&out, &["--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["resumed_from_step"].as_u64().unwrap() > 0, "{v}");
    assert_same_results(&reference, &out.join("results.h5"));

    // Running again finds the run ended and leaves the file alone.
    let o = run_to_end(&out, &["--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "already-ended", "{v}");
}

#[test]
fn damaged_checkpoints_are_skipped_and_other_parameters_refused() {
    let (_ref_dir, reference) = reference();
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    // Checkpoints every 40 steps; stop it part way with SIGKILL once three exist.
    let mut child =
        command(&out, &["--checkpoint-every-steps", "40"]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let t0 = Instant::now();
    while checkpoints(&out).len() < 3 && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let ckpts = checkpoints(&out);
    assert!(ckpts.len() >= 2, "{ckpts:?}");
    // Truncate the newest, flip a byte in the one before it.
    let newest = &ckpts[ckpts.len() - 1];
    let len = std::fs::metadata(newest).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(newest).unwrap().set_len(len - 100).unwrap();
    let second = &ckpts[ckpts.len() - 2];
    let mut bytes = std::fs::read(second).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x10;
    std::fs::write(second, bytes).unwrap();

    // Other parameters: refused, naming the parameter; nothing is changed.
    let before = std::fs::read(out.join("results.h5")).ok();
    let o = run_to_end(&out, &["--set", "solver.courant=0.04"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("solver.courant") && stderr.contains("--force"), "{stderr}");
    assert_eq!(std::fs::read(out.join("results.h5")).ok(), before, "a refused resume leaves results.h5 alone");

    let o = command(&out, &[]).env("MPSDF_LOG", "warn").output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("skipping damaged checkpoint") && stderr.contains("truncated") && stderr.contains("checksum"),
        "{stderr}"
    );
    assert_same_results(&reference, &out.join("results.h5"));
}

#[test]
fn a_second_signal_exits_at_once_and_the_checkpoints_stay_valid() {
    let (_ref_dir, reference) = reference();
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    let child =
        command(&out, &["--checkpoint-every-steps", "20"]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let t0 = Instant::now();
    while checkpoints(&out).len() < 2 && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(2));
    }
    let pid = child.id().to_string();
    // Two signals 1 ms apart (closer ones merge into one pending signal): the
    // second usually lands before the graceful
    // stop finishes (exit 130), sometimes after it (exit 3); either way every
    // checkpoint left behind must be complete.
    let status = std::process::Command::new("sh")
        .args(["-c", &format!("kill -TERM {pid}; sleep 0.001; kill -TERM {pid}")])
        .status()
        .unwrap();
    assert!(status.success());
    let o = child.wait_with_output().unwrap();
    assert!(matches!(o.status.code(), Some(130) | Some(3)), "exit {:?}", o.status.code());
    for c in checkpoints(&out) {
        mpsdf::checkpoint::read(&c).unwrap_or_else(|e| panic!("{e}"));
    }
    let o = run_to_end(&out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_results(&reference, &out.join("results.h5"));
}
