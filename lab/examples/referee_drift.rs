//! The referee's settle drift on generated thesis-preset Jenga scenes (Rapier-settled), per
//! candidate `<option>` / `<default>` variant given as `OPTION|DEFAULT` arguments: max centre
//! displacement (mm) after the referee's 0.5 s settle and, with `REST_MU=µ`, after a further
//! 2.5 s untouched at friction µ (the null experiment of an extraction). `SHRINK_MM=d` narrows
//! every block by d mm (tests whether side contacts cause the drift: they do not); `SHOW=id`
//! prints a scene's poses; `MESH=1` builds the blocks as convex meshes (the referee since generator
//! 7) instead of boxes. Behind the settle and rest criteria in docs/physics.md. Run:
//! `cargo run -p farm-lab --example referee_drift -- [SCENES_PER_HEIGHT] ['opt|def' …]`.

use farm_plan::{Preset, SceneOutcome, SceneSource};
use farm_worker::label::label_scene;
use farm_worker::referee::{mj::MjSim, mjcf};
use farm_worker::scenes;

fn main() {
    let mut args = std::env::args().skip(1);
    let per_param: u32 = args.next().and_then(|a| a.parse().ok()).unwrap_or(5);
    let variants: Vec<(String, String)> = args
        .map(|a| {
            let (o, d) = a.split_once('|').unwrap_or((a.as_str(), ""));
            (o.to_string(), d.to_string())
        })
        .collect();
    let mut spec = Preset::Thesis.spec();
    spec.tower.scenes_per_param = 0;
    spec.clutter.scenes_per_param = 0;
    spec.jenga.scenes_per_param = per_param;
    spec.label.extraction.skill_mode = farm_plan::config::SkillMode::Off;
    let mut rows = Vec::new();
    for src in spec.scenes() {
        let SceneSource::Generated(id, key) = src else {
            continue;
        };
        let Ok(scene) = scenes::generate(spec.seed, id, key, &spec.noise, &spec.physics) else {
            continue;
        };
        let SceneOutcome::Labelled { scene, .. } =
            label_scene(&scene, &spec.physics, &spec.label, false)
        else {
            continue;
        };
        if std::env::var("SHOW").ok().as_deref() == Some(&id.0.to_string()) {
            for b in &scene.blocks {
                println!(
                    "  pos {:?} quat {:?}",
                    b.position.map(|v| (v * 1000.0).round()),
                    b.quaternion.map(|v| (v * 100.0).round() / 100.0)
                );
            }
        }
        let shrink: f64 = std::env::var("SHRINK_MM")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0)
            / 1e3;
        let mut scene = scene;
        for b in &mut scene.blocks {
            b.size[0] -= shrink;
            b.size[1] -= shrink;
        }
        // MESH=1: the blocks as convex meshes (the referee since generator 7); else boxes.
        let collider = if std::env::var("MESH").is_ok() {
            mjcf::Collider::Meshes
        } else {
            mjcf::Collider::Boxes
        };
        let base = mjcf::build_with(&scene, &spec.physics, collider);
        let mut drifts = Vec::new();
        for (opt, def) in std::iter::once((String::new(), String::new())).chain(variants.clone()) {
            let mut xml = base.clone();
            if !opt.is_empty() {
                let line = base.lines().find(|l| l.contains("<option")).unwrap_or("");
                // A variant starting with '<' is the whole element (one with children, `<flag>`).
                let el = if opt.starts_with('<') {
                    opt.clone()
                } else {
                    format!("<option {opt}/>")
                };
                xml = xml.replace(line, &format!("  {el}"));
            }
            if !def.is_empty() {
                let line = base.lines().find(|l| l.contains("<default>")).unwrap_or("");
                xml = xml.replace(line, &format!("  <default><geom {def}/></default>"));
            }
            // A default written `|…|JOINT` also replaces each free joint by `<joint type="free"
            // JOINT/>` (damping, frictionloss: `<freejoint>` takes no defaults).
            if let Some((_, joint)) = def.split_once("|J") {
                xml = xml.replace(
                    &format!("<geom {def}/>"),
                    &format!("<geom {}/>", def.split_once("|J").map_or("", |d| d.0)),
                );
                xml = xml.replace("<freejoint/>", &format!("<joint type=\"free\" {joint}/>"));
            }
            let Ok(mut sim) = MjSim::new(&xml, scene.blocks.len()) else {
                drifts.push(f64::NAN);
                continue;
            };
            drifts.push(run_mm(&mut sim, 0.5));
            if std::env::var("REST_MU").is_ok() {
                // Resting at a labelling friction for an extraction's duration, untouched.
                let mu: f64 = std::env::var("REST_MU")
                    .ok()
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(0.2);
                sim.set_friction(mu);
                let q1 = sim.qpos().to_vec();
                let v0 = vec![0.0; sim.qvel().len()];
                // NORESET=1: go on from the settled state (its velocities and the solver's
                // warm start) instead of restarting from rest.
                if std::env::var("NORESET").is_err() {
                    sim.reset(&q1, &v0);
                }
                drifts.push(run_mm(&mut sim, 2.5));
            }
        }
        println!(
            "scene {} h{} o{}: {:?}",
            id.0,
            key.param,
            key.ordinal,
            drifts.iter().map(|d| format!("{d:.2}")).collect::<Vec<_>>()
        );
        rows.push(drifts);
    }
    let n = rows.first().map_or(0, |r| r.len());
    for v in 0..n {
        // A variant that failed to compile (NaN) counts as over every limit.
        let over = |lim: f64| rows.iter().filter(|r| r[v].is_nan() || r[v] > lim).count();
        println!(
            "column {v}: {} scenes, centre drift > 1 mm: {}, > 2 mm: {}, > 5 mm: {}",
            rows.len(),
            over(1.0),
            over(2.0),
            over(5.0)
        );
    }
}

/// Steps `sim` for `seconds`; the largest centre displacement of any block (mm).
fn run_mm(sim: &mut MjSim, seconds: f64) -> f64 {
    let q0 = sim.qpos().to_vec();
    for _ in 0..(seconds / sim.timestep()).round() as usize {
        sim.step();
    }
    let q = sim.qpos();
    let d = (0..sim.blocks())
        .map(|k| {
            (0..3)
                .map(|j| (q[7 * k + j] - q0[7 * k + j]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    d * 1e3
}
