//! Fault injection for tests and fire drills: `FARM_FAILPOINTS` makes a worker meet named
//! scenes the way real poison input meets it — a numerical blow-up in the physics, a render
//! that fails, or a native library crashing the process — so quarantine and reporting are
//! exercised end to end through real workers. Unset (the normal case) it costs one lookup.
//!
//! Syntax: `;`-separated `fault=scene,scene,...`, faults `blow_up` (the scene's first block
//! starts at 1 000 m/s, which the settle check must reject), `render_error` (rendering any
//! scenario of the scene fails) and `abort` (the process aborts when it labels or renders the
//! scene), e.g. `FARM_FAILPOINTS="blow_up=3;render_error=7,9"`. For interleaving tests,
//! `delay=SEED/SCENE/MS,...` holds a label task that covers scene SCENE of the job with seed
//! SEED for MS milliseconds before it starts (the job's other tasks and other jobs go on).

use std::sync::OnceLock;

use farm_schemas::SceneId;

use crate::error::{Result, WorkerError};

/// The environment variable read.
pub const ENV: &str = "FARM_FAILPOINTS";

/// An injected fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// Launch a block so the simulation blows up.
    BlowUp,
    /// Fail rendering.
    RenderError,
    /// Abort the process (as a crash in a native library would).
    Abort,
}

/// Where in the pipeline a fault is looked up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Physics labelling of a scene.
    Label,
    /// Rendering a scene's scenarios.
    Render,
}

/// Parses a `FARM_FAILPOINTS` value.
pub fn parse(spec: &str) -> Result<Vec<(Fault, SceneId)>> {
    let mut out = Vec::new();
    for part in spec.split(';').map(str::trim).filter(|p| !p.is_empty()) {
        let (name, scenes) = part.split_once('=').ok_or_else(|| {
            WorkerError::config(ENV, format!("`{part}`: expected fault=scene,scene,..."))
        })?;
        if name.trim() == "delay" {
            parse_delays(scenes)?;
            continue;
        }
        let fault = match name.trim() {
            "blow_up" => Fault::BlowUp,
            "render_error" => Fault::RenderError,
            "abort" => Fault::Abort,
            other => {
                return Err(WorkerError::config(
                    ENV,
                    format!(
                        "unknown fault `{other}`; expected blow_up, render_error, abort or delay"
                    ),
                ))
            }
        };
        for s in scenes.split(',').map(str::trim) {
            let id = s.parse::<u64>().map_err(|_| {
                WorkerError::config(ENV, format!("`{s}` in `{part}` is not a scene id"))
            })?;
            out.push((fault, SceneId(id)));
        }
    }
    Ok(out)
}

/// Parses the `delay=` entries: (seed, scene, milliseconds).
fn parse_delays(list: &str) -> Result<Vec<(u64, u64, u64)>> {
    list.split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| {
            let parts: Vec<Option<u64>> = d.split('/').map(|x| x.trim().parse().ok()).collect();
            match parts.as_slice() {
                [Some(seed), Some(scene), Some(ms)] => Ok((*seed, *scene, *ms)),
                _ => Err(WorkerError::config(
                    ENV,
                    format!("`delay={d}`: expected delay=SEED/SCENE/MS"),
                )),
            }
        })
        .collect()
}

fn delays() -> &'static [(u64, u64, u64)] {
    static DELAYS: OnceLock<Vec<(u64, u64, u64)>> = OnceLock::new();
    DELAYS.get_or_init(|| {
        let Ok(v) = std::env::var(ENV) else {
            return Vec::new();
        };
        v.split(';')
            .filter_map(|p| p.trim().strip_prefix("delay="))
            .filter_map(|l| parse_delays(l).ok())
            .flatten()
            .collect()
    })
}

/// Sleeps when a `delay=` failpoint names a scene of this label task (`first..first+count` of
/// the job with `seed`).
pub fn delay_label(seed: u64, first: u64, count: u64) {
    for &(s, scene, ms) in delays() {
        if s == seed && (first..first.saturating_add(count)).contains(&scene) {
            tracing::warn!(seed, scene, ms, "failpoint: delaying a label task");
            std::thread::sleep(std::time::Duration::from_millis(ms));
        }
    }
}

/// Checks the environment's failpoints (a worker calls this at start so a typo is an error).
pub fn check_env() -> Result<()> {
    match std::env::var(ENV) {
        Ok(v) => parse(&v).map(|_| ()),
        Err(_) => Ok(()),
    }
}

fn active() -> &'static [(Fault, SceneId)] {
    static ACTIVE: OnceLock<Vec<(Fault, SceneId)>> = OnceLock::new();
    ACTIVE.get_or_init(|| {
        std::env::var(ENV)
            .ok()
            .and_then(|v| parse(&v).ok())
            .unwrap_or_default()
    })
}

/// The fault injected at `stage` for `scene`, if any. `abort` never returns.
pub fn hit(stage: Stage, scene: SceneId) -> Option<Fault> {
    let found = active().iter().find(|(f, s)| {
        *s == scene
            && match f {
                Fault::BlowUp => stage == Stage::Label,
                Fault::RenderError => stage == Stage::Render,
                Fault::Abort => true,
            }
    })?;
    if found.0 == Fault::Abort {
        tracing::error!(scene = scene.0, "failpoint: aborting the process");
        std::process::abort();
    }
    Some(found.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_read_only_or_failing_disks_are_environmental_and_other_errors_are_not() {
        use std::io::{Error, ErrorKind};
        let io = |e: Error| WorkerError::Io {
            path: "x".into(),
            source: e,
        };
        for e in [
            Error::from(ErrorKind::StorageFull),
            Error::from_raw_os_error(28),
            Error::from_raw_os_error(30),
            Error::from_raw_os_error(5),
        ] {
            assert!(io(e).is_environmental());
        }
        let shard = WorkerError::Shard(farm_dataset::DatasetError::Io {
            path: "s".into(),
            cause: Error::from_raw_os_error(28),
        });
        assert!(shard.is_environmental());
        let upload = WorkerError::Shard(farm_dataset::DatasetError::Remote {
            path: "s3://b/x".into(),
            message: "503 slow down".into(),
        });
        assert!(
            upload.is_environmental(),
            "an object store outage is not the task's"
        );
        assert!(!io(Error::from(ErrorKind::NotFound)).is_environmental());
        assert!(!WorkerError::config("x", "bad").is_environmental());
    }

    #[test]
    fn parses_faults_and_names_what_is_wrong() {
        let f = parse("blow_up=3; render_error=7,9").unwrap();
        assert_eq!(
            f,
            vec![
                (Fault::BlowUp, SceneId(3)),
                (Fault::RenderError, SceneId(7)),
                (Fault::RenderError, SceneId(9))
            ]
        );
        assert!(parse("").unwrap().is_empty());
        assert!(parse("delay=11/0/3000,22/4/5").unwrap().is_empty());
        assert_eq!(parse_delays("11/0/3000").unwrap(), vec![(11, 0, 3000)]);
        for bad in [
            "blow_up",
            "explode=3",
            "abort=x",
            "delay=11/0",
            "delay=a/b/c",
        ] {
            let e = parse(bad).unwrap_err().to_string();
            assert!(e.contains(ENV), "{e}");
        }
    }
}
