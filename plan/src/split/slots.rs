//! The split planner over scenes read one at a time ([`Scenarios`]), holding a few bytes per
//! scene and none per scenario: the coordinator plans a job of 1e7 scenes from its per-scene
//! tallies (docs/benchmarks.md, "Coordinator memory"), and `farm generate` from its labels, with
//! the same code. Balancing keeps the `n` lowest-hashed scenarios of a split's majority class;
//! the plan holds that cut as the `n`-th hash, found by a histogram over two passes, not as a
//! list of the scenarios kept.

use std::collections::BTreeMap;

use farm_schemas::rng::Stream;
use farm_schemas::SceneId;

use super::{
    gap_of, local_search, quotas, Balance, ScenarioClass, Split, SplitConfig, SplitPlan, SplitStats,
};
use crate::error::{PlanError, Result};

/// Labelled scenarios as the planners read them: scenes in slots `0..slots()`, ids ascending
/// with the slot; a slot without scenarios (rejected, not labelled) takes no part.
pub trait Scenarios {
    /// Slots.
    fn slots(&self) -> usize;
    /// The scene in a slot.
    fn id(&self, slot: usize) -> SceneId;
    /// (stable, scenarios) of the slot's scene.
    fn counts(&self, slot: usize) -> (u32, u32);
    /// The slot's scenarios, target ascending: (target, stable).
    fn each(&self, slot: usize, f: &mut dyn FnMut(u32, bool));
}

/// A list of scenarios sorted by (scene, target), once each, as [`Scenarios`].
#[derive(Debug, Clone)]
pub struct SortedClasses {
    classes: Vec<ScenarioClass>,
    /// Per slot, where its scenarios start in `classes` (one more entry at the end).
    starts: Vec<usize>,
}

impl SortedClasses {
    /// Sorts and de-duplicates `scenarios`.
    pub fn new(scenarios: &[ScenarioClass]) -> Self {
        let mut classes = scenarios.to_vec();
        classes.sort_by_key(|s| (s.scene, s.target));
        classes.dedup_by_key(|s| (s.scene, s.target));
        let mut starts = Vec::new();
        for (i, c) in classes.iter().enumerate() {
            if i == 0 || classes[i - 1].scene != c.scene {
                starts.push(i);
            }
        }
        starts.push(classes.len());
        SortedClasses { classes, starts }
    }

    fn of(&self, slot: usize) -> &[ScenarioClass] {
        &self.classes[self.starts[slot]..self.starts[slot + 1]]
    }
}

impl Scenarios for SortedClasses {
    fn slots(&self) -> usize {
        self.starts.len() - 1
    }

    fn id(&self, slot: usize) -> SceneId {
        self.classes[self.starts[slot]].scene
    }

    fn counts(&self, slot: usize) -> (u32, u32) {
        let s = self.of(slot);
        (s.iter().filter(|c| c.stable).count() as u32, s.len() as u32)
    }

    fn each(&self, slot: usize, f: &mut dyn FnMut(u32, bool)) {
        for c in self.of(slot) {
            f(c.target, c.stable);
        }
    }
}

/// Which of a split's scenarios balancing keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cut {
    /// Every one.
    All,
    /// Every one of the minority class, and of the majority class (`stable`) those whose
    /// (hash, scene, target) is at most `last` (none when `last` is `None`).
    Majority {
        stable: bool,
        last: Option<(u64, SceneId, u32)>,
    },
}

/// Not in any split: the slot has no scenarios.
const NO_SPLIT: u8 = u8::MAX;

/// The planner's result, per slot: one byte a scene, and the balancing cut per split.
#[derive(Debug, Clone, PartialEq)]
pub struct SlotSplit {
    seed: u64,
    split: Vec<u8>,
    cut: [Cut; 3],
    /// Per-split counts (train, val, test).
    pub stats: [SplitStats; 3],
    /// Stable fraction of all scenarios before balancing.
    pub overall_stable_fraction: f64,
    /// Largest gap between a non-empty split's stable fraction and the whole's, before
    /// balancing (percentage points).
    pub max_gap_pp: f64,
}

fn balance_hash(seed: u64, scene: SceneId, target: u32) -> u64 {
    Stream::from_words(&[seed, scene.0, u64::from(target), 0xba1]).next_u64()
}

impl SlotSplit {
    /// The split of the scene in `slot` (none when it has no scenarios).
    pub fn split(&self, slot: usize) -> Option<Split> {
        self.split
            .get(slot)
            .and_then(|&s| Split::ALL.get(usize::from(s)))
            .copied()
    }

    /// Whether balancing keeps the scenario (`target`, `stable`) of the scene in `slot`.
    pub fn kept(&self, slot: usize, id: SceneId, target: u32, stable: bool) -> bool {
        let Some(s) = self.split(slot) else {
            return false;
        };
        match self.cut[s as usize] {
            Cut::All => true,
            Cut::Majority { stable: maj, last } => {
                stable != maj
                    || last.is_some_and(|l| (balance_hash(self.seed, id, target), id, target) <= l)
            }
        }
    }

    /// The kept targets of the scene in `slot`, ascending.
    pub fn kept_targets(&self, src: &dyn Scenarios, slot: usize) -> Vec<u32> {
        let id = src.id(slot);
        let mut out = Vec::new();
        src.each(slot, &mut |t, st| {
            if self.kept(slot, id, t, st) {
                out.push(t);
            }
        });
        out
    }

    /// Every scene's split and every kept and dropped scenario, as lists (for a job small
    /// enough to hold them: `farm generate`, tests).
    pub fn expand(&self, src: &dyn Scenarios) -> SplitPlan {
        let mut scenes = BTreeMap::new();
        let mut kept: BTreeMap<Split, Vec<(SceneId, u32)>> =
            Split::ALL.iter().map(|s| (*s, Vec::new())).collect();
        let mut dropped = Vec::new();
        for slot in 0..src.slots() {
            let Some(split) = self.split(slot) else {
                continue;
            };
            let id = src.id(slot);
            scenes.insert(id, split);
            let list = kept.entry(split).or_default();
            src.each(slot, &mut |t, st| {
                if self.kept(slot, id, t, st) {
                    list.push((id, t));
                } else {
                    dropped.push((id, t));
                }
            });
        }
        SplitPlan {
            scenes,
            kept,
            dropped,
            stats: self.stats,
            overall_stable_fraction: self.overall_stable_fraction,
            max_gap_pp: self.max_gap_pp,
        }
    }
}

/// Plans the splits of `src`. Deterministic in `seed` and the scenarios (see [`super::plan`]).
pub fn plan_slots(seed: u64, src: &dyn Scenarios, cfg: &SplitConfig) -> Result<SlotSplit> {
    cfg.validate()?;
    let slots = src.slots();
    if u32::try_from(slots).is_err() {
        return Err(PlanError::config(
            "generation",
            format!(
                "{slots} scenes to split: at most {} can be planned",
                u32::MAX
            ),
        ));
    }
    // Seeded order: a hash of (seed, scene), independent of the input order (ids ascend with
    // the slot, so a tie orders as the ids do).
    let mut order: Vec<(u64, u32)> = (0..slots)
        .filter(|&s| src.counts(s).1 > 0)
        .map(|s| {
            (
                Stream::from_words(&[seed, src.id(s).0, 0x5e1]).next_u64(),
                s as u32,
            )
        })
        .collect();
    order.sort_unstable();
    let q = quotas(order.len(), cfg.fractions);
    let mut members: [Vec<u32>; 3] = [
        Vec::with_capacity(q[0]),
        Vec::with_capacity(q[1]),
        Vec::with_capacity(q[2]),
    ];
    for (i, (_, slot)) in order.iter().enumerate() {
        let s = if i < q[0] {
            0
        } else if i < q[0] + q[1] {
            1
        } else {
            2
        };
        members[s].push(*slot);
    }
    drop(order);
    let mut counts: [(i64, i64); 3] = [(0, 0); 3];
    let classes: Vec<Vec<(u32, u32)>> = members
        .iter()
        .enumerate()
        .map(|(s, m)| {
            m.iter()
                .map(|&slot| {
                    let c = src.counts(slot as usize);
                    counts[s].0 += i64::from(c.0);
                    counts[s].1 += i64::from(c.1);
                    c
                })
                .collect()
        })
        .collect();
    let (total_stable, total) = counts
        .iter()
        .fold((0i64, 0i64), |t, c| (t.0 + c.0, t.1 + c.1));
    let overall = if total == 0 {
        0.0
    } else {
        total_stable as f64 / total as f64
    };

    // Local search: swap single scenes between splits while the worst gap shrinks.
    let swaps = local_search(&classes, &mut counts, overall, cfg.tolerance_pp / 100.0);
    drop(classes);
    for (a, ia, b, ib) in swaps {
        let (x, y) = (members[a][ia], members[b][ib]);
        members[a][ia] = y;
        members[b][ib] = x;
    }
    let max_gap_pp = 100.0 * gap_of(&counts, overall);

    let mut split = vec![NO_SPLIT; slots];
    let mut stats = [SplitStats::default(); 3];
    for (s, list) in members.iter().enumerate() {
        stats[s].scenes = list.len() as u64;
        for &slot in list {
            split[slot as usize] = s as u8;
        }
    }
    drop(members);
    let mut plan = SlotSplit {
        seed,
        split,
        cut: [Cut::All; 3],
        stats,
        overall_stable_fraction: overall,
        max_gap_pp,
    };
    for (s, &(st, n)) in counts.iter().enumerate() {
        let (st, n) = (st as u64, n as u64);
        let stats = &mut plan.stats[s];
        if cfg.balance == Balance::None || st * 2 == n {
            (stats.scenarios, stats.stable) = (n, st);
            continue;
        }
        let keep = st.min(n - st);
        let majority = st > n - st;
        let last = nth_smallest(&plan, src, s as u8, majority, keep);
        plan.cut[s] = Cut::Majority {
            stable: majority,
            last,
        };
        let stats = &mut plan.stats[s];
        (stats.scenarios, stats.stable, stats.dropped) = (2 * keep, keep, n - 2 * keep);
    }
    Ok(plan)
}

/// The `n`-th smallest (hash, scene, target) among split `s`'s scenarios of class `stable`
/// (`n` from 1; none for 0): a histogram of the hashes' top bits finds its bucket, and a
/// second pass sorts that bucket alone.
fn nth_smallest(
    plan: &SlotSplit,
    src: &dyn Scenarios,
    s: u8,
    stable: bool,
    n: u64,
) -> Option<(u64, SceneId, u32)> {
    if n == 0 {
        return None;
    }
    const BITS: u32 = 16;
    let bucket = |h: u64| (h >> (64 - BITS)) as usize;
    let each = |f: &mut dyn FnMut(u64, SceneId, u32)| {
        for slot in 0..src.slots() {
            if plan.split.get(slot) != Some(&s) {
                continue;
            }
            let id = src.id(slot);
            src.each(slot, &mut |t, st| {
                if st == stable {
                    f(balance_hash(plan.seed, id, t), id, t);
                }
            });
        }
    };
    let mut hist = vec![0u64; 1 << BITS];
    each(&mut |h, _, _| hist[bucket(h)] += 1);
    let mut below = 0u64;
    let mut at = None;
    for (b, &c) in hist.iter().enumerate() {
        if below + c >= n {
            at = Some(b);
            break;
        }
        below += c;
    }
    let at = at?;
    let mut inside = Vec::new();
    each(&mut |h, id, t| {
        if bucket(h) == at {
            inside.push((h, id, t));
        }
    });
    inside.sort_unstable();
    inside.get((n - below - 1) as usize).copied()
}
