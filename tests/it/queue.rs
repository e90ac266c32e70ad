//! The campaign engine through the real binary: submit, work, status, show,
//! retry, cancel; two workers on one database; a worker killed with SIGKILL
//! and its case reclaimed and finished by another; SIGTERM requeue;
//! idempotent resubmission; bad manifests queue nothing.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use assert_cmd::cargo::CommandCargoExt;
use serde_json::Value;
use tempfile::TempDir;

use super::resume::{assert_same_results, scene};

pub fn mpsdf() -> std::process::Command {
    let mut c = std::process::Command::cargo_bin("mpsdf").expect("binary");
    c.env_remove("MPSDF_LOG").env_remove("MPSDF_DB").env("NO_COLOR", "1");
    c
}

/// Writes a manifest over the shipped dam-break scene.
pub fn manifest(dir: &Path, name: &str, body: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    let text = format!("[campaign]\nname = \"{name}\"\nscene = {:?}\n\n{body}", scene().display().to_string());
    std::fs::write(&path, text).unwrap();
    path
}

/// Six tiny cases (L/10, 0.02 s): a fraction of a second each.
pub const SIX: &str = "[base]\nscene.spacing = 0.0146\nsolver.end_time = 0.02\n\n[[sweep]]\nsolver.courant = [0.03, 0.05, 0.08]\nsolver.artificial_viscosity = [0.0, 0.01]\n";

pub fn ok(o: &std::process::Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn json(o: &std::process::Output) -> Value {
    serde_json::from_str(&ok(o)).unwrap_or_else(|e| panic!("JSON: {e}: {}", String::from_utf8_lossy(&o.stdout)))
}

pub fn status(db: &Path) -> Vec<Value> {
    json(&mpsdf().arg("status").arg("--db").arg(db).arg("--json").output().unwrap()).as_array().unwrap().clone()
}

pub fn show(db: &Path, case: &str) -> Value {
    json(&mpsdf().args(["show", case, "--json"]).arg("--db").arg(db).output().unwrap())
}

#[test]
fn submit_work_status_show_round_trip_and_idempotent_resubmission() {
    let dir = TempDir::new().unwrap();
    let m = manifest(dir.path(), "six", SIX);
    let out = json(&mpsdf().arg("submit").arg(&m).arg("--json").output().unwrap());
    let db = dir.path().join("mpsdf.db");
    assert_eq!(PathBuf::from(out["db"].as_str().unwrap()), db, "the database goes beside the manifest");
    let cases = out["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 6);
    assert!(cases.iter().all(|c| c["added"] == true));

    // The same manifest again adds nothing; a changed parameter adds one case.
    let again = json(&mpsdf().arg("submit").arg(&m).arg("--json").output().unwrap());
    assert!(again["cases"].as_array().unwrap().iter().all(|c| c["added"] == false));
    let m2 = manifest(dir.path(), "seven", &SIX.replace("0.08]", "0.08, 0.1]"));
    let more = json(&mpsdf().arg("submit").arg(&m2).arg("--db").arg(&db).arg("--json").output().unwrap());
    let added: Vec<&Value> = more["cases"].as_array().unwrap().iter().filter(|c| c["added"] == true).collect();
    assert_eq!(added.len(), 2, "courant 0.1 × two viscosities are new");
    assert_eq!(status(&db).len(), 8);

    let text = ok(&mpsdf().arg("status").arg("--db").arg(&db).output().unwrap());
    assert!(text.contains("8 queued") && text.contains("case id"), "{text}");

    ok(&mpsdf().args(["work", "--threads-per-worker", "1", "--workers", "2"]).arg("--db").arg(&db).output().unwrap());
    let st = status(&db);
    assert!(st.iter().all(|c| c["state"] == "done"), "{st:?}");
    for key in ["case_id", "label", "state"] {
        assert!(st[0].get(key).is_some(), "status JSON has {key}");
    }

    let id = st[0]["case_id"].as_str().unwrap();
    let s = show(&db, &id[..5]);
    assert_eq!(s["case_id"], id, "prefix match");
    for key in ["case_id", "state", "params", "attempts", "results", "checkpoints", "events"] {
        assert!(s.get(key).is_some(), "show JSON has {key}: {s}");
    }
    assert_eq!(s["params"]["scene.spacing"], 0.0146);
    assert!(Path::new(s["results"].as_str().unwrap()).exists());
    assert_eq!(s["summary"]["status"], "completed");
    let text = ok(&mpsdf().args(["show", id]).arg("--db").arg(&db).output().unwrap());
    assert!(text.contains("history:") && text.contains("claimed") && text.contains("done"), "{text}");

    // Unknown and ambiguous prefixes are input errors.
    let o = mpsdf().args(["show", "zzzz"]).arg("--db").arg(&db).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no case id starts with"));
    let o = mpsdf().args(["show", ""]).arg("--db").arg(&db).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("ambiguous"), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Rows of `events` for every case (kind per case id), read straight from SQLite.
fn claims_per_case(db: &Path) -> Vec<(String, i64, i64)> {
    let conn = rusqlite::Connection::open(db).unwrap();
    let mut s = conn
        .prepare("SELECT c.case_id, c.attempts, (SELECT count(*) FROM events e WHERE e.case_row = c.id AND e.kind = 'claimed') FROM cases c ORDER BY c.id")
        .unwrap();
    s.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?))).unwrap().map(Result::unwrap).collect()
}

#[test]
fn two_worker_processes_run_each_case_exactly_once() {
    let dir = TempDir::new().unwrap();
    let m = manifest(dir.path(), "six", SIX);
    ok(&mpsdf().arg("submit").arg(&m).output().unwrap());
    let db = dir.path().join("mpsdf.db");
    let spawn = || {
        mpsdf()
            .args(["work", "--threads-per-worker", "1"])
            .arg("--db")
            .arg(&db)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn(), spawn());
    let (oa, ob) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    ok(&oa);
    ok(&ob);
    let st = status(&db);
    assert!(st.iter().all(|c| c["state"] == "done"), "{st:?}");
    for (id, attempts, claims) in claims_per_case(&db) {
        assert_eq!((attempts, claims), (1, 1), "case {id} ran once");
    }
}

/// One longer case (L/20, 0.25 s) for the kill and signal tests.
pub const LONG: &str = "[base]\nscene.spacing = 0.0073\nsolver.end_time = 0.25\n";

pub fn wait_until(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn has_checkpoint(db: &Path, id: &str) -> bool {
    show(db, id)["checkpoints"].as_array().is_some_and(|a| !a.is_empty())
}

#[test]
fn a_killed_workers_case_is_reclaimed_resumed_and_matches_a_straight_run() {
    let dir = TempDir::new().unwrap();
    let m = manifest(dir.path(), "long", LONG);
    ok(&mpsdf().arg("submit").arg(&m).output().unwrap());
    let db = dir.path().join("mpsdf.db");
    let id = status(&db)[0]["case_id"].as_str().unwrap().to_string();
    let mut w = mpsdf()
        .args(["work", "--lease-secs", "1", "--checkpoint-every-steps", "25", "--threads-per-worker", "2"])
        .arg("--db")
        .arg(&db)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_until("a checkpoint", Duration::from_secs(60), || has_checkpoint(&db, &id));
    w.kill().unwrap(); // SIGKILL: no chance to clean up
    w.wait().unwrap();
    assert_eq!(status(&db)[0]["state"], "running", "the dead worker still holds the lease");

    // A second worker waits out the lease, takes the case over and finishes it.
    ok(&mpsdf()
        .args(["work", "--lease-secs", "1", "--threads-per-worker", "2"])
        .arg("--db")
        .arg(&db)
        .output()
        .unwrap());
    let s = show(&db, &id);
    assert_eq!(s["state"], "done", "{s}");
    assert_eq!(s["attempts"], 2);
    let events: Vec<String> =
        s["events"].as_array().unwrap().iter().map(|e| format!("{} {}", e["kind"], e["detail"])).collect();
    assert!(events.iter().any(|e| e.contains("reclaimed from")), "{events:?}");

    // Same bits as the case run straight through with `mpsdf run`.
    let straight = dir.path().join("straight");
    let o = mpsdf()
        .arg("run")
        .arg(scene())
        .arg("--out")
        .arg(&straight)
        .args(["--set", "scene.spacing=0.0073", "--set", "solver.end_time=0.25", "--threads", "2"])
        .output()
        .unwrap();
    ok(&o);
    assert_same_results(&straight.join("results.h5"), Path::new(s["results"].as_str().unwrap()));
}

#[test]
fn sigterm_requeues_the_running_case_with_a_checkpoint() {
    let dir = TempDir::new().unwrap();
    // Four times LONG: LONG's whole run took 0.7 s on a fast machine, and
    // once ended between the poll that saw it running and the signal.
    let m = manifest(dir.path(), "long", "[base]\nscene.spacing = 0.0073\nsolver.end_time = 1.0\n");
    ok(&mpsdf().arg("submit").arg(&m).output().unwrap());
    let db = dir.path().join("mpsdf.db");
    let id = status(&db)[0]["case_id"].as_str().unwrap().to_string();
    let w = mpsdf()
        .args(["work", "--lease-secs", "2", "--checkpoint-every-secs", "0"])
        .arg("--db")
        .arg(&db)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_until("the case to run", Duration::from_secs(60), || {
        let s = show(&db, &id);
        s["state"] == "running" && s["sim_time"].as_f64().unwrap_or(0.0) > 0.0
    });
    assert!(std::process::Command::new("kill").args(["-TERM", &w.id().to_string()]).status().unwrap().success());
    let o = w.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(3), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    let s = show(&db, &id);
    assert_eq!(s["state"], "queued", "{s}");
    assert!(s["reason"].as_str().unwrap().contains("checkpoint written"), "{s}");
    assert_eq!(s["checkpoints"].as_array().unwrap().len(), 1);
    assert!(s["events"].as_array().unwrap().iter().any(|e| e["kind"] == "interrupted"));

    ok(&mpsdf().arg("work").arg("--db").arg(&db).output().unwrap());
    let s = show(&db, &id);
    assert_eq!(s["state"], "done");
    assert_eq!(s["summary"]["resumed"], 1, "{s}");
}

#[test]
fn cancel_and_retry() {
    let dir = TempDir::new().unwrap();
    let m = manifest(dir.path(), "six", SIX);
    ok(&mpsdf().arg("submit").arg(&m).output().unwrap());
    let db = dir.path().join("mpsdf.db");
    let ids: Vec<String> = status(&db).iter().map(|c| c["case_id"].as_str().unwrap().to_string()).collect();
    ok(&mpsdf().args(["cancel", &ids[1]]).arg("--db").arg(&db).output().unwrap());
    ok(&mpsdf().args(["work"]).arg("--db").arg(&db).output().unwrap());
    let st = status(&db);
    assert_eq!(st[1]["state"], "cancelled");
    assert_eq!(st.iter().filter(|c| c["state"] == "done").count(), 5);
    // A done case cannot be cancelled or retried.
    let o = mpsdf().args(["cancel", &ids[0]]).arg("--db").arg(&db).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = mpsdf().args(["retry", &ids[0]]).arg("--db").arg(&db).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    ok(&mpsdf().args(["retry", &ids[1]]).arg("--db").arg(&db).output().unwrap());
    assert_eq!(status(&db)[1]["state"], "queued");
    ok(&mpsdf().args(["work"]).arg("--db").arg(&db).output().unwrap());
    assert!(status(&db).iter().all(|c| c["state"] == "done"));
}

#[test]
fn bad_manifests_name_file_line_and_field_and_queue_nothing() {
    let dir = TempDir::new().unwrap();
    let cases: [(&str, &str, &str); 6] = [
        ("unknown-key", "[base]\nsolver.courantt = 0.1\n", "solver.courantt"),
        ("wrong-type", "[[sweep]]\nsolver.courant = 0.1\n", "solver.courant"),
        ("empty-sweep", "[[sweep]]\nsolver.courant = []\n", "solver.courant"),
        ("negative-spacing", "[[case]]\nscene.spacing = -0.01\n", "scene.spacing"),
        ("courant-range", "[[sweep]]\nsolver.courant = [0.05, 1.5]\n", "solver.courant"),
        ("campaign-typo", "[checkpoint]\nevery_stepz = 3\n", "every_stepz"),
    ];
    for (name, body, field) in cases {
        let m = manifest(dir.path(), name, body);
        let db = dir.path().join(format!("{name}.db"));
        let o = mpsdf().arg("submit").arg(&m).arg("--db").arg(&db).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(&format!("{name}.toml")), "{name}: names the file: {stderr}");
        assert!(stderr.contains(field), "{name}: names the field {field}: {stderr}");
        // The line of the offending key: the body starts on line 5.
        let line = 5 + body.lines().position(|l| l.contains(field.split('.').next_back().unwrap())).unwrap();
        assert!(stderr.contains(&format!(":{line}")), "{name}: names line {line}: {stderr}");
        assert!(!db.exists(), "{name}: nothing queued, no database created");
    }
    let missing = dir.path().join("missing-scene.toml");
    std::fs::write(&missing, "[campaign]\nname = \"m\"\nscene = \"nowhere.toml\"\n").unwrap();
    let o = mpsdf().arg("submit").arg(&missing).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("nowhere.toml") && stderr.contains("campaign.scene"), "{stderr}");
}
