//! The coordinator protocol as both of its sides meet it, with no server in it: connecting
//! with a bearer token and CA (`client`), job status views and their protobuf form (`view`),
//! and the task documents and results on the wire (`wire`). The worker agent and the CLI
//! reach a coordinator through this crate alone; the coordinator builds its replies with it.

pub mod client;
pub mod error;
pub mod view;
pub mod wire;

pub use error::{Result, RpcError};
