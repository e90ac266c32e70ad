//! `mpsdf run SCENE --out DIR`: one case, progress bar, `DIR/results.h5`,
//! checkpoints in `DIR/checkpoints/`. Running the same command again resumes
//! from the newest valid checkpoint (or says the run has already ended).

use std::path::PathBuf;

use clap::Args;

use super::progress::CaseBar;
use super::signals::{self, EXIT_INTERRUPTED};
use super::{check_threads, invalid, load_scene, with_threads, CheckpointArgs, SolverArgs, EXIT_DIVERGED};
use crate::engine::job::{self, Executed, Job};
use crate::engine::{Control, Outcome};

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Scene file (TOML), or the name of a built-in scene (still-water, dam-break, uniform-flow-rigid-18).
    scene: String,
    /// Output directory; results go to DIR/results.h5, checkpoints to DIR/checkpoints/.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    solver: SolverArgs,
    #[command(flatten)]
    checkpoint: CheckpointArgs,
    /// Print a JSON summary on stdout instead of a text line.
    #[arg(long)]
    json: bool,
}

/// Test hook (tests/it/resume.rs): `MPSDF_TEST_KILL_AT_STEP=N` makes the run
/// SIGKILL itself at the first sample at or after step N, after that
/// sample was written and before that step's checkpoint: a kill at a step
/// count rather than at a wall-clock offset, so the test does not depend on
/// the machine's speed.
fn kill_hook() -> anyhow::Result<Option<u64>> {
    match std::env::var("MPSDF_TEST_KILL_AT_STEP") {
        Err(_) => Ok(None),
        Ok(v) => v
            .parse()
            .map(Some)
            .map_err(|_| invalid(format!("MPSDF_TEST_KILL_AT_STEP must be a step count (got {v:?})"))),
    }
}

pub fn run(a: RunArgs) -> anyhow::Result<u8> {
    // Validate everything before touching the output directory.
    let case = load_scene(&a.scene, &a.solver.set)?;
    case.check_size(a.checkpoint.force).map_err(|e| invalid(e.to_string()))?;
    check_threads("--threads", a.solver.threads, a.checkpoint.force)?;
    let policy = a.checkpoint.policy(&Default::default())?;
    let kill_at = kill_hook()?;
    let control = Control::default();
    signals::install(&control)?;
    let search = a.solver.neighbor_search.into();
    let job = Job {
        case: &case,
        case_id: crate::campaign::case_id(&case.file),
        params: crate::campaign::canonical_params(&case.file).to_string(),
        dir: a.out.clone(),
        policy,
        search,
        threads: a.solver.threads,
        force: a.checkpoint.force,
        fresh: a.checkpoint.fresh,
        control,
    };
    let mut bar = CaseBar::new(None, &case.file.scene.name, case.file.solver.end_time);
    let (executed, threads) = with_threads(a.solver.threads, || {
        let job = Job { threads: rayon::current_num_threads(), ..job.clone() };
        job::execute(&job, &mut |p| {
            if kill_at.is_some_and(|n| p.steps >= n) {
                // SAFETY: kill(2) on this process; nothing is borrowed.
                unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
            }
            bar.update(p)
        })
    })?;
    bar.finish();
    let path = job::results_path(&a.out);
    let executed = executed.map_err(|e| match e {
        // A refused resume is the user's call to make, not a crash.
        e @ crate::engine::EngineError::Mismatch { .. } => super::invalid(e.to_string()),
        e => e.into(),
    })?;
    let summary = match executed {
        Executed::AlreadyEnded { results, step, time, end } => {
            if a.json {
                println!(
                    "{}",
                    serde_json::json!({ "status": "already-ended", "end": end, "results": results, "steps": step, "time": time })
                );
            } else {
                println!(
                    "already ended ({end}) at step {step}, t = {time:.6} s -> {}; pass --fresh to run again",
                    results.display()
                );
            }
            return Ok(0);
        }
        Executed::Ran(s) => s,
    };
    let (status, message) = match &summary.outcome {
        Outcome::Completed => ("completed", String::new()),
        Outcome::Diverged(d) => ("diverged", d.to_string()),
        Outcome::DivergedCell(d) => ("diverged", d.to_string()),
        Outcome::Stopped(_) => ("interrupted", "stopped by a signal; run the same command again to resume".to_string()),
    };
    // Figures of merit; a failure here must not cost the run its results.
    let metrics = match summary.outcome {
        Outcome::Stopped(_) => None,
        _ => crate::metrics::measure_file(&case, &path).map_err(|e| tracing::warn!("metrics not written: {e}")).ok(),
    };
    let checkpoint_bytes: u64 = summary.checkpoints.iter().map(|c| c.bytes).sum();
    let checkpoint_secs: f64 = summary.checkpoints.iter().map(|c| c.seconds).sum();
    if a.json {
        let v = serde_json::json!({
            "status": status,
            "message": message,
            "case_id": job.case_id,
            "results": path,
            "steps": summary.steps,
            "time": summary.time,
            "samples": summary.samples,
            "wall_seconds": summary.wall_seconds,
            "total_wall_seconds": summary.total_wall_seconds,
            "resumed_from_step": summary.resumed_from,
            "checkpoints_written": summary.checkpoints.len(),
            "checkpoint_bytes": checkpoint_bytes,
            "checkpoint_seconds": checkpoint_secs,
            "threads": threads,
            "neighbor_search": search.name(),
            "verdict": metrics.as_ref().map(|m| &m.verdict),
            "errors": metrics.as_ref().map(|m| &m.errors),
        });
        println!("{v}");
    } else {
        let resumed = summary.resumed_from.map(|s| format!(" (resumed from step {s})")).unwrap_or_default();
        println!(
            "{status}: {} steps to t = {:.6} s in {:.1} s wall{resumed} ({} samples, {} checkpoints) -> {}",
            summary.steps,
            summary.time,
            summary.wall_seconds,
            summary.samples,
            summary.checkpoints.len(),
            path.display()
        );
        if let Some(m) = &metrics {
            println!("{}", crate::metrics::summary_line(m));
        }
    }
    match summary.outcome {
        Outcome::Completed => Ok(0),
        Outcome::Stopped(_) => {
            eprintln!(
                "interrupted at step {}, t = {:.6} s: checkpoint written; run the same command to resume",
                summary.steps, summary.time
            );
            Ok(EXIT_INTERRUPTED)
        }
        Outcome::Diverged(d) => {
            eprintln!("error: {d}; output so far kept in {}", path.display());
            Ok(EXIT_DIVERGED)
        }
        Outcome::DivergedCell(d) => {
            eprintln!("error: {d}; output so far kept in {}", path.display());
            Ok(EXIT_DIVERGED)
        }
    }
}
