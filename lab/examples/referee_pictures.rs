//! One picture per disagreement case: the scene as both engines start it, after Rapier's
//! experiment, and after the MuJoCo referee's (rows; columns RGB, depth, segmentation, target,
//! blocks displaced beyond the threshold by that engine, or dragged by the load-share rule on its
//! own shares, `LabelConfig::load_share_margin`). The target is drawn at its start pose
//! in every row, so the cameras, aimed at the scene's bounding box, stay put. Cases are
//! `SCENE/TARGET/DIRECTION/FRICTION` of the thesis preset cut to `JENGA` / `CLUTTER` scenes per
//! parameter (as `scripts/cross_check_classes.py` prints them); `DIRECTION` may also be `DEL`
//! (the deletion; the target left out of the after rows) or `REST` (the null experiment:
//! nothing pulled for an extraction's duration). Behind docs/physics.md "Cross-checking against
//! MuJoCo". Run:
//! `cargo run -p farm-lab --example referee_pictures -- OUT_DIR MODEL JENGA CLUTTER CASE…`.

use farm_plan::render_config::RenderConfig;
use farm_plan::{Preset, SceneSource};
use farm_schemas::{Direction, ExtractionModel, Friction, Scene};
use farm_worker::physics::{extract_to_end, held_load_shares, settle, SettleOutcome, SimWorld};
use farm_worker::referee::Referee;
use farm_worker::render::{sheet, Renderer};
use farm_worker::scenes;

#[derive(Clone, Copy, PartialEq)]
enum Mode {
    Extract(Direction),
    Delete,
    Rest,
}

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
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
    spec.label = farm_plan::LabelConfig {
        extraction: farm_plan::config::ExtractionConfig {
            skill_mode: spec.label.extraction.skill_mode,
            ..farm_plan::LabelConfig::for_model(model).extraction
        },
        ..farm_plan::LabelConfig::for_model(model)
    };
    let cfg = RenderConfig {
        width: 192,
        height: 192,
        views: Some(1),
        ..RenderConfig::default()
    };
    let renderer = Renderer::new(cfg)?;
    for case in &args[4..] {
        picture(&spec, &renderer, &out, case)?;
    }
    Ok(())
}

fn picture(
    spec: &farm_plan::GenSpec,
    renderer: &Renderer,
    out: &std::path::Path,
    case: &str,
) -> Res<()> {
    let parts: Vec<&str> = case.split('/').collect();
    let [scene_id, target, dir, fr] = parts[..] else {
        return Err(format!("bad case {case}").into());
    };
    let (scene_id, target): (usize, usize) = (scene_id.parse()?, target.parse()?);
    let mode = match dir {
        "DEL" => Mode::Delete,
        "REST" => Mode::Rest,
        _ => Mode::Extract(
            Direction::ALL
                .into_iter()
                .find(|d| d.as_str().eq_ignore_ascii_case(dir))
                .ok_or("bad direction")?,
        ),
    };
    let friction = Friction::ALL
        .into_iter()
        .find(|f| f.as_str() == fr)
        .ok_or("bad friction")?;
    let mu = spec.label.extraction.frictions[friction as usize];
    let Some(SceneSource::Generated(id, key)) = spec.scenes().get(scene_id).cloned() else {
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
    let rw = match mode {
        Mode::Extract(d) => {
            extract_to_end(&sim, target, d, mu, &spec.physics, &spec.label)
                .ok_or("rapier blew up")?
                .1
        }
        Mode::Delete | Mode::Rest => {
            let mut w = sim.fork();
            let seconds = if mode == Mode::Delete {
                w.remove(target);
                spec.label.deletion.duration_s
            } else {
                w.set_friction(mu);
                spec.label.extraction_duration_s()
            };
            for _ in 0..spec.physics.steps_for(seconds) {
                w.step();
            }
            w
        }
    };
    // A deleted target has no pose left: every other block is read one by one.
    let mut rapier_after = before.clone();
    for (k, b) in rapier_after.blocks.iter_mut().enumerate() {
        if k != target && rw.has(k) {
            let (t, q) = (rw.pose(k).translation, rw.pose(k).rotation);
            b.position = [t.x, t.y, t.z].map(f64::from);
            b.quaternion = [q.w, q.x, q.y, q.z].map(f64::from);
        }
    }
    let mut referee = Referee::new(&before, &spec.physics).map_err(|e| format!("{e:?}"))?;
    // Under the load-share rule a sideways pull also drags what the held target carries enough
    // of, moved or not: those blocks are marked as the engine's verdict has them. Measured
    // before the referee's experiment, whose end poses are drawn.
    let mut by_share: [Vec<u32>; 2] = [Vec::new(), Vec::new()];
    if let (Some(cut), Mode::Extract(d)) = (spec.label.load_share_cut(), mode) {
        if d != Direction::Up {
            let over =
                |v: Vec<(u32, f64)>| v.into_iter().filter(|(_, s)| *s >= cut).map(|(j, _)| j);
            by_share[0] = over(held_load_shares(&sim, target, mu, &spec.physics)).collect();
            let g = spec.physics.gravity_mps2;
            by_share[1] = over(
                referee
                    .held_load_shares(target, mu, g)
                    .ok_or("referee blew up")?,
            )
            .collect();
        }
    }
    let ok = match mode {
        Mode::Extract(d) => referee
            .extract(target, d, mu, &spec.label, spec.physics.gravity_mps2)
            .is_some(),
        Mode::Delete => referee.delete(target, &spec.label).is_some(),
        Mode::Rest => referee.rest(mu, &spec.label).is_some(),
    };
    if !ok {
        return Err("referee blew up".into());
    }
    let mut mujoco_after = before.clone();
    for (k, (b, (p, q))) in mujoco_after
        .blocks
        .iter_mut()
        .zip(referee.poses())
        .enumerate()
    {
        if k != target {
            b.position = p;
            b.quaternion = q;
        }
    }
    let moved = |after: &Scene| -> Vec<u32> {
        (0..before.blocks.len())
            .filter(|&k| k != target)
            .filter(|&k| {
                let d: f64 = (0..3)
                    .map(|j| (after.blocks[k].position[j] - before.blocks[k].position[j]).powi(2))
                    .sum();
                d.sqrt() > spec.label.extraction.threshold_m
            })
            .map(|k| k as u32)
            .collect()
    };
    let mut px = Vec::new();
    let (mut w, mut h) = (0, 0);
    let mut report = Vec::new();
    for (k, s) in [&before, &rapier_after, &mujoco_after]
        .into_iter()
        .enumerate()
    {
        let mut moved = moved(s);
        if k > 0 {
            moved.extend(&by_share[k - 1]);
            moved.sort_unstable();
            moved.dedup();
        }
        report.push(moved.clone());
        let mut s = s.clone();
        let mut shown = target as u32;
        if k > 0 && mode == Mode::Delete {
            // Deleted: left out of the picture (the blocks after it shift down by one).
            s.blocks.remove(target);
            moved = moved
                .into_iter()
                .map(|b| if b as usize > target { b - 1 } else { b })
                .collect();
            shown = 254; // matches no instance (masks hold at most 254 blocks)
        }
        let mut r = renderer.scene(spec.seed, &s)?;
        let images = r.scenario(shown.min(s.blocks.len() as u32 - 1));
        let g = r.render_geometry().remove(0);
        let view = sheet::SheetView {
            rgb: &images.rgb[0],
            depth: &g.depth,
            segmentation: &g.segmentation,
        };
        let (row, rw, rh) = sheet::compose(&[view], shown, &moved, 192, 192);
        if k > 0 {
            px.extend(std::iter::repeat_n(255u8, rw * 3 * 4));
            h += 4;
        }
        px.extend(row);
        (w, h) = (rw, h + rh);
    }
    let name = format!(
        "{}_{scene_id}_{target}_{dir}_{fr}.png",
        spec.label.extraction.model.as_str()
    );
    sheet::save_png(&out.join(&name), &px, w, h)?;
    println!(
        "{name}: {:?} h{} target {target} {dir} µ {mu}: disturbed: rapier {:?}, mujoco {:?} \
         (of which by the load-share rule: rapier {:?}, mujoco {:?})",
        key.kind, key.param, report[1], report[2], by_share[0], by_share[1]
    );
    Ok(())
}
