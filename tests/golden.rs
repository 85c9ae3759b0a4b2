//! Pinned outputs: the digests of what the farm generates from a fixed spec and seed, checked in
//! at `tests/golden/pinned.json`. A change of code that changes a dataset's bytes — a random
//! constant, an enum's spelling in a shard, a physics constant, a dependency upgrade — fails
//! here, and the fix is deliberate (ARCHITECTURE.md, "Pinned outputs"): bump
//! `farm_plan::GENERATOR_VERSION` and re-pin with `FARM_BLESS=1 cargo test --test golden` in the
//! same commit. Re-pinning refuses while the generator version is the pinned one.
//!
//! Two kinds of pins:
//! - `portable`: random streams, the trainer's order, labels and split plan. Physics runs under
//!   Rapier's `enhanced-determinism` and every draw is integer arithmetic or IEEE-exact f64, so
//!   these must hold on every machine.
//! - `same_build`: pixels (one frame per backend) and the shards that carry them. They depend on
//!   the MuJoCo library and the Mesa rasteriser, so they are compared only on the build they were
//!   pinned on (named in the file), and reported, not failed, elsewhere.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::farm_ok;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use farm_dataset::{sha256_hex, Manifest};
use farm_plan::render_config::Backend;
use farm_plan::shard_plan::classes;
use farm_plan::split::{plan, SplitConfig};
use farm_plan::{Preset, GENERATOR_VERSION};
use farm_schemas::rng::{Purpose, Stream};
use farm_schemas::{SceneKey, SceneKind};
use farm_worker::generate::label_all;

/// The seed every pinned output is made from.
const SEED: u64 = 11;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Pinned {
    generator_version: String,
    portable: BTreeMap<String, String>,
    same_build: SameBuild,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SameBuild {
    /// MuJoCo and Mesa versions the pixels were pinned on.
    build: String,
    digests: BTreeMap<String, String>,
}

fn pinned_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/pinned.json")
}

fn hex(words: impl IntoIterator<Item = u64>) -> String {
    words
        .into_iter()
        .map(|w| format!("{w:016x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A few draws of every purpose's stream and of each derived distribution, exactly (f64 bits).
fn rng_values(out: &mut BTreeMap<String, String>) {
    let key = SceneKey {
        kind: SceneKind::Jenga,
        param: 12,
        ordinal: 3,
    };
    for (name, p) in [
        ("layout", Purpose::Layout),
        ("noise", Purpose::Noise),
        ("render", Purpose::Render),
        ("camera_jitter", Purpose::CameraJitter),
        ("depth_noise", Purpose::DepthNoise),
    ] {
        let mut s = Stream::for_scene(42, key, p);
        out.insert(format!("rng.{name}"), hex((0..3).map(|_| s.next_u64())));
    }
    let mut s = Stream::from_words(&[1, 2, 3]);
    let uniform = hex((0..2).map(|_| s.uniform().to_bits()));
    let normal = hex((0..2).map(|_| s.normal().to_bits()));
    let below = hex((0..2).map(|_| s.below(1000)));
    let quat = hex(s.unit_quaternion().map(f64::to_bits));
    let mut perm: Vec<u64> = (0..10).collect();
    s.shuffle(&mut perm);
    out.insert("rng.uniform".into(), uniform);
    out.insert("rng.normal".into(), normal);
    out.insert("rng.below".into(), below);
    out.insert("rng.unit_quaternion".into(), quat);
    out.insert("rng.shuffle".into(), hex(perm));
}

/// The trainer's epoch order over a fixed set of shards: the same generator, another use.
fn trainer_order(out: &mut BTreeMap<String, String>) {
    let order = farm_trainer::order::EpochPlan::new(&[5, 0, 7, 3, 9, 1], 7, 2, 8).global_order();
    out.insert(
        "trainer.epoch_order".into(),
        hex(order.iter().map(|r| (r.shard as u64) << 32 | r.index)),
    );
}

/// Labels (JSONL from `farm label`, directions included) and the split plan of the smoke preset.
fn labels_and_split(dir: &Path, out: &mut BTreeMap<String, String>) {
    let jsonl = dir.join("labels.jsonl");
    let seed = SEED.to_string();
    farm_ok(&[
        "label",
        "--preset",
        "smoke",
        "--seed",
        &seed,
        "--skill-specific",
        "--threads",
        "2",
        "--quiet",
        "--out",
        jsonl.to_str().unwrap(),
    ]);
    out.insert(
        "labels.smoke.jsonl".into(),
        sha256_hex(&std::fs::read(&jsonl).unwrap()),
    );

    let mut spec = Preset::Smoke.spec();
    spec.seed = SEED;
    let (scenes, _) = label_all(&spec, 2).unwrap();
    let p = plan(SEED, &classes(&scenes), &SplitConfig::default()).unwrap();
    let text = serde_json::json!({
        "scenes": p.scenes.iter().map(|(id, s)| (id.0.to_string(), s.as_str())).collect::<BTreeMap<_, _>>(),
        "kept": p.kept.iter().map(|(s, v)| (s.as_str(), v.iter().map(|(id, t)| [id.0, u64::from(*t)]).collect::<Vec<_>>())).collect::<BTreeMap<_, _>>(),
        "dropped": p.dropped.iter().map(|(id, t)| [id.0, u64::from(*t)]).collect::<Vec<_>>(),
        "stats": p.stats.iter().map(|s| [s.scenes, s.scenarios, s.stable, s.dropped]).collect::<Vec<_>>(),
        "overall_stable_fraction": p.overall_stable_fraction,
        "max_gap_pp": p.max_gap_pp,
    })
    .to_string();
    out.insert("split_plan.smoke".into(), sha256_hex(text.as_bytes()));
}

/// What the pixels depend on: the MuJoCo library and Mesa's two packages (OSMesa, EGL).
fn build_id() -> String {
    let package = |name: &str| {
        Command::new("dpkg-query")
            .args(["-W", "-f", "${Version}", name])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map_or_else(
                || "unknown".to_string(),
                |o| String::from_utf8_lossy(&o.stdout).into_owned(),
            )
    };
    format!(
        "mujoco {} / libosmesa6 {} / libegl-mesa0 {}",
        farm_worker::referee::mj::version(),
        package("libosmesa6"),
        package("libegl-mesa0")
    )
}

/// One scene's contact sheets (every view's RGB, depth and segmentation, and the JSON beside
/// them) per backend, each rendered by `farm render` in a process of its own: one process
/// renders with one backend.
fn frames(dir: &Path, out: &mut BTreeMap<String, String>) {
    let seed = SEED.to_string();
    for backend in [Backend::Osmesa, Backend::Egl] {
        let sheets = dir.join(format!("sheets-{}", backend.as_str()));
        farm_ok(&[
            "render",
            "--preset",
            "smoke",
            "--seed",
            &seed,
            "--limit",
            "1",
            "--backend",
            backend.as_str(),
            "--out",
            sheets.to_str().unwrap(),
        ]);
        let mut names: Vec<PathBuf> = std::fs::read_dir(&sheets)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        names.sort();
        assert!(!names.is_empty(), "farm render wrote nothing");
        let mut bytes = Vec::new();
        for n in &names {
            bytes.extend(n.file_name().unwrap().as_encoded_bytes());
            bytes.extend(std::fs::read(n).unwrap());
        }
        out.insert(format!("frames.{}", backend.as_str()), sha256_hex(&bytes));
    }
}

/// The smoke preset's dataset: every shard and the manifest.
fn shards(dir: &Path, out: &mut BTreeMap<String, String>) {
    let root = dir.join("dataset");
    let seed = SEED.to_string();
    farm_ok(&[
        "generate",
        "--preset",
        "smoke",
        "--seed",
        &seed,
        "--out",
        root.to_str().unwrap(),
    ]);
    let m = Manifest::read(&root).unwrap();
    for split in m.splits.values() {
        for s in &split.shards {
            out.insert(format!("shard.smoke.{}", s.path), s.sha256.clone());
        }
    }
    out.insert(
        "manifest.smoke".into(),
        sha256_hex(&std::fs::read(root.join("manifest.json")).unwrap()),
    );
}

fn diff(
    what: &str,
    want: &BTreeMap<String, String>,
    got: &BTreeMap<String, String>,
) -> Vec<String> {
    let mut lines = Vec::new();
    for (k, g) in got {
        match want.get(k) {
            Some(w) if w == g => {}
            Some(w) => lines.push(format!("{what} {k}: pinned {w}, now {g}")),
            None => lines.push(format!("{what} {k}: not pinned, now {g}")),
        }
    }
    for k in want.keys().filter(|k| !got.contains_key(*k)) {
        lines.push(format!("{what} {k}: pinned, not produced now"));
    }
    lines
}

#[test]
fn generated_outputs_match_their_pinned_digests() {
    let dir = tempfile::tempdir().unwrap();
    let mut portable = BTreeMap::new();
    rng_values(&mut portable);
    trainer_order(&mut portable);
    labels_and_split(dir.path(), &mut portable);
    let mut pixels = BTreeMap::new();
    frames(dir.path(), &mut pixels);
    shards(dir.path(), &mut pixels);
    let now = Pinned {
        generator_version: GENERATOR_VERSION.to_string(),
        portable,
        same_build: SameBuild {
            build: build_id(),
            digests: pixels,
        },
    };

    let path = pinned_path();
    let old: Option<Pinned> = std::fs::read(&path)
        .ok()
        .map(|b| serde_json::from_slice(&b).expect("tests/golden/pinned.json is not valid"));
    let same_build = old
        .as_ref()
        .is_some_and(|o| o.same_build.build == now.same_build.build);
    let mut changes = Vec::new();
    if let Some(o) = &old {
        changes.extend(diff("portable", &o.portable, &now.portable));
        if same_build {
            changes.extend(diff(
                "same-build",
                &o.same_build.digests,
                &now.same_build.digests,
            ));
        } else {
            eprintln!(
                "golden: pixels and shards not compared: pinned on {:?}, this build is {:?}",
                o.same_build.build, now.same_build.build
            );
        }
    }

    if std::env::var_os("FARM_BLESS").is_some() {
        if let Some(o) = &old {
            assert!(
                changes.is_empty() || o.generator_version != now.generator_version,
                "refusing to re-pin: the output changed but GENERATOR_VERSION is still {:?}; \
                 bump it in plan/src/lib.rs first.\n{}",
                now.generator_version,
                changes.join("\n")
            );
        }
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let mut text = serde_json::to_string_pretty(&now).unwrap();
        text.push('\n');
        std::fs::write(&path, text).unwrap();
        eprintln!("golden: pinned {}", path.display());
        return;
    }

    let Some(old) = old else {
        panic!(
            "{} is missing: pin with FARM_BLESS=1 cargo test --test golden",
            path.display()
        );
    };
    assert!(
        changes.is_empty(),
        "generated output changed:\n{}\n\nIf the change is deliberate, bump GENERATOR_VERSION in \
         plan/src/lib.rs (pinned: {:?}) and re-pin with FARM_BLESS=1 cargo test --test golden, \
         in the same commit (ARCHITECTURE.md, \"Pinned outputs\").",
        changes.join("\n"),
        old.generator_version
    );
    assert_eq!(
        old.generator_version, now.generator_version,
        "GENERATOR_VERSION changed without re-pinning: run FARM_BLESS=1 cargo test --test golden"
    );
}
