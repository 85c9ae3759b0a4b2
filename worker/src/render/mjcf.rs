//! Scene → MJCF: the table (textured), the blocks as static geoms, lights and the camera rig.

use std::fmt::Write;

use farm_schemas::Scene;

use super::cameras::CameraPose;
use super::RenderConfig;

/// Half side of the rendered table top (m): covers every camera's field of view at the default
/// rig, so no background shows behind the scene.
pub const TABLE_HALF_M: f64 = 1.0;
/// Side of the procedural table texture (texels).
pub const TEXTURE_SIZE: usize = 128;
/// Lights in the model; randomisation switches 1..=LIGHTS of them on.
pub const LIGHTS: usize = 3;

/// Geom ids: the table is geom 0, block k is geom k + 1.
pub const FIRST_BLOCK_GEOM: usize = 1;

/// Builds the MJCF text for `scene` seen by `cameras`.
pub fn build(scene: &Scene, cameras: &[CameraPose], cfg: &RenderConfig, msaa: u32) -> String {
    let mut x = String::with_capacity(4096);
    let _ = write!(
        x,
        r#"<mujoco model="farm">
  <visual>
    <global offwidth="{w}" offheight="{h}"/>
    <quality shadowsize="{shadow}" offsamples="{msaa}"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.2 0.2 0.2" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <statistic extent="1" center="0 0 0"/>
  <asset>
    <texture name="table" type="2d" builtin="flat" width="{t}" height="{t}" rgb1="0.6 0.5 0.4" rgb2="0.6 0.5 0.4"/>
    <material name="table" texture="table" texrepeat="8 8" specular="0.1" shininess="0.2"/>
  </asset>
  <worldbody>
    <geom name="table" type="box" size="{th} {th} 0.01" pos="0 0 -0.01" material="table"/>
"#,
        w = cfg.width,
        h = cfg.height,
        shadow = cfg.shadow_size,
        t = TEXTURE_SIZE,
        th = TABLE_HALF_M,
    );
    for (k, b) in scene.blocks.iter().enumerate() {
        let [sx, sy, sz] = b.size;
        let [px, py, pz] = b.position;
        let [qw, qx, qy, qz] = b.quaternion;
        let _ = writeln!(
            x,
            r#"    <geom name="block{k}" type="box" size="{} {} {}" pos="{px} {py} {pz}" quat="{qw} {qx} {qy} {qz}" rgba="0.8 0.2 0.2 1"/>"#,
            sx / 2.0,
            sy / 2.0,
            sz / 2.0
        );
    }
    for l in 0..LIGHTS {
        let _ = writeln!(
            x,
            r#"    <light name="light{l}" pos="0 0 1.5" dir="0 0 -1" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1" castshadow="{}"/>"#,
            if l == 0 { "true" } else { "false" }
        );
    }
    for (k, c) in cameras.iter().enumerate() {
        let [px, py, pz] = c.position;
        let [rx, ry, rz] = c.right;
        let [ux, uy, uz] = c.up;
        let _ = writeln!(
            x,
            r#"    <camera name="cam{k}" pos="{px} {py} {pz}" xyaxes="{rx} {ry} {rz} {ux} {uy} {uz}" fovy="{}"/>"#,
            c.fovy_deg
        );
    }
    x.push_str("  </worldbody>\n</mujoco>\n");
    x
}
