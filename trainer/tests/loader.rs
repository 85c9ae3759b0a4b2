//! The streaming reader on a real dataset (smoke preset, rendered, small shards): partitions,
//! global order, resume, round trip, corruption.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use farm_dataset::{read_shard, Manifest};
use farm_trainer::{Loader, LoaderConfig, LoaderState, Sample, TrainerError};

mod common;

/// Builds the smoke dataset once (3 scenarios per shard, so the train split has many shards).
fn dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| common::smoke_dataset(5, 224, 3)).1
}

fn cfg(rank: u64, world: u64, threads: usize) -> LoaderConfig {
    LoaderConfig {
        split: "train".into(),
        seed: 11,
        buffer: 5,
        rank,
        world,
        threads,
        verify_sha256: true,
        cache_mib: 0,
    }
}

fn read_all(dir: &Path, c: LoaderConfig, epoch: u64) -> Vec<Sample> {
    let l = Loader::open(dir, c).unwrap();
    l.epoch(epoch).unwrap().map(|s| s.unwrap()).collect()
}

/// (shard, index) of each sample.
fn keys(s: &[Sample]) -> Vec<(String, u64)> {
    s.iter().map(|s| (s.shard.clone(), s.index)).collect()
}

#[test]
fn ranks_partition_the_split_in_one_global_order() {
    let dir = dataset();
    let m = Manifest::read(dir).unwrap();
    let total = m.splits["train"].scenarios;
    assert!(m.splits["train"].shards.len() >= 4, "want several shards");
    let whole = read_all(dir, cfg(0, 1, 1), 0);
    assert_eq!(whole.len() as u64, total);
    let all: BTreeSet<_> = keys(&whole).into_iter().collect();
    assert_eq!(all.len() as u64, total, "duplicates in one epoch");
    for world in 1..=4u64 {
        let mut union = BTreeSet::new();
        let per_rank = total / world;
        for rank in 0..world {
            let threads = 1 + (rank as usize % 3);
            let got = read_all(dir, cfg(rank, world, threads), 0);
            assert_eq!(got.len() as u64, per_rank, "world {world} rank {rank}");
            for s in &got {
                // The sample at a global position is the same whatever the world size.
                let p = s.global_position as usize;
                assert_eq!(p as u64 % world, rank);
                assert_eq!((s.shard.clone(), s.index), keys(&whole)[p].clone());
                assert!(union.insert((s.shard.clone(), s.index)), "duplicate");
            }
        }
        // The union is the whole split minus the documented remainder: the last
        // total % world positions of the epoch.
        let kept: BTreeSet<_> = keys(&whole)[..(per_rank * world) as usize]
            .iter()
            .cloned()
            .collect();
        assert_eq!(union, kept, "world {world}");
    }
}

#[test]
fn epochs_reshuffle_and_seeds_repeat() {
    let dir = dataset();
    let a = keys(&read_all(dir, cfg(0, 1, 2), 0));
    let b = keys(&read_all(dir, cfg(0, 1, 1), 0));
    assert_eq!(a, b, "thread count changed the order");
    let e1 = keys(&read_all(dir, cfg(0, 1, 1), 1));
    assert_ne!(a, e1, "epoch 1 repeats epoch 0");
    let mut other = cfg(0, 1, 1);
    other.seed = 12;
    assert_ne!(a, keys(&read_all(dir, other, 0)), "seed ignored");
    let (mut sa, mut se) = (a.clone(), e1);
    sa.sort();
    se.sort();
    assert_eq!(sa, se, "every epoch holds the same samples");
}

#[test]
fn a_resumed_reader_yields_exactly_the_rest() {
    let dir = dataset();
    for (rank, world) in [(0, 1), (1, 3)] {
        let full = read_all(dir, cfg(rank, world, 2), 2);
        let loader = Loader::open(dir, cfg(rank, world, 2)).unwrap();
        let mut it = loader.epoch(2).unwrap();
        let k = full.len() / 2;
        let first: Vec<Sample> = it.by_ref().take(k).map(|s| s.unwrap()).collect();
        let saved = serde_json::to_string(&it.state()).unwrap();
        assert!(saved.len() < 200, "state should be small: {saved}");
        drop(it);
        let state: LoaderState = serde_json::from_str(&saved).unwrap();
        let fresh = Loader::open(dir, cfg(rank, world, 1)).unwrap();
        let rest: Vec<Sample> = fresh.resume(&state).unwrap().map(|s| s.unwrap()).collect();
        assert_eq!(keys(&first), keys(&full[..k]));
        assert_eq!(keys(&rest), keys(&full[k..]), "rank {rank}/{world}");
        assert!(rest.iter().zip(&full[k..]).all(|(a, b)| a == b));
    }
    // A state from other settings is refused, naming the field.
    let loader = Loader::open(dir, cfg(0, 2, 1)).unwrap();
    let mut st = loader.epoch(0).unwrap().state();
    st.world = 3;
    let e = loader.resume(&st).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("state.world"), "{e}");
}

#[test]
fn tensors_hold_the_shard_field_for_field() {
    let dir = dataset();
    let m = Manifest::read(dir).unwrap();
    let got = read_all(dir, cfg(0, 1, 1), 0);
    let mut checked = 0;
    for entry in &m.splits["train"].shards {
        let raw = read_shard(&dir.join(&entry.path)).unwrap();
        for (i, r) in raw.iter().enumerate() {
            let s = got
                .iter()
                .find(|s| s.shard == entry.path && s.index == i as u64)
                .expect("sample missing");
            assert_eq!(s.label, r.label);
            assert_eq!(s.view_count(), r.views.len());
            for (t, v) in s.views().zip(&r.views) {
                let n = t.width * t.height;
                assert_eq!(t.rgbdm.len(), 5 * n);
                for px in 0..n {
                    for c in 0..3 {
                        assert_eq!(t.rgbdm[c * n + px], f32::from(v.rgb[3 * px + c]) / 255.0);
                    }
                    assert_eq!(t.rgbdm[3 * n + px].to_bits(), v.depth[px].to_bits());
                    let id = u32::from(v.segmentation[px]);
                    let is_target = id == r.label.target + 1;
                    assert_eq!(t.rgbdm[4 * n + px], f32::from(u8::from(is_target)));
                    let moved = id > 0 && r.label.agnostic.effect.contains(&(id - 1));
                    assert_eq!(t.effect[px], f32::from(u8::from(moved)));
                }
                assert!(
                    t.rgbdm[4 * n..].contains(&1.0)
                        || !v.segmentation.contains(&((r.label.target + 1) as u8))
                );
            }
            checked += 1;
        }
    }
    assert_eq!(checked, got.len());
}

fn copy_dataset(to: &Path) {
    let from = dataset();
    for entry in walk(from) {
        let rel = entry.strip_prefix(from).unwrap();
        let dest = to.join(rel);
        std::fs::create_dir_all(dest.parent().unwrap()).unwrap();
        std::fs::copy(&entry, &dest).unwrap();
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn damaged_or_unfinished_data_is_an_error_never_a_sample() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("copy");
    copy_dataset(&dir);
    let m = Manifest::read(&dir).unwrap();
    let victim = m.splits["train"].shards[1].path.clone();
    let path = dir.join(&victim);
    let mut bytes = std::fs::read(&path).unwrap();
    let i = bytes.len() / 3;
    bytes[i] ^= 0x01;
    std::fs::write(&path, &bytes).unwrap();
    for verify in [true, false] {
        let mut c = cfg(0, 1, 2);
        c.verify_sha256 = verify;
        let loader = Loader::open(&dir, c).unwrap();
        let mut err = None;
        for s in loader.epoch(0).unwrap() {
            match s {
                Ok(s) => assert_ne!(s.shard, victim, "a damaged shard's sample was yielded"),
                Err(e) => err = Some(e.to_string()),
            }
        }
        let e = err.expect("damage not reported");
        assert!(e.contains(&victim), "verify={verify}: {e}");
    }
    // Truncated.
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let loader = Loader::open(&dir, cfg(0, 1, 1)).unwrap();
    let errs: Vec<TrainerError> = loader.epoch(0).unwrap().filter_map(|s| s.err()).collect();
    assert_eq!(errs.len(), 1);
    // Unfinished: no manifest.
    std::fs::remove_file(dir.join("manifest.json")).unwrap();
    let e = Loader::open(&dir, cfg(0, 1, 1))
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("unfinished"), "{e}");
    // Bad settings name the field.
    let e = Loader::open(dataset(), cfg(4, 4, 1))
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("rank"), "{e}");
    let mut c = cfg(0, 1, 1);
    c.split = "nope".into();
    let e = Loader::open(dataset(), c)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope") && e.contains("train"), "{e}");
}

#[test]
fn a_cached_split_reads_its_shards_once_and_yields_what_an_uncached_one_does() {
    let tmp = tempfile::tempdir().unwrap();
    copy_dataset(tmp.path());
    let plain = Loader::open(tmp.path(), cfg(0, 1, 2)).unwrap();
    let cached = Loader::open(
        tmp.path(),
        LoaderConfig {
            cache_mib: 64,
            ..cfg(0, 1, 2)
        },
    )
    .unwrap();
    let first: Vec<Sample> = cached.epoch(0).unwrap().map(|s| s.unwrap()).collect();
    assert_eq!(
        first,
        plain
            .epoch(0)
            .unwrap()
            .map(|s| s.unwrap())
            .collect::<Vec<_>>()
    );
    let want: Vec<Sample> = plain.epoch(1).unwrap().map(|s| s.unwrap()).collect();
    // A cache smaller than one shard (224 px views: a few MB each) keeps nothing.
    let tiny = Loader::open(
        tmp.path(),
        LoaderConfig {
            cache_mib: 1,
            ..cfg(0, 1, 1)
        },
    )
    .unwrap();
    assert_eq!(
        tiny.epoch(0)
            .unwrap()
            .map(|s| s.unwrap())
            .collect::<Vec<_>>(),
        first
    );
    // With every shard gone, the cached reader still yields the next epoch, in its own order.
    let m = Manifest::read(tmp.path()).unwrap();
    for s in &m.splits["train"].shards {
        std::fs::remove_file(tmp.path().join(&s.path)).unwrap();
    }
    let second: Vec<Sample> = cached.epoch(1).unwrap().map(|s| s.unwrap()).collect();
    assert_eq!(second, want);
    assert_ne!(keys(&second), keys(&first), "epoch 1 is reshuffled");
    // The others read the files, which are gone.
    assert!(plain.epoch(1).unwrap().any(|s| s.is_err()));
    assert!(tiny.epoch(1).unwrap().any(|s| s.is_err()));
}

#[test]
fn the_first_sample_a_run_checks_is_read_from_the_first_shards_in_manifest_order() {
    let dir = dataset();
    let l = Loader::open(dir, cfg(0, 1, 1)).unwrap();
    let m = Manifest::read(dir).unwrap();
    let first = l.first_where(|_| Ok(true)).unwrap().unwrap();
    assert_eq!(
        (first.shard.as_str(), first.index),
        (m.splits["train"].shards[0].path.as_str(), 0)
    );
    let second_shard = &m.splits["train"].shards[1].path;
    let later = l
        .first_where(|s| Ok(&s.shard == second_shard))
        .unwrap()
        .unwrap();
    assert_eq!(later.index, 0);
    assert!(l.first_where(|_| Ok(false)).unwrap().is_none());
}
