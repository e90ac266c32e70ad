//! Workers: claim a case, run (or resume) it while a heartbeat thread keeps
//! the lease alive, record how it ended; repeat until nothing is claimable.
//!
//! One attempt at a time per case: the claim is fenced in the database, and
//! the attempt also holds an exclusive lock on `runs/<case>/lock` for as long
//! as it touches the case directory, so a zombie whose lease expired (a
//! stopped-not-killed process) cannot write beside its successor.

use std::fs::{File, TryLockError};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use super::{Beat, CaseRow, Claim, End, Finish, Queue, QueueError};
use crate::engine::job::{self, Executed, Job};
use crate::engine::{Control, EngineError, Outcome, Progress, StopReason};
use crate::scene::Case;
use crate::sim::neighbors::SearchMethod;

/// How `mpsdf work` runs.
#[derive(Clone, Debug)]
pub struct WorkOptions {
    pub db: PathBuf,
    /// Cases run at once (one thread each).
    pub workers: usize,
    /// Rayon threads per case.
    pub threads_per_worker: usize,
    /// Lease length (s); the heartbeat renews it every third of that.
    pub lease_secs: f64,
    /// Checkpoint cadence overrides of the manifest's policy.
    pub every_steps: Option<u64>,
    pub every_secs: Option<f64>,
    pub force: bool,
    pub search: SearchMethod,
    /// Set by SIGINT/SIGTERM: running cases checkpoint and are requeued.
    pub interrupt: Arc<AtomicBool>,
    /// When nothing is claimable but cases are running elsewhere, wait: they
    /// finish, or their lease expires and this worker takes them over.
    pub wait_for_running: bool,
}

/// Longest duration argument (s): about 11.6 days. A lease of 1e308 s
/// panicked the heartbeat converting it to a `Duration` and left its case
/// held for good.
pub const MAX_SECS: f64 = 1e6;

impl WorkOptions {
    /// Refuses durations out of range, naming the option.
    pub fn validate(&self) -> Result<(), QueueError> {
        let bad = |flag: &str, v: f64, least: &str| {
            QueueError::Invalid(format!("{flag} must be {least} and at most {MAX_SECS} s (got {v})"))
        };
        if !(self.lease_secs > 0.0 && self.lease_secs <= MAX_SECS) {
            return Err(bad("--lease-secs", self.lease_secs, "positive"));
        }
        if let Some(s) = self.every_secs.filter(|s| !(*s >= 0.0 && *s <= MAX_SECS)) {
            return Err(bad("--checkpoint-every-secs", s, "zero or positive"));
        }
        Ok(())
    }
}

/// Callbacks for display; the CLI draws progress bars with them.
pub trait Observer: Sync {
    fn started(&self, case: &CaseRow, claim_note: &str) -> Box<dyn FnMut(Progress) + Send + '_>;
    /// `end` is None when the attempt lost its lease (nothing recorded).
    fn ended(&self, case: &CaseRow, end: Option<End>, detail: &str);
}

/// How many attempts ended in each way.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct WorkReport {
    pub done: usize,
    pub diverged: usize,
    pub failed: usize,
    pub cancelled: usize,
    pub interrupted: usize,
    /// Attempts that lost their lease (another worker owns the case now).
    pub lost: usize,
    /// Attempts ended by a panic of this worker (recorded as crashes).
    pub crashed: usize,
}

impl WorkReport {
    fn add(&mut self, o: &WorkReport) {
        self.done += o.done;
        self.diverged += o.diverged;
        self.failed += o.failed;
        self.cancelled += o.cancelled;
        self.interrupted += o.interrupted;
        self.lost += o.lost;
        self.crashed += o.crashed;
    }
}

fn worker_name(k: usize) -> String {
    let host =
        std::fs::read_to_string("/etc/hostname").map(|s| s.trim().to_string()).unwrap_or_else(|_| "localhost".into());
    format!("{host}:{}:{k}", std::process::id())
}

/// Runs workers until no case is claimable or an interrupt arrives.
pub fn work(opts: &WorkOptions, observer: &dyn Observer) -> Result<WorkReport, QueueError> {
    opts.validate()?;
    // Open once up front so a missing database is one clear error.
    Queue::open(&opts.db, false)?;
    let results: Vec<Result<WorkReport, QueueError>> = thread::scope(|s| {
        let handles: Vec<_> = (0..opts.workers.max(1)).map(|k| s.spawn(move || work_loop(opts, k, observer))).collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Ok(WorkReport { failed: 1, ..Default::default() })))
            .collect()
    });
    let mut total = WorkReport::default();
    for r in results {
        total.add(&r?);
    }
    Ok(total)
}

fn work_loop(opts: &WorkOptions, k: usize, observer: &dyn Observer) -> Result<WorkReport, QueueError> {
    let queue = Queue::open(&opts.db, false)?;
    let name = worker_name(k);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads_per_worker)
        .build()
        .map_err(|e| QueueError::Io { path: opts.db.clone(), cause: std::io::Error::other(e.to_string()) })?;
    let mut report = WorkReport::default();
    let mut waiting_noted = false;
    while !opts.interrupt.load(Ordering::SeqCst) {
        let Some(claim) = queue.claim(&name, opts.lease_secs)? else {
            let running = queue.running()?;
            if !opts.wait_for_running || running.is_empty() {
                break;
            }
            if !waiting_noted && k == 0 {
                let until = running.iter().map(|r| r.1).fold(0.0, f64::max) - super::db::now();
                tracing::info!(
                    "waiting for {} case(s) running elsewhere (lease ends within {until:.0} s unless renewed)",
                    running.len()
                );
                waiting_noted = true;
            }
            thread::sleep(Duration::from_secs_f64((opts.lease_secs / 4.0).clamp(0.05, 1.0)));
            continue;
        };
        waiting_noted = false;
        // A panic outside the solver (which `attempt` catches) must not leave
        // the case held by a lease nobody renews.
        let ended = match catch_unwind(AssertUnwindSafe(|| run_claim(&queue, &claim, opts, &pool, observer))) {
            Ok(ended) => ended?,
            Err(panic) => {
                let reason = format!("the worker panicked: {}", panic_message(&*panic));
                tracing::error!("case {}: {reason}", claim.case.case_id);
                queue.crashed(&claim, &reason)?;
                report.crashed += 1;
                continue;
            }
        };
        match ended {
            Some(End::Done) => report.done += 1,
            Some(End::Diverged) => report.diverged += 1,
            Some(End::Failed) => report.failed += 1,
            Some(End::Cancelled) => report.cancelled += 1,
            Some(End::Interrupted) => report.interrupted += 1,
            None => report.lost += 1,
        }
    }
    Ok(report)
}

/// Progress shared with the heartbeat thread.
#[derive(Default)]
struct Shared {
    time_bits: AtomicU64,
    steps: AtomicU64,
    stop: AtomicBool,
    /// Set by the heartbeat when the database file is gone or replaced.
    gone: std::sync::Mutex<Option<QueueError>>,
}

/// Asks the run to stop (and checkpoint) when the heartbeat thread unwinds,
/// so a panicking heartbeat does not leave the run going without a lease.
struct StopOnPanic<'a>(&'a Control);

impl Drop for StopOnPanic<'_> {
    fn drop(&mut self) {
        if thread::panicking() {
            self.0.request(StopReason::Interrupt);
        }
    }
}

/// Sets the flag when dropped (also while unwinding).
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_default()
}

/// Renews the lease every `lease/3` until `shared.stop`; turns a lost lease
/// or a cancel request into a stop request for the run.
fn heartbeat(db: &Path, claim: &Claim, lease_secs: f64, shared: &Shared, control: &Control) {
    let _guard = StopOnPanic(control);
    let queue = match Queue::open(db, false) {
        Ok(q) => q,
        Err(e) => {
            tracing::error!("heartbeat cannot open the database: {e}");
            return;
        }
    };
    let period = Duration::from_secs_f64((lease_secs / 3.0).max(0.05));
    let mut last = Instant::now();
    while !shared.stop.load(Ordering::SeqCst) {
        thread::sleep(Duration::from_millis(50).min(period));
        if last.elapsed() < period {
            continue;
        }
        last = Instant::now();
        let t = f64::from_bits(shared.time_bits.load(Ordering::SeqCst));
        let steps = shared.steps.load(Ordering::SeqCst) as i64;
        match queue.heartbeat(claim, lease_secs, t, steps) {
            Ok(Beat::Held) => {}
            Ok(Beat::CancelRequested) => control.request(StopReason::Cancel),
            Ok(Beat::Lost) => {
                tracing::warn!("case {}: lease lost; stopping this attempt", claim.case.case_id);
                control.request(StopReason::LeaseLost);
                return;
            }
            // The file under the path is not the database any more: nothing
            // written now would last. Checkpoint and stop; the worker exits.
            Err(e @ QueueError::Gone { .. }) => {
                tracing::error!("case {}: {e}", claim.case.case_id);
                *shared.gone.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                control.request(StopReason::Interrupt);
                return;
            }
            // A busy or briefly unavailable database is not a lost lease; the
            // lease is three periods long.
            Err(e) => tracing::warn!("case {}: heartbeat failed: {e}", claim.case.case_id),
        }
    }
}

/// Waits for the case directory's lock, renewing nothing: the heartbeat is
/// already running, so a long wait keeps the lease.
pub(crate) fn lock_case_dir(dir: &Path, control: &Control) -> Result<Option<File>, std::io::Error> {
    std::fs::create_dir_all(dir)?;
    let file = File::options().create(true).truncate(false).write(true).open(dir.join("lock"))?;
    let mut warned = false;
    loop {
        match file.try_lock() {
            Ok(()) => return Ok(Some(file)),
            Err(TryLockError::WouldBlock) => {
                if !warned {
                    tracing::warn!(
                        "{} is locked by another process (a previous attempt still alive?); waiting",
                        dir.display()
                    );
                    warned = true;
                }
                if control.requested().is_some() {
                    return Ok(None);
                }
                thread::sleep(Duration::from_millis(100));
            }
            Err(TryLockError::Error(e)) => return Err(e),
        }
    }
}

/// Runs one claimed attempt and records its end. Returns the recorded end
/// (None when the lease was lost and nothing was recorded).
fn run_claim(
    queue: &Queue,
    claim: &Claim,
    opts: &WorkOptions,
    pool: &rayon::ThreadPool,
    observer: &dyn Observer,
) -> Result<Option<End>, QueueError> {
    let row = &claim.case;
    let control = Control::with_interrupt(opts.interrupt.clone());
    let shared = Shared { time_bits: AtomicU64::new(row.sim_time.to_bits()), ..Default::default() };
    let note = claim.reclaimed_from.as_ref().map(|w| format!("reclaimed from {w}")).unwrap_or_default();

    let (finish, beat) = thread::scope(|s| {
        let beat = s.spawn(|| heartbeat(&opts.db, claim, opts.lease_secs, &shared, &control));
        // Set even when `attempt` unwinds: the scope joins the heartbeat first.
        let stop = SetOnDrop(&shared.stop);
        let result = attempt(claim, opts, pool, &control, &shared, observer, &note);
        drop(stop);
        (result, beat.join())
    });
    if let Some(e) = shared.gone.lock().unwrap_or_else(|p| p.into_inner()).take() {
        observer.ended(row, finish.as_ref().map(|f| f.end), "the database is gone; the checkpoint stays");
        return Err(e);
    }
    if let Err(panic) = beat {
        // The run has stopped (StopOnPanic); `work_loop` records the crash.
        std::panic::resume_unwind(panic);
    }
    let Some(finish) = finish else {
        observer.ended(row, None, "lease lost; another worker owns the case");
        return Ok(None);
    };
    if !queue.finish(claim, &finish)? {
        observer.ended(row, None, "lease lost before the end was recorded");
        return Ok(None);
    }
    if finish.end.state().ran_to_an_end() {
        record_metrics(queue, claim);
    }
    observer.ended(row, Some(finish.end), finish.reason.as_deref().unwrap_or(""));
    Ok(Some(finish.end))
}

/// Measures an ended case from its stored scene and results file
/// (`/metrics`, `/reference`) and stores the figures (scope `run`).
pub fn measure_case(queue: &Queue, row: &CaseRow) -> Result<crate::metrics::Metrics, String> {
    let case = Case::from_text(&row.scene_text, &row.scene_path, &row.overrides).map_err(|e| e.to_string())?;
    let m = crate::metrics::measure_file(&case, &row.results_path()).map_err(|e| e.to_string())?;
    queue.set_metrics(row.row, "run", &m.values(), &m.texts()).map_err(|e| e.to_string())?;
    Ok(m)
}

/// Measures the ended case (`/metrics` in its results file) and stores the
/// figures in the database. A failure is logged as an event: the case's
/// results stay as they are.
fn record_metrics(queue: &Queue, claim: &Claim) {
    let row = &claim.case;
    if let Err(e) = measure_case(queue, row) {
        tracing::warn!("case {}: metrics not recorded: {e}", row.case_id);
        let _ = queue.event(row.row, claim.attempt, "metrics_failed", &e);
    }
}

/// Runs the attempt; None when the lease was lost (nothing is to be recorded).
fn attempt(
    claim: &Claim,
    opts: &WorkOptions,
    pool: &rayon::ThreadPool,
    control: &Control,
    shared: &Shared,
    observer: &dyn Observer,
    note: &str,
) -> Option<Finish> {
    let row = &claim.case;
    // An end that did not advance the case: its progress stays as stored.
    let unchanged = |end: End, reason: String| Finish {
        end,
        reason: Some(reason),
        sim_time: row.sim_time,
        steps: row.steps,
        wall_seconds: row.wall_seconds,
    };
    let failed = |reason: String| Some(unchanged(End::Failed, reason));
    let case = match Case::from_text(&row.scene_text, &row.scene_path, &row.overrides) {
        Ok(c) => c,
        Err(e) => return failed(format!("scene no longer resolves: {e}")),
    };
    if let Err(e) = case.check_size(opts.force) {
        return failed(e.to_string());
    }
    let id = crate::campaign::case_id(&case.file);
    if id != row.case_id {
        return failed(format!(
            "the parameters now resolve to case id {id} (program defaults changed?); resubmit the manifest"
        ));
    }
    let _lock = match lock_case_dir(&row.out_dir, control) {
        Ok(Some(f)) => f,
        Ok(None) => {
            return control_end(control)
                .map(|end| unchanged(end, "stopped while waiting for the case directory lock".into()))
        }
        Err(e) => return failed(format!("cannot lock {}: {e}", row.out_dir.display())),
    };
    let job = Job {
        case: &case,
        case_id: row.case_id.clone(),
        params: crate::campaign::canonical_params(&case.file).to_string(),
        dir: row.out_dir.clone(),
        // The overrides were checked when `work` started.
        policy: row.checkpoint.overridden(opts.every_steps, opts.every_secs).unwrap_or_else(|_| row.checkpoint.clone()),
        search: opts.search,
        threads: opts.threads_per_worker,
        force: opts.force,
        fresh: false,
        control: control.clone(),
    };
    let mut display = observer.started(row, note);
    let mut progress = |p: Progress| {
        shared.time_bits.store(p.time.to_bits(), Ordering::SeqCst);
        shared.steps.store(p.steps, Ordering::SeqCst);
        display(p);
    };
    let result = catch_unwind(AssertUnwindSafe(|| pool.install(|| job::execute(&job, &mut progress))));
    drop(display);
    match result {
        Err(panic) => failed(format!("the solver panicked: {}", panic_message(&*panic))),
        Ok(Err(e @ EngineError::Mismatch { .. })) => {
            failed(format!("{e} (mpsdf work --force, or mpsdf retry --fresh)"))
        }
        Ok(Err(e)) => failed(e.to_string()),
        Ok(Ok(Executed::AlreadyEnded { step, time, end, .. })) => {
            let completed = end == "completed";
            let end_kind = if completed { End::Done } else { End::Diverged };
            Some(Finish {
                end: end_kind,
                reason: (!completed).then_some(end),
                sim_time: time,
                steps: step as i64,
                wall_seconds: row.wall_seconds,
            })
        }
        Ok(Ok(Executed::Ran(s))) => {
            let (end, reason) = match &s.outcome {
                Outcome::Completed => (End::Done, None),
                Outcome::Diverged(d) => (End::Diverged, Some(d.to_string())),
                Outcome::DivergedCell(d) => (End::Diverged, Some(d.to_string())),
                Outcome::Stopped(StopReason::Interrupt) => (
                    End::Interrupted,
                    Some(format!("interrupted at step {}, t = {:.6} s; checkpoint written", s.steps, s.time)),
                ),
                Outcome::Stopped(StopReason::Cancel) => (
                    End::Cancelled,
                    Some(format!("cancelled at step {}, t = {:.6} s; checkpoint written", s.steps, s.time)),
                ),
                Outcome::Stopped(StopReason::LeaseLost) => return None,
            };
            Some(Finish { end, reason, sim_time: s.time, steps: s.steps as i64, wall_seconds: s.total_wall_seconds })
        }
    }
}

fn control_end(control: &Control) -> Option<End> {
    match control.requested() {
        Some(StopReason::Cancel) => Some(End::Cancelled),
        Some(StopReason::LeaseLost) => None,
        _ => Some(End::Interrupted),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::queue::CaseState;

    /// A display that fails: the panic happens in the worker, outside the solver.
    struct PanickingDisplay;

    impl Observer for PanickingDisplay {
        fn started(&self, _: &CaseRow, _: &str) -> Box<dyn FnMut(Progress) + Send + '_> {
            panic!("display broke")
        }
        fn ended(&self, _: &CaseRow, _: Option<End>, _: &str) {}
    }

    fn options(db: &Path, lease_secs: f64) -> WorkOptions {
        WorkOptions {
            db: db.to_path_buf(),
            workers: 1,
            threads_per_worker: 1,
            lease_secs,
            every_steps: None,
            every_secs: None,
            force: false,
            search: SearchMethod::Cells,
            interrupt: Arc::default(),
            wait_for_running: false,
        }
    }

    #[test]
    fn a_panicking_worker_releases_its_lease_and_counts_the_crash() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("q.db");
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/dam-break.toml");
        let text = format!(
            "[campaign]\nname = \"p\"\nscene = {:?}\n[base]\nscene.spacing = 0.0146\nsolver.end_time = 0.02\n",
            scene.display().to_string()
        );
        let q = Queue::open(&db, true).unwrap();
        q.submit(&crate::campaign::parse(&text, Path::new("p.toml"), false).unwrap()).unwrap();
        let report = work(&options(&db, 60.0), &PanickingDisplay).unwrap();
        assert_eq!(report.crashed, 3, "{report:?}");
        let row = &q.cases().unwrap()[0];
        assert_eq!((row.state, row.crashes, row.attempts), (CaseState::Failed, 3, 3));
        assert_eq!((row.worker.as_deref(), row.lease_until), (None, None), "the lease is released");
        assert!(row.reason.as_deref().is_some_and(|r| r.contains("display broke")), "{:?}", row.reason);
    }

    #[test]
    fn durations_out_of_range_are_refused_by_name() {
        for bad in [1e308, f64::INFINITY, f64::NAN, 0.0, -1.0, MAX_SECS * 2.0] {
            let e = options(Path::new("x.db"), bad).validate().unwrap_err().to_string();
            assert!(e.contains("--lease-secs"), "{e}");
        }
        let o = WorkOptions { every_secs: Some(1e300), ..options(Path::new("x.db"), 60.0) };
        assert!(o.validate().unwrap_err().to_string().contains("--checkpoint-every-secs"));
        assert!(options(Path::new("x.db"), 0.5).validate().is_ok());
    }
}
