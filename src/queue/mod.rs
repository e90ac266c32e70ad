//! The case queue: a SQLite file holding campaigns, their cases, each case's
//! state and an append-only event history. Workers claim cases with a lease
//! they keep alive by heartbeat; every write names the claim's worker and
//! attempt (fencing), so a worker whose lease expired cannot overwrite the
//! newer attempt. Semantics are at-least-once; resuming from checkpoints
//! makes a re-execution a continuation. Design notes: schemas/queue.md.
//!
//! States: queued → running → done | failed | diverged, running → queued
//! (interrupted, or reclaimed after the lease expired), queued | running →
//! cancelled; `retry` puts failed, diverged and cancelled cases back in the queue.

/// The queue database a command uses when none is named (in the working directory,
/// or beside a manifest).
pub const DEFAULT_DB: &str = "mpsdf.db";

pub mod db;
pub mod report;
pub mod slurm;
pub mod state;
pub mod worker;

use std::path::{Path, PathBuf};

use rusqlite::{params, Connection, OptionalExtension, Row};
use serde::Serialize;

use crate::campaign::Campaign;
use crate::checkpoint::policy::CheckpointPolicy;
use db::{now, write_tx};
pub use state::{Cancelled, CaseState, End};

/// Why a queue operation failed.
#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    #[error("database {}: {cause}", path.display())]
    Db { path: PathBuf, cause: rusqlite::Error },
    #[error("{}: {cause}", path.display())]
    Io { path: PathBuf, cause: std::io::Error },
    #[error("no database at {} (submit a manifest first, or pass --db; submit puts it beside the manifest)", path.display())]
    NoDatabase { path: PathBuf },
    #[error("database {}: directory {} does not exist (only the file is created)", path.display(), dir.display())]
    NoDirectory { path: PathBuf, dir: PathBuf },
    #[error("database {} was {how} while this worker ran; stopping (results and checkpoints stay in runs/; submit the manifests again to queue their cases)", path.display())]
    Gone { path: PathBuf, how: &'static str },
    #[error("{0}")]
    Invalid(String),
    #[error("database {}: schema version {found} is newer than this program's {supported}; upgrade mpsdf", path.display())]
    NewerSchema { path: PathBuf, found: i64, supported: i64 },
    #[error("no case id starts with `{prefix}`")]
    NoSuchCase { prefix: String },
    #[error("case id prefix `{prefix}` is ambiguous: {}", matches.join(", "))]
    Ambiguous { prefix: String, matches: Vec<String> },
    #[error("case {case_id} is {state}: cannot {action}")]
    BadState { case_id: String, state: CaseState, action: String },
    #[error("case {case_id}: stored {field} does not parse: {message}")]
    Corrupt { case_id: String, field: String, message: String },
}

impl QueueError {
    /// Whether the user's input is at fault (a wrong id, path or argument),
    /// rather than the database or the machine: the CLI exits 2 for these.
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            QueueError::NoSuchCase { .. }
                | QueueError::Ambiguous { .. }
                | QueueError::NoDatabase { .. }
                | QueueError::NoDirectory { .. }
                | QueueError::BadState { .. }
                | QueueError::Invalid(_)
        )
    }
}

/// One stored metric of a case.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Metric {
    pub scope: String,
    pub name: String,
    pub value: Option<f64>,
    pub text: Option<String>,
}

/// A case's row.
#[derive(Clone, Debug, Serialize)]
pub struct CaseRow {
    #[serde(skip)]
    pub row: i64,
    pub case_id: String,
    pub campaign: String,
    pub label: String,
    pub state: CaseState,
    /// Canonical resolved parameters.
    pub params: serde_json::Value,
    pub overrides: Vec<(String, String)>,
    pub scene_path: String,
    #[serde(skip)]
    pub scene_text: String,
    pub checkpoint: CheckpointPolicy,
    /// Simulated end time (s).
    pub end_time: f64,
    pub out_dir: PathBuf,
    pub attempts: i64,
    /// Attempts whose worker died (lease expired).
    pub crashes: i64,
    pub max_crashes: i64,
    pub worker: Option<String>,
    /// Unix time (s) until which the running worker holds the case.
    pub lease_until: Option<f64>,
    pub heartbeat_at: Option<f64>,
    pub cancel_requested: bool,
    /// Simulated time reached (s), as of the last heartbeat or end.
    pub sim_time: f64,
    pub steps: i64,
    /// Wall-clock seconds of all finished attempts (s).
    pub wall_seconds: f64,
    pub attempt_started_at: Option<f64>,
    pub attempt_sim_time: Option<f64>,
    pub reason: Option<String>,
    pub created_at: f64,
    pub started_at: Option<f64>,
    pub ended_at: Option<f64>,
}

impl CaseRow {
    pub fn results_path(&self) -> PathBuf {
        crate::engine::job::results_path(&self.out_dir)
    }

    /// The fields `status` shows.
    pub fn status(&self) -> CaseStatus {
        CaseStatus {
            case_id: self.case_id.clone(),
            label: self.label.clone(),
            campaign: self.campaign.clone(),
            state: self.state,
            sim_time: self.sim_time,
            end_time: self.end_time,
            steps: self.steps,
            wall_seconds: self.wall_seconds,
            attempt_started_at: self.attempt_started_at,
            attempt_sim_time: self.attempt_sim_time,
            attempts: self.attempts,
            worker: self.worker.clone(),
            reason: self.reason.clone(),
            out_dir: self.out_dir.clone(),
        }
    }
}

/// A case as `status` lists it: no parameters or scene text, so that a
/// 100,000-case database lists in little memory.
#[derive(Clone, Debug)]
pub struct CaseStatus {
    pub case_id: String,
    pub label: String,
    pub campaign: String,
    pub state: CaseState,
    /// Simulated time reached and the end time (s).
    pub sim_time: f64,
    pub end_time: f64,
    pub steps: i64,
    /// Wall-clock seconds of all finished attempts (s).
    pub wall_seconds: f64,
    pub attempt_started_at: Option<f64>,
    pub attempt_sim_time: Option<f64>,
    pub attempts: i64,
    pub worker: Option<String>,
    pub reason: Option<String>,
    pub out_dir: PathBuf,
}

impl CaseStatus {
    const COLUMNS: &str = "c.case_id, c.label, g.name, c.state, c.sim_time, c.end_time, c.steps, c.wall_seconds, \
        c.attempt_started_at, c.attempt_sim_time, c.attempts, c.worker, c.reason, c.out_dir";

    fn from_row(r: &Row) -> rusqlite::Result<CaseStatus> {
        Ok(CaseStatus {
            case_id: r.get(0)?,
            label: r.get(1)?,
            campaign: r.get(2)?,
            state: r.get(3)?,
            sim_time: r.get(4)?,
            end_time: r.get(5)?,
            steps: r.get(6)?,
            wall_seconds: r.get(7)?,
            attempt_started_at: r.get(8)?,
            attempt_sim_time: r.get(9)?,
            attempts: r.get(10)?,
            worker: r.get(11)?,
            reason: r.get(12)?,
            out_dir: PathBuf::from(r.get::<_, String>(13)?),
        })
    }

    pub fn results_path(&self) -> PathBuf {
        crate::engine::job::results_path(&self.out_dir)
    }

    /// Wall seconds (s) including the running attempt so far, as of Unix time `at`.
    pub fn wall_so_far(&self, at: f64) -> f64 {
        match (self.state, self.attempt_started_at) {
            (CaseState::Running, Some(t0)) => self.wall_seconds + (at - t0).max(0.0),
            _ => self.wall_seconds,
        }
    }

    /// Estimated wall seconds left for a running case, from this attempt's rate.
    pub fn eta_seconds(&self, at: f64) -> Option<f64> {
        let (started, t0) = (self.attempt_started_at?, self.attempt_sim_time?);
        let rate = (self.sim_time - t0) / (at - started).max(1e-9);
        (self.state == CaseState::Running && rate > 0.0).then(|| (self.end_time - self.sim_time).max(0.0) / rate)
    }
}

const CASE_COLUMNS: &str = "c.id, c.case_id, g.name, c.label, c.state, c.params_json, c.overrides_json, c.scene_path, c.scene_text, \
    c.checkpoint_json, c.end_time, c.out_dir, c.attempts, c.crashes, c.max_crashes, c.worker, c.lease_until, c.heartbeat_at, \
    c.cancel_requested, c.sim_time, c.steps, c.wall_seconds, c.attempt_started_at, c.attempt_sim_time, c.reason, c.created_at, \
    c.started_at, c.ended_at";

/// Raw columns of a case row; the JSON fields are parsed by [`CaseRow::from_raw`].
struct Raw {
    row: CaseRow,
    params_json: String,
    overrides_json: String,
    checkpoint_json: String,
}

fn raw_case(r: &Row) -> rusqlite::Result<Raw> {
    Ok(Raw {
        params_json: r.get(5)?,
        overrides_json: r.get(6)?,
        checkpoint_json: r.get(9)?,
        row: CaseRow {
            row: r.get(0)?,
            case_id: r.get(1)?,
            campaign: r.get(2)?,
            label: r.get(3)?,
            state: r.get(4)?,
            params: serde_json::Value::Null,
            overrides: Vec::new(),
            scene_path: r.get(7)?,
            scene_text: r.get(8)?,
            checkpoint: CheckpointPolicy::default(),
            end_time: r.get(10)?,
            out_dir: PathBuf::from(r.get::<_, String>(11)?),
            attempts: r.get(12)?,
            crashes: r.get(13)?,
            max_crashes: r.get(14)?,
            worker: r.get(15)?,
            lease_until: r.get(16)?,
            heartbeat_at: r.get(17)?,
            cancel_requested: r.get::<_, i64>(18)? != 0,
            sim_time: r.get(19)?,
            steps: r.get(20)?,
            wall_seconds: r.get(21)?,
            attempt_started_at: r.get(22)?,
            attempt_sim_time: r.get(23)?,
            reason: r.get(24)?,
            created_at: r.get(25)?,
            started_at: r.get(26)?,
            ended_at: r.get(27)?,
        },
    })
}

impl Raw {
    fn parse(self) -> Result<CaseRow, QueueError> {
        let mut row = self.row;
        let corrupt = |field: &str, e: serde_json::Error| QueueError::Corrupt {
            case_id: row.case_id.clone(),
            field: field.into(),
            message: e.to_string(),
        };
        row.params = serde_json::from_str(&self.params_json).map_err(|e| corrupt("params_json", e))?;
        row.overrides = serde_json::from_str(&self.overrides_json).map_err(|e| corrupt("overrides_json", e))?;
        row.checkpoint = serde_json::from_str(&self.checkpoint_json).map_err(|e| corrupt("checkpoint_json", e))?;
        Ok(row)
    }
}

/// One entry of a case's history.
#[derive(Clone, Debug, Serialize)]
pub struct Event {
    pub attempt: i64,
    /// Unix time (s).
    pub at: f64,
    pub kind: String,
    pub detail: String,
}

/// What `submit` did with one case.
#[derive(Clone, Debug, Serialize)]
pub struct Submitted {
    pub case_id: String,
    pub label: String,
    /// False when the case was already in the database (nothing added).
    pub added: bool,
    pub state: CaseState,
}

/// A claimed case: the row as claimed and the fencing token.
#[derive(Clone, Debug)]
pub struct Claim {
    pub case: CaseRow,
    pub worker: String,
    pub attempt: i64,
    /// The worker whose lease had expired, when this claim took the case over.
    pub reclaimed_from: Option<String>,
}

/// How an attempt ended, as recorded.
#[derive(Clone, Debug)]
pub struct Finish {
    pub end: End,
    pub reason: Option<String>,
    pub sim_time: f64,
    pub steps: i64,
    /// Wall seconds of all attempts so far (s).
    pub wall_seconds: f64,
}

/// What a heartbeat learned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Beat {
    Held,
    CancelRequested,
    /// The lease is gone (expired and taken, or the row changed): stop.
    Lost,
}

/// The database file as opened: device and inode, and the largest length
/// seen. SQLite keeps writing to a file unlinked or truncated under it (a
/// worker went on "finishing" cases into a deleted database), so every
/// write transaction first checks that the path is still this file.
#[derive(Debug)]
struct Identity {
    dev: u64,
    ino: u64,
    /// The file never shrinks (no VACUUM here): shorter means truncated.
    len: std::sync::atomic::AtomicU64,
}

impl Identity {
    fn of(path: &Path) -> Result<Identity, QueueError> {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(path).map_err(|cause| QueueError::Io { path: path.to_path_buf(), cause })?;
        Ok(Identity { dev: m.dev(), ino: m.ino(), len: m.len().into() })
    }

    fn check(&self, path: &Path) -> Result<(), QueueError> {
        use std::os::unix::fs::MetadataExt;
        use std::sync::atomic::Ordering;
        let gone = |how| Err(QueueError::Gone { path: path.to_path_buf(), how });
        match std::fs::metadata(path) {
            Err(_) => gone("deleted"),
            Ok(m) if (m.dev(), m.ino()) != (self.dev, self.ino) => gone("replaced"),
            Ok(m) if m.len() < self.len.load(Ordering::Relaxed) => gone("truncated"),
            Ok(m) => {
                self.len.fetch_max(m.len(), Ordering::Relaxed);
                Ok(())
            }
        }
    }
}

/// A connection to the queue database.
pub struct Queue {
    conn: Connection,
    path: PathBuf,
    identity: Identity,
}

impl Queue {
    /// Opens the database at `path`; `create` makes it if missing.
    pub fn open(path: &Path, create: bool) -> Result<Queue, QueueError> {
        let conn = db::open(path, create)?;
        Ok(Queue { conn, path: path.to_path_buf(), identity: Identity::of(path)? })
    }

    /// Opens an existing database for queries (`status`, `show`, `export`):
    /// works in a read-only directory. Writes through it fail.
    pub fn open_read_only(path: &Path) -> Result<Queue, QueueError> {
        let conn = db::open_read_only(path)?;
        Ok(Queue { conn, path: path.to_path_buf(), identity: Identity::of(path)? })
    }

    /// A write transaction on the file this queue opened (see [`Identity`]).
    fn tx<T>(&self, f: impl FnOnce(&Connection) -> Result<T, QueueError>) -> Result<T, QueueError> {
        self.identity.check(&self.path)?;
        write_tx(&self.conn, &self.path, f)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn err(&self) -> impl Fn(rusqlite::Error) -> QueueError + '_ {
        move |cause| QueueError::Db { path: self.path.clone(), cause }
    }

    /// Directory where a case's results and checkpoints go: `runs/<case id>`
    /// beside the database.
    pub fn runs_dir(&self) -> PathBuf {
        let dir = self.path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf()).join("runs")
    }

    /// Enqueues every case of `campaign` not already in the database, in one
    /// transaction (all or nothing).
    pub fn submit(&self, campaign: &Campaign) -> Result<Vec<Submitted>, QueueError> {
        let err = self.err();
        let runs = self.runs_dir();
        let at = now();
        self.tx(|c| {
            let manifest_path = campaign.manifest_path.display().to_string();
            let existing: Option<i64> = c
                .query_row(
                    "SELECT id FROM campaigns WHERE name = ?1 AND manifest_path = ?2 AND manifest_text = ?3",
                    params![campaign.name, manifest_path, campaign.manifest_text],
                    |r| r.get(0),
                )
                .optional()
                .map_err(&err)?;
            let campaign_row = match existing {
                Some(id) => id,
                None => {
                    c.execute(
                        "INSERT INTO campaigns(name, manifest_path, manifest_text, submitted_at) VALUES (?1, ?2, ?3, ?4)",
                        params![campaign.name, manifest_path, campaign.manifest_text, at],
                    )
                    .map_err(&err)?;
                    c.last_insert_rowid()
                }
            };
            let policy = serde_json::to_string(&campaign.checkpoint).unwrap_or_default();
            let mut out = Vec::new();
            for p in &campaign.cases {
                let params_json = p.params.to_string();
                let overrides = serde_json::to_string(&p.overrides).unwrap_or_default();
                let out_dir = runs.join(&p.case_id).display().to_string();
                // Cached statements: parsed once for the whole sweep.
                let added = c
                    .prepare_cached(
                        "INSERT INTO cases(case_id, campaign_id, label, params_json, overrides_json, scene_path, scene_text, checkpoint_json, \
                         end_time, out_dir, state, created_at, updated_at) \
                         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, 'queued', ?11, ?11) ON CONFLICT(case_id) DO NOTHING",
                    )
                    .and_then(|mut s| {
                        s.execute(params![
                            p.case_id,
                            campaign_row,
                            p.label,
                            params_json,
                            overrides,
                            p.case.source_path,
                            p.case.source_text,
                            policy,
                            p.case.file.solver.end_time,
                            out_dir,
                            at
                        ])
                    })
                    .map_err(&err)?
                    == 1;
                let (row, state): (i64, CaseState) = c
                    .prepare_cached("SELECT id, state FROM cases WHERE case_id = ?1")
                    .and_then(|mut s| s.query_row([&p.case_id], |r| Ok((r.get(0)?, r.get(1)?))))
                    .map_err(&err)?;
                c.prepare_cached("INSERT OR IGNORE INTO campaign_cases(campaign_id, case_row) VALUES (?1, ?2)")
                    .and_then(|mut s| s.execute(params![campaign_row, row]))
                    .map_err(&err)?;
                if added {
                    insert_event(c, &self.path, row, 0, "submitted", &format!("campaign {}", campaign.name))?;
                }
                out.push(Submitted { case_id: p.case_id.clone(), label: p.label.clone(), added, state });
            }
            Ok(out)
        })
    }

    /// Claims the oldest queued case, or a running one whose lease expired
    /// (its worker died): one `UPDATE … RETURNING` inside `BEGIN IMMEDIATE`.
    /// A case whose workers died `max_crashes` times is failed instead.
    pub fn claim(&self, worker: &str, lease_secs: f64) -> Result<Option<Claim>, QueueError> {
        let err = self.err();
        let at = now();
        self.tx(|c| {
            let dead: Vec<(i64, i64, Option<String>)> = c
                .prepare(
                    "UPDATE cases SET state = 'failed', crashes = crashes + 1, reason = 'worker ' || COALESCE(worker, '?') || \
                     ' stopped heartbeating; ' || (crashes + 1) || ' attempts lost', worker = NULL, lease_until = NULL, ended_at = ?1, updated_at = ?1 \
                     WHERE state = 'running' AND lease_until < ?1 AND crashes + 1 >= max_crashes RETURNING id, attempts, reason",
                )
                .and_then(|mut s| s.query_map([at], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?.collect())
                .map_err(&err)?;
            for (row, attempt, reason) in dead {
                insert_event(c, &self.path, row, attempt, "failed", reason.as_deref().unwrap_or(""))?;
            }
            let claimed: Option<(i64, i64, Option<String>)> = c
                .query_row(
                    "UPDATE cases SET crashes = crashes + (state = 'running'), \
                       reclaimed_from = CASE WHEN state = 'running' THEN worker END, \
                       state = 'running', worker = ?2, attempts = attempts + 1, lease_until = ?1 + ?3, heartbeat_at = ?1, \
                       attempt_started_at = ?1, attempt_sim_time = sim_time, started_at = COALESCE(started_at, ?1), updated_at = ?1 \
                     WHERE id = (SELECT id FROM cases WHERE (state = 'queued' OR (state = 'running' AND lease_until < ?1)) \
                                 AND cancel_requested = 0 ORDER BY id LIMIT 1) \
                     RETURNING id, attempts, reclaimed_from",
                    params![at, worker, lease_secs],
                    |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
                )
                .optional()
                .map_err(&err)?;
            let Some((row, attempt, reclaimed_from)) = claimed else { return Ok(None) };
            let detail = match &reclaimed_from {
                Some(w) => format!("worker {worker}, reclaimed from {w} whose lease expired"),
                None => format!("worker {worker}"),
            };
            insert_event(c, &self.path, row, attempt, "claimed", &detail)?;
            let case = self.case_by_row(c, row)?;
            Ok(Some(Claim { case, worker: worker.to_string(), attempt, reclaimed_from }))
        })
    }

    /// Extends the lease and records progress; fenced by worker and attempt.
    pub fn heartbeat(&self, claim: &Claim, lease_secs: f64, sim_time: f64, steps: i64) -> Result<Beat, QueueError> {
        let err = self.err();
        let at = now();
        self.tx(|c| {
            let cancel: Option<i64> = c
                .query_row(
                    "UPDATE cases SET lease_until = ?1 + ?2, heartbeat_at = ?1, sim_time = ?3, steps = ?4, updated_at = ?1 \
                     WHERE id = ?5 AND worker = ?6 AND attempts = ?7 AND state = 'running' RETURNING cancel_requested",
                    params![at, lease_secs, sim_time, steps, claim.case.row, claim.worker, claim.attempt],
                    |r| r.get(0),
                )
                .optional()
                .map_err(&err)?;
            Ok(match cancel {
                None => Beat::Lost,
                Some(0) => Beat::Held,
                Some(_) => Beat::CancelRequested,
            })
        })
    }

    /// Records how the attempt ended; false (and nothing written) when the
    /// claim is no longer the case's current attempt.
    pub fn finish(&self, claim: &Claim, f: &Finish) -> Result<bool, QueueError> {
        let err = self.err();
        let at = now();
        self.tx(|c| {
            let ended = if f.end == End::Interrupted { None } else { Some(at) };
            let n = c
                .execute(
                    "UPDATE cases SET state = ?1, reason = ?2, sim_time = ?3, steps = ?4, wall_seconds = ?5, worker = NULL, \
                     lease_until = NULL, cancel_requested = 0, ended_at = ?6, updated_at = ?7 \
                     WHERE id = ?8 AND worker = ?9 AND attempts = ?10 AND state = 'running'",
                    params![f.end.state(), f.reason, f.sim_time, f.steps, f.wall_seconds, ended, at, claim.case.row, claim.worker, claim.attempt],
                )
                .map_err(&err)?;
            if n == 1 {
                insert_event(c, &self.path, claim.case.row, claim.attempt, f.end.event_kind(), f.reason.as_deref().unwrap_or(""))?;
            }
            Ok(n == 1)
        })
    }

    /// Ends an attempt whose worker panicked: the lease is released and the
    /// crash counted; the case goes back in the queue, or fails once its
    /// workers have crashed `max_crashes` times. False (nothing written)
    /// when the claim is no longer the case's current attempt.
    pub fn crashed(&self, claim: &Claim, reason: &str) -> Result<bool, QueueError> {
        let err = self.err();
        let at = now();
        self.tx(|c| {
            // Every expression of an UPDATE sees the row as it was.
            let state: Option<CaseState> = c
                .query_row(
                    "UPDATE cases SET crashes = crashes + 1, \
                       state = CASE WHEN crashes + 1 >= max_crashes THEN 'failed' ELSE 'queued' END, \
                       ended_at = CASE WHEN crashes + 1 >= max_crashes THEN ?1 END, \
                       reason = ?2, worker = NULL, lease_until = NULL, cancel_requested = 0, updated_at = ?1 \
                     WHERE id = ?3 AND worker = ?4 AND attempts = ?5 AND state = 'running' RETURNING state",
                    params![at, reason, claim.case.row, claim.worker, claim.attempt],
                    |r| r.get(0),
                )
                .optional()
                .map_err(&err)?;
            if let Some(state) = state {
                insert_event(c, &self.path, claim.case.row, claim.attempt, "crashed", reason)?;
                if state == CaseState::Failed {
                    insert_event(c, &self.path, claim.case.row, claim.attempt, "failed", "too many crashed attempts")?;
                }
            }
            Ok(state.is_some())
        })
    }

    /// Appends to a case's history.
    pub fn event(&self, row: i64, attempt: i64, kind: &str, detail: &str) -> Result<(), QueueError> {
        self.tx(|c| insert_event(c, &self.path, row, attempt, kind, detail))
    }

    fn case_by_row(&self, c: &Connection, row: i64) -> Result<CaseRow, QueueError> {
        let sql =
            format!("SELECT {CASE_COLUMNS} FROM cases c JOIN campaigns g ON g.id = c.campaign_id WHERE c.id = ?1");
        c.query_row(&sql, [row], raw_case).map_err(self.err())?.parse()
    }

    /// Every case, in submission order.
    pub fn cases(&self) -> Result<Vec<CaseRow>, QueueError> {
        let sql = format!("SELECT {CASE_COLUMNS} FROM cases c JOIN campaigns g ON g.id = c.campaign_id ORDER BY c.id");
        let raws: Vec<Raw> =
            self.conn.prepare(&sql).and_then(|mut s| s.query_map([], raw_case)?.collect()).map_err(self.err())?;
        raws.into_iter().map(Raw::parse).collect()
    }

    /// Calls `f` with each case in submission order, at most `limit` of them,
    /// streaming the rows (nothing but the listed fields is read).
    pub fn each_status(&self, limit: Option<usize>, mut f: impl FnMut(CaseStatus)) -> Result<(), QueueError> {
        let sql = format!(
            "SELECT {} FROM cases c JOIN campaigns g ON g.id = c.campaign_id ORDER BY c.id LIMIT ?1",
            CaseStatus::COLUMNS
        );
        let limit = limit.map_or(-1, |n| i64::try_from(n).unwrap_or(i64::MAX));
        let mut stmt = self.conn.prepare(&sql).map_err(self.err())?;
        let rows = stmt.query_map([limit], CaseStatus::from_row).map_err(self.err())?;
        for row in rows {
            f(row.map_err(self.err())?);
        }
        Ok(())
    }

    /// The case whose id starts with `prefix` (like git's abbreviated hashes).
    pub fn resolve(&self, prefix: &str) -> Result<CaseRow, QueueError> {
        let prefix = prefix.trim().to_ascii_lowercase();
        let sql = format!("SELECT {CASE_COLUMNS} FROM cases c JOIN campaigns g ON g.id = c.campaign_id WHERE substr(c.case_id, 1, ?2) = ?1 ORDER BY c.id");
        let mut raws: Vec<Raw> = self
            .conn
            .prepare(&sql)
            .and_then(|mut s| s.query_map(params![prefix, prefix.chars().count() as i64], raw_case)?.collect())
            .map_err(self.err())?;
        match raws.len() {
            0 => Err(QueueError::NoSuchCase { prefix }),
            1 => raws.remove(0).parse(),
            _ => Err(QueueError::Ambiguous { prefix, matches: raws.iter().map(|r| r.row.case_id.clone()).collect() }),
        }
    }

    /// A case's history, oldest first.
    pub fn events(&self, row: i64) -> Result<Vec<Event>, QueueError> {
        self.conn
            .prepare("SELECT attempt, at, kind, detail FROM events WHERE case_row = ?1 ORDER BY id")
            .and_then(|mut s| {
                s.query_map([row], |r| {
                    Ok(Event { attempt: r.get(0)?, at: r.get(1)?, kind: r.get(2)?, detail: r.get(3)? })
                })?
                .collect()
            })
            .map_err(self.err())
    }

    /// Puts a failed, diverged or cancelled case back in the queue and
    /// prepares its checkpoints: `fresh` removes them all (the case starts
    /// over); otherwise only those that mark the run as ended, so it resumes
    /// from the newest periodic one.
    pub fn retry_case(&self, case: &CaseRow, fresh: bool) -> Result<(), QueueError> {
        self.retry(case)?;
        // Not running (retry checked the state), so nothing writes there now.
        let store = crate::checkpoint::store::Store::at(&crate::engine::job::checkpoint_dir(&case.out_dir));
        if fresh {
            let dir = crate::engine::job::checkpoint_dir(&case.out_dir);
            store.clear().map_err(|e| QueueError::Io { path: dir, cause: std::io::Error::other(e.to_string()) })?;
        } else {
            for e in store.list().into_iter().rev() {
                match crate::checkpoint::read(&e.path) {
                    Ok(c) if c.header.run.finished => {
                        let _ = std::fs::remove_file(&e.path);
                    }
                    _ => break,
                }
            }
        }
        Ok(())
    }

    /// Puts a failed, diverged or cancelled case back in the queue (its
    /// checkpoints as they are: see [`Queue::retry_case`]).
    pub fn retry(&self, case: &CaseRow) -> Result<(), QueueError> {
        let err = self.err();
        let at = now();
        self.tx(|c| {
            let n = c
                .execute(
                    "UPDATE cases SET state = 'queued', reason = NULL, crashes = 0, cancel_requested = 0, ended_at = NULL, updated_at = ?1 \
                     WHERE id = ?2 AND state IN ('failed', 'diverged', 'cancelled')",
                    params![at, case.row],
                )
                .map_err(&err)?;
            if n == 0 {
                return Err(QueueError::BadState { case_id: case.case_id.clone(), state: current_state(c, &self.path, case.row)?, action: "retry (only failed, diverged or cancelled cases)".into() });
            }
            insert_event(c, &self.path, case.row, case.attempts, "retry", "")
        })
    }

    /// Cancels a queued case at once, or asks the worker of a running one to
    /// checkpoint and stop. Returns the state it left the case in.
    pub fn cancel(&self, case: &CaseRow) -> Result<Cancelled, QueueError> {
        let err = self.err();
        let at = now();
        self.tx(|c| {
            let state = current_state(c, &self.path, case.row)?;
            match state {
                CaseState::Queued => {
                    c.execute("UPDATE cases SET state = 'cancelled', ended_at = ?1, updated_at = ?1, reason = 'cancelled' WHERE id = ?2", params![at, case.row]).map_err(&err)?;
                    insert_event(c, &self.path, case.row, case.attempts, "cancelled", "while queued")?;
                    Ok(Cancelled::AtOnce)
                }
                CaseState::Running => {
                    c.execute("UPDATE cases SET cancel_requested = 1, updated_at = ?1 WHERE id = ?2", params![at, case.row]).map_err(&err)?;
                    insert_event(c, &self.path, case.row, case.attempts, "cancel-requested", "")?;
                    Ok(Cancelled::Requested)
                }
                _ => Err(QueueError::BadState { case_id: case.case_id.clone(), state, action: "cancel".into() }),
            }
        })
    }

    /// Running cases, by any worker: (case id, lease end in Unix s).
    pub fn running(&self) -> Result<Vec<(String, f64)>, QueueError> {
        self.conn
            .prepare("SELECT case_id, COALESCE(lease_until, 0) FROM cases WHERE state = 'running' ORDER BY id")
            .and_then(|mut s| s.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect())
            .map_err(self.err())
    }

    /// Replaces a case's metrics of one scope: `run` (measured when the case
    /// ended) or `vs_case` (against a campaign's reference case, by
    /// `mpsdf report`). Numbers go to `value` (NaN as NULL), words to `text`.
    pub fn set_metrics(
        &self,
        row: i64,
        scope: &str,
        values: &[(String, f64)],
        texts: &[(String, String)],
    ) -> Result<(), QueueError> {
        let err = self.err();
        self.tx(|c| {
            c.execute("DELETE FROM metrics WHERE case_row = ?1 AND scope = ?2", params![row, scope]).map_err(&err)?;
            let mut ins = c
                .prepare("INSERT INTO metrics(case_row, scope, name, value, text) VALUES (?1, ?2, ?3, ?4, ?5)")
                .map_err(&err)?;
            for (name, v) in values {
                ins.execute(params![row, scope, name, v.is_finite().then_some(*v), Option::<String>::None])
                    .map_err(&err)?;
            }
            for (name, t) in texts {
                ins.execute(params![row, scope, name, Option::<f64>::None, t]).map_err(&err)?;
            }
            Ok(())
        })
    }

    /// A case's metrics: (scope, name, value, text), by scope and name.
    pub fn metrics(&self, row: i64) -> Result<Vec<Metric>, QueueError> {
        self.conn
            .prepare("SELECT scope, name, value, text FROM metrics WHERE case_row = ?1 ORDER BY scope, name")
            .and_then(|mut s| {
                s.query_map([row], |r| {
                    Ok(Metric { scope: r.get(0)?, name: r.get(1)?, value: r.get(2)?, text: r.get(3)? })
                })?
                .collect()
            })
            .map_err(self.err())
    }

    /// Cases per state.
    pub fn counts(&self) -> Result<Vec<(CaseState, i64)>, QueueError> {
        self.conn
            .prepare("SELECT state, count(*) FROM cases GROUP BY state ORDER BY state")
            .and_then(|mut s| s.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect())
            .map_err(self.err())
    }
}

fn current_state(c: &Connection, path: &Path, row: i64) -> Result<CaseState, QueueError> {
    c.query_row("SELECT state FROM cases WHERE id = ?1", [row], |r| r.get(0))
        .map_err(|cause| QueueError::Db { path: path.to_path_buf(), cause })
}

fn insert_event(
    c: &Connection,
    path: &Path,
    row: i64,
    attempt: i64,
    kind: &str,
    detail: &str,
) -> Result<(), QueueError> {
    c.prepare_cached("INSERT INTO events(case_row, attempt, at, kind, detail) VALUES (?1, ?2, ?3, ?4, ?5)")
        .and_then(|mut s| s.execute(params![row, attempt, now(), kind, detail]))
        .map(|_| ())
        .map_err(|cause| QueueError::Db { path: path.to_path_buf(), cause })
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn campaign(n: usize) -> Campaign {
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/dam-break.toml");
        let values: Vec<String> = (0..n).map(|k| format!("{}", 0.01 + 0.01 * k as f64)).collect();
        let text = format!(
            "[campaign]\nname = \"t\"\nscene = {:?}\n[base]\nscene.spacing = 0.0146\n[[sweep]]\nsolver.courant = [{}]\n",
            scene.display().to_string(),
            values.join(", ")
        );
        crate::campaign::parse(&text, Path::new("t.toml"), false).unwrap()
    }

    #[test]
    fn schema_is_created_migrated_once_and_a_newer_one_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.db");
        assert!(matches!(Queue::open(&path, false), Err(QueueError::NoDatabase { .. })));
        let q = Queue::open(&path, true).unwrap();
        let v: i64 = q.conn.query_row("PRAGMA user_version", [], |r| r.get(0)).unwrap();
        assert_eq!(v, db::SCHEMA_VERSION);
        let mode: String = q.conn.query_row("PRAGMA journal_mode", [], |r| r.get(0)).unwrap();
        assert_eq!(mode, "wal");
        q.submit(&campaign(2)).unwrap();
        drop(q);
        let q = Queue::open(&path, false).unwrap();
        assert_eq!(q.cases().unwrap().len(), 2, "reopening keeps the data");
        q.conn.execute_batch("PRAGMA user_version = 99").unwrap();
        drop(q);
        assert!(matches!(Queue::open(&path, false), Err(QueueError::NewerSchema { found: 99, .. })));
    }

    #[test]
    fn an_expired_lease_is_taken_over_and_the_old_attempt_is_fenced_out() {
        let dir = tempfile::tempdir().unwrap();
        let q = Queue::open(&dir.path().join("q.db"), true).unwrap();
        q.submit(&campaign(1)).unwrap();
        let a = q.claim("A", 0.0).unwrap().unwrap(); // a lease that has already expired
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = q.claim("B", 60.0).unwrap().unwrap();
        assert_eq!(b.case.case_id, a.case.case_id);
        assert_eq!(b.reclaimed_from.as_deref(), Some("A"));
        assert_eq!((a.attempt, b.attempt), (1, 2));
        assert!(q.claim("C", 60.0).unwrap().is_none(), "a live lease is not taken");
        assert_eq!(q.heartbeat(&a, 60.0, 0.1, 10).unwrap(), Beat::Lost);
        let done = Finish { end: End::Done, reason: None, sim_time: 0.4, steps: 99, wall_seconds: 1.0 };
        assert!(!q.finish(&a, &done).unwrap(), "the zombie's result is not recorded");
        assert_eq!(q.heartbeat(&b, 60.0, 0.2, 20).unwrap(), Beat::Held);
        q.cancel(&b.case).unwrap();
        assert_eq!(q.heartbeat(&b, 60.0, 0.2, 20).unwrap(), Beat::CancelRequested);
        assert!(q.finish(&b, &done).unwrap());
        let row = q.resolve(&b.case.case_id).unwrap();
        assert_eq!((row.state, row.crashes, row.attempts), (CaseState::Done, 1, 2));
    }

    #[test]
    fn a_case_that_keeps_losing_its_worker_fails_after_max_crashes() {
        let dir = tempfile::tempdir().unwrap();
        let q = Queue::open(&dir.path().join("q.db"), true).unwrap();
        q.submit(&campaign(1)).unwrap();
        for k in 0..3 {
            let c = q.claim(&format!("w{k}"), 0.0).unwrap();
            assert!(c.is_some(), "attempt {k}");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(q.claim("w3", 60.0).unwrap().is_none());
        let row = &q.cases().unwrap()[0];
        assert_eq!(row.state, CaseState::Failed);
        assert!(row.reason.as_deref().unwrap().contains("stopped heartbeating"), "{:?}", row.reason);
        q.retry(row).unwrap();
        assert!(q.claim("w4", 60.0).unwrap().is_some(), "retry resets the crash count");
    }

    #[test]
    fn prefixes_resolve_like_git() {
        let dir = tempfile::tempdir().unwrap();
        let q = Queue::open(&dir.path().join("q.db"), true).unwrap();
        let s = q.submit(&campaign(3)).unwrap();
        let id = &s[0].case_id;
        assert_eq!(&q.resolve(&id[..6]).unwrap().case_id, id);
        assert_eq!(&q.resolve(&id.to_uppercase()).unwrap().case_id, id);
        assert!(matches!(q.resolve(""), Err(QueueError::Ambiguous { .. })));
        assert!(matches!(q.resolve("not-hex"), Err(QueueError::NoSuchCase { .. })));
    }
}
