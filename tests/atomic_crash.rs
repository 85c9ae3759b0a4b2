//! Crash safety of every writer: real `farm` processes killed with SIGKILL at seeded random
//! points while they write each kind of file — label JSONL and its summary, contact sheets and
//! their JSON, shards and the manifest, the trainer's run files and checkpoints. Afterwards every
//! file under its final name is the old complete file, the new complete file, or absent; a
//! killed writer leaves at most hidden temporaries.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use farm_schemas::rng::Stream;

/// Kills per kind of file.
const KILLS: u64 = 6;

/// `farm` with its output discarded and its errors kept.
fn quiet_farm() -> Command {
    let mut c = common::farm_cmd();
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

/// `words` then `path`, as a command line.
fn argv(words: &[&str], path: &Path) -> Vec<String> {
    words
        .iter()
        .map(|s| s.to_string())
        .chain([path.display().to_string()])
        .collect()
}

/// Runs to the end; returns how long it took.
fn complete(args: &[String]) -> Duration {
    let t = Instant::now();
    let o = quiet_farm().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "farm {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    t.elapsed()
}

/// Starts `args` and SIGKILLs it after `after` (or lets it end first).
fn kill_after(args: &[String], after: Duration) {
    let mut child = quiet_farm().args(args).spawn().unwrap();
    let t = Instant::now();
    while t.elapsed() < after {
        if child.try_wait().unwrap().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    // Child::kill is SIGKILL on Unix: no destructor, no flush, no clean-up runs.
    child.kill().unwrap();
    child.wait().unwrap();
}

/// Seeded kill points spread over a whole run's duration.
fn kill_points(purpose: u64, full: Duration) -> Vec<Duration> {
    let mut s = Stream::from_words(&[0xc7a5, purpose]);
    (0..KILLS)
        .map(|_| full.mul_f64(s.range(0.05, 1.0)))
        .collect()
}

/// Every visible file under `dir` (recursively), by path relative to `dir`.
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with('.') {
                continue; // a temporary: never a final name
            }
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_path_buf();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// What is compared of a file: its bytes, except that `farm label --summary` records its own
/// wall time, which is dropped (after checking the JSON is whole).
fn comparable(rel: &Path, bytes: Vec<u8>) -> Vec<u8> {
    if rel.file_name().is_some_and(|n| n == "summary.json") {
        let mut v: serde_json::Value = serde_json::from_slice(&bytes)
            .unwrap_or_else(|e| panic!("{}: not whole JSON: {e}", rel.display()));
        v.as_object_mut().unwrap().remove("elapsed_s");
        return v.to_string().into_bytes();
    }
    bytes
}

/// Every visible file under `dir`, as [`comparable`] sees it.
fn versions(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    files(dir)
        .into_iter()
        .map(|(rel, b)| {
            let c = comparable(&rel, b);
            (rel, c)
        })
        .collect()
}

/// Each file now under `dir` equals its old or its new version, byte for byte.
fn old_or_new(
    what: &str,
    dir: &Path,
    old: &BTreeMap<PathBuf, Vec<u8>>,
    new: &BTreeMap<PathBuf, Vec<u8>>,
) {
    for (rel, bytes) in versions(dir) {
        let ok = old.get(&rel) == Some(&bytes) || new.get(&rel) == Some(&bytes);
        assert!(
            ok,
            "{what}: {} ({} bytes) is neither the old nor the new complete file",
            rel.display(),
            bytes.len()
        );
    }
}

#[test]
fn label_files_are_old_or_new_after_sigkill() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("live");
    let run = |seed: &str, to: &Path| {
        let (jsonl, summary) = (to.join("labels.jsonl"), to.join("summary.json"));
        vec![
            "label".to_string(),
            "--preset".into(),
            "smoke".into(),
            "--seed".into(),
            seed.into(),
            "--quiet".into(),
            "--out".into(),
            jsonl.display().to_string(),
            "--summary".into(),
            summary.display().to_string(),
        ]
    };
    complete(&run("1", &out));
    let old = versions(&out);
    let reference = dir.path().join("new");
    let full = complete(&run("2", &reference));
    let new = versions(&reference);
    assert_ne!(old, new, "the two seeds must give different files");
    for after in kill_points(1, full) {
        kill_after(&run("2", &out), after);
        old_or_new("farm label", &out, &old, &new);
    }
}

#[test]
fn contact_sheets_are_old_or_new_after_sigkill() {
    let dir = tempfile::tempdir().unwrap();
    let run = |seed: &str, to: &Path| {
        argv(
            &[
                "render", "--preset", "smoke", "--seed", seed, "--limit", "3", "--out",
            ],
            to,
        )
    };
    let out = dir.path().join("live");
    complete(&run("1", &out));
    let old = versions(&out);
    let reference = dir.path().join("new");
    let full = complete(&run("2", &reference));
    let new = versions(&reference);
    assert!(!new.is_empty());
    for after in kill_points(2, full) {
        kill_after(&run("2", &out), after);
        old_or_new("farm render", &out, &old, &new);
    }
}

#[test]
fn shards_and_manifest_are_whole_or_absent_after_sigkill() {
    let dir = tempfile::tempdir().unwrap();
    let gen = |to: &Path| {
        argv(
            &["generate", "--preset", "smoke", "--seed", "3", "--out"],
            to,
        )
    };
    let reference = dir.path().join("reference");
    let full = complete(&gen(&reference));
    let new = versions(&reference);
    for (k, after) in kill_points(3, full).into_iter().enumerate() {
        // `farm generate` refuses a finished output, so each try starts from a fresh folder: the
        // old version of every file is "absent".
        let out = dir.path().join(format!("killed-{k}"));
        kill_after(&gen(&out), after);
        old_or_new("farm generate", &out, &BTreeMap::new(), &new);
    }

    // The trainer over that dataset: config.json, metrics.csv, curves.png and both checkpoints
    // are rewritten every epoch; a killed run leaves each one complete (it parses) or absent.
    let run_dir = dir.path().join("run");
    let train = |epochs: &str| -> Vec<String> {
        vec![
            "train".into(),
            "--data".into(),
            reference.display().to_string(),
            "--out".into(),
            run_dir.display().to_string(),
            "--epochs".into(),
            epochs.into(),
            "--batch".into(),
            "8".into(),
        ]
    };
    let full = complete(&train("3"));
    for after in kill_points(4, full) {
        kill_after(&train("3"), after);
        for (rel, bytes) in files(&run_dir) {
            complete_run_file(&rel, &bytes);
        }
    }
}

/// A trainer file is complete: JSON parses, CSV rows have the header's width, a PNG ends with
/// its IEND chunk, a safetensors file is as long as its header says.
fn complete_run_file(rel: &Path, bytes: &[u8]) {
    let name = rel.display().to_string();
    match rel.extension().and_then(|e| e.to_str()) {
        Some("json") => {
            serde_json::from_slice::<serde_json::Value>(bytes)
                .unwrap_or_else(|e| panic!("{name}: not whole JSON: {e}"));
        }
        Some("csv") => {
            let text = std::str::from_utf8(bytes).unwrap();
            assert!(text.ends_with('\n'), "{name}: cut mid-row");
            let mut lines = text.lines();
            let width = lines.next().map_or(0, |h| h.split(',').count());
            for l in lines {
                assert_eq!(l.split(',').count(), width, "{name}: short row {l:?}");
            }
        }
        Some("png") => {
            assert!(
                bytes.starts_with(b"\x89PNG") && bytes.ends_with(b"IEND\xae\x42\x60\x82"),
                "{name}: not a whole PNG ({} bytes)",
                bytes.len()
            );
        }
        Some("safetensors") => {
            assert!(bytes.len() >= 8, "{name}: {} bytes", bytes.len());
            let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
            let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n])
                .unwrap_or_else(|e| panic!("{name}: header: {e}"));
            let end = header
                .as_object()
                .unwrap()
                .values()
                .filter_map(|t| t.get("data_offsets")?.get(1)?.as_u64())
                .max()
                .unwrap_or(0) as usize;
            assert_eq!(bytes.len(), 8 + n + end, "{name}: cut short");
        }
        _ => {}
    }
}
