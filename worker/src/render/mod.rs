//! Rendering in MuJoCo (thesis §4.1.2 "Generating images", design §5): RGB per scenario under
//! domain randomisation, and per scene and view one segmentation pass that gives instance ids
//! and metric depth. OSMesa on CPU, EGL on GPU nodes.

pub mod cameras;
pub mod gl;
mod mj;
pub mod mjcf;
pub mod randomize;
pub use farm_report::sheet;

use farm_schemas::Scene;

pub use cameras::{CameraPose, Intrinsics};
use farm_plan::render_config::RenderConfig;
pub use randomize::Randomization;

use farm_schemas::rng::{Purpose, Stream};

use crate::error::{Result, WorkerError};

/// What one view of a scene shows regardless of randomisation.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewGeometry {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// The camera.
    pub camera: CameraPose,
    /// Its intrinsics.
    pub intrinsics: Intrinsics,
    /// Instance segmentation, row-major from the top: 0 = background/table, k + 1 = block k.
    pub segmentation: Vec<u8>,
    /// Depth along the optical axis (m), row-major from the top.
    pub depth: Vec<f32>,
}

/// One scenario's RGB images, one per view.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioImages {
    /// The randomisation used.
    pub randomization: Randomization,
    /// RGB8 images, row-major from the top, one per view.
    pub rgb: Vec<Vec<u8>>,
}

/// A GL context on this thread plus the settings; renders any number of scenes.
pub struct Renderer {
    cfg: RenderConfig,
    _gl: gl::GlContext,
}

impl Renderer {
    /// Validates `cfg` and starts the backend on this thread.
    pub fn new(cfg: RenderConfig) -> Result<Self> {
        cfg.validate()?;
        let gl = gl::GlContext::new(cfg.backend, cfg.width, cfg.height)?;
        Ok(Renderer { cfg, _gl: gl })
    }

    /// The settings.
    pub fn config(&self) -> &RenderConfig {
        &self.cfg
    }

    /// Builds `scene` in MuJoCo and renders its segmentation and depth from every view.
    pub fn scene(&self, seed: u64, scene: &Scene) -> Result<SceneRender<'_>> {
        if scene.blocks.len() > 254 {
            return Err(WorkerError::RenderModel(format!(
                "{} blocks: instance masks hold at most 254",
                scene.blocks.len()
            )));
        }
        let cfg = &self.cfg;
        let views = cfg.views_for(scene.key.kind);
        let mut jitter = (cfg.camera_jitter_m > 0.0)
            .then(|| Stream::for_scene_with(seed, scene.key, Purpose::CameraJitter as u64, &[]));
        let cams = cameras::rig(scene, views, cfg, jitter.as_mut());
        let xml = mjcf::build(scene, &cams, cfg, cfg.msaa_samples);
        let mut mj = mj::MjScene::new(&xml, cfg.width, cfg.height, cfg.msaa_samples)?;
        let views_out = geometry(&mut mj, &cams, cfg, seed, scene);
        Ok(SceneRender {
            mj,
            cfg: cfg.clone(),
            seed,
            scene: scene.clone(),
            views: views_out,
            shadows: cfg.shadows,
            _r: std::marker::PhantomData,
        })
    }
}

/// Renders segmentation and depth from every camera of a compiled scene.
fn geometry(
    mj: &mut mj::MjScene,
    cams: &[CameraPose],
    cfg: &RenderConfig,
    seed: u64,
    scene: &Scene,
) -> Vec<ViewGeometry> {
    let (near, far) = mj.clip_planes();
    let mut views_out = Vec::with_capacity(cams.len());
    for (v, cam) in cams.iter().enumerate() {
        let (ids, raw) = mj.render_ids(v);
        let segmentation = ids
            .iter()
            .map(|&g| {
                let k = g - mjcf::FIRST_BLOCK_GEOM as i32;
                if g >= 0 && k >= 0 && (k as usize) < scene.blocks.len() {
                    (k + 1) as u8
                } else {
                    0
                }
            })
            .collect();
        let mut noise = (cfg.depth_noise_m > 0.0).then(|| {
            Stream::for_scene_with(seed, scene.key, Purpose::DepthNoise as u64, &[v as u64])
        });
        let depth = raw
            .iter()
            .map(|&z| {
                let d = linear_depth(f64::from(z), near, far);
                let n = noise
                    .as_mut()
                    .map_or(0.0, |s| s.normal() * cfg.depth_noise_m);
                (d + n) as f32
            })
            .collect();
        views_out.push(ViewGeometry {
            width: cfg.width,
            height: cfg.height,
            camera: cam.clone(),
            intrinsics: cam.intrinsics(cfg.width, cfg.height),
            segmentation,
            depth,
        });
    }
    views_out
}

/// Converts a depth-buffer value in [0, 1] to distance along the optical axis (m), for
/// MuJoCo's perspective projection with clip planes `near`, `far`.
pub fn linear_depth(z: f64, near: f64, far: f64) -> f64 {
    near / (1.0 - z * (1.0 - near / far))
}

/// One scene built in MuJoCo, with its per-view geometry; renders scenarios.
pub struct SceneRender<'r> {
    mj: mj::MjScene,
    cfg: RenderConfig,
    seed: u64,
    scene: Scene,
    /// Per-view camera, segmentation and depth.
    pub views: Vec<ViewGeometry>,
    shadows: bool,
    #[allow(dead_code)]
    _r: std::marker::PhantomData<&'r Renderer>,
}

impl SceneRender<'_> {
    /// Renders scenario `target` from every view under its randomisation.
    pub fn scenario(&mut self, target: u32) -> ScenarioImages {
        let randomization =
            Randomization::draw(self.seed, self.scene.key, target, self.scene.blocks.len());
        self.render_with(randomization)
    }

    /// Renders every view under an explicit randomisation.
    pub fn render_with(&mut self, randomization: Randomization) -> ScenarioImages {
        randomization.apply(&mut self.mj);
        let rgb = (0..self.views.len())
            .map(|v| self.mj.render_rgb(v, self.shadows))
            .collect();
        ScenarioImages { randomization, rgb }
    }

    /// Renders segmentation and depth again with the model as it is now (after a scenario's
    /// randomisation): the same as `views` unless randomisation leaked into geometry.
    pub fn render_geometry(&mut self) -> Vec<ViewGeometry> {
        let cams: Vec<CameraPose> = self.views.iter().map(|v| v.camera.clone()).collect();
        geometry(&mut self.mj, &cams, &self.cfg, self.seed, &self.scene)
    }

    /// Benchmark helper: applies scenario `target`'s randomisation without rendering.
    pub fn randomize_only(&mut self, target: u32) {
        Randomization::draw(self.seed, self.scene.key, target, self.scene.blocks.len())
            .apply(&mut self.mj);
    }

    /// Benchmark helper: `n` bare render + read-back calls of the RGB pass from view 0.
    pub fn bare_rgb_loop(&mut self, n: usize) {
        self.mj.bare_rgb_loop(0, self.shadows, n);
    }

    /// Benchmark helper: one RGB frame from `view` with the current randomisation.
    pub fn rgb_frame(&mut self, view: usize) -> Vec<u8> {
        self.mj.render_rgb(view, self.shadows)
    }

    /// Distance along a ray to the first geom, and the geom (for tests against depth).
    pub fn ray(&self, from: [f64; 3], dir: [f64; 3]) -> Option<(f64, i32)> {
        self.mj.ray(from, dir)
    }

    /// The scene rendered.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
}

pub use farm_report::sheet::{effect_mask, target_mask};
