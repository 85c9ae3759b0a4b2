//! `farm render`: label scenes, render every scenario and write PNG contact sheets.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use farm_worker::render::{sheet, Renderer};

use farm_plan::SceneOutcome;
use farm_worker::{label_source, WorkerError};

use super::choices::BackendArg;
use super::job_args::SceneArgs;

/// Arguments of `farm render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Directory for the contact sheets (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Render at most this many scenes (every scenario of each).
    #[arg(long, default_value_t = 6)]
    limit: usize,
    /// OpenGL backend (`render.backend`).
    #[arg(long, value_enum)]
    backend: Option<BackendArg>,
    /// Views per scene (`render.views`; default 5, 3 for Jenga).
    #[arg(long)]
    views: Option<u32>,
    /// Image width and height in px (`render.width`, `render.height`).
    #[arg(long)]
    size: Option<u32>,
    /// Shadow map size in texels (`render.shadow_size`).
    #[arg(long)]
    shadow_size: Option<u32>,
    /// σ of per-scene camera jitter in m (`render.camera_jitter_m`).
    #[arg(long)]
    camera_jitter: Option<f64>,
    /// σ of depth noise in m (`render.depth_noise_m`).
    #[arg(long)]
    depth_noise: Option<f64>,
}

/// Runs `farm render`.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let mut job = args.scene.job_spec()?;
    let r = &mut job.render;
    if let Some(b) = args.backend {
        r.backend = b.into();
    }
    if args.views.is_some() {
        r.views = args.views;
    }
    if let Some(px) = args.size {
        (r.width, r.height) = (px, px);
    }
    if let Some(n) = args.shadow_size {
        r.shadow_size = n;
    }
    if let Some(m) = args.camera_jitter {
        r.camera_jitter_m = m;
    }
    if let Some(m) = args.depth_noise {
        r.depth_noise_m = m;
    }
    let (spec, sources) = args.scene.resolve_with(&job)?;
    let cfg = job
        .resolve_render(&args.scene.shown())
        .map_err(anyhow::Error::from)?;
    std::fs::create_dir_all(&args.out).map_err(|source| WorkerError::Io {
        path: args.out.display().to_string(),
        source,
    })?;
    let renderer = Renderer::new(cfg.clone())?;
    let started = Instant::now();
    let (mut sheets, mut scenes, mut frames) = (0usize, 0usize, 0usize);
    for source in sources.iter().take(args.limit) {
        let SceneOutcome::Labelled {
            scene, scenarios, ..
        } = label_source(&spec, source)
        else {
            eprintln!("scene {} rejected by physics; skipped", source.id().0);
            continue;
        };
        let mut sr = renderer.scene(spec.seed, &scene)?;
        scenes += 1;
        for s in &scenarios {
            let images = sr.scenario(s.target);
            frames += images.rgb.len();
            let views: Vec<sheet::SheetView<'_>> = sr
                .views
                .iter()
                .zip(&images.rgb)
                .map(|(v, rgb)| sheet::SheetView {
                    rgb,
                    depth: &v.depth,
                    segmentation: &v.segmentation,
                })
                .collect();
            let (px, w, h) = sheet::compose(
                &views,
                s.target,
                &s.agnostic.effect,
                cfg.width as usize,
                cfg.height as usize,
            );
            let name = format!(
                "scene{:05}-{}{}-target{:02}.png",
                scene.id.0, scene.key.kind, scene.key.param, s.target
            );
            let path = args.out.join(&name);
            sheet::save_png(&path, &px, w, h).map_err(|source| WorkerError::Io {
                path: path.display().to_string(),
                source,
            })?;
            // What the sheet shows, as data: labels, randomisation, cameras.
            let cams: Vec<_> = sr
                .views
                .iter()
                .map(|v| {
                    serde_json::json!({
                        "intrinsics": v.intrinsics,
                        "world_from_camera": v.camera.world_from_camera(),
                    })
                })
                .collect();
            let meta = serde_json::json!({
                "scenario": s,
                "randomization": images.randomization,
                "cameras": cams,
                "width": cfg.width,
                "height": cfg.height,
            });
            let json_path = path.with_extension("json");
            farm_dataset::atomic::write(&json_path, &serde_json::to_vec_pretty(&meta)?).map_err(
                |source| WorkerError::Io {
                    path: json_path.display().to_string(),
                    source,
                },
            )?;
            sheets += 1;
        }
    }
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{sheets} contact sheets ({scenes} scenes, {frames} RGB frames) in {secs:.1} s: {}",
        args.out.display()
    );
    Ok(())
}
