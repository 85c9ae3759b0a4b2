//! The render benchmark behind `farm bench render`: frames per second of each pass, measured in
//! the same run as the bare `mjr_render` + `mjr_readPixels` loop at the same settings.

use std::time::Instant;

use serde::Serialize;

use farm_schemas::{Scene, SceneId, SceneKey, SceneKind};

use farm_plan::render_config::RenderConfig;
use farm_worker::render::Renderer;

use crate::error::Result;
use farm_schemas::rng::Stream;
use farm_worker::scenes::jenga;

/// Render benchmark results.
#[derive(Debug, Clone, Serialize)]
pub struct RenderBench {
    /// Backend measured.
    pub backend: String,
    /// Image side (px).
    pub size: u32,
    /// Shadow map size.
    pub shadow_size: u32,
    /// Views per scenario.
    pub views: u32,
    /// Bare loop: mjr_render + mjr_readPixels, RGB pass (frames/s).
    pub bare_rgb_fps: f64,
    /// Our RGB frame: scene update, render, read-back, row flip (frames/s).
    pub rgb_fps: f64,
    /// Overhead of our frame over the bare loop (%, median of per-round ratios).
    pub rgb_overhead_pct: f64,
    /// Segmentation + depth pass (frames/s).
    pub segmentation_fps: f64,
    /// One scenario: randomise, then an RGB frame per view (ms).
    pub scenario_ms: f64,
    /// Building a scene in MuJoCo and its segmentation + depth for every view (ms).
    pub scene_setup_ms: f64,
    /// Applying one scenario's randomisation (ms), part of `scenario_ms`.
    pub randomize_ms: f64,
    /// Scenarios per scene used to amortise the setup.
    pub scenarios_per_scene: usize,
    /// Scenario time with the scene setup amortised over its scenarios (ms).
    pub scenario_amortised_ms: f64,
}

impl RenderBench {
    /// Human-readable table.
    pub fn table(&self) -> String {
        format!(
            "backend {} · {}×{} · shadows {} · {} views\n\
             bare mjr_render+readPixels (RGB)  {:>8.1} frames/s\n\
             farm RGB frame                    {:>8.1} frames/s  ({:+.1} % vs bare)\n\
             segmentation + depth pass         {:>8.1} frames/s\n\
             scene setup (model + seg/depth)   {:>8.1} ms\n\
             randomisation (texture, lights)   {:>8.2} ms\n\
             scenario ({} views, randomised)    {:>8.1} ms  ({:.1} ms with setup amortised over {} scenarios)\n",
            self.backend, self.size, self.size, self.shadow_size, self.views,
            self.bare_rgb_fps, self.rgb_fps, self.rgb_overhead_pct, self.segmentation_fps,
            self.scene_setup_ms, self.randomize_ms, self.views, self.scenario_ms, self.scenario_amortised_ms,
            self.scenarios_per_scene,
        )
    }
}

/// Runs the benchmark on a 7-layer Jenga-like tower rendered from `views` cameras.
pub fn render(cfg: RenderConfig, frames: usize) -> Result<RenderBench> {
    let renderer = Renderer::new(cfg.clone())?;
    let blocks = jenga::build(
        &[0b111, 0b101, 0b111, 0b011, 0b111, 0b110, 0b111],
        0,
        0.0,
        &mut Stream::from_words(&[3]),
    );
    let n_blocks = blocks.len();
    // Clutter kind so the default rig has 5 views, the expensive case of the target.
    let scene = Scene {
        id: SceneId(0),
        key: SceneKey {
            kind: SceneKind::Clutter,
            param: n_blocks as u32,
            ordinal: 0,
        },
        name: None,
        blocks,
    };
    let views = cfg.views_for(scene.key.kind);
    let t = Instant::now();
    let reps = 5;
    for _ in 0..reps {
        std::hint::black_box(renderer.scene(0, &scene)?);
    }
    let scene_setup_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
    let mut sr = renderer.scene(0, &scene)?;
    let _ = sr.scenario(0); // warm-up: shader compilation, texture upload

    // Bare loop and our frames in alternating rounds; the overhead is the median of the
    // per-round ratios, so machine noise between rounds cancels.
    let rounds = 7;
    let per = (frames / rounds).max(5);
    let (mut bare, mut ours, mut ratios) = (0.0, 0.0, Vec::with_capacity(rounds));
    for _ in 0..rounds {
        let t = Instant::now();
        sr.bare_rgb_loop(per);
        let b = t.elapsed().as_secs_f64();
        let t = Instant::now();
        for k in 0..per {
            std::hint::black_box(sr.rgb_frame(k % views as usize));
        }
        let o = t.elapsed().as_secs_f64();
        bare += b;
        ours += o;
        ratios.push(o / b);
    }
    ratios.sort_by(f64::total_cmp);
    let overhead = ratios[rounds / 2] - 1.0;
    let frames = per * rounds;

    let t = Instant::now();
    let geo_reps = (frames / views as usize).max(1);
    for _ in 0..geo_reps {
        std::hint::black_box(sr.render_geometry());
    }
    let seg = t.elapsed().as_secs_f64();

    let scen = (frames / views as usize).max(1);
    let t = Instant::now();
    for k in 0..scen {
        std::hint::black_box(sr.scenario((k % n_blocks) as u32));
    }
    let scenario_ms = t.elapsed().as_secs_f64() * 1e3 / scen as f64;

    // The randomisation alone (texture synthesis, upload, lights), to split the scenario time.
    let t = Instant::now();
    for k in 0..scen {
        sr.randomize_only((k % n_blocks) as u32);
    }
    let randomize_ms = t.elapsed().as_secs_f64() * 1e3 / scen as f64;

    let bare_rgb_fps = frames as f64 / bare;
    let rgb_fps = frames as f64 / ours;
    Ok(RenderBench {
        backend: cfg.backend.as_str().into(),
        size: cfg.width,
        shadow_size: cfg.shadow_size,
        views,
        bare_rgb_fps,
        rgb_fps,
        rgb_overhead_pct: 100.0 * overhead,
        segmentation_fps: (geo_reps * views as usize) as f64 / seg,
        scenario_ms,
        scene_setup_ms,
        randomize_ms,
        scenarios_per_scene: n_blocks,
        scenario_amortised_ms: scenario_ms + scene_setup_ms / n_blocks as f64,
    })
}
