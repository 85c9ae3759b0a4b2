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

    /// Steps this world at `dt_s` from now on (a deletion's own step, `label.deletion.step_s`).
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

    /// How far block `by` moves along the horizontal unit `u` before its footprint has left
    /// block `j`'s (m; 0 when it already has): the gap between the far end of `j`'s corners and
    /// the near end of `by`'s, projected on `u`. The stretch over which a pull of `by` can drag
    /// `j` (`LoadShareConfig::min_drag_work_m`).
    pub fn travel_under(&self, j: usize, by: usize, u: [f64; 2]) -> f64 {
        let along = |c: &Vector| f64::from(c.x) * u[0] + f64::from(c.y) * u[1];
        let far = self.corners(j).iter().map(along).fold(f64::MIN, f64::max);
        let near = self.corners(by).iter().map(along).fold(f64::MAX, f64::min);
        (far - near).max(0.0)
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
pub(crate) mod tests;
