//! `mpsdf slurm submit` and `cancel` as library functions: choose the
//! queued cases, write the script, the index map and each case's task spec,
//! call sbatch, record the job per case; or scancel a campaign's tasks.

use std::path::{Path, PathBuf};

use super::files::{self, TaskSpec, FORMAT};
use super::script::{self, ArrayOptions, ScriptInput};
use super::{scheduler, SlurmError};
use crate::checkpoint::store::Store;
use crate::engine::job::checkpoint_dir;
use crate::queue::{CaseRow, Queue};

/// Bytes a checkpoint takes per particle, for the signal lead when no
/// checkpoint exists yet: nine 8-byte fields, uncompressed (an upper bound).
const CHECKPOINT_BYTES_PER_PARTICLE: u64 = 80;
/// Cases built to estimate the checkpoint size when none was written yet.
const CASES_SIZED: usize = 8;

/// What a submission did (or, with `--dry-run`, would do).
#[derive(Clone, Debug, serde::Serialize)]
pub struct Submission {
    /// The array job id; None for a dry run or when no case was queued.
    pub array_job: Option<String>,
    /// (case id, label), in array index order.
    pub cases: Vec<(String, String)>,
    /// Directory of the script, the map and the logs.
    pub dir: PathBuf,
    pub script: String,
    pub map: String,
    /// Seconds of warning asked for before the time limit.
    pub signal_secs: u64,
}

/// A case about to be handed to SLURM.
struct Planned<'a> {
    row: &'a CaseRow,
}

/// Largest newest checkpoint of the cases, else an estimate from the
/// particle counts of the first few cases' scenes.
fn checkpoint_bytes(cases: &[&CaseRow]) -> u64 {
    let written =
        cases.iter().filter_map(|c| Store::at(&checkpoint_dir(&c.out_dir)).list().last().map(|e| e.bytes)).max();
    if let Some(b) = written {
        return b;
    }
    cases
        .iter()
        .take(CASES_SIZED)
        .filter_map(|c| crate::scene::Case::from_text(&c.scene_text, &c.scene_path, &c.overrides).ok())
        .map(|case| {
            case.simulation(crate::sim::neighbors::SearchMethod::Cells).state().particles.len() as u64
                * CHECKPOINT_BYTES_PER_PARTICLE
        })
        .max()
        .unwrap_or(0)
}

/// Submits the queued cases among `rows` (None: every queued case) as one
/// array job. Nothing is written and sbatch is not called when `dry_run`.
/// Before anything is written it checks that SLURM answers, and the cases
/// are reserved in the database (so a second submit or a local worker
/// cannot take them) until sbatch has answered; if sbatch fails they are
/// released and the error returned. `runs_dir` replaces the database's
/// `runs/` in what a dry run prints (a dry run on a manifest not submitted
/// yet plans in a scratch database).
pub fn submit(
    queue: &Queue,
    rows: Option<&[i64]>,
    opts: &ArrayOptions,
    job_name: &str,
    program: &Path,
    dry_run: bool,
    runs_dir: Option<&Path>,
) -> Result<Submission, SlurmError> {
    let all = queue.cases()?;
    let queued: Vec<&CaseRow> = all
        .iter()
        .filter(|c| {
            c.state == crate::queue::state::CaseState::Queued
                && !c.cancel_requested
                && rows.is_none_or(|r| r.contains(&c.row))
        })
        .collect();
    let signal_secs =
        opts.signal_secs.unwrap_or_else(|| script::signal_lead_secs(checkpoint_bytes(&queued), opts.time_limit_secs));
    if let Some(limit) = opts.time_limit_secs {
        if signal_secs >= limit {
            return Err(SlurmError::Invalid {
                message: format!("--signal-secs {signal_secs} is not less than --time ({limit} s)"),
            });
        }
    }
    let runs = runs_dir.map_or_else(|| queue.runs_dir(), Path::to_path_buf);
    let dir = runs.join("slurm").join(format!("sub-{}", (crate::queue::db::now() * 1000.0) as u64));
    let empty = |script: String, map: String| Submission {
        array_job: None,
        cases: Vec::new(),
        dir: dir.clone(),
        script,
        map,
        signal_secs,
    };
    if queued.is_empty() {
        return Ok(empty(String::new(), String::new()));
    }
    if !dry_run {
        scheduler::check_reachable()?;
    }
    let reserved: Vec<Planned> = if dry_run {
        queued.iter().map(|row| Planned { row }).collect()
    } else {
        let ids: Vec<i64> = queued.iter().map(|c| c.row).collect();
        let got = queue.reserve_for_slurm(&ids)?;
        queued.iter().filter(|c| got.contains(&c.row)).map(|row| Planned { row }).collect()
    };
    if reserved.is_empty() {
        return Ok(empty(String::new(), String::new()));
    }
    let map_file = dir.join("array.map");
    let script_file = dir.join("array.sh");
    let case_dir = |c: &CaseRow| {
        if runs_dir.is_some() {
            runs.join(&c.case_id)
        } else {
            c.out_dir.clone()
        }
    };
    let map =
        script::render_map(&reserved.iter().map(|p| (p.row.case_id.clone(), case_dir(p.row))).collect::<Vec<_>>());
    let input =
        ScriptInput { job_name, n_tasks: reserved.len(), log_dir: &dir, map_file: &map_file, program, signal_secs };
    let text = script::render(opts, &input);
    let cases: Vec<(String, String)> = reserved.iter().map(|p| (p.row.case_id.clone(), p.row.label.clone())).collect();
    if dry_run {
        return Ok(Submission { array_job: None, cases, dir, script: text, map, signal_secs });
    }
    let rows: Vec<i64> = reserved.iter().map(|p| p.row.row).collect();
    let written = write_submission(&reserved, &dir, &map_file, &map, &script_file, &text);
    let job = match written.and_then(|()| scheduler::sbatch(&script_file)) {
        Ok(job) => job,
        Err(e) => {
            queue.release_slurm_reservation(&rows)?;
            return Err(e);
        }
    };
    let entries: Vec<(i64, i64)> = rows.iter().enumerate().map(|(k, &r)| (r, k as i64)).collect();
    queue.record_slurm_submission(&job, &entries, &dir.display().to_string())?;
    Ok(Submission { array_job: Some(job), cases, dir, script: text, map, signal_secs })
}

fn write_submission(
    cases: &[Planned],
    dir: &Path,
    map_file: &Path,
    map: &str,
    script_file: &Path,
    text: &str,
) -> Result<(), SlurmError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |cause: std::io::Error| SlurmError::Io { path, cause }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    for p in cases {
        let c = p.row;
        super::fold::clear_old_reports(&c.out_dir);
        let spec = TaskSpec {
            format: FORMAT,
            case_id: c.case_id.clone(),
            label: c.label.clone(),
            scene_path: c.scene_path.clone(),
            scene_text: c.scene_text.clone(),
            overrides: c.overrides.clone(),
            checkpoint: c.checkpoint.clone(),
        };
        let path = files::spec_path(&c.out_dir);
        files::write_atomic(&path, &spec).map_err(io(&path))?;
    }
    std::fs::write(map_file, map).map_err(io(map_file))?;
    std::fs::write(script_file, text).map_err(io(script_file))?;
    Ok(())
}

/// `mpsdf slurm cancel`: scancels the SLURM tasks of the campaign called
/// `target`, or of the case whose id starts with `target`, and records the
/// cases as cancelled. Returns (case id, job) of each.
pub fn cancel(queue: &Queue, target: &str) -> Result<Vec<(String, String)>, SlurmError> {
    let mut rows = queue.campaign_rows(target)?;
    if rows.is_empty() {
        rows = vec![queue.resolve(target)?.row];
    }
    let held: Vec<_> = queue.slurm_running()?.into_iter().filter(|(c, _)| rows.contains(&c.row)).collect();
    if held.is_empty() {
        return Ok(Vec::new());
    }
    let jobs: Vec<String> = held.iter().map(|(_, j)| j.job.clone()).collect();
    scheduler::cancel(&jobs)?;
    let mut out = Vec::new();
    for (case, job) in &held {
        if queue.slurm_cancelled(job)? {
            out.push((case.case_id.clone(), job.job.clone()));
        }
    }
    Ok(out)
}
