//! The settings' defaults, rules and checks.

use super::*;
use farm_schemas::{ExtractionModel, ExtractionOutcome, Friction};

fn outcome(displacement_mm: f64, share: Option<f64>) -> ExtractionOutcome {
    ExtractionOutcome {
        friction: Friction::Low,
        mu: 0.2,
        safe: displacement_mm <= 5.0,
        max_displacement_m: displacement_mm * 1e-3,
        effect: Vec::new(),
        borderline: false,
        skewed_displacement_m: None,
        load_share: share,
        p_safe: None,
    }
}

#[test]
fn the_band_judges_a_label_by_what_decided_it() {
    let off = LabelConfig {
        load_share: LoadShareConfig {
            margin: 0.0,
            ..LoadShareConfig::default()
        },
        ..LabelConfig::default()
    };
    assert_eq!(
        LabelConfig::default().extraction.model,
        ExtractionModel::Kinematic,
        "the default model"
    );
    assert_eq!(LabelConfig::default().load_share_cut(), Some(0.2));
    // The cases below sit around the cut of margin 0.15 (the default before generator 7).
    let on = LabelConfig {
        load_share: LoadShareConfig {
            margin: 0.15,
            ..LoadShareConfig::default()
        },
        ..LabelConfig::default()
    };
    assert_eq!(on.load_share_cut(), Some(0.35));
    assert_eq!(off.load_share_cut(), None);
    let cases = [
        // (mm, share, in band without the rule, with it)
        (0.3, None, false, false),
        (3.0, None, true, true),
        // Safe by displacement, share near the cut on either side: the share decides.
        (0.3, Some(0.33), false, true),
        (0.3, Some(0.38), false, true),
        // Clear of the cut: above it the share made it unsafe, and a displacement in the
        // band no longer matters; below it the displacement's band still does.
        (0.3, Some(0.6), false, false),
        (3.0, Some(0.6), true, false),
        (3.0, Some(0.1), true, true),
        // Unsafe by displacement: judged by the displacement alone, share or not.
        (200.0, Some(0.35), false, false),
        (8.0, Some(0.6), true, true),
    ];
    for (mm, share, want_off, want_on) in cases {
        let o = outcome(mm, share);
        assert_eq!(
            off.extraction_in_band(&o),
            want_off,
            "off: {mm} mm, {share:?}"
        );
        assert_eq!(on.extraction_in_band(&o), want_on, "on: {mm} mm, {share:?}");
    }
}

#[test]
fn the_load_share_rule_is_validated_with_the_field_named() {
    let ok = LabelConfig {
        extraction: ExtractionConfig {
            model: ExtractionModel::Kinematic,
            ..LabelConfig::default().extraction
        },
        load_share: LoadShareConfig {
            margin: 0.15,
            ..LoadShareConfig::default()
        },
        ..LabelConfig::default()
    };
    assert!(ok.validate().is_ok());
    for bad in [
        LabelConfig {
            load_share: LoadShareConfig {
                margin: -0.1,
                ..LoadShareConfig::default()
            },
            ..ok.clone()
        },
        LabelConfig {
            load_share: LoadShareConfig {
                margin: f64::NAN,
                ..LoadShareConfig::default()
            },
            ..ok.clone()
        },
        LabelConfig {
            extraction: ExtractionConfig {
                model: ExtractionModel::Pull,
                ..ok.extraction.clone()
            },
            ..ok.clone()
        },
        LabelConfig {
            extraction: ExtractionConfig {
                friction_skew: 0.05,
                ..ok.extraction.clone()
            },
            ..ok.clone()
        },
    ] {
        let e = bad.validate().expect_err("refused").to_string();
        assert!(e.contains("label.load_share.margin"), "{e}");
    }
}

#[test]
fn the_drag_gate_is_validated_with_the_field_named() {
    for gate in [-0.001, f64::NAN, f64::INFINITY, 2.0] {
        let bad = LabelConfig {
            load_share: LoadShareConfig {
                min_drag_work_m: gate,
                ..LoadShareConfig::default()
            },
            ..LabelConfig::default()
        };
        let e = bad.validate().expect_err("refused").to_string();
        assert!(
            e.contains("label.load_share.min_drag_work_m"),
            "{gate}: {e}"
        );
    }
    for gate in [0.0, 0.002, 1.0] {
        let ok = LabelConfig {
            load_share: LoadShareConfig {
                min_drag_work_m: gate,
                ..LoadShareConfig::default()
            },
            ..LabelConfig::default()
        };
        assert!(ok.validate().is_ok(), "{gate}");
    }
}

#[test]
fn a_deletion_runs_at_its_own_step_and_rest_test_and_a_bad_one_is_refused_by_name() {
    let p = PhysicsConfig::default();
    let l = LabelConfig::default();
    let d = l.deletion_physics(&p);
    assert_eq!(d.dt_s, DELETION_STEP_S);
    assert_eq!(d.steps_for(l.deletion.duration_s), 50);
    assert_eq!(d.steps_for(p.settle_window_s), 20);
    assert!(
        (d.settle_speed_mps - 0.02).abs() < 1e-12,
        "{}",
        d.settle_speed_mps
    );
    assert!(d.settle_speed_mps < l.deletion.velocity_threshold_mps);
    // Everything the deletion does not own is the physics' own.
    assert_eq!(
        PhysicsConfig {
            dt_s: p.dt_s,
            settle_speed_mps: p.settle_speed_mps,
            settle_spin_radps: p.settle_spin_radps,
            ..d
        },
        p
    );
    // The physics step and the settle thresholds, as before generator version 8.
    let old = LabelConfig {
        deletion: DeletionConfig {
            step_s: p.dt_s,
            rest_scale: 1.0,
            ..l.deletion.clone()
        },
        ..l.clone()
    };
    assert!(old.validate().is_ok());
    assert_eq!(old.deletion_physics(&p), p);
    // A spec's 0 is resolved to the physics step before anything reads it.
    let mut spec = crate::Preset::Smoke.spec();
    spec.label.deletion.step_s = 0.0;
    assert!(spec.validate().is_err(), "an unresolved 0 is refused");
    spec.resolve_steps();
    assert_eq!(spec.label.deletion.step_s, spec.physics.dt_s);
    assert!(spec.validate().is_ok());
    for (bad, field) in [
        (
            LabelConfig {
                deletion: DeletionConfig {
                    step_s: -0.005,
                    ..l.deletion.clone()
                },
                ..l.clone()
            },
            "label.deletion.step_s",
        ),
        (
            LabelConfig {
                deletion: DeletionConfig {
                    step_s: 0.5,
                    ..l.deletion.clone()
                },
                ..l.clone()
            },
            "label.deletion.step_s",
        ),
        (
            LabelConfig {
                deletion: DeletionConfig {
                    step_s: f64::NAN,
                    ..l.deletion.clone()
                },
                ..l.clone()
            },
            "label.deletion.step_s",
        ),
        (
            LabelConfig {
                deletion: DeletionConfig {
                    rest_scale: 0.5,
                    ..l.deletion.clone()
                },
                ..l.clone()
            },
            "label.deletion.rest_scale",
        ),
        (
            LabelConfig {
                deletion: DeletionConfig {
                    rest_scale: 80.0,
                    ..l.deletion.clone()
                },
                ..l.clone()
            },
            "label.deletion.rest_scale",
        ),
    ] {
        let e = bad.validate().expect_err("refused").to_string();
        assert!(e.contains(field), "{e}");
    }
}
