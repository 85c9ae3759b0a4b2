//! The simulation-based baseline rows of `farm eval`: every scenario of the split the task is
//! scored on, labelled again by the farm's own Rapier labeller from perceived poses
//! ([`farm_worker::perceived`]) at each noise level, scored against the true labels; with a
//! limit, on a stratified sample of them ([`farm_trainer::sample::stratified_sample`]).

use std::collections::BTreeMap;

use farm_dataset::Location;
use farm_plan::GenSpec;
use farm_schemas::{ScenarioLabel, SceneId};
use farm_trainer::batch::{target, KNOWN_FRICTION};
use farm_trainer::eval::{NamedReport, Scored};
use farm_trainer::metrics::report;
use farm_trainer::model::{TargetKind, Task};
use farm_trainer::run::open_split;
use farm_trainer::sample::stratified_sample;
use farm_worker::perceived::{label_perceived, PerceptionNoise, Prediction};

use super::InputError;

/// Predicted rows of one labelling thread: (scenario index, row).
type Rows = Vec<(usize, Vec<f32>)>;

/// A prediction laid out as the task's target (an extraction the collapsed scene never got to
/// is unsafe).
fn row(task: Task, label: &ScenarioLabel, p: &Prediction) -> Vec<f32> {
    let b = |v: bool| f32::from(u8::from(v));
    match task {
        Task::Agnostic => vec![b(p.stable)],
        Task::Directions | Task::DirectionsContinuous => label
            .skill
            .iter()
            .flat_map(|s| &s.directions)
            .map(|d| {
                let mine = p
                    .skill
                    .as_ref()
                    .and_then(|s| s.directions.iter().find(|x| x.direction == d.direction));
                match (task, mine) {
                    (_, None) => 0.0,
                    (Task::Directions, Some(m)) => m
                        .outcomes
                        .iter()
                        .find(|o| o.friction == KNOWN_FRICTION)
                        .map_or(0.0, |o| b(o.safe)),
                    (_, Some(m)) => m.continuous as f32,
                }
            })
            .collect(),
    }
}

/// One noise level's row, with what it was scored on, so a suite can resample its scenes.
pub struct SimulationRow {
    /// The row as `farm eval` prints it.
    pub named: NamedReport,
    /// The scenarios scored: scene ids, types, sizes and true targets.
    pub scored: Scored,
    /// The baseline's prediction per scenario.
    pub pred: Vec<Vec<f32>>,
}

/// The seed of the stratified sample `--simulation-limit` scores: fixed, so the same dataset
/// and limit give the same rows.
const SAMPLE_SEED: u64 = 0;

/// Scores the simulation-based baseline on `split` of `data` at each of `noises`; with `limit`
/// N, on a stratified sample of N of the split's scenarios: as many per (scene type, size
/// parameter) as N allows, spread over each stratum's scenes, drawn from a fixed seed
/// ([`stratified_sample`]). Uses both cores.
pub fn simulation_rows(
    data: &Location,
    split: &str,
    task: Task,
    noises: &[PerceptionNoise],
    limit: Option<usize>,
) -> anyhow::Result<Vec<SimulationRow>> {
    if noises.is_empty() {
        return Ok(Vec::new());
    }
    let loader = open_split(data, split, 0, 256)?;
    let spec: GenSpec = serde_json::from_value(loader.manifest().job_spec.clone()).map_err(|e| {
        InputError(format!(
            "{data}: the manifest's job_spec is not a job spec this farm can regenerate scenes from ({e}); the simulation-based baseline needs it"
        ))
    })?;
    let mut labels: Vec<ScenarioLabel> = Vec::new();
    for s in loader.epoch(0)? {
        let s = s?;
        if target(task, TargetKind::Nominal, &s.label)?.is_some() {
            labels.push(s.label);
        }
    }
    // The epoch order is shuffled; scenes in id order make the sample and the report stable.
    labels.sort_by_key(|l| (l.scene.0, l.target));
    if let Some(n) = limit {
        // Scene ids follow the size parameter: the first N would be the smallest scenes only.
        let items: Vec<_> = labels
            .iter()
            .map(|l| (l.key.kind, l.key.param, l.scene.0))
            .collect();
        let keep = stratified_sample(&items, n, SAMPLE_SEED);
        let mut all: Vec<Option<ScenarioLabel>> = labels.into_iter().map(Some).collect();
        labels = keep
            .iter()
            .filter_map(|&i| all.get_mut(i)?.take())
            .collect();
    }
    let truth: Vec<Vec<f32>> = labels
        .iter()
        .filter_map(|l| target(task, TargetKind::Nominal, l).transpose())
        .collect::<Result<_, _>>()?;
    let mut by_scene: BTreeMap<SceneId, Vec<usize>> = BTreeMap::new();
    for (i, l) in labels.iter().enumerate() {
        by_scene.entry(l.scene).or_default().push(i);
    }
    let scenes: Vec<(SceneId, Vec<usize>)> = by_scene.into_iter().collect();
    let skill = task != Task::Agnostic;
    let mut out = Vec::with_capacity(noises.len());
    for noise in noises {
        let next = std::sync::atomic::AtomicUsize::new(0);
        let results: Vec<anyhow::Result<Rows>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..2)
                .map(|_| {
                    scope.spawn(|| -> anyhow::Result<Rows> {
                        let mut mine = Vec::new();
                        loop {
                            let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some((id, rows)) = scenes.get(k) else {
                                return Ok(mine);
                            };
                            let targets: Vec<u32> =
                                rows.iter().map(|&i| labels[i].target).collect();
                            let preds = label_perceived(&spec, *id, &targets, noise, skill, 0)?;
                            for (&i, p) in rows.iter().zip(&preds) {
                                mine.push((i, row(task, &labels[i], p)));
                            }
                        }
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(anyhow::anyhow!("a labelling thread panicked")))
                })
                .collect()
        });
        let mut pred = vec![Vec::new(); labels.len()];
        for r in results {
            for (i, p) in r? {
                pred[i] = p;
            }
        }
        let scored = Scored {
            scene: labels.iter().map(|l| l.scene.0).collect(),
            kind: labels
                .iter()
                .map(|l| l.key.kind.as_str().to_string())
                .collect(),
            param: labels.iter().map(|l| l.key.param).collect(),
            truth: truth.clone(),
            ..Scored::default()
        };
        out.push(SimulationRow {
            named: NamedReport {
                name: format!("simulation-based ({})", noise.name()),
                report: report(&truth, &pred),
            },
            scored,
            pred,
        });
    }
    Ok(out)
}
