//! A Rapier world holding one scene on a large fixed table, with block bookkeeping.

use rapier3d::prelude::*;

use farm_schemas::{Block, Scene};

use crate::config::PhysicsConfig;

/// Thickness of the fixed table slab (m); its top face is z = 0.
const TABLE_THICKNESS_M: f32 = 0.1;

/// One scene simulated in Rapier. Block `i` of the scene is body `bodies[i]`.
pub struct SimWorld {
    pub(crate) world: PhysicsWorld,
    pub(crate) bodies: Vec<RigidBodyHandle>,
    /// Body-frame corners of each block.
    corners_local: Vec<[Vector; 8]>,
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
        }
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

    /// Sets every collider's friction, the table's included (the extraction experiments).
    pub fn set_friction(&mut self, mu: f64) {
        for (_, c) in self.world.colliders.iter_mut() {
            c.set_friction(mu as f32);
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
