//! A case's state and how an attempt ended, as types. The words are stored
//! in `cases.state` and `events.kind` (schemas/queue.md); this file is the
//! one place that maps them to text, and the SQL of `queue` uses the same
//! words (`state_words_match_the_schema` checks the schema's CHECK list).

use std::fmt;

use rusqlite::types::{FromSql, FromSqlError, FromSqlResult, ToSql, ToSqlOutput, ValueRef};
use serde::{Serialize, Serializer};

/// Where a case is in its life: queued → running → done | failed | diverged,
/// running → queued (interrupted, or reclaimed), queued | running → cancelled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CaseState {
    Queued,
    Running,
    Done,
    Failed,
    Diverged,
    Cancelled,
}

impl CaseState {
    /// Every state, in the order of the schema's CHECK list.
    pub const ALL: [CaseState; 6] = [
        CaseState::Queued,
        CaseState::Running,
        CaseState::Done,
        CaseState::Failed,
        CaseState::Diverged,
        CaseState::Cancelled,
    ];

    /// The stored word.
    pub const fn as_str(self) -> &'static str {
        match self {
            CaseState::Queued => "queued",
            CaseState::Running => "running",
            CaseState::Done => "done",
            CaseState::Failed => "failed",
            CaseState::Diverged => "diverged",
            CaseState::Cancelled => "cancelled",
        }
    }

    /// The state a stored word names.
    pub fn parse(word: &str) -> Option<CaseState> {
        CaseState::ALL.into_iter().find(|s| s.as_str() == word)
    }

    /// Whether the run ended with results worth measuring (done or diverged).
    pub const fn ran_to_an_end(self) -> bool {
        matches!(self, CaseState::Done | CaseState::Diverged)
    }

    /// Whether `retry` may put the case back in the queue.
    pub const fn retryable(self) -> bool {
        matches!(self, CaseState::Failed | CaseState::Diverged | CaseState::Cancelled)
    }
}

impl fmt::Display for CaseState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for CaseState {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl ToSql for CaseState {
    fn to_sql(&self) -> rusqlite::Result<ToSqlOutput<'_>> {
        Ok(ToSqlOutput::from(self.as_str()))
    }
}

impl FromSql for CaseState {
    fn column_result(value: ValueRef<'_>) -> FromSqlResult<Self> {
        let word = value.as_str()?;
        CaseState::parse(word).ok_or_else(|| FromSqlError::Other(format!("unknown case state `{word}`").into()))
    }
}

/// How one attempt ended, as recorded in the database.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum End {
    Done,
    Failed,
    Diverged,
    Cancelled,
    /// Stopped by a signal after a checkpoint: the case goes back in the queue.
    Interrupted,
}

impl End {
    /// The case's state after this end.
    pub const fn state(self) -> CaseState {
        match self {
            End::Done => CaseState::Done,
            End::Failed => CaseState::Failed,
            End::Diverged => CaseState::Diverged,
            End::Cancelled => CaseState::Cancelled,
            End::Interrupted => CaseState::Queued,
        }
    }

    /// The word of the event that records this end.
    pub const fn event_kind(self) -> &'static str {
        match self {
            End::Interrupted => "interrupted",
            other => other.state().as_str(),
        }
    }
}

impl fmt::Display for End {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.event_kind())
    }
}

/// What `cancel` did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cancelled {
    /// The case was queued and is cancelled now.
    AtOnce,
    /// The case is running; its worker checkpoints and stops at its next heartbeat.
    Requested,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_words_round_trip_and_match_the_schema() {
        for s in CaseState::ALL {
            assert_eq!(CaseState::parse(s.as_str()), Some(s));
        }
        assert_eq!(CaseState::parse("completed"), None);
        let words: Vec<String> = CaseState::ALL.iter().map(|s| format!("'{s}'")).collect();
        let check = format!("CHECK(state IN ({}))", words.join(","));
        assert!(
            super::super::db::schema_sql().contains(&check),
            "the schema's CHECK list differs from CaseState::ALL: {check}"
        );
    }

    #[test]
    fn every_end_maps_to_a_state_and_an_event() {
        assert_eq!(End::Interrupted.state(), CaseState::Queued);
        assert_eq!(End::Interrupted.event_kind(), "interrupted");
        assert_eq!(End::Diverged.event_kind(), "diverged");
        assert!(End::Done.state().ran_to_an_end() && !End::Cancelled.state().ran_to_an_end());
    }
}
