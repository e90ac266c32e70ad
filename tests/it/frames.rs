//! Particle frames (`solver.snapshot_interval`, `DIR/frames.h5`) and
//! `mpsdf snapshot`: the frame times and layout from the real binary, the
//! snapshot command's list, nearest-time pick and errors, and a job that
//! loses its lease after a checkpoint and is run again ends with the frames
//! of an uninterrupted run, bit for bit.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use mpsdf::checkpoint::policy::CheckpointPolicy;
use mpsdf::engine::job::{self, Executed, Job};
use mpsdf::engine::{Control, Outcome, StopReason};
use mpsdf::output::frames::{frame_times, read_frame};
use mpsdf::scene::Case;
use tempfile::TempDir;

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns").join("dam-break.toml")
}

fn mpsdf() -> Command {
    let mut c = Command::cargo_bin("mpsdf").expect("the mpsdf binary is built");
    c.env_remove("MPSDF_LOG").env("NO_COLOR", "1");
    c
}

fn text(o: &[u8]) -> String {
    String::from_utf8_lossy(o).into_owned()
}

/// The coarse, short dam break of the cli tests, plus `extra`.
fn run(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut c = mpsdf();
    c.arg("run").arg(scene()).arg("--out").arg(out).args(["--threads", "2"]);
    for s in ["scene.spacing=0.0146", "solver.end_time=0.01"].iter().chain(extra) {
        c.args(["--set", s]);
    }
    c.output().expect("mpsdf runs")
}

#[test]
fn a_run_writes_frames_at_the_interval_and_snapshot_lists_and_draws_them() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    let o = run(&out, &["solver.snapshot_interval=0.0025"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let frames = out.join("frames.h5");
    let times = frame_times(&frames).unwrap();
    assert_eq!(times.len(), 5, "t = 0, 0.0025, …, 0.01: {times:?}");
    for (k, t) in times.iter().enumerate() {
        let at = k as f64 * 0.0025;
        assert!(*t >= at - 1e-12 && *t < at + 1e-3, "frame {k} at {t} s");
    }

    // Layout: /frames/000003 with units on every dataset, time and step attributes.
    let f = hdf5::File::open(&frames).unwrap();
    let g = f.group("frames/000003").unwrap();
    for (name, units) in [("x", "m"), ("y", "m"), ("vx", "m/s"), ("vy", "m/s"), ("c", "1"), ("id", "1")] {
        let u: hdf5::types::VarLenUnicode = g.dataset(name).unwrap().attr("units").unwrap().read_scalar().unwrap();
        assert_eq!(u.as_str(), units, "{name}");
    }
    assert!(g.dataset("kind").unwrap().attr("units").is_ok());
    assert_eq!(g.attr("time").unwrap().read_scalar::<f64>().unwrap(), times[3]);
    let frame = read_frame(&frames, 3).unwrap();
    assert!(frame.step > 0 && frame.len() > 100 && frame.id.len() == frame.len() && frame.kind.len() == frame.len());
    // The final frame is the final state (same step, same particles).
    let last = read_frame(&frames, 4).unwrap();
    let results = hdf5::File::open(out.join("results.h5")).unwrap();
    let final_x: Vec<f64> = results.dataset("particles/final/x").unwrap().read_raw().unwrap();
    assert_eq!(last.x, final_x, "the last frame is at the end step");

    // --list
    let o = mpsdf().args(["snapshot"]).arg(out.join("results.h5")).arg("--list").output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let listed = text(&o.stdout);
    assert_eq!(listed.lines().count(), 6, "{listed}");
    assert!(listed.lines().nth(1).unwrap().starts_with("0\t0"), "{listed}");

    // --time: the nearest frame, said on stdout; the directory works as the target too.
    let png = dir.path().join("c.png");
    let o = mpsdf().arg("snapshot").arg(&out).args(["--time", "0.0049"]).arg("--out").arg(&png).output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("frame 2 at t = "), "{}", text(&o.stdout));
    assert!(png.is_file());
    let png = dir.path().join("u.png");
    let o = mpsdf()
        .arg("snapshot")
        .arg(&frames)
        .args(["--time", "1", "--color", "speed"])
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("frame 4 at t = ") && text(&o.stdout).contains("speed"), "{}", text(&o.stdout));
    assert!(png.is_file());

    // --time is required without --list.
    let o = mpsdf().arg("snapshot").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn without_snapshot_interval_there_are_no_frames_and_snapshot_says_how_to_get_them() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("run");
    // A stale frames file from an earlier run of another case goes on a fresh start.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("frames.h5"), b"stale").unwrap();
    let o = run(&out, &[]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(!out.join("frames.h5").exists(), "frames are off by default");
    let o = mpsdf().arg("snapshot").arg(out.join("results.h5")).args(["--time", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = text(&o.stderr);
    assert!(e.contains("frames.h5") && e.contains("set solver.snapshot_interval"), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
}

fn job<'a>(case: &'a Case, dir: &Path, control: Control) -> Job<'a> {
    Job {
        case,
        case_id: mpsdf::campaign::case_id(&case.file),
        params: mpsdf::campaign::canonical_params(&case.file).to_string(),
        dir: dir.to_path_buf(),
        policy: CheckpointPolicy { every_steps: 23, every_secs: 0.0, ..Default::default() },
        search: Default::default(),
        threads: 1,
        force: false,
        fresh: false,
        control,
    }
}

/// Every frame's time, step and data, as bits.
fn frame_bits(path: &Path) -> Vec<Vec<u64>> {
    (0..frame_times(path).unwrap().len())
        .map(|k| {
            let f = read_frame(path, k).unwrap();
            let mut b = vec![f.time.to_bits(), f.step];
            for v in [&f.x, &f.y, &f.vx, &f.vy, &f.c] {
                b.extend(v.iter().map(|x| x.to_bits()));
            }
            b.extend(f.id.iter().copied());
            b.extend(f.kind.iter().map(|k| k.code() as u64));
            b
        })
        .collect()
}

#[test]
fn a_job_stopped_after_a_checkpoint_and_run_again_has_the_frames_of_an_uninterrupted_run() {
    let sets: Vec<(String, String)> =
        [("scene.spacing", "0.0146"), ("solver.end_time", "0.05"), ("solver.snapshot_interval", "0.0125")]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
    let case = Case::load(&scene(), &sets).unwrap();
    let dir = TempDir::new().unwrap();

    let straight = dir.path().join("straight");
    let done = job::execute(&job(&case, &straight, Control::default()), &mut |_| {}).unwrap();
    assert!(matches!(done, Executed::Ran(ref s) if s.outcome == Outcome::Completed));
    let reference = frame_bits(&straight.join("frames.h5"));
    assert_eq!(reference.len(), 5);

    // Lose the lease at the sample of t = 0.025 s: frame 2 is written in that
    // step, after the last checkpoint, and no checkpoint follows.
    let stopped = dir.path().join("stopped");
    let control = Control::default();
    let mut samples = 0;
    let first = job::execute(&job(&case, &stopped, control.clone()), &mut |_| {
        samples += 1;
        if samples == 5 {
            control.request(StopReason::LeaseLost);
        }
    })
    .unwrap();
    assert!(matches!(first, Executed::Ran(ref s) if s.outcome == Outcome::Stopped(StopReason::LeaseLost)));
    let partial = frame_bits(&stopped.join("frames.h5"));
    assert_eq!(partial.len(), 3, "frames at 0, 0.0125 and 0.025 s");

    let again = job::execute(&job(&case, &stopped, Control::default()), &mut |_| {}).unwrap();
    assert!(
        matches!(again, Executed::Ran(ref s) if s.resumed_from.is_some_and(|step| step < partial[2][1])),
        "resumed before frame 2's step"
    );
    let resumed = frame_bits(&stopped.join("frames.h5"));
    assert_eq!(resumed.len(), reference.len());
    for (k, (a, b)) in resumed.iter().zip(&reference).enumerate() {
        assert!(a == b, "frame {k} differs from the uninterrupted run");
    }
}
