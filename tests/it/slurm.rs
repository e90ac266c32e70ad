//! SLURM job arrays against a real single-node cluster (munged, slurmctld,
//! slurmd: `scripts/slurm-test-cluster start`, which `scripts/test` runs
//! before these tests and stops after). No mock of sbatch, squeue or
//! scontrol. `#[ignore]`d so that `cargo test` passes without a cluster;
//! `scripts/test` runs them with `-- --ignored slurm::`. The waits are for
//! the scheduler (a requeued task is eligible again ~30 s later, after the
//! cluster's `cred_expire=30`); a timeout only stops a hung test.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use assert_cmd::cargo::CommandCargoExt;
use serde_json::Value;
use tempfile::TempDir;

use super::resume::assert_same_results;

fn mpsdf() -> Command {
    let mut c = Command::cargo_bin("mpsdf").expect("binary");
    c.env_remove("MPSDF_LOG").env_remove("MPSDF_DB").env("NO_COLOR", "1");
    c
}

fn ok(o: &std::process::Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(o: &std::process::Output) -> Value {
    serde_json::from_str(&ok(o)).unwrap_or_else(|e| panic!("JSON: {e}: {}", String::from_utf8_lossy(&o.stdout)))
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A campaign directory: the shipped dam-break scene and a manifest.
fn campaign(dir: &Path, name: &str, body: &str) -> PathBuf {
    std::fs::copy(repo().join("campaigns/dam-break.toml"), dir.join("dam-break.toml")).unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, format!("[campaign]\nname = \"{name}\"\nscene = \"dam-break.toml\"\n\n{body}")).unwrap();
    path
}

fn status(db: &Path) -> Vec<Value> {
    json(&mpsdf().arg("status").arg("--db").arg(db).arg("--json").output().unwrap()).as_array().unwrap().clone()
}

fn show(db: &Path, case: &str) -> Value {
    json(&mpsdf().args(["show", case, "--json"]).arg("--db").arg(db).output().unwrap())
}

fn submit(manifest: &Path, args: &[&str]) -> Value {
    json(&mpsdf().args(["slurm", "submit"]).arg(manifest).args(args).arg("--json").output().unwrap())
}

/// Submits with the task hold hook (`MPSDF_TEST_HOLD_FILE`, exported to the
/// task by sbatch): the first start waits at its first sample after step 0
/// until the returned file is removed or a signal arrives, so the test acts
/// on a task that is certainly running, however fast the machine.
fn submit_held(dir: &Path, manifest: &Path, args: &[&str]) -> PathBuf {
    let hold = dir.join("hold");
    std::fs::write(&hold, "").unwrap();
    json(
        &mpsdf()
            .args(["slurm", "submit"])
            .arg(manifest)
            .args(args)
            .arg("--json")
            .env("MPSDF_TEST_HOLD_FILE", &hold)
            .output()
            .unwrap(),
    );
    hold
}

/// Polls `status` (which folds the tasks' files and the scheduler) every
/// 2 s until `f` holds; panics with the last status after `timeout`.
fn wait_status(db: &Path, what: &str, timeout: Duration, f: impl Fn(&[Value]) -> bool) -> Vec<Value> {
    let t0 = Instant::now();
    loop {
        let st = status(db);
        if f(&st) {
            return st;
        }
        assert!(t0.elapsed() < timeout, "timed out waiting for {what}: {st:#?}");
        std::thread::sleep(Duration::from_secs(2));
    }
}

fn all_done(st: &[Value]) -> bool {
    st.iter().all(|c| c["state"] == "done")
}

/// The task's own files for the case's current job.
fn task_file(case: &Value, name: &str) -> Option<Value> {
    let job = case["slurm"]["job"].as_str()?;
    let path = PathBuf::from(case["results"].as_str()?).parent()?.join("slurm").join(job).join(name);
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// The same manifest run by local `mpsdf work` in a fresh directory:
/// results by case id.
fn local_results(manifest_body: &str, name: &str) -> (TempDir, Vec<(String, PathBuf)>) {
    let dir = TempDir::new().unwrap();
    let m = campaign(dir.path(), name, manifest_body);
    ok(&mpsdf().arg("submit").arg(&m).output().unwrap());
    let db = dir.path().join("mpsdf.db");
    ok(&mpsdf().args(["work", "--no-wait", "--threads-per-worker", "1"]).arg("--db").arg(&db).output().unwrap());
    let out = status(&db)
        .iter()
        .map(|c| (c["case_id"].as_str().unwrap().to_string(), PathBuf::from(c["results"].as_str().unwrap())))
        .collect();
    (dir, out)
}

fn assert_same_as_local(db: &Path, body: &str, name: &str) {
    let (_keep, local) = local_results(body, name);
    let st = status(db);
    assert_eq!(st.len(), local.len());
    for (id, path) in &local {
        let c = st.iter().find(|c| c["case_id"] == id.as_str()).unwrap_or_else(|| panic!("case {id} in both"));
        assert_same_results(Path::new(c["results"].as_str().unwrap()), path);
    }
}

fn events(db: &Path, case: &str) -> Vec<String> {
    show(db, case)["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| format!("{} {}", e["kind"].as_str().unwrap(), e["detail"].as_str().unwrap()))
        .collect()
}

/// The demo campaign (shortened to 0.1 s) as one array of 4 tasks, 2 at a time.
const DEMO: &str = "[base]\nsolver.end_time = 0.1\n\n[checkpoint]\nevery_secs = 60.0\nkeep = 2\n\n[[sweep]]\nscene.spacing = [0.0073, 0.00365]\nsolver.courant = [0.05, 0.1]\n";

#[test]
#[ignore = "needs a SLURM cluster: scripts/slurm-test-cluster start"]
fn slurm_demo_array_runs_every_case_like_local_work_and_a_second_submit_adds_nothing() {
    let dir = TempDir::new().unwrap();
    let m = campaign(dir.path(), "demo", DEMO);
    let db = dir.path().join("mpsdf.db");

    // A dry run prints the script and writes nothing, not even the database.
    let dry = ok(&mpsdf().args(["slurm", "submit", "--dry-run", "--max-parallel", "2"]).arg(&m).output().unwrap());
    assert!(
        dry.contains("#SBATCH --array=0-3%2") && dry.contains("#SBATCH --requeue") && dry.contains("exec "),
        "{dry}"
    );
    assert!(!db.exists() && !dir.path().join("runs").exists(), "a dry run writes nothing");

    let s = submit(&m, &["--max-parallel", "2", "--time", "00:10:00"]);
    let job = s["array_job"].as_str().expect("an array job id").to_string();
    assert_eq!(s["cases"].as_array().unwrap().len(), 4);
    let script = std::fs::read_to_string(PathBuf::from(s["dir"].as_str().unwrap()).join("array.sh")).unwrap();
    assert!(script.contains("--signal=B:USR1@") && script.contains("--open-mode=append"), "{script}");

    // Submitting again while they run, and a dry run, hand out nothing.
    let again = submit(&m, &["--max-parallel", "2"]);
    assert!(again["array_job"].is_null() && again["cases"].as_array().unwrap().is_empty(), "{again}");
    let st = status(&db);
    assert!(st.iter().all(|c| c["state"] != "queued"), "{st:#?}");
    assert!(st.iter().all(|c| c["slurm"]["job"].as_str().unwrap().starts_with(&format!("{job}_"))), "{st:#?}");

    let st = wait_status(&db, "every demo case done", Duration::from_secs(600), all_done);
    for c in &st {
        assert_eq!(c["attempts"], 1, "{c}");
        assert_eq!(c["slurm"]["starts"], 1, "{c}");
        let ended = task_file(c, "ended.json").expect("ended.json");
        assert_eq!(ended["outcome"], "done");
    }
    // Metrics came through the ended file into the database.
    let one = show(&db, st[0]["case_id"].as_str().unwrap());
    assert!(one["metrics"].as_array().unwrap().iter().any(|m| m["name"] == "verdict"), "{one}");
    let again = submit(&m, &[]);
    assert!(again["cases"].as_array().unwrap().is_empty(), "done cases are not submitted again");
    let dry = ok(&mpsdf().args(["slurm", "submit", "--dry-run"]).arg(&m).output().unwrap());
    assert!(dry.contains("nothing submitted"), "{dry}");

    assert_same_as_local(&db, DEMO, "demo");
}

/// About 15–25 s on one CPU here (a few seconds on a fast machine: the
/// tests that act on a running task hold it, see `submit_held`).
const MEDIUM: &str =
    "[base]\nscene.spacing = 0.00365\nsolver.end_time = 0.15\n\n[checkpoint]\nevery_secs = 60.0\nkeep = 2\n";

#[test]
#[ignore = "needs a SLURM cluster: scripts/slurm-test-cluster start"]
fn slurm_time_limit_signal_checkpoints_requeues_and_finishes_bit_identical() {
    let dir = TempDir::new().unwrap();
    let m = campaign(dir.path(), "long", MEDIUM);
    let db = dir.path().join("mpsdf.db");
    // Held, the first start outlasts its minute on any machine: the
    // limit's warning signal checkpoints and requeues it.
    let _hold = submit_held(dir.path(), &m, &["--time", "00:01:00", "--signal-secs", "20"]);
    let st = wait_status(&db, "the long case done after requeues", Duration::from_secs(900), all_done);
    let c = &st[0];
    let id = c["case_id"].as_str().unwrap();
    let starts = c["slurm"]["starts"].as_i64().unwrap();
    assert!(starts >= 2, "the case needed more than its time limit: {c}");
    assert_eq!(c["attempts"].as_i64(), Some(starts), "one attempt per start: {c}");
    let ev = events(&db, id);
    assert!(ev.iter().any(|e| e.starts_with("slurm-started") && e.contains("requeued start")), "{ev:#?}");
    let s = show(&db, id);
    assert_eq!(s["attempts"].as_i64(), Some(starts));
    assert!(s["summary"]["resumed"].as_i64().unwrap() >= 1, "{s}");
    assert_same_as_local(&db, MEDIUM, "long");
}

/// Waits until the case's task has started and its progress file shows
/// simulated time, and returns the case's status.
fn wait_running(db: &Path) -> Value {
    let st = wait_status(db, "the task running with progress", Duration::from_secs(300), |st| {
        task_file(&st[0], "progress.json").is_some_and(|p| p["sim_time"].as_f64().unwrap_or(0.0) > 0.0)
    });
    st[0].clone()
}

#[test]
#[ignore = "needs a SLURM cluster: scripts/slurm-test-cluster start"]
fn slurm_scancel_usr1_checkpoints_requeues_and_finishes_bit_identical() {
    let dir = TempDir::new().unwrap();
    let m = campaign(dir.path(), "usr1", MEDIUM);
    let db = dir.path().join("mpsdf.db");
    let hold = submit_held(dir.path(), &m, &[]);
    let c = wait_running(&db);
    let job = c["slurm"]["job"].as_str().unwrap();
    // --batch: the signal goes to the batch step, which is mpsdf itself (exec).
    ok(&Command::new("scancel").args(["--batch", "--signal=USR1", job]).output().unwrap());
    std::fs::remove_file(&hold).unwrap();
    let st = wait_status(&db, "the signalled case done", Duration::from_secs(600), all_done);
    let c = &st[0];
    assert_eq!(c["slurm"]["starts"], 2, "one requeue: {c}");
    assert_eq!(c["attempts"], 2, "{c}");
    assert_eq!(show(&db, c["case_id"].as_str().unwrap())["summary"]["resumed"], 1);
    assert_same_as_local(&db, MEDIUM, "usr1");
}

#[test]
#[ignore = "needs a SLURM cluster: scripts/slurm-test-cluster start"]
fn slurm_task_killed_is_detected_requeued_and_a_resubmission_finishes_it() {
    let dir = TempDir::new().unwrap();
    let m = campaign(dir.path(), "kill", MEDIUM);
    let db = dir.path().join("mpsdf.db");
    let hold = submit_held(dir.path(), &m, &[]);
    let c = wait_running(&db);
    let id = c["case_id"].as_str().unwrap().to_string();
    let pid = task_file(&c, "started.json").unwrap()["pid"].as_i64().unwrap();
    ok(&Command::new("kill").args(["-KILL", &pid.to_string()]).output().unwrap());
    std::fs::remove_file(&hold).unwrap();

    // The job leaves the queue without an ended file: the next status puts the case back.
    let st =
        wait_status(&db, "the killed case queued again", Duration::from_secs(300), |st| st[0]["state"] == "queued");
    assert!(st[0]["reason"].as_str().unwrap().contains("reported no end"), "{:#?}", st[0]);
    assert_eq!(show(&db, &id)["crashes"], 1);
    // Folding again changes nothing (idempotent).
    let before = events(&db, &id);
    status(&db);
    assert_eq!(events(&db, &id), before);

    let s = submit(&m, &[]);
    assert_eq!(s["cases"].as_array().unwrap().len(), 1, "the lost case is submitted again: {s}");
    let st = wait_status(&db, "the resubmitted case done", Duration::from_secs(600), all_done);
    assert_eq!(st[0]["attempts"], 2, "{:#?}", st[0]);
    assert_same_as_local(&db, MEDIUM, "kill");
}

#[test]
#[ignore = "needs a SLURM cluster: scripts/slurm-test-cluster start"]
fn slurm_cancel_scancels_the_task_and_records_it() {
    let dir = TempDir::new().unwrap();
    let m = campaign(dir.path(), "cancel", MEDIUM);
    let db = dir.path().join("mpsdf.db");
    let _hold = submit_held(dir.path(), &m, &[]);
    let c = wait_running(&db);
    let job = c["slurm"]["job"].as_str().unwrap().to_string();
    let out = ok(&mpsdf().args(["slurm", "cancel", "cancel"]).arg("--db").arg(&db).output().unwrap());
    assert!(out.contains(&job) && out.contains("cancelled"), "{out}");
    let st = status(&db);
    assert_eq!(st[0]["state"], "cancelled");
    assert_eq!(st[0]["slurm"]["scheduler_state"], "CANCELLED");
    // The scheduler agrees, and nothing is left to cancel.
    let q = ok(&Command::new("squeue")
        .args([
            "--states=all",
            "--array",
            "--noheader",
            "--format=%i %T",
            &format!("--jobs={}", job.split('_').next().unwrap()),
        ])
        .output()
        .unwrap());
    assert!(q.contains(&format!("{job} CANCELLED")) || q.contains(&format!("{job} COMPLETING")), "{q}");
    let out = ok(&mpsdf().args(["slurm", "cancel", "cancel"]).arg("--db").arg(&db).output().unwrap());
    assert!(out.contains("nothing cancelled"), "{out}");
}

#[test]
#[ignore = "needs a SLURM cluster: scripts/slurm-test-cluster start"]
fn slurm_submit_errors_exit_2_and_submit_nothing() {
    let dir = TempDir::new().unwrap();
    let m = campaign(dir.path(), "errs", MEDIUM);
    let db = dir.path().join("mpsdf.db");
    let fails = |cmd: &mut Command, expect: &str| {
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{expect}: {err}");
        // clap adds a usage hint on a second line to its own errors; ours are one line.
        assert!(err.contains(expect) && err.starts_with("error: "), "expected `{expect}`: {err}");
    };
    // Invalid options: refused by the parser, before anything is read.
    fails(mpsdf().args(["slurm", "submit", "--time", "1h"]).arg(&m), "--time `1h`");
    fails(mpsdf().args(["slurm", "submit", "--partition", "a b"]).arg(&m), "--partition `a b`");
    fails(mpsdf().args(["slurm", "submit", "--sbatch-arg=--array=0-9"]).arg(&m), "set by mpsdf");
    fails(mpsdf().args(["slurm", "submit", "--max-parallel", "0"]).arg(&m), "--max-parallel");
    assert!(!db.exists(), "no database after invalid options");

    // No sbatch on PATH.
    let empty = TempDir::new().unwrap();
    fails(mpsdf().args(["slurm", "submit"]).arg(&m).env("PATH", empty.path()), "sbatch not found on PATH");
    assert!(!db.exists());

    // The controller down: a copy of the configuration pointing at a port nobody serves.
    let conf = std::env::var("SLURM_CONF").expect("SLURM_CONF (scripts/slurm-test-cluster env)");
    let text = std::fs::read_to_string(&conf).unwrap();
    let down = dir.path().join("down.conf");
    let port = text.lines().find_map(|l| l.strip_prefix("SlurmctldPort=")).unwrap();
    std::fs::write(&down, text.replace(&format!("SlurmctldPort={port}"), "SlurmctldPort=16899")).unwrap();
    fails(mpsdf().args(["slurm", "submit"]).arg(&m).env("SLURM_CONF", &down), "does not answer");
    assert!(!db.exists());

    // sbatch itself refuses (no such partition): the cases stay queued, no job recorded.
    fails(mpsdf().args(["slurm", "submit", "--partition", "nosuch"]).arg(&m), "nothing submitted");
    let st = status(&db);
    assert_eq!(st[0]["state"], "queued", "{st:#?}");
    assert!(st[0]["slurm"].is_null(), "{st:#?}");
}
