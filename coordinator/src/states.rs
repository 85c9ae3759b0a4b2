//! The names of job and task states as the SQLite tables record them (what a job's status
//! shows, and the gRPC service sends, is `farm_rpc::view::JobStateName`). The only place
//! their column text is spelled.

use farm_rpc::view::JobStateName;
use rusqlite::types::{FromSql, FromSqlError, FromSqlResult, ToSql, ToSqlOutput, ValueRef};

/// A job's state in the `jobs` table: running (resumed at start-up) or how it ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoredJobState {
    /// Not over: resumed from its task rows when the coordinator starts.
    Running,
    /// Over, in this terminal state.
    Over(JobStateName),
}

impl StoredJobState {
    /// The column's text.
    pub fn as_sql(self) -> &'static str {
        match self {
            StoredJobState::Running => "running",
            StoredJobState::Over(s) => s.as_str(),
        }
    }

    /// From the column's text.
    pub fn from_sql(s: &str) -> Option<Self> {
        if s == "running" {
            return Some(StoredJobState::Running);
        }
        JobStateName::ALL
            .into_iter()
            .find(|n| n.is_terminal() && n.as_str() == s)
            .map(StoredJobState::Over)
    }
}

/// A task's state in the `tasks` table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoredTaskState {
    /// Failures counted, not settled.
    Pending,
    /// Settled with its result.
    Done,
    /// Settled without one, after too many failures.
    Quarantined,
}

impl StoredTaskState {
    /// The column's text.
    pub fn as_sql(self) -> &'static str {
        match self {
            StoredTaskState::Pending => "pending",
            StoredTaskState::Done => "done",
            StoredTaskState::Quarantined => "quarantined",
        }
    }

    /// From the column's text.
    pub fn from_sql(s: &str) -> Option<Self> {
        [
            StoredTaskState::Pending,
            StoredTaskState::Done,
            StoredTaskState::Quarantined,
        ]
        .into_iter()
        .find(|t| t.as_sql() == s)
    }
}

fn unknown(what: &str, s: &str) -> FromSqlError {
    FromSqlError::Other(format!("unknown {what} state {s:?} in the state database").into())
}

impl ToSql for StoredJobState {
    fn to_sql(&self) -> rusqlite::Result<ToSqlOutput<'_>> {
        Ok(ToSqlOutput::from(self.as_sql()))
    }
}

impl FromSql for StoredJobState {
    fn column_result(value: ValueRef<'_>) -> FromSqlResult<Self> {
        let s = value.as_str()?;
        Self::from_sql(s).ok_or_else(|| unknown("job", s))
    }
}

impl ToSql for StoredTaskState {
    fn to_sql(&self) -> rusqlite::Result<ToSqlOutput<'_>> {
        Ok(ToSqlOutput::from(self.as_sql()))
    }
}

impl FromSql for StoredTaskState {
    fn column_result(value: ValueRef<'_>) -> FromSqlResult<Self> {
        let s = value.as_str()?;
        Self::from_sql(s).ok_or_else(|| unknown("task", s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_round_trips_through_sql() {
        for n in JobStateName::ALL {
            if n.is_terminal() {
                let s = StoredJobState::Over(n);
                assert_eq!(StoredJobState::from_sql(s.as_sql()), Some(s));
            } else {
                assert_eq!(StoredJobState::from_sql(n.as_str()), None, "{n}");
            }
        }
        assert_eq!(
            StoredJobState::from_sql("running"),
            Some(StoredJobState::Running)
        );
        for t in [
            StoredTaskState::Pending,
            StoredTaskState::Done,
            StoredTaskState::Quarantined,
        ] {
            assert_eq!(StoredTaskState::from_sql(t.as_sql()), Some(t));
        }
        assert_eq!(StoredTaskState::from_sql("Done"), None);
    }
}
