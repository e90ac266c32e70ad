//! `mpsdf slurm submit | task | cancel`, and the fold that `status`, `show`
//! and `report` run first. Parsing and printing only; the work is in
//! `crate::slurm`.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::{Args, Subcommand};

use super::invalid;
use super::table::print_table;
use crate::engine::Control;
use crate::queue::DEFAULT_DB;
use crate::queue::{Queue, QueueError};
use crate::slurm::script::{self, ArrayOptions};
use crate::slurm::task::{TaskEnv, TaskExit};
use crate::slurm::{fold, submit, SlurmError};

#[derive(Args, Debug)]
pub struct SlurmArgs {
    #[command(subcommand)]
    command: SlurmCommand,
}

#[derive(Subcommand, Debug)]
enum SlurmCommand {
    /// Submit a campaign's queued cases as one SLURM job array.
    Submit(SubmitArgs),
    /// Run one array task (the job script execs this; not for interactive use).
    Task(TaskArgs),
    /// scancel the SLURM tasks of a campaign (by name) or of one case (id prefix).
    Cancel(CancelArgs),
}

#[derive(Args, Debug)]
pub struct SubmitArgs {
    /// A campaign manifest (TOML; its cases are queued first, in mpsdf.db beside it) or a queue database.
    target: PathBuf,
    /// Queue database for a manifest (default: mpsdf.db beside it).
    #[arg(long)]
    db: Option<PathBuf>,
    /// SLURM partition.
    #[arg(long, value_parser = |s: &str| script::check_name("--partition", s).map(|()| s.to_string()))]
    partition: Option<String>,
    /// Wall-clock limit per array task, HH:MM:SS; a case that needs longer checkpoints and requeues itself.
    #[arg(long, value_parser = script::parse_time, value_name = "HH:MM:SS")]
    time: Option<u64>,
    /// CPUs per array task (the case's solver threads).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    cpus_per_task: u32,
    /// Array tasks running at once (`--array=…%K`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    max_parallel: Option<u32>,
    /// SLURM account.
    #[arg(long, value_parser = |s: &str| script::check_name("--account", s).map(|()| s.to_string()))]
    account: Option<String>,
    /// Extra sbatch option for the script, e.g. --sbatch-arg=--mem=2G (repeatable).
    #[arg(long = "sbatch-arg", value_parser = |s: &str| script::check_sbatch_arg(s).map(|()| s.to_string()), allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
    /// Requeues per case before its task gives up (the case then fails, its checkpoint kept).
    #[arg(long, default_value_t = 10)]
    max_requeues: u32,
    /// Seconds of warning before the time limit (default: from the checkpoint size, at least 20).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    signal_secs: Option<u64>,
    /// Print the script and the index map; write nothing, submit nothing.
    #[arg(long)]
    dry_run: bool,
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct TaskArgs {
    /// The index → case map beside the job script.
    #[arg(long)]
    map: PathBuf,
    #[arg(long, default_value_t = 10)]
    max_requeues: u32,
}

#[derive(Args, Debug)]
pub struct CancelArgs {
    /// Campaign name, or a case id (prefix).
    target: String,
    /// Queue database (default: $MPSDF_DB, else ./mpsdf.db).
    #[arg(long, env = "MPSDF_DB")]
    db: Option<PathBuf>,
}

pub fn run(a: SlurmArgs) -> anyhow::Result<u8> {
    match a.command {
        SlurmCommand::Submit(s) => submit_cmd(s),
        SlurmCommand::Task(t) => task_cmd(t),
        SlurmCommand::Cancel(c) => cancel_cmd(c),
    }
}

/// Exit 2 for what the user can fix (setup, options, case ids), else 1.
fn slurm_error(e: SlurmError) -> anyhow::Error {
    match e {
        SlurmError::NotInstalled { .. } | SlurmError::Down { .. } | SlurmError::Invalid { .. } => {
            invalid(e.to_string())
        }
        SlurmError::Command { ref command, .. } if command.starts_with("sbatch") => {
            invalid(format!("{e}; nothing submitted"))
        }
        SlurmError::Queue(
            q @ (QueueError::NoSuchCase { .. } | QueueError::Ambiguous { .. } | QueueError::NoDatabase { .. }),
        ) => invalid(q.to_string()),
        other => other.into(),
    }
}

/// Folds the SLURM tasks' reports into the database; a scheduler that
/// cannot be asked is a warning (the database view is then as of the last fold).
pub(crate) fn fold_quietly(queue: &Queue) {
    if let Err(e) = fold::fold(queue) {
        tracing::warn!("SLURM state not refreshed: {e}");
    }
}

/// Each case's newest SLURM job, by case id (for `status` and `show`).
pub(crate) fn jobs_by_case(
    queue: &Queue,
) -> Result<std::collections::HashMap<String, crate::queue::slurm::SlurmJob>, QueueError> {
    Ok(queue.slurm_jobs()?.into_iter().map(|j| (j.case_id.clone(), j)).collect())
}

fn is_database(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "db")
        || std::fs::read(path).map(|b| b.starts_with(b"SQLite format 3\0")).unwrap_or(false)
}

fn submit_cmd(a: SubmitArgs) -> anyhow::Result<u8> {
    let opts = ArrayOptions {
        partition: a.partition.clone(),
        time_limit_secs: a.time,
        cpus_per_task: a.cpus_per_task,
        max_parallel: a.max_parallel,
        account: a.account.clone(),
        sbatch_args: a.sbatch_args.clone(),
        max_requeues: a.max_requeues,
        signal_secs: a.signal_secs,
    };
    let program = std::env::current_exe()?;
    let (db, campaign) = if is_database(&a.target) {
        (a.target.clone(), None)
    } else {
        // No memory check against this machine: the cases run on compute nodes.
        let c = crate::campaign::load(&a.target, true).map_err(|e| invalid(e.to_string()))?;
        (a.db.clone().unwrap_or_else(|| a.target.parent().unwrap_or(Path::new(".")).join(DEFAULT_DB)), Some(c))
    };
    if a.dry_run && campaign.is_some() && !db.exists() {
        // Nothing may be written, not even the database: plan in a scratch
        // one, and print the paths the real one would give.
        let scratch = std::env::temp_dir().join(format!("mpsdf-dry-run-{}", std::process::id()));
        let dir = db.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let runs = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf()).join("runs");
        // The queue creates only the database file, never its directory.
        let result = std::fs::create_dir_all(&scratch)
            .map_err(|e| anyhow::anyhow!("{}: {e}", scratch.display()))
            .and_then(|()| Queue::open(&scratch.join(DEFAULT_DB), true).map_err(|e| invalid(e.to_string())))
            .and_then(|q| submit_with(&q, campaign.as_ref(), &opts, &program, &a, Some(&runs)));
        let _ = std::fs::remove_dir_all(&scratch);
        return result;
    }
    if !a.dry_run {
        crate::slurm::scheduler::check_reachable().map_err(slurm_error)?;
    }
    let queue = Queue::open(&db, campaign.is_some() && !a.dry_run).map_err(|e| invalid(e.to_string()))?;
    submit_with(&queue, campaign.as_ref(), &opts, &program, &a, None)
}

fn submit_with(
    queue: &Queue,
    campaign: Option<&crate::campaign::Campaign>,
    opts: &ArrayOptions,
    program: &Path,
    a: &SubmitArgs,
    runs_dir: Option<&Path>,
) -> anyhow::Result<u8> {
    let rows = match campaign {
        Some(c) => {
            // A dry run on an existing database does not add the campaign's new cases.
            if !a.dry_run || runs_dir.is_some() {
                queue.submit(c).map_err(|e| invalid(e.to_string()))?;
            }
            Some(queue.campaign_rows(&c.name).map_err(|e| invalid(e.to_string()))?)
        }
        None => None,
    };
    if !a.dry_run {
        fold_quietly(queue);
    }
    let name = format!("mpsdf-{}", campaign.map_or("cases", |c| c.name.as_str()));
    let s = submit::submit(queue, rows.as_deref(), opts, &name, program, a.dry_run, runs_dir).map_err(slurm_error)?;
    if a.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(0);
    }
    if s.cases.is_empty() {
        println!("no queued cases: nothing submitted");
        return Ok(0);
    }
    if a.dry_run {
        print!("{}", s.script);
        println!("# array index -> case id, case directory ({}):", s.dir.join("array.map").display());
        for line in s.map.lines() {
            println!("# {line}");
        }
        println!("# dry run: nothing written, nothing submitted");
        return Ok(0);
    }
    let job = s.array_job.clone().unwrap_or_default();
    println!(
        "submitted {} cases as SLURM array job {job} (script {}, logs {}/{job}_<index>.log)",
        s.cases.len(),
        s.dir.join("array.sh").display(),
        s.dir.display()
    );
    let rows: Vec<Vec<String>> = s
        .cases
        .iter()
        .enumerate()
        .map(|(k, (id, label))| vec![format!("{job}_{k}"), id.clone(), label.clone()])
        .collect();
    print_table(&["slurm job", "case id", "label"], &rows);
    println!("follow with: mpsdf status --db {}", queue.path().display());
    Ok(0)
}

/// SIGUSR1 (SLURM's warning before the limit; it also sets `warned`, so the
/// task requeues itself) and SIGTERM/SIGINT (scancel, preemption, the limit
/// itself) ask for a checkpoint at the next step. No second-signal exit
/// here: `scontrol requeue` sends SIGTERM to the task that just asked for
/// it, and the task must still exit 0.
fn install_task_signals(control: &Control, warned: &Arc<AtomicBool>) -> anyhow::Result<()> {
    signal_hook::flag::register(signal_hook::consts::SIGUSR1, warned.clone())?;
    for sig in [signal_hook::consts::SIGUSR1, signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, control.interrupt.clone())?;
    }
    Ok(())
}

fn task_cmd(a: TaskArgs) -> anyhow::Result<u8> {
    let control = Control::default();
    let warned = Arc::new(AtomicBool::new(false));
    install_task_signals(&control, &warned)?;
    let env = TaskEnv::from_env(|k| std::env::var(k).ok()).map_err(|e| invalid(e.to_string()))?;
    let exit = crate::slurm::task::run(&a.map, a.max_requeues, &env, &control, &warned).map_err(slurm_error)?;
    eprintln!("mpsdf slurm task {} (start {}): {exit:?}", env.job(), env.restart_count + 1);
    // A requeued task and any recorded end exit 0, so SLURM does not count
    // the task as failed; the outcome is in ended.json.
    Ok(match exit {
        TaskExit::Requeued => 0,
        TaskExit::Ended(o) if o == "done" || o == "queued" => 0,
        TaskExit::Ended(o) if o == "diverged" => super::EXIT_DIVERGED,
        TaskExit::Ended(_) => 1,
    })
}

fn cancel_cmd(a: CancelArgs) -> anyhow::Result<u8> {
    let db = a.db.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_DB));
    let queue = Queue::open(&db, false).map_err(|e| invalid(e.to_string()))?;
    fold_quietly(&queue);
    let cancelled = submit::cancel(&queue, &a.target).map_err(slurm_error)?;
    if cancelled.is_empty() {
        println!("{}: no case of it is held by SLURM; nothing cancelled", a.target);
        return Ok(0);
    }
    for (case, job) in &cancelled {
        println!("{case}: SLURM job {job} cancelled (case cancelled; mpsdf retry puts it back in the queue)");
    }
    Ok(0)
}
