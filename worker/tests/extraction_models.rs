//! The hand-built directional cases under each named extraction model, in Rapier (the
//! labeller) and in the MuJoCo referee, each asserted with its margin: a safe case at most half
//! the threshold, an unsafe one at least twice it (outside the borderline band).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{block_index, stack, tower};
use farm_plan::{LabelConfig, PhysicsConfig, SceneOutcome, SkillMode};
use farm_schemas::{Direction, ExtractionModel, Scene};
use farm_worker::label_scene;
use farm_worker::physics::{extract_and_measure, extract_skewed, extract_to_end, settle, SimWorld};
use farm_worker::referee::{mjcf::Collider, Referee};

/// Largest displacement of another block (m) per friction, in (Rapier, MuJoCo).
fn measure(s: &Scene, target: usize, d: Direction, model: ExtractionModel) -> Vec<(f64, f64, f64)> {
    let p = PhysicsConfig::default();
    let l = LabelConfig::for_model(model);
    let mut sim = SimWorld::build(s, &p);
    settle(&mut sim, &p);
    let settled = Scene {
        blocks: sim.blocks_at_current_pose(&s.blocks),
        ..s.clone()
    };
    let mut referee = Referee::new(&settled, &p).expect("the referee reproduces the scene");
    l.extraction
        .frictions
        .iter()
        .map(|&mu| {
            let ours = extract_and_measure(&sim, target, d, mu, &p, &l).expect("no blow-up");
            let theirs = referee
                .extract(target, d, mu, &l, p.gravity_mps2)
                .expect("no blow-up");
            (mu, ours.max_displacement_m, theirs.max_displacement_m)
        })
        .collect()
}

const SAFE_MAX_M: f64 = 0.0025;
const UNSAFE_MIN_M: f64 = 0.010;

#[test]
fn every_model_lifts_the_top_block_safely_in_both_engines() {
    for model in ExtractionModel::ALL {
        for (mu, ours, theirs) in measure(&stack(3), 2, Direction::Up, model) {
            assert!(ours <= SAFE_MAX_M, "{model:?} µ {mu}: rapier {ours}");
            assert!(theirs <= SAFE_MAX_M, "{model:?} µ {mu}: mujoco {theirs}");
        }
    }
}

#[test]
fn every_model_disturbs_the_bottom_of_a_two_block_tower_pulled_sideways() {
    for model in ExtractionModel::ALL {
        for (mu, ours, theirs) in measure(&stack(2), 0, Direction::Rt, model) {
            assert!(ours >= UNSAFE_MIN_M, "{model:?} µ {mu}: rapier {ours}");
            assert!(theirs >= UNSAFE_MIN_M, "{model:?} µ {mu}: mujoco {theirs}");
        }
    }
}

#[test]
fn every_model_disturbs_a_loaded_middle_block_pushed_sideways() {
    // Layer 3 of 8 runs along y (odd layers do): RT pushes it into its neighbours.
    let patterns = [0b111; 8];
    let target = block_index(&patterns, 3, 1);
    for model in ExtractionModel::ALL {
        for (mu, ours, theirs) in measure(&tower(&patterns), target, Direction::Rt, model) {
            assert!(ours >= UNSAFE_MIN_M, "{model:?} µ {mu}: rapier {ours}");
            assert!(theirs >= UNSAFE_MIN_M, "{model:?} µ {mu}: mujoco {theirs}");
        }
    }
}

#[test]
fn gripper_and_pull_slide_a_loaded_middle_block_out_along_its_axis() {
    let patterns = [0b111; 8];
    let target = block_index(&patterns, 3, 1);
    for model in [ExtractionModel::Gripper, ExtractionModel::Pull] {
        let low = measure(&tower(&patterns), target, Direction::Fw, model)[0];
        assert_eq!(low.0, 0.2);
        assert!(low.1 <= SAFE_MAX_M, "{model:?}: rapier {}", low.1);
        // The referee agrees on the label (≤ 5 mm), inside the band (2.5–4.8 mm measured).
        assert!(low.2 <= 0.005, "{model:?}: mujoco {}", low.2);
    }
}

#[test]
fn a_kinematic_target_drags_the_loaded_layers_above_in_both_engines_with_mesh_contacts() {
    // Once a disagreement class of the `kinematic` model (docs/physics.md): an infinite-mass
    // target pulled along its axis carries the 4 layers above with it in Rapier at every µ
    // (the pull stops once decided, at 20 mm). Measured in Rapier on 2 full layers: the rigid
    // target's share of the load above grows from 1/3 to 53 % within 0.2 s of it turning
    // kinematic, past the half at which friction drags. The referee's blocks as convex meshes
    // (generator version 7) drag them too (190 mm); with MuJoCo's box-box contacts, as before,
    // they stayed (≤ 2.5 mm).
    let patterns = [0b111; 8];
    let target = block_index(&patterns, 3, 1);
    let m = measure(
        &tower(&patterns),
        target,
        Direction::Fw,
        ExtractionModel::Kinematic,
    );
    for (mu, ours, theirs) in m {
        assert!(ours >= UNSAFE_MIN_M, "µ {mu}: rapier {ours}");
        assert!(theirs >= UNSAFE_MIN_M, "µ {mu}: mujoco {theirs}");
    }
    let p = PhysicsConfig::default();
    let l = LabelConfig::for_model(ExtractionModel::Kinematic);
    let mut sim = SimWorld::build(&tower(&patterns), &p);
    settle(&mut sim, &p);
    let settled = Scene {
        blocks: sim.blocks_at_current_pose(&tower(&patterns).blocks),
        ..tower(&patterns)
    };
    let mut boxes = Referee::with_collider(&settled, &p, Collider::Boxes).expect("settles");
    for mu in l.extraction.frictions {
        let m = boxes
            .extract(target, Direction::Fw, mu, &l, p.gravity_mps2)
            .expect("no blow-up");
        assert!(m.max_displacement_m <= 0.005, "boxes µ {mu}: {m:?}");
    }
}

#[test]
fn gripper_and_pull_put_a_five_layer_middle_block_in_the_band_in_rapier_and_not_safe_in_mujoco() {
    // The middle block of layer 2 of 5 full layers, along its axis: Rapier moves the block
    // above one of its ends a few millimetres (4.4–9.0 mm at µ ≤ 0.5), so its label is
    // borderline; MuJoCo moves it 4.3–4.4 mm at µ 0.5 (in the band) and 18 mm (gripper) and
    // 63 mm (pull) at µ 0.2 with its blocks as meshes (5.1–5.8 mm with box contacts, before
    // generator version 7): not confidently safe in either engine.
    let patterns = [0b111; 5];
    let target = block_index(&patterns, 2, 1);
    for model in [ExtractionModel::Gripper, ExtractionModel::Pull] {
        for (mu, ours, theirs) in measure(&tower(&patterns), target, Direction::Lf, model)[..2]
            .iter()
            .copied()
        {
            for (engine, d, hi) in [("rapier", ours, UNSAFE_MIN_M), ("mujoco", theirs, 1.0)] {
                assert!(
                    (SAFE_MAX_M..=hi).contains(&d),
                    "{model:?} µ {mu}: {engine} {d}"
                );
            }
        }
    }
}

#[test]
fn the_edge_block_of_a_layer_on_one_centred_block() {
    // A full layer resting on a single centred block, a 2-block layer on top; the edge block
    // pulled along its long axis. Under `pull` it tips once its centre is past its support in
    // both engines (the tipping case); in MuJoCo it tips earlier, while still under
    // the block resting on its far end, and lifts it (46 / 8.3 / 6.1 mm at µ 0.2 / 0.5 / 0.8
    // with the referee's mesh contacts; 68 / 11 / 7.9 with box contacts); in Rapier
    // after ~28 mm, when that end has left the block (25 mm), so the others move 2.6 mm at
    // µ ≤ 0.5. Driven as infinite mass at µ ≥ 0.5 it drags that layer in both engines; at µ 0.2
    // in MuJoCo only (108 mm against Rapier's 0.17: with the elliptic cone MuJoCo's held target
    // carries that block, as it does not with the pyramidal one, 0.08 mm).
    let patterns = [0b010, 0b111, 0b101];
    let target = block_index(&patterns, 1, 0);
    let scene = tower(&patterns);
    let p = PhysicsConfig::default();
    let mut sim = SimWorld::build(&scene, &p);
    settle(&mut sim, &p);
    let z0 = sim.pose(target).translation.z;
    // Rapier's `gripper` damps the target's spin (100 s⁻¹) but does not lock it, so its target
    // tips off too, more slowly; in MuJoCo neither stays level either (gripper 11–33 mm).
    for model in [ExtractionModel::Pull, ExtractionModel::Gripper] {
        let l = LabelConfig::for_model(model);
        let (_, end) =
            extract_to_end(&sim, target, Direction::Fw, 0.2, &p, &l).expect("no blow-up");
        let drop = z0 - end.pose(target).translation.z;
        // A block that tips off its support lands on the table, a layer (15 mm) lower.
        assert!(drop > 0.010, "{model:?}: dropped {drop} m");
    }
    let pull = measure(&scene, target, Direction::Fw, ExtractionModel::Pull);
    for (mu, ours, theirs) in &pull {
        assert!(*theirs > 0.005, "pull µ {mu}: mujoco {theirs}");
        if *mu <= 0.5 {
            assert!(*ours < 0.005, "pull µ {mu}: rapier {ours}");
        }
    }
    let kinematic = measure(&scene, target, Direction::Fw, ExtractionModel::Kinematic);
    assert!(
        kinematic[0].1 <= SAFE_MAX_M && kinematic[0].2 >= UNSAFE_MIN_M,
        "{kinematic:?}"
    );
    for &(mu, ours, theirs) in &kinematic[1..] {
        assert!(ours >= UNSAFE_MIN_M, "kinematic µ {mu}: rapier {ours}");
        assert!(theirs >= UNSAFE_MIN_M, "kinematic µ {mu}: mujoco {theirs}");
    }
}

#[test]
fn the_referee_keeps_a_full_eight_layer_tower_within_a_millimetre() {
    let p = PhysicsConfig::default();
    let mut r = Referee::new(&tower(&[0b111; 8]), &p).expect("settles");
    assert!(
        r.settle_drift_m() <= 0.001,
        "settle drift {}",
        r.settle_drift_m()
    );
    // Deleting the top middle block of a full tower disturbs nothing.
    let top = block_index(&[0b111; 8], 7, 1);
    let m = r.delete(top, &LabelConfig::default()).expect("no blow-up");
    assert!(
        m.max_displacement_m <= SAFE_MAX_M,
        "{}",
        m.max_displacement_m
    );
}

/// A plank leaning at 21° (tan 0.38) from the top edge of a flat block down to the table.
fn leaning_plank() -> Scene {
    let [l, _, h] = farm_schemas::JENGA_BLOCK_SIZE;
    let s = 0.033; // contact with the flat block's edge, measured from the plank's high end
    let sin = h / (l - s);
    let (cos, theta) = ((1.0 - sin * sin).sqrt(), sin.asin());
    // The plank's high bottom corner, from the support edge (x = l/2, z = h) back along it.
    let hi = [l / 2.0 - s * cos, h + s * sin];
    let centre = [
        hi[0] + l / 2.0 * cos + h / 2.0 * sin,
        hi[1] - l / 2.0 * sin + h / 2.0 * cos,
    ];
    let flat = farm_schemas::Block::new(
        farm_schemas::JENGA_BLOCK_SIZE,
        [0.0, 0.0, h / 2.0],
        [1.0, 0.0, 0.0, 0.0],
    );
    let plank = farm_schemas::Block::new(
        farm_schemas::JENGA_BLOCK_SIZE,
        [centre[0], 0.0, centre[1]],
        [(theta / 2.0).cos(), 0.0, (theta / 2.0).sin(), 0.0],
    );
    common::scene(farm_schemas::SceneKind::Tower, vec![flat, plank])
}

#[test]
fn the_referee_judges_extractions_only_at_frictions_where_the_untouched_scene_rests() {
    // The null experiment: a plank leaning at 21° rests at µ 0.5 and 0.8 (measured 1.4 and 1.5
    // mm of creep in 2.5 s) and slides at 0.2 (20 mm), so extractions at µ 0.2 are not
    // comparable there; a full tower rests at every µ.
    let p = PhysicsConfig::default();
    let l = LabelConfig::default();
    let mut plank = Referee::new(&leaning_plank(), &p).expect("the plank settles at µ 0.5");
    let rest: Vec<f64> = l
        .extraction
        .frictions
        .iter()
        .map(|&mu| plank.rest(mu, &l).expect("no blow-up"))
        .collect();
    assert!(rest[0] >= 0.01, "the plank slides at µ 0.2: {rest:?}");
    assert!(rest[1] <= 0.002 && rest[2] <= 0.002, "{rest:?}");
    assert_eq!(
        l.extraction.frictions.map(|mu| plank.quiet_at(mu, &l)),
        [false, true, true]
    );
    let mut full = Referee::new(&tower(&[0b111; 8]), &p).expect("settles");
    assert!(l
        .extraction
        .frictions
        .iter()
        .all(|&mu| full.quiet_at(mu, &l)));
}

#[test]
fn the_friction_skew_check_reruns_every_extraction_and_marks_the_flips_borderline() {
    let p = PhysicsConfig::default();
    let l = LabelConfig {
        extraction: farm_plan::config::ExtractionConfig {
            model: ExtractionModel::Kinematic,
            skill_mode: SkillMode::All,
            friction_skew: 0.05,
            ..LabelConfig::default().extraction
        },
        // The skew check and the load-share rule judge the same split; this test is the check's.
        load_share: farm_plan::config::LoadShareConfig {
            margin: 0.0,
            ..farm_plan::config::LoadShareConfig::default()
        },
        ..LabelConfig::default()
    };
    let t = l.extraction.threshold_m;
    let SceneOutcome::Labelled { scenarios, .. } = label_scene(&stack(3), &p, &l, true) else {
        panic!("a 3-block stack is not rejected");
    };
    let mut outcomes = 0;
    for s in &scenarios {
        for d in &s.skill.as_ref().expect("skill labels asked for").directions {
            for o in &d.outcomes {
                let skewed = o.skewed_displacement_m.expect("both skewed runs recorded");
                let flips = skewed.iter().any(|&m| (m <= t) != o.safe);
                assert_eq!(
                    o.borderline,
                    l.is_borderline(o.max_displacement_m, t) || flips,
                    "target {} {:?} {:?}: {o:?}",
                    s.target,
                    d.direction,
                    o.friction
                );
                outcomes += 1;
            }
        }
    }
    assert_eq!(outcomes, 3 * 5 * 3);
    // Unskewed, the check's extraction is the labeller's, bit for bit.
    let mut sim = SimWorld::build(&stack(2), &p);
    settle(&mut sim, &p);
    let plain = extract_and_measure(&sim, 0, Direction::Rt, 0.5, &p, &l).expect("no blow-up");
    let same = extract_skewed(&sim, 0, Direction::Rt, (0.5, 0.5), &p, &l).expect("no blow-up");
    assert_eq!(plain, same);
    // With the check off nothing extra is recorded.
    let off = LabelConfig {
        extraction: farm_plan::config::ExtractionConfig {
            friction_skew: 0.0,
            ..l.extraction.clone()
        },
        ..l.clone()
    };
    let SceneOutcome::Labelled { scenarios, .. } = label_scene(&stack(2), &p, &off, true) else {
        panic!("a 2-block stack is not rejected");
    };
    assert!(scenarios
        .iter()
        .flat_map(|s| &s.skill.as_ref().expect("skill labels").directions)
        .flat_map(|d| &d.outcomes)
        .all(|o| o.skewed_displacement_m.is_none()));
}

/// Class 2 in five blocks, the committed case of docs/physics.md.
fn five_blocks() -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/cases/class2-five-blocks.json");
    farm_worker::scenes::explicit::load_scene_file(&path, 0)
        .expect("the committed case loads")
        .remove(0)
}

/// The five-block case labelled by `kinematic` with every direction, under `load_share`.
fn five_blocks_labelled(
    load_share: farm_plan::config::LoadShareConfig,
) -> (LabelConfig, Vec<farm_schemas::ScenarioLabel>) {
    let l = LabelConfig {
        extraction: farm_plan::config::ExtractionConfig {
            model: ExtractionModel::Kinematic,
            skill_mode: SkillMode::All,
            ..LabelConfig::default().extraction
        },
        load_share,
        ..LabelConfig::default()
    };
    let SceneOutcome::Labelled { scenarios, .. } =
        label_scene(&five_blocks(), &PhysicsConfig::default(), &l, true)
    else {
        panic!("the five-block case is not rejected");
    };
    (l, scenarios)
}

#[test]
fn the_load_share_rule_drags_what_a_held_target_carries_enough_of_and_changes_no_physics() {
    // Class 2 in five blocks (docs/physics.md): pulling see-saw 3 along its axis moves the top
    // block 0.1 mm in Rapier, while it carries 0.37 of that block's support once held.
    let with = |margin: f64| {
        // The share alone decides here; the drag gate has its own test below.
        five_blocks_labelled(farm_plan::config::LoadShareConfig {
            margin,
            min_drag_work_m: 0.0,
        })
    };
    let (_, off) = with(0.0);
    for margin in [0.2, 0.1] {
        let (l, on) = with(margin);
        let cut = l.load_share_cut().expect("the rule is on");
        for (a, b) in off.iter().zip(&on) {
            let (da, db) = (
                &a.skill.as_ref().unwrap().directions,
                &b.skill.as_ref().unwrap().directions,
            );
            for (x, y) in da.iter().zip(db) {
                for (o, r) in x.outcomes.iter().zip(&y.outcomes) {
                    let case = format!("target {} {:?} {:?}", a.target, x.direction, o.friction);
                    // The rule judges; it does not simulate differently.
                    assert_eq!(o.max_displacement_m, r.max_displacement_m, "{case}");
                    assert_eq!(o.load_share, None, "{case}: off records no share");
                    assert_eq!(
                        r.load_share.is_some(),
                        x.direction != Direction::Up,
                        "{case}"
                    );
                    let share = r.load_share.unwrap_or(0.0);
                    assert_eq!(r.safe, o.safe && share < cut, "{case}: share {share}");
                    assert_eq!(r.borderline, l.extraction_in_band(r), "{case}");
                }
            }
        }
        let outcomes = |target: u32, d: Direction| {
            let s = on
                .iter()
                .find(|s| s.target == target)
                .expect("a record per target");
            s.skill.as_ref().unwrap().get(d).unwrap().outcomes.clone()
        };
        let fw = outcomes(3, Direction::Fw);
        for o in fw {
            let share = o.load_share.expect("a sideways pull under the rule");
            assert!((0.3..0.45).contains(&share), "held see-saw's share {share}");
            assert!(o.max_displacement_m < SAFE_MAX_M, "{o:?}");
            if margin == 0.2 {
                assert!(!o.safe && o.effect == vec![4] && !o.borderline, "{o:?}");
            } else {
                // Cut 0.4: safe, but the share is within the band of the cut.
                assert!(o.safe && o.borderline, "{o:?}");
            }
        }
        // Nothing rests on the top block.
        let top = outcomes(4, Direction::Lf);
        assert!(top.iter().all(|o| o.load_share == Some(0.0)), "{top:?}");
    }
}

#[test]
fn the_drag_gate_spares_a_pull_that_clears_the_block_above_at_low_friction_only() {
    // The five-block case's see-saw 3 sits at the +x edge under the top block, which rests on
    // it and its two neighbours. Pulled RT (outward, along the top block) it leaves the block's
    // footprint after one block's width, 25 mm; pulled FW (along itself) it stays under it for
    // 50 mm. µ × share × travel: at µ 0.2 across ≈ 0.2 × 0.37 × 0.025 < 2 mm, every other
    // pull above it.
    let with = |gate: f64| {
        let (l, scenarios) = five_blocks_labelled(farm_plan::config::LoadShareConfig {
            min_drag_work_m: gate,
            ..farm_plan::config::LoadShareConfig::default()
        });
        let s = scenarios
            .into_iter()
            .find(|s| s.target == 3)
            .expect("a record for the see-saw");
        (l, s.skill.expect("directional labels"))
    };
    let default_gate = farm_plan::config::DEFAULT_MIN_DRAG_WORK_M;
    assert_eq!(
        LabelConfig::default().load_share.min_drag_work_m,
        default_gate
    );
    let (_, off) = with(0.0);
    let (l, on) = with(default_gate);
    let cut = l.load_share_cut().expect("the rule is on by default");
    for d in [Direction::Fw, Direction::Rt] {
        let (a, b) = (&off.get(d).unwrap().outcomes, &on.get(d).unwrap().outcomes);
        for (o, r) in a.iter().zip(b) {
            let case = format!("{d:?} {:?}", o.friction);
            let share = o.load_share.expect("a sideways pull under the rule");
            assert!(
                (0.3..0.45).contains(&share),
                "{case}: held see-saw's share {share}"
            );
            assert!(o.max_displacement_m < SAFE_MAX_M, "{case}: {o:?}");
            // The gate judges; it does not simulate differently.
            assert_eq!(o.max_displacement_m, r.max_displacement_m, "{case}");
            assert!(
                !o.safe && o.effect == vec![4],
                "{case}: without the gate {o:?}"
            );
            let spared = d == Direction::Rt && o.friction == farm_schemas::Friction::Low;
            assert_eq!(r.safe, spared, "{case}: with the gate {r:?}");
            if spared {
                assert_eq!(
                    r.load_share,
                    Some(0.0),
                    "{case}: the gate lets no block through"
                );
                assert!(r.effect.is_empty(), "{case}");
            } else {
                assert_eq!(
                    (r.load_share, &r.effect),
                    (Some(share), &o.effect),
                    "{case}"
                );
                assert!(share >= cut);
            }
        }
    }
}

#[test]
fn the_referee_judges_by_displacement_and_reports_its_own_shares_beside() {
    // The same five-block case, the rule on in the labeller: the referee holds the target as
    // the labeller does and measures its own shares, but judges every pull by displacement
    // alone, as the thesis defines the label; only `cross_check_rule` (generator versions
    // before 7) makes the share part of its verdict too.
    let scene = five_blocks();
    let p = PhysicsConfig::default();
    let l = LabelConfig {
        extraction: farm_plan::config::ExtractionConfig {
            model: ExtractionModel::Kinematic,
            skill_mode: SkillMode::All,
            ..LabelConfig::default().extraction
        },
        load_share: farm_plan::config::LoadShareConfig {
            margin: 0.2,
            ..farm_plan::config::LoadShareConfig::default()
        },
        ..LabelConfig::default()
    };
    assert!(
        !l.referee.rule,
        "the default referee judges by displacement"
    );
    let cut = l.load_share_cut().expect("the rule is on");
    let SceneOutcome::Labelled {
        scene, scenarios, ..
    } = label_scene(&scene, &p, &l, true)
    else {
        panic!("the five-block case is not rejected");
    };
    // With box contacts (the referee before generator version 7) MuJoCo's held see-saw carries
    // 0.40 of the top block at µ 0.2 and does not drag it: a triple the two ways of judging
    // call differently. With mesh contacts every pull that carries that much also moves it.
    let mut referee = Referee::with_collider(&scene, &p, Collider::Boxes)
        .expect("the referee reproduces the scene");
    let engine = farm_worker::referee::engine();
    let mut shares = Vec::new();
    // Triples the two ways of judging call differently: the share at the cut, nothing moved.
    let mut differ = 0;
    for rule in [false, true] {
        let l = LabelConfig {
            referee: farm_plan::config::RefereeConfig {
                rule,
                ..l.referee.clone()
            },
            ..l.clone()
        };
        for s in &scenarios {
            let c = farm_worker::referee::check_scenario(&mut referee, s, &p, &l, &engine)
                .expect("no blow-up");
            assert!(
                !c.directions.is_empty(),
                "target {}: nothing judged",
                s.target
            );
            for r in &c.directions {
                let case = format!(
                    "rule {rule}: target {} {:?} {:?}",
                    s.target, r.direction, r.friction
                );
                assert_eq!(
                    r.load_share.is_some(),
                    r.direction != Direction::Up,
                    "{case}"
                );
                let share = r.load_share.unwrap_or(0.0);
                assert!((0.0..=1.0).contains(&share), "{case}: {share}");
                let by_displacement = r.max_displacement_m <= l.extraction.threshold_m;
                let want = by_displacement && (!rule || share < cut);
                assert_eq!(r.safe, want, "{case}: {r:?}");
                differ += usize::from(rule && by_displacement && share >= cut);
                let ours = s.skill.as_ref().unwrap().get(r.direction).unwrap();
                let o = ours
                    .outcomes
                    .iter()
                    .find(|o| o.friction == r.friction)
                    .unwrap();
                assert_eq!(r.agrees, r.safe == o.safe, "{case}");
                if !rule && s.target == 3 && r.direction == Direction::Fw {
                    shares.push(share);
                }
            }
            // Nothing rests on the top block in MuJoCo either.
            if s.target == 4 {
                assert!(c
                    .directions
                    .iter()
                    .all(|r| r.load_share.unwrap_or(0.0) == 0.0));
            }
        }
    }
    assert!(
        differ > 0,
        "no triple where the rule alone decides: the two verdicts went untested"
    );
    // The held see-saw carries part of the top block in MuJoCo too: 0.40 / 0.46 / 0.31 at
    // µ 0.2 / 0.5 / 0.8 (Rapier 0.36–0.37 at each). With MuJoCo's pyramidal cone, which the
    // referee used before generator version 4, it read 0.0 / 0.46 / 0.10: the split moved with
    // µ (`referee::mjcf::SOLVER`).
    assert_eq!(shares.len(), 3, "FW judged at every friction: {shares:?}");
    assert!(
        shares.iter().all(|s| (0.25..0.55).contains(s)),
        "{shares:?}"
    );
}
