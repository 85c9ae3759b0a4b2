//! `farm suite run` for Table 5.6 (`train.task = "effect-mask"`): one effect-mask head per
//! seed, and per seed a deletion MVCNN whose stable/unstable call gates the "every block above
//! the target" rule; every method scored per data point (the thesis' way) and pooled over
//! pixels, on validation and test (the thesis' text and caption) and the held-out seed's test
//! split, each over its unstable scenarios alone and over every scenario.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use farm_plan::results::{DataFacts, ResultRow, Stat};
use farm_trainer::effect_run::{
    evaluate_effect, load_effect, run_threshold, train_effect, EffectEvaluation, EffectScores,
    PerPoint, Scope,
};
use farm_trainer::eval::{load, predicts_unstable};
use farm_trainer::model::Task;
use farm_trainer::tensor::Sample;
use farm_trainer::train::{TrainConfig, ViewMode};

use super::{publish, reuse_or_train, trained, Setup};

/// The suite task name of the effect-mask head.
pub(super) const TASK: &str = "effect-mask";

/// Per-row figures: the headline (IoU per data point), then the outputs below.
const OUTPUTS: [&str; 4] = [
    "precision per data point",
    "IoU over pixels",
    "precision over pixels",
    "recall over pixels",
];

/// One effect-mask run: reused when finished with the same settings.
fn trained_effect(cfg: &TrainConfig, seed: u64, dev: &candle_core::Device) -> anyhow::Result<f64> {
    reuse_or_train(
        &cfg.out,
        &serde_json::to_string_pretty(cfg)?,
        || Ok(load_effect(&cfg.out, dev)?.1.train_seconds),
        || {
            train_effect(cfg, dev, &mut |r, best| {
                eprintln!(
                    "farm suite: seed {seed} effect epoch {:>3}  loss {:.4}  val IoU {:.3}  {:.0} s{}",
                    r.epoch,
                    r.train_loss,
                    r.val.iou,
                    r.elapsed_s,
                    if best { "  (best)" } else { "" }
                );
            })?;
            Ok(())
        },
    )
}

/// One evaluation of a method: IoU and precision per data point, and the pooled figures.
type Figures = (f64, f64, EffectScores);

/// The 95 % interval of the seed mean of per-point IoU, resampling scenes (every scenario of a
/// drawn scene along, every seed on the same draw, as the other suites' rows); `None` when the
/// method has no per-point values or the seeds did not score the same scenarios.
fn point_interval(
    evals: &[&EffectEvaluation],
    pick: &dyn Fn(&PerPoint) -> &[f32],
    rounds: usize,
) -> Option<[f64; 2]> {
    let first = &evals.first()?.per_point;
    if pick(first).len() != first.key.len() || first.key.is_empty() {
        return None;
    }
    let mut preds: Vec<Vec<Vec<f32>>> = Vec::with_capacity(evals.len());
    for e in evals {
        let at: std::collections::HashMap<(u64, u32), f32> = e
            .per_point
            .key
            .iter()
            .copied()
            .zip(pick(&e.per_point).iter().copied())
            .collect();
        preds.push(
            first
                .key
                .iter()
                .map(|k| at.get(k).map(|&v| vec![v]))
                .collect::<Option<Vec<_>>>()?,
        );
    }
    let scenes: Vec<u64> = first.key.iter().map(|k| k.0).collect();
    let truth = vec![vec![0.0f32]; scenes.len()];
    let refs: Vec<&[Vec<f32>]> = preds.iter().map(Vec::as_slice).collect();
    let mean = |_: &[Vec<f32>], p: &[Vec<f32>]| {
        p.iter().map(|r| f64::from(r[0])).sum::<f64>() / p.len().max(1) as f64
    };
    let i = farm_trainer::bootstrap::by_scene(&scenes, &truth, &refs, mean, rounds, 0);
    (i.lo.is_finite() && i.hi.is_finite()).then_some([i.lo, i.hi])
}

/// A method's figures over seeds: per-point IoU (with `ci`, its interval), then [`OUTPUTS`].
fn row(method: &str, set: &str, per_seed: &[Figures], ci: Option<[f64; 2]>) -> ResultRow {
    let col = |f: &dyn Fn(&Figures) -> f64| Stat::of(&per_seed.iter().map(f).collect::<Vec<_>>());
    let mut figure = col(&|x| x.0);
    figure.ci95 = ci;
    ResultRow {
        method: method.into(),
        set: set.into(),
        figure,
        per_output: vec![
            col(&|x| x.1),
            col(&|x| x.2.iou),
            col(&|x| x.2.precision),
            col(&|x| x.2.recall),
        ],
        per_seed: if per_seed.len() > 1 || method.starts_with("effect-mask head") {
            per_seed.iter().map(|x| x.0).collect()
        } else {
            Vec::new()
        },
    }
}

/// The rows of one test set from each seed's evaluation.
fn rows_of(evals: &[EffectEvaluation], set: &str, rounds: usize) -> Vec<ResultRow> {
    let pick = |f: &dyn Fn(&EffectEvaluation) -> Option<Figures>| {
        evals.iter().filter_map(f).collect::<Vec<_>>()
    };
    let all: Vec<&EffectEvaluation> = evals.iter().collect();
    let first = &all[..all.len().min(1)];
    let mut out = vec![row(
        "effect-mask head (RGB-M, per view)",
        set,
        &pick(&|e| {
            let p = e.model_points?;
            Some((p.iou, p.precision, e.model?))
        }),
        point_interval(&all, &|p| &p.model, rounds),
    )];
    let once =
        |f: &dyn Fn(&EffectEvaluation) -> Figures| evals.iter().take(1).map(f).collect::<Vec<_>>();
    out.push(row(
        "empty mask",
        set,
        &once(&|e| (e.empty_points.iou, e.empty_points.precision, e.empty)),
        point_interval(first, &|p| &p.empty, rounds),
    ));
    out.push(row(
        "every block above the target's top face",
        set,
        &once(&|e| (e.above_points.iou, e.above_points.precision, e.above)),
        point_interval(first, &|p| &p.above, rounds),
    ));
    out.push(row(
        "above the target where the deletion MVCNN calls it unstable",
        set,
        &pick(&|e| {
            let p = e.gated_points?;
            Some((p.iou, p.precision, e.gated?))
        }),
        point_interval(&all, &|p| &p.gated, rounds),
    ));
    out.retain(|r| r.figure.mean.is_finite());
    out
}

/// The (split, scope) pairs scored, in the table's order: the suite's split first, then the
/// other of validation and test; the unstable scenarios alone before every scenario.
fn sets(split: &str) -> Vec<(&str, Scope)> {
    let other = if split == "test" { "val" } else { "test" };
    let mut splits = vec![split];
    if split != other && (split == "val" || split == "test") {
        splits.push(other);
    }
    splits
        .into_iter()
        .flat_map(|s| [(s, Scope::Unstable), (s, Scope::All)])
        .collect()
}

/// A set's name in the table: the split, and for the unstable scenarios alone, so.
fn set_name(split: &str, scope: Scope) -> String {
    match scope {
        Scope::All => split.to_string(),
        Scope::Unstable => format!("{split}, unstable scenarios only"),
    }
}

/// Runs an effect-mask suite on its prepared data.
pub(super) fn run(st: Setup, results_dir: &Path) -> anyhow::Result<()> {
    let spec = &st.spec;
    let (dev, data) = (&st.dev, &st.data);
    let (mut train_s, mut eval_s) = (0.0, 0.0);
    let mut evals: BTreeMap<usize, Vec<EffectEvaluation>> = BTreeMap::new();
    let mut held: BTreeMap<bool, Vec<EffectEvaluation>> = BTreeMap::new();
    for &seed in &spec.train.seeds {
        let runs = st.work.join("runs");
        let mut cfg = TrainConfig::effect_mask(
            data.clone(),
            runs.join(format!("{}-seed-{seed}", spec.name)),
        );
        cfg.epochs = spec.train.epochs;
        cfg.batch = spec.train.batch;
        cfg.lr = spec.train.lr;
        cfg.decay = spec.train.decay;
        cfg.seed = seed;
        train_s += trained_effect(&cfg, seed, dev)?;
        let mut gate_cfg = TrainConfig::new(
            data.clone(),
            runs.join(format!("{}-gate-seed-{seed}", spec.name)),
            Task::Agnostic,
        );
        gate_cfg.views = ViewMode::Multi;
        gate_cfg.epochs = spec.train.epochs;
        gate_cfg.lr = spec.train.lr;
        gate_cfg.decay = spec.train.decay;
        gate_cfg.seed = seed;
        train_s += trained(&gate_cfg, seed, dev)?;
        let t = Instant::now();
        let (net, info) = load_effect(&cfg.out, dev)?;
        let threshold = run_threshold(&net, &info, data, dev)?;
        let (gate, _) = load(&gate_cfg.out, dev)?;
        let call = |s: &Sample| predicts_unstable(&gate, s, dev);
        // Both of the thesis' splits (its caption says test, its text validation), each under
        // both conventions, the unstable-only one first (docs/evaluation.md "Table 5.6's
        // conventions"); the suite's own split leads.
        for (k, (split, scope)) in sets(&spec.eval.split).into_iter().enumerate() {
            let e = evaluate_effect(
                Some((&net, threshold)),
                Some(&call),
                data,
                split,
                scope,
                dev,
            )?;
            // A split with no unstable deletion has no unstable-only rows.
            if e.scenarios > 0 {
                evals.entry(k).or_default().push(e);
            }
        }
        if st.heldout {
            for scope in [Scope::Unstable, Scope::All] {
                let e = evaluate_effect(
                    Some((&net, threshold)),
                    Some(&call),
                    &st.heldout_data,
                    "test",
                    scope,
                    dev,
                )?;
                if e.scenarios > 0 {
                    held.entry(scope == Scope::All).or_default().push(e);
                }
            }
        }
        eval_s += t.elapsed().as_secs_f64();
    }
    let rounds = spec.eval.bootstrap_rounds;
    let mut rows = Vec::new();
    for (k, (split, scope)) in sets(&spec.eval.split).into_iter().enumerate() {
        // Every seed scored the same scenarios, so a set is there for all seeds or none.
        if let Some(at) = evals.get(&k) {
            rows.extend(rows_of(at, &set_name(split, scope), rounds));
        }
    }
    for (all, at) in &held {
        let scope = if *all { Scope::All } else { Scope::Unstable };
        rows.extend(rows_of(at, &set_name("held-out", scope), rounds));
    }
    // The facts describe the first set scored, every scenario of the suite's split.
    let first = evals.get(&1).and_then(|e| e.first());
    let scored = first.map_or(0, |e| e.scenarios as usize);
    let scenes = st
        .manifest
        .splits
        .get(&spec.eval.split)
        .map_or(0, |s| s.scenes as usize);
    let facts = DataFacts {
        seed: st.seed()?,
        scenarios: st.split_scenarios(),
        split: spec.eval.split.clone(),
        scored,
        scored_scenes: scenes,
        heldout_seed: spec.heldout.as_ref().map(|h| h.seed),
        heldout_scored: held
            .get(&true)
            .and_then(|e| e.first())
            .map(|e| e.scenarios as usize),
    };
    let mut results = st.results(
        (train_s, eval_s),
        facts,
        TASK,
        "IoU per data point",
        OUTPUTS.iter().map(|o| o.to_string()).collect(),
    );
    results.rows = rows;
    publish(results, results_dir)
}
