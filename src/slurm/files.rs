//! The files a SLURM task and `slurm submit` exchange through the case
//! directory, instead of the database (compute nodes never open SQLite):
//! `DIR/slurm-task.json` (the case, written by submit) and per array task
//! `DIR/slurm/<job>/{started,progress,ended}.json` (written by the task).
//! One directory per job fences them: a stale task of an older submission
//! cannot overwrite what the current one reports. Every file is written to
//! a temporary name, synced and renamed, so a reader sees a whole file or
//! none. Format: schemas/slurm.md.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::checkpoint::policy::CheckpointPolicy;

/// Format version of every file here.
pub const FORMAT: u32 = 1;

/// What the task needs to run a case without the database.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TaskSpec {
    pub format: u32,
    pub case_id: String,
    pub label: String,
    pub scene_path: String,
    pub scene_text: String,
    pub overrides: Vec<(String, String)>,
    pub checkpoint: CheckpointPolicy,
}

/// Written when a task starts (each start of a requeued task rewrites it).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Started {
    pub format: u32,
    /// `<array job>_<index>`.
    pub job: String,
    /// `SLURM_RESTART_COUNT` (0 on the first start).
    pub restart_count: u32,
    pub host: String,
    pub pid: u32,
    /// Unix time (s).
    pub at: f64,
}

/// Written every few seconds while the task runs, and when it stops to be requeued.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Progress {
    pub format: u32,
    pub job: String,
    pub restart_count: u32,
    /// Unix time (s).
    pub at: f64,
    /// Simulated time reached (s).
    pub sim_time: f64,
    pub steps: u64,
    /// Set when the task stopped without ending: `requeued` (it asked
    /// SLURM to requeue it after writing a checkpoint).
    pub stopped: Option<String>,
}

/// Written once, when the case ended in this task (or the task gave up).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Ended {
    pub format: u32,
    pub job: String,
    pub restart_count: u32,
    /// Unix time (s).
    pub at: f64,
    /// The queue state to record: `done`, `diverged`, `failed`, or
    /// `queued` (stopped with a checkpoint, not requeued).
    pub outcome: String,
    pub reason: Option<String>,
    /// Simulated time reached (s).
    pub sim_time: f64,
    pub steps: u64,
    /// Wall seconds of all attempts (s).
    pub wall_seconds: f64,
    /// The case's figures (the `/metrics` names; null for NaN), when it ended done or diverged.
    pub metrics: Vec<(String, Option<f64>)>,
    pub metric_texts: Vec<(String, String)>,
}

pub fn spec_path(case_dir: &Path) -> PathBuf {
    case_dir.join("slurm-task.json")
}

/// Directory of one array task's files in a case directory.
pub fn job_dir(case_dir: &Path, job: &str) -> PathBuf {
    case_dir.join("slurm").join(job)
}

pub fn started_path(case_dir: &Path, job: &str) -> PathBuf {
    job_dir(case_dir, job).join("started.json")
}

pub fn progress_path(case_dir: &Path, job: &str) -> PathBuf {
    job_dir(case_dir, job).join("progress.json")
}

pub fn ended_path(case_dir: &Path, job: &str) -> PathBuf {
    job_dir(case_dir, job).join("ended.json")
}

/// Writes `value` as JSON to `path` by temporary file, fsync and rename
/// (then fsyncs the directory, so the rename survives a node crash).
pub fn write_atomic<T: Serialize>(path: &Path, value: &T) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let tmp =
        dir.join(format!(".{}.tmp{}", path.file_name().and_then(|n| n.to_str()).unwrap_or("file"), std::process::id()));
    let text = serde_json::to_vec_pretty(value).map_err(std::io::Error::other)?;
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(&text)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Reads a file of this module: Ok(None) when it does not exist; an error
/// naming the file when it does not parse or is of a newer format.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<Option<T>, String> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let format = v.get("format").and_then(|f| f.as_u64()).unwrap_or(0);
    if format != u64::from(FORMAT) {
        return Err(format!("{}: format {format}, this program reads {FORMAT}", path.display()));
    }
    serde_json::from_value(v).map(Some).map_err(|e| format!("{}: {e}", path.display()))
}

/// What the tasks of one job reported so far.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Reports {
    pub started: Option<Started>,
    pub progress: Option<Progress>,
    pub ended: Option<Ended>,
}

/// Reads a job's three files; a damaged file counts as absent (logged):
/// it is rewritten whole by the next report.
pub fn read_reports(case_dir: &Path, job: &str) -> Reports {
    fn quiet<T: DeserializeOwned>(p: PathBuf) -> Option<T> {
        read(&p).unwrap_or_else(|e| {
            tracing::warn!("{e}");
            None
        })
    }
    Reports {
        started: quiet(started_path(case_dir, job)),
        progress: quiet(progress_path(case_dir, job)),
        ended: quiet(ended_path(case_dir, job)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_round_trip_and_a_newer_format_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let e = Ended {
            format: FORMAT,
            job: "7_1".into(),
            restart_count: 2,
            at: 1.5,
            outcome: "done".into(),
            reason: None,
            sim_time: 0.25,
            steps: 99,
            wall_seconds: 3.0,
            metrics: vec![("a".into(), Some(1.0)), ("nan".into(), None)],
            metric_texts: vec![("verdict".into(), "stable".into())],
        };
        write_atomic(&ended_path(dir.path(), "7_1"), &e).unwrap();
        let r = read_reports(dir.path(), "7_1");
        assert_eq!(r.ended, Some(e));
        assert_eq!(r.started, None);
        assert_eq!(read_reports(dir.path(), "7_2"), Reports::default(), "another job's files are not read");
        let leftovers: Vec<_> =
            std::fs::read_dir(job_dir(dir.path(), "7_1")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(leftovers, ["ended.json"], "no temporary file is left behind");
        std::fs::write(started_path(dir.path(), "7_1"), r#"{"format": 2}"#).unwrap();
        assert!(read::<Started>(&started_path(dir.path(), "7_1")).unwrap_err().contains("format 2"));
    }
}
