//! The campaign commands: `submit`, `work`, `status`, `show`, `retry`,
//! `cancel`. The database defaults to `mpsdf.db` beside the manifest for
//! `submit`, and to `$MPSDF_DB` or `./mpsdf.db` for the others.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use clap::Args;
use indicatif::MultiProgress;

use super::progress::CaseBar;
use super::signals::{self, EXIT_INTERRUPTED};
use super::table::print_table;
use super::{check_threads, invalid, printable, SearchArg, EXIT_DIVERGED};
use crate::checkpoint::store::Store;
use crate::engine::job::checkpoint_dir;
use crate::engine::{Control, Progress};
use crate::queue::worker::{self, Observer, WorkOptions};
use crate::queue::DEFAULT_DB;
use crate::queue::{db::now, Cancelled, CaseRow, CaseState, CaseStatus, End, Queue, QueueError};

/// Database file name `submit` creates beside the manifest.
#[derive(Args, Debug, Clone)]
pub struct DbArg {
    /// Queue database (default: $MPSDF_DB, else ./mpsdf.db).
    #[arg(long, env = "MPSDF_DB")]
    db: Option<PathBuf>,
}

impl DbArg {
    fn path(&self) -> PathBuf {
        self.db.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_DB))
    }
}

fn queue_error(e: QueueError) -> anyhow::Error {
    e.into()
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
    /// Queue cases whose estimated memory exceeds this machine's.
    #[arg(long)]
    force: bool,
}

pub fn submit(a: SubmitArgs) -> anyhow::Result<u8> {
    // Expand and resolve every case before the database is touched.
    let campaign = crate::campaign::load(&a.manifest, a.force).map_err(|e| invalid(e.to_string()))?;
    let db = a.db.clone().unwrap_or_else(|| a.manifest.parent().unwrap_or(Path::new(".")).join(DEFAULT_DB));
    let queue = Queue::open(&db, true).map_err(queue_error)?;
    let submitted = queue.submit(&campaign).map_err(queue_error)?;
    if a.json {
        println!("{}", serde_json::json!({ "campaign": campaign.name, "db": db, "cases": submitted }));
        return Ok(0);
    }
    let added = submitted.iter().filter(|s| s.added).count();
    println!(
        "campaign {}: {} cases ({added} new, {} already in the database) -> {}",
        campaign.name,
        submitted.len(),
        submitted.len() - added,
        db.display()
    );
    let rows: Vec<Vec<String>> = submitted
        .iter()
        .map(|s| {
            vec![
                s.case_id.clone(),
                s.label.clone(),
                if s.added { "queued (new)".into() } else { format!("{} (already submitted)", s.state) },
            ]
        })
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
    /// Solver threads per case (0: cores / workers). More than 4 per core in all is refused unless --force.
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
    /// Resume from checkpoints written with other parameters or by another
    /// program version; run cases larger than this machine's memory; use more
    /// than 4 threads per core.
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

    fn ended(&self, case: &CaseRow, end: Option<End>, detail: &str) {
        let _guard = self.lines.lock();
        let state = end.map_or("lost", End::event_kind);
        let detail = if detail.is_empty() { String::new() } else { format!(": {}", printable(detail)) };
        let line = format!("{} {:<28} {state}{detail}", case.case_id, printable(&case.label));
        // Without a terminal the bars are hidden and so is their println:
        // the line (a failed case's reason) must still reach stderr.
        if self.quiet || self.multi.is_hidden() {
            eprintln!("{line}");
        } else {
            let _ = self.multi.println(line);
        }
    }
}

pub fn work(a: WorkArgs) -> anyhow::Result<u8> {
    crate::checkpoint::policy::CheckpointPolicy::default()
        .overridden(a.checkpoint_every_steps, a.checkpoint_every_secs)
        .map_err(invalid)?;
    let workers = a.workers.max(1);
    check_threads("--workers", workers, a.force)?;
    check_threads("--threads-per-worker", a.threads_per_worker, a.force)?;
    let cores = super::cores();
    let threads = if a.threads_per_worker == 0 { (cores / workers).max(1) } else { a.threads_per_worker };
    check_threads("--workers × --threads-per-worker =", workers * threads, a.force)?;
    let control = Control::default();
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
    opts.validate().map_err(queue_error)?;
    signals::install(&control)?;
    let bars = Bars { multi: MultiProgress::new(), quiet: a.json, lines: Mutex::new(()) };
    let report = worker::work(&opts, &bars).map_err(queue_error)?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "worked: {} done, {} diverged, {} failed, {} cancelled, {} interrupted, {} lost to another worker, {} crashed",
            report.done, report.diverged, report.failed, report.cancelled, report.interrupted, report.lost, report.crashed
        );
    }
    Ok(if report.interrupted > 0 || control.requested().is_some() {
        EXIT_INTERRUPTED
    } else if report.failed > 0 || report.crashed > 0 {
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
    /// JSON: a list of case objects (every case unless --limit).
    #[arg(long)]
    json: bool,
    /// Cases listed after the counts (default: 50 in the table, all in JSON).
    #[arg(long, value_name = "N", conflicts_with = "all")]
    limit: Option<usize>,
    /// List every case in the table.
    #[arg(long)]
    all: bool,
}

/// Rows the table shows by default: the counts summarise the rest.
const STATUS_ROWS: usize = 50;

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

/// The database for a query: read-write when it can be, so that the SLURM
/// tasks' status files and the scheduler are folded in first; else
/// read-only, so a database in a directory this user cannot write still answers.
fn open_for_query(path: &std::path::Path) -> anyhow::Result<Queue> {
    match Queue::open(path, false) {
        Ok(queue) => {
            super::slurm_cmd::fold_quietly(&queue);
            Ok(queue)
        }
        Err(_) => Ok(Queue::open_read_only(path).map_err(queue_error)?),
    }
}

pub fn status(a: StatusArgs) -> anyhow::Result<u8> {
    let queue = open_for_query(&a.db.path())?;
    let slurm = super::slurm_cmd::jobs_by_case(&queue).map_err(queue_error)?;
    let at = now();
    if a.json {
        // Streamed: one object at a time, however many cases there are.
        let mut out = std::io::BufWriter::new(std::io::stdout().lock());
        use std::io::Write;
        let mut first = true;
        let mut result = Ok(());
        write!(out, "[")?;
        queue
            .each_status(a.limit, |c| {
                let v = serde_json::json!({
                    "case_id": c.case_id, "label": c.label, "state": c.state, "campaign": c.campaign,
                    "sim_time": c.sim_time, "end_time": c.end_time, "steps": c.steps,
                    "wall_seconds": c.wall_so_far(at), "eta_seconds": c.eta_seconds(at),
                    "attempts": c.attempts, "worker": c.worker, "reason": c.reason,
                    "results": c.results_path(), "slurm": slurm.get(&c.case_id),
                });
                if result.is_ok() {
                    result = write!(out, "{}{v}", if first { "" } else { "," });
                }
                first = false;
            })
            .map_err(queue_error)?;
        result?;
        writeln!(out, "]")?;
        return Ok(0);
    }
    let counts = queue.counts().map_err(queue_error)?;
    let total: i64 = counts.iter().map(|c| c.1).sum();
    let summary: Vec<String> = counts.iter().map(|(s, n)| format!("{n} {s}")).collect();
    println!(
        "{}: {total} cases: {}",
        a.db.path().display(),
        if summary.is_empty() { "none".into() } else { summary.join(", ") }
    );
    let limit = if a.all { None } else { Some(a.limit.unwrap_or(STATUS_ROWS)) };
    let mut rows: Vec<Vec<String>> = Vec::new();
    queue
        .each_status(limit, |c: CaseStatus| {
            rows.push(vec![
                c.case_id.clone(),
                c.label.clone(),
                c.state.to_string(),
                format!("{:.3}/{:.3}", c.sim_time, c.end_time),
                fmt_secs(c.wall_so_far(at)),
                c.eta_seconds(at).map_or("-".into(), fmt_secs),
                slurm.get(&c.case_id).map_or("-".into(), |j| format!("{} {}", j.job, j.scheduler_state)),
                c.reason.clone().unwrap_or_default(),
            ])
        })
        .map_err(queue_error)?;
    print_table(&["case id", "label", "state", "t/end (s)", "wall", "eta", "slurm job", "note"], &rows);
    let left = total - rows.len() as i64;
    if left > 0 {
        println!("… {left} more cases (--limit N or --all lists them)");
    }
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
    let queue = open_for_query(&a.db.path())?;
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
            "sim_time": c.sim_time, "end_time": c.end_time, "steps": c.steps, "wall_seconds": c.status().wall_so_far(now()),
            "created_at": c.created_at, "started_at": c.started_at, "ended_at": c.ended_at,
            "events": events, "checkpoints": checkpoints,
            "results": results, "out_dir": c.out_dir, "results_exists": results.exists(),
            "summary": figures, "metrics": metrics, "slurm": slurm,
        });
        println!("{v}");
        return Ok(0);
    }
    println!("case {} ({}), campaign {}", c.case_id, printable(&c.label), c.campaign);
    println!("state     {}{}", c.state, c.reason.as_ref().map(|r| format!(": {}", printable(r))).unwrap_or_default());
    println!(
        "progress  t = {:.6} of {:.6} s, {} steps, wall {}",
        c.sim_time,
        c.end_time,
        c.steps,
        fmt_secs(c.status().wall_so_far(now()))
    );
    println!("attempts  {} ({} lost to dead workers)", c.attempts, c.crashes);
    if let Some(j) = &slurm {
        println!(
            "slurm     job {} {}, {} start(s) of this submission, logs {}/{}.log",
            j.job, j.scheduler_state, j.starts, j.submission_dir, j.job
        );
    }
    println!("scene     {}", c.scene_path);
    let set: Vec<String> = c.overrides.iter().map(|(k, v)| format!("{k}={v}")).collect();
    let set = set.join(" ");
    println!("set       {}", if set.is_empty() { "(none)".into() } else { printable(&set) });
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
        println!(
            "  {}  attempt {}  {}{}",
            fmt_time(e.at),
            e.attempt,
            e.kind,
            if e.detail.is_empty() { String::new() } else { format!(": {}", printable(&e.detail)) }
        );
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
    use crate::output::AttrValue;
    let Ok(attrs) = crate::output::hdf5::run_attributes(path) else { return serde_json::Value::Null };
    if attrs.is_empty() {
        return serde_json::Value::Null;
    }
    let value = |v: AttrValue| match v {
        AttrValue::Int(i) => serde_json::json!(i),
        AttrValue::Real(x) => serde_json::json!(x),
        AttrValue::Reals(x) => serde_json::json!(x),
        AttrValue::Text(t) => serde_json::json!(t),
    };
    serde_json::Value::Object(attrs.into_iter().map(|(k, v)| (k, value(v))).collect())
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
        None => queue.cases().map_err(queue_error)?.into_iter().filter(|c| c.state == CaseState::Failed).collect(),
    };
    for c in &targets {
        queue.retry_case(c, a.fresh).map_err(queue_error)?;
        println!(
            "{} {}: queued{}",
            c.case_id,
            printable(&c.label),
            if a.fresh { " (checkpoints discarded)" } else { "" }
        );
    }
    if targets.is_empty() {
        println!("no failed cases");
    }
    Ok(0)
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
        Cancelled::Requested => println!(
            "{} {}: running; its worker will checkpoint and stop at the next heartbeat",
            c.case_id,
            printable(&c.label)
        ),
        Cancelled::AtOnce => println!("{} {}: cancelled", c.case_id, printable(&c.label)),
    }
    Ok(0)
}
