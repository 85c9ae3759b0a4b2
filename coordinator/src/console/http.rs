//! The coordinator's HTTP listeners (`/metrics` and the console): our own accept loop over
//! hyper's HTTP/1 connection, so every connection is bounded — at most
//! [`MAX_HTTP_CONNECTIONS`] served at once (more wait in the kernel's backlog, costing
//! nothing), one request each, a deadline of [`HTTP_CONNECTION_DEADLINE`], headers of at most
//! [`MAX_HEADER_BYTES`] — and an accept error backs off instead of spinning a core.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tracing::warn;

use crate::error::{CoordError, Result};

/// Connections served at once, per listener.
pub const MAX_HTTP_CONNECTIONS: usize = 16;
/// A connection (request read and response written) gets this long, then it is closed: a
/// scrape or a page is answered from memory in milliseconds, so only a stalled client waits.
pub const HTTP_CONNECTION_DEADLINE: Duration = Duration::from_secs(2);
/// Largest request head read (hyper's smallest buffer); larger heads get 431.
pub const MAX_HEADER_BYTES: usize = 8192;
/// First pause after an accept error; doubled on each further one, up to [`ACCEPT_PAUSE_MAX`].
const ACCEPT_PAUSE_MIN: Duration = Duration::from_millis(10);
/// Longest pause after accept errors.
const ACCEPT_PAUSE_MAX: Duration = Duration::from_secs(1);

/// Binds `addr` and serves `router` on it until the process ends; returns the bound address.
pub async fn serve(
    addr: SocketAddr,
    router: axum::Router,
    what: &'static str,
) -> Result<SocketAddr> {
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| CoordError::Server(format!("cannot bind {what} {addr}: {e}")))?;
    let bound = listener
        .local_addr()
        .map_err(|e| CoordError::Server(e.to_string()))?;
    let slots = Arc::new(tokio::sync::Semaphore::new(MAX_HTTP_CONNECTIONS));
    tokio::spawn(async move {
        let mut pause = ACCEPT_PAUSE_MIN;
        loop {
            // A permit first: past the limit, connections wait in the kernel's backlog
            // instead of holding a task, a buffer and a descriptor each.
            let Ok(permit) = slots.clone().acquire_owned().await else {
                return;
            };
            let sock = match listener.accept().await {
                Ok((sock, _)) => {
                    pause = ACCEPT_PAUSE_MIN;
                    sock
                }
                Err(e) => {
                    // Out of descriptors (EMFILE) or memory: retrying at once spins a core.
                    warn!(error = %e, listener = what, pause_ms = pause.as_millis() as u64, "http accept failed; backing off");
                    tokio::time::sleep(pause).await;
                    pause = (pause * 2).min(ACCEPT_PAUSE_MAX);
                    continue;
                }
            };
            let _ = sock.set_nodelay(true);
            let svc = hyper_util::service::TowerToHyperService::new(router.clone());
            tokio::spawn(async move {
                let _permit = permit;
                let conn = hyper::server::conn::http1::Builder::new()
                    .keep_alive(false)
                    .max_buf_size(MAX_HEADER_BYTES)
                    .serve_connection(hyper_util::rt::TokioIo::new(sock), svc);
                let _ = tokio::time::timeout(HTTP_CONNECTION_DEADLINE, conn).await;
            });
        }
    });
    Ok(bound)
}
