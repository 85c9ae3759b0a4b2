//! Connecting to a coordinator: endpoint, bearer token on every call, TLS with a given CA.

use std::path::PathBuf;

use tonic::metadata::MetadataValue;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Request, Status};

use farm_schemas::pb::rpc::coordinator_client::CoordinatorClient;

use crate::error::{Result, RpcError};

/// Largest gRPC message either side accepts (bytes): a shard task lists its scenarios with
/// their settled scenes, and a label result every scene of a task.
pub const MAX_MESSAGE_BYTES: usize = 16 << 20;

/// How often a client pings the coordinator over an open connection, and how long it waits for
/// the answer: a call on a connection whose peer vanished (a partition, a lost node, a
/// coordinator killed mid-call) fails within about 15 s instead of waiting forever, and the
/// channel connects again on the next call (without it a worker cut off mid-`Complete` waits
/// for good; tests/cluster.rs cuts one off).
pub const KEEPALIVE_INTERVAL: std::time::Duration = std::time::Duration::from_secs(5);
/// See [`KEEPALIVE_INTERVAL`].
pub const KEEPALIVE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Adds `authorization: Bearer <token>`.
#[derive(Debug, Clone)]
pub struct Auth(Option<MetadataValue<tonic::metadata::Ascii>>);

impl tonic::service::Interceptor for Auth {
    fn call(&mut self, mut req: Request<()>) -> std::result::Result<Request<()>, Status> {
        if let Some(v) = &self.0 {
            req.metadata_mut().insert("authorization", v.clone());
        }
        Ok(req)
    }
}

/// A connected client.
pub type Client = CoordinatorClient<InterceptedService<Channel, Auth>>;

/// How to reach a coordinator.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// `http://host:port`, or `https://host:port` with TLS.
    pub endpoint: String,
    /// Bearer token.
    pub token: Option<String>,
    /// CA certificate (PEM) that signed the coordinator's certificate.
    pub ca: Option<PathBuf>,
}

/// Connects (one attempt).
pub async fn connect(cfg: &ClientConfig) -> Result<Client> {
    let bad = |m: String| RpcError::Connect(format!("{}: {m}", cfg.endpoint));
    let mut ep = Endpoint::from_shared(cfg.endpoint.clone()).map_err(|e| bad(e.to_string()))?;
    if let Some(ca) = &cfg.ca {
        let pem = std::fs::read(ca).map_err(|e| bad(format!("{}: {e}", ca.display())))?;
        ep = ep
            .tls_config(ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem)))
            .map_err(|e| bad(format!("tls: {e}")))?;
    }
    let channel = ep
        .connect_timeout(std::time::Duration::from_secs(5))
        .http2_keep_alive_interval(KEEPALIVE_INTERVAL)
        .keep_alive_timeout(KEEPALIVE_TIMEOUT)
        .keep_alive_while_idle(true)
        .tcp_keepalive(Some(KEEPALIVE_INTERVAL))
        .connect()
        .await
        .map_err(|e| bad(format!("cannot connect: {e}")))?;
    let auth = match &cfg.token {
        Some(t) => Some(
            format!("Bearer {t}")
                .parse()
                .map_err(|_| bad("token: expected printable ASCII".into()))?,
        ),
        None => None,
    };
    Ok(CoordinatorClient::with_interceptor(channel, Auth(auth))
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES))
}
