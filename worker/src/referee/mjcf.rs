//! Scene → MJCF for the referee: free boxes on a fixed table, with the referee's own contact
//! settings (each with a pointer to the measurement behind it).

use std::fmt::Write;

use farm_schemas::Scene;

use farm_plan::config::PhysicsConfig;

/// Time step (s), defined with the labeller's other facts, which the admission cost reads too.
pub use farm_plan::config::REFEREE_TIMESTEP_S as TIMESTEP_S;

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

/// How the referee's blocks collide.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Collider {
    /// MuJoCo's box primitive and its dedicated box-box routine: the referee before generator
    /// version 7. On two crossing boxes its contact points do not hold a Rapier-settled Jenga
    /// tower: towers standing on one block topple with nothing pulled, most at µ 0.2
    /// (docs/physics.md "The referee's blocks as convex meshes").
    Boxes,
    /// Each block a convex mesh of its eight corners, collided by MuJoCo's general convex
    /// routine: the same towers stand (the default since generator version 7).
    Meshes,
}

/// Builds the referee model of `scene` (settled poses) with the default [`Collider::Meshes`].
/// Geom 0 is the table; block `k` is body `k + 1` with a free joint and geom `k + 1`.
pub fn build(scene: &Scene, physics: &PhysicsConfig) -> String {
    build_with(scene, physics, Collider::Meshes)
}

/// [`build`] with the blocks collided as `collider` says.
pub fn build_with(scene: &Scene, physics: &PhysicsConfig, collider: Collider) -> String {
    let mut x = String::with_capacity(2048);
    let half = physics.table_half_extent_m;
    let mu = physics.default_friction;
    let _ = write!(
        x,
        r#"<mujoco model="farm-referee">
  <option timestep="{TIMESTEP_S}" gravity="0 0 {g}" integrator="implicitfast" {SOLVER}/>
  <default><geom condim="3" solref="{SOLREF}"/></default>
"#,
        g = -physics.gravity_mps2,
    );
    if collider == Collider::Meshes {
        x.push_str("  <asset>\n");
        for (k, b) in scene.blocks.iter().enumerate() {
            let h = b.size.map(|v| v / 2.0);
            let _ = write!(x, r#"    <mesh name="m{k}" vertex=""#);
            for i in 0..8 {
                let c = |a: usize| if i & (1 << a) == 0 { -h[a] } else { h[a] };
                let sep = if i == 0 { "" } else { " " };
                let _ = write!(x, "{sep}{} {} {}", c(0), c(1), c(2));
            }
            x.push_str("\"/>\n");
        }
        x.push_str("  </asset>\n");
    }
    let _ = write!(
        x,
        r#"  <worldbody>
    <geom name="table" type="box" size="{half} {half} 0.05" pos="0 0 -0.05" friction="{mu} 0.005 0.0001"/>
"#,
    );
    for (k, b) in scene.blocks.iter().enumerate() {
        let [sx, sy, sz] = b.size;
        let [px, py, pz] = b.position;
        let [qw, qx, qy, qz] = b.quaternion;
        let f = b.friction.unwrap_or(mu);
        let shape = match collider {
            Collider::Boxes => format!(
                r#"type="box" size="{} {} {}""#,
                sx / 2.0,
                sy / 2.0,
                sz / 2.0
            ),
            Collider::Meshes => format!(r#"type="mesh" mesh="m{k}""#),
        };
        let _ = writeln!(
            x,
            r#"    <body name="b{k}" pos="{px} {py} {pz}" quat="{qw} {qx} {qy} {qz}"><freejoint/><geom {shape} mass="{}" friction="{f} 0.005 0.0001"/></body>"#,
            b.mass_kg(),
        );
    }
    x.push_str("  </worldbody>\n</mujoco>\n");
    x
}
