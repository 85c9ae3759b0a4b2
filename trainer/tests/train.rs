//! Training on a real rendered dataset (smoke preset at 32 px): a short run lowers the loss and
//! leaves a run directory that `eval` reads back; bad input is refused naming what is wrong.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use candle_core::Device;
use farm_dataset::Location;
use farm_trainer::eval::{evaluate, load};
use farm_trainer::model::{TargetKind, Task};
use farm_trainer::run_dir::read_info;
use farm_trainer::train::{train, EpochRow, Progress, Quiet, TrainConfig};
use farm_trainer::TrainerError;

mod common;

fn dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| common::smoke_dataset(3, 32, 8)).1
}

struct Rows(Vec<EpochRow>);
impl Progress for Rows {
    fn epoch_end(&mut self, row: &EpochRow, _best: bool) {
        self.0.push(row.clone());
    }
}

#[test]
fn a_short_run_lowers_the_loss_and_eval_reads_the_best_model_back() {
    let data = dataset();
    let runs = tempfile::tempdir().unwrap();
    let mut cfg = TrainConfig::new(
        Location::Local(data.to_path_buf()),
        runs.path().join("run"),
        Task::Agnostic,
    );
    cfg.epochs = 8;
    cfg.batch = 8;
    cfg.lr = 1e-3;
    // On this small set the per-epoch loss is noisy: with the shared generator (since
    // generator 2) seeds 1, 2 and 3 fall below 0.8× the first epoch, seed 4 does not (its
    // epoch 2 order is unlucky).
    cfg.seed = 1;
    let mut rows = Rows(Vec::new());
    let info = train(&cfg, &Device::Cpu, &mut rows).unwrap();
    let losses: Vec<f64> = rows.0.iter().map(|r| r.train_loss).collect();
    assert_eq!(losses.len(), 8);
    let first = losses[0];
    let last2 = (losses[6] + losses[7]) / 2.0;
    assert!(
        last2 < 0.8 * first,
        "training loss did not fall: {losses:?}"
    );

    // The run directory: config, one CSV row per epoch, a PNG, both checkpoints.
    let run = &cfg.out;
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 8, "{csv}");
    assert!(csv.starts_with("epoch,scenarios,train_loss,val_loss,val_weighted_f1"));
    let png = std::fs::read(run.join("curves.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(run.join("model.safetensors").exists() && run.join("last.safetensors").exists());
    let back = read_info(run).unwrap();
    assert_eq!(back.best_epoch, info.best_epoch);
    // Only a directional run names the extraction model of its labels.
    assert_eq!(back.extraction_model, None);
    let best_f1 = rows
        .0
        .iter()
        .map(|r| r.val.mean_f1)
        .fold(f64::MIN, f64::max);
    assert_eq!(
        back.best_val.as_ref().unwrap().mean_f1,
        best_f1,
        "the best epoch is kept"
    );

    // eval on the validation split reproduces the figure the best epoch was chosen by.
    let (model, info) = load(run, &Device::Cpu).unwrap();
    let e = evaluate(
        &model,
        &info,
        &Location::Local(data.to_path_buf()),
        "val",
        &Device::Cpu,
    )
    .unwrap();
    assert!(
        (e.multi_view.mean_f1 - best_f1).abs() < 1e-9,
        "{} vs {best_f1}",
        e.multi_view.mean_f1
    );
    // Smoke mixes 5-view towers/clutter and 3-view Jenga: five cameras are scored.
    assert_eq!(e.single_view.len(), 5);
    assert_eq!(e.pick_any.samples, e.multi_view.samples);
    // The geometry baseline scores the same scenarios, from their poses.
    assert_eq!(e.geometry.samples, e.multi_view.samples);
    assert!((0.0..=1.0).contains(&e.geometry.mean_f1));

    // A second run into the same directory is refused rather than mixed in.
    let err = train(&cfg, &Device::Cpu, &mut Quiet).expect_err("refused");
    assert!(
        err.to_string().contains("already holds a training run"),
        "{err}"
    );
}

#[test]
fn directional_tasks_on_a_dataset_without_directional_labels_say_so() {
    let runs = tempfile::tempdir().unwrap();
    let cfg = TrainConfig::new(
        Location::Local(dataset().to_path_buf()),
        runs.path().join("r"),
        Task::Directions,
    );
    match train(&cfg, &Device::Cpu, &mut Quiet) {
        Err(TrainerError::Config { field, message }) => {
            assert_eq!(field, "data");
            assert!(message.contains("skill-specific labels"), "{message}");
        }
        other => panic!(
            "expected a config error, got {:?}",
            other.map(|i| i.best_epoch)
        ),
    }
}

#[test]
fn p_safe_targets_on_a_dataset_without_an_ensemble_name_the_shard_and_the_fix() {
    let runs = tempfile::tempdir().unwrap();
    let (_keep, nominal) = common::smoke_dataset_with(3, 32, 8, |g| g.label.ensemble.rollouts = 0);
    let mut cfg = TrainConfig::new(
        Location::Local(nominal),
        runs.path().join("r"),
        Task::Agnostic,
    );
    cfg.target = TargetKind::PSafe;
    match train(&cfg, &Device::Cpu, &mut Quiet) {
        Err(e @ TrainerError::NoPSafe { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("train/") && msg.contains(".mcap #") && msg.contains("scene-"),
                "names the shard and scenario: {msg}"
            );
            assert!(msg.contains("--rollouts 0"), "{msg}");
        }
        other => panic!(
            "expected a missing-p_safe error, got {:?}",
            other.map(|i| i.best_epoch)
        ),
    }
    assert!(!runs.path().join("r").join("config.json").exists());
}

#[test]
fn eval_of_a_directory_that_is_not_a_run_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let Err(err) = load(dir.path(), &Device::Cpu) else {
        panic!("a directory without a run was accepted")
    };
    assert!(err.to_string().contains("config.json"), "{err}");
}

/// A seeded run repeats on one machine: the same seed gives the same losses, epoch by epoch,
/// bit for bit (the fast kernels' sums are split by shape, not by thread), and another seed
/// does not.
#[test]
fn a_seeded_two_epoch_run_repeats_its_losses_exactly() {
    let data = dataset();
    let runs = tempfile::tempdir().unwrap();
    let run = |seed: u64, name: &str| {
        let mut cfg = TrainConfig::new(
            Location::Local(data.to_path_buf()),
            runs.path().join(name),
            Task::Agnostic,
        );
        cfg.epochs = 2;
        cfg.batch = 8;
        cfg.lr = 1e-3;
        cfg.seed = seed;
        let mut rows = Rows(Vec::new());
        train(&cfg, &Device::Cpu, &mut rows).unwrap();
        rows.0
            .iter()
            .map(|r| (r.train_loss.to_bits(), r.val_loss.to_bits()))
            .collect::<Vec<_>>()
    };
    let a = run(5, "a");
    assert_eq!(a.len(), 2);
    assert_eq!(a, run(5, "b"), "the same seed, the same losses");
    assert_ne!(a, run(6, "c"), "another seed, other losses");
}
