//! A Rapier world holding one scene on a large fixed table, with block bookkeeping.

use rapier3d::prelude::*;

use farm_schemas::{Block, Scene};

use farm_plan::config::PhysicsConfig;

/// Thickness of the fixed table slab (m); its top face is z = 0.
const TABLE_THICKNESS_M: f32 = 0.1;

/// Two blocks closer than this (m) touch: twice the 0.5 mm gap a Jenga layer leaves between
/// neighbours, so those count, and far below the 15 mm of a layer.
pub(crate) const TOUCH_M: f32 = 0.001;

/// Whether a pair has a contact point within [`TOUCH_M`].
pub(crate) fn touches(pair: &ContactPair) -> bool {
    pair.manifolds()
        .iter()
        .any(|m| m.points.iter().any(|p| p.dist <= TOUCH_M))
}

/// One scene simulated in Rapier. Block `i` of the scene is body `bodies[i]`.
pub struct SimWorld {
    pub(crate) world: PhysicsWorld,
    pub(crate) bodies: Vec<RigidBodyHandle>,
    /// Body-frame corners of each block.
    corners_local: Vec<[Vector; 8]>,
    /// Per-block factors on every friction set later (an ensemble rollout's perturbation;
    /// empty: none).
    friction_scale: Vec<f64>,
}

/// World-frame pose of a block as Rapier wants it.
pub fn block_pose(block: &Block) -> Pose {
    let [w, x, y, z] = block.quaternion;
    let q = Rotation::from_xyzw(x as f32, y as f32, z as f32, w as f32).normalize();
    let p = block.position;
    Pose::from_parts(Vector::new(p[0] as f32, p[1] as f32, p[2] as f32), q)
}

/// Body-frame corners of a cuboid with the given full extents.
pub fn local_corners(size: [f64; 3]) -> [Vector; 8] {
    let h = Vector::new(size[0] as f32, size[1] as f32, size[2] as f32) * 0.5;
    let mut out = [Vector::ZERO; 8];
    for (i, c) in out.iter_mut().enumerate() {
        let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
        let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
        let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
        *c = Vector::new(sx * h.x, sy * h.y, sz * h.z);
    }
    out
}

impl SimWorld {
    /// Builds the world: the table plus one dynamic body per block, at rest.
    pub fn build(scene: &Scene, cfg: &PhysicsConfig) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -(cfg.gravity_mps2 as f32));
        let ip = &mut world.integration_parameters;
        ip.dt = cfg.dt_s as f32;
        ip.num_solver_iterations = cfg.solver_iterations;
        ip.contact_softness =
            SpringCoefficients::new(cfg.contact_hz as f32, cfg.contact_damping as f32);
        ip.static_contact_softness =
            SpringCoefficients::new(cfg.static_contact_hz as f32, cfg.contact_damping as f32);
        ip.contact_recycling = cfg.contact_recycling;
        // Rapier's length unit is 1 m, so the normalised distance is in metres.
        ip.normalized_prediction_distance = cfg.prediction_distance_m as f32;

        let half = cfg.table_half_extent_m as f32;
        world.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -TABLE_THICKNESS_M / 2.0)),
            ColliderBuilder::cuboid(half, half, TABLE_THICKNESS_M / 2.0)
                .friction(cfg.default_friction as f32)
                .restitution(cfg.restitution as f32),
        );

        let mut sim = SimWorld {
            world,
            bodies: Vec::with_capacity(scene.blocks.len()),
            corners_local: Vec::with_capacity(scene.blocks.len()),
            friction_scale: Vec::new(),
        };
        for block in &scene.blocks {
            sim.add_block(block, cfg);
        }
        sim
    }

    /// Adds one dynamic block at rest; it becomes block `len() - 1`.
    pub fn add_block(&mut self, block: &Block, cfg: &PhysicsConfig) {
        let s = block.size;
        let collider = ColliderBuilder::cuboid(
            (s[0] / 2.0) as f32,
            (s[1] / 2.0) as f32,
            (s[2] / 2.0) as f32,
        )
        .mass(block.mass_kg() as f32)
        .friction(block.friction.unwrap_or(cfg.default_friction) as f32)
        .restitution(cfg.restitution as f32);
        let (h, _) = self.world.insert(
            RigidBodyBuilder::dynamic().pose(block_pose(block)),
            collider,
        );
        self.bodies.push(h);
        self.corners_local.push(local_corners(s));
    }

    /// A deep copy for one experiment. `PhysicsWorld` is not `Clone`, but its state fields are;
    /// the pipelines and CCD solver are scratch space and start empty.
    pub fn fork(&self) -> Self {
        let w = &self.world;
        SimWorld {
            world: PhysicsWorld {
                gravity: w.gravity,
                integration_parameters: w.integration_parameters,
                physics_pipeline: PhysicsPipeline::new(),
                collision_pipeline: CollisionPipeline::new(),
                islands: w.islands.clone(),
                broad_phase: w.broad_phase.clone(),
                narrow_phase: w.narrow_phase.clone(),
                bodies: w.bodies.clone(),
                colliders: w.colliders.clone(),
                impulse_joints: w.impulse_joints.clone(),
                multibody_joints: w.multibody_joints.clone(),
                soft_bodies: w.soft_bodies.clone(),
                ccd_solver: CCDSolver::new(),
            },
            bodies: self.bodies.clone(),
            corners_local: self.corners_local.clone(),
            friction_scale: self.friction_scale.clone(),
        }
    }

    /// Steps this world at `dt_s` from now on (a deletion's own step, `label.deletion_step_s`).
    pub fn set_step(&mut self, dt_s: f64) {
        debug_assert!(dt_s > 0.0 && dt_s.is_finite());
        self.world.integration_parameters.dt = dt_s as f32;
    }

    /// Number of blocks (including removed ones; indices stay those of the scene).
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// True when the scene has no blocks.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// Advances one time step.
    pub fn step(&mut self) {
        self.world.step();
    }

    /// Whether block `i` is still in the world.
    pub fn has(&self, i: usize) -> bool {
        self.world.bodies.get(self.bodies[i]).is_some()
    }

    /// Removes block `i` and its collider.
    pub fn remove(&mut self, i: usize) {
        self.world.remove_body(self.bodies[i]);
    }

    /// Block `i`'s collider, while it is in the world.
    fn collider(&self, i: usize) -> Option<ColliderHandle> {
        self.world
            .bodies
            .get(self.bodies[i])
            .and_then(|r| r.colliders().first().copied())
    }

    /// The normal force (N) with which blocks `a` and `b` press on each other over the last step:
    /// how a load is split among supports (`examples/contact_split.rs`).
    pub fn normal_force(&self, a: usize, b: usize) -> f64 {
        let (Some(ca), Some(cb)) = (self.collider(a), self.collider(b)) else {
            return 0.0;
        };
        self.world
            .contact_pair(ca, cb)
            .map_or(0.0, |p| f64::from(p.total_impulse().length()))
            / f64::from(self.world.integration_parameters.dt)
    }

    /// The share of block `j`'s support that block `by` gives: the vertical part of the contact
    /// force between them over that from every body whose centre lies below `j`'s, the table
    /// included (0 when they do not touch). With several supports that split is statically indeterminate, and it
    /// decides whether a driven support drags `j` (`LabelConfig::load_share_margin`).
    pub fn support_share(&self, j: usize, by: usize) -> f64 {
        let (Some(cj), Some(cby)) = (self.collider(j), self.collider(by)) else {
            return 0.0;
        };
        let height = |c: ColliderHandle| {
            self.world
                .colliders
                .get(c)
                .and_then(|c| c.parent())
                .and_then(|b| self.world.bodies.get(b))
                .map(|b| b.position().translation.z)
        };
        let Some(zj) = height(cj) else {
            return 0.0;
        };
        let (mut from_by, mut support) = (0.0f64, 0.0f64);
        for pair in self.world.contact_pairs_with(cj) {
            let other = if pair.collider1 == cj {
                pair.collider2
            } else {
                pair.collider1
            };
            if height(other).is_some_and(|z| z < zj) {
                // The vertical part: a touching neighbour a hair lower in the same layer
                // presses sideways and holds nothing up.
                let f = f64::from(pair.total_impulse().z.abs());
                support += f;
                if other == cby {
                    from_by += f;
                }
            }
        }
        if support > 0.0 {
            from_by / support
        } else {
            0.0
        }
    }

    /// Holds block `i` where it is, as the `kinematic` extraction model does at its start: an
    /// infinite-mass body that no contact moves.
    pub fn hold(&mut self, i: usize) {
        let body = &mut self.world.bodies[self.bodies[i]];
        body.set_body_type(RigidBodyType::KinematicPositionBased, true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(Vector::ZERO, true);
    }

    /// Makes block `i` a fixed body where it is (`crate::physics::shortcut`: a block no
    /// experiment on this fork can reach).
    pub(crate) fn fix(&mut self, i: usize) {
        if let Some(body) = self.world.bodies.get_mut(self.bodies[i]) {
            body.set_body_type(RigidBodyType::Fixed, true);
        }
    }

    /// The block a collider belongs to (`None` for the table).
    fn block_of(&self, c: ColliderHandle) -> Option<usize> {
        let body = self.world.colliders.get(c)?.parent()?;
        self.bodies.iter().position(|&b| b == body)
    }

    /// Whether a collider is a block's (not the table's).
    pub(crate) fn is_block_collider(&self, c: ColliderHandle) -> bool {
        self.block_of(c).is_some()
    }

    /// The blocks within [`TOUCH_M`] of block `i` now (the table is not a block). Not
    /// Rapier's active contacts: those include speculative ones a whole layer away.
    pub(crate) fn touching(&self, i: usize) -> Vec<usize> {
        let mut out = Vec::new();
        for c in self.block_colliders(i) {
            for pair in self.world.contact_pairs_with(c) {
                if !touches(pair) {
                    continue;
                }
                let other = if pair.collider1 == c {
                    pair.collider2
                } else {
                    pair.collider1
                };
                if let Some(j) = self.block_of(other) {
                    if j != i && !out.contains(&j) {
                        out.push(j);
                    }
                }
            }
        }
        out
    }

    /// Whether block `i`, moved up to `distance` further along `dir`, would stay clear of every
    /// other block (bounding boxes, with a millimetre to spare).
    pub(crate) fn path_clear(&self, i: usize, dir: Vector, distance: f32) -> bool {
        const SPARE_M: f32 = 0.001;
        let bounds = |j: usize| {
            let c = self.corners(j);
            let lo = c
                .iter()
                .copied()
                .fold(Vector::splat(f32::INFINITY), Vector::min);
            let hi = c
                .iter()
                .copied()
                .fold(Vector::splat(f32::NEG_INFINITY), Vector::max);
            (lo, hi)
        };
        let (lo, hi) = bounds(i);
        let shift = dir * distance.max(0.0);
        let (lo, hi) = (
            lo.min(lo + shift) - Vector::splat(SPARE_M),
            hi.max(hi + shift) + Vector::splat(SPARE_M),
        );
        (0..self.len()).filter(|&j| j != i && self.has(j)).all(|j| {
            let (a, b) = bounds(j);
            a.x > hi.x || b.x < lo.x || a.y > hi.y || b.y < lo.y || a.z > hi.z || b.z < lo.z
        })
    }

    /// World-frame pose of block `i` (must be present).
    pub fn pose(&self, i: usize) -> Pose {
        *self.world.bodies[self.bodies[i]].position()
    }

    /// Sets block `i` moving along +x at `speed_mps` (fault injection: a numerical blow-up).
    pub fn launch(&mut self, i: usize, speed_mps: f64) {
        if let Some(&h) = self.bodies.get(i) {
            let b = &mut self.world.bodies[h];
            b.set_linvel(Vector::new(speed_mps as _, 0.0, 0.0), true);
        }
    }

    /// Linear velocity of block `i`.
    pub fn linvel(&self, i: usize) -> Vector {
        self.world.bodies[self.bodies[i]].linvel()
    }

    /// Angular velocity of block `i`.
    pub fn angvel(&self, i: usize) -> Vector {
        self.world.bodies[self.bodies[i]].angvel()
    }

    /// Whether block `i` is asleep.
    pub fn sleeping(&self, i: usize) -> bool {
        self.world.bodies[self.bodies[i]].is_sleeping()
    }

    /// World-frame corners of block `i`.
    pub fn corners(&self, i: usize) -> [Vector; 8] {
        let pose = self.pose(i);
        self.corners_local[i].map(|c| pose.transform_point(c))
    }

    /// World-frame corners of every present block (`None` for removed ones).
    pub fn all_corners(&self) -> Vec<Option<[Vector; 8]>> {
        (0..self.len())
            .map(|i| self.has(i).then(|| self.corners(i)))
            .collect()
    }

    /// The colliders of block `i` (none for an unknown block).
    pub(crate) fn block_colliders(&self, i: usize) -> Vec<ColliderHandle> {
        self.bodies
            .get(i)
            .and_then(|&body| self.world.bodies.get(body))
            .map(|b| b.colliders().to_vec())
            .unwrap_or_default()
    }

    /// Sets every collider's friction, the table's included (the extraction experiments),
    /// each block's times its factor when the world has them ([`SimWorld::set_friction_scales`]).
    pub fn set_friction(&mut self, mu: f64) {
        for (_, c) in self.world.colliders.iter_mut() {
            c.set_friction(mu as f32);
        }
        for (i, &k) in self.friction_scale.iter().enumerate() {
            for c in self.block_colliders(i) {
                if let Some(c) = self.world.colliders.get_mut(c) {
                    c.set_friction((mu * k) as f32);
                }
            }
        }
    }

    /// Per-block factors on every friction [`SimWorld::set_friction`] sets from now on (an
    /// ensemble rollout: `crate::ensemble`). The frictions the blocks were built with are
    /// the caller's to scale.
    pub fn set_friction_scales(&mut self, scales: Vec<f64>) {
        self.friction_scale = scales;
    }

    /// Gives every contact of block `target` friction `mu_target` and every other contact
    /// `mu_rest` (the friction-skew check, `LabelConfig::friction_skew`). Rapier combines two
    /// colliders' rules by the higher one (Max > Min > Average), so the target's rule decides
    /// its pairs and the others' Average leaves theirs at `mu_rest`.
    pub fn set_target_friction(&mut self, target: usize, mu_target: f64, mu_rest: f64) {
        self.set_friction(mu_rest);
        let rule = if mu_target >= mu_rest {
            CoefficientCombineRule::Max
        } else {
            CoefficientCombineRule::Min
        };
        for c in self.block_colliders(target) {
            if let Some(c) = self.world.colliders.get_mut(c) {
                c.set_friction(mu_target as f32);
                c.set_friction_combine_rule(rule);
            }
        }
    }

    /// The settled poses written back into a copy of the scene's blocks.
    pub fn blocks_at_current_pose(&self, blocks: &[Block]) -> Vec<Block> {
        blocks
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let pose = self.pose(i);
                let q = pose.rotation;
                let t = pose.translation;
                Block {
                    position: [f64::from(t.x), f64::from(t.y), f64::from(t.z)],
                    quaternion: [
                        f64::from(q.w),
                        f64::from(q.x),
                        f64::from(q.y),
                        f64::from(q.z),
                    ],
                    ..b.clone()
                }
            })
            .collect()
    }
}

/// Largest distance between matching corners of two corner sets.
pub fn max_corner_distance(a: &[Vector; 8], b: &[Vector; 8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| f64::from(p.distance(*q)))
        .fold(0.0, f64::max)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use farm_schemas::{SceneId, SceneKey, SceneKind, JENGA_BLOCK_SIZE};

    /// Three blocks stacked on the table: block `k` at height k.
    pub(crate) fn stack3() -> Scene {
        let h = JENGA_BLOCK_SIZE[2];
        let blocks = (0..3)
            .map(|k| {
                farm_schemas::Block::new(
                    JENGA_BLOCK_SIZE,
                    [0.0, 0.0, h * (k as f64 + 0.5)],
                    [1.0, 0.0, 0.0, 0.0],
                )
            })
            .collect();
        Scene {
            id: SceneId(0),
            key: SceneKey {
                kind: SceneKind::Tower,
                param: 3,
                ordinal: 0,
            },
            name: None,
            blocks,
        }
    }

    /// Friction of every touching manifold: (involves the target, coefficient).
    fn manifold_frictions(sim: &SimWorld, target: usize) -> Vec<(bool, f32)> {
        let mine = sim.world.bodies[sim.bodies[target]].colliders().to_vec();
        sim.world
            .contact_pairs()
            .flat_map(|p| {
                let t = mine.contains(&p.collider1) || mine.contains(&p.collider2);
                p.manifolds()
                    .iter()
                    .filter(|m| !m.points.is_empty())
                    .map(move |m| (t, m.data.friction))
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    #[test]
    fn a_stack_presses_on_each_block_with_the_weight_above_it_and_a_held_block_stays_put() {
        let p = PhysicsConfig::default();
        let scene = stack3();
        let mut sim = SimWorld::build(&scene, &p);
        for _ in 0..p.steps_for(0.5) {
            sim.step();
        }
        let w = scene.blocks[2].mass_kg() * p.gravity_mps2;
        let (top, middle) = (sim.normal_force(1, 2), sim.normal_force(0, 1));
        assert!(
            (top / w - 1.0).abs() < 0.05,
            "{top} N on the top block's support, weight {w}"
        );
        assert!(
            (middle / (2.0 * w) - 1.0).abs() < 0.05,
            "{middle} N under two blocks"
        );
        assert_eq!(sim.normal_force(0, 2), 0.0, "blocks 0 and 2 do not touch");
        let before = sim.pose(1).translation;
        sim.remove(0);
        sim.hold(1);
        for _ in 0..p.steps_for(0.5) {
            sim.step();
        }
        let moved = (sim.pose(1).translation - before).length();
        assert!(
            moved < 1e-6,
            "the held block moved {moved} m with its support gone"
        );
        assert!((sim.normal_force(1, 2) / w - 1.0).abs() < 0.05);
    }

    /// A block turned a quarter about z: lying across the x axis.
    const ACROSS: [f64; 4] = [
        std::f64::consts::FRAC_1_SQRT_2,
        0.0,
        0.0,
        std::f64::consts::FRAC_1_SQRT_2,
    ];

    /// Two blocks across the x axis at `left` and `right`, a third along it resting on both:
    /// block 2's support is split between blocks 0 and 1 (the load-share tests of both engines).
    pub(crate) fn bridge(left: f64, right: f64) -> Scene {
        let h = JENGA_BLOCK_SIZE[2];
        let mut scene = stack3();
        scene.blocks = vec![
            farm_schemas::Block::new(JENGA_BLOCK_SIZE, [left, 0.0, h / 2.0], ACROSS),
            farm_schemas::Block::new(JENGA_BLOCK_SIZE, [right, 0.0, h / 2.0], ACROSS),
            farm_schemas::Block::new(JENGA_BLOCK_SIZE, [0.0, 0.0, 1.5 * h], [1.0, 0.0, 0.0, 0.0]),
        ];
        scene
    }

    /// The split both engines must give on [`bridge`]: centred (-25, +25 mm), each support
    /// carries half and nothing else holds the top block up; off centre (-30, +10 mm), the
    /// nearer support carries more (by the lever rule ~3/4 here; the contact patches are 25 mm
    /// wide, so not exactly).
    pub(crate) fn assert_bridge_split(centred: (f64, f64), off_centre: (f64, f64)) {
        let (a, b) = centred;
        assert!(
            (a - 0.5).abs() < 0.05 && (b - 0.5).abs() < 0.05,
            "{a} / {b}"
        );
        assert!(
            (a + b - 1.0).abs() < 1e-6,
            "{a} + {b}: nothing else holds the top block up"
        );
        let (a, b) = off_centre;
        assert!(
            b > 0.6 && a < 0.4 && (a + b - 1.0).abs() < 1e-6,
            "{a} / {b}"
        );
    }

    #[test]
    fn a_block_bridging_two_supports_takes_its_share_from_each() {
        let p = PhysicsConfig::default();
        let h = JENGA_BLOCK_SIZE[2];
        let bridge = |left: f64, right: f64| {
            let mut sim = SimWorld::build(&bridge(left, right), &p);
            for _ in 0..p.steps_for(0.5) {
                sim.step();
            }
            (sim.support_share(2, 0), sim.support_share(2, 1), sim)
        };
        let (a, b, sim) = bridge(-0.025, 0.025);
        assert_eq!(
            sim.support_share(0, 2),
            0.0,
            "the top block is not below its support"
        );
        let (c, d, _) = bridge(-0.03, 0.01);
        assert_bridge_split((a, b), (c, d));
        // A stack's middle block rests on the bottom one alone.
        let mut sim = SimWorld::build(&stack3(), &p);
        for _ in 0..p.steps_for(0.5) {
            sim.step();
        }
        assert!((sim.support_share(1, 0) - 1.0).abs() < 1e-6);
        assert!(sim.support_share(0, 1) == 0.0 && sim.support_share(2, 0) == 0.0);
        // A block that tips off a low block onto the table leans on both: the table counts.
        let mut scene = stack3();
        scene.blocks = vec![
            farm_schemas::Block::new(JENGA_BLOCK_SIZE, [0.03, 0.0, h / 2.0], ACROSS),
            farm_schemas::Block::new(JENGA_BLOCK_SIZE, [0.0, 0.0, 1.5 * h], [1.0, 0.0, 0.0, 0.0]),
        ];
        let mut sim = SimWorld::build(&scene, &p);
        for _ in 0..p.steps_for(1.5) {
            sim.step();
        }
        let leaning = sim.support_share(1, 0);
        let tilt = sim.pose(1).rotation.to_scaled_axis().length();
        assert!(
            tilt > 0.1 && (0.1..0.9).contains(&leaning),
            "share {leaning} of a block leaning (tilt {tilt} rad) on the table and a block"
        );
    }

    #[test]
    fn a_skewed_target_gives_its_own_contacts_its_friction_whichever_is_larger() {
        let p = PhysicsConfig::default();
        for (mu_t, mu_r) in [(0.525, 0.475), (0.475, 0.525)] {
            let mut sim = SimWorld::build(&stack3(), &p);
            sim.set_target_friction(1, mu_t, mu_r);
            for _ in 0..3 {
                sim.step();
            }
            let f = manifold_frictions(&sim, 1);
            // The middle block touches both others; the bottom one also touches the table
            // (a box pair may hold more than one manifold).
            assert!(f.iter().filter(|(t, _)| *t).count() >= 2, "{f:?}");
            assert!(f.iter().any(|(t, _)| !*t), "{f:?}");
            for (t, mu) in f {
                let want = if t { mu_t } else { mu_r };
                assert!(
                    (f64::from(mu) - want).abs() < 1e-6,
                    "{t}: {mu} against {want}"
                );
            }
        }
    }
}
