//! One case as a job with a home directory: `DIR/results.h5` and
//! `DIR/checkpoints/`. Running a job again resumes it from its newest valid
//! checkpoint; both `mpsdf run` and the queue's workers go through here.

use std::path::{Path, PathBuf};

use super::{run, start_point, Checkpointing, Control, EngineError, Progress, RunOptions, RunSummary, Start};
use crate::checkpoint::policy::CheckpointPolicy;
use crate::checkpoint::store::Store;
use crate::output::hdf5::Hdf5Sink;
use crate::scene::Case;
use crate::sim::neighbors::SearchMethod;

/// Everything needed to run (or resume) one case.
#[derive(Clone, Debug)]
pub struct Job<'a> {
    pub case: &'a Case,
    pub case_id: String,
    /// Canonical resolved parameters (JSON).
    pub params: String,
    pub dir: PathBuf,
    pub policy: CheckpointPolicy,
    pub search: SearchMethod,
    pub threads: usize,
    /// Resume even from a checkpoint of other parameters or program version.
    pub force: bool,
    /// Discard checkpoints and start over.
    pub fresh: bool,
    pub control: Control,
}

/// What running a job did.
#[derive(Clone, Debug)]
pub enum Executed {
    Ran(RunSummary),
    /// The newest checkpoint says the run had already ended.
    AlreadyEnded {
        results: PathBuf,
        step: u64,
        time: f64,
        end: String,
    },
}

pub fn results_path(dir: &Path) -> PathBuf {
    dir.join("results.h5")
}

pub fn checkpoint_dir(dir: &Path) -> PathBuf {
    dir.join("checkpoints")
}

/// Runs or resumes the job. Nothing is written before the start point is
/// settled, so a refused resume leaves the directory as it was.
pub fn execute(job: &Job, progress: &mut dyn FnMut(Progress)) -> Result<Executed, EngineError> {
    std::fs::create_dir_all(&job.dir)
        .map_err(|cause| crate::checkpoint::CheckpointError::Io { path: job.dir.clone(), cause })?;
    let store = Store::open(&checkpoint_dir(&job.dir))?;
    if job.fresh {
        // Check first, delete last: the checkpoints are the only copy of the
        // run's progress, so they go only once the new results file can be written.
        let results = results_path(&job.dir);
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&results)
            .map_err(|cause| crate::checkpoint::CheckpointError::Io { path: results.clone(), cause })?;
        store.clear()?;
    }
    let checkpointing =
        Checkpointing { store, policy: job.policy.clone(), case_id: job.case_id.clone(), params: job.params.clone() };
    let start = start_point(&checkpointing, job.force)?;
    let results = results_path(&job.dir);
    if let Start::Finished { checkpoint, .. } = &start {
        if crate::output::hdf5::is_complete(&results) {
            let h = &checkpoint.header;
            return Ok(Executed::AlreadyEnded { results, step: h.step, time: h.time, end: h.run.end.clone() });
        }
    }
    // A finished checkpoint without a complete results file (missing, or the
    // run was killed after its final checkpoint but before the file was
    // finished): rebuild the file from it.
    let mut sink = Hdf5Sink::create(&results)?;
    let options = RunOptions {
        search: job.search,
        threads: job.threads,
        checkpoints: Some(checkpointing),
        control: job.control.clone(),
    };
    let summary = run(job.case, start, &options, &mut sink, progress)?;
    drop(sink);
    Ok(Executed::Ran(summary))
}
