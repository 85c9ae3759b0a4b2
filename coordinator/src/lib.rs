//! The coordinator: job specs and their admission, the two phases of a job as a state machine
//! whose I/O leaves as effects, leases scoped to (job, task, worker) with random fencing tokens,
//! fair-share scheduling across jobs, durable SQLite state, and the gRPC service (two
//! credentials, health, metrics) that exposes them. It plans with `farm-plan` only: no physics,
//! no renderer. The worker's pull loop is `farm-agent`.

pub mod clock;
pub mod confined;
pub mod console;
pub mod core;
pub mod effects;
pub mod error;
pub mod failpoint;
pub mod ids;
pub mod job;
pub mod local;
pub mod metrics;
pub mod output;
pub mod roots;
pub mod schedule;
pub mod server;
pub mod service;
pub mod state_db;
pub mod states;
pub mod tasks;
pub mod tokens;

pub use error::{CoordError, Result};
