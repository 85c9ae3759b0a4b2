//! The order of one epoch, as pure index arithmetic over the manifest's shard counts — no data is
//! read to compute it, so every rank computes the same global order and a resumed reader can
//! jump straight to its position.
//!
//! The epoch's order: the split's shards are permuted (seeded by seed and epoch), then cut into
//! consecutive *windows* of whole shards holding at least `buffer` scenarios; the scenarios of a
//! window are fully permuted. That is a shuffle buffer whose contents and draws are known up
//! front: memory is one window (two with prefetch), whatever the number of shards.
//!
//! Partition: global position `p` belongs to rank `p % world`; each rank gets exactly
//! `total / world` samples, and the last `total % world` positions of the epoch are dropped
//! (fewer than `world` samples; a different set each epoch because the order changes).

use crate::error::{Result, TrainerError};
use farm_schemas::rng::Stream;

const SHARD_ORDER: u64 = 1;
const WINDOW_ORDER: u64 = 2;

/// One scenario: shard (index in the split's manifest list) and position in that shard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SampleRef {
    /// Index of the shard in the split's manifest list.
    pub shard: usize,
    /// Position of the scenario in the shard.
    pub index: u64,
}

/// A rank among `world` readers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Partition {
    /// This reader's rank, `0..world`.
    pub rank: u64,
    /// Number of readers.
    pub world: u64,
}

impl Partition {
    /// Checks `rank < world`, `world >= 1`.
    pub fn new(rank: u64, world: u64) -> Result<Self> {
        if world == 0 {
            return Err(TrainerError::config("world", "expected at least 1 reader"));
        }
        if rank >= world {
            return Err(TrainerError::config(
                "rank",
                format!("{rank} is not below the world size {world}"),
            ));
        }
        Ok(Partition { rank, world })
    }

    /// Samples each rank gets from an epoch of `total`.
    pub fn per_rank(&self, total: u64) -> u64 {
        total / self.world
    }

    /// Global position of this rank's `k`-th sample.
    pub fn global(&self, k: u64) -> u64 {
        k * self.world + self.rank
    }
}

/// A window: consecutive shards in the epoch's shard order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Window {
    /// Shard indices, in the epoch's order.
    pub shards: Vec<usize>,
    /// Global position of the window's first sample.
    pub start: u64,
    /// Samples in the window.
    pub len: u64,
}

/// The order of one epoch of one split.
#[derive(Debug, Clone)]
pub struct EpochPlan {
    seed: u64,
    epoch: u64,
    counts: Vec<u64>,
    windows: Vec<Window>,
    total: u64,
}

impl EpochPlan {
    /// Plans epoch `epoch` over shards holding `counts` scenarios each.
    pub fn new(counts: &[u64], seed: u64, epoch: u64, buffer: u64) -> Self {
        let mut order: Vec<usize> = (0..counts.len()).collect();
        Stream::from_words(&[seed, epoch, SHARD_ORDER]).shuffle(&mut order);
        let mut windows = Vec::new();
        let mut cur = Window {
            shards: Vec::new(),
            start: 0,
            len: 0,
        };
        let mut pos = 0u64;
        for s in order {
            cur.shards.push(s);
            cur.len += counts[s];
            pos += counts[s];
            if cur.len >= buffer.max(1) {
                let next = Window {
                    shards: Vec::new(),
                    start: pos,
                    len: 0,
                };
                windows.push(std::mem::replace(&mut cur, next));
            }
        }
        if !cur.shards.is_empty() {
            windows.push(cur);
        }
        EpochPlan {
            seed,
            epoch,
            counts: counts.to_vec(),
            windows,
            total: pos,
        }
    }

    /// Scenarios in the epoch (all ranks).
    pub fn total(&self) -> u64 {
        self.total
    }

    /// The windows, in order.
    pub fn windows(&self) -> &[Window] {
        &self.windows
    }

    /// Index of the window holding global position `p` (`None` past the end).
    pub fn window_of(&self, p: u64) -> Option<usize> {
        if p >= self.total {
            return None;
        }
        Some(self.windows.partition_point(|w| w.start + w.len <= p))
    }

    /// The samples of window `w` in epoch order (position `start + i` is element `i`).
    pub fn window_items(&self, w: usize) -> Vec<SampleRef> {
        let Some(win) = self.windows.get(w) else {
            return Vec::new();
        };
        let mut items: Vec<SampleRef> = win
            .shards
            .iter()
            .flat_map(|&s| (0..self.counts[s]).map(move |index| SampleRef { shard: s, index }))
            .collect();
        Stream::from_words(&[self.seed, self.epoch, WINDOW_ORDER, w as u64]).shuffle(&mut items);
        items
    }

    /// The whole epoch's global order (for tests and small splits; readers go window by window).
    pub fn global_order(&self) -> Vec<SampleRef> {
        (0..self.windows.len())
            .flat_map(|w| self.window_items(w))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_global_order_is_a_permutation_that_changes_per_epoch() {
        let counts = [5, 0, 7, 3, 9, 1];
        let a = EpochPlan::new(&counts, 1, 0, 8);
        let mut got = a.global_order();
        assert_eq!(got.len(), 25);
        let b = EpochPlan::new(&counts, 1, 1, 8).global_order();
        assert_ne!(got, b, "epochs must differ");
        assert_eq!(got, EpochPlan::new(&counts, 1, 0, 8).global_order());
        got.sort();
        got.dedup();
        assert_eq!(got.len(), 25);
        for w in a.windows() {
            assert!(w.len >= 8 || w.start + w.len == 25, "{w:?}");
        }
        for p in 0..25 {
            let w = &a.windows()[a.window_of(p).unwrap()];
            assert!(w.start <= p && p < w.start + w.len);
        }
        assert_eq!(a.window_of(25), None);
    }

    #[test]
    fn partitions_are_checked() {
        assert!(Partition::new(0, 0).is_err());
        assert!(Partition::new(3, 3).is_err());
        let p = Partition::new(2, 3).unwrap();
        assert_eq!(p.per_rank(10), 3);
        assert_eq!(p.global(1), 5);
    }
}
