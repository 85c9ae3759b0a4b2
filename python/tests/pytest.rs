//! Runs the Python package's pytest suite (`python/tests/*.py`) against the extension module
//! cargo just built, over a smoke dataset, with the Rust loader's own output as the expectation:
//! the (scene, target) sequence of every (seed, world, rank, epoch) tried and the SHA-256 of
//! every sample's tensors. The Python side must reproduce them exactly.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use farm_plan::render_config::RenderConfig;
use farm_plan::shard_plan::DatasetConfig;
use farm_plan::split::SplitConfig;
use farm_trainer::loader::{Loader, LoaderConfig};
use sha2::{Digest, Sha256};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The cdylib cargo built with this test: `target/<profile>/deps/lib_native.so`, beside the
/// test binary (the copy one level up is refreshed only by a build of the library itself).
fn native_module() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let so = exe.parent().unwrap().join("lib_native.so");
    assert!(
        so.exists(),
        "{} missing: build it with `cargo build -p farm-python`",
        so.display()
    );
    so
}

/// Copies the `.py` files of `from` into `to`.
fn copy_py(from: &Path, to: &Path) {
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "py") {
            std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
        }
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn expectations(data: &Path) -> serde_json::Value {
    let mut orders = Vec::new();
    for seed in [0u64, 7] {
        for world in [1u64, 3] {
            for rank in 0..world {
                let cfg = LoaderConfig {
                    split: "train".into(),
                    seed,
                    buffer: 8,
                    rank,
                    world,
                    ..LoaderConfig::default()
                };
                let loader = Loader::open(data, cfg).unwrap();
                for epoch in [0u64, 1] {
                    let seq: Vec<[u64; 2]> = loader
                        .epoch(epoch)
                        .unwrap()
                        .map(|s| {
                            let s = s.unwrap();
                            [s.label.scene.0, u64::from(s.label.target)]
                        })
                        .collect();
                    orders.push(serde_json::json!({
                        "seed": seed, "world": world, "rank": rank, "epoch": epoch, "order": seq,
                    }));
                }
            }
        }
    }
    let cfg = LoaderConfig {
        split: "train".into(),
        buffer: 8,
        ..LoaderConfig::default()
    };
    let tensors: Vec<serde_json::Value> = Loader::open(data, cfg)
        .unwrap()
        .epoch(0)
        .unwrap()
        .map(|s| {
            let s = s.unwrap();
            let (mut views, mut effect) = (Sha256::new(), Sha256::new());
            views.update(f32_bytes(&s.rgbdm));
            effect.update(f32_bytes(&s.effect));
            let hex = |d: Sha256| {
                d.finalize()
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect::<String>()
            };
            serde_json::json!({
                "scene": s.label.scene.0, "target": s.label.target,
                "views": hex(views), "effect": hex(effect),
            })
        })
        .collect();
    serde_json::json!({ "buffer": 8, "orders": orders, "tensors": tensors })
}

#[test]
fn the_python_package_reads_what_the_rust_loader_reads() {
    // FARM_PYTHON runs the suite under another interpreter (one with torch, say); it needs
    // numpy and pytest.
    let python = std::env::var_os("FARM_PYTHON")
        .map_or_else(|| repo().join(".cache/pyvenv/bin/python"), PathBuf::from);
    assert!(
        python.exists(),
        "{} missing: run scripts/setup.sh",
        python.display()
    );
    let dir = tempfile::tempdir().unwrap();

    // A smoke dataset cut into several shards, so that order and partition have work to do.
    let data = dir.path().join("data");
    let mut spec = farm_plan::Preset::Smoke.spec();
    spec.seed = 5;
    let cfg = DatasetConfig {
        render: RenderConfig::default(),
        split: SplitConfig::default(),
        scenarios_per_shard: 4,
        shard_target_bytes: u64::MAX,
        threads: 2,
    };
    farm_worker::generate::build(&spec, &cfg, &data).unwrap();
    let expected = dir.path().join("expected.json");
    std::fs::write(&expected, expectations(&data).to_string()).unwrap();

    // The package as it is in the tree, with the module cargo built.
    let pkg = dir.path().join("pkg/farm_dataset");
    std::fs::create_dir_all(&pkg).unwrap();
    copy_py(&repo().join("python/farm_dataset"), &pkg);
    std::fs::copy(native_module(), pkg.join("_native.abi3.so")).unwrap();
    // The tests run from a copy, in pytest's importlib mode: nothing puts the source tree (whose
    // package has no compiled module) on the import path ahead of PYTHONPATH.
    let tests = dir.path().join("tests");
    std::fs::create_dir_all(&tests).unwrap();
    copy_py(&repo().join("python/tests"), &tests);

    let out = Command::new(&python)
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "--import-mode=importlib",
        ])
        .arg("--rootdir")
        .arg(dir.path())
        .arg(&tests)
        .current_dir(dir.path())
        .env("PYTHONPATH", dir.path().join("pkg"))
        .env("FARM_TEST_DATA", &data)
        .env("FARM_TEST_EXPECTED", &expected)
        .env("FARM_TEST_TMP", dir.path())
        .env("FARM_TEST_README", repo().join("README.md"))
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "pytest failed:\n{text}");
}
