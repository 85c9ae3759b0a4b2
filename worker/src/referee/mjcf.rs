//! Scene → MJCF for the referee: free boxes on a fixed table, with the referee's own contact
//! settings (each with the measurement behind it).

use std::fmt::Write;

use farm_schemas::Scene;

use farm_plan::config::PhysicsConfig;

/// Time step (s). Measured with `examples/referee_tune.rs` on a full 8-layer Jenga tower (24
/// blocks, Xeon @ 2.00GHz): 4 ms with the contact settings below holds every block within
/// 0.07 mm of its built centre after 1 s at 1.6 ms per step; 2 ms with `solref` 0.004 holds it
/// within 0.02 mm but costs twice the steps for the same simulated time.
pub const TIMESTEP_S: f64 = 0.004;

/// Contact time constant and damping ratio (`solref`): twice the time step, the stiffest MuJoCo
/// recommends, critically damped. MuJoCo's default 0.02 s is softer: the same tower sinks
/// 0.45 mm in 1 s at a 2 ms step.
pub const SOLREF: &str = "0.008 1";

/// Solver settings: Newton (MuJoCo's default) with at most 20 iterations, and elliptic friction
/// cones. Measured on the same tower: PGS 11×, CG 4× slower per step; the elliptic cone drifts
/// 0.46 mm in 1 s (the pyramidal 0.07 mm, `impratio` 10 on the elliptic one 2.4 mm).
///
/// Why elliptic (generator version 4, docs/physics.md "The referee's friction cone"): with
/// MuJoCo's default pyramidal cone each contact's normal force is carried by the pyramid's edges,
/// coupled to friction, and how a load resting on three supports splits among them then depends
/// on µ — a held Jenga target's share of the block resting on it read a median 0.04 / 0.36 / 0.13
/// at µ 0.2 / 0.5 / 0.8 on the thesis-preset cut (Rapier 0.41 at each; in statics it should not
/// depend on µ at all). With the elliptic cone it reads 0.37 at every µ, and the referee's
/// Jenga directional verdicts agree with the labeller's on 96 % outside the band instead of 90 %.
pub const SOLVER: &str = r#"solver="Newton" iterations="20" cone="elliptic""#;

/// Builds the referee model of `scene` (settled poses). Geom 0 is the table; block `k` is body
/// `k + 1` with a free joint and geom `k + 1`.
pub fn build(scene: &Scene, physics: &PhysicsConfig) -> String {
    let mut x = String::with_capacity(2048);
    let half = physics.table_half_extent_m;
    let mu = physics.default_friction;
    let _ = write!(
        x,
        r#"<mujoco model="farm-referee">
  <option timestep="{TIMESTEP_S}" gravity="0 0 {g}" integrator="implicitfast" {SOLVER}/>
  <default><geom condim="3" solref="{SOLREF}"/></default>
  <worldbody>
    <geom name="table" type="box" size="{half} {half} 0.05" pos="0 0 -0.05" friction="{mu} 0.005 0.0001"/>
"#,
        g = -physics.gravity_mps2,
    );
    for (k, b) in scene.blocks.iter().enumerate() {
        let [sx, sy, sz] = b.size;
        let [px, py, pz] = b.position;
        let [qw, qx, qy, qz] = b.quaternion;
        let f = b.friction.unwrap_or(mu);
        let _ = writeln!(
            x,
            r#"    <body name="b{k}" pos="{px} {py} {pz}" quat="{qw} {qx} {qy} {qz}"><freejoint/><geom type="box" size="{} {} {}" mass="{}" friction="{f} 0.005 0.0001"/></body>"#,
            sx / 2.0,
            sy / 2.0,
            sz / 2.0,
            b.mass_kg(),
        );
    }
    x.push_str("  </worldbody>\n</mujoco>\n");
    x
}
