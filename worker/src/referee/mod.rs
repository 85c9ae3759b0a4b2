//! The second engine: the same deletion and extraction experiments in MuJoCo physics, run on a
//! sample of scenarios to check the Rapier labels (`farm label --cross-check N`, job spec
//! `[labels] cross_check`). The referee judges by displacement, as the thesis defines the
//! label (the load-share rule's verdict only under `label.referee.rule`); a disagreement
//! marks the label borderline.

pub mod mj;
pub mod mjcf;

use farm_schemas::{
    CrossCheck, CrossCheckOutcome, Direction, ExtractionModel, Friction, ScenarioLabel, Scene,
};

use farm_plan::config::{LabelConfig, PhysicsConfig, LOAD_SHARE_HOLD_S};
use farm_plan::SceneOutcome;
use mj::MjSim;

/// How long the referee lets the Rapier-settled scene rest before any experiment (s).
pub use farm_plan::config::REFEREE_SETTLE_S as SETTLE_S;

/// Mass and inertia factor of a `kinematic` target: large enough that no contact load moves it
/// within a step, small enough to keep the solve well conditioned.
pub const KINEMATIC_MASS_SCALE: f64 = 1e6;

/// Window of the referee's velocity measure (s): the centre's displacement over this window
/// divided by it. MuJoCo's soft contacts let a block settling onto a gap spike in velocity
/// for a single step while it barely moves; Rapier's velocity carries no such spike. 20 ms is
/// five referee steps (docs/physics.md "Cross-checking against MuJoCo (the referee)").
pub const VELOCITY_WINDOW_S: f64 = 0.02;

/// Window over which the referee averages a held target's load share (s): the last half of
/// the [`LOAD_SHARE_HOLD_S`] hold, a choice, not tuned. Averaged because MuJoCo's soft contacts
/// chatter under a block resting on three supports, so a single step's share is noise
/// (`docs/cases/class2-five-blocks.json`); Rapier's is steady, so the labeller reads it once
/// at the end (docs/physics.md "The referee's friction cone, and the rule in both engines").
pub const SHARE_WINDOW_S: f64 = 0.15;

/// The referee's measurements of one experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Measure {
    /// Largest corner displacement of any other block (m): the peak over the window for a
    /// deletion, the final value for an extraction.
    pub max_displacement_m: f64,
    /// Largest change of any other block's linear speed (m/s, deletion only).
    pub peak_dv_mps: f64,
}

impl Measure {
    /// A deletion's verdict: stable when neither peak passes its threshold.
    pub fn deletion_stable(&self, label: &LabelConfig) -> bool {
        self.max_displacement_m <= label.deletion.displacement_threshold_m
            && self.peak_dv_mps <= label.deletion.velocity_threshold_mps
    }
}

/// One scene in MuJoCo, settled, ready for experiments.
pub struct Referee {
    sim: MjSim,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    corners_local: Vec<[[f64; 3]; 8]>,
    blow_up_speed: f64,
    settle_drift_m: f64,
    /// Per friction tried: how far the untouched scene moves at it over an extraction.
    rest_m: Vec<(f64, Option<f64>)>,
}

fn corners(size: [f64; 3]) -> [[f64; 3]; 8] {
    let mut out = [[0.0; 3]; 8];
    for (i, c) in out.iter_mut().enumerate() {
        for (a, v) in c.iter_mut().enumerate() {
            *v = if i & (1 << a) == 0 { -0.5 } else { 0.5 } * size[a];
        }
    }
    out
}

fn max_distance(a: &[[f64; 3]; 8], b: &[[f64; 3]; 8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

/// Why a scene could not be cross-checked.
#[derive(Debug, Clone, PartialEq)]
pub enum NotComparable {
    /// The model did not compile (message).
    Model(String),
    /// The referee's settle moved the scene (m).
    Drifted(f64),
    /// Non-finite or absurd speeds.
    BlowUp,
}

impl Referee {
    /// Builds `scene` (settled poses) in MuJoCo, its blocks as convex meshes (the default
    /// [`mjcf::Collider`]), and lets it rest for [`SETTLE_S`].
    pub fn new(scene: &Scene, physics: &PhysicsConfig) -> Result<Self, NotComparable> {
        Self::with_collider(scene, physics, mjcf::Collider::Meshes)
    }

    /// [`Referee::new`] with the blocks collided as the spec's referee settings say
    /// (`label.referee.meshes`).
    pub fn for_label(
        scene: &Scene,
        physics: &PhysicsConfig,
        label: &LabelConfig,
    ) -> Result<Self, NotComparable> {
        let collider = if label.referee.meshes {
            mjcf::Collider::Meshes
        } else {
            mjcf::Collider::Boxes
        };
        Self::with_collider(scene, physics, collider)
    }

    /// [`Referee::new`] with the blocks collided as `collider` says.
    pub fn with_collider(
        scene: &Scene,
        physics: &PhysicsConfig,
        collider: mjcf::Collider,
    ) -> Result<Self, NotComparable> {
        let sim = MjSim::new(
            &mjcf::build_with(scene, physics, collider),
            scene.blocks.len(),
        )
        .map_err(NotComparable::Model)?;
        let mut r = Referee {
            qpos: sim.qpos().to_vec(),
            qvel: sim.qvel().to_vec(),
            sim,
            corners_local: scene.blocks.iter().map(|b| corners(b.size)).collect(),
            blow_up_speed: physics.blow_up_speed_mps,
            settle_drift_m: 0.0,
            rest_m: Vec::new(),
        };
        let start: Vec<_> = (0..r.sim.blocks()).map(|k| r.corners(k)).collect();
        for _ in 0..r.steps(SETTLE_S) {
            r.sim.step();
        }
        if !r.calm() {
            return Err(NotComparable::BlowUp);
        }
        let drift = (0..r.sim.blocks())
            .map(|k| max_distance(&start[k], &r.corners(k)))
            .fold(0.0, f64::max);
        // The labeller's own tolerance for a settle: a scene that moves less is the same scene
        // in both engines, at rest where each puts it. The few that move more are leaning
        // single-block columns that Rapier's contacts hold and MuJoCo's topple under every
        // solver variant tried (docs/physics.md "Cross-checking against MuJoCo (the referee)").
        if drift > physics.settle_max_drift_m {
            return Err(NotComparable::Drifted(drift));
        }
        r.qpos = r.sim.qpos().to_vec();
        r.qvel = vec![0.0; r.qvel.len()];
        r.settle_drift_m = drift;
        Ok(r)
    }

    /// Every block's current pose (position, quaternion w x y z): after an experiment, where
    /// it left them.
    pub fn poses(&self) -> Vec<([f64; 3], [f64; 4])> {
        self.sim
            .qpos()
            .chunks_exact(7)
            .map(|q| ([q[0], q[1], q[2]], [q[3], q[4], q[5], q[6]]))
            .collect()
    }

    /// How far the referee's own settle moved the scene (m, max corner displacement).
    pub fn settle_drift_m(&self) -> f64 {
        self.settle_drift_m
    }

    fn steps(&self, seconds: f64) -> usize {
        (seconds / self.sim.timestep()).round().max(1.0) as usize
    }

    fn corners(&self, k: usize) -> [[f64; 3]; 8] {
        let (p, r) = self.sim.pose(k);
        self.corners_local[k].map(|c| {
            [
                p[0] + r[0] * c[0] + r[1] * c[1] + r[2] * c[2],
                p[1] + r[3] * c[0] + r[4] * c[1] + r[5] * c[2],
                p[2] + r[6] * c[0] + r[7] * c[1] + r[8] * c[2],
            ]
        })
    }

    fn calm(&self) -> bool {
        self.sim
            .qvel()
            .iter()
            .all(|v| v.is_finite() && v.abs() < self.blow_up_speed * 10.0)
    }

    /// The null experiment of an extraction at friction `mu`: the scene left untouched for the
    /// extraction's duration; the largest corner displacement of any block (m), `None` if it
    /// blew up. Remembered per friction.
    ///
    /// Why: Rapier-settled Jenga towers balanced on narrow supports (a layer on one crosswise
    /// block) stand in Rapier at low friction but rock and slide apart in MuJoCo with nothing
    /// pulled, under every solver variant tried (docs/physics.md "Cross-checking against MuJoCo
    /// (the referee)"). An extraction measured on a scene that moves by itself says nothing
    /// about the extraction.
    pub fn rest(&mut self, mu: f64, label: &LabelConfig) -> Option<f64> {
        if let Some((_, r)) = self.rest_m.iter().find(|(m, _)| *m == mu) {
            return *r;
        }
        let n = self.sim.blocks();
        self.sim.reset(&self.qpos, &self.qvel);
        self.sim.set_friction(mu);
        let start: Vec<_> = (0..n).map(|k| self.corners(k)).collect();
        let mut ok = true;
        for _ in 0..self.steps(label.extraction_duration_s()) {
            self.sim.step();
            if !self.calm() {
                ok = false;
                break;
            }
        }
        let r = ok.then(|| {
            (0..n)
                .map(|k| max_distance(&start[k], &self.corners(k)))
                .fold(0.0, f64::max)
        });
        self.rest_m.push((mu, r));
        r
    }

    /// Whether the untouched scene stays well within the extraction threshold at `mu` (below
    /// threshold / `label.borderline_ratio`): the referee can judge extractions at this
    /// friction.
    pub fn quiet_at(&mut self, mu: f64, label: &LabelConfig) -> bool {
        self.rest(mu, label)
            .is_some_and(|d| d < label.extraction.threshold_m / label.borderline_ratio)
    }

    /// Deletes `target` (its collisions off, held far below the table) and measures the others
    /// over `label.deletion.duration_s`, as the Rapier labeller does.
    pub fn delete(&mut self, target: usize, label: &LabelConfig) -> Option<Measure> {
        let n = self.sim.blocks();
        self.sim.reset(&self.qpos, &self.qvel);
        self.sim.set_collides(target, false);
        let others: Vec<usize> = (0..n).filter(|&k| k != target).collect();
        let start: Vec<_> = others.iter().map(|&k| self.corners(k)).collect();
        let window = self.steps(VELOCITY_WINDOW_S);
        // Centres of the others over the last `window` steps, oldest first.
        let mut history: std::collections::VecDeque<Vec<[f64; 3]>> =
            std::collections::VecDeque::with_capacity(window + 1);
        history.push_back(others.iter().map(|&k| self.sim.pose(k).0).collect());
        let mut disp = 0.0f64;
        let mut dv = 0.0f64;
        let mut ok = true;
        for _ in 0..self.steps(label.deletion.duration_s) {
            self.park(target);
            self.sim.step();
            if !self.calm() {
                ok = false;
                break;
            }
            let now: Vec<[f64; 3]> = others.iter().map(|&k| self.sim.pose(k).0).collect();
            let back = history.len() as f64 * self.sim.timestep();
            if let Some(old) = history.front().filter(|_| history.len() == window) {
                for (p, q) in now.iter().zip(old) {
                    // The start is at rest (velocities zeroed after the settle), so the
                    // change of velocity is the speed itself.
                    let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2))
                        .sqrt();
                    dv = dv.max(d / back);
                }
            }
            for (j, &k) in others.iter().enumerate() {
                disp = disp.max(max_distance(&start[j], &self.corners(k)));
            }
            history.push_back(now);
            if history.len() > window {
                history.pop_front();
            }
        }
        self.sim.set_collides(target, true);
        ok.then_some(Measure {
            max_displacement_m: disp,
            peak_dv_mps: dv,
        })
    }

    /// Keeps a deleted block out of the way: far below the table, at rest.
    fn park(&mut self, k: usize) {
        let q = self.sim.qpos_mut();
        q[7 * k..7 * k + 3].copy_from_slice(&[0.0, 0.0, -10.0]);
        self.sim.qvel_mut()[6 * k..6 * k + 6].fill(0.0);
    }

    /// The load-share rule's measurement (`LabelConfig::load_share_margin`), as the Rapier
    /// labeller's `physics::held_load_shares`: `target` held still as the `kinematic` model
    /// holds it at its start, at friction `mu`, for [`LOAD_SHARE_HOLD_S`]; then, for every block
    /// whose centre lies above the target's, the share of its support the target gives (those
    /// with none left out), averaged over the last [`SHARE_WINDOW_S`] of the hold. `None` if it
    /// blew up.
    pub fn held_load_shares(
        &mut self,
        target: usize,
        mu: f64,
        gravity: f64,
    ) -> Option<Vec<(u32, f64)>> {
        let n = self.sim.blocks();
        self.sim.reset(&self.qpos, &self.qvel);
        self.sim.set_friction(mu);
        let held: Vec<f64> = self.qpos[7 * target..7 * target + 7].to_vec();
        // As the `kinematic` extraction below: infinite mass in the contact solve, weight
        // cancelled, pose and velocity imposed before every step.
        self.sim.scale_mass(target, KINEMATIC_MASS_SCALE);
        let w = self.sim.mass(target) * gravity;
        self.sim.set_force(target, [0.0, 0.0, w]);
        let z0 = self.qpos[7 * target + 2];
        let above: Vec<usize> = (0..n)
            .filter(|&j| j != target && self.qpos[7 * j + 2] > z0)
            .collect();
        // Per block above: the summed force from the target, and from every support.
        let mut sums = vec![(0.0f64, 0.0f64); above.len()];
        let (steps, window) = (self.steps(LOAD_SHARE_HOLD_S), self.steps(SHARE_WINDOW_S));
        let mut ok = true;
        for k in 0..steps {
            self.sim.qpos_mut()[7 * target..7 * target + 7].copy_from_slice(&held);
            self.sim.qvel_mut()[6 * target..6 * target + 6].fill(0.0);
            self.sim.step();
            if !self.calm() {
                ok = false;
                break;
            }
            if k + window >= steps {
                for (s, (from, all)) in sums.iter_mut().zip(self.sim.support_forces(&above, target))
                {
                    s.0 += from;
                    s.1 += all;
                }
            }
        }
        self.sim.set_force(target, [0.0; 3]);
        self.sim.scale_mass(target, 1.0);
        ok.then(|| {
            above
                .iter()
                .zip(&sums)
                .filter(|(_, (from, all))| *from > 0.0 && *all > 0.0)
                .map(|(&j, (from, all))| (j as u32, from / all))
                .collect()
        })
    }

    /// Extracts `target` along `direction` at friction `mu` under `label.extraction`, imposing
    /// the motion by overwriting the driven coordinates before every step (an infinite-mass
    /// drive on those coordinates; the others stay dynamic).
    pub fn extract(
        &mut self,
        target: usize,
        direction: Direction,
        mu: f64,
        label: &LabelConfig,
        gravity: f64,
    ) -> Option<Measure> {
        self.extract_skewed(target, direction, (mu, mu), label, gravity)
    }

    /// [`Referee::extract`] with the target's contacts at `mu_target` and every other contact
    /// at `mu_rest` (the friction-skew check, `LabelConfig::friction_skew`).
    pub fn extract_skewed(
        &mut self,
        target: usize,
        direction: Direction,
        (mu_target, mu_rest): (f64, f64),
        label: &LabelConfig,
        gravity: f64,
    ) -> Option<Measure> {
        let n = self.sim.blocks();
        self.sim.reset(&self.qpos, &self.qvel);
        if mu_target == mu_rest {
            self.sim.set_friction(mu_rest);
        } else {
            self.sim.set_target_friction(target, mu_target, mu_rest);
        }
        let others: Vec<usize> = (0..n).filter(|&k| k != target).collect();
        let start: Vec<_> = others.iter().map(|&k| self.corners(k)).collect();
        let u = direction.unit();
        let axis = u.iter().position(|v| v.abs() > 0.5).unwrap_or(2);
        let sign = u[axis];
        let p0: [f64; 3] = {
            let q = &self.qpos[7 * target..7 * target + 3];
            [q[0], q[1], q[2]]
        };
        let q0: [f64; 4] = {
            let q = &self.qpos[7 * target + 3..7 * target + 7];
            [q[0], q[1], q[2], q[3]]
        };
        let dt = self.sim.timestep();
        let a = label.extraction.accel_mps2;
        let dist = label.extraction.distance_m;
        let model = label.extraction.model;
        let weight = self.sim.mass(target) * gravity;
        let mut floating = false;
        let mut ok = true;
        if model == ExtractionModel::Kinematic {
            // Infinite mass in the contact solve, as Rapier's kinematic body: overwriting the
            // coordinates alone leaves the target its own mass within each step, so the load
            // on it pushes it back and the friction it passes on is too small (docs/physics.md
            // "Cross-checking against MuJoCo (the referee)"). Its weight is cancelled, or the
            // heavy body would press its supports through the table.
            self.sim.scale_mass(target, KINEMATIC_MASS_SCALE);
            let w = self.sim.mass(target) * gravity;
            self.sim.set_force(target, [0.0, 0.0, w]);
        }
        for k in 0..self.steps(label.extraction_duration_s()) {
            let t = k as f64 * dt;
            let s = (0.5 * a * t * t).min(dist);
            let v = if 0.5 * a * t * t < dist { a * t } else { 0.0 };
            {
                let q = self.sim.qpos_mut();
                q[7 * target + axis] = p0[axis] + sign * s;
                if model == ExtractionModel::Kinematic {
                    q[7 * target + 3..7 * target + 7].copy_from_slice(&q0);
                    for (j, p) in p0.iter().enumerate() {
                        if j != axis {
                            q[7 * target + j] = *p;
                        }
                    }
                }
            }
            {
                let qv = self.sim.qvel_mut();
                let lin = 6 * target;
                qv[lin + axis] = sign * v;
                match model {
                    // As the Rapier gripper: spin damped at TARGET_ANGULAR_DAMPING, not locked,
                    // so loads on the target can equalise.
                    ExtractionModel::Gripper => {
                        let keep = (-crate::physics::TARGET_ANGULAR_DAMPING as f64 * dt).exp();
                        qv[lin + 3..lin + 6].iter_mut().for_each(|w| *w *= keep);
                    }
                    ExtractionModel::Kinematic => qv[lin + 3..lin + 6].fill(0.0),
                    ExtractionModel::Pull => {}
                }
                if model == ExtractionModel::Kinematic || floating {
                    for j in 0..3 {
                        if j != axis {
                            qv[lin + j] = 0.0;
                        }
                    }
                }
            }
            self.sim.step();
            if !self.calm() {
                ok = false;
                break;
            }
            if model == ExtractionModel::Gripper && !floating && k > 0 && !self.sim.touching(target)
            {
                // As the Rapier gripper: once free of everything its weight is cancelled.
                floating = true;
                self.sim.set_force(target, [0.0, 0.0, weight]);
            }
        }
        self.sim.set_force(target, [0.0; 3]);
        self.sim.scale_mass(target, 1.0);
        let disp = others
            .iter()
            .enumerate()
            .map(|(j, &k)| max_distance(&start[j], &self.corners(k)))
            .fold(0.0, f64::max);
        ok.then_some(Measure {
            max_displacement_m: disp,
            peak_dv_mps: 0.0,
        })
    }
}

/// The engine named in cross-check records.
pub fn engine() -> String {
    format!("mujoco {}", mj::version())
}

/// Cross-checks every scenario of a labelled scene in MuJoCo: fills `cross_check` and marks a
/// label borderline where the engines disagree. A scene the referee cannot reproduce (its own
/// settle moves it, or it blows up) is left without cross-check records.
pub fn cross_check_outcome(
    outcome: SceneOutcome,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> SceneOutcome {
    let SceneOutcome::Labelled {
        scene,
        settle_steps,
        mut scenarios,
    } = outcome
    else {
        return outcome;
    };
    match Referee::for_label(&scene, physics, label) {
        Ok(mut referee) => {
            let engine = engine();
            for s in &mut scenarios {
                if let Some(c) = check_scenario(&mut referee, s, physics, label, &engine) {
                    apply(s, c, label);
                }
            }
        }
        Err(why) => {
            tracing::debug!(
                scene = scene.id.0,
                ?why,
                "referee cannot reproduce the scene"
            );
        }
    }
    SceneOutcome::Labelled {
        scene,
        settle_steps,
        scenarios,
    }
}

/// The referee's verdicts for one scenario; `None` when an experiment blew up.
pub fn check_scenario(
    referee: &mut Referee,
    s: &ScenarioLabel,
    physics: &PhysicsConfig,
    label: &LabelConfig,
    engine: &str,
) -> Option<CrossCheck> {
    let target = s.target as usize;
    let del = referee.delete(target, label)?;
    let stable = del.deletion_stable(label);
    let mut directions = Vec::new();
    // The load-share rule's shares per friction, measured once (they do not depend on the
    // direction).
    let mut top_shares: Vec<(Friction, f64)> = Vec::new();
    if let Some(skill) = &s.skill {
        for d in &skill.directions {
            for o in &d.outcomes {
                if !referee.quiet_at(o.mu, label) {
                    // Not comparable at this friction: the referee's scene moves by itself.
                    continue;
                }
                let m = referee.extract(target, d.direction, o.mu, label, physics.gravity_mps2)?;
                // As the thesis defines the label: by the other blocks' displacement.
                let mut safe = m.max_displacement_m <= label.extraction.threshold_m;
                // The labeller's rule on the referee's own shares (sideways only): measured and
                // reported where the labeller judges by it, and part of the verdict only under
                // `cross_check_rule` (before generator version 7), since otherwise agreement
                // would be the rule agreeing with itself.
                let load_share = match label.load_share_cut() {
                    Some(cut) if d.direction != Direction::Up => {
                        let cached = top_shares.iter().find(|(f, _)| *f == o.friction);
                        let top = match cached {
                            Some(&(_, top)) => top,
                            None => {
                                let held =
                                    referee.held_load_shares(target, o.mu, physics.gravity_mps2)?;
                                let top = held.iter().map(|(_, s)| *s).fold(0.0, f64::max);
                                top_shares.push((o.friction, top));
                                top
                            }
                        };
                        if label.referee.rule {
                            safe &= top < cut;
                        }
                        Some(top)
                    }
                    _ => None,
                };
                let mut skewed = Vec::with_capacity(2);
                for pair in label.skewed_frictions(o.mu) {
                    let g = physics.gravity_mps2;
                    let s = referee.extract_skewed(target, d.direction, pair, label, g)?;
                    skewed.push(s.max_displacement_m);
                }
                directions.push(CrossCheckOutcome {
                    direction: d.direction,
                    friction: o.friction,
                    safe,
                    max_displacement_m: m.max_displacement_m,
                    agrees: safe == o.safe,
                    skewed_displacement_m: <[f64; 2]>::try_from(skewed).ok(),
                    load_share,
                });
            }
        }
    }
    Some(CrossCheck {
        engine: engine.to_string(),
        agnostic_stable: stable,
        agnostic_max_displacement_m: del.max_displacement_m,
        agnostic_agrees: stable == s.agnostic.stable,
        directions,
    })
}

/// Records a cross-check in its scenario: a disagreement, or a referee verdict the
/// friction-skew check flips, makes the label borderline.
pub fn apply(s: &mut ScenarioLabel, c: CrossCheck, label: &LabelConfig) {
    if !c.agnostic_agrees {
        s.agnostic.borderline = true;
    }
    if let Some(skill) = &mut s.skill {
        for d in &mut skill.directions {
            for o in &mut d.outcomes {
                let threshold = label.extraction.threshold_m;
                if c.directions.iter().any(|r| {
                    r.direction == d.direction
                        && r.friction == o.friction
                        && (!r.agrees || !r.skew_robust(threshold))
                }) {
                    o.borderline = true;
                }
            }
        }
    }
    s.cross_check = Some(c);
}
