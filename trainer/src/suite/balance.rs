//! The network and the geometry rule scored at the thesis' class balance (each class
//! re-weighted to the thesis' safe share per output, Tables 4.1 / 4.2), and the network's paired
//! difference from the rule there (docs/evaluation.md "At the thesis' balance").

use farm_plan::results::{DiffRow, ResultRow, Stat};

use super::paired;
use crate::bootstrap::by_scene;
use crate::eval::Evaluation;
use crate::metrics::weighted_f1_at;
use crate::model::Task;

/// The set name of figures re-weighted to the thesis' class balance.
pub fn balanced_set(split: &str) -> String {
    format!("{split}, at the thesis' balance")
}

/// The mean over outputs of each output's weighted F1 at its share of `balance`.
fn f1_at(balance: &[f64], t: &[Vec<f32>], p: &[Vec<f32>]) -> f64 {
    let col = |rows: &[Vec<f32>], j: usize| -> Vec<bool> {
        rows.iter()
            .map(|r| r.get(j).is_some_and(|&v| v >= 0.5))
            .collect()
    };
    let n = balance.len().max(1) as f64;
    balance
        .iter()
        .enumerate()
        .map(|(j, &b)| weighted_f1_at(&col(t, j), &col(p, j), b))
        .sum::<f64>()
        / n
}

/// The network and the geometry rule scored on the split with each class re-weighted to the
/// thesis' share of safe per output (`balance`, one per output: Tables 4.1 / 4.2), with
/// intervals, and the network's paired difference from the rule at that balance. Empty for a
/// task without weighted F1 or a balance of the wrong length.
pub fn at_balance(
    evals: &[Evaluation],
    split: &str,
    balance: &[f64],
    rounds: usize,
    seed: u64,
) -> (Vec<ResultRow>, Vec<DiffRow>) {
    let Some(first) = evals.first() else {
        return (Vec::new(), Vec::new());
    };
    let task = first.task;
    let sc = &first.scored;
    let outputs = sc.truth.first().map_or(0, Vec::len);
    if task == Task::DirectionsContinuous || balance.len() != outputs || outputs == 0 {
        return (Vec::new(), Vec::new());
    }
    let set = balanced_set(split);
    let stats = |preds: &[&[Vec<f32>]], b: &[f64]| -> Stat {
        let xs: Vec<f64> = preds.iter().map(|p| f1_at(b, &sc.truth, p)).collect();
        let i = by_scene(
            &sc.scene,
            &sc.truth,
            preds,
            |t, p| f1_at(b, t, p),
            rounds,
            seed,
        );
        with_interval(Stat::of(&xs), i.lo, i.hi)
    };
    // Per output, each column alone at its own share.
    let per_output = |preds: &[&[Vec<f32>]]| -> Vec<Stat> {
        if task == Task::Agnostic {
            return Vec::new();
        }
        (0..outputs)
            .map(|j| {
                let pick = |rows: &[Vec<f32>]| -> Vec<Vec<f32>> {
                    rows.iter()
                        .map(|r| vec![r.get(j).copied().unwrap_or(0.0)])
                        .collect()
                };
                let t = pick(&sc.truth);
                let ps: Vec<Vec<Vec<f32>>> = preds.iter().map(|p| pick(p)).collect();
                let refs: Vec<&[Vec<f32>]> = ps.iter().map(Vec::as_slice).collect();
                let xs: Vec<f64> = refs.iter().map(|p| f1_at(&balance[j..=j], &t, p)).collect();
                let i = by_scene(
                    &sc.scene,
                    &t,
                    &refs,
                    |t, p| f1_at(&balance[j..=j], t, p),
                    rounds,
                    seed,
                );
                with_interval(Stat::of(&xs), i.lo, i.hi)
            })
            .collect()
    };
    let net: Vec<&[Vec<f32>]> = evals
        .iter()
        .map(|e| e.scored.multi_view.as_slice())
        .collect();
    let geometry: Vec<&[Vec<f32>]> = vec![sc.geometry.as_slice()];
    let rule = if task == Task::Agnostic {
        "geometry-based (farm balance rule: each block above keeps its balance)"
    } else {
        "geometry-based (nothing rests on it, the path is clear)"
    };
    let rows = vec![
        ResultRow {
            method: "multi-view (MVCNN)".into(),
            set: set.clone(),
            figure: stats(&net, balance),
            per_output: per_output(&net),
            per_seed: net.iter().map(|p| f1_at(balance, &sc.truth, p)).collect(),
        },
        ResultRow {
            method: rule.into(),
            set: set.clone(),
            figure: stats(&geometry, balance),
            per_output: per_output(&geometry),
            per_seed: Vec::new(),
        },
    ];
    // A split lacking a class in some output has no recall to keep there: no rows at all.
    let finite = |r: &ResultRow| {
        r.figure.mean.is_finite() && r.per_output.iter().all(|s| s.mean.is_finite())
    };
    if !rows.iter().all(finite) {
        return (Vec::new(), Vec::new());
    }
    let metric = |t: &[Vec<f32>], p: &[Vec<f32>]| f1_at(balance, t, p);
    let diffs = paired(&metric, sc, &net, &geometry, rounds, seed)
        .map(|(mean, ci95)| DiffRow {
            a: "multi-view (MVCNN)".into(),
            b: "geometry-based".into(),
            set,
            mean,
            ci95,
        })
        .into_iter()
        .collect();
    (rows, diffs)
}

/// `s` with its interval when both ends are finite: a resample that lacks a class scores NaN,
/// and an interval holding one is none.
fn with_interval(s: Stat, lo: f64, hi: f64) -> Stat {
    if lo.is_finite() && hi.is_finite() {
        s.with_ci(lo, hi)
    } else {
        s
    }
}
