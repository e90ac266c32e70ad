//! Running a campaign's cases as a SLURM job array (issue 13). The
//! submitting side (the machine with the SQLite database) writes one array
//! script per submission and records the job per case; each array task runs
//! its case through `engine::job::execute` on a compute node and reports
//! through files in the case directory, never the database; `status`,
//! `show` and `report` fold those files and the scheduler's view back into
//! the database. Formats: schemas/slurm.md.
//!
//! - `script`: the job script and index map, pure functions.
//! - `files`: the task spec and the started / progress / ended files.
//! - `scheduler`: the sbatch / squeue / sacct / scontrol / scancel adapter.
//! - `fold`: files + scheduler → database.
//! - `task`: the array task.
//! - `submit`: submit and cancel.

pub mod files;
pub mod fold;
pub mod scheduler;
pub mod script;
pub mod submit;
pub mod task;

use std::path::PathBuf;

use crate::queue::QueueError;

/// Why a SLURM operation failed.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error("{program} not found on PATH: SLURM is not installed here (or not on PATH); nothing submitted")]
    NotInstalled { program: String },
    #[error("the SLURM controller does not answer (scontrol ping: {detail}); nothing submitted")]
    Down { detail: String },
    #[error("`{command}` failed: {message}")]
    Command { command: String, message: String },
    #[error("{message}")]
    Invalid { message: String },
    #[error("slurm task: {message}")]
    Task { message: String },
    #[error("{}: {cause}", path.display())]
    Io { path: PathBuf, cause: std::io::Error },
    #[error(transparent)]
    Queue(#[from] QueueError),
}
