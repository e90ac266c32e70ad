//! The SQLite file: connection setup (WAL, busy timeout, foreign keys), the
//! schema and its migrations by `PRAGMA user_version`. Layout and failure
//! cases: schemas/queue.md.

use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use rusqlite::{Connection, ErrorCode, OpenFlags};

use super::QueueError;

/// Schema version this program writes (`PRAGMA user_version`).
pub const SCHEMA_VERSION: i64 = 3;

/// Migrations in order; entry k takes the schema from version k to k + 1.
const MIGRATIONS: &[&str] = &[
    r#"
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
"#,
    r#"
CREATE TABLE metrics(
  case_row INTEGER NOT NULL REFERENCES cases(id),
  scope TEXT NOT NULL,
  name TEXT NOT NULL,
  value REAL,
  text TEXT,
  PRIMARY KEY(case_row, scope, name)
);
"#,
    r#"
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
"#,
];

/// The schema as the migrations create it.
#[cfg(test)]
pub(crate) fn schema_sql() -> String {
    MIGRATIONS.concat()
}

/// Seconds since the Unix epoch.
pub fn now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// `YYYY-MM-DD<sep>HH:MM:SS` in UTC for Unix time `unix` (s): times
/// before the epoch read as the epoch, and past year 9999 (the `time`
/// crate's range) as its last second.
pub fn utc_text(unix: f64, sep: char) -> String {
    let last = time::PrimitiveDateTime::MAX.assume_utc().unix_timestamp();
    let secs = (unix.max(0.0) as i64).min(last);
    let t = time::OffsetDateTime::from_unix_timestamp(secs).unwrap_or(time::OffsetDateTime::UNIX_EPOCH);
    let (y, m, d) = (t.year(), u8::from(t.month()), t.day());
    format!("{y:04}-{m:02}-{d:02}{sep}{:02}:{:02}:{:02}", t.hour(), t.minute(), t.second())
}

fn db_err(path: &Path) -> impl Fn(rusqlite::Error) -> QueueError + '_ {
    move |cause| QueueError::Db { path: path.to_path_buf(), cause }
}

/// How long opening waits for a database another process is creating (s).
const BUSY_SECS: u64 = 30;

/// Whether SQLite said another connection holds the lock.
fn is_busy(e: &rusqlite::Error) -> bool {
    matches!(e.sqlite_error_code(), Some(ErrorCode::DatabaseBusy | ErrorCode::DatabaseLocked))
}

/// Runs `f` until it does not fail with SQLITE_BUSY, for up to [`BUSY_SECS`]:
/// the journal-mode switch and the first schema creation return BUSY at once,
/// without the busy handler, when another process does the same (two
/// `submit`s on a fresh database failed about a third of the time).
fn retry_busy<T>(mut f: impl FnMut() -> Result<T, QueueError>) -> Result<T, QueueError> {
    let deadline = std::time::Instant::now() + Duration::from_secs(BUSY_SECS);
    let mut pause = Duration::from_millis(2);
    loop {
        match f() {
            Err(QueueError::Db { cause, .. }) if is_busy(&cause) && std::time::Instant::now() < deadline => {
                std::thread::sleep(pause);
                pause = (pause * 2).min(Duration::from_millis(100));
            }
            other => return other,
        }
    }
}

/// Opens (creating if `create`) the database and brings its schema up to
/// date. Only the file is created: a missing directory is an error.
pub fn open(path: &Path, create: bool) -> Result<Connection, QueueError> {
    if !create && !path.exists() {
        return Err(QueueError::NoDatabase { path: path.to_path_buf() });
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            return Err(QueueError::NoDirectory { path: path.to_path_buf(), dir: dir.to_path_buf() });
        }
    }
    let err = db_err(path);
    let conn = Connection::open(path).map_err(&err)?;
    conn.busy_timeout(Duration::from_secs(BUSY_SECS)).map_err(&err)?;
    // WAL lets `status` read while workers write; it needs a local file system.
    let mode: String = retry_busy(|| conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0)).map_err(&err))?;
    if !mode.eq_ignore_ascii_case("wal") {
        tracing::warn!(
            "{}: journal mode is {mode}, not WAL (network file system?); keep the database on a local disk",
            path.display()
        );
    }
    conn.execute_batch("PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;").map_err(&err)?;
    retry_busy(|| migrate(&conn, path))?;
    Ok(conn)
}

/// Opens an existing database for queries only, so that `status` and `show`
/// work where the directory or file is read-only. SQLite in WAL mode needs
/// to create `-shm` beside the file even to read; where it cannot, the file
/// is opened as immutable (no writer can be adding to it there either).
pub fn open_read_only(path: &Path) -> Result<Connection, QueueError> {
    if !path.exists() {
        return Err(QueueError::NoDatabase { path: path.to_path_buf() });
    }
    let err = db_err(path);
    let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_URI | OpenFlags::SQLITE_OPEN_NO_MUTEX;
    let probe = |conn: Connection| -> rusqlite::Result<(Connection, i64)> {
        conn.busy_timeout(Duration::from_secs(BUSY_SECS))?;
        let version = conn.query_row("PRAGMA user_version", [], |r| r.get(0))?;
        Ok((conn, version))
    };
    let (conn, version) = match Connection::open_with_flags(path, flags).and_then(probe) {
        Ok(v) => v,
        Err(e) if matches!(e.sqlite_error_code(), Some(ErrorCode::ReadOnly | ErrorCode::CannotOpen)) => {
            let uri = format!("file:{}?immutable=1", uri_path(path));
            Connection::open_with_flags(uri, flags).and_then(probe).map_err(&err)?
        }
        Err(e) => return Err(err(e)),
    };
    if version > SCHEMA_VERSION {
        return Err(QueueError::NewerSchema { path: path.to_path_buf(), found: version, supported: SCHEMA_VERSION });
    }
    if version < SCHEMA_VERSION {
        // An older schema needs its migration, which writes.
        return open(path, false);
    }
    Ok(conn)
}

/// `path` as the path part of a SQLite file: URI (percent-encoded).
fn uri_path(path: &Path) -> String {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = String::new();
    for b in absolute.display().to_string().bytes() {
        match b {
            b'%' | b'?' | b'#' | b'&' | b'=' | b' ' | 0x80.. => out.push_str(&format!("%{b:02X}")),
            _ => out.push(b as char),
        }
    }
    out
}

fn migrate(conn: &Connection, path: &Path) -> Result<(), QueueError> {
    let err = db_err(path);
    // EXCLUSIVE: a second process creating the schema at the same time waits
    // here (or gets BUSY and retries) instead of racing the first.
    conn.execute_batch("BEGIN EXCLUSIVE").map_err(&err)?;
    let result = (|| {
        let version: i64 = conn.query_row("PRAGMA user_version", [], |r| r.get(0)).map_err(&err)?;
        if version > SCHEMA_VERSION {
            return Err(QueueError::NewerSchema {
                path: path.to_path_buf(),
                found: version,
                supported: SCHEMA_VERSION,
            });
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
pub fn write_tx<T>(
    conn: &Connection,
    path: &Path,
    f: impl FnOnce(&Connection) -> Result<T, QueueError>,
) -> Result<T, QueueError> {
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

#[cfg(test)]
mod tests {
    use super::utc_text;

    /// Against Python's `datetime.fromtimestamp(t, timezone.utc)`; before the
    /// epoch and past the crate's range, the clamps.
    #[test]
    fn utc_text_gives_the_civil_date_and_time() {
        assert_eq!(utc_text(0.0, ' '), "1970-01-01 00:00:00");
        assert_eq!(utc_text(-5.0, ' '), "1970-01-01 00:00:00");
        assert_eq!(utc_text(951_786_123.0, 'T'), "2000-02-29T01:02:03");
        assert_eq!(utc_text(1_797_500_000.9, ' '), "2026-12-17 09:33:20");
        assert_eq!(utc_text(4_102_444_799.0, ' '), "2099-12-31 23:59:59");
        assert_eq!(utc_text(253_402_300_799.0, ' '), "9999-12-31 23:59:59");
        assert_eq!(utc_text(1e300, ' '), "9999-12-31 23:59:59");
    }
}
