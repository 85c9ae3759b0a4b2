//! One picture per disagreement case: the scene as both engines start it, after Rapier's
//! extraction, and after the MuJoCo referee's (rows; columns RGB, depth, segmentation, target,
//! blocks displaced beyond the threshold). Behind docs/physics.md "Cross-checking against
//! MuJoCo". Cases are `SCENE/TARGET/DIRECTION/FRICTION` of the thesis preset cut to `--jenga J
//! --clutter C` scenes per parameter (as `scripts/cross_check_classes.py` prints them). Run:
//! `cargo run -p farm-worker --example referee_pictures -- OUT_DIR MODEL J C CASE…`.

use farm_schemas::{Direction, ExtractionModel, Friction, Scene};
use farm_worker::physics::{extract_to_end, settle, SettleOutcome, SimWorld};
use farm_worker::referee::Referee;
use farm_worker::render::{sheet, RenderConfig, Renderer};
use farm_worker::{scenes, Preset, SceneSource};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 5 {
        return Err("usage: OUT_DIR MODEL JENGA CLUTTER SCENE/TARGET/DIR/FRICTION…".into());
    }
    let out = std::path::PathBuf::from(&args[0]);
    std::fs::create_dir_all(&out)?;
    let model = ExtractionModel::from_name(&args[1]).ok_or("unknown model")?;
    let mut spec = Preset::Thesis.spec();
    spec.tower.scenes_per_param = 0;
    spec.jenga.scenes_per_param = args[2].parse()?;
    spec.clutter.scenes_per_param = args[3].parse()?;
    spec.label.extraction = model;
    let sources = spec.scenes();
    let cfg = RenderConfig {
        width: 192,
        height: 192,
        views: Some(1),
        ..RenderConfig::default()
    };
    let renderer = Renderer::new(cfg)?;
    for case in &args[4..] {
        let parts: Vec<&str> = case.split('/').collect();
        let [scene_id, target, dir, fr] = parts[..] else {
            return Err(format!("bad case {case}").into());
        };
        let (scene_id, target): (u64, usize) = (scene_id.parse()?, target.parse()?);
        let direction = Direction::ALL
            .into_iter()
            .find(|d| d.as_str().eq_ignore_ascii_case(dir))
            .ok_or("bad direction")?;
        let friction = Friction::ALL
            .into_iter()
            .find(|f| f.as_str() == fr)
            .ok_or("bad friction")?;
        let mu = spec.label.frictions[friction as usize];
        let Some(SceneSource::Generated(id, key)) = sources.get(scene_id as usize).cloned() else {
            return Err("no such scene".into());
        };
        let scene = scenes::generate(spec.seed, id, key, &spec.noise, &spec.physics)
            .map_err(|r| format!("{r:?}"))?;
        let mut sim = SimWorld::build(&scene, &spec.physics);
        let SettleOutcome::Settled { .. } = settle(&mut sim, &spec.physics) else {
            return Err("scene rejected".into());
        };
        let before = Scene {
            blocks: sim.blocks_at_current_pose(&scene.blocks),
            ..scene.clone()
        };
        let (rm, rw) = extract_to_end(&sim, target, direction, mu, &spec.physics, &spec.label)
            .ok_or("rapier blew up")?;
        let rapier_after = Scene {
            blocks: rw.blocks_at_current_pose(&scene.blocks),
            ..scene.clone()
        };
        let mut referee = Referee::new(&before, &spec.physics).map_err(|e| format!("{e:?}"))?;
        let mm = referee
            .extract(
                target,
                direction,
                mu,
                &spec.label,
                spec.physics.gravity_mps2,
            )
            .ok_or("referee blew up")?;
        let mut mujoco_after = before.clone();
        for (b, (p, q)) in mujoco_after.blocks.iter_mut().zip(referee.poses()) {
            b.position = p;
            b.quaternion = q;
        }
        let moved = |after: &Scene| -> Vec<u32> {
            (0..before.blocks.len())
                .filter(|&k| k != target)
                .filter(|&k| {
                    let d: f64 = (0..3)
                        .map(|j| {
                            (after.blocks[k].position[j] - before.blocks[k].position[j]).powi(2)
                        })
                        .sum();
                    d.sqrt() > spec.label.extraction_threshold_m
                })
                .map(|k| k as u32)
                .collect()
        };
        let mut rows = Vec::new();
        for s in [&before, &rapier_after, &mujoco_after] {
            let mut r = renderer.scene(spec.seed, s)?;
            let images = r.scenario(target as u32);
            rows.push((
                images.rgb[0].clone(),
                r.render_geometry().remove(0),
                moved(s),
            ));
        }
        let views: Vec<sheet::SheetView<'_>> = rows
            .iter()
            .map(|(rgb, g, _)| sheet::SheetView {
                rgb,
                depth: &g.depth,
                segmentation: &g.segmentation,
            })
            .collect();
        // The effect column shows Rapier's displaced blocks; the referee's are listed below.
        let (px, w, h) = sheet::compose(&views, target as u32, &rows[1].2, 192, 192);
        let name = format!("{}_{scene_id}_{target}_{dir}_{fr}.png", model.as_str());
        sheet::write_png(std::fs::File::create(out.join(&name))?, &px, w, h)?;
        println!(
            "{name}: {:?} h{} target {target} {dir} µ {mu}: rapier {:.1} mm {:?}, mujoco {:.1} mm {:?}",
            key.kind,
            key.param,
            rm.max_displacement_m * 1e3,
            rows[1].2,
            mm.max_displacement_m * 1e3,
            rows[2].2
        );
    }
    Ok(())
}
