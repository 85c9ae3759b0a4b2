//! Newtype ids of the coordinator's work: a job, a task of a job, a registered worker, and a
//! lease (the fencing token). Work is identified by (job, task, lease) together.

use serde::{Deserialize, Serialize};

/// A job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct JobId(pub u64);

/// A task of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct TaskId(pub u64);

/// A registered worker (random, so one worker cannot name another by counting).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct WorkerId(pub u64);

/// A lease's fencing token (`lease_id` on the wire): 64 random bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct LeaseId(pub u64);

impl std::fmt::Display for JobId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// 64 bits from the operating system's random source, never 0 (0 reads as "unset" in proto3).
pub fn random_u64() -> crate::Result<u64> {
    loop {
        let v = getrandom::u64()
            .map_err(|e| crate::CoordError::Server(format!("os random source: {e}")))?;
        if v != 0 {
            return Ok(v);
        }
    }
}
