//! The queue's side of SLURM execution (schema 3, table `slurm_jobs`): cases
//! handed to a SLURM array are `running` with worker `slurm:<job>` and no
//! lease, so no local worker claims them and no lease expires; the
//! submitting side (`crate::slurm::fold`) moves them on from what the tasks
//! wrote to their case directories and what the scheduler says. Compute
//! nodes never open this database. Design: schemas/queue.md, schemas/slurm.md.

use rusqlite::{params, OptionalExtension};
use serde::Serialize;

use super::db::{now, write_tx};
use super::{insert_event, CaseRow, Claim, Finish, Queue, QueueError};

/// Worker name of a case reserved by `slurm submit` before sbatch answered.
const SUBMITTING: &str = "slurm:submitting";

/// Worker name of a case run by SLURM array task `job` (`<array job>_<index>`).
pub fn slurm_worker(job: &str) -> String {
    format!("slurm:{job}")
}

/// A case's newest SLURM submission.
#[derive(Clone, Debug, Serialize)]
pub struct SlurmJob {
    #[serde(skip)]
    pub case_row: i64,
    pub case_id: String,
    /// `<array job id>_<array index>`.
    pub job: String,
    pub array_job: String,
    pub array_index: i64,
    /// Directory of the job script, the index map and the logs.
    pub submission_dir: String,
    /// Unix time (s).
    pub submitted_at: f64,
    /// The case's attempts before this submission.
    pub attempts_before: i64,
    /// Starts of the array task seen so far (1 + its `SLURM_RESTART_COUNT`).
    pub starts: i64,
    /// Last state the scheduler reported (`PENDING`, `RUNNING`, …), or
    /// `SUBMITTED` / `GONE`.
    pub scheduler_state: String,
    /// Unix time (s) of the last fold.
    pub checked_at: Option<f64>,
}

impl Queue {
    /// Marks the given queued cases as handed to SLURM (one transaction), so
    /// neither a local worker nor a second submit can take them while sbatch
    /// runs. Returns the rows it reserved, in the order given; cases that are
    /// no longer queued are skipped.
    pub fn reserve_for_slurm(&self, rows: &[i64]) -> Result<Vec<i64>, QueueError> {
        let err = self.err();
        let at = now();
        write_tx(&self.conn, &self.path, |c| {
            let mut out = Vec::new();
            for &row in rows {
                let n = c
                    .execute(
                        "UPDATE cases SET state = 'running', worker = ?1, lease_until = NULL, heartbeat_at = NULL, updated_at = ?2 \
                         WHERE id = ?3 AND state = 'queued' AND cancel_requested = 0",
                        params![SUBMITTING, at, row],
                    )
                    .map_err(&err)?;
                if n == 1 {
                    out.push(row);
                }
            }
            Ok(out)
        })
    }

    /// Puts reserved cases back in the queue (sbatch failed: nothing was submitted).
    pub fn release_slurm_reservation(&self, rows: &[i64]) -> Result<(), QueueError> {
        let err = self.err();
        let at = now();
        write_tx(&self.conn, &self.path, |c| {
            for &row in rows {
                c.execute(
                    "UPDATE cases SET state = 'queued', worker = NULL, updated_at = ?1 WHERE id = ?2 AND worker = ?3",
                    params![at, row, SUBMITTING],
                )
                .map_err(&err)?;
            }
            Ok(())
        })
    }

    /// Records the array job that runs the reserved cases: `entries` is
    /// (case row, array index).
    pub fn record_slurm_submission(
        &self,
        array_job: &str,
        entries: &[(i64, i64)],
        submission_dir: &str,
    ) -> Result<(), QueueError> {
        let err = self.err();
        let at = now();
        write_tx(&self.conn, &self.path, |c| {
            for &(row, index) in entries {
                let job = format!("{array_job}_{index}");
                let attempts: i64 = c
                    .query_row(
                        "UPDATE cases SET worker = ?1, started_at = COALESCE(started_at, ?2), reason = NULL, updated_at = ?2 \
                         WHERE id = ?3 AND worker = ?4 RETURNING attempts",
                        params![slurm_worker(&job), at, row, SUBMITTING],
                        |r| r.get(0),
                    )
                    .map_err(&err)?;
                c.execute(
                    "INSERT OR REPLACE INTO slurm_jobs(case_row, job, array_job, array_index, submission_dir, submitted_at, attempts_before, starts, scheduler_state, checked_at) \
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, 0, 'SUBMITTED', NULL)",
                    params![row, job, array_job, index, submission_dir, at, attempts],
                )
                .map_err(&err)?;
                insert_event(c, &self.path, row, attempts, "slurm-submitted", &format!("job {job}"))?;
            }
            Ok(())
        })
    }

    /// The newest SLURM submission of every case that has one.
    pub fn slurm_jobs(&self) -> Result<Vec<SlurmJob>, QueueError> {
        self.conn
            .prepare(
                "SELECT s.case_row, c.case_id, s.job, s.array_job, s.array_index, s.submission_dir, s.submitted_at, s.attempts_before, \
                 s.starts, s.scheduler_state, s.checked_at FROM slurm_jobs s JOIN cases c ON c.id = s.case_row ORDER BY s.case_row",
            )
            .and_then(|mut s| {
                s.query_map([], |r| {
                    Ok(SlurmJob {
                        case_row: r.get(0)?,
                        case_id: r.get(1)?,
                        job: r.get(2)?,
                        array_job: r.get(3)?,
                        array_index: r.get(4)?,
                        submission_dir: r.get(5)?,
                        submitted_at: r.get(6)?,
                        attempts_before: r.get(7)?,
                        starts: r.get(8)?,
                        scheduler_state: r.get(9)?,
                        checked_at: r.get(10)?,
                    })
                })?
                .collect()
            })
            .map_err(self.err())
    }

    /// Cases SLURM runs now: (row, its job), for cases still `running` under
    /// the job recorded for them.
    pub fn slurm_running(&self) -> Result<Vec<(CaseRow, SlurmJob)>, QueueError> {
        let jobs = self.slurm_jobs()?;
        let mut out = Vec::new();
        for j in jobs {
            let row = self.case_by_row(&self.conn, j.case_row)?;
            if row.state == crate::queue::CaseState::Running
                && row.worker.as_deref() == Some(slurm_worker(&j.job).as_str())
            {
                out.push((row, j));
            }
        }
        Ok(out)
    }

    /// Folds what a task and the scheduler report while the case is not
    /// over: progress, starts seen (the case's attempts are
    /// `attempts_before + starts`), the scheduler state. Fenced by the job;
    /// an event per newly seen start; `started_at` (Unix s) of the newest
    /// start becomes the attempt's start, for the wall clock and the ETA.
    /// Returns the case as updated.
    pub fn slurm_progress(
        &self,
        job: &SlurmJob,
        starts: i64,
        started_at: Option<f64>,
        sim_time: Option<(f64, i64)>,
        scheduler_state: &str,
    ) -> Result<Option<CaseRow>, QueueError> {
        let err = self.err();
        let at = now();
        write_tx(&self.conn, &self.path, |c| {
            let old_starts: Option<i64> = c
                .query_row(
                    "SELECT starts FROM slurm_jobs WHERE case_row = ?1 AND job = ?2",
                    params![job.case_row, job.job],
                    |r| r.get(0),
                )
                .optional()
                .map_err(&err)?;
            let Some(old_starts) = old_starts else {
                return Ok(None);
            };
            let starts = starts.max(old_starts);
            c.execute(
                "UPDATE slurm_jobs SET starts = ?1, scheduler_state = ?2, checked_at = ?3 WHERE case_row = ?4 AND job = ?5",
                params![starts, scheduler_state, at, job.case_row, job.job],
            )
            .map_err(&err)?;
            let worker = slurm_worker(&job.job);
            let attempts = job.attempts_before + starts;
            let n = c
                .execute(
                    "UPDATE cases SET attempts = MAX(attempts, ?1), heartbeat_at = ?2, updated_at = ?2 WHERE id = ?3 AND state = 'running' AND worker = ?4",
                    params![attempts, at, job.case_row, worker],
                )
                .map_err(&err)?;
            if n == 0 {
                return Ok(None);
            }
            if starts > old_starts {
                c.execute(
                    "UPDATE cases SET attempt_started_at = COALESCE(?1, ?2), attempt_sim_time = sim_time WHERE id = ?3",
                    params![started_at, at, job.case_row],
                )
                .map_err(&err)?;
            }
            if let Some((t, steps)) = sim_time {
                c.execute(
                    "UPDATE cases SET sim_time = ?1, steps = ?2 WHERE id = ?3 AND worker = ?4",
                    params![t, steps, job.case_row, worker],
                )
                .map_err(&err)?;
            }
            for k in old_starts..starts {
                let detail =
                    if k == 0 { format!("job {}", job.job) } else { format!("job {}, requeued start {}", job.job, k) };
                insert_event(c, &self.path, job.case_row, job.attempts_before + k + 1, "slurm-started", &detail)?;
            }
            Ok(Some(self.case_by_row(c, job.case_row)?))
        })
    }

    /// Records the end a task reported (fenced by the job, like a worker's
    /// [`Queue::finish`]); false when the case is no longer this job's.
    pub fn slurm_finish(&self, case: &CaseRow, job: &SlurmJob, f: &Finish) -> Result<bool, QueueError> {
        let claim =
            Claim { case: case.clone(), worker: slurm_worker(&job.job), attempt: case.attempts, reclaimed_from: None };
        self.finish(&claim, f)
    }

    /// The job left the scheduler without an ended file (killed, node lost):
    /// back to `queued` like an expired lease (`crashes` + 1), or `failed`
    /// after `max_crashes` lost attempts. Returns the state written, if any.
    pub fn slurm_lost(&self, job: &SlurmJob, detail: &str) -> Result<Option<&'static str>, QueueError> {
        let err = self.err();
        let at = now();
        write_tx(&self.conn, &self.path, |c| {
            let changed: Option<(i64, String)> = c
                .query_row(
                    "UPDATE cases SET state = CASE WHEN crashes + 1 >= max_crashes THEN 'failed' ELSE 'queued' END, crashes = crashes + 1, \
                     reason = ?1, worker = NULL, ended_at = CASE WHEN crashes + 1 >= max_crashes THEN ?2 END, updated_at = ?2 \
                     WHERE id = ?3 AND state = 'running' AND worker = ?4 RETURNING attempts, state",
                    params![detail, at, job.case_row, slurm_worker(&job.job)],
                    |r| Ok((r.get(0)?, r.get(1)?)),
                )
                .optional()
                .map_err(&err)?;
            let Some((attempts, state)) = changed else {
                return Ok(None);
            };
            c.execute(
                "UPDATE slurm_jobs SET scheduler_state = 'GONE', checked_at = ?1 WHERE case_row = ?2",
                params![at, job.case_row],
            )
            .map_err(&err)?;
            let kind = if state == "failed" { "failed" } else { "slurm-lost" };
            insert_event(c, &self.path, job.case_row, attempts, kind, detail)?;
            Ok(Some(if state == "failed" { "failed" } else { "queued" }))
        })
    }

    /// `mpsdf slurm cancel`: the case is `cancelled` once its task was
    /// scancelled (fenced by the job).
    pub fn slurm_cancelled(&self, job: &SlurmJob) -> Result<bool, QueueError> {
        let err = self.err();
        let at = now();
        write_tx(&self.conn, &self.path, |c| {
            let attempts: Option<i64> = c
                .query_row(
                    "UPDATE cases SET state = 'cancelled', reason = ?1, worker = NULL, ended_at = ?2, updated_at = ?2 \
                     WHERE id = ?3 AND state = 'running' AND worker = ?4 RETURNING attempts",
                    params![format!("scancel of SLURM job {}", job.job), at, job.case_row, slurm_worker(&job.job)],
                    |r| r.get(0),
                )
                .optional()
                .map_err(&err)?;
            let Some(attempts) = attempts else {
                return Ok(false);
            };
            c.execute(
                "UPDATE slurm_jobs SET scheduler_state = 'CANCELLED', checked_at = ?1 WHERE case_row = ?2",
                params![at, job.case_row],
            )
            .map_err(&err)?;
            insert_event(c, &self.path, job.case_row, attempts, "cancelled", &format!("scancel {}", job.job))?;
            Ok(true)
        })
    }

    /// Rows of the cases listed by the campaign called `name`.
    pub fn campaign_rows(&self, name: &str) -> Result<Vec<i64>, QueueError> {
        self.conn
            .prepare("SELECT DISTINCT cc.case_row FROM campaign_cases cc JOIN campaigns g ON g.id = cc.campaign_id WHERE g.name = ?1 ORDER BY cc.case_row")
            .and_then(|mut s| s.query_map([name], |r| r.get(0))?.collect())
            .map_err(self.err())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn queue_with(n: usize) -> (tempfile::TempDir, Queue) {
        let dir = tempfile::tempdir().unwrap();
        let q = Queue::open(&dir.path().join("q.db"), true).unwrap();
        q.submit(&super::super::tests::campaign(n)).unwrap();
        (dir, q)
    }

    #[test]
    fn slurm_cases_are_reserved_once_fenced_by_job_and_a_lost_one_is_queued_again() {
        let (_dir, q) = queue_with(2);
        let rows: Vec<i64> = q.cases().unwrap().iter().map(|c| c.row).collect();
        assert_eq!(q.reserve_for_slurm(&rows).unwrap(), rows);
        assert!(q.reserve_for_slurm(&rows).unwrap().is_empty(), "a second submit reserves nothing");
        assert!(q.claim("local", 60.0).unwrap().is_none(), "a local worker cannot take them");
        q.record_slurm_submission("7", &[(rows[0], 0), (rows[1], 1)], "/sub").unwrap();
        let held = q.slurm_running().unwrap();
        assert_eq!(held.iter().map(|(_, j)| j.job.as_str()).collect::<Vec<_>>(), ["7_0", "7_1"]);

        let (case, job) = &held[0];
        q.slurm_progress(job, 2, Some(5.0), Some((0.1, 10)), "RUNNING").unwrap();
        let again = q.slurm_progress(job, 2, Some(5.0), Some((0.1, 10)), "RUNNING").unwrap().unwrap();
        assert_eq!((again.attempts, again.sim_time), (2, 0.1), "two starts, folded twice: still two attempts");
        let started = q.events(case.row).unwrap().iter().filter(|e| e.kind == "slurm-started").count();
        assert_eq!(started, 2);

        assert_eq!(q.slurm_lost(job, "gone").unwrap(), Some("queued"));
        assert_eq!(q.slurm_lost(job, "gone").unwrap(), None, "idempotent");
        let row = q.resolve(&case.case_id).unwrap();
        assert_eq!((row.state.as_str(), row.crashes), ("queued", 1));
        let done = Finish { end: crate::queue::End::Done, reason: None, sim_time: 0.4, steps: 9, wall_seconds: 1.0 };
        assert!(!q.slurm_finish(&row, job, &done).unwrap(), "the old job's end is fenced out");

        let (_, other) = &held[1];
        assert!(q.slurm_cancelled(other).unwrap());
        assert_eq!(q.slurm_jobs().unwrap()[1].scheduler_state, "CANCELLED");
        q.release_slurm_reservation(&rows).unwrap();
        assert_eq!(
            q.resolve(&row.case_id).unwrap().state,
            crate::queue::CaseState::Queued,
            "release touches only reserved cases"
        );
    }
}
