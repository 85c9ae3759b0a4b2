//! `farm bench split`: the split planner on synthetic label classes — planning time and the
//! process's peak memory for a job of N scenes, which real labels at that size do not fit in.

use std::time::Instant;

use serde::Serialize;

use farm_plan::split::{plan, ScenarioClass, SplitConfig};
use farm_schemas::rng::Stream;
use farm_schemas::SceneId;

use crate::error::Result;

/// What one run measured.
#[derive(Debug, Serialize)]
pub struct SplitBench {
    /// Scenes planned.
    pub scenes: u64,
    /// Scenarios planned (2–8 per scene).
    pub scenarios: u64,
    /// Seconds to make the synthetic classes.
    pub make_s: f64,
    /// Seconds in `split::plan`.
    pub plan_s: f64,
    /// The worst gap between a split's stable fraction and the whole's after the search (pp).
    pub max_gap_pp: f64,
    /// Peak resident set size of the process (MiB), after planning.
    pub peak_rss_mib: f64,
    /// Bytes of peak resident memory per scene.
    pub peak_bytes_per_scene: f64,
}

/// Plans `scenes` synthetic scenes of 2–8 scenarios, each stable with a probability that
/// depends on its scene's size (so the search has strata to balance), with the default split
/// settings. Run it once per process: the peak is the process's.
pub fn split(scenes: u64, seed: u64) -> Result<SplitBench> {
    let t = Instant::now();
    let mut r = Stream::from_words(&[seed, 0x5b]);
    let mut classes = Vec::new();
    for scene in 0..scenes {
        let k = 2 + r.below(7) as u32;
        let p = 0.2 + 0.08 * f64::from(k);
        for target in 0..k {
            classes.push(ScenarioClass {
                scene: SceneId(scene),
                target,
                stable: r.uniform() < p,
            });
        }
    }
    let make_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let p = plan(seed, &classes, &SplitConfig::default())?;
    let plan_s = t.elapsed().as_secs_f64();
    let peak = super::peak_rss_mib();
    Ok(SplitBench {
        scenes,
        scenarios: classes.len() as u64,
        make_s,
        plan_s,
        max_gap_pp: p.max_gap_pp,
        peak_rss_mib: peak,
        peak_bytes_per_scene: peak * 1024.0 * 1024.0 / scenes.max(1) as f64,
    })
}
