//! The names of job and task states: one enum for what a job's status shows (and the gRPC
//! service sends), one each for what the SQLite tables record. The only place their text and
//! protobuf values are spelled.

use farm_schemas::pb::rpc;
use rusqlite::types::{FromSql, FromSqlError, FromSqlResult, ToSql, ToSqlOutput, ValueRef};

/// Where a job is, as `farm status` shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JobStateName {
    /// Phase 1.
    Labelling,
    /// Phase 2.
    Rendering,
    /// Writing the final files.
    Publishing,
    /// Published whole.
    Finished,
    /// Published without the quarantined tasks' data.
    Incomplete,
    /// Gave up.
    Failed,
    /// Stopped by an operator.
    Cancelled,
}

impl JobStateName {
    /// Every state, in order.
    pub const ALL: [JobStateName; 7] = [
        JobStateName::Labelling,
        JobStateName::Rendering,
        JobStateName::Publishing,
        JobStateName::Finished,
        JobStateName::Incomplete,
        JobStateName::Failed,
        JobStateName::Cancelled,
    ];

    /// Lower-case name, as printed.
    pub fn as_str(self) -> &'static str {
        match self {
            JobStateName::Labelling => "labelling",
            JobStateName::Rendering => "rendering",
            JobStateName::Publishing => "publishing",
            JobStateName::Finished => "finished",
            JobStateName::Incomplete => "incomplete",
            JobStateName::Failed => "failed",
            JobStateName::Cancelled => "cancelled",
        }
    }

    /// True when no more work will happen.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobStateName::Finished
                | JobStateName::Incomplete
                | JobStateName::Failed
                | JobStateName::Cancelled
        )
    }

    /// The protobuf value.
    pub fn to_proto(self) -> rpc::JobState {
        match self {
            JobStateName::Labelling => rpc::JobState::Labelling,
            JobStateName::Rendering => rpc::JobState::Rendering,
            JobStateName::Publishing => rpc::JobState::Publishing,
            JobStateName::Finished => rpc::JobState::Finished,
            JobStateName::Incomplete => rpc::JobState::Incomplete,
            JobStateName::Failed => rpc::JobState::Failed,
            JobStateName::Cancelled => rpc::JobState::Cancelled,
        }
    }

    /// From the protobuf value; `None` for an unset or unknown one (a newer server).
    pub fn from_proto(v: i32) -> Option<Self> {
        let s = match rpc::JobState::try_from(v).ok()? {
            rpc::JobState::Unspecified => return None,
            rpc::JobState::Labelling => JobStateName::Labelling,
            rpc::JobState::Rendering => JobStateName::Rendering,
            rpc::JobState::Publishing => JobStateName::Publishing,
            rpc::JobState::Finished => JobStateName::Finished,
            rpc::JobState::Incomplete => JobStateName::Incomplete,
            rpc::JobState::Failed => JobStateName::Failed,
            rpc::JobState::Cancelled => JobStateName::Cancelled,
        };
        Some(s)
    }
}

impl std::fmt::Display for JobStateName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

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
    fn every_name_round_trips_through_proto_and_sql() {
        for n in JobStateName::ALL {
            assert_eq!(JobStateName::from_proto(n.to_proto() as i32), Some(n));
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
        assert_eq!(JobStateName::from_proto(0), None);
        assert_eq!(JobStateName::from_proto(99), None);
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
