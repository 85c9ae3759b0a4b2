//! The camera rig: K views evenly spaced on the −y side of the table, looking at the scene.

use serde::{Deserialize, Serialize};

use farm_schemas::Scene;

use super::RenderConfig;
use farm_schemas::rng::Stream;

/// One camera: pose in the world and pinhole intrinsics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraPose {
    /// Optical centre (m).
    pub position: [f64; 3],
    /// Image right (+x of the camera frame).
    pub right: [f64; 3],
    /// Image up (+y of the camera frame); the camera looks along −z = right × up reversed.
    pub up: [f64; 3],
    /// Unit viewing direction.
    pub forward: [f64; 3],
    /// Vertical field of view (degrees).
    pub fovy_deg: f64,
}

/// Pinhole intrinsics in pixels (origin top-left, x right, y down).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

impl CameraPose {
    /// Intrinsics for an image of `width` × `height` (square pixels, vertical fov).
    pub fn intrinsics(&self, width: u32, height: u32) -> Intrinsics {
        let f = f64::from(height) / 2.0 / (self.fovy_deg.to_radians() / 2.0).tan();
        Intrinsics {
            fx: f,
            fy: f,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
        }
    }

    /// Row-major 4×4 world-from-camera transform (OpenGL camera frame: x right, y up, looking −z).
    pub fn world_from_camera(&self) -> [f64; 16] {
        let (r, u, f, p) = (self.right, self.up, self.forward, self.position);
        [
            r[0], u[0], -f[0], p[0], //
            r[1], u[1], -f[1], p[1], //
            r[2], u[2], -f[2], p[2], //
            0.0, 0.0, 0.0, 1.0,
        ]
    }
}

fn normalize(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Centre of the blocks' bounding box, the point every camera looks at.
pub fn look_at(scene: &Scene) -> [f64; 3] {
    if scene.blocks.is_empty() {
        return [0.0; 3];
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for b in &scene.blocks {
        let r = 0.5 * (b.size[0].powi(2) + b.size[1].powi(2) + b.size[2].powi(2)).sqrt();
        for i in 0..3 {
            lo[i] = lo[i].min(b.position[i] - r);
            hi[i] = hi[i].max(b.position[i] + r);
        }
    }
    [
        (lo[0] + hi[0]) / 2.0,
        (lo[1] + hi[1]) / 2.0,
        ((lo[2] + hi[2]) / 2.0).max(0.0),
    ]
}

/// The rig for a scene: `views` cameras at azimuths evenly spread over the configured span
/// around −y, all at the same radius and elevation. `jitter` (if any) perturbs each camera's
/// position per scene.
pub fn rig(
    scene: &Scene,
    views: u32,
    cfg: &RenderConfig,
    jitter: Option<&mut Stream>,
) -> Vec<CameraPose> {
    let target = look_at(scene);
    let mut jitter = jitter;
    (0..views)
        .map(|k| {
            let t = if views == 1 {
                0.5
            } else {
                f64::from(k) / f64::from(views - 1)
            };
            let az = (t - 0.5) * cfg.azimuth_span_deg.to_radians();
            let el = cfg.elevation_deg.to_radians();
            let mut pos = [
                target[0] + cfg.radius_m * el.cos() * az.sin(),
                target[1] - cfg.radius_m * el.cos() * az.cos(),
                target[2] + cfg.radius_m * el.sin(),
            ];
            if let Some(s) = jitter.as_deref_mut() {
                for p in &mut pos {
                    *p += s.normal() * cfg.camera_jitter_m;
                }
            }
            let forward = normalize([target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]]);
            let right = normalize(cross(forward, [0.0, 0.0, 1.0]));
            let up = cross(right, forward);
            CameraPose {
                position: pos,
                right,
                up,
                forward,
                fovy_deg: cfg.fovy_deg,
            }
        })
        .collect()
}
