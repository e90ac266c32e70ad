//! The SQLite file: connection setup (WAL, busy timeout, foreign keys), the
//! schema and its migrations by `PRAGMA user_version`. Layout and failure
//! cases: schemas/queue.md.

use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use rusqlite::Connection;

use super::QueueError;

/// Schema version this program writes (`PRAGMA user_version`).
pub const SCHEMA_VERSION: i64 = 3;

/// Migrations in order; entry k takes the schema from version k to k + 1.
const MIGRATIONS: &[&str] = &[r#"
CREATE TABLE campaigns(
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL,
  manifest_path TEXT NOT NULL,
  manifest_text TEXT NOT NULL,
  submitted_at REAL NOT NULL
);
CREATE TABLE cases(
  id INTEGER PRIMARY KEY,
  case_id TEXT NOT NULL UNIQUE,
  campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
  label TEXT NOT NULL,
  params_json TEXT NOT NULL,
  overrides_json TEXT NOT NULL,
  scene_path TEXT NOT NULL,
  scene_text TEXT NOT NULL,
  checkpoint_json TEXT NOT NULL,
  end_time REAL NOT NULL,
  out_dir TEXT NOT NULL,
  state TEXT NOT NULL CHECK(state IN ('queued','running','done','failed','diverged','cancelled')),
  attempts INTEGER NOT NULL DEFAULT 0,
  crashes INTEGER NOT NULL DEFAULT 0,
  max_crashes INTEGER NOT NULL DEFAULT 3,
  worker TEXT,
  reclaimed_from TEXT,
  lease_until REAL,
  heartbeat_at REAL,
  cancel_requested INTEGER NOT NULL DEFAULT 0,
  sim_time REAL NOT NULL DEFAULT 0,
  steps INTEGER NOT NULL DEFAULT 0,
  wall_seconds REAL NOT NULL DEFAULT 0,
  attempt_started_at REAL,
  attempt_sim_time REAL,
  reason TEXT,
  created_at REAL NOT NULL,
  started_at REAL,
  ended_at REAL,
  updated_at REAL NOT NULL
);
CREATE INDEX cases_claim ON cases(state, id);
CREATE TABLE campaign_cases(
  campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
  case_row INTEGER NOT NULL REFERENCES cases(id),
  PRIMARY KEY(campaign_id, case_row)
);
CREATE TABLE events(
  id INTEGER PRIMARY KEY,
  case_row INTEGER NOT NULL REFERENCES cases(id),
  attempt INTEGER NOT NULL,
  at REAL NOT NULL,
  kind TEXT NOT NULL,
  detail TEXT NOT NULL DEFAULT ''
);
CREATE INDEX events_case ON events(case_row, id);
"#, r#"
CREATE TABLE metrics(
  case_row INTEGER NOT NULL REFERENCES cases(id),
  scope TEXT NOT NULL,
  name TEXT NOT NULL,
  value REAL,
  text TEXT,
  PRIMARY KEY(case_row, scope, name)
);
"#, r#"
CREATE TABLE slurm_jobs(
  case_row INTEGER PRIMARY KEY REFERENCES cases(id),
  job TEXT NOT NULL,
  array_job TEXT NOT NULL,
  array_index INTEGER NOT NULL,
  submission_dir TEXT NOT NULL,
  submitted_at REAL NOT NULL,
  attempts_before INTEGER NOT NULL,
  starts INTEGER NOT NULL DEFAULT 0,
  scheduler_state TEXT NOT NULL DEFAULT 'SUBMITTED',
  checked_at REAL
);
"#];

/// Seconds since the Unix epoch.
pub fn now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// `YYYY-MM-DD<sep>HH:MM:SS` in UTC for Unix time `unix` (s), without a
/// date-time crate: days since the epoch → civil date.
pub fn utc_text(unix: f64, sep: char) -> String {
    let secs = unix.max(0.0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}{sep}{:02}:{:02}:{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
}

fn db_err(path: &Path) -> impl Fn(rusqlite::Error) -> QueueError + '_ {
    move |cause| QueueError::Db { path: path.to_path_buf(), cause }
}

/// Opens (creating if `create`) the database and brings its schema up to date.
pub fn open(path: &Path, create: bool) -> Result<Connection, QueueError> {
    if !create && !path.exists() {
        return Err(QueueError::NoDatabase { path: path.to_path_buf() });
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|cause| QueueError::Io { path: dir.to_path_buf(), cause })?;
    }
    let err = db_err(path);
    let conn = Connection::open(path).map_err(&err)?;
    conn.busy_timeout(Duration::from_secs(30)).map_err(&err)?;
    // WAL lets `status` read while workers write; it needs a local file system.
    let mode: String = conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0)).map_err(&err)?;
    if !mode.eq_ignore_ascii_case("wal") {
        tracing::warn!("{}: journal mode is {mode}, not WAL (network file system?); keep the database on a local disk", path.display());
    }
    conn.execute_batch("PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;").map_err(&err)?;
    migrate(&conn, path)?;
    Ok(conn)
}

fn migrate(conn: &Connection, path: &Path) -> Result<(), QueueError> {
    let err = db_err(path);
    conn.execute_batch("BEGIN IMMEDIATE").map_err(&err)?;
    let result = (|| {
        let version: i64 = conn.query_row("PRAGMA user_version", [], |r| r.get(0)).map_err(&err)?;
        if version > SCHEMA_VERSION {
            return Err(QueueError::NewerSchema { path: path.to_path_buf(), found: version, supported: SCHEMA_VERSION });
        }
        for (k, sql) in MIGRATIONS.iter().enumerate().skip(version as usize) {
            conn.execute_batch(sql).map_err(&err)?;
            conn.execute_batch(&format!("PRAGMA user_version = {}", k + 1)).map_err(&err)?;
        }
        Ok(())
    })();
    match result {
        Ok(()) => conn.execute_batch("COMMIT").map_err(&err),
        Err(e) => {
            let _ = conn.execute_batch("ROLLBACK");
            Err(e)
        }
    }
}

/// Runs `f` inside `BEGIN IMMEDIATE … COMMIT` (rolled back on error). Every
/// write goes through here: a deferred transaction that reads then writes
/// gets SQLITE_BUSY that no busy timeout can help (ENGINEERING.md §2.1).
pub fn write_tx<T>(conn: &Connection, path: &Path, f: impl FnOnce(&Connection) -> Result<T, QueueError>) -> Result<T, QueueError> {
    let err = db_err(path);
    conn.execute_batch("BEGIN IMMEDIATE").map_err(&err)?;
    match f(conn) {
        Ok(v) => {
            conn.execute_batch("COMMIT").map_err(&err)?;
            Ok(v)
        }
        Err(e) => {
            let _ = conn.execute_batch("ROLLBACK");
            Err(e)
        }
    }
}
