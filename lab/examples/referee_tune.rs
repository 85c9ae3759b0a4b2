//! Tuning the referee's MuJoCo options: time per step and settle drift of a full 8-layer tower
//! for each candidate `<option>` line. Run:
//! `cargo run --release -p farm-lab --example referee_tune`.

use std::time::Instant;

use farm_plan::PhysicsConfig;
use farm_schemas::rng::Stream;
use farm_worker::referee::{mj::MjSim, mjcf};
use farm_worker::scenes::jenga;

fn main() {
    let p = PhysicsConfig::default();
    let blocks = jenga::build(&[0b111; 8], 0, 0.0, &mut Stream::from_words(&[1]));
    let scene = farm_schemas::Scene {
        id: farm_schemas::SceneId(0),
        key: farm_schemas::SceneKey {
            kind: farm_schemas::SceneKind::Jenga,
            param: 8,
            ordinal: 0,
        },
        name: None,
        blocks,
    };
    let base = mjcf::build(&scene, &p);
    let line = base
        .lines()
        .find(|l| l.contains("<option"))
        .unwrap_or("")
        .to_string();
    let defaults = base
        .lines()
        .find(|l| l.contains("<default>"))
        .unwrap_or("")
        .to_string();
    let variants: Vec<(String, String)> = std::env::args()
        .skip(1)
        .map(|a| {
            let (o, d) = a.split_once('|').unwrap_or((a.as_str(), ""));
            (o.to_string(), d.to_string())
        })
        .collect();
    let variants = if variants.is_empty() {
        vec![(String::new(), String::new())]
    } else {
        variants
    };
    for (opt, def) in variants {
        let mut xml = base.clone();
        if !opt.is_empty() {
            xml = xml.replace(&line, &format!("  <option {opt}/>"));
        }
        if !def.is_empty() {
            xml = xml.replace(&defaults, &format!("  <default><geom {def}/></default>"));
        }
        let mut sim = match MjSim::new(&xml, scene.blocks.len()) {
            Ok(s) => s,
            Err(e) => {
                println!("{opt} | {def}: {e}");
                continue;
            }
        };
        let q0 = sim.qpos().to_vec();
        let steps = (1.0 / sim.timestep()) as usize;
        let t = Instant::now();
        for _ in 0..steps {
            sim.step();
        }
        let us = t.elapsed().as_secs_f64() * 1e6 / steps as f64;
        let q = sim.qpos();
        let drift = (0..scene.blocks.len())
            .map(|k| {
                let d: f64 = (0..3).map(|j| (q[7 * k + j] - q0[7 * k + j]).powi(2)).sum();
                d.sqrt()
            })
            .fold(0.0, f64::max);
        println!(
            "{:>8.1} µs/step  {:>6.3} mm centre drift after 1 s  [{opt} | {def}]",
            us,
            drift * 1e3
        );
    }
}
