//! Folding on the submitting side: what the tasks wrote to their case
//! directories and what the scheduler says, into the database. Run by
//! `mpsdf status`, `show` and `report` (and `slurm submit`, so a lost case is
//! queued again before it would be skipped). Idempotent: a second fold with
//! nothing new changes nothing but the check time.

use std::path::Path;

use super::files::{read_reports, Ended, Reports};
use super::scheduler::{self, TaskState};
use super::SlurmError;
use crate::queue::slurm::SlurmJob;
use crate::queue::{CaseRow, Finish, Queue};

/// What to do with one SLURM case.
#[derive(Clone, Debug, PartialEq)]
pub enum Decision {
    /// The task reported an end: record it.
    Ended(Ended),
    /// Still the scheduler's: record progress and starts.
    Running { starts: i64, started_at: Option<f64>, progress: Option<(f64, i64)> },
    /// The job is over but the task never reported an end (SIGKILL, node
    /// lost, cancelled outside mpsdf): the case goes back to the queue.
    Lost(String),
}

/// Seconds after a task wrote "requeued" during which a final-looking
/// state is not trusted: the scheduler may show the old run's end before
/// the requeued one is pending.
const REQUEUE_GRACE_SECS: f64 = 120.0;

/// The pure decision for one task, from its files and the scheduler's state
/// (None: the scheduler could not be asked).
pub fn decide(job: &str, reports: &Reports, state: Option<&TaskState>, now: f64) -> Decision {
    // A task stopped by SIGTERM alone reports `queued`; when SLURM requeues
    // the job itself (node failure, preemption with requeue) it starts the
    // task again, which removes that file: so `queued` waits for a final
    // scheduler state.
    match &reports.ended {
        Some(e) if e.outcome != "queued" || state.is_some_and(TaskState::is_final) => {
            return Decision::Ended(e.clone())
        }
        _ => {}
    }
    let starts = reports.started.as_ref().map_or(0, |s| i64::from(s.restart_count) + 1);
    let started_at = reports.started.as_ref().map(|s| s.at);
    let progress = reports.progress.as_ref().map(|p| (p.sim_time, p.steps as i64));
    let just_requeued = reports
        .progress
        .as_ref()
        .is_some_and(|p| p.stopped.as_deref() == Some("requeued") && now - p.at < REQUEUE_GRACE_SECS);
    match state {
        Some(s) if s.is_final() && !just_requeued => Decision::Lost(format!(
            "SLURM job {job} is {} but its task reported no end (killed, or its node lost); back in the queue",
            s.name()
        )),
        _ => Decision::Running { starts, started_at, progress },
    }
}

/// How many cases a fold moved.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FoldReport {
    pub running: usize,
    pub ended: usize,
    pub lost: usize,
}

fn finish_end(outcome: &str) -> crate::queue::state::End {
    use crate::queue::state::End;
    match outcome {
        "done" => End::Done,
        "diverged" => End::Diverged,
        "cancelled" => End::Cancelled,
        // Stopped after a checkpoint: back in the queue.
        "queued" => End::Interrupted,
        _ => End::Failed,
    }
}

/// Folds every case SLURM holds. The scheduler is asked only when there is
/// such a case; when it cannot be asked, ended files are still recorded and
/// nothing is concluded about the rest (the error is returned after).
pub fn fold(queue: &Queue) -> Result<FoldReport, SlurmError> {
    let held = queue.slurm_running()?;
    let mut report = FoldReport::default();
    if held.is_empty() {
        return Ok(report);
    }
    let tasks: Vec<String> = held.iter().map(|(_, j)| j.job.clone()).collect();
    let since = held.iter().map(|(_, j)| j.submitted_at).fold(f64::INFINITY, f64::min);
    let (states, scheduler_error) = match scheduler::task_states(&tasks, since) {
        Ok(s) => (Some(s), None),
        Err(e) => (None, Some(e)),
    };
    let now = crate::queue::db::now();
    for (case, job) in &held {
        let reports = read_reports(&case.out_dir, &job.job);
        let state = states.as_ref().and_then(|s| s.get(&job.job));
        let state_name = state.map_or(job.scheduler_state.as_str(), |s| s.name()).to_string();
        match decide(&job.job, &reports, state, now) {
            Decision::Running { starts, started_at, progress } => {
                queue.slurm_progress(job, starts, started_at, progress, &state_name)?;
                report.running += 1;
            }
            Decision::Ended(e) => {
                let starts = i64::from(e.restart_count) + 1;
                let started_at = reports.started.as_ref().map(|s| s.at);
                let Some(row) =
                    queue.slurm_progress(job, starts, started_at, Some((e.sim_time, e.steps as i64)), &state_name)?
                else {
                    continue;
                };
                if record_end(queue, &row, job, &e)? {
                    report.ended += 1;
                }
            }
            Decision::Lost(detail) => {
                if queue.slurm_lost(job, &detail)?.is_some() {
                    // Make sure a job that only looks gone cannot start the case later.
                    let _ = scheduler::cancel(std::slice::from_ref(&job.job));
                    report.lost += 1;
                }
            }
        }
    }
    match scheduler_error {
        Some(e) => Err(e),
        None => Ok(report),
    }
}

fn record_end(queue: &Queue, row: &CaseRow, job: &SlurmJob, e: &Ended) -> Result<bool, SlurmError> {
    let f = Finish {
        end: finish_end(&e.outcome),
        reason: e.reason.clone(),
        sim_time: e.sim_time,
        steps: e.steps as i64,
        wall_seconds: e.wall_seconds,
    };
    if !queue.slurm_finish(row, job, &f)? {
        return Ok(false);
    }
    if !e.metrics.is_empty() || !e.metric_texts.is_empty() {
        let values: Vec<(String, f64)> = e.metrics.iter().map(|(k, v)| (k.clone(), v.unwrap_or(f64::NAN))).collect();
        queue.set_metrics(row.row, "run", &values, &e.metric_texts)?;
    }
    Ok(true)
}

/// Removes the task files of earlier submissions from a case directory;
/// called by submit before it hands the case out again (it is not running).
pub fn clear_old_reports(case_dir: &Path) {
    let _ = std::fs::remove_dir_all(case_dir.join("slurm"));
}

#[cfg(test)]
mod tests {
    use super::super::files::{Progress, Started, FORMAT};
    use super::*;

    fn started(restart: u32) -> Started {
        Started { format: FORMAT, job: "9_0".into(), restart_count: restart, host: "h".into(), pid: 1, at: 0.0 }
    }

    #[test]
    fn an_end_wins_a_final_state_without_one_is_lost_and_requeue_states_are_not_final() {
        let none = Reports::default();
        let running = TaskState::Known("RUNNING".into());
        assert_eq!(
            decide("9_0", &none, Some(&running), 0.0),
            Decision::Running { starts: 0, started_at: None, progress: None }
        );
        let r = Reports { started: Some(started(2)), ..Default::default() };
        assert_eq!(
            decide("9_0", &r, Some(&TaskState::Known("PENDING".into())), 0.0),
            Decision::Running { starts: 3, started_at: Some(0.0), progress: None }
        );
        for s in ["PREEMPTED", "REQUEUED"] {
            assert!(
                matches!(decide("9_0", &r, Some(&TaskState::Known(s.into())), 0.0), Decision::Running { .. }),
                "{s}"
            );
        }
        assert!(matches!(decide("9_0", &r, Some(&TaskState::Gone), 0.0), Decision::Lost(_)));
        assert!(
            matches!(decide("9_0", &r, Some(&TaskState::Known("FAILED".into())), 0.0), Decision::Lost(d) if d.contains("9_0 is FAILED"))
        );
        assert!(
            matches!(decide("9_0", &r, None, 0.0), Decision::Running { .. }),
            "no answer from the scheduler concludes nothing"
        );

        let requeued = Progress {
            format: FORMAT,
            job: "9_0".into(),
            restart_count: 2,
            at: 100.0,
            sim_time: 0.1,
            steps: 5,
            stopped: Some("requeued".into()),
        };
        let r = Reports { started: Some(started(2)), progress: Some(requeued), ended: None };
        let completed = TaskState::Known("COMPLETED".into());
        assert!(
            matches!(decide("9_0", &r, Some(&completed), 150.0), Decision::Running { progress: Some((t, 5)), .. } if t == 0.1)
        );
        assert!(matches!(decide("9_0", &r, Some(&completed), 100.0 + REQUEUE_GRACE_SECS + 1.0), Decision::Lost(_)));

        let ended = Ended {
            format: FORMAT,
            job: "9_0".into(),
            restart_count: 0,
            at: 1.0,
            outcome: "done".into(),
            reason: None,
            sim_time: 0.2,
            steps: 9,
            wall_seconds: 1.0,
            metrics: vec![],
            metric_texts: vec![],
        };
        let r = Reports { ended: Some(ended.clone()), ..Default::default() };
        assert_eq!(decide("9_0", &r, Some(&TaskState::Gone), 0.0), Decision::Ended(ended.clone()));
        assert_eq!(decide("9_0", &r, Some(&running), 0.0), Decision::Ended(ended.clone()));

        // Stopped by SIGTERM: final only once the scheduler will not start it again.
        let stopped = Ended { outcome: "queued".into(), ..ended };
        let r = Reports { ended: Some(stopped.clone()), ..Default::default() };
        assert!(matches!(decide("9_0", &r, Some(&TaskState::Known("PENDING".into())), 0.0), Decision::Running { .. }));
        assert!(matches!(decide("9_0", &r, None, 0.0), Decision::Running { .. }));
        assert_eq!(decide("9_0", &r, Some(&TaskState::Known("CANCELLED".into())), 0.0), Decision::Ended(stopped));
    }
}
