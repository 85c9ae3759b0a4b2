//! The split planner (design §7, thesis Table 4.1): a pure function from label records to a
//! scene-disjoint train/val/test assignment whose splits each keep the stable fraction of the
//! whole, with optional 50/50 balancing. Scenes, not scenarios, are split: a scene's scenarios
//! share its images, so splitting them would leak.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use farm_schemas::SceneId;

use crate::error::{PlanError, Result};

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

/// The positions of one class in one split: the search only ever takes a class's first
/// position, so the initial positions stay a sorted list read from a cursor, and only the few
/// a swap brings in sit in a set (4 bytes a scene instead of a tree node each).
#[derive(Debug, Clone, Default)]
struct Positions {
    sorted: Vec<u32>,
    next: usize,
    added: std::collections::BTreeSet<u32>,
}

impl Positions {
    fn first(&self) -> Option<u32> {
        match (self.sorted.get(self.next), self.added.first()) {
            (Some(&a), Some(&b)) => Some(a.min(b)),
            (a, b) => a.or(b).copied(),
        }
    }

    /// Removes the first position (the only one the search removes).
    fn pop_first(&mut self) {
        let from_sorted = self.sorted.get(self.next).copied();
        match (from_sorted, self.added.first().copied()) {
            (Some(a), Some(b)) if b < a => {
                self.added.remove(&b);
            }
            (Some(_), _) => self.next += 1,
            (None, Some(b)) => {
                self.added.remove(&b);
            }
            (None, None) => {}
        }
    }

    fn is_empty(&self) -> bool {
        self.next >= self.sorted.len() && self.added.is_empty()
    }
}

/// The split search: while the worst gap is above `tol`, the swap of one scene of split `a`
/// with one of split `b` (a < b) that shrinks it most, the first in scan order (a, b, then
/// position in `a`, then in `b`) among equals; at most [`MAX_SWAPS`]. `members[s]` holds each
/// scene's (stable, scenarios) in the split's order; returns the swaps (a, ia, b, ib) in
/// order, and leaves `counts` at the result.
///
/// A swap's effect depends only on the two scenes' (stable, scenarios) classes, so each
/// candidate class pair is tried once, at the first position of each class: O(classes²) per
/// swap instead of O(scenes²), with exactly the choices a scan of every pair makes.
pub(crate) fn local_search(
    members: &[Vec<(u32, u32)>],
    counts: &mut [(i64, i64); 3],
    overall: f64,
    tol: f64,
) -> Vec<(usize, usize, usize, usize)> {
    // Per split, per class, the positions holding it.
    let mut at: Vec<BTreeMap<(u32, u32), Positions>> = vec![BTreeMap::new(); 3];
    for (s, list) in members.iter().enumerate() {
        for (i, c) in list.iter().enumerate() {
            // Positions are below the scene count, which fits u32 (checked by the callers).
            at[s].entry(*c).or_default().sorted.push(i as u32);
        }
    }
    let mut swaps = Vec::new();
    for _ in 0..MAX_SWAPS {
        let current = gap_of(counts, overall);
        if current <= tol {
            break;
        }
        // (gap, a, ia, b, ib, class a, class b)
        type Best = (f64, usize, u32, usize, u32, (u32, u32), (u32, u32));
        let mut best: Option<Best> = None;
        for a in 0..3 {
            for b in a + 1..3 {
                for (&(sa, na), pa) in &at[a] {
                    let Some(ia) = pa.first() else { continue };
                    for (&(sb, nb), pb) in &at[b] {
                        let Some(ib) = pb.first() else { continue };
                        if (sa, na) == (sb, nb) {
                            continue;
                        }
                        let (ds, dn) =
                            (i64::from(sb) - i64::from(sa), i64::from(nb) - i64::from(na));
                        let mut c = *counts;
                        c[a].0 += ds;
                        c[a].1 += dn;
                        c[b].0 -= ds;
                        c[b].1 -= dn;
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
        debug_assert_eq!(at[a].get(&ca).and_then(Positions::first), Some(ia));
        let (ds, dn) = (
            i64::from(cb.0) - i64::from(ca.0),
            i64::from(cb.1) - i64::from(ca.1),
        );
        counts[a].0 += ds;
        counts[a].1 += dn;
        counts[b].0 -= ds;
        counts[b].1 -= dn;
        for (s, i, from, to) in [(a, ia, ca, cb), (b, ib, cb, ca)] {
            if let Some(p) = at[s].get_mut(&from) {
                p.pop_first();
                if p.is_empty() {
                    at[s].remove(&from);
                }
            }
            at[s].entry(to).or_default().added.insert(i);
        }
        swaps.push((a, ia as usize, b, ib as usize));
    }
    swaps
}

/// Plans the splits. Deterministic in `seed` and the input set (not its order; a scenario
/// listed twice counts once). The planner itself is [`slots::plan_slots`]; this is its form
/// over a list of scenarios, expanded to every scene's split and every kept scenario.
pub fn plan(seed: u64, scenarios: &[ScenarioClass], cfg: &SplitConfig) -> Result<SplitPlan> {
    let src = slots::SortedClasses::new(scenarios);
    Ok(slots::plan_slots(seed, &src, cfg)?.expand(&src))
}

pub mod slots;

#[cfg(test)]
mod tests;
