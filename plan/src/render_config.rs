//! Renderer settings as a job states them: the camera rig, image size, backend name. The
//! renderer itself (MuJoCo, GL contexts) is `farm_worker::render`.

use serde::{Deserialize, Serialize};

use farm_schemas::SceneKind;

use crate::error::{PlanError, Result};

/// Which OpenGL implementation renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// Mesa's off-screen software rasteriser (llvmpipe).
    #[default]
    Osmesa,
    /// EGL without a window system: Mesa surfaceless, or a GPU driver's EGL.
    Egl,
}

impl Backend {
    /// Parses a backend name; the error lists the known ones.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "osmesa" => Ok(Backend::Osmesa),
            "egl" => Ok(Backend::Egl),
            other => Err(PlanError::config(
                "render.backend",
                format!("unknown backend `{other}`; expected osmesa or egl"),
            )),
        }
    }

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Osmesa => "osmesa",
            Backend::Egl => "egl",
        }
    }
}

/// Camera rig and image settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// OpenGL implementation.
    pub backend: Backend,
    /// Image width (px); 224 as in the thesis.
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Views per scene; `None` = 5, or 3 for Jenga (thesis §4.1.2).
    pub views: Option<u32>,
    /// Camera distance from the scene centre (m).
    pub radius_m: f64,
    /// Camera elevation above the table plane (degrees).
    pub elevation_deg: f64,
    /// Azimuth range the views are spread over, centred on −y (degrees).
    pub azimuth_span_deg: f64,
    /// Vertical field of view (degrees).
    pub fovy_deg: f64,
    /// Shadow map size (texels). Shadows dominate the render cost on llvmpipe; 512 still shows
    /// them at a fraction of the larger maps' cost (docs/benchmarks.md "Rendering").
    pub shadow_size: u32,
    /// Draw shadows in the RGB pass.
    pub shadows: bool,
    /// MSAA samples of the RGB pass (the segmentation pass never multisamples). Off by default:
    /// it costs frame rate on llvmpipe for smoother edges only (docs/benchmarks.md "Rendering").
    pub msaa_samples: u32,
    /// σ of per-scene camera position jitter (m); 0 = off.
    pub camera_jitter_m: f64,
    /// σ of Gaussian depth noise (m) added to stored depth; 0 = off.
    pub depth_noise_m: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            backend: Backend::Osmesa,
            width: 224,
            height: 224,
            views: None,
            radius_m: 0.32,
            elevation_deg: 35.0,
            azimuth_span_deg: 100.0,
            fovy_deg: 45.0,
            shadow_size: 512,
            shadows: true,
            msaa_samples: 0,
            camera_jitter_m: 0.0,
            depth_noise_m: 0.0,
        }
    }
}

/// Largest accepted image side (px): MuJoCo's off-screen buffer is sized from the model, and
/// llvmpipe's maximum texture size is 16384.
pub const MAX_IMAGE_SIDE: u32 = 4096;

impl RenderConfig {
    /// Views for a scene of this kind.
    pub fn views_for(&self, kind: SceneKind) -> u32 {
        self.views
            .unwrap_or(if kind == SceneKind::Jenga { 3 } else { 5 })
    }

    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, message: String| {
            Err(PlanError::Config {
                field: format!("render.{field}"),
                message,
            })
        };
        for (field, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_IMAGE_SIDE {
                return bad(field, format!("expected 1..={MAX_IMAGE_SIDE} px, got {v}"));
            }
        }
        if let Some(v) = self.views {
            if v == 0 || v > 32 {
                return bad("views", format!("expected 1..=32 views, got {v}"));
            }
        }
        if !(self.radius_m.is_finite() && self.radius_m > 0.05) {
            return bad(
                "radius_m",
                format!("expected > 0.05 m, got {}", self.radius_m),
            );
        }
        if !(self.elevation_deg.is_finite() && (0.0..=89.0).contains(&self.elevation_deg)) {
            return bad(
                "elevation_deg",
                format!("expected 0..=89, got {}", self.elevation_deg),
            );
        }
        if !(self.azimuth_span_deg.is_finite() && (0.0..=180.0).contains(&self.azimuth_span_deg)) {
            return bad(
                "azimuth_span_deg",
                format!(
                    "expected 0..=180 (cameras stay on the −y side), got {}",
                    self.azimuth_span_deg
                ),
            );
        }
        if !(self.fovy_deg.is_finite() && (5.0..=120.0).contains(&self.fovy_deg)) {
            return bad(
                "fovy_deg",
                format!("expected 5..=120, got {}", self.fovy_deg),
            );
        }
        if !(64..=8192).contains(&self.shadow_size) {
            return bad(
                "shadow_size",
                format!("expected 64..=8192, got {}", self.shadow_size),
            );
        }
        if self.msaa_samples > 16 {
            return bad(
                "msaa_samples",
                format!("expected 0..=16, got {}", self.msaa_samples),
            );
        }
        if !(self.camera_jitter_m.is_finite() && (0.0..=0.05).contains(&self.camera_jitter_m)) {
            return bad("camera_jitter_m", "expected 0..=0.05 m".into());
        }
        if !(self.depth_noise_m.is_finite() && (0.0..=0.05).contains(&self.depth_noise_m)) {
            return bad("depth_noise_m", "expected 0..=0.05 m".into());
        }
        Ok(())
    }
}
