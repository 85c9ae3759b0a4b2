//! Scene → MJCF for the referee: free boxes on a fixed table, with the referee's own contact
//! settings (each with a pointer to the measurement behind it).

use std::fmt::Write;

use farm_schemas::Scene;

use farm_plan::config::PhysicsConfig;

/// Time step (s): with the contact settings below a full Jenga tower stays far inside the
/// label thresholds; half the step holds it a little better at twice the steps per simulated
/// second (docs/physics.md "Cross-checking against MuJoCo (the referee)").
pub const TIMESTEP_S: f64 = 0.004;

/// Contact time constant and damping ratio (`solref`): twice the time step, the stiffest MuJoCo
/// recommends, critically damped; MuJoCo's default is softer and lets the tower sink
/// (docs/physics.md "Cross-checking against MuJoCo (the referee)").
pub const SOLREF: &str = "0.008 1";

/// Solver settings: Newton (MuJoCo's default) with at most 20 iterations, and elliptic friction
/// cones. Newton because PGS and CG are several times slower per step on a full tower
/// (docs/physics.md "Cross-checking against MuJoCo (the referee)").
///
/// Why elliptic (generator version 4): with MuJoCo's default pyramidal cone each contact's
/// normal force is carried by the pyramid's edges, coupled to friction, so how a load resting on
/// three supports splits among them depends on µ, which in statics it does not. The elliptic
/// cone's split does not, and the referee agrees with the labeller more often under it
/// (docs/physics.md "The referee's friction cone, and the rule in both engines").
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
