//! P(safe) from perturbed rollouts, in Rapier: hand-built cases whose value is known by
//! construction, the nominal labels untouched, the same value whatever the threads, and bad
//! ensemble settings refused by name.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{block_index, scene, stack, tower};
use farm_plan::config::EnsembleConfig;
use farm_plan::spec::{GenSpec, SceneSource};
use farm_plan::{JobSpec, Preset, SceneOutcome, SkillMode};
use farm_schemas::{Block, Direction, Friction, ScenarioLabel, SceneKind, JENGA_BLOCK_SIZE};
use farm_worker::label::label_source;

fn generation(rollouts: u32, skill: bool) -> GenSpec {
    let mut g = Preset::Smoke.spec();
    g.label.extraction.skill_mode = if skill {
        SkillMode::All
    } else {
        SkillMode::Off
    };
    g.label.ensemble.rollouts = rollouts;
    g
}

fn labels(s: &farm_schemas::Scene, g: &GenSpec) -> Vec<ScenarioLabel> {
    match label_source(g, &SceneSource::Explicit(s.clone())) {
        SceneOutcome::Labelled { scenarios, .. } => scenarios,
        other => panic!("{other:?}"),
    }
}

/// Two blocks on the table 0.2 m apart: nothing a pull of one can disturb.
fn apart() -> farm_schemas::Scene {
    let h = JENGA_BLOCK_SIZE[2];
    scene(
        SceneKind::Clutter,
        vec![
            Block::new(JENGA_BLOCK_SIZE, [0.0, 0.0, h / 2.0], [1.0, 0.0, 0.0, 0.0]),
            Block::new(JENGA_BLOCK_SIZE, [0.2, 0.0, h / 2.0], [1.0, 0.0, 0.0, 0.0]),
        ],
    )
}

fn pull(l: &ScenarioLabel, d: Direction, f: Friction) -> &farm_schemas::ExtractionOutcome {
    l.skill
        .as_ref()
        .unwrap()
        .get(d)
        .unwrap()
        .outcomes
        .iter()
        .find(|o| o.friction == f)
        .unwrap()
}

#[test]
fn a_free_block_lifted_is_safe_in_every_rollout_and_a_stacks_bottom_pulled_in_none() {
    let apart = apart();
    let g = generation(6, true);
    let free = &labels(&apart, &g)[0];
    assert_eq!(free.agnostic.p_safe, Some(1.0));
    for f in Friction::ALL {
        assert_eq!(pull(free, Direction::Up, f).p_safe, Some(1.0), "{f:?}");
    }
    let bottom = &labels(&stack(2), &g)[0];
    assert_eq!(
        bottom.agnostic.p_safe,
        Some(0.0),
        "the top block falls every time"
    );
    let o = pull(bottom, Direction::Rt, Friction::High);
    assert!(!o.safe);
    assert_eq!(o.p_safe, Some(0.0), "µ 0.8 drags the top block every time");
}

#[test]
fn the_ensemble_leaves_the_nominal_labels_and_off_gives_exactly_them() {
    let s = stack(3);
    let off = labels(&s, &generation(0, true));
    assert!(off.iter().all(|l| l.agnostic.p_safe.is_none()));
    let on = labels(&s, &generation(4, true));
    assert_eq!(off.len(), on.len());
    for (a, b) in off.iter().zip(&on) {
        assert_eq!(a.agnostic.stable, b.agnostic.stable);
        assert_eq!(
            a.agnostic.max_corner_displacement_m,
            b.agnostic.max_corner_displacement_m
        );
        let p = b.agnostic.p_safe.expect("p_safe with the ensemble on");
        assert!((0.0..=1.0).contains(&p));
        for (da, db) in a
            .skill
            .as_ref()
            .unwrap()
            .directions
            .iter()
            .zip(&b.skill.as_ref().unwrap().directions)
        {
            for (oa, ob) in da.outcomes.iter().zip(&db.outcomes) {
                assert_eq!(
                    (oa.safe, oa.max_displacement_m),
                    (ob.safe, ob.max_displacement_m)
                );
                assert!(oa.p_safe.is_none() && ob.p_safe.is_some());
            }
        }
    }
}

#[test]
fn p_safe_is_the_same_whatever_the_threads() {
    let g = generation(3, false);
    let n = g.scene_count();
    let one = farm_worker::task_run::run_label(&g, 0, n, 1).unwrap();
    let two = farm_worker::task_run::run_label(&g, 0, n, 2).unwrap();
    assert_eq!(one, two);
    let with_p: usize = one
        .outcomes
        .iter()
        .map(|o| match o {
            SceneOutcome::Labelled { scenarios, .. } => scenarios
                .iter()
                .filter(|s| s.agnostic.p_safe.is_some())
                .count(),
            SceneOutcome::Rejected { .. } => 0,
        })
        .sum();
    assert!(with_p > 0);
}

#[test]
fn bad_ensemble_settings_are_refused_naming_the_field() {
    for (section, field) in [
        ("rollouts = 1000", "label.ensemble.rollouts"),
        (
            "rollouts = 4\nfriction_spread = 0.9",
            "label.ensemble.friction_spread",
        ),
        (
            "rollouts = 4\nextent_tolerance_m = -1.0",
            "label.ensemble.extent_tolerance_m",
        ),
        (
            "rollouts = 4\nmargin_spread = 0.6",
            "label.ensemble.margin_spread",
        ),
        (
            "rollouts = 4\nmujoco_rollouts = 5",
            "label.ensemble.mujoco_rollouts",
        ),
        ("k = 4", "labels.ensemble"),
    ] {
        let text = format!("out = \"/tmp/x\"\npreset = \"smoke\"\n[labels.ensemble]\n{section}\n");
        let e = JobSpec::parse_resolved("job.toml", &text)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(field) && e.contains("job.toml"),
            "{section}: {e}"
        );
    }
    let ok = JobSpec::parse_resolved(
        "job.toml",
        "out = \"/tmp/x\"\npreset = \"smoke\"\n[labels.ensemble]\nrollouts = 8\n",
    )
    .unwrap();
    assert_eq!(ok.generation.label.ensemble.rollouts, 8);
    assert_eq!(ok.generation.label.ensemble.friction_spread, 0.15);
    // The table alone turns the ensemble on at its default size.
    let default = JobSpec::parse_resolved(
        "job.toml",
        "out = \"/tmp/x\"\npreset = \"smoke\"\n[labels.ensemble]\n",
    )
    .unwrap();
    assert_eq!(
        default.generation.label.ensemble.rollouts,
        farm_plan::config::DEFAULT_ROLLOUTS
    );
    // So does an empty `[generation.label.ensemble]`.
    let grouped = JobSpec::parse_resolved(
        "job.toml",
        "out = \"/tmp/x\"\npreset = \"smoke\"\n[generation.label.ensemble]\n",
    )
    .unwrap();
    assert_eq!(grouped, default);
    // Every preset labels with the ensemble; a spec that turns it off says so, and off is
    // written (since generator version 9): a stored spec says the ensemble was off.
    let preset =
        JobSpec::parse_resolved("job.toml", "out = \"/tmp/x\"\npreset = \"smoke\"\n").unwrap();
    assert_eq!(preset, default);
    let off = JobSpec::parse_resolved(
        "job.toml",
        "out = \"/tmp/x\"\npreset = \"smoke\"\n[labels.ensemble]\nrollouts = 0\n",
    )
    .unwrap();
    assert_eq!(off.generation.label.ensemble.rollouts, 0);
    let rollouts = |s: &farm_plan::ResolvedSpec| -> Option<String> {
        let stored = s.to_stored().unwrap();
        let table = stored.split("[generation.label.ensemble]\n").nth(1)?;
        table
            .lines()
            .take_while(|l| !l.starts_with('['))
            .find_map(|l| l.strip_prefix("rollouts = ").map(str::to_string))
    };
    assert_eq!(rollouts(&off).as_deref(), Some("0"));
    assert_eq!(rollouts(&ok).as_deref(), Some("8"));
}

#[test]
fn a_block_whose_load_splits_evenly_gets_a_p_safe_strictly_between() {
    let [_, w, h] = JENGA_BLOCK_SIZE;
    let half_turn = std::f64::consts::FRAC_1_SQRT_2;
    let bridge = scene(
        SceneKind::Jenga,
        vec![
            Block::new(
                JENGA_BLOCK_SIZE,
                [0.0, -w / 2.0, h / 2.0],
                [1.0, 0.0, 0.0, 0.0],
            ),
            Block::new(
                JENGA_BLOCK_SIZE,
                [0.0, w / 2.0, h / 2.0],
                [1.0, 0.0, 0.0, 0.0],
            ),
            // Across both, centred over the seam: half its weight on each.
            Block::new(
                JENGA_BLOCK_SIZE,
                [0.0, 0.0, 1.5 * h],
                [half_turn, 0.0, 0.0, half_turn],
            ),
        ],
    );
    let mut g = generation(16, true);
    // Judged by displacement alone: the load-share rule would call it dragged by construction.
    g.label.load_share.margin = 0.0;
    let target = &labels(&bridge, &g)[0];
    let mut seen = Vec::new();
    for d in [Direction::Lf, Direction::Rt, Direction::Bk] {
        for f in Friction::ALL {
            seen.push((d, f, pull(target, d, f).p_safe.unwrap()));
        }
    }
    assert!(
        seen.iter().any(|(_, _, p)| *p > 0.0 && *p < 1.0),
        "some pull of the evenly loaded support splits its rollouts: {seen:?}"
    );
}

#[test]
fn the_load_split_draws_the_margin_the_rule_judges_at() {
    // Each block of the upper layer rests on all three of the lower, and an outer one carries
    // enough of it for the rule at the default cut (0.2) to call it dragged where the pull
    // leaves it in place in Rapier.
    let p = [0b111, 0b111];
    let s = tower(&p);
    let target = block_index(&p, 0, 0);
    let mut g = generation(16, true);
    assert!(g.label.load_share_cut().is_some());
    // Nothing else drawn: with a tolerance cut a block on three supports rests on two, its
    // share near 0 or ½ in each rollout, and the margin would not matter.
    g.label.ensemble.extent_tolerance_m = 0.0;
    g.label.ensemble.friction_spread = 0.0;
    g.label.ensemble.pose_offset_m = 0.0;
    g.label.ensemble.margin_spread = 0.0;
    // Every rollout judges every pull: the screen would stop a pull whose first rollouts
    // happen to draw margins on one side of the share.
    g.label.ensemble.screen_rollouts = 0;
    let fixed = labels(&s, &g).swap_remove(target);
    g.label.ensemble.margin_spread = 0.49;
    let drawn = labels(&s, &g).swap_remove(target);
    let mut rule_alone = Vec::new();
    for d in [Direction::Fw, Direction::Bk, Direction::Lf, Direction::Rt] {
        for f in Friction::ALL {
            let (a, b) = (pull(&fixed, d, f), pull(&drawn, d, f));
            assert_eq!(
                (a.safe, a.max_displacement_m),
                (b.safe, b.max_displacement_m)
            );
            if a.safe || a.max_displacement_m >= 0.005 || a.load_share.is_none() {
                continue;
            }
            // The rule's verdict alone: what the margin a rollout draws decides.
            rule_alone.push((d, f, a.p_safe.unwrap(), b.p_safe.unwrap()));
        }
    }
    assert!(
        !rule_alone.is_empty(),
        "no pull of {fixed:?} is the rule's alone"
    );
    for (d, f, a, b) in &rule_alone {
        assert_eq!(
            *a, 0.0,
            "{d:?} {f:?}: every rollout at the nominal cut drags"
        );
        assert!(
            *b > 0.0 && *b < 1.0,
            "{d:?} {f:?}: rollouts drawing a margin that leaves the share undragged: {b}"
        );
    }
    // Lifts are never judged by share, so the draw leaves them alone.
    for f in Friction::ALL {
        assert_eq!(
            pull(&fixed, Direction::Up, f).p_safe,
            pull(&drawn, Direction::Up, f).p_safe
        );
    }
}

#[test]
fn rollouts_judged_in_mujoco_average_the_two_engines() {
    let apart = apart();
    let mut g = generation(4, true);
    g.label.ensemble.mujoco_rollouts = 2;
    // Both engines agree on what is decided by a wide margin.
    let free = &labels(&apart, &g)[0];
    assert_eq!(free.agnostic.p_safe, Some(1.0));
    assert_eq!(pull(free, Direction::Up, Friction::High).p_safe, Some(1.0));
    let bottom = &labels(&stack(2), &g)[0];
    assert_eq!(bottom.agnostic.p_safe, Some(0.0));
    assert_eq!(
        pull(bottom, Direction::Rt, Friction::High).p_safe,
        Some(0.0)
    );
    // Where they differ, the value is the engines' fractions averaged: quarters from Rapier's
    // four rollouts, halves from MuJoCo's two, so a multiple of an eighth, and the nominal
    // labels are Rapier's as without the second engine.
    let s = stack(3);
    let alone = labels(&s, &generation(4, true));
    let both = labels(&s, &g);
    for (a, b) in alone.iter().zip(&both) {
        assert_eq!(a.agnostic.stable, b.agnostic.stable);
        let p = b.agnostic.p_safe.unwrap();
        assert_eq!((p * 8.0).fract(), 0.0, "{p}");
        for (da, db) in a
            .skill
            .iter()
            .flat_map(|k| &k.directions)
            .zip(b.skill.iter().flat_map(|k| &k.directions))
        {
            for (oa, ob) in da.outcomes.iter().zip(&db.outcomes) {
                assert_eq!(
                    (oa.safe, oa.max_displacement_m),
                    (ob.safe, ob.max_displacement_m)
                );
                let p = ob.p_safe.unwrap();
                assert_eq!((p * 8.0).fract(), 0.0, "{p}");
            }
        }
    }
}

/// Every label's `p_safe` (`None` with the ensemble off), verdict and borderline flag,
/// deletions first.
fn p_safes(ls: &[ScenarioLabel]) -> Vec<(Option<f64>, bool, bool)> {
    let mut out: Vec<_> = ls
        .iter()
        .map(|l| {
            let a = &l.agnostic;
            (a.p_safe, a.stable, a.borderline)
        })
        .collect();
    for l in ls {
        for d in l.skill.iter().flat_map(|k| &k.directions) {
            out.extend(d.outcomes.iter().map(|o| (o.p_safe, o.safe, o.borderline)));
        }
    }
    out
}

#[test]
fn the_screen_stops_only_labels_its_rollouts_agree_on() {
    // A tower whose upper blocks rest on three supports: pulls the rollouts split on, and
    // pulls decided by a wide margin.
    let p = [0b111, 0b111, 0b101];
    let s = tower(&p);
    let mut g = generation(0, true);
    let nominal = p_safes(&labels(&s, &g));
    g.label.ensemble.rollouts = 12;
    g.label.ensemble.screen_rollouts = 0;
    let full = p_safes(&labels(&s, &g));
    g.label.ensemble.screen_rollouts = 3;
    let screened = p_safes(&labels(&s, &g));
    // Rollout k's draws and verdicts do not depend on the screen: a label is either judged by
    // all twelve, and has the unscreened value, or was settled by the first three, each
    // agreeing with its nominal verdict, and is not borderline.
    assert_eq!(nominal.len(), screened.len());
    let mut stopped = 0;
    for ((n, f), s) in nominal.iter().zip(&full).zip(&screened) {
        let (pf, ps) = (f.0.unwrap(), s.0.unwrap());
        assert_eq!((n.1, f.1), (s.1, s.1), "the nominal verdict stays");
        if ps != pf {
            stopped += 1;
            assert_eq!(ps, if n.1 { 1.0 } else { 0.0 }, "{pf} -> {ps}");
            assert!(!n.2, "a borderline label is judged by every rollout");
        }
    }
    assert!(
        screened
            .iter()
            .any(|s| s.0.is_some_and(EnsembleConfig::split)),
        "the tower has labels its rollouts split on: {screened:?}"
    );
    assert!(
        stopped > 0,
        "some label the first three rollouts agreed on splits later: {full:?}"
    );
    // A screen of every rollout screens nothing.
    g.label.ensemble.screen_rollouts = 12;
    assert_eq!(p_safes(&labels(&s, &g)), full);
}
