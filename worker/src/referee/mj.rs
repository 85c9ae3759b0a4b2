//! MuJoCo physics for the referee: one compiled model and its data, behind safe methods that
//! know the referee's layout (blocks ↔ bodies ↔ geoms). The FFI itself is `crate::mujoco`.

use crate::mujoco::Model;

pub use crate::mujoco::version;

/// A compiled MuJoCo model of free boxes on a table, and its simulation state.
///
/// Layout the methods rely on (built by `super::mjcf`): geom 0 is the table, block `k` is body
/// `k + 1` with one free joint (qpos `7k..7k+7`, qvel `6k..6k+6`) and one geom `k + 1`.
/// `Send` through [`Model`]: no GL state is involved.
pub struct MjSim {
    model: Model,
    blocks: usize,
    /// Each block's compiled mass and diagonal inertia, restored by `scale_mass(k, 1.0)`.
    mass0: Vec<(f64, [f64; 3])>,
}

impl MjSim {
    /// Compiles `xml`, which must hold `blocks` free bodies laid out as described on the type.
    pub fn new(xml: &str, blocks: usize) -> Result<Self, String> {
        let mut model = Model::from_xml(xml).map_err(|e| e.message("referee model"))?;
        if model.nq() != 7 * blocks
            || model.nv() != 6 * blocks
            || model.ngeom() != blocks + 1
            || model.nbody() != blocks + 1
        {
            return Err("referee model layout does not match its blocks".into());
        }
        let mass0 = (1..=blocks)
            .map(|b| (model.body_mass(b), model.body_inertia(b)))
            .collect();
        model.forward();
        Ok(MjSim {
            model,
            blocks,
            mass0,
        })
    }

    /// Number of blocks.
    pub fn blocks(&self) -> usize {
        self.blocks
    }

    /// Simulation time step (s).
    pub fn timestep(&self) -> f64 {
        self.model.timestep()
    }

    /// Generalised positions (7 per block: position, quaternion w x y z).
    pub fn qpos(&self) -> &[f64] {
        self.model.qpos()
    }

    /// Mutable generalised positions.
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        self.model.qpos_mut()
    }

    /// Generalised velocities (6 per block: linear in the world frame, angular in the body's).
    pub fn qvel(&self) -> &[f64] {
        self.model.qvel()
    }

    /// Mutable generalised velocities.
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        self.model.qvel_mut()
    }

    /// Sets the external force (world frame, at the centre of mass) on block `k`.
    pub fn set_force(&mut self, k: usize, force: [f64; 3]) {
        debug_assert!(k < self.blocks);
        let [x, y, z] = force;
        self.model.set_xfrc_applied(k + 1, [x, y, z, 0.0, 0.0, 0.0]);
    }

    /// Block `k`'s position and row-major rotation matrix after the last step or forward.
    pub fn pose(&self, k: usize) -> ([f64; 3], [f64; 9]) {
        debug_assert!(k < self.blocks);
        (self.model.xpos(k + 1), self.model.xmat(k + 1))
    }

    /// Mass of block `k` (kg).
    pub fn mass(&self, k: usize) -> f64 {
        debug_assert!(k < self.blocks);
        self.model.body_mass(k + 1)
    }

    /// Scales block `k`'s mass and inertia by `factor` from their compiled values (1 restores
    /// them). MuJoCo recomputes the composite inertia from these every step, so a large factor
    /// makes the block as good as infinite mass in the contact solve.
    pub fn scale_mass(&mut self, k: usize, factor: f64) {
        debug_assert!(k < self.blocks && factor > 0.0);
        let (m, i) = self.mass0[k];
        self.model.set_body_mass(k + 1, m * factor);
        self.model.set_body_inertia(k + 1, i.map(|s| s * factor));
    }

    /// Sets the sliding friction of every geom, the table's included.
    pub fn set_friction(&mut self, mu: f64) {
        for g in 0..=self.blocks {
            self.model.set_geom_sliding_friction(g, mu);
            self.model.set_geom_priority(g, 0);
        }
    }

    /// Gives every contact of block `k` friction `mu_target` and every other contact `mu_rest`
    /// (the friction-skew check): block `k`'s geom outranks the others, so its friction decides
    /// its contacts whichever is larger.
    pub fn set_target_friction(&mut self, k: usize, mu_target: f64, mu_rest: f64) {
        debug_assert!(k < self.blocks);
        self.set_friction(mu_rest);
        self.model.set_geom_sliding_friction(k + 1, mu_target);
        self.model.set_geom_priority(k + 1, 1);
    }

    /// Turns block `k`'s collisions off or on (deletion).
    pub fn set_collides(&mut self, k: usize, on: bool) {
        debug_assert!(k < self.blocks);
        self.model
            .set_geom_contact_filter(k + 1, i32::from(on), i32::from(on));
    }

    /// Whether block `k` is in contact with anything after the last step.
    pub fn touching(&self, k: usize) -> bool {
        let g = (k + 1) as i32;
        self.model.contact_geoms().any(|[a, b]| a == g || b == g)
    }

    /// The share of block `j`'s support that block `by` gives after the last step: the
    /// vertical part of the contact forces between them over that from every body whose centre
    /// lies below `j`'s, the table included (0 when they do not touch). The referee's side of
    /// `SimWorld::support_share`, by the same definition.
    pub fn support_share(&self, j: usize, by: usize) -> f64 {
        let (from_by, support) = self.support_forces(&[j], by)[0];
        if support > 0.0 {
            from_by / support
        } else {
            0.0
        }
    }

    /// The two sums [`MjSim::support_share`] divides, for each block of `blocks` (in order):
    /// the vertical contact force block `by` gives it, and that from every body below it (N).
    /// The contact forces are read once for all of them.
    pub fn support_forces(&self, blocks: &[usize], by: usize) -> Vec<(f64, f64)> {
        debug_assert!(by < self.blocks && blocks.iter().all(|&j| j < self.blocks));
        let height = |g: i32| match usize::try_from(g) {
            Ok(0) | Err(_) => f64::NEG_INFINITY,
            Ok(g) => self.model.xpos(g)[2],
        };
        let gby = (by + 1) as i32;
        let forces = self.model.contact_forces();
        blocks
            .iter()
            .map(|&j| {
                let gj = (j + 1) as i32;
                let zj = height(gj);
                let (mut from_by, mut support) = (0.0f64, 0.0f64);
                for ([a, b], f) in &forces {
                    let other = match (*a == gj, *b == gj) {
                        (true, false) => *b,
                        (false, true) => *a,
                        _ => continue,
                    };
                    if height(other) < zj {
                        support += f[2].abs();
                        if other == gby {
                            from_by += f[2].abs();
                        }
                    }
                }
                (from_by, support)
            })
            .collect()
    }

    /// Starts over from `qpos` / `qvel` (time 0, no warm start, no applied forces).
    pub fn reset(&mut self, qpos: &[f64], qvel: &[f64]) {
        debug_assert_eq!(qpos.len(), 7 * self.blocks);
        debug_assert_eq!(qvel.len(), 6 * self.blocks);
        self.model.reset();
        self.qpos_mut().copy_from_slice(qpos);
        self.qvel_mut().copy_from_slice(qvel);
        self.model.forward();
    }

    /// Advances one time step.
    pub fn step(&mut self) {
        self.model.step();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use farm_plan::config::PhysicsConfig;

    /// A block pushed along the table at `share` of its friction limit µmg, after 0.5 s of rest:
    /// how far it has gone 2 s later (m).
    fn pushed_block_travel(share: f64) -> f64 {
        let mut scene = crate::physics::world::tests::stack3();
        scene.blocks.truncate(1);
        let xml = crate::referee::mjcf::build(&scene, &PhysicsConfig::default());
        let mut sim = MjSim::new(&xml, 1).unwrap();
        let mu = 0.8;
        sim.set_friction(mu);
        let dt = sim.timestep();
        let steps = |s: f64| (s / dt).round() as usize;
        for _ in 0..steps(0.5) {
            sim.step();
        }
        let x0 = sim.pose(0).0[0];
        let push = share * mu * sim.mass(0) * PhysicsConfig::default().gravity_mps2;
        sim.set_force(0, [push, 0.0, 0.0]);
        for _ in 0..steps(2.0) {
            sim.step();
        }
        sim.pose(0).0[0] - x0
    }

    #[test]
    fn static_friction_holds_a_block_below_its_limit_and_lets_it_go_above() {
        // MuJoCo's soft friction lets a block held below its limit creep: 1.6 mm in 2 s at
        // 0.9 µmg and µ 0.8 (0.8 mm at 0.5 µmg) with the referee's elliptic cone, 4.6 mm
        // (1.4 mm) with the pyramidal one it used before generator version 4; under the
        // extraction threshold (5 mm) either way. Stiffer friction (`impratio` 10) changed no
        // verdict and was not adopted (docs/log/physics-2026-12.md, "2026-12-17 (generator 3):
        // referee settings tried against class 2 and not adopted"), so this pins the creep the
        // referee's verdicts are made with.
        let held = pushed_block_travel(0.9);
        assert!(held.abs() < 2.5e-3, "crept {held} m at 0.9 µmg");
        // Past µmg it slides: 0.1 µg for 2 s is 1.6 m.
        let slid = pushed_block_travel(1.1);
        assert!(slid > 0.5, "slid only {slid} m at 1.1 µmg");
    }

    #[test]
    fn a_block_bridging_two_supports_takes_its_share_from_each_in_mujoco_too() {
        let p = PhysicsConfig::default();
        let bridge = |left: f64, right: f64| {
            let scene = crate::physics::world::tests::bridge(left, right);
            let mut sim = MjSim::new(&crate::referee::mjcf::build(&scene, &p), 3).unwrap();
            for _ in 0..(0.5 / sim.timestep()) as usize {
                sim.step();
            }
            (sim.support_share(2, 0), sim.support_share(2, 1), sim)
        };
        let (a, b, sim) = bridge(-0.025, 0.025);
        assert_eq!(sim.support_share(0, 2), 0.0, "the top block is not below");
        // The lower supports stand on the table alone.
        assert!((0..2).all(|k| sim.support_share(k, 1 - k) == 0.0));
        // Off centre the nearer support carries more, as in Rapier (0.32 / 0.68 there).
        let (c, d, _) = bridge(-0.03, 0.01);
        crate::physics::world::tests::assert_bridge_split((a, b), (c, d));
    }

    #[test]
    fn a_skewed_target_gives_its_own_contacts_its_friction_whichever_is_larger() {
        let scene = crate::physics::world::tests::stack3();
        let xml = crate::referee::mjcf::build(&scene, &PhysicsConfig::default());
        for (mu_t, mu_r) in [(0.525, 0.475), (0.475, 0.525)] {
            let mut sim = MjSim::new(&xml, 3).unwrap();
            sim.set_target_friction(1, mu_t, mu_r);
            // Mesh contacts appear once the resting faces overlap: a few steps of settling.
            for _ in 0..5 {
                sim.step();
            }
            let f = sim.model.contact_frictions();
            // Block 1 is geom 2: it touches geoms 1 and 3; geom 1 also touches the table.
            let mine = |g: [i32; 2]| g.contains(&2);
            assert!(f.iter().any(|(g, _)| mine(*g)), "{f:?}");
            assert!(f.iter().any(|(g, _)| !mine(*g)), "{f:?}");
            for (g, mu) in f {
                let want = if mine(g) { mu_t } else { mu_r };
                assert!((mu - want).abs() < 1e-9, "{g:?}: {mu} against {want}");
            }
            // Back to one friction everywhere.
            sim.set_friction(0.5);
            sim.step();
            assert!(sim
                .model
                .contact_frictions()
                .iter()
                .all(|(_, mu)| *mu == 0.5));
        }
    }
}
