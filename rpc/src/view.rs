//! What a job's status says, as the coordinator builds it and its clients read it, and its
//! protobuf form both ways: the only place job states and their protobuf values are spelled.

use farm_schemas::pb::rpc;

use crate::error::{Result, RpcError};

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

/// Progress of one phase.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhaseView {
    /// `label` or `shard`.
    pub name: String,
    /// Tasks.
    pub total: u64,
    /// Committed.
    pub done: u64,
    /// Leased now.
    pub running: u64,
    /// Given up.
    pub quarantined: u64,
    /// Seconds since the phase started (to its end once over).
    pub elapsed_s: f64,
}

/// A job's status.
#[derive(Debug, Clone, PartialEq)]
pub struct StatusView {
    /// The job.
    pub job: u64,
    /// Its state.
    pub state: JobStateName,
    /// Failure message.
    pub error: String,
    /// Per phase.
    pub phases: Vec<PhaseView>,
    /// Workers seen recently.
    pub workers: u32,
    /// Output root.
    pub out: String,
    /// Per split of the published dataset (train, val, test); empty before.
    pub splits: Vec<SplitSummary>,
    /// Share of leases.
    pub priority: u32,
    /// Tasks quarantined.
    pub quarantined: u64,
}

impl StatusView {
    /// True when no more work will happen.
    pub fn is_over(&self) -> bool {
        self.state.is_terminal()
    }
}

/// One split of a published dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitSummary {
    /// `train`, `val` or `test`.
    pub name: String,
    /// Scenes.
    pub scenes: u64,
    /// Scenarios published.
    pub scenarios: u64,
    /// Of which stable.
    pub positives: u64,
    /// Shards.
    pub shards: u64,
    /// Bytes over its shards.
    pub bytes: u64,
}

impl From<SplitSummary> for rpc::SplitSummary {
    fn from(s: SplitSummary) -> Self {
        rpc::SplitSummary {
            name: s.name,
            scenes: s.scenes,
            scenarios: s.scenarios,
            positives: s.positives,
            shards: s.shards,
            bytes: s.bytes,
        }
    }
}

impl From<rpc::SplitSummary> for SplitSummary {
    fn from(s: rpc::SplitSummary) -> Self {
        SplitSummary {
            name: s.name,
            scenes: s.scenes,
            scenarios: s.scenarios,
            positives: s.positives,
            shards: s.shards,
            bytes: s.bytes,
        }
    }
}

impl SplitSummary {
    /// The summary of each split a manifest lists, in its order.
    pub fn of_manifest(m: &farm_dataset::Manifest) -> Vec<Self> {
        m.splits
            .iter()
            .map(|(name, s)| SplitSummary {
                name: name.clone(),
                scenes: s.scenes,
                scenarios: s.scenarios,
                positives: s.positives,
                shards: s.shards.len() as u64,
                bytes: s.shards.iter().map(|x| x.bytes).sum(),
            })
            .collect()
    }
}

impl From<StatusView> for rpc::JobStatus {
    /// A status as it goes on the wire.
    fn from(v: StatusView) -> Self {
        rpc::JobStatus {
            job_id: v.job,
            state: v.state.to_proto() as i32,
            phases: v
                .phases
                .into_iter()
                .map(|p| rpc::PhaseProgress {
                    name: p.name,
                    total: p.total,
                    done: p.done,
                    running: p.running,
                    quarantined: p.quarantined,
                    elapsed_s: p.elapsed_s,
                })
                .collect(),
            workers: v.workers,
            out: v.out,
            error: v.error,
            splits: v.splits.into_iter().map(rpc::SplitSummary::from).collect(),
            priority: v.priority,
            quarantined: v.quarantined,
        }
    }
}

impl TryFrom<rpc::JobStatus> for StatusView {
    type Error = RpcError;

    /// A status as the wire brought it; an unknown state (a newer coordinator) is refused.
    fn try_from(s: rpc::JobStatus) -> Result<Self> {
        let state = JobStateName::from_proto(s.state).ok_or_else(|| {
            RpcError::Protocol(format!(
                "job {}: the coordinator sent job state {}, which this farm does not know: run the same farm version on both",
                s.job_id, s.state
            ))
        })?;
        Ok(StatusView {
            job: s.job_id,
            state,
            error: s.error,
            phases: s
                .phases
                .into_iter()
                .map(|p| PhaseView {
                    name: p.name,
                    total: p.total,
                    done: p.done,
                    running: p.running,
                    quarantined: p.quarantined,
                    elapsed_s: p.elapsed_s,
                })
                .collect(),
            workers: s.workers,
            out: s.out,
            splits: s.splits.into_iter().map(SplitSummary::from).collect(),
            priority: s.priority,
            quarantined: s.quarantined,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_state_and_a_status_round_trip_through_proto() {
        for n in JobStateName::ALL {
            assert_eq!(JobStateName::from_proto(n.to_proto() as i32), Some(n));
        }
        assert_eq!(JobStateName::from_proto(0), None);
        assert_eq!(JobStateName::from_proto(99), None);
        let v = StatusView {
            job: 3,
            state: JobStateName::Rendering,
            error: String::new(),
            phases: vec![PhaseView {
                name: "label".into(),
                total: 4,
                done: 2,
                running: 1,
                quarantined: 1,
                elapsed_s: 0.5,
            }],
            workers: 2,
            out: "/tmp/x".into(),
            splits: vec![SplitSummary {
                name: "train".into(),
                scenes: 3,
                scenarios: 9,
                positives: 4,
                shards: 1,
                bytes: 1000,
            }],
            priority: 1,
            quarantined: 1,
        };
        let back = StatusView::try_from(rpc::JobStatus::from(v.clone())).unwrap();
        assert_eq!(back, v);
        let e = StatusView::try_from(rpc::JobStatus {
            state: 42,
            ..rpc::JobStatus::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("job state 42"), "{e}");
    }
}
