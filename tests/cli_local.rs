//! `farm local` as users run it: a coordinator and worker processes over real gRPC, the
//! dataset read back with the trainer's reader, reproducibility across worker counts, bad
//! specs, and Ctrl-C followed by `--resume`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{farm, text};

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use farm_dataset::Manifest;
use farm_trainer::{Loader, LoaderConfig};

/// A smoke job with small tasks and shards, so both phases have several tasks per worker.
fn job(dir: &Path, extra: &str) -> PathBuf {
    let p = dir.join("job.toml");
    std::fs::write(
        &p,
        format!(
            "out = \"unused\"\npreset = \"smoke\"\nseed = 4\n[shards]\nscenarios_per_shard = 4\n[tasks]\nscenes_per_task = 2\n{extra}"
        ),
    )
    .unwrap();
    p
}

fn local(job: &Path, out: &Path, workers: usize) -> Output {
    farm(&[
        "local",
        "--job",
        job.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        &workers.to_string(),
    ])
}

fn shas(m: &Manifest) -> BTreeMap<String, String> {
    m.splits
        .values()
        .flat_map(|s| s.shards.iter().map(|x| (x.path.clone(), x.sha256.clone())))
        .collect()
}

#[test]
fn two_workers_make_a_complete_dataset_the_reader_streams_back() {
    let dir = tempfile::tempdir().unwrap();
    let job = job(dir.path(), "");
    let out = dir.path().join("two");
    let o = local(&job, &out, 2);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("scenarios in") && t.contains("dataset:"), "{t}");
    let m = Manifest::read(&out).unwrap();
    assert!(m.quarantined.is_empty());
    assert!(m.splits["train"].shards.len() >= 3, "several shard tasks");
    let mut total = 0;
    let mut scene_split = BTreeMap::new();
    for (name, split) in &m.splits {
        let loader = Loader::open(
            &out,
            LoaderConfig {
                split: name.clone(),
                verify_sha256: true,
                ..LoaderConfig::default()
            },
        )
        .unwrap();
        let mut n = 0;
        let mut positives = 0;
        let mut seen = BTreeSet::new();
        for s in loader.epoch(0).unwrap() {
            let s = s.unwrap();
            assert!(
                seen.insert((s.label.scene.0, s.label.target)),
                "duplicate scenario"
            );
            let prev = scene_split.insert(s.label.scene.0, name.clone());
            assert!(
                prev.is_none() || prev.as_ref() == Some(name),
                "scene in two splits"
            );
            positives += u64::from(s.label.agnostic.stable);
            n += 1;
        }
        assert_eq!(n, split.scenarios, "split {name}");
        assert_eq!(positives, split.positives, "split {name}");
        total += n;
    }
    assert_eq!(total, m.total_scenarios);
    assert!(total > 0);
    // No temporary file is left, and none is visible under a final name.
    for split in m.splits.keys() {
        for e in std::fs::read_dir(out.join(split)).unwrap() {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(
                name.starts_with("shard-") && name.ends_with(".mcap"),
                "{name}"
            );
        }
    }
}

#[test]
fn one_worker_and_three_workers_write_byte_identical_shards() {
    let dir = tempfile::tempdir().unwrap();
    let job = job(dir.path(), "");
    let (a, b) = (dir.path().join("one"), dir.path().join("three"));
    let o = local(&job, &a, 1);
    assert!(o.status.success(), "{}", text(&o));
    let o = local(&job, &b, 3);
    assert!(o.status.success(), "{}", text(&o));
    let (ma, mb) = (Manifest::read(&a).unwrap(), Manifest::read(&b).unwrap());
    assert!(!shas(&ma).is_empty());
    assert_eq!(shas(&ma), shas(&mb));
    assert_eq!(ma.labelling, mb.labelling);
    // And the single-process build agrees.
    let c = dir.path().join("generate");
    let o = farm(&[
        "generate",
        "--preset",
        "smoke",
        "--seed",
        "4",
        "--scenarios-per-shard",
        "4",
        "--out",
        c.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let mc = Manifest::read(&c).unwrap();
    assert_eq!(shas(&ma), shas(&mc));
    // The coordinator's summary is read back from its committed label rows, in task order:
    // the same sums to the bit as the single process's.
    assert_eq!(ma.labelling, mc.labelling);
    assert_eq!(ma.splits, mc.splits);
}

#[test]
fn a_physics_only_job_writes_the_same_labels_with_any_worker_count() {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("physics.toml");
    std::fs::write(
        &job,
        "out = \"unused\"\npreset = \"smoke\"\nseed = 4\nlabels_only = true\n[tasks]\nscenes_per_task = 1\n",
    )
    .unwrap();
    let (a, b) = (dir.path().join("one"), dir.path().join("two"));
    for (out, n) in [(&a, 1), (&b, 2)] {
        let o = local(&job, out, n);
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).contains("labels only"), "{}", text(&o));
    }
    let la = std::fs::read(a.join("labels.jsonl")).unwrap();
    assert!(!la.is_empty());
    assert_eq!(la, std::fs::read(b.join("labels.jsonl")).unwrap());
    let m = Manifest::read(&a).unwrap();
    assert!(m.splits.values().all(|s| s.shards.is_empty()));
}

#[test]
fn bad_job_specs_are_refused_before_any_work_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"").unwrap();
    let cases = [
        ("bogus = 1\n", "bogus"),
        (
            "[generation.tower]\nparams = [2]\nscenes_per_param = -1\n",
            "generation.tower.scenes_per_param",
        ),
        (
            "[generation.pyramid]\nparams = [2]\nscenes_per_param = 1\n",
            "pyramid",
        ),
        ("[split]\nfractions = [0.5, 0.5, 0.5]\n", "split"),
    ];
    for (extra, field) in cases {
        let job = job(dir.path(), extra);
        let out = dir.path().join("never");
        let o = local(&job, &out, 1);
        assert_eq!(o.status.code(), Some(2), "{extra}: {}", text(&o));
        assert!(text(&o).contains(field), "{extra}: {}", text(&o));
        assert!(!out.exists(), "{extra}: work started");
    }
    let job = job(dir.path(), "");
    let o = local(&job, &file.join("sub"), 1);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("out"), "{}", text(&o));
}

#[test]
fn ctrl_c_stops_cleanly_and_resume_finishes_the_same_dataset() {
    let dir = tempfile::tempdir().unwrap();
    // Demo-sized, with many small shards, so there is time to interrupt mid-render.
    let job_path = dir.path().join("job.toml");
    std::fs::write(
        &job_path,
        "out = \"unused\"\npreset = \"demo\"\n[shards]\nscenarios_per_shard = 8\n[tasks]\nscenes_per_task = 4\n",
    )
    .unwrap();
    let out = dir.path().join("ds");
    let child = Command::new(env!("CARGO_BIN_EXE_farm"))
        .args([
            "local",
            "--job",
            job_path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--workers",
            "2",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for the first published shard: phase 2 is under way.
    let started = Instant::now();
    let published = || {
        std::fs::read_dir(out.join("train"))
            .map(|d| {
                d.flatten()
                    .any(|e| e.file_name().to_string_lossy().starts_with("shard-"))
            })
            .unwrap_or(false)
    };
    while !published() {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no shard published"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // SIGINT, as Ctrl-C sends (kill(2): `/bin/kill` is not on a minimal Debian).
    let pid = i32::try_from(child.id()).unwrap();
    #[allow(unsafe_code)]
    // SAFETY: kill(2) on our own child process; no memory is touched.
    let rc = unsafe { libc::kill(pid, libc::SIGINT) };
    assert_eq!(rc, 0);
    let o = child.wait_with_output().unwrap();
    assert!(
        !o.status.success(),
        "interrupted run must not report success: {}",
        text(&o)
    );
    assert!(text(&o).contains("--resume"), "{}", text(&o));
    assert!(
        !out.join("manifest.json").exists(),
        "an interrupted job has no manifest"
    );
    // Whatever is under a final name is a complete, valid shard.
    for e in std::fs::read_dir(out.join("train")).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("shard-") {
            farm_dataset::read_shard(&e.path()).unwrap();
        }
    }
    // Without --resume the unfinished job is pointed out; with it, the job finishes.
    let o = local(&job_path, &out, 2);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--resume"), "{}", text(&o));
    let o = farm(&[
        "local",
        "--job",
        job_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--resume",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let resumed = Manifest::read(&out).unwrap();
    // The same dataset as an uninterrupted run.
    let reference = dir.path().join("reference");
    let o = local(&job_path, &reference, 2);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(shas(&resumed), shas(&Manifest::read(&reference).unwrap()));
}

/// `farm local` takes the job flags `farm generate` takes, each writing its spec field.
#[test]
fn local_takes_the_same_job_flags_as_generate() {
    let dir = tempfile::tempdir().unwrap();
    let job = job(dir.path(), "");
    let out = dir.path().join("flags");
    let o = farm(&[
        "local",
        "--job",
        job.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "1",
        "--towers",
        "1",
        "--clutter",
        "0",
        "--jenga",
        "0",
        "--seed",
        "9",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let m = Manifest::read(&out).unwrap();
    let g = &m.job_spec;
    assert_eq!(g["tower"]["scenes_per_param"], 1, "{g}");
    assert_eq!(g["clutter"]["scenes_per_param"], 0, "{g}");
    assert_eq!(g["jenga"]["scenes_per_param"], 0, "{g}");
    assert_eq!(g["seed"], 9, "{g}");
    // A scene file is for label / render, and is refused by name.
    let o = farm(&[
        "local",
        "--scenes",
        "x.json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--scenes"), "{}", text(&o));
}
