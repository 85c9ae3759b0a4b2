//! `farm bench read`: how fast a dataset streams, measured on one core — raw decode (verified
//! shard → images) and the full loader (→ RGB-D-M tensors) — and the peak resident memory, which
//! must not grow with the number of shards (`--repeat` lists every shard several times).

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use farm_dataset::{Manifest, ShardFile};

use crate::error::Result;
use farm_trainer::loader::{Loader, LoaderConfig};

/// What one read benchmark measured.
#[derive(Debug, Clone, Serialize)]
pub struct ReadBench {
    /// Shards in the split read.
    pub shards: usize,
    /// Scenarios read (per pass).
    pub samples: u64,
    /// Bytes on disk per scenario.
    pub disk_bytes_per_sample: f64,
    /// Decode only (verified file → rgb8 / f32 depth / mono8): samples per second.
    pub decode_samples_per_s: f64,
    /// Decode only: MB/s of decoded images.
    pub decode_mbps: f64,
    /// The loader (tensors, one loading thread, shuffle on): samples per second.
    pub loader_samples_per_s: f64,
    /// The loader: MB/s of decoded tensors (f32 RGB-D-M plus effect mask).
    pub loader_tensor_mbps: f64,
    /// The loader: seconds until its first sample (the first window's shards loaded).
    pub loader_first_sample_s: f64,
    /// Peak resident set size of the process (MiB) after both passes.
    pub peak_rss_mib: f64,
}

/// Measures split `split` of the dataset in `dir`, shuffling with a `buffer`-scenario window.
pub fn read(dir: &Path, split: &str, buffer: u64) -> Result<ReadBench> {
    let m = Manifest::read(dir)?;
    let entry = m.split(split)?;
    let disk: u64 = entry.shards.iter().map(|s| s.bytes).sum();

    let t = Instant::now();
    let mut n = 0u64;
    let mut bytes = 0usize;
    for s in &entry.shards {
        let f = ShardFile::open(&Manifest::shard_path(dir, s), None)?;
        for step in f.steps()? {
            let sample = step?.decode(f.path())?;
            bytes += sample
                .views
                .iter()
                .map(|v| v.rgb.len() + 4 * v.depth.len() + v.segmentation.len())
                .sum::<usize>();
            n += 1;
        }
    }
    let decode_s = t.elapsed().as_secs_f64();

    let loader = Loader::open(
        dir,
        LoaderConfig {
            split: split.into(),
            buffer,
            ..LoaderConfig::default()
        },
    )?;
    let t = Instant::now();
    let mut ln = 0u64;
    let mut tensor = 0usize;
    let mut first = None;
    for s in loader.epoch(0)? {
        let s = s?;
        first.get_or_insert_with(|| t.elapsed().as_secs_f64());
        tensor += s.tensor_bytes();
        ln += 1;
        std::hint::black_box(&s);
    }
    let load_s = t.elapsed().as_secs_f64();
    Ok(ReadBench {
        shards: entry.shards.len(),
        samples: n,
        disk_bytes_per_sample: disk as f64 / n.max(1) as f64,
        decode_samples_per_s: n as f64 / decode_s,
        decode_mbps: bytes as f64 / 1e6 / decode_s,
        loader_samples_per_s: ln as f64 / load_s,
        loader_tensor_mbps: tensor as f64 / 1e6 / load_s,
        loader_first_sample_s: first.unwrap_or(load_s),
        peak_rss_mib: super::peak_rss_mib(),
    })
}

/// Writes to `out` a dataset whose every split lists each shard of `dir` `k` times (hard links,
/// or copies across file systems): `k` times the shards with the same content, for showing that
/// memory does not grow with the shard count.
pub fn replicate(dir: &Path, k: usize, out: &Path) -> Result<()> {
    let io = |p: &Path| {
        let p = p.display().to_string();
        move |cause| farm_dataset::DatasetError::Io { path: p, cause }
    };
    let mut m = Manifest::read(dir)?;
    for split in m.splits.values_mut() {
        let mut shards = Vec::new();
        for copy in 0..k {
            for s in &split.shards {
                let mut s = s.clone();
                let rel = format!("r{copy}-{}", s.path.replace('/', "-"));
                let dest = out.join(&rel);
                std::fs::create_dir_all(out).map_err(io(out))?;
                let src = Manifest::shard_path(dir, &s);
                if std::fs::hard_link(&src, &dest).is_err() {
                    std::fs::copy(&src, &dest).map_err(io(&dest))?;
                }
                s.path = rel;
                shards.push(s);
            }
        }
        split.scenarios *= k as u64;
        split.positives *= k as u64;
        split.shards = shards;
    }
    m.total_scenarios *= k as u64;
    m.total_positives *= k as u64;
    m.write_atomically(out)?;
    Ok(())
}
