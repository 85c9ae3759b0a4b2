//! The split planner (design §7, thesis Table 4.1): a pure function from label records to a
//! scene-disjoint train/val/test assignment whose splits each keep the stable fraction of the
//! whole, with optional 50/50 balancing. Scenes, not scenarios, are split: a scene's scenarios
//! share its images, so splitting them would leak.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use farm_schemas::SceneId;

use crate::error::{PlanError, Result};
use farm_schemas::rng::Stream;

/// The three splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Training.
    Train,
    /// Validation.
    Val,
    /// Test.
    Test,
}

impl Split {
    /// All splits in order.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

/// Class balancing after splitting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Balance {
    /// Keep every scenario.
    #[default]
    None,
    /// Downsample the majority class of each split to 50/50 (thesis Table 4.1).
    Equal,
}

/// Split settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitConfig {
    /// Fractions of scenes for train, val, test; must sum to 1.
    pub fractions: [f64; 3],
    /// Largest accepted gap between a split's stable fraction and the whole's (percentage points).
    pub tolerance_pp: f64,
    /// Class balancing.
    pub balance: Balance,
}

impl Default for SplitConfig {
    fn default() -> Self {
        SplitConfig {
            fractions: [0.70, 0.15, 0.15],
            tolerance_pp: 1.0,
            balance: Balance::None,
        }
    }
}

impl SplitConfig {
    /// Checks the fields; errors name the field.
    pub fn validate(&self) -> Result<()> {
        let sum: f64 = self.fractions.iter().sum();
        if self.fractions.iter().any(|f| !f.is_finite() || *f < 0.0) || (sum - 1.0).abs() > 1e-9 {
            return Err(PlanError::config(
                "split.fractions",
                format!(
                    "expected three non-negative fractions summing to 1, got {:?}",
                    self.fractions
                ),
            ));
        }
        if !(self.tolerance_pp.is_finite() && self.tolerance_pp >= 0.0) {
            return Err(PlanError::config("split.tolerance_pp", "expected >= 0"));
        }
        Ok(())
    }
}

/// One labelled scenario, as the planner sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScenarioClass {
    /// Its scene.
    pub scene: SceneId,
    /// Its target block.
    pub target: u32,
    /// Whether its deletion is stable.
    pub stable: bool,
}

/// Counts of one split.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SplitStats {
    /// Scenes.
    pub scenes: u64,
    /// Scenarios kept.
    pub scenarios: u64,
    /// Stable scenarios kept.
    pub stable: u64,
    /// Scenarios dropped by balancing.
    pub dropped: u64,
}

impl SplitStats {
    /// Stable fraction of the kept scenarios (0 for an empty split).
    pub fn stable_fraction(&self) -> f64 {
        if self.scenarios == 0 {
            0.0
        } else {
            self.stable as f64 / self.scenarios as f64
        }
    }
}

/// The planner's result.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitPlan {
    /// Split of every scene.
    pub scenes: BTreeMap<SceneId, Split>,
    /// Scenarios kept, per split, in (scene, target) order.
    pub kept: BTreeMap<Split, Vec<(SceneId, u32)>>,
    /// Scenarios dropped by balancing.
    pub dropped: Vec<(SceneId, u32)>,
    /// Per-split counts (train, val, test).
    pub stats: [SplitStats; 3],
    /// Stable fraction of all scenarios before balancing.
    pub overall_stable_fraction: f64,
    /// Largest gap between a non-empty split's stable fraction and the whole's, before
    /// balancing (percentage points).
    pub max_gap_pp: f64,
}

/// Scene quotas by largest remainder, so they sum to `n` and train is never empty when n ≥ 1.
fn quotas(n: usize, fractions: [f64; 3]) -> [usize; 3] {
    let raw: Vec<f64> = fractions.iter().map(|f| f * n as f64).collect();
    let mut q: [usize; 3] = [raw[0] as usize, raw[1] as usize, raw[2] as usize];
    let mut order: Vec<usize> = (0..3).collect();
    order.sort_by(|&a, &b| {
        (raw[b] - raw[b].floor())
            .total_cmp(&(raw[a] - raw[a].floor()))
            .then(a.cmp(&b))
    });
    let mut left = n - q.iter().sum::<usize>();
    for &i in order.iter().cycle().take(3 * 3) {
        if left == 0 {
            break;
        }
        q[i] += 1;
        left -= 1;
    }
    if n > 0 && q[0] == 0 {
        let donor = if q[1] >= q[2] { 1 } else { 2 };
        q[donor] -= 1;
        q[0] += 1;
    }
    q
}

/// The worst gap between a non-empty split's stable fraction and `overall`.
fn gap_of(c: &[(i64, i64); 3], overall: f64) -> f64 {
    c.iter()
        .filter(|(_, n)| *n > 0)
        .map(|(st, n)| (*st as f64 / *n as f64 - overall).abs())
        .fold(0.0, f64::max)
}

/// Most swaps the local search makes.
const MAX_SWAPS: usize = 500;

/// The split search: while the worst gap is above `tol`, the swap of one scene of split `a`
/// with one of split `b` (a < b) that shrinks it most, the first in scan order (a, b, then
/// position in `a`, then in `b`) among equals; at most [`MAX_SWAPS`]. `members[s]` holds each
/// scene's (stable, scenarios) in the split's order; returns the swaps (a, ia, b, ib) in
/// order, and leaves `counts` at the result.
///
/// A swap's effect depends only on the two scenes' (stable, scenarios) classes, so each
/// candidate class pair is tried once, at the first position of each class: O(classes²) per
/// swap instead of O(scenes²), with exactly the choices a scan of every pair makes.
fn local_search(
    members: &[Vec<(u64, u64)>],
    counts: &mut [(i64, i64); 3],
    overall: f64,
    tol: f64,
) -> Vec<(usize, usize, usize, usize)> {
    use std::collections::BTreeSet;
    // Per split, per class, the positions holding it.
    let mut at: Vec<BTreeMap<(u64, u64), BTreeSet<usize>>> = vec![BTreeMap::new(); 3];
    for (s, list) in members.iter().enumerate() {
        for (i, c) in list.iter().enumerate() {
            at[s].entry(*c).or_default().insert(i);
        }
    }
    let mut swaps = Vec::new();
    for _ in 0..MAX_SWAPS {
        let current = gap_of(counts, overall);
        if current <= tol {
            break;
        }
        // (gap, a, ia, b, ib, class a, class b)
        type Best = (f64, usize, usize, usize, usize, (u64, u64), (u64, u64));
        let mut best: Option<Best> = None;
        for a in 0..3 {
            for b in a + 1..3 {
                for (&(sa, na), pa) in &at[a] {
                    let Some(&ia) = pa.first() else { continue };
                    for (&(sb, nb), pb) in &at[b] {
                        let Some(&ib) = pb.first() else { continue };
                        if (sa, na) == (sb, nb) {
                            continue;
                        }
                        let mut c = *counts;
                        c[a].0 += sb as i64 - sa as i64;
                        c[a].1 += nb as i64 - na as i64;
                        c[b].0 += sa as i64 - sb as i64;
                        c[b].1 += na as i64 - nb as i64;
                        let g = gap_of(&c, overall);
                        if g >= current - 1e-12 {
                            continue;
                        }
                        let better = match best {
                            None => true,
                            Some((bg, ba, bia, bb, bib, ..)) => {
                                g < bg || (g == bg && (a, b) == (ba, bb) && (ia, ib) < (bia, bib))
                            }
                        };
                        if better {
                            best = Some((g, a, ia, b, ib, (sa, na), (sb, nb)));
                        }
                    }
                }
            }
        }
        let Some((_, a, ia, b, ib, ca, cb)) = best else {
            break;
        };
        debug_assert!(at[a].get(&ca).is_some_and(|p| p.contains(&ia)));
        counts[a].0 += cb.0 as i64 - ca.0 as i64;
        counts[a].1 += cb.1 as i64 - ca.1 as i64;
        counts[b].0 += ca.0 as i64 - cb.0 as i64;
        counts[b].1 += ca.1 as i64 - cb.1 as i64;
        for (s, i, from, to) in [(a, ia, ca, cb), (b, ib, cb, ca)] {
            if let Some(set) = at[s].get_mut(&from) {
                set.remove(&i);
                if set.is_empty() {
                    at[s].remove(&from);
                }
            }
            at[s].entry(to).or_default().insert(i);
        }
        swaps.push((a, ia, b, ib));
    }
    swaps
}

/// Plans the splits. Deterministic in `seed` and the input set (not its order).
pub fn plan(seed: u64, scenarios: &[ScenarioClass], cfg: &SplitConfig) -> Result<SplitPlan> {
    cfg.validate()?;
    // Per scene: (stable, total).
    let mut per_scene: BTreeMap<SceneId, (u64, u64)> = BTreeMap::new();
    for s in scenarios {
        let e = per_scene.entry(s.scene).or_default();
        e.0 += u64::from(s.stable);
        e.1 += 1;
    }
    // Seeded order: a hash of (seed, scene), independent of the input order.
    let mut order: Vec<(u64, SceneId)> = per_scene
        .keys()
        .map(|&id| (Stream::from_words(&[seed, id.0, 0x5e1]).next_u64(), id))
        .collect();
    order.sort();
    let q = quotas(order.len(), cfg.fractions);
    let mut members: [Vec<SceneId>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for (i, (_, id)) in order.iter().enumerate() {
        let s = if i < q[0] {
            0
        } else if i < q[0] + q[1] {
            1
        } else {
            2
        };
        members[s].push(*id);
    }
    let total_stable: u64 = per_scene.values().map(|v| v.0).sum();
    let total: u64 = per_scene.values().map(|v| v.1).sum();
    let overall = if total == 0 {
        0.0
    } else {
        total_stable as f64 / total as f64
    };

    // Local search: swap single scenes between splits while the worst gap shrinks.
    let mut counts: [(i64, i64); 3] = [(0, 0); 3];
    for s in 0..3 {
        for id in &members[s] {
            let (st, n) = per_scene[id];
            counts[s].0 += st as i64;
            counts[s].1 += n as i64;
        }
    }
    let classes: Vec<Vec<(u64, u64)>> = members
        .iter()
        .map(|m| m.iter().map(|id| per_scene[id]).collect())
        .collect();
    let tol = cfg.tolerance_pp / 100.0;
    let swaps = local_search(&classes, &mut counts, overall, tol);
    for (a, ia, b, ib) in swaps {
        let (ida, idb) = (members[a][ia], members[b][ib]);
        members[a][ia] = idb;
        members[b][ib] = ida;
    }
    let gap = |c: &[(i64, i64); 3]| gap_of(c, overall);
    let max_gap_pp = 100.0 * gap(&counts);

    let mut scenes = BTreeMap::new();
    for (s, list) in members.iter().enumerate() {
        for id in list {
            scenes.insert(*id, Split::ALL[s]);
        }
    }
    let mut by_split: BTreeMap<Split, Vec<ScenarioClass>> = BTreeMap::new();
    let mut sorted: Vec<ScenarioClass> = scenarios.to_vec();
    sorted.sort_by_key(|s| (s.scene, s.target));
    sorted.dedup_by_key(|s| (s.scene, s.target));
    for s in sorted {
        by_split.entry(scenes[&s.scene]).or_default().push(s);
    }
    let mut kept = BTreeMap::new();
    let mut dropped = Vec::new();
    let mut stats = [SplitStats::default(); 3];
    for (i, split) in Split::ALL.iter().enumerate() {
        let list = by_split.remove(split).unwrap_or_default();
        stats[i].scenes = members[i].len() as u64;
        let mut keep: Vec<ScenarioClass> = list.clone();
        if cfg.balance == Balance::Equal {
            let n_stable = list.iter().filter(|s| s.stable).count();
            let n = n_stable.min(list.len() - n_stable);
            let mut pick = |want: bool| -> Vec<ScenarioClass> {
                let mut class: Vec<(u64, ScenarioClass)> = list
                    .iter()
                    .filter(|s| s.stable == want)
                    .map(|s| {
                        (
                            Stream::from_words(&[seed, s.scene.0, u64::from(s.target), 0xba1])
                                .next_u64(),
                            *s,
                        )
                    })
                    .collect();
                class.sort_by_key(|(h, s)| (*h, s.scene, s.target));
                for (_, s) in &class[n..] {
                    dropped.push((s.scene, s.target));
                }
                class[..n].iter().map(|(_, s)| *s).collect()
            };
            let mut k = pick(true);
            k.extend(pick(false));
            k.sort_by_key(|s| (s.scene, s.target));
            keep = k;
            stats[i].dropped = (list.len() - keep.len()) as u64;
        }
        stats[i].scenarios = keep.len() as u64;
        stats[i].stable = keep.iter().filter(|s| s.stable).count() as u64;
        kept.insert(*split, keep.iter().map(|s| (s.scene, s.target)).collect());
    }
    dropped.sort();
    Ok(SplitPlan {
        scenes,
        kept,
        dropped,
        stats,
        overall_stable_fraction: overall,
        max_gap_pp,
    })
}

#[cfg(test)]
mod tests;
