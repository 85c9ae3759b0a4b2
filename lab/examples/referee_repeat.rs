//! Whether each engine agrees with itself under a null perturbation: every scene of a cut is
//! labelled, and cross-checked, twice — once where it stands and once moved sideways by DX
//! (every block, the same offset; the table is the same plane). In exact arithmetic nothing
//! changes; in floating point the contacts are computed from other numbers. A verdict that flips
//! is one the engine does not determine. Behind docs/physics.md "How far the referee agrees
//! with itself". Scenes come from `settled_scenes`; each is settled again before labelling, in
//! both places. Run:
//! `cargo run -p farm-lab --example referee_repeat -- SCENES.jsonl MARGIN DX_M`.

use std::io::BufRead;

use farm_plan::{LabelConfig, PhysicsConfig, SceneOutcome, SkillMode};
use farm_schemas::{Direction, ExtractionModel, ScenarioLabel, Scene, SceneKind};
use farm_worker::label_scene;
use farm_worker::referee::{check_scenario, engine, Referee};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

#[derive(Default)]
struct Tally {
    /// (compared, flipped, compared outside the band in both runs, flipped there).
    up: [u32; 4],
    side: [u32; 4],
}

impl Tally {
    fn add(&mut self, d: Direction, flip: bool, outside: bool) {
        let t = if d == Direction::Up {
            &mut self.up
        } else {
            &mut self.side
        };
        t[0] += 1;
        t[1] += u32::from(flip);
        t[2] += u32::from(outside);
        t[3] += u32::from(flip && outside);
    }
    fn merge(&mut self, o: &Tally) {
        for (a, b) in self
            .up
            .iter_mut()
            .zip(o.up)
            .chain(self.side.iter_mut().zip(o.side))
        {
            *a += b;
        }
    }
    fn print(&self, who: &str) {
        for (name, t) in [("UP", self.up), ("sideways", self.side)] {
            println!(
                "{who:<7} {name:<9} compared {:>5} flipped {:>4} ({:>5.1} %)  outside the band {:>5} flipped {:>4} ({:>5.1} %)",
                t[0],
                t[1],
                100.0 * f64::from(t[1]) / f64::from(t[0].max(1)),
                t[2],
                t[3],
                100.0 * f64::from(t[3]) / f64::from(t[2].max(1)),
            );
        }
    }
}

fn labelled(
    scene: &Scene,
    p: &PhysicsConfig,
    l: &LabelConfig,
) -> Option<(Scene, Vec<ScenarioLabel>)> {
    match label_scene(scene, p, l, true) {
        SceneOutcome::Labelled {
            scene, scenarios, ..
        } => Some((scene, scenarios)),
        SceneOutcome::Rejected { .. } => None,
    }
}

/// Both engines' tallies and the referee's deletion (compared, flipped) for one scene.
fn one_scene(
    scene: &Scene,
    dx: f64,
    p: &PhysicsConfig,
    l: &LabelConfig,
    eng: &str,
) -> (Tally, Tally, [u32; 2]) {
    let (mut rapier, mut mujoco) = (Tally::default(), Tally::default());
    let mut deletion = [0u32; 2];
    let mut moved = scene.clone();
    for b in &mut moved.blocks {
        b.position[0] += dx;
        b.position[1] += dx;
    }
    let (Some((sa, la)), Some((sb, lb))) = (labelled(scene, p, l), labelled(&moved, p, l)) else {
        eprintln!("scene {}: rejected in one place", scene.id.0);
        return (rapier, mujoco, deletion);
    };
    for (a, b) in la.iter().zip(&lb) {
        let (Some(ka), Some(kb)) = (&a.skill, &b.skill) else {
            continue;
        };
        for (da, db) in ka.directions.iter().zip(&kb.directions) {
            for (oa, ob) in da.outcomes.iter().zip(&db.outcomes) {
                let outside = !l.extraction_in_band(oa) && !l.extraction_in_band(ob);
                rapier.add(da.direction, oa.safe != ob.safe, outside);
            }
        }
    }
    let (Ok(mut ra), Ok(mut rb)) = (Referee::new(&sa, p), Referee::new(&sb, p)) else {
        eprintln!("scene {}: the referee cannot reproduce it", scene.id.0);
        return (rapier, mujoco, deletion);
    };
    for s in &la {
        let (Some(ca), Some(cb)) = (
            check_scenario(&mut ra, s, p, l, eng),
            check_scenario(&mut rb, s, p, l, eng),
        ) else {
            continue;
        };
        deletion[0] += 1;
        deletion[1] += u32::from(ca.agnostic_stable != cb.agnostic_stable);
        for x in &ca.directions {
            let Some(y) = cb
                .directions
                .iter()
                .find(|y| y.direction == x.direction && y.friction == x.friction)
            else {
                continue;
            };
            let outside = !l.extraction_magnitudes_in_band(x.max_displacement_m, x.load_share)
                && !l.extraction_magnitudes_in_band(y.max_displacement_m, y.load_share);
            mujoco.add(x.direction, x.safe != y.safe, outside);
        }
    }
    eprintln!("scene {} done", scene.id.0);
    (rapier, mujoco, deletion)
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scenes, margin, dx] = &args[..] else {
        return Err("usage: SCENES.jsonl MARGIN DX_M".into());
    };
    let dx: f64 = dx.parse()?;
    let p = PhysicsConfig::default();
    let l = LabelConfig {
        extraction: farm_plan::config::ExtractionConfig {
            model: ExtractionModel::Kinematic,
            skill_mode: SkillMode::AgnosticStable,
            ..LabelConfig::default().extraction
        },
        load_share: farm_plan::config::LoadShareConfig {
            margin: margin.parse()?,
            ..Default::default()
        },
        ..LabelConfig::default()
    };
    l.validate()?;
    let eng = engine();
    let mut jenga = Vec::new();
    for line in std::io::BufReader::new(std::fs::File::open(scenes)?).lines() {
        let scene: Scene = serde_json::from_str(&line?)?;
        if scene.key.kind == SceneKind::Jenga {
            jenga.push(scene);
        }
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let total = std::sync::Mutex::new((Tally::default(), Tally::default(), [0u32; 2]));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(scene) = jenga.get(i) else { break };
                let mine = one_scene(scene, dx, &p, &l, &eng);
                let mut t = total.lock().unwrap_or_else(|e| e.into_inner());
                t.0.merge(&mine.0);
                t.1.merge(&mine.1);
                t.2[0] += mine.2[0];
                t.2[1] += mine.2[1];
            });
        }
    });
    let (rapier, mujoco, deletion) = total.into_inner().unwrap_or_else(|e| e.into_inner());
    println!("null perturbation: every block moved by ({dx}, {dx}, 0) m; Jenga, margin {margin}");
    rapier.print("rapier");
    mujoco.print("mujoco");
    println!(
        "mujoco  deletion  compared {:>5} flipped {:>4}",
        deletion[0], deletion[1]
    );
    Ok(())
}
