//! The streaming reader: a split of a dataset directory as an iterator of [`Sample`]s.
//!
//! The epoch's order comes from [`EpochPlan`] (index arithmetic only). A background thread
//! loads the next window's shards — in parallel on `threads` threads, each shard verified whole
//! before any of its scenarios is used — and decodes only this rank's scenarios; the consumer
//! turns them into tensors. Results are placed by global position, so neither the thread count
//! nor the world size changes what a position holds. Memory: the window being consumed plus the
//! one being prepared (a rendezvous channel), each holding `(buffer + largest shard) / world`
//! decoded scenarios, plus one raw shard per loading thread — independent of the shard count —
//! and, with [`LoaderConfig::cache_mib`], the decoded shards kept across epochs up to that cap.

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};

use serde::{Deserialize, Serialize};

use farm_dataset::{Location, Manifest, ShardEntry, ShardFile, ShardSample, Store};

use crate::error::{Result, TrainerError};
use crate::order::{EpochPlan, Partition};
use crate::tensor::{from_shard_sample, Sample};

/// How to read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoaderConfig {
    /// `train`, `val` or `test`.
    pub split: String,
    /// Shuffle seed (the order of epoch `e` depends on seed and `e` only).
    pub seed: u64,
    /// Shuffle window in scenarios (rounded up to whole shards).
    pub buffer: u64,
    /// This reader's rank.
    pub rank: u64,
    /// Number of readers.
    pub world: u64,
    /// Shard-loading threads.
    pub threads: usize,
    /// Check every shard's SHA-256 against the manifest before using it.
    pub verify_sha256: bool,
    /// Keep decoded shards in memory up to this many MiB (0: off; one rank only), so a split
    /// that fits is read and decoded once and later epochs reuse it: decoding is most of what
    /// the reader costs a step (docs/benchmarks.md "Training the MVCNN"). Shards past the cap
    /// stream as before.
    #[serde(default)]
    pub cache_mib: u64,
}

impl Default for LoaderConfig {
    fn default() -> Self {
        LoaderConfig {
            split: "train".into(),
            seed: 0,
            buffer: 256,
            rank: 0,
            world: 1,
            threads: 1,
            verify_sha256: false,
            cache_mib: 0,
        }
    }
}

/// Where a reader stands: small, serialisable, enough to resume exactly.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoaderState {
    /// The split read.
    pub split: String,
    /// The shuffle seed.
    pub seed: u64,
    /// The shuffle window.
    pub buffer: u64,
    /// This reader's rank.
    pub rank: u64,
    /// Number of readers.
    pub world: u64,
    /// The epoch.
    pub epoch: u64,
    /// Samples this rank has already yielded in the epoch.
    pub consumed: u64,
}

/// An open split.
#[derive(Debug, Clone)]
pub struct Loader {
    store: Store,
    shards: Vec<ShardEntry>,
    counts: Vec<u64>,
    cfg: LoaderConfig,
    part: Partition,
    manifest: Manifest,
    cache: Arc<Cache>,
}

/// Decoded shards kept across epochs ([`LoaderConfig::cache_mib`]): each whole, in step order,
/// until the cap is reached; shared by every epoch of one [`Loader`] and its clones.
#[derive(Debug, Default)]
struct Cache {
    cap_bytes: u64,
    state: Mutex<CacheState>,
}

#[derive(Debug, Default)]
struct CacheState {
    used_bytes: u64,
    shards: BTreeMap<usize, Arc<Vec<Arc<ShardSample>>>>,
}

impl Cache {
    fn get(&self, shard: usize) -> Option<Arc<Vec<Arc<ShardSample>>>> {
        self.state.lock().ok()?.shards.get(&shard).cloned()
    }

    /// Keeps a shard's decoded steps if they fit under the cap.
    fn offer(&self, shard: usize, steps: Arc<Vec<Arc<ShardSample>>>) {
        let bytes: u64 = steps.iter().map(|s| decoded_bytes(s)).sum();
        if let Ok(mut st) = self.state.lock() {
            if st.used_bytes + bytes <= self.cap_bytes && !st.shards.contains_key(&shard) {
                st.used_bytes += bytes;
                st.shards.insert(shard, steps);
            }
        }
    }

    fn enabled(&self) -> bool {
        self.cap_bytes > 0
    }
}

/// What a decoded scenario holds in memory, near enough for a cap: its images, and a
/// kilobyte for its labels and message.
fn decoded_bytes(s: &ShardSample) -> u64 {
    let images: usize = s
        .views
        .iter()
        .map(|v| v.rgb.len() + 4 * v.depth.len() + v.segmentation.len())
        .sum();
    images as u64 + 1024
}

impl Loader {
    /// Opens split `cfg.split` of the dataset in `dir` (refuses an unfinished dataset).
    pub fn open(dir: &Path, cfg: LoaderConfig) -> Result<Self> {
        Self::open_at(&Location::Local(dir.to_path_buf()), cfg)
    }

    /// Opens a split of the dataset at a directory or an object-store prefix (`s3://`,
    /// `gs://`): shards are then fetched whole, one GET each, by the loading threads.
    pub fn open_at(root: &Location, cfg: LoaderConfig) -> Result<Self> {
        let part = Partition::new(cfg.rank, cfg.world)?;
        if cfg.threads == 0 {
            return Err(TrainerError::config("threads", "expected at least 1"));
        }
        if cfg.buffer == 0 {
            return Err(TrainerError::config(
                "buffer",
                "expected at least 1 scenario",
            ));
        }
        let store = Store::open(root)?;
        let manifest = Manifest::read_from(&store)?;
        let shards = manifest.split(&cfg.split)?.shards.clone();
        let counts = shards.iter().map(|s| s.scenarios).collect();
        // One rank's positions in a shard change from epoch to epoch, so only a lone reader
        // (which wants every step) gains from keeping shards.
        let cap_bytes = if cfg.world == 1 {
            cfg.cache_mib.saturating_mul(1 << 20)
        } else {
            0
        };
        Ok(Loader {
            store,
            shards,
            counts,
            cfg,
            part,
            manifest,
            cache: Arc::new(Cache {
                cap_bytes,
                ..Cache::default()
            }),
        })
    }

    /// The extraction model behind the dataset's directional labels (its manifest's).
    pub fn extraction_model(&self) -> &str {
        &self.manifest.extraction_model
    }

    /// The dataset's manifest, as read when the loader opened.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Scenarios in the split.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Samples this rank yields per epoch (`total / world`; see [`crate::order`] for the rest).
    pub fn per_rank(&self) -> u64 {
        self.part.per_rank(self.total())
    }

    /// The plan of epoch `epoch`.
    pub fn plan(&self, epoch: u64) -> EpochPlan {
        EpochPlan::new(&self.counts, self.cfg.seed, epoch, self.cfg.buffer)
    }

    /// The first scenario of the split, in manifest order, that `wanted` accepts, read shard
    /// by shard: what a run checks before its first epoch (the view size, that the task has a
    /// scenario to learn from) at the cost of the shards up to that scenario, not of a whole
    /// shuffle window. Positions are the shard's, not an epoch's.
    pub fn first_where(
        &self,
        mut wanted: impl FnMut(&Sample) -> Result<bool>,
    ) -> Result<Option<Sample>> {
        for entry in &self.shards {
            let sha = self.cfg.verify_sha256.then_some(entry.sha256.as_str());
            let file = ShardFile::fetch(&self.store, &entry.path, sha)?;
            for step in file.steps()? {
                let step = step?;
                let s = from_shard_sample(
                    &step.decode(file.path())?,
                    step.index,
                    &entry.path,
                    step.index,
                )?;
                if wanted(&s)? {
                    return Ok(Some(s));
                }
            }
        }
        Ok(None)
    }

    /// Streams epoch `epoch` from its start.
    pub fn epoch(&self, epoch: u64) -> Result<EpochIter> {
        self.resume(&LoaderState {
            split: self.cfg.split.clone(),
            seed: self.cfg.seed,
            buffer: self.cfg.buffer,
            rank: self.cfg.rank,
            world: self.cfg.world,
            epoch,
            consumed: 0,
        })
    }

    /// Streams the rest of the epoch a state was saved in.
    pub fn resume(&self, state: &LoaderState) -> Result<EpochIter> {
        let c = &self.cfg;
        let mismatch = [
            ("split", state.split != c.split),
            ("seed", state.seed != c.seed),
            ("buffer", state.buffer != c.buffer),
            ("rank", state.rank != c.rank),
            ("world", state.world != c.world),
        ];
        if let Some((field, _)) = mismatch.iter().find(|(_, m)| *m) {
            return Err(TrainerError::config(
                &format!("state.{field}"),
                "the saved state was taken with a different loader setting",
            ));
        }
        let per_rank = self.per_rank();
        if state.consumed > per_rank {
            return Err(TrainerError::config(
                "state.consumed",
                format!("{} is past the epoch's {per_rank} samples", state.consumed),
            ));
        }
        let plan = self.plan(state.epoch);
        let (tx, rx) = mpsc::sync_channel(0);
        let job = Prefetch {
            store: self.store.clone(),
            shards: self.shards.clone(),
            plan,
            part: self.part,
            from: self.part.global(state.consumed),
            limit: per_rank * self.part.world,
            threads: self.cfg.threads,
            verify: self.cfg.verify_sha256,
            cache: Arc::clone(&self.cache),
        };
        std::thread::Builder::new()
            .name("farm-prefetch".into())
            .spawn(move || job.run(&tx))
            .map_err(|e| TrainerError::Prefetch(e.to_string()))?;
        Ok(EpochIter {
            rx,
            current: VecDeque::new(),
            state: state.clone(),
            per_rank,
            failed: false,
        })
    }
}

/// One decoded scenario waiting to become tensors.
struct Ready {
    global: u64,
    shard: String,
    index: u64,
    sample: Arc<ShardSample>,
}

/// One epoch of one rank; see [`Loader::epoch`].
pub struct EpochIter {
    rx: mpsc::Receiver<Result<Vec<Ready>>>,
    current: VecDeque<Ready>,
    state: LoaderState,
    per_rank: u64,
    failed: bool,
}

impl EpochIter {
    /// The state after the last sample yielded: resume from it to get exactly the rest.
    pub fn state(&self) -> LoaderState {
        self.state.clone()
    }

    /// Samples left in this epoch for this rank.
    pub fn remaining(&self) -> u64 {
        self.per_rank - self.state.consumed
    }
}

impl Iterator for EpochIter {
    type Item = Result<Sample>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.state.consumed >= self.per_rank {
            return None;
        }
        while self.current.is_empty() {
            match self.rx.recv() {
                Ok(Ok(batch)) => self.current = batch.into(),
                Ok(Err(e)) => {
                    self.failed = true;
                    return Some(Err(e));
                }
                Err(_) => {
                    self.failed = true;
                    return Some(Err(TrainerError::Prefetch(format!(
                        "ended after {} of {} samples",
                        self.state.consumed, self.per_rank
                    ))));
                }
            }
        }
        let r = self.current.pop_front()?;
        debug_assert_eq!(
            r.global,
            self.state.consumed * self.state.world + self.state.rank
        );
        self.state.consumed += 1;
        Some(from_shard_sample(&r.sample, r.global, &r.shard, r.index))
    }
}

/// The background half: loads windows in order and hands them over one at a time.
struct Prefetch {
    store: Store,
    shards: Vec<ShardEntry>,
    plan: EpochPlan,
    part: Partition,
    /// First global position to deliver.
    from: u64,
    /// Positions at or past this are the dropped remainder.
    limit: u64,
    threads: usize,
    verify: bool,
    cache: Arc<Cache>,
}

impl Prefetch {
    fn run(&self, tx: &mpsc::SyncSender<Result<Vec<Ready>>>) {
        let Some(first) = self.plan.window_of(self.from) else {
            return;
        };
        for w in first..self.plan.windows().len() {
            let batch = self.window(w);
            let stop = batch.is_err();
            if tx.send(batch).is_err() || stop {
                return; // the consumer hung up, or was told of the error
            }
        }
    }

    /// This rank's scenarios of window `w`, ordered by global position.
    fn window(&self, w: usize) -> Result<Vec<Ready>> {
        let win = &self.plan.windows()[w];
        let items = self.plan.window_items(w);
        // shard → (index in shard → global position), only for positions this rank delivers.
        let mut wanted: BTreeMap<usize, BTreeMap<u64, u64>> = BTreeMap::new();
        for (i, item) in items.iter().enumerate() {
            let p = win.start + i as u64;
            if p >= self.from && p < self.limit && p % self.part.world == self.part.rank {
                wanted.entry(item.shard).or_default().insert(item.index, p);
            }
        }
        let jobs: Vec<(usize, BTreeMap<u64, u64>)> = wanted.into_iter().collect();
        let next = AtomicUsize::new(0);
        let results: Vec<Result<Vec<Ready>>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..self.threads.min(jobs.len()).max(1))
                .map(|_| {
                    scope.spawn(|| {
                        let mut out = Vec::new();
                        loop {
                            let j = next.fetch_add(1, Ordering::Relaxed);
                            let Some((shard, want)) = jobs.get(j) else {
                                return Ok(out);
                            };
                            out.extend(self.load(*shard, want)?);
                        }
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(TrainerError::Prefetch("loader thread panicked".into()))
                    })
                })
                .collect()
        });
        let mut all = Vec::new();
        for r in results {
            all.extend(r?);
        }
        all.sort_by_key(|r| r.global);
        Ok(all)
    }

    /// Reads one shard whole (verified) and decodes the wanted scenarios; with the cache on,
    /// decodes every step once and keeps them while they fit.
    fn load(&self, shard: usize, want: &BTreeMap<u64, u64>) -> Result<Vec<Ready>> {
        let entry = &self.shards[shard];
        let ready = |steps: &[Arc<ShardSample>]| -> Result<Vec<Ready>> {
            want.iter()
                .map(|(&index, &global)| {
                    let sample = steps
                        .get(index as usize)
                        .ok_or_else(|| TrainerError::Count {
                            path: entry.path.clone(),
                            expected: entry.scenarios,
                            found: steps.len() as u64,
                        })?;
                    Ok(Ready {
                        global,
                        shard: entry.path.clone(),
                        index,
                        sample: Arc::clone(sample),
                    })
                })
                .collect()
        };
        if let Some(steps) = self.cache.get(shard) {
            return ready(&steps);
        }
        let sha = self.verify.then_some(entry.sha256.as_str());
        let file = ShardFile::fetch(&self.store, &entry.path, sha)?;
        let keep_all = self.cache.enabled();
        let mut out = Vec::with_capacity(want.len());
        let mut all = Vec::new();
        let mut count = 0u64;
        for step in file.steps()? {
            let step = step?;
            count += 1;
            if keep_all {
                debug_assert_eq!(step.index, all.len() as u64);
                all.push(Arc::new(step.decode(file.path())?));
            } else if let Some(&global) = want.get(&step.index) {
                out.push(Ready {
                    global,
                    shard: entry.path.clone(),
                    index: step.index,
                    sample: Arc::new(step.decode(file.path())?),
                });
            }
        }
        if count != entry.scenarios {
            return Err(TrainerError::Count {
                path: file.path().to_string(),
                expected: entry.scenarios,
                found: count,
            });
        }
        if keep_all {
            out = ready(&all)?;
            self.cache.offer(shard, Arc::new(all));
        }
        Ok(out)
    }
}
