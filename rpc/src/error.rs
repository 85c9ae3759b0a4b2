//! The RPC crate's error type.

/// Errors from connecting to a coordinator and from reading what it sent.
#[derive(Debug, thiserror::Error)]
pub enum RpcError {
    /// The coordinator cannot be reached, or the connection's settings are wrong.
    #[error("{0}")]
    Connect(String),
    /// A message does not say what this protocol version expects (names the field).
    #[error("protocol: {0}")]
    Protocol(String),
}

/// Result alias for the RPC crate.
pub type Result<T> = std::result::Result<T, RpcError>;
