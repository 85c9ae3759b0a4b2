//! The coordinator: job specs, the two phases of a job, leases with fencing, durable SQLite
//! state, and the gRPC service that exposes them.

pub mod agent;
pub mod bench;
pub mod client;
pub mod clock;
pub mod core;
pub mod error;
pub mod job;
pub mod local;
pub mod server;
pub mod service;
pub mod spec;
pub mod store;
pub mod tasks;

pub use error::{CoordError, Result};
