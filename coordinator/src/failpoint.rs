//! Fault injection on the coordinator's side, for tests and fire drills: `FARM_COORD_FAILPOINTS`
//! stalls a shard's publication or aborts the process at a named moment, so the recovery paths
//! (a worker gone mid-publication, a crash before or after a commit) run for real. Unset (the
//! normal case) each point costs one lookup of a value read once.
//!
//! Syntax: `;`-separated entries — `publish_delay=MS` (every publication waits MS before it
//! reads the file), `abort_in_publish` (the process aborts once a publication has checked the
//! file, before its rename), `abort_before_commit=N` / `abort_after_commit=N` (the process aborts
//! just before or just after the N-th task row is committed, counting from 1).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use crate::error::{CoordError, Result};

/// The environment variable read.
pub const ENV: &str = "FARM_COORD_FAILPOINTS";

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Points {
    publish_delay_ms: u64,
    abort_in_publish: bool,
    abort_before_commit: Option<u64>,
    abort_after_commit: Option<u64>,
}

fn parse(spec: &str) -> Result<Points> {
    let mut p = Points::default();
    let bad = |m: String| CoordError::Server(format!("{ENV}: {m}"));
    for part in spec.split(';').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, value) = part.split_once('=').unwrap_or((part, ""));
        let number = || {
            value
                .trim()
                .parse::<u64>()
                .map_err(|_| bad(format!("`{part}`: expected {name}=NUMBER")))
        };
        match name.trim() {
            "publish_delay" => p.publish_delay_ms = number()?,
            "abort_in_publish" => p.abort_in_publish = true,
            "abort_before_commit" => p.abort_before_commit = Some(number()?),
            "abort_after_commit" => p.abort_after_commit = Some(number()?),
            other => {
                return Err(bad(format!(
                    "unknown failpoint `{other}`; expected publish_delay, abort_in_publish, abort_before_commit or abort_after_commit"
                )))
            }
        }
    }
    Ok(p)
}

fn points() -> Points {
    static P: OnceLock<Points> = OnceLock::new();
    *P.get_or_init(|| {
        std::env::var(ENV)
            .ok()
            .and_then(|v| parse(&v).ok())
            .unwrap_or_default()
    })
}

/// Checks the environment's failpoints (the server calls this at start so a typo is an error).
pub fn check_env() -> Result<()> {
    match std::env::var(ENV) {
        Ok(v) => parse(&v).map(|_| ()),
        Err(_) => Ok(()),
    }
}

/// Before a publication reads the file.
pub fn before_publish() {
    let ms = points().publish_delay_ms;
    if ms > 0 {
        tracing::warn!(ms, "failpoint: delaying a publication");
        std::thread::sleep(std::time::Duration::from_millis(ms));
    }
}

/// After a publication checked the file, before it is renamed.
pub fn in_publish() {
    if points().abort_in_publish {
        tracing::error!("failpoint: aborting during a publication");
        std::process::abort();
    }
}

static COMMITS: AtomicU64 = AtomicU64::new(0);

/// Around a task row's commit: `after` false just before it, true just after.
pub fn commit(after: bool) {
    let p = points();
    if p.abort_before_commit.is_none() && p.abort_after_commit.is_none() {
        return;
    }
    let n = if after {
        COMMITS.load(Ordering::SeqCst)
    } else {
        COMMITS.fetch_add(1, Ordering::SeqCst) + 1
    };
    let at = if after {
        p.abort_after_commit
    } else {
        p.abort_before_commit
    };
    if at == Some(n) {
        tracing::error!(commit = n, after, "failpoint: aborting around a commit");
        std::process::abort();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_point_parses_and_a_typo_is_named() {
        let p = parse("publish_delay=250; abort_before_commit=3;abort_in_publish").unwrap();
        assert_eq!(p.publish_delay_ms, 250);
        assert_eq!(p.abort_before_commit, Some(3));
        assert!(p.abort_in_publish);
        let e = parse("publish_dely=5").unwrap_err().to_string();
        assert!(e.contains("publish_dely") && e.contains(ENV), "{e}");
        assert!(parse("abort_after_commit=x").is_err());
    }
}
