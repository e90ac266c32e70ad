//! Hostile and careless input (issue 15): each bad input is refused with one
//! line naming the field, argument or file, exit 2, and nothing written or
//! lost; a database removed under a running worker stops it with an error
//! while its results and checkpoints stay; concurrent first submissions
//! all succeed; control characters in labels are escaped on output; a full
//! disk fails the case it hit with the reason and the worker goes on.

use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::Duration;

use tempfile::TempDir;

use super::queue::{json, manifest, mpsdf, ok, show, status, wait_until, LONG, SIX};
use super::resume::scene;

/// A refused input: exit 2 and a single stderr line containing every word of `names`.
fn refused(o: &Output, names: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "exit code; stdout: {}; stderr: {stderr}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    for n in names {
        assert!(stderr.contains(n), "the message names {n}: {stderr}");
    }
    stderr
}

fn run_scene(scene: &Path, out: &Path, sets: &[&str], extra: &[&str]) -> Output {
    let mut c = mpsdf();
    c.arg("run").arg(scene).arg("--out").arg(out).args(["--threads", "1"]);
    for s in sets {
        c.args(["--set", s]);
    }
    c.args(extra).output().unwrap()
}

fn dam_break(out: &Path, sets: &[&str], extra: &[&str]) -> Output {
    run_scene(&scene(), out, sets, extra)
}

fn submitted(dir: &Path, name: &str, body: &str) -> PathBuf {
    let m = manifest(dir, name, body);
    let db = dir.join("q.db");
    ok(&mpsdf().arg("submit").arg(&m).arg("--db").arg(&db).output().unwrap());
    db
}

/// Defect 1: a lease too long for a `Duration` is refused before any case
/// is claimed (the worker's panic path itself is tested in `queue::worker`).
#[test]
fn an_absurd_lease_is_refused_and_no_case_is_claimed() {
    let dir = TempDir::new().unwrap();
    let db = submitted(dir.path(), "lease", "[base]\nscene.spacing = 0.0146\nsolver.end_time = 0.02\n");
    for bad in ["1e308", "inf", "0", "-1", "1e7"] {
        let o = mpsdf().arg("work").arg(format!("--lease-secs={bad}")).arg("--db").arg(&db).output().unwrap();
        refused(&o, &["--lease-secs"]);
    }
    let o = mpsdf().args(["work", "--checkpoint-every-secs", "1e300"]).arg("--db").arg(&db).output().unwrap();
    refused(&o, &["--checkpoint-every-secs"]);
    let st = status(&db);
    assert_eq!((st[0]["state"].as_str(), st[0]["attempts"].as_i64()), (Some("queued"), Some(0)), "{st:?}");
}

/// Defect 2: the database deleted, or truncated, under a running worker.
#[test]
fn a_worker_whose_database_is_deleted_or_truncated_stops_with_an_error_and_keeps_its_files() {
    for how in ["deleted", "truncated"] {
        let dir = TempDir::new().unwrap();
        let db = submitted(dir.path(), "gone", &format!("{LONG}[[sweep]]\nsolver.courant = [0.05, 0.06, 0.07]\n"));
        let id = status(&db)[0]["case_id"].as_str().unwrap().to_string();
        let child = mpsdf()
            .args(["work", "--lease-secs", "0.6", "--checkpoint-every-steps", "10", "--no-wait"])
            .arg("--db")
            .arg(&db)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let ckpt = db.parent().unwrap().join("runs").join(&id).join("checkpoints");
        let has_ckpt = || {
            std::fs::read_dir(&ckpt)
                .is_ok_and(|d| d.flatten().any(|e| e.path().extension().is_some_and(|x| x == "zck")))
        };
        wait_until("a checkpoint of the first case", Duration::from_secs(120), has_ckpt);
        match how {
            "deleted" => {
                for suffix in ["", "-wal", "-shm"] {
                    let _ = std::fs::remove_file(format!("{}{suffix}", db.display()));
                }
            }
            _ => drop(std::fs::File::create(&db).unwrap()),
        }
        let o = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(1),
            "{how}: a runtime failure; stdout: {}; stderr: {stderr}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(
            stderr.contains(&db.display().to_string()) && stderr.contains(how),
            "{how}: the message names the database: {stderr}"
        );
        assert!(
            !String::from_utf8_lossy(&o.stdout).contains("3 done"),
            "{how}: {}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(has_ckpt(), "{how}: the case's checkpoints stay");
    }
}

/// Defect 3: a thread count far above the machine's is refused.
#[test]
fn a_huge_thread_count_is_refused_before_any_thread_starts() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    let o = mpsdf().arg("run").arg(scene()).arg("--out").arg(&out).args(["--threads", "100000"]).output().unwrap();
    refused(&o, &["--threads", "100000", "cores"]);
    assert!(!out.exists(), "nothing written");
    let db = submitted(dir.path(), "threads", "[base]\nscene.spacing = 0.0146\nsolver.end_time = 0.02\n");
    let o = mpsdf().args(["work", "--threads-per-worker", "100000"]).arg("--db").arg(&db).output().unwrap();
    refused(&o, &["--threads-per-worker", "cores"]);
    let o = mpsdf().args(["work", "--workers", "100000"]).arg("--db").arg(&db).output().unwrap();
    refused(&o, &["--workers", "cores"]);
    assert_eq!(status(&db)[0]["attempts"], 0);
}

/// Defect 4: an output interval longer than the run gives the first and the
/// last sample, and the run reaches its end time.
#[test]
fn an_output_interval_longer_than_the_run_samples_the_start_and_the_end() {
    for interval in ["1e6", "1e10"] {
        let dir = TempDir::new().unwrap();
        let set = format!("solver.output_interval={interval}");
        let o = dam_break(dir.path(), &["scene.spacing=0.0146", "solver.end_time=0.02", &set], &[]);
        ok(&o);
        let t = mpsdf::output::hdf5::read_series(&dir.path().join("results.h5"), "t").unwrap();
        assert_eq!(t.len(), 2, "interval {interval}: first and last sample: {t:?}");
        assert!(t[1] >= 0.02 * (1.0 - 1e-9), "interval {interval}: the run reached its end time: {t:?}");
    }
    // The 1D model's loop had its own tolerance, still scaled by the interval:
    // 1e10 ran 0 steps and reported completed.
    let dir = TempDir::new().unwrap();
    let iwata = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/iwata-2013-entrainment.toml");
    let sets = ["scene.model=1d", "solver.end_time=0.05", "solver.output_interval=1e10"];
    ok(&run_scene(&iwata, dir.path(), &sets, &[]));
    let t = mpsdf::output::hdf5::read_series(&dir.path().join("results.h5"), "t").unwrap();
    assert!(t.len() == 2 && t[1] >= 0.05 * (1.0 - 1e-9), "1D: first and last sample: {t:?}");
}

/// Defect 5: degenerate sizes are refused by field, with nothing written.
#[test]
fn degenerate_spacings_and_an_infinite_relaxation_time_are_refused() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    let msg = refused(&dam_break(&out, &["scene.spacing=1e308"], &[]), &["scene.spacing"]);
    assert!(msg.contains("no mobile particle"), "{msg}");
    let msg = refused(&dam_break(&out, &["scene.spacing=1e-7"], &[]), &["scene.spacing", "particles"]);
    assert!(msg.contains("--force"), "{msg}");
    assert!(!out.exists(), "nothing written");
    let erodible = scene().with_file_name("uniform-flow-erodible-18.toml");
    refused(&run_scene(&erodible, &out, &["solver.relaxation_k=inf"], &[]), &["solver.relaxation_k"]);
    assert!(!out.exists(), "nothing written");
    // Submit refuses the same cases before queueing any.
    let m = manifest(dir.path(), "tiny", "[base]\nsolver.end_time = 0.02\n[[sweep]]\nscene.spacing = [0.0146, 1e-7]\n");
    let db = dir.path().join("q.db");
    refused(&mpsdf().arg("submit").arg(&m).arg("--db").arg(&db).output().unwrap(), &["scene.spacing"]);
    assert!(!db.exists(), "no database created");
}

/// Defect 6: several first submissions to one fresh database at once.
#[test]
fn concurrent_first_submissions_to_a_fresh_database_all_succeed() {
    let dir = TempDir::new().unwrap();
    let m = manifest(dir.path(), "race", SIX);
    for round in 0..6 {
        let db = dir.path().join(format!("race-{round}.db"));
        let children: Vec<_> = (0..4)
            .map(|_| {
                mpsdf()
                    .arg("submit")
                    .arg(&m)
                    .arg("--db")
                    .arg(&db)
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for c in children {
            let o = c.wait_with_output().unwrap();
            assert!(o.status.success(), "round {round}: {}", String::from_utf8_lossy(&o.stderr));
        }
        assert_eq!(status(&db).len(), 6, "round {round}");
    }
}

/// Defect 7: a campaign name no file name can hold; `--db` in a missing
/// directory; `run --fresh` whose results file cannot be written.
#[test]
fn long_names_missing_db_directories_and_unwritable_results_are_refused_first() {
    let dir = TempDir::new().unwrap();
    let long = "n".repeat(5000);
    let m = manifest(dir.path(), &long[..100], "[base]\nscene.spacing = 0.0146\n");
    let text = std::fs::read_to_string(&m).unwrap().replace(&long[..100], &long);
    std::fs::write(&m, text).unwrap();
    let db = dir.path().join("q.db");
    refused(&mpsdf().arg("submit").arg(&m).arg("--db").arg(&db).output().unwrap(), &["campaign.name"]);
    assert!(!db.exists());

    let m = manifest(dir.path(), "ok", "[base]\nscene.spacing = 0.0146\n");
    let nested = dir.path().join("a").join("b").join("c.db");
    refused(&mpsdf().arg("submit").arg(&m).arg("--db").arg(&nested).output().unwrap(), &["a/b"]);
    assert!(!dir.path().join("a").exists(), "no directory created");

    let out = dir.path().join("fresh");
    let sets = ["scene.spacing=0.0146", "solver.end_time=0.02"];
    ok(&dam_break(&out, &sets, &["--checkpoint-every-steps", "5"]));
    let count = || std::fs::read_dir(out.join("checkpoints")).unwrap().count();
    let before = count();
    assert!(before > 1);
    // A directory where the results file goes: not writable, even by root.
    std::fs::remove_file(out.join("results.h5")).unwrap();
    std::fs::create_dir(out.join("results.h5")).unwrap();
    let o = dam_break(&out, &sets, &["--fresh"]);
    assert_ne!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stderr).contains("results.h5"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(count(), before, "the checkpoints are still there");
}

/// Defect 7: `status` reads a database in a directory it cannot write.
#[test]
fn status_reads_a_database_in_a_read_only_directory() {
    let dir = TempDir::new().unwrap();
    let sub = dir.path().join("ro");
    std::fs::create_dir(&sub).unwrap();
    let db = submitted(&sub, "ro", SIX);
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::set_permissions(&sub, std::fs::Permissions::from_mode(0o555)).unwrap();
    let bin = assert_cmd::cargo::cargo_bin("mpsdf");
    // Root writes anywhere: read as nobody then.
    let root = std::fs::metadata("/proc/self").map(|m| std::os::unix::fs::MetadataExt::uid(&m) == 0).unwrap_or(false);
    let mut c = if root {
        let mut c = std::process::Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups"]).arg(&bin);
        c
    } else {
        std::process::Command::new(&bin)
    };
    let o = c.env_remove("MPSDF_DB").arg("status").arg("--db").arg(&db).arg("--json").output().unwrap();
    std::fs::set_permissions(&sub, std::fs::Permissions::from_mode(0o755)).unwrap();
    let v = json(&o);
    assert_eq!(v.as_array().map(Vec::len), Some(6), "{v}");
}

/// Defect 7: a label's control characters are escaped on the terminal.
#[test]
fn control_characters_in_labels_are_escaped_on_output() {
    let dir = TempDir::new().unwrap();
    let db = submitted(
        dir.path(),
        "nul",
        "[base]\nscene.spacing = 0.0146\n[[case]]\nlabel = \"a\\u0000b\\u001b[31m\"\nsolver.courant = 0.05\n",
    );
    let text = ok(&mpsdf().arg("status").arg("--db").arg(&db).output().unwrap());
    assert!(!text.contains('\0') && !text.contains('\u{1b}'), "{text:?}");
    assert!(text.contains("a\\u{0}b\\u{1b}[31m"), "{text}");
    let id = status(&db)[0]["case_id"].as_str().unwrap().to_string();
    assert_eq!(show(&db, &id)["label"].as_str().map(|l| l.contains('\0')), Some(true), "JSON keeps the label as it is");
    let text = ok(&mpsdf().args(["show", &id]).arg("--db").arg(&db).output().unwrap());
    assert!(!text.contains('\0'), "{text:?}");
}

/// Defect 8 (a small sweep; the 100,000-case figures are measured, not
/// asserted): `status` prints the counts and a bounded table by default.
#[test]
fn status_summarises_a_large_sweep_with_a_bounded_table() {
    let dir = TempDir::new().unwrap();
    let values: Vec<String> = (0..1200).map(|k| format!("{}", 0.01 + k as f64 * 1e-5)).collect();
    let db = submitted(
        dir.path(),
        "big",
        &format!("[base]\nscene.spacing = 0.0146\n[[sweep]]\nsolver.courant = [{}]\n", values.join(", ")),
    );
    let text = ok(&mpsdf().arg("status").arg("--db").arg(&db).output().unwrap());
    assert!(text.lines().next().unwrap().contains("1200 cases: 1200 queued"), "{text}");
    assert!(text.lines().count() < 60, "bounded table: {} lines", text.lines().count());
    assert!(text.contains("more"), "says how many rows it left out: {text}");
    let text = ok(&mpsdf().args(["status", "--limit", "5"]).arg("--db").arg(&db).output().unwrap());
    assert_eq!(text.lines().filter(|l| l.contains("queued") && !l.contains("cases:")).count(), 5, "{text}");
    assert_eq!(status(&db).len(), 1200, "--json lists every case");
}

/// Defect 7, a full disk: the worker runs under a file-size limit
/// (RLIMIT_FSIZE with SIGXFSZ ignored, so a write past it fails with EFBIG
/// as a write to a full disk fails with ENOSPC). The database (created
/// before) and the two coarse cases' files fit under it; the `large` case's
/// `results.h5` outgrows it while it samples. Before the fix libhdf5
/// crashed (SIGSEGV in `H5D_close`) as the sink was dropped after the failed
/// write: the worker died, `large` stayed `running` for a later worker to
/// count as a crash, and `last` was never run. Now `large` ends `failed`
/// with the reason naming its file, and the worker goes on to `last`.
#[test]
fn a_full_disk_fails_that_case_with_the_reason_and_the_worker_goes_on() {
    use std::os::unix::process::CommandExt;
    // Bytes: a coarse case writes 108 kB; the crash came with the limit anywhere in 45-125 kB.
    const LIMIT: u64 = 120_000;
    let dir = TempDir::new().unwrap();
    let db = submitted(
        dir.path(),
        "disk",
        "[[case]]\nlabel = \"first\"\nscene.spacing = 0.05\nsolver.end_time = 0.02\n\n\
         [[case]]\nlabel = \"large\"\nscene.spacing = 0.0146\nsolver.end_time = 0.4\nsolver.output_interval = 0.0001\n\n\
         [[case]]\nlabel = \"last\"\nscene.spacing = 0.05\nsolver.end_time = 0.03\n",
    );
    let mut work = mpsdf();
    work.args(["work", "--threads-per-worker", "1", "--no-wait"]).arg("--db").arg(&db);
    // SAFETY: only async-signal-safe calls (setrlimit, signal) between fork and exec.
    unsafe {
        work.pre_exec(|| {
            let limit = libc::rlimit { rlim_cur: LIMIT, rlim_max: LIMIT };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    let o = work.output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "one case failed, no crash; stderr: {stderr}");
    let cases = status(&db);
    let case = |label: &str| {
        let id = cases.iter().find(|c| c["label"] == label).unwrap_or_else(|| panic!("{cases:?}"))["case_id"]
            .as_str()
            .unwrap()
            .to_string();
        (show(&db, &id), db.parent().unwrap().join("runs").join(&id).join("results.h5"))
    };
    let (large, large_results) = case("large");
    assert_eq!((large["state"].as_str(), large["crashes"].as_i64()), (Some("failed"), Some(0)), "{large}");
    let reason = large["reason"].as_str().unwrap_or_default();
    let file = large_results.display().to_string();
    assert_eq!(reason, format!("cannot write {file}: File too large (os error 27)"), "one line naming the file");
    assert!(stderr.lines().any(|l| l.contains(&file) && l.contains("File too large")), "{stderr}");
    // The worker went on, and what the other cases wrote is whole.
    for (label, end) in [("first", 0.02), ("last", 0.03)] {
        let (c, results) = case(label);
        assert_eq!(c["state"], "done", "{c}");
        let t = hdf5::File::open(&results).unwrap().dataset("series/t").unwrap().read_raw::<f64>().unwrap();
        assert!(t.last().is_some_and(|&t| t >= end - 1e-9), "{label}: {t:?}");
    }
}
