//! The physics benchmark behind `farm bench physics`: one thread, real scenes, wall-clock time.

use std::time::Instant;

use serde::Serialize;

use farm_schemas::{Scene, SceneId, SceneKey, SceneKind};

use farm_plan::config::{LabelConfig, PhysicsConfig};
use farm_plan::spec::NoiseConfig;
use farm_plan::SceneOutcome;
use farm_schemas::rng::Stream;
use farm_worker::label::{label_scene, skill_labels};
use farm_worker::physics::{settle, SettleOutcome, SimWorld};
use farm_worker::scenes::{self, jenga};

/// Benchmark results (single thread).
#[derive(Debug, Clone, Serialize)]
pub struct PhysicsBench {
    /// Mean wall time of one step of an awake 24-block tower (µs).
    pub step_us_24_blocks: f64,
    /// Build + settle of a full 8-layer (24-block) tower (ms).
    pub settle_ms_24_blocks: f64,
    /// Fork of a settled 24-block world (µs).
    pub fork_us_24_blocks: f64,
    /// Generated Jenga scenes labelled (deletion only).
    pub jenga_scenes: u32,
    /// Their scenarios.
    pub jenga_scenarios: u64,
    /// Wall time per deletion scenario, settling included (ms).
    pub deletion_ms: f64,
    /// Deletion scenarios per second on one core.
    pub deletion_per_s: f64,
    /// The same scenes under generator 5's labeller (speed techniques off, 20 mm prediction
    /// distance), timed interleaved with today's.
    pub deletion_per_s_v5: f64,
    /// Wall time for all 15 extractions of one target (ms), 8-layer tower, default model.
    pub extraction15_ms: f64,
    /// The same targets under generator 5's labeller, interleaved with today's.
    pub extraction15_ms_v5: f64,
    /// The same under each extraction model (name, ms), in one run: the default's cost beside
    /// the others'.
    pub extraction15_ms_by_model: Vec<(String, f64)>,
    /// The default model with its load-share rule turned off (ms), in the same run: the
    /// labelling cost before generator version 4 beside the default's.
    pub extraction15_ms_rule_off: f64,
    /// MuJoCo referee, 8-layer tower: building and settling the scene once (ms).
    pub referee_scene_ms: f64,
    /// Its deletion of one target (ms).
    pub referee_deletion_ms: f64,
    /// Its 15 extractions of one target and, under the load-share rule, its three holds (ms):
    /// with the deletion, the cross-check cost of one scenario with directional labels.
    pub referee_extraction15_ms: f64,
    /// The same deletion and 15 extractions with the referee's blocks as MuJoCo boxes (the
    /// referee before generator version 7), target by target interleaved with the meshes (ms).
    pub referee_deletion_ms_boxes: f64,
    /// See [`PhysicsBench::referee_deletion_ms_boxes`].
    pub referee_extraction15_ms_boxes: f64,
}

impl PhysicsBench {
    /// Human-readable table.
    pub fn table(&self) -> String {
        format!(
            "step (24 blocks, awake)        {:>9.1} µs\n\
             settle (24-block tower)        {:>9.1} ms\n\
             fork settled world (24 blocks) {:>9.1} µs\n\
             deletion scenario (Jenga)      {:>9.2} ms  = {:.0} scenarios/s/core over {} scenes, {} scenarios\n\
               generator 5's labeller       {:>9.0} scenarios/s/core, interleaved: today {:.2}×\n\
             15 extractions of one target   {:>9.1} ms  ({}; default without its load-share rule {:.1} ms)\n\
               generator 5's labeller       {:>9.1} ms, interleaved: today {:.2}×\n\
             referee: scene build + settle  {:>9.1} ms\n\
             referee: one deletion          {:>9.1} ms  (blocks as boxes, interleaved: {:.1} ms)\n\
             referee: 15 extractions        {:>9.1} ms  (blocks as boxes, interleaved: {:.1} ms)\n",
            self.step_us_24_blocks,
            self.settle_ms_24_blocks,
            self.fork_us_24_blocks,
            self.deletion_ms,
            self.deletion_per_s,
            self.jenga_scenes,
            self.jenga_scenarios,
            self.deletion_per_s_v5,
            self.deletion_per_s / self.deletion_per_s_v5.max(1e-9),
            self.extraction15_ms,
            self.extraction15_ms_by_model
                .iter()
                .map(|(m, ms)| format!("{m} {ms:.1} ms"))
                .collect::<Vec<_>>()
                .join(", "),
            self.extraction15_ms_rule_off,
            self.extraction15_ms_v5,
            self.extraction15_ms_v5 / self.extraction15_ms.max(1e-9),
            self.referee_scene_ms,
            self.referee_deletion_ms,
            self.referee_deletion_ms_boxes,
            self.referee_extraction15_ms,
            self.referee_extraction15_ms_boxes
        )
    }
}

/// The physics and label settings a generator-5 spec is labelled with today: every speed
/// technique off, deletions at the physics step, and Rapier's 20 mm prediction distance
/// (`versions::GeneratorVersion::V6`, `…::V8`).
pub fn generator_5(p: &PhysicsConfig, l: &LabelConfig) -> (PhysicsConfig, LabelConfig) {
    (
        PhysicsConfig {
            prediction_distance_m: 0.02,
            ..p.clone()
        },
        LabelConfig {
            speed: farm_plan::config::SpeedConfig::OFF,
            deletion: farm_plan::config::DeletionConfig {
                step_s: p.dt_s,
                rest_scale: 1.0,
                ..l.deletion.clone()
            },
            ..l.clone()
        },
    )
}

fn full_tower() -> Scene {
    Scene {
        id: SceneId(0),
        key: SceneKey {
            kind: SceneKind::Jenga,
            param: 8,
            ordinal: 0,
        },
        name: None,
        blocks: jenga::build(&[0b111; 8], 0, 0.0, &mut Stream::from_words(&[0])),
    }
}

/// Runs the physics benchmark: `scenes` generated Jenga scenes (5–8 layers) for deletion
/// labels, and `targets` targets of a full tower for the 15 extractions.
pub fn physics(scenes: u32, targets: u32) -> PhysicsBench {
    let p = PhysicsConfig::default();
    let l = LabelConfig::default();
    let tower = full_tower();

    let t = Instant::now();
    let mut settled = SimWorld::build(&tower, &p);
    // The full tower always settles (tests/jenga_cases); a rejection would only skew the time.
    let _settled_ok = matches!(settle(&mut settled, &p), SettleOutcome::Settled { .. });
    let settle_ms = t.elapsed().as_secs_f64() * 1e3;

    // Step cost while every body is awake: a fresh tower's first 240 steps.
    let mut fresh = SimWorld::build(&tower, &p);
    let t = Instant::now();
    let n_steps = 240;
    for _ in 0..n_steps {
        fresh.step();
    }
    let step_us = t.elapsed().as_secs_f64() * 1e6 / f64::from(n_steps);

    let t = Instant::now();
    let forks = 200;
    for _ in 0..forks {
        std::hint::black_box(settled.fork());
    }
    let fork_us = t.elapsed().as_secs_f64() * 1e6 / f64::from(forks);

    // Generator 5's labeller, which a version-5 spec still gets: every speed technique off,
    // Rapier's 20 mm prediction distance. Interleaved with today's scene by scene and target
    // by target, so both see the same machine.
    let (p5, l5) = generator_5(&p, &l);
    let noise = NoiseConfig::default();
    let mut scenarios = 0u64;
    let (mut deletion_s, mut deletion_s_v5) = (0.0, 0.0);
    for k in 0..scenes {
        let key = SceneKey {
            kind: SceneKind::Jenga,
            param: 5 + k % 4,
            ordinal: k / 4,
        };
        let timed = |p: &PhysicsConfig, l: &LabelConfig| {
            let t = Instant::now();
            let n = match scenes::generate(0, SceneId(u64::from(k)), key, &noise, p) {
                Ok(scene) => match label_scene(&scene, p, l, false) {
                    SceneOutcome::Labelled { scenarios: s, .. } => s.len() as u64,
                    _ => 0,
                },
                Err(_) => 0,
            };
            (t.elapsed().as_secs_f64(), n)
        };
        let ((now, n), (then, _)) = if k % 2 == 0 {
            let a = timed(&p, &l);
            (a, timed(&p5, &l5))
        } else {
            let b = timed(&p5, &l5);
            (timed(&p, &l), b)
        };
        deletion_s += now;
        deletion_s_v5 += then;
        scenarios += n;
    }

    let extraction15 = |l: &LabelConfig| {
        let t = Instant::now();
        let mut done = 0u32;
        for k in 0..targets {
            let target = (k as usize * 7) % tower.blocks.len();
            if skill_labels(&settled, target, &p, l).is_some() {
                done += 1;
            }
        }
        t.elapsed().as_secs_f64() * 1e3 / f64::from(done.max(1))
    };
    let (mut extraction15_ms, mut extraction15_ms_v5) = (0.0, 0.0);
    if targets > 0 {
        let mut settled5 = SimWorld::build(&tower, &p5);
        let _settled5_ok = matches!(settle(&mut settled5, &p5), SettleOutcome::Settled { .. });
        for k in 0..targets {
            let target = (k as usize * 7) % tower.blocks.len();
            let timed = |w: &SimWorld, p: &PhysicsConfig, l: &LabelConfig| {
                let t = Instant::now();
                std::hint::black_box(skill_labels(w, target, p, l));
                t.elapsed().as_secs_f64() * 1e3
            };
            if k % 2 == 0 {
                extraction15_ms += timed(&settled, &p, &l);
                extraction15_ms_v5 += timed(&settled5, &p5, &l5);
            } else {
                extraction15_ms_v5 += timed(&settled5, &p5, &l5);
                extraction15_ms += timed(&settled, &p, &l);
            }
        }
        extraction15_ms /= f64::from(targets);
        extraction15_ms_v5 /= f64::from(targets);
    }
    let extraction15_ms_by_model = farm_schemas::ExtractionModel::ALL
        .into_iter()
        .map(|m| {
            let lm = LabelConfig {
                extraction: farm_plan::config::ExtractionConfig {
                    model: m,
                    ..l.extraction.clone()
                },
                load_share: farm_plan::config::LoadShareConfig {
                    margin: farm_plan::config::default_load_share_margin(m),
                    ..l.load_share.clone()
                },
                ..l.clone()
            };
            (m.as_str().to_string(), extraction15(&lm))
        })
        .collect();
    let extraction15_ms_rule_off = extraction15(&LabelConfig {
        load_share: farm_plan::config::LoadShareConfig {
            margin: 0.0,
            ..farm_plan::config::LoadShareConfig::default()
        },
        ..l.clone()
    });

    // The referee on the same settled tower and the same targets.
    let settled_scene = Scene {
        blocks: settled.blocks_at_current_pose(&tower.blocks),
        ..tower.clone()
    };
    let t = Instant::now();
    let referee = farm_worker::referee::Referee::new(&settled_scene, &p);
    let referee_scene_ms = t.elapsed().as_secs_f64() * 1e3;
    let boxes = farm_worker::referee::Referee::with_collider(
        &settled_scene,
        &p,
        farm_worker::referee::mjcf::Collider::Boxes,
    );
    // [meshes, boxes]: (deletion s, extraction s).
    let mut spent = [(0.0f64, 0.0f64); 2];
    let mut n = 0u32;
    if let (Ok(mut r), Ok(mut b)) = (referee, boxes) {
        for k in 0..targets {
            let target = (k as usize * 7) % tower.blocks.len();
            for (r, spent) in [&mut r, &mut b].into_iter().zip(spent.iter_mut()) {
                let t = Instant::now();
                let _ = r.delete(target, &l);
                spent.0 += t.elapsed().as_secs_f64();
                let t = Instant::now();
                for d in farm_schemas::Direction::ALL {
                    for mu in l.extraction.frictions {
                        let _ = r.extract(target, d, mu, &l, p.gravity_mps2);
                    }
                }
                // The referee measures the labeller's load-share rule too: one hold per friction.
                if l.load_share_cut().is_some() {
                    for mu in l.extraction.frictions {
                        let _ = r.held_load_shares(target, mu, p.gravity_mps2);
                    }
                }
                spent.1 += t.elapsed().as_secs_f64();
            }
            n += 1;
        }
    }
    let per = |s: f64| s * 1e3 / f64::from(n.max(1));

    PhysicsBench {
        step_us_24_blocks: step_us,
        settle_ms_24_blocks: settle_ms,
        fork_us_24_blocks: fork_us,
        jenga_scenes: scenes,
        jenga_scenarios: scenarios,
        deletion_ms: deletion_s * 1e3 / scenarios.max(1) as f64,
        deletion_per_s: scenarios as f64 / deletion_s.max(1e-9),
        deletion_per_s_v5: scenarios as f64 / deletion_s_v5.max(1e-9),
        extraction15_ms,
        extraction15_ms_v5,
        extraction15_ms_by_model,
        extraction15_ms_rule_off,
        referee_scene_ms,
        referee_deletion_ms: per(spent[0].0),
        referee_extraction15_ms: per(spent[0].1),
        referee_deletion_ms_boxes: per(spent[1].0),
        referee_extraction15_ms_boxes: per(spent[1].1),
    }
}
