//! Real MuJoCo renders on OSMesa: geometry, masks, determinism, randomisation, bad settings.

use farm_plan::render_config::RenderConfig;
use farm_plan::{GenSpec, Preset, SceneOutcome};
use farm_schemas::{ScenarioLabel, Scene};
use farm_worker::label_source;
use farm_worker::render::{target_mask, Renderer, ViewGeometry};
use farm_worker::WorkerError;

/// Settled smoke-preset scenes with their labels: towers, clutter and Jenga.
fn scenes() -> (GenSpec, Vec<(Scene, Vec<ScenarioLabel>)>) {
    let mut spec = Preset::Smoke.spec();
    spec.seed = 5;
    let out = spec
        .scenes()
        .iter()
        .filter_map(|src| match label_source(&spec, src) {
            SceneOutcome::Labelled {
                scene, scenarios, ..
            } => Some((scene, scenarios)),
            SceneOutcome::Rejected { .. } => None,
        })
        .collect();
    (spec, out)
}

/// Unit ray through the centre of pixel (x, y).
fn pixel_ray(v: &ViewGeometry, x: usize, y: usize) -> [f64; 3] {
    let k = v.intrinsics;
    let c = &v.camera;
    let (u, w) = (
        (x as f64 + 0.5 - k.cx) / k.fx,
        -((y as f64 + 0.5 - k.cy) / k.fy),
    );
    let d: Vec<f64> = (0..3)
        .map(|j| c.forward[j] + u * c.right[j] + w * c.up[j])
        .collect();
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    [d[0] / n, d[1] / n, d[2] / n]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[test]
fn segmentation_depth_and_masks_match_the_geometry() {
    let (spec, scenes) = scenes();
    let renderer = Renderer::new(RenderConfig::default()).unwrap();
    let cfg = renderer.config().clone();
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let kinds: std::collections::BTreeSet<_> = scenes.iter().map(|(s, _)| s.key.kind).collect();
    assert_eq!(
        kinds.len(),
        3,
        "smoke preset should give all three scene types"
    );
    for (scene, labels) in &scenes {
        let sr = renderer.scene(spec.seed, scene).unwrap();
        assert_eq!(sr.views.len() as u32, cfg.views_for(scene.key.kind));
        let (mut table_px, mut block_px, mut block_agree) = (0, 0, 0);
        for v in &sr.views {
            for y in (0..h).step_by(3) {
                for x in (0..w).step_by(3) {
                    let i = y * w + x;
                    let d = pixel_ray(v, x, y);
                    let cos = dot(d, v.camera.forward);
                    let depth = f64::from(v.depth[i]);
                    let Some((dist, geom)) = sr.ray(v.camera.position, d) else {
                        continue;
                    };
                    if v.segmentation[i] == 0 && geom == 0 && d[2] < 0.0 {
                        // Table top: the analytic distance to the plane z = 0.
                        let t = -v.camera.position[2] / d[2];
                        assert!(
                            (t * cos - depth).abs() < 1e-3,
                            "table depth {depth} vs {}",
                            t * cos
                        );
                        table_px += 1;
                    } else if v.segmentation[i] > 0 {
                        block_px += 1;
                        if geom == i32::from(v.segmentation[i]) {
                            block_agree += 1;
                            assert!(
                                (dist * cos - depth).abs() < 1e-3,
                                "block depth {depth} vs mj_ray {}",
                                dist * cos
                            );
                        }
                    }
                }
            }
            // Every block that a ray from this camera reaches first is in the segmentation.
            for (k, b) in scene.blocks.iter().enumerate() {
                let to = [
                    b.position[0] - v.camera.position[0],
                    b.position[1] - v.camera.position[1],
                    b.position[2] - v.camera.position[2],
                ];
                let n = dot(to, to).sqrt();
                let dir = [to[0] / n, to[1] / n, to[2] / n];
                if let Some((_, g)) = sr.ray(v.camera.position, dir) {
                    if g == k as i32 + 1 {
                        assert!(
                            v.segmentation.contains(&(k as u8 + 1)),
                            "visible block {k} missing from segmentation"
                        );
                    }
                }
            }
        }
        assert!(
            table_px > 100 && block_px > 20,
            "{table_px} table, {block_px} block pixels checked"
        );
        // Silhouette pixels may disagree between the rasteriser and the ray; nearly all agree.
        assert!(
            block_agree as f64 >= 0.95 * block_px as f64,
            "{block_agree}/{block_px} block pixels agree with mj_ray"
        );
        for l in labels {
            let seen = sr
                .views
                .iter()
                .any(|v| target_mask(&v.segmentation, l.target).contains(&255));
            assert!(
                seen,
                "target {} of {} not visible in any view",
                l.target, scene.id
            );
        }
    }
}

#[test]
fn renders_are_deterministic_and_randomisation_changes_only_rgb() {
    let (spec, scenes) = scenes();
    let (scene, _) = scenes.iter().find(|(s, _)| s.blocks.len() >= 3).unwrap();
    let renderer = Renderer::new(RenderConfig::default()).unwrap();
    let mut a = renderer.scene(spec.seed, scene).unwrap();
    let a0 = a.scenario(0);
    let a1 = a.scenario(1);
    let after = a.render_geometry();
    let mut b = renderer.scene(spec.seed, scene).unwrap();
    let b0 = b.scenario(0);
    assert_eq!(
        a0, b0,
        "same scene and seed must render byte-identical frames"
    );
    assert_ne!(a0.randomization, a1.randomization);
    for v in 0..a0.rgb.len() {
        assert_ne!(
            a0.rgb[v], a1.rgb[v],
            "randomisation did not change view {v}"
        );
    }
    assert_eq!(
        after, a.views,
        "randomisation changed segmentation or depth"
    );
    assert_eq!(a.views, b.views);
}

#[test]
fn bad_render_settings_are_refused_with_the_field() {
    let cases: [(RenderConfig, &str); 4] = [
        (
            RenderConfig {
                views: Some(0),
                ..Default::default()
            },
            "render.views",
        ),
        (
            RenderConfig {
                width: 0,
                ..Default::default()
            },
            "render.width",
        ),
        (
            RenderConfig {
                height: 100_000,
                ..Default::default()
            },
            "render.height",
        ),
        (
            RenderConfig {
                fovy_deg: f64::NAN,
                ..Default::default()
            },
            "render.fovy_deg",
        ),
    ];
    for (cfg, field) in cases {
        let e = Renderer::new(cfg).err().expect("must fail").to_string();
        assert!(e.contains(field), "{e}");
    }
    let e = farm_plan::render_config::Backend::from_name("vulkan")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown backend `vulkan`"), "{e}");

    // A scene the renderer cannot represent: more blocks than an 8-bit instance mask holds.
    let (spec, scenes) = scenes();
    let mut big = scenes[0].0.clone();
    let b = big.blocks[0].clone();
    big.blocks = (0..300)
        .map(|k| {
            let mut b = b.clone();
            b.position[0] = k as f64 * 0.1;
            b
        })
        .collect();
    let renderer = Renderer::new(RenderConfig::default()).unwrap();
    match renderer.scene(spec.seed, &big) {
        Err(WorkerError::RenderModel(m)) => assert!(m.contains("254"), "{m}"),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("300 blocks must be refused"),
    }
}
