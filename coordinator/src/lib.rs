//! The coordinator: job specs, the two phases of a job, leases with fencing, durable SQLite
//! state, and the gRPC service that exposes them.

pub mod clock;
pub mod error;
pub mod spec;
pub mod store;
pub mod tasks;

pub use error::{CoordError, Result};
