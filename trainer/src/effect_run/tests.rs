//! Tests of `effect_run`.

use super::*;
use crate::model::Variant;
use crate::run::ViewMode;

fn cfg(decay: f64) -> TrainConfig {
    let mut c = TrainConfig::effect_mask(
        Location::Local(PathBuf::from("/nonexistent")),
        std::env::temp_dir().join("farm-effect-decay-test-unused"),
    );
    c.epochs = 1;
    c.batch = 4;
    c.lr = 1e-3;
    c.decay = decay;
    c
}

fn refused(c: &TrainConfig) -> String {
    let err =
        train_effect(c, &Device::Cpu, &mut |_, _| {}).expect_err("refused before reading any data");
    match err {
        TrainerError::Config { field, .. } => field,
        other => panic!("expected a config error, got {other}"),
    }
}

#[test]
fn the_effect_head_takes_the_runs_settings_and_refuses_what_it_cannot_use_by_name() {
    for bad in [-0.1, 1.5, f64::NAN] {
        assert_eq!(refused(&cfg(bad)), "decay");
    }
    let mut c = cfg(0.3);
    c.task = Task::Directions;
    assert_eq!(refused(&c), "task");
    let mut c = cfg(0.3);
    c.variant = Variant::Alexnet;
    assert_eq!(refused(&c), "variant");
    let mut c = cfg(0.3);
    c.views = ViewMode::Single;
    assert_eq!(refused(&c), "views");
    let mut c = cfg(0.3);
    c.target = crate::model::TargetKind::PSafe;
    assert_eq!(refused(&c), "target");
    let mut c = cfg(0.3);
    c.head = Head::Mvcnn;
    assert_eq!(refused(&c), "head");
    let mut c = cfg(0.3);
    c.batch = 0;
    assert_eq!(refused(&c), "batch");
}

#[test]
fn effect_runs_from_before_the_one_config_read_back_with_their_settings() {
    let json = serde_json::json!({
        "kind": KIND,
        "train": {
            "data": "/d", "out": "/o", "epochs": 7, "minutes": null,
            "batch": 16, "lr": 0.002, "seed": 5
        },
        "height": 64, "width": 64, "best_epoch": 3, "best_val": null,
        "train_seconds": 1.0
    });
    let info: EffectRunInfo = serde_json::from_value(json).unwrap();
    let t = &info.train;
    assert_eq!(
        (t.epochs, t.batch, t.lr, t.seed, t.decay),
        (7, 16, 0.002, 5, 0.0)
    );
    assert_eq!((t.head, t.task), (Head::EffectMask, Task::Agnostic));
    assert!(t.validate().is_ok());
    // Today's form says which head it is and reads back whole.
    let now = EffectRunInfo {
        train: cfg(0.3),
        ..info
    };
    let v = serde_json::to_value(&now).unwrap();
    assert_eq!(v["train"]["head"], "effect-mask");
    let back: EffectRunInfo = serde_json::from_value(v).unwrap();
    assert_eq!(back.train, cfg(0.3));
}
