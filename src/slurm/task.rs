//! The array task (`mpsdf slurm task`, exec'ed by the job script): finds
//! its case in the map file, runs it through the same
//! `engine::job::execute` as a local worker (the case directory, its
//! checkpoints and its lock), and reports through files. On SIGUSR1 (the
//! warning before the time limit) the run checkpoints at the next step; the
//! task then asks SLURM to requeue it (`scontrol requeue`) and exits 0, and
//! the requeued start resumes from that checkpoint. On SIGTERM alone
//! (scancel, the limit reached without a warning, preemption) it checkpoints
//! and reports `queued` without requeueing: scontrol accepts a requeue of a
//! job that is being cancelled, which would undo the cancel (seen here).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::files::{self, Ended, Started, TaskSpec, FORMAT};
use super::scheduler;
use super::SlurmError;
use crate::engine::job::{self, Executed, Job};
use crate::engine::{Control, Outcome, Progress, StopReason};
use crate::scene::Case;
use crate::sim::neighbors::SearchMethod;

/// Seconds between progress files.
const PROGRESS_SECS: f64 = 5.0;

/// What SLURM tells the task through its environment.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskEnv {
    pub array_job: String,
    pub index: usize,
    /// `SLURM_RESTART_COUNT` (0 on the first start).
    pub restart_count: u32,
    /// Solver threads: `SLURM_CPUS_PER_TASK`, else 1.
    pub threads: usize,
    /// Test hook (tests/it/slurm.rs), `MPSDF_TEST_HOLD_FILE`: on its first
    /// start the task waits at each sample after step 0 while this file
    /// exists (progress written, signals still answered), so a test signals
    /// or kills a task that is certainly running, however fast the machine.
    pub hold: Option<PathBuf>,
}

impl TaskEnv {
    /// Reads the `SLURM_*` variables; names the missing or malformed one.
    pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<TaskEnv, SlurmError> {
        let need = |name: &str| {
            get(name).ok_or_else(|| SlurmError::Task {
                message: format!("{name} is not set: `mpsdf slurm task` runs inside a SLURM array job"),
            })
        };
        let number = |name: &str, v: String| {
            v.trim().parse::<u64>().map_err(|_| SlurmError::Task { message: format!("{name} = `{v}` is not a number") })
        };
        let array_job = need("SLURM_ARRAY_JOB_ID")?;
        number("SLURM_ARRAY_JOB_ID", array_job.clone())?;
        let index = number("SLURM_ARRAY_TASK_ID", need("SLURM_ARRAY_TASK_ID")?)? as usize;
        let restart_count = match get("SLURM_RESTART_COUNT") {
            Some(v) => number("SLURM_RESTART_COUNT", v)? as u32,
            None => 0,
        };
        let threads = match get("SLURM_CPUS_PER_TASK") {
            Some(v) => number("SLURM_CPUS_PER_TASK", v)?.max(1) as usize,
            None => 1,
        };
        let hold = get("MPSDF_TEST_HOLD_FILE").filter(|v| !v.is_empty()).map(PathBuf::from);
        Ok(TaskEnv { array_job: array_job.trim().to_string(), index, restart_count, threads, hold })
    }

    /// `<array job>_<index>`, as scontrol and squeue name the task.
    pub fn job(&self) -> String {
        format!("{}_{}", self.array_job, self.index)
    }
}

/// How the task ended.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskExit {
    /// The case ended (the outcome written to `ended.json`).
    Ended(String),
    /// Checkpointed and requeued: SLURM starts it again.
    Requeued,
}

fn task_err(message: String) -> SlurmError {
    SlurmError::Task { message }
}

/// Runs the task of `env` from the map file `map`. `warned` is set by
/// SIGUSR1: a stop then requeues the task.
pub fn run(
    map: &Path,
    max_requeues: u32,
    env: &TaskEnv,
    control: &Control,
    warned: &AtomicBool,
) -> Result<TaskExit, SlurmError> {
    let map_text = std::fs::read_to_string(map).map_err(|e| task_err(format!("map file {}: {e}", map.display())))?;
    let (case_id, dir) = super::script::lookup_map(&map_text, env.index)
        .ok_or_else(|| task_err(format!("map file {}: no line for array index {}", map.display(), env.index)))?;
    let job_name = env.job();
    let spec_path = files::spec_path(&dir);
    let spec: TaskSpec = files::read(&spec_path)
        .map_err(task_err)?
        .ok_or_else(|| task_err(format!("{} is missing", spec_path.display())))?;
    let end = |outcome: &str,
               reason: Option<String>,
               sim_time: f64,
               steps: u64,
               wall: f64,
               metrics: Option<crate::metrics::Metrics>|
     -> Result<TaskExit, SlurmError> {
        let (values, texts) = metrics.map(|m| (m.values(), m.texts())).unwrap_or_default();
        let e = Ended {
            format: FORMAT,
            job: job_name.clone(),
            restart_count: env.restart_count,
            at: crate::queue::db::now(),
            outcome: outcome.into(),
            reason,
            sim_time,
            steps,
            wall_seconds: wall,
            metrics: values.into_iter().map(|(k, v)| (k, v.is_finite().then_some(v))).collect(),
            metric_texts: texts,
        };
        let path = files::ended_path(&dir, &job_name);
        files::write_atomic(&path, &e).map_err(|e| task_err(format!("{}: {e}", path.display())))?;
        Ok(TaskExit::Ended(outcome.into()))
    };
    if spec.case_id != case_id {
        return end(
            "failed",
            Some(format!("{} is case {}, the map says {case_id}", spec_path.display(), spec.case_id)),
            0.0,
            0,
            0.0,
            None,
        );
    }
    let case = match Case::from_text(&spec.scene_text, &spec.scene_path, &spec.overrides) {
        Ok(c) => c,
        Err(e) => return end("failed", Some(format!("scene no longer resolves: {e}")), 0.0, 0, 0.0, None),
    };
    let id = crate::campaign::case_id(&case.file);
    if id != case_id {
        return end(
            "failed",
            Some(format!(
                "the parameters now resolve to case id {id} (program defaults changed?); resubmit the manifest"
            )),
            0.0,
            0,
            0.0,
            None,
        );
    }
    // The same lock as a local worker's: nothing runs the case twice at once.
    let _lock = match crate::queue::worker::lock_case_dir(&dir, control) {
        Ok(Some(f)) => f,
        Ok(None) => return stopped(&dir, &job_name, env, max_requeues, warned, 0.0, 0, &end),
        Err(e) => return end("failed", Some(format!("cannot lock {}: {e}", dir.display())), 0.0, 0, 0.0, None),
    };
    let host =
        std::fs::read_to_string("/etc/hostname").map(|s| s.trim().to_string()).unwrap_or_else(|_| "localhost".into());
    let started = Started {
        format: FORMAT,
        job: job_name.clone(),
        restart_count: env.restart_count,
        host,
        pid: std::process::id(),
        at: crate::queue::db::now(),
    };
    let started_path = files::started_path(&dir, &job_name);
    // A start after SLURM requeued the job itself (node failure, preemption)
    // supersedes what the stopped run reported.
    let _ = std::fs::remove_file(files::ended_path(&dir, &job_name));
    files::write_atomic(&started_path, &started).map_err(|e| task_err(format!("{}: {e}", started_path.display())))?;

    let job = Job {
        case: &case,
        case_id: case_id.clone(),
        params: crate::campaign::canonical_params(&case.file).to_string(),
        dir: dir.clone(),
        policy: spec.checkpoint.clone(),
        search: SearchMethod::Cells,
        threads: env.threads,
        force: false,
        fresh: false,
        control: control.clone(),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(env.threads)
        .build()
        .map_err(|e| task_err(format!("thread pool: {e}")))?;
    let mut last = Instant::now();
    let mut reached = (0.0, 0u64);
    let mut progress = |p: Progress| {
        reached = (p.time, p.steps);
        if last.elapsed().as_secs_f64() >= PROGRESS_SECS {
            last = Instant::now();
            write_progress(&dir, &job_name, env.restart_count, p.time, p.steps, None);
        }
        if let Some(hold) = env.hold.as_ref().filter(|h| env.restart_count == 0 && p.steps > 0 && h.exists()) {
            write_progress(&dir, &job_name, env.restart_count, p.time, p.steps, None);
            while hold.exists() && control.requested().is_none() {
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
        }
    };
    let result = pool.install(|| job::execute(&job, &mut progress));
    let results = job::results_path(&dir);
    let measure = || {
        crate::metrics::measure_file(&case, &results)
            .map_err(|e| tracing::warn!("case {case_id}: metrics not measured: {e}"))
            .ok()
    };
    match result {
        Err(e) => end("failed", Some(e.to_string()), reached.0, reached.1, 0.0, None),
        Ok(Executed::AlreadyEnded { step, time, end: how, .. }) => {
            let outcome = if how == "completed" { "done" } else { "diverged" };
            end(outcome, (outcome != "done").then_some(how), time, step, 0.0, measure())
        }
        Ok(Executed::Ran(s)) => match &s.outcome {
            Outcome::Completed => end("done", None, s.time, s.steps, s.total_wall_seconds, measure()),
            Outcome::Diverged(d) => {
                end("diverged", Some(d.to_string()), s.time, s.steps, s.total_wall_seconds, measure())
            }
            Outcome::DivergedCell(d) => {
                end("diverged", Some(d.to_string()), s.time, s.steps, s.total_wall_seconds, measure())
            }
            Outcome::Stopped(StopReason::Interrupt) => {
                stopped(&dir, &job_name, env, max_requeues, warned, s.time, s.steps, &end)
            }
            Outcome::Stopped(other) => end(
                "queued",
                Some(format!("stopped ({other:?}) at t = {:.6} s; checkpoint written", s.time)),
                s.time,
                s.steps,
                s.total_wall_seconds,
                None,
            ),
        },
    }
}

type EndFn<'a> =
    dyn Fn(&str, Option<String>, f64, u64, f64, Option<crate::metrics::Metrics>) -> Result<TaskExit, SlurmError> + 'a;

/// After a signal. SIGTERM alone: report `queued` (checkpoint written).
/// SIGUSR1: requeue (progress file first, so the fold knows), unless the
/// cap is reached or scontrol refuses.
#[allow(clippy::too_many_arguments)]
fn stopped(
    dir: &Path,
    job: &str,
    env: &TaskEnv,
    max_requeues: u32,
    warned: &AtomicBool,
    time: f64,
    steps: u64,
    end: &EndFn,
) -> Result<TaskExit, SlurmError> {
    if !warned.load(Ordering::SeqCst) {
        let reason = format!(
            "SIGTERM (scancel, preemption or the time limit) at t = {time:.6} s; checkpoint written, not requeued"
        );
        return end("queued", Some(reason), time, steps, 0.0, None);
    }
    if env.restart_count >= max_requeues {
        let reason =
            format!("signalled after {} requeues (the cap, --max-requeues); checkpoint at t = {time:.6} s kept: mpsdf retry, then resubmit", env.restart_count);
        return end("failed", Some(reason), time, steps, 0.0, None);
    }
    write_progress(dir, job, env.restart_count, time, steps, Some("requeued"));
    match scheduler::requeue(job) {
        Ok(()) => Ok(TaskExit::Requeued),
        Err(e) => end(
            "queued",
            Some(format!("signalled at t = {time:.6} s, checkpoint written; not requeued: {e}")),
            time,
            steps,
            0.0,
            None,
        ),
    }
}

fn write_progress(dir: &Path, job: &str, restart_count: u32, time: f64, steps: u64, stopped: Option<&str>) {
    let p = files::Progress {
        format: FORMAT,
        job: job.into(),
        restart_count,
        at: crate::queue::db::now(),
        sim_time: time,
        steps,
        stopped: stopped.map(str::to_string),
    };
    let path: PathBuf = files::progress_path(dir, job);
    // Progress is advisory: a failed write is logged, the run goes on.
    if let Err(e) = files::write_atomic(&path, &p) {
        tracing::warn!("{}: {e}", path.display());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn the_environment_is_read_and_a_missing_variable_is_named() {
        let vars: HashMap<&str, &str> = [
            ("SLURM_ARRAY_JOB_ID", "41"),
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_RESTART_COUNT", "2"),
            ("SLURM_CPUS_PER_TASK", "4"),
        ]
        .into();
        let env = TaskEnv::from_env(|k| vars.get(k).map(|v| v.to_string())).unwrap();
        assert_eq!(env, TaskEnv { array_job: "41".into(), index: 3, restart_count: 2, threads: 4, hold: None });
        assert_eq!(env.job(), "41_3");
        let first = TaskEnv::from_env(|k| vars.get(k).filter(|_| k.contains("ARRAY")).map(|v| v.to_string())).unwrap();
        assert_eq!((first.restart_count, first.threads), (0, 1));
        let err = TaskEnv::from_env(|k| vars.get(k).filter(|_| k != "SLURM_ARRAY_TASK_ID").map(|v| v.to_string()))
            .unwrap_err();
        assert!(err.to_string().contains("SLURM_ARRAY_TASK_ID"), "{err}");
        let bad = TaskEnv::from_env(|k| {
            if k == "SLURM_ARRAY_TASK_ID" {
                Some("x".into())
            } else {
                vars.get(k).map(|v| v.to_string())
            }
        })
        .unwrap_err();
        assert!(bad.to_string().contains("`x`"), "{bad}");
    }
}
