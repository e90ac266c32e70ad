//! The adapter to the SLURM commands (sbatch, squeue, sacct, scontrol,
//! scancel): the only place that runs them. Each call names the command
//! and its stderr when it fails.

use std::collections::HashMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::SlurmError;

/// Finds `program` on `PATH`.
pub fn find(program: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(program)).find(|p| p.is_file())
}

fn run(program: &str, args: &[&str]) -> Result<String, SlurmError> {
    // Its own process group: with proctrack/pgid, `scontrol requeue` run by
    // a task makes SLURM kill the task's group, and scontrol with it before
    // it reports success (seen on the test cluster).
    let out = Command::new(program).args(args).process_group(0).output().map_err(|e| SlurmError::Command {
        command: format!("{program} {}", args.join(" ")),
        message: e.to_string(),
    })?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr).trim().replace('\n', "; ");
        return Err(SlurmError::Command {
            command: format!("{program} {}", args.join(" ")),
            message: format!("exit {:?}: {stderr}", out.status.code()),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Checks that sbatch is installed and the controller answers, before
/// anything is written: both are the user's setup, so exit 2.
pub fn check_reachable() -> Result<(), SlurmError> {
    for p in ["sbatch", "squeue", "scontrol"] {
        if find(p).is_none() {
            return Err(SlurmError::NotInstalled { program: p.into() });
        }
    }
    let out = Command::new("scontrol")
        .arg("ping")
        .output()
        .map_err(|e| SlurmError::Command { command: "scontrol ping".into(), message: e.to_string() })?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() || !text.contains("is UP") {
        let detail =
            format!("{} {}", text.trim(), String::from_utf8_lossy(&out.stderr).trim()).trim().replace('\n', "; ");
        return Err(SlurmError::Down { detail });
    }
    Ok(())
}

/// `sbatch --parsable SCRIPT`: the array job id.
pub fn sbatch(script: &Path) -> Result<String, SlurmError> {
    let out = run("sbatch", &["--parsable", &script.display().to_string()])?;
    // `--parsable` prints `jobid` or `jobid;cluster`.
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
        return Err(SlurmError::Command {
            command: "sbatch --parsable".into(),
            message: format!("unexpected output `{}`", out.trim()),
        });
    }
    Ok(id)
}

/// `scontrol requeue JOB` (a task requeueing itself). A failed call whose
/// job is nevertheless pending again counts as done.
pub fn requeue(job: &str) -> Result<(), SlurmError> {
    let Err(e) = run("scontrol", &["requeue", job]) else { return Ok(()) };
    match run("scontrol", &["show", "job", job]).ok().as_deref().and_then(scontrol_state) {
        Some(s) if matches!(s.as_str(), "PENDING" | "REQUEUED" | "REQUEUE_FED" | "REQUEUE_HOLD") => Ok(()),
        _ => Err(e),
    }
}

/// `scancel JOB…`.
pub fn cancel(jobs: &[String]) -> Result<(), SlurmError> {
    if jobs.is_empty() {
        return Ok(());
    }
    let args: Vec<&str> = jobs.iter().map(String::as_str).collect();
    run("scancel", &args).map(|_| ())
}

/// What the scheduler says of one array task.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TaskState {
    /// A state name (`PENDING`, `RUNNING`, `COMPLETED`, …).
    Known(String),
    /// No command knows the job any more (purged after MinJobAge, or never existed).
    Gone,
}

impl TaskState {
    /// True when the task will not run again by itself. PREEMPTED,
    /// REQUEUED and the like are not final: SLURM starts the task again.
    pub fn is_final(&self) -> bool {
        match self {
            TaskState::Gone => true,
            TaskState::Known(s) => {
                matches!(
                    s.as_str(),
                    "COMPLETED"
                        | "FAILED"
                        | "CANCELLED"
                        | "TIMEOUT"
                        | "NODE_FAIL"
                        | "OUT_OF_MEMORY"
                        | "BOOT_FAIL"
                        | "DEADLINE"
                )
            }
        }
    }

    pub fn name(&self) -> &str {
        match self {
            TaskState::Known(s) => s,
            TaskState::Gone => "GONE",
        }
    }
}

/// Parses `JOBID|STATE` lines (sacct -P, squeue with `%i|%T`) into task →
/// state; array ranges that are still one pending record (`12_[3-5%2]`) are
/// expanded. `CANCELLED by 0` keeps its first word.
pub fn parse_states(text: &str) -> HashMap<String, String> {
    let mut out = HashMap::new();
    for line in text.lines() {
        let Some((id, state)) = line.trim().split_once('|') else {
            continue;
        };
        let state = state.split_whitespace().next().unwrap_or("").trim_end_matches('+').to_string();
        if state.is_empty() {
            continue;
        }
        match id.split_once("_[") {
            Some((job, range)) => {
                let range = range.trim_end_matches(']').split('%').next().unwrap_or("");
                for part in range.split(',') {
                    let (a, b) = part.split_once('-').unwrap_or((part, part));
                    if let (Ok(a), Ok(b)) = (a.parse::<u64>(), b.parse::<u64>()) {
                        for k in a..=b.min(a + 100_000) {
                            out.insert(format!("{job}_{k}"), state.clone());
                        }
                    }
                }
            }
            None => {
                out.insert(id.to_string(), state);
            }
        }
    }
    out
}

/// `scontrol show job` output: its `JobState=`.
fn scontrol_state(text: &str) -> Option<String> {
    text.split_whitespace().find_map(|w| w.strip_prefix("JobState=")).map(str::to_string)
}

/// The states of the given array tasks (`A_i`) of the given array jobs.
/// sacct first (it remembers jobs for good, queried from `since`); when
/// accounting is off it fails, or it knows nothing, so then squeue
/// `--states=all` (jobs it has not purged yet) and, for a task neither
/// lists, `scontrol show job`. A task nobody knows is [`TaskState::Gone`].
/// A failing squeue is an error: then nothing can be concluded.
pub fn task_states(tasks: &[String], since_unix: f64) -> Result<HashMap<String, TaskState>, SlurmError> {
    let mut arrays: Vec<String> = tasks.iter().map(|t| t.split('_').next().unwrap_or(t).to_string()).collect();
    arrays.sort();
    arrays.dedup();
    let mut known: HashMap<String, String> = HashMap::new();
    if find("sacct").is_some() {
        let start = format!("--starttime={}", sacct_time(since_unix - 60.0));
        let jobs = format!("--jobs={}", arrays.join(","));
        if let Ok(text) = run("sacct", &["-n", "-P", "-X", &start, &jobs, "--format=JobID,State"]) {
            known = parse_states(&text);
        }
    }
    let missing: Vec<&String> = tasks.iter().filter(|t| !known.contains_key(*t)).collect();
    if !missing.is_empty() {
        // One call per array job: squeue refuses the whole list when one id is unknown.
        for a in &arrays {
            if !missing.iter().any(|t| t.split('_').next() == Some(a.as_str())) {
                continue;
            }
            match run("squeue", &["--states=all", "--array", "--noheader", "--format=%i|%T", &format!("--jobs={a}")]) {
                Ok(text) => known.extend(parse_states(&text)),
                Err(e) if e.to_string().contains("Invalid job id") => {}
                Err(e) => return Err(e),
            }
        }
    }
    let mut out = HashMap::new();
    for t in tasks {
        let state = match known.get(t) {
            Some(s) => TaskState::Known(s.clone()),
            None => match run("scontrol", &["show", "job", t]) {
                Ok(text) => scontrol_state(&text).map_or(TaskState::Gone, TaskState::Known),
                Err(e) if e.to_string().contains("Invalid job id") => TaskState::Gone,
                Err(e) => return Err(e),
            },
        };
        out.insert(t.clone(), state);
    }
    Ok(out)
}

/// `YYYY-MM-DDTHH:MM:SS` in UTC for `sacct --starttime` (sacct reads local
/// time; a minute of slack is subtracted by the caller, and an earlier start
/// only lists more jobs).
fn sacct_time(unix: f64) -> String {
    // A day earlier: whatever the time zone sacct reads it in.
    crate::queue::db::utc_text(unix - 86_400.0, 'T')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_parse_from_sacct_and_squeue_lines() {
        let s = parse_states("12_0|RUNNING\n12_[2-4%2]|PENDING\n13_1|CANCELLED by 0\n14|COMPLETED\n\nnoise\n");
        assert_eq!(s["12_0"], "RUNNING");
        assert_eq!(s["12_3"], "PENDING");
        assert_eq!(s["12_4"], "PENDING");
        assert!(!s.contains_key("12_1"));
        assert_eq!(s["13_1"], "CANCELLED");
        assert_eq!(s["14"], "COMPLETED");
        assert_eq!(parse_states("15_[1,3]|PENDING").len(), 2);
    }

    #[test]
    fn preempted_and_requeued_are_not_final() {
        for s in ["PENDING", "RUNNING", "REQUEUED", "PREEMPTED", "COMPLETING", "SUSPENDED", "REQUEUE_HOLD"] {
            assert!(!TaskState::Known(s.into()).is_final(), "{s}");
        }
        for s in ["COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL"] {
            assert!(TaskState::Known(s.into()).is_final(), "{s}");
        }
        assert!(TaskState::Gone.is_final());
        assert_eq!(
            scontrol_state("JobId=5 ArrayJobId=4\n   JobState=PENDING Reason=BeginTime"),
            Some("PENDING".into())
        );
        assert_eq!(sacct_time(86_400.0 * 2.0 + 3661.0), "1970-01-02T01:01:01");
    }
}
