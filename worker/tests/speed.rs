//! The labeller's speed techniques (`label.speed`) against the full experiments they shorten,
//! on real scenes: every verdict that is not within a creep of its threshold stays the same.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::stack;
use farm_plan::config::SpeedConfig;
use farm_plan::{LabelConfig, PhysicsConfig, Preset, SceneOutcome, SkillMode};
use farm_schemas::{Direction, ScenarioLabel};
use farm_worker::label_scene;
use farm_worker::physics::{extract_and_measure, settle, SimWorld};

fn labelled(outcome: SceneOutcome) -> Vec<ScenarioLabel> {
    match outcome {
        SceneOutcome::Labelled { scenarios, .. } => scenarios,
        other => panic!("not labelled: {other:?}"),
    }
}

/// The smoke preset's scenes with directional labels, labelled with and
/// without the speed techniques (the same physics otherwise).
#[test]
fn the_shortcuts_keep_every_verdict_outside_the_borderline_band() {
    let spec = Preset::Smoke.spec();
    let p = PhysicsConfig::default();
    let fast = LabelConfig {
        extraction: farm_plan::config::ExtractionConfig {
            skill_mode: SkillMode::All,
            ..spec.label.extraction.clone()
        },
        ..spec.label.clone()
    };
    assert_eq!(fast.speed, SpeedConfig::default());
    let full = LabelConfig {
        speed: SpeedConfig::OFF,
        ..fast.clone()
    };
    let (mut deletions, mut pulls, mut differ) = (0, 0, Vec::new());
    for source in spec.scenes() {
        let farm_plan::spec::SceneSource::Generated(id, key) = source else {
            continue;
        };
        let Ok(scene) = farm_worker::scenes::generate(spec.seed, id, key, &spec.noise, &p) else {
            continue;
        };
        let a = labelled(label_scene(&scene, &p, &fast, true));
        let b = labelled(label_scene(&scene, &p, &full, true));
        for (x, y) in a.iter().zip(&b) {
            deletions += 1;
            // The deletion's effect (the thesis' effect mask) is the whole window's.
            if !y.agnostic.borderline {
                assert_eq!(
                    (x.agnostic.stable, &x.agnostic.effect),
                    (y.agnostic.stable, &y.agnostic.effect),
                    "{key:?} target {}",
                    y.target
                );
            }
            let outcomes = |s: &ScenarioLabel| {
                s.skill
                    .iter()
                    .flat_map(|k| k.directions.iter())
                    .flat_map(|d| d.outcomes.iter().map(move |o| (d.direction, o.clone())))
                    .collect::<Vec<_>>()
            };
            for ((d, o), (_, q)) in outcomes(x).into_iter().zip(outcomes(y)) {
                pulls += 1;
                if o.safe != q.safe {
                    differ.push((key, y.target, d, q.mu, q.max_displacement_m));
                }
            }
        }
    }
    assert!(deletions > 20 && pulls > 300, "{deletions} / {pulls}");
    // A pull's verdict moves only where its full run ends within the band around the
    // threshold (threshold / r .. threshold × r).
    let l = LabelConfig::default();
    for &(key, target, d, mu, m) in &differ {
        assert!(
            m > l.extraction.threshold_m / l.borderline_ratio
                && m < l.extraction.threshold_m * l.borderline_ratio,
            "{key:?} target {target} {d:?} µ {mu}: full run {m} m, outside the band"
        );
    }
    assert!(
        differ.len() * 50 <= pulls,
        "{} of {pulls} pulls changed verdict",
        differ.len()
    );
}

/// A pull that is clearly unsafe stops once that is decided, and says so.
#[test]
fn a_decided_pull_stops_with_its_verdict() {
    let p = PhysicsConfig::default();
    let l = LabelConfig::default();
    let mut sim = SimWorld::build(&stack(2), &p);
    settle(&mut sim, &p);
    let fast = extract_and_measure(&sim, 0, Direction::Rt, 0.5, &p, &l).unwrap();
    let full_l = LabelConfig {
        speed: SpeedConfig::OFF,
        ..l.clone()
    };
    let full = extract_and_measure(&sim, 0, Direction::Rt, 0.5, &p, &full_l).unwrap();
    assert_eq!(fast.effect, vec![1]);
    assert_eq!(full.effect, vec![1]);
    let decided = farm_worker::physics::decided_m(&l);
    assert!(
        fast.max_displacement_m > decided && fast.max_displacement_m < full.max_displacement_m,
        "stopped at {} m (decided past {decided} m), the full pull ends at {} m",
        fast.max_displacement_m,
        full.max_displacement_m
    );
    // Lifting the top block of a stack is safe, stopped at rest, and the same as in full.
    let mut sim = SimWorld::build(&stack(3), &p);
    settle(&mut sim, &p);
    let fast = extract_and_measure(&sim, 2, Direction::Up, 0.5, &p, &l).unwrap();
    let full = extract_and_measure(&sim, 2, Direction::Up, 0.5, &p, &full_l).unwrap();
    assert!(fast.effect.is_empty() && full.effect.is_empty());
    assert!(
        (fast.max_displacement_m - full.max_displacement_m).abs() < 1e-4,
        "{} against {}",
        fast.max_displacement_m,
        full.max_displacement_m
    );
}

/// A deletion at its own step (5 ms) with its looser rest test against one at the physics
/// step with the settle thresholds, as before generator version 8: the smoke and thesis
/// presets' Jenga towers keep every verdict outside the borderline band, and a stable
/// deletion's magnitudes move by well under the threshold.
#[test]
fn a_deletion_at_its_own_step_keeps_every_verdict_outside_the_borderline_band() {
    let p = PhysicsConfig::default();
    let now = LabelConfig::default();
    let before = LabelConfig {
        deletion: farm_plan::config::DeletionConfig {
            step_s: p.dt_s,
            rest_scale: 1.0,
            ..now.deletion.clone()
        },
        ..now.clone()
    };
    assert_ne!(now.deletion_physics(&p), before.deletion_physics(&p));
    let (mut deletions, mut moved, mut unstable) = (0, 0.0f64, 0);
    for spec in [Preset::Smoke.spec(), Preset::Thesis.spec()] {
        let towers = spec.scenes().into_iter().filter_map(|s| match s {
            farm_plan::spec::SceneSource::Generated(id, k)
                if k.kind == farm_schemas::SceneKind::Jenga && k.ordinal < 2 =>
            {
                Some((id, k))
            }
            _ => None,
        });
        for (id, key) in towers {
            let Ok(scene) = farm_worker::scenes::generate(spec.seed, id, key, &spec.noise, &p)
            else {
                continue;
            };
            let a = labelled(label_scene(&scene, &p, &now, false));
            let b = labelled(label_scene(&scene, &p, &before, false));
            for (x, y) in a.iter().zip(&b) {
                deletions += 1;
                let target = y.target;
                let (x, y) = (&x.agnostic, &y.agnostic);
                if !y.borderline {
                    assert_eq!(x.stable, y.stable, "{key:?} target {target}");
                }
                if x.stable && y.stable {
                    moved = moved
                        .max((x.max_corner_displacement_m - y.max_corner_displacement_m).abs());
                } else {
                    unstable += 1;
                }
            }
        }
    }
    assert!(
        deletions > 60 && unstable > 10,
        "{deletions} deletions, {unstable} unstable"
    );
    assert!(
        moved < now.deletion.displacement_threshold_m / 2.0,
        "a stable deletion's displacement moved by {moved} m"
    );
}
