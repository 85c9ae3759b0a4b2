//! Stored specs and manifests of every earlier generator version, read through the one
//! upgrade: each resumes (or is read) with what that version labelled with.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use farm_dataset::Manifest;
use farm_plan::metadata::manifest_generation;
use farm_plan::spec::GenSpec;
use farm_plan::versions::GeneratorVersion;
use farm_plan::ResolvedSpec;
use farm_schemas::ExtractionModel;

fn fixture(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// What each earlier version labelled with: (extraction model, contact recycling, margin).
fn expected(version: GeneratorVersion) -> (ExtractionModel, bool, f64) {
    match version {
        GeneratorVersion::V0_1 => (ExtractionModel::Gripper, true, 0.0),
        GeneratorVersion::V2 => (ExtractionModel::Kinematic, true, 0.0),
        GeneratorVersion::V3 => (ExtractionModel::Kinematic, false, 0.0),
        GeneratorVersion::V4 => (ExtractionModel::Kinematic, false, 0.15),
        GeneratorVersion::V5 | GeneratorVersion::V6 => (ExtractionModel::Kinematic, false, 0.15),
        GeneratorVersion::V7
        | GeneratorVersion::V8
        | GeneratorVersion::V9
        | GeneratorVersion::V10
        | GeneratorVersion::V11 => (ExtractionModel::Kinematic, false, 0.3),
        GeneratorVersion::V12 => unreachable!("the current version has no fixture"),
    }
}

fn check(version: GeneratorVersion, g: &GenSpec, what: &str) {
    let (model, recycling, margin) = expected(version);
    let l = &g.label;
    assert_eq!(l.extraction.model, model, "{what}");
    assert_eq!(g.physics.contact_recycling, recycling, "{what}");
    assert_eq!(l.load_share.margin, margin, "{what}");
    assert_eq!(
        l.load_share_cut().is_some(),
        margin > 0.0,
        "{what}: the rule judges exactly when the version labelled with it"
    );
    // Version 10's fixture is a job with the ensemble on, 11's the default ensemble; no
    // fixture before them ran one.
    let (rollouts, screen) = match version {
        GeneratorVersion::V10 => (8, 0),
        GeneratorVersion::V11 => (12, 2),
        _ => (0, 0),
    };
    assert_eq!(
        (l.ensemble.rollouts, l.ensemble.screen_rollouts),
        (rollouts, screen),
        "{what}: every rollout before 11 judged every label"
    );
    assert_eq!(
        l.load_share.min_drag_work_m, 0.0,
        "{what}: before 12 the rule dragged every block at the cut"
    );
    if version < GeneratorVersion::V6 {
        assert_eq!(
            l.speed,
            farm_plan::config::SpeedConfig::OFF,
            "{what}: no version before 6 took a shortcut"
        );
        assert_eq!(g.physics.prediction_distance_m, 0.02, "{what}");
    } else {
        assert_eq!(l.speed, farm_plan::config::SpeedConfig::default(), "{what}");
        assert_eq!(g.physics.prediction_distance_m, 0.005, "{what}");
    }
    if version < GeneratorVersion::V7 {
        assert!(
            l.referee.rule && !l.referee.meshes,
            "{what}: every referee before 7 judged by the rule where it was on, with box contacts"
        );
    } else {
        assert!(!l.referee.rule && l.referee.meshes, "{what}");
    }
    if version < GeneratorVersion::V8 {
        assert_eq!(
            (l.deletion.step_s, l.deletion.rest_scale),
            (g.physics.dt_s, 1.0),
            "{what}: every deletion before 8 stepped at the physics step (a 0 in the stored spec, resolved on reading) and rested at the settle thresholds"
        );
        let d = l.deletion_physics(&g.physics);
        assert_eq!(
            (d.dt_s, d.settle_speed_mps),
            (g.physics.dt_s, g.physics.settle_speed_mps),
            "{what}"
        );
    } else {
        assert_eq!(
            (l.deletion.step_s, l.deletion.rest_scale),
            (0.005, 20.0),
            "{what}"
        );
    }
    if version < GeneratorVersion::V10 {
        assert_eq!(
            l.ensemble.margin_spread, 0.0,
            "{what}: every rollout before 10 judged the rule at the nominal margin"
        );
    }
    // A field the version did not have, and whose absence meant nothing, takes its default.
    assert_eq!(l.borderline_ratio, 2.0, "{what}");
    assert_eq!(l.extraction.friction_skew, 0.0, "{what}");
    assert_eq!(
        (g.seed, g.tower.params.as_slice()),
        (7, &[2, 3][..]),
        "{what}"
    );
}

#[test]
fn every_earlier_stored_spec_resumes_with_what_it_labelled_with() {
    for version in GeneratorVersion::ALL {
        if version == GeneratorVersion::CURRENT {
            continue;
        }
        let name = format!("stored-spec-v{}.toml", version.as_str());
        let spec = ResolvedSpec::from_stored(&name, &fixture(&name))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        check(version, &spec.generation, &name);
        // Stored again, it now names the current version and reads back unchanged.
        let again = spec.to_stored().unwrap();
        let current = format!(
            "generator_version = {:?}",
            GeneratorVersion::CURRENT.as_str()
        );
        assert!(again.starts_with(&current), "{again}");
        assert_eq!(ResolvedSpec::from_stored("again", &again).unwrap(), spec);
    }
}

#[test]
fn every_earlier_manifest_reads_as_the_current_version() {
    for version in GeneratorVersion::ALL {
        if version == GeneratorVersion::CURRENT {
            continue;
        }
        let name = format!("manifest-v{}.json", version.as_str());
        let m: Manifest = serde_json::from_str(&fixture(&name)).unwrap();
        assert_eq!(m.generator_version, version.as_str());
        let g = manifest_generation(&m).unwrap_or_else(|e| panic!("{name}: {e}"));
        check(version, &g, &name);
        assert_eq!(
            m.extraction_model,
            g.label.extraction.model.as_str(),
            "{name}"
        );
    }
}

#[test]
fn a_manifest_of_an_unknown_version_is_refused_by_name() {
    let mut m: Manifest = serde_json::from_str(&fixture("manifest-v3.json")).unwrap();
    m.generator_version = "99".into();
    let e = manifest_generation(&m).unwrap_err().to_string();
    assert!(
        e.contains("generator_version") && e.contains("\"99\""),
        "{e}"
    );
    // A current-version manifest is read strictly: a missing field is an error, not a default.
    let mut m: Manifest = serde_json::from_str(&fixture("manifest-v3.json")).unwrap();
    m.generator_version = GeneratorVersion::CURRENT.as_str().into();
    let e = manifest_generation(&m).unwrap_err().to_string();
    assert!(e.contains("label"), "{e}");
}
