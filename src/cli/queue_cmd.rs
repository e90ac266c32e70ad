//! The campaign commands: `submit`, `work`, `status`, `show`, `retry`,
//! `cancel`. The database defaults to `mpsdf.db` beside the manifest for
//! `submit`, and to `$MPSDF_DB` or `./mpsdf.db` for the others.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use clap::Args;
use indicatif::MultiProgress;

use super::progress::CaseBar;
use super::signals::{self, EXIT_INTERRUPTED};
use super::{invalid, SearchArg, EXIT_DIVERGED};
use crate::checkpoint::store::Store;
use crate::engine::job::checkpoint_dir;
use crate::engine::{Control, Progress};
use crate::queue::worker::{self, Observer, WorkOptions};
use crate::queue::{db::now, CaseRow, Queue, QueueError};

/// Database file name `submit` creates beside the manifest.
pub const DB_NAME: &str = "mpsdf.db";

#[derive(Args, Debug, Clone)]
pub struct DbArg {
    /// Queue database (default: $MPSDF_DB, else ./mpsdf.db).
    #[arg(long, env = "MPSDF_DB")]
    db: Option<PathBuf>,
}

impl DbArg {
    fn path(&self) -> PathBuf {
        self.db.clone().unwrap_or_else(|| PathBuf::from(DB_NAME))
    }
}

fn queue_error(e: QueueError) -> anyhow::Error {
    match e {
        QueueError::NoSuchCase { .. } | QueueError::Ambiguous { .. } | QueueError::NoDatabase { .. } | QueueError::BadState { .. } => invalid(e.to_string()),
        other => other.into(),
    }
}

#[derive(Args, Debug)]
pub struct SubmitArgs {
    /// Campaign manifest (TOML).
    manifest: PathBuf,
    /// Queue database (default: mpsdf.db beside the manifest).
    #[arg(long)]
    db: Option<PathBuf>,
    /// Print the cases as JSON.
    #[arg(long)]
    json: bool,
}

pub fn submit(a: SubmitArgs) -> anyhow::Result<u8> {
    // Expand and resolve every case before the database is touched.
    let campaign = crate::campaign::load(&a.manifest).map_err(|e| invalid(e.to_string()))?;
    let db = a.db.clone().unwrap_or_else(|| a.manifest.parent().unwrap_or(Path::new(".")).join(DB_NAME));
    let queue = Queue::open(&db, true).map_err(queue_error)?;
    let submitted = queue.submit(&campaign).map_err(queue_error)?;
    if a.json {
        println!("{}", serde_json::json!({ "campaign": campaign.name, "db": db, "cases": submitted }));
        return Ok(0);
    }
    let added = submitted.iter().filter(|s| s.added).count();
    println!("campaign {}: {} cases ({added} new, {} already in the database) -> {}", campaign.name, submitted.len(), submitted.len() - added, db.display());
    let rows: Vec<Vec<String>> = submitted
        .iter()
        .map(|s| vec![s.case_id.clone(), s.label.clone(), if s.added { "queued (new)".into() } else { format!("{} (already submitted)", s.state) }])
        .collect();
    print_table(&["case id", "label", "state"], &rows);
    println!("work them with: mpsdf work --db {}", db.display());
    Ok(0)
}

#[derive(Args, Debug)]
pub struct WorkArgs {
    #[command(flatten)]
    db: DbArg,
    /// Cases run at the same time.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// Solver threads per case (0: cores / workers).
    #[arg(long, default_value_t = 0)]
    threads_per_worker: usize,
    /// Lease (s): a case whose worker has not renewed it for this long is
    /// taken over by another worker and resumed from its checkpoint.
    #[arg(long, default_value_t = 60.0)]
    lease_secs: f64,
    /// Write a checkpoint every N steps (default: the manifest's).
    #[arg(long, value_name = "N")]
    checkpoint_every_steps: Option<u64>,
    /// Write a checkpoint every S wall-clock seconds (default: the manifest's).
    #[arg(long, value_name = "S")]
    checkpoint_every_secs: Option<f64>,
    /// Resume from checkpoints written with other parameters or by another program version.
    #[arg(long)]
    force: bool,
    #[arg(long, value_enum, default_value_t = SearchArg::Cells)]
    neighbor_search: SearchArg,
    /// Exit as soon as nothing is claimable, instead of waiting for cases
    /// other workers hold (which are taken over if their lease expires).
    #[arg(long)]
    no_wait: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

/// Progress bars for the running cases, and one line per ended case.
struct Bars {
    multi: MultiProgress,
    quiet: bool,
    lines: Mutex<()>,
}

impl Observer for Bars {
    fn started(&self, case: &CaseRow, note: &str) -> Box<dyn FnMut(Progress) + Send + '_> {
        if !note.is_empty() {
            tracing::warn!("case {} ({}): {note}", case.case_id, case.label);
        }
        let mut bar = CaseBar::new(Some(&self.multi), &format!("{} {}", &case.case_id, case.label), case.end_time);
        Box::new(move |p| bar.update(p))
    }

    fn ended(&self, case: &CaseRow, state: &str, detail: &str) {
        let _guard = self.lines.lock();
        let line = format!("{} {:<28} {state}{}", case.case_id, case.label, if detail.is_empty() { String::new() } else { format!(": {detail}") });
        if self.quiet {
            eprintln!("{line}");
        } else {
            let _ = self.multi.println(line);
        }
    }
}

pub fn work(a: WorkArgs) -> anyhow::Result<u8> {
    if !(a.lease_secs.is_finite() && a.lease_secs > 0.0) {
        return Err(invalid(format!("--lease-secs must be positive (got {})", a.lease_secs)));
    }
    crate::checkpoint::policy::CheckpointPolicy::default().overridden(a.checkpoint_every_steps, a.checkpoint_every_secs).map_err(invalid)?;
    let control = Control::default();
    signals::install(&control)?;
    let workers = a.workers.max(1);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = if a.threads_per_worker == 0 { (cores / workers).max(1) } else { a.threads_per_worker };
    let opts = WorkOptions {
        db: a.db.path(),
        workers,
        threads_per_worker: threads,
        lease_secs: a.lease_secs,
        every_steps: a.checkpoint_every_steps,
        every_secs: a.checkpoint_every_secs,
        force: a.force,
        search: a.neighbor_search.into(),
        interrupt: control.interrupt.clone(),
        wait_for_running: !a.no_wait,
    };
    let bars = Bars { multi: MultiProgress::new(), quiet: a.json, lines: Mutex::new(()) };
    let report = worker::work(&opts, &bars).map_err(queue_error)?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "worked: {} done, {} diverged, {} failed, {} cancelled, {} interrupted, {} lost to another worker",
            report.done, report.diverged, report.failed, report.cancelled, report.interrupted, report.lost
        );
    }
    Ok(if report.interrupted > 0 || control.requested().is_some() {
        EXIT_INTERRUPTED
    } else if report.failed > 0 {
        1
    } else if report.diverged > 0 {
        EXIT_DIVERGED
    } else {
        0
    })
}

#[derive(Args, Debug)]
pub struct StatusArgs {
    #[command(flatten)]
    db: DbArg,
    /// JSON: a list of case objects.
    #[arg(long)]
    json: bool,
}

fn fmt_secs(s: f64) -> String {
    if !s.is_finite() {
        return "-".into();
    }
    let s = s.round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, s % 3600 / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

/// Wall seconds including the running attempt so far.
fn wall_so_far(c: &CaseRow, at: f64) -> f64 {
    match (c.state.as_str(), c.attempt_started_at) {
        ("running", Some(t0)) => c.wall_seconds + (at - t0).max(0.0),
        _ => c.wall_seconds,
    }
}

pub fn status(a: StatusArgs) -> anyhow::Result<u8> {
    let queue = Queue::open(&a.db.path(), false).map_err(queue_error)?;
    super::slurm_cmd::fold_quietly(&queue);
    let cases = queue.cases().map_err(queue_error)?;
    let slurm = super::slurm_cmd::jobs_by_case(&queue).map_err(queue_error)?;
    let at = now();
    if a.json {
        let list: Vec<serde_json::Value> = cases
            .iter()
            .map(|c| {
                serde_json::json!({
                    "case_id": c.case_id, "label": c.label, "state": c.state, "campaign": c.campaign,
                    "sim_time": c.sim_time, "end_time": c.end_time, "steps": c.steps,
                    "wall_seconds": wall_so_far(c, at), "eta_seconds": c.eta_seconds(at),
                    "attempts": c.attempts, "worker": c.worker, "reason": c.reason,
                    "results": c.results_path(), "slurm": slurm.get(&c.case_id),
                })
            })
            .collect();
        println!("{}", serde_json::Value::Array(list));
        return Ok(0);
    }
    let counts = queue.counts().map_err(queue_error)?;
    let summary: Vec<String> = counts.iter().map(|(s, n)| format!("{n} {s}")).collect();
    println!("{}: {} cases: {}", a.db.path().display(), cases.len(), if summary.is_empty() { "none".into() } else { summary.join(", ") });
    let rows: Vec<Vec<String>> = cases
        .iter()
        .map(|c| {
            vec![
                c.case_id.clone(),
                c.label.clone(),
                c.state.clone(),
                format!("{:.3}/{:.3}", c.sim_time, c.end_time),
                fmt_secs(wall_so_far(c, at)),
                c.eta_seconds(at).map_or("-".into(), fmt_secs),
                slurm.get(&c.case_id).map_or("-".into(), |j| format!("{} {}", j.job, j.scheduler_state)),
                c.reason.clone().unwrap_or_default(),
            ]
        })
        .collect();
    print_table(&["case id", "label", "state", "t/end (s)", "wall", "eta", "slurm job", "note"], &rows);
    Ok(0)
}

#[derive(Args, Debug)]
pub struct ShowArgs {
    /// Case id or a unique prefix of one.
    case: String,
    #[command(flatten)]
    db: DbArg,
    #[arg(long)]
    json: bool,
}

pub fn show(a: ShowArgs) -> anyhow::Result<u8> {
    let queue = Queue::open(&a.db.path(), false).map_err(queue_error)?;
    super::slurm_cmd::fold_quietly(&queue);
    let c = queue.resolve(&a.case).map_err(queue_error)?;
    let events = queue.events(c.row).map_err(queue_error)?;
    let slurm = super::slurm_cmd::jobs_by_case(&queue).map_err(queue_error)?.remove(&c.case_id);
    let checkpoints: Vec<serde_json::Value> = Store::at(&checkpoint_dir(&c.out_dir))
        .list()
        .iter()
        .map(|e| serde_json::json!({ "step": e.step, "path": e.path, "bytes": e.bytes }))
        .collect();
    let results = c.results_path();
    let figures = summary_figures(&results);
    let metrics = queue.metrics(c.row).map_err(queue_error)?;
    if a.json {
        let v = serde_json::json!({
            "case_id": c.case_id, "label": c.label, "campaign": c.campaign, "state": c.state, "reason": c.reason,
            "params": c.params, "overrides": c.overrides, "scene": c.scene_path, "checkpoint_policy": c.checkpoint,
            "attempts": c.attempts, "crashes": c.crashes, "worker": c.worker,
            "sim_time": c.sim_time, "end_time": c.end_time, "steps": c.steps, "wall_seconds": wall_so_far(&c, now()),
            "created_at": c.created_at, "started_at": c.started_at, "ended_at": c.ended_at,
            "events": events, "checkpoints": checkpoints,
            "results": results, "out_dir": c.out_dir, "results_exists": results.exists(),
            "summary": figures, "metrics": metrics, "slurm": slurm,
        });
        println!("{v}");
        return Ok(0);
    }
    println!("case {} ({}), campaign {}", c.case_id, c.label, c.campaign);
    println!("state     {}{}", c.state, c.reason.as_ref().map(|r| format!(": {r}")).unwrap_or_default());
    println!("progress  t = {:.6} of {:.6} s, {} steps, wall {}", c.sim_time, c.end_time, c.steps, fmt_secs(wall_so_far(&c, now())));
    println!("attempts  {} ({} lost to dead workers)", c.attempts, c.crashes);
    if let Some(j) = &slurm {
        println!("slurm     job {} {}, {} start(s) of this submission, logs {}/{}.log", j.job, j.scheduler_state, j.starts, j.submission_dir, j.job);
    }
    println!("scene     {}", c.scene_path);
    let set: Vec<String> = c.overrides.iter().map(|(k, v)| format!("{k}={v}")).collect();
    println!("set       {}", if set.is_empty() { "(none)".into() } else { set.join(" ") });
    println!("results   {}{}", results.display(), if results.exists() { "" } else { " (not written yet)" });
    if let serde_json::Value::Object(f) = &figures {
        for (k, v) in f {
            println!("          {k} = {v}");
        }
    }
    if !metrics.is_empty() {
        println!("metrics:");
        for m in &metrics {
            let v = m.text.clone().unwrap_or_else(|| m.value.map_or("NaN".into(), |v| format!("{v}")));
            println!("  {}{} = {v}", if m.scope == "run" { String::new() } else { format!("{}: ", m.scope) }, m.name);
        }
    }
    println!("checkpoints ({}):", checkpoints.len());
    for e in &checkpoints {
        println!("  step {:>10}  {:>10} bytes  {}", e["step"], e["bytes"], e["path"].as_str().unwrap_or(""));
    }
    println!("history:");
    for e in &events {
        println!("  {}  attempt {}  {}{}", fmt_time(e.at), e.attempt, e.kind, if e.detail.is_empty() { String::new() } else { format!(": {}", e.detail) });
    }
    println!("parameters:");
    if let serde_json::Value::Object(p) = &c.params {
        for (k, v) in p {
            println!("  {k} = {v}");
        }
    }
    Ok(0)
}

/// `/run` attributes of a results file, when it has them.
fn summary_figures(path: &Path) -> serde_json::Value {
    let Ok(file) = hdf5::File::open(path) else { return serde_json::Value::Null };
    let Ok(run) = file.group("run") else { return serde_json::Value::Null };
    let mut out = serde_json::Map::new();
    for name in run.attr_names().unwrap_or_default() {
        let Ok(attr) = run.attr(&name) else { continue };
        let Ok(dtype) = attr.dtype() else { continue };
        // Check the stored type first: HDF5 would convert an integer to f64 on read.
        if dtype.is::<i64>() {
            if let Ok(v) = attr.read_scalar::<i64>() {
                out.insert(name, serde_json::json!(v));
            }
        } else if dtype.is::<f64>() {
            if let Ok(v) = attr.read_scalar::<f64>() {
                out.insert(name, serde_json::json!(v));
            }
        } else if let Ok(v) = attr.read_scalar::<hdf5::types::VarLenUnicode>() {
            out.insert(name, serde_json::json!(v.as_str()));
        }
    }
    serde_json::Value::Object(out)
}

fn fmt_time(unix: f64) -> String {
    format!("{}Z", crate::queue::db::utc_text(unix, ' '))
}

#[derive(Args, Debug)]
pub struct RetryArgs {
    /// Case id or a unique prefix of one.
    #[arg(required_unless_present = "failed")]
    case: Option<String>,
    /// Retry every failed case.
    #[arg(long, conflicts_with = "case")]
    failed: bool,
    /// Discard the case's checkpoints: start over instead of resuming.
    #[arg(long)]
    fresh: bool,
    #[command(flatten)]
    db: DbArg,
}

pub fn retry(a: RetryArgs) -> anyhow::Result<u8> {
    let queue = Queue::open(&a.db.path(), false).map_err(queue_error)?;
    let targets: Vec<CaseRow> = match &a.case {
        Some(prefix) => vec![queue.resolve(prefix).map_err(queue_error)?],
        None => queue.cases().map_err(queue_error)?.into_iter().filter(|c| c.state == "failed").collect(),
    };
    for c in &targets {
        queue.retry(c).map_err(queue_error)?;
        // Not running (retry checked the state), so nothing writes there now.
        let store = Store::at(&checkpoint_dir(&c.out_dir));
        if a.fresh {
            store.clear()?;
        } else {
            drop_end_checkpoints(&store);
        }
        println!("{} {}: queued{}", c.case_id, c.label, if a.fresh { " (checkpoints discarded)" } else { "" });
    }
    if targets.is_empty() {
        println!("no failed cases");
    }
    Ok(0)
}

/// Removes checkpoints that mark the run as ended, so the retry resumes from
/// the newest periodic one.
fn drop_end_checkpoints(store: &Store) {
    for e in store.list().into_iter().rev() {
        match crate::checkpoint::read(&e.path) {
            Ok(c) if c.header.run.finished => {
                let _ = std::fs::remove_file(&e.path);
            }
            _ => break,
        }
    }
}

#[derive(Args, Debug)]
pub struct CancelArgs {
    /// Case id or a unique prefix of one.
    case: String,
    #[command(flatten)]
    db: DbArg,
}

pub fn cancel(a: CancelArgs) -> anyhow::Result<u8> {
    let queue = Queue::open(&a.db.path(), false).map_err(queue_error)?;
    let c = queue.resolve(&a.case).map_err(queue_error)?;
    let state = queue.cancel(&c).map_err(queue_error)?;
    match state {
        "cancelling" => println!("{} {}: running; its worker will checkpoint and stop at the next heartbeat", c.case_id, c.label),
        s => println!("{} {}: {s}", c.case_id, c.label),
    }
    Ok(0)
}

/// Prints a left-aligned text table.
pub fn print_table(head: &[&str], rows: &[Vec<String>]) {
    let mut widths: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (w, cell) in widths.iter_mut().zip(r) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: Vec<String>| {
        let parts: Vec<String> = cells.iter().zip(&widths).map(|(c, w)| format!("{c:<w$}")).collect();
        println!("{}", parts.join("  ").trim_end());
    };
    line(head.iter().map(|s| s.to_string()).collect());
    line(widths.iter().map(|w| "-".repeat(*w)).collect());
    for r in rows {
        line(r.clone());
    }
}
