//! An evaluation suite's figures from its evaluations ([`crate::eval::Evaluation`], one per
//! training seed): every row's mean and spread over the seeds and its 95 % interval under
//! resampling the scored scenes ([`crate::bootstrap`]), the per-parameter and per-class
//! tables, in the results document of `farm_plan::results`. Pure: `farm suite run` trains
//! and evaluates, this only counts.

use std::collections::BTreeMap;

use farm_plan::results::{ClassRow, DiffRow, ParamRow, ResultRow, Stat};

use crate::bootstrap::by_scene;
use crate::eval::{Evaluation, Scored};
use crate::metrics::{report, Report};
use crate::model::Task;

mod balance;
pub use balance::{at_balance, balanced_set};

/// Direction names, in the order of the directional outputs.
pub const DIRECTIONS: [&str; 5] = ["UP", "FW", "BK", "LF", "RT"];

/// The headline metric's name for a task.
pub fn metric_name(task: Task) -> &'static str {
    match task {
        Task::DirectionsContinuous => "mean squared error",
        _ => "weighted F1",
    }
}

/// Output names (empty for the one-output deletion task).
pub fn outputs(task: Task) -> Vec<String> {
    match task {
        Task::Agnostic => Vec::new(),
        _ => DIRECTIONS.iter().map(|d| d.to_string()).collect(),
    }
}

fn headline(task: Task, r: &Report) -> f64 {
    match task {
        Task::DirectionsContinuous => r.mse,
        _ => r.mean_f1,
    }
}

fn per_output(task: Task, r: &Report) -> Vec<f64> {
    match task {
        Task::Agnostic => Vec::new(),
        Task::DirectionsContinuous => r.mse_per_output.clone(),
        Task::Directions => r.f1.clone(),
    }
}

/// The rows of one test set: the same scenarios in the same order for every seed.
struct Set<'a> {
    task: Task,
    scored: Vec<&'a Scored>,
    rounds: usize,
    seed: u64,
}

impl Set<'_> {
    /// Mean over `preds` (one per seed) of the headline and of each output, with intervals.
    fn stats(&self, preds: &[&[Vec<f32>]]) -> (Stat, Vec<Stat>) {
        let s = self.scored[0];
        let task = self.task;
        let values: Vec<Report> = preds.iter().map(|p| report(&s.truth, p)).collect();
        let ci = |f: &dyn Fn(&Report) -> f64| {
            let i = by_scene(
                &s.scene,
                &s.truth,
                preds,
                |t, p| f(&report(t, p)),
                self.rounds,
                self.seed,
            );
            (i.lo, i.hi)
        };
        let head: Vec<f64> = values.iter().map(|r| headline(task, r)).collect();
        let (lo, hi) = ci(&|r| headline(task, r));
        let figure = Stat::of(&head).with_ci(lo, hi);
        let n = per_output(task, &values[0]).len();
        let outs = (0..n)
            .map(|k| {
                let xs: Vec<f64> = values.iter().map(|r| per_output(task, r)[k]).collect();
                let (lo, hi) = ci(&|r| per_output(task, r).get(k).copied().unwrap_or(f64::NAN));
                Stat::of(&xs).with_ci(lo, hi)
            })
            .collect();
        (figure, outs)
    }
}

/// Every row the scored set's mean label (the predict-the-mean baseline).
fn mean_rows(truth: &[Vec<f32>]) -> Vec<Vec<f32>> {
    let k = truth.first().map_or(0, Vec::len);
    let n = truth.len().max(1) as f32;
    let mean: Vec<f32> = (0..k)
        .map(|j| truth.iter().map(|t| t[j]).sum::<f32>() / n)
        .collect();
    vec![mean; truth.len()]
}

/// A row with neither seeds nor interval (a method scored once, without per-scenario rows).
pub fn plain_row(method: &str, set: &str, task: Task, r: &Report) -> ResultRow {
    ResultRow {
        method: method.into(),
        set: set.into(),
        figure: Stat::of(&[headline(task, r)]),
        per_output: per_output(task, r)
            .into_iter()
            .map(|x| Stat::of(&[x]))
            .collect(),
        per_seed: Vec::new(),
    }
}

/// A model-free row, the same for every seed (the heuristics on a split, or the
/// simulation-based baseline on its stratified sample): its figure, with the same interval as
/// every other row, resampling `scored`'s scenes.
pub fn sampled_row(
    method: &str,
    set: &str,
    task: Task,
    scored: &Scored,
    pred: &[Vec<f32>],
    rounds: usize,
    seed: u64,
) -> ResultRow {
    let one = Set {
        task,
        scored: vec![scored],
        rounds,
        seed,
    };
    let (figure, per_output) = one.stats(&[pred]);
    ResultRow {
        method: method.into(),
        set: set.into(),
        figure,
        per_output,
        per_seed: Vec::new(),
    }
}

/// A trained method's row from one report per seed (`pick`), without an interval; `None`
/// when a seed has none.
fn seeded_row(
    evals: &[Evaluation],
    method: &str,
    set: &str,
    pick: &dyn Fn(&Evaluation) -> Option<&Report>,
) -> Option<ResultRow> {
    let task = evals.first()?.task;
    let rs: Vec<&Report> = evals.iter().filter_map(pick).collect();
    (rs.len() == evals.len()).then(|| {
        let head: Vec<f64> = rs.iter().map(|r| headline(task, r)).collect();
        let n = per_output(task, rs[0]).len();
        ResultRow {
            method: method.into(),
            set: set.into(),
            figure: Stat::of(&head),
            per_output: (0..n)
                .map(|k| {
                    Stat::of(
                        &rs.iter()
                            .map(|r| per_output(task, r)[k])
                            .collect::<Vec<_>>(),
                    )
                })
                .collect(),
            per_seed: head,
        }
    })
}

/// The thesis' single-view and mean-view networks (Table 5.1): a network of its own trained
/// on one view at a time (`evals`, one per seed, of such runs), read on the best camera of
/// each run and as the mean of its outputs over the views.
pub fn own_view_rows(evals: &[Evaluation], set: &str) -> Vec<ResultRow> {
    let mut rows = Vec::new();
    rows.extend(seeded_row(
        evals,
        "single-view network (trained on one view at a time; the best camera of each run)",
        set,
        &|e| e.single_view.get(e.best_single_view),
    ));
    rows.extend(seeded_row(
        evals,
        "mean-view network (the single-view network's outputs averaged over the views)",
        set,
        &|e| Some(&e.mean_aggregation),
    ));
    rows
}

/// Every row of one test set (`set` names it: `test`, `held-out`).
fn rows_of(evals: &[Evaluation], set: &str, rounds: usize, seed: u64) -> Vec<ResultRow> {
    let Some(first) = evals.first() else {
        return Vec::new();
    };
    let task = first.task;
    let s = Set {
        task,
        scored: evals.iter().map(|e| &e.scored).collect(),
        rounds,
        seed,
    };
    let mut rows = Vec::new();
    let preds: Vec<&[Vec<f32>]> = s.scored.iter().map(|x| x.multi_view.as_slice()).collect();
    let (figure, per_output_stats) = s.stats(&preds);
    rows.push(ResultRow {
        method: "multi-view (MVCNN)".into(),
        set: set.into(),
        figure,
        per_output: per_output_stats,
        per_seed: evals
            .iter()
            .map(|e| headline(task, &e.multi_view))
            .collect(),
    });
    // The MVCNN read another way: its outputs on each view alone, averaged or the best camera.
    rows.extend(seeded_row(
        evals,
        "MVCNN, mean of its outputs on each view alone",
        set,
        &|e| Some(&e.mean_aggregation),
    ));
    rows.extend(seeded_row(
        evals,
        "MVCNN fed one view (the best camera of each run)",
        set,
        &|e| e.single_view.get(e.best_single_view),
    ));
    // The model-free rows are the same for every seed: scored once, with an interval.
    let once =
        |method: &str, p: &[Vec<f32>]| sampled_row(method, set, task, s.scored[0], p, rounds, seed);
    let sc = s.scored[0];
    if task == Task::Agnostic {
        if !sc.sea.is_empty() {
            rows.push(once(
                "SEA, thesis §5.3.1 (unsafe when anything rests on it)",
                &sc.sea,
            ));
        }
        rows.push(once(
            "geometry-based (farm balance rule: each block above keeps its balance)",
            &sc.geometry,
        ));
    } else {
        rows.push(once(
            "geometry-based (nothing rests on it, the path is clear)",
            &sc.geometry,
        ));
    }
    if task == Task::DirectionsContinuous {
        // Predict-the-mean: the scored set's own mean label, the floor any MSE must beat.
        let constant = mean_rows(&sc.truth);
        rows.push(once(
            "predict the mean (the scored set's mean label)",
            &constant,
        ));
    }
    rows.push(plain_row("random assignment", set, task, &first.random));
    rows.push(plain_row("pick any", set, task, &first.pick_any));
    rows
}

/// Rows of the in-distribution split (named `split`, the one scored), then of the held-out
/// seed's.
pub fn rows(
    evals: &[Evaluation],
    heldout: &[Evaluation],
    split: &str,
    rounds: usize,
    seed: u64,
) -> Vec<ResultRow> {
    let mut out = rows_of(evals, split, rounds, seed);
    let mut held = rows_of(heldout, "held-out", rounds, seed);
    // Baselines without rows of their own are not repeated for the held-out set.
    held.retain(|r| r.method != "random assignment" && r.method != "pick any");
    out.extend(held);
    out
}

/// The network's row when trained on `fraction` of the training scenes (a data-size curve),
/// scored on the same split (`split`) as the full model.
pub fn curve_row(
    evals: &[Evaluation],
    split: &str,
    fraction: f64,
    rounds: usize,
    seed: u64,
) -> Option<ResultRow> {
    let mut row = rows_of(evals, split, rounds, seed).into_iter().next()?;
    row.method = format!(
        "multi-view (MVCNN), {:.0} % of the training scenes",
        fraction * 100.0
    );
    Some(row)
}

/// A figure of (truth, predictions), one row per scenario.
type Metric<'a> = dyn Fn(&[Vec<f32>], &[Vec<f32>]) -> f64 + 'a;

/// `a − b` on the same scenarios (`b` one prediction set for every seed, or one per seed):
/// each bootstrap round draws the scenes once and scores both on them, so what the two share
/// (hard towers, easy ones) cancels out of the interval.
fn paired(
    metric: &Metric<'_>,
    sc: &Scored,
    a: &[&[Vec<f32>]],
    b: &[&[Vec<f32>]],
    rounds: usize,
    seed: u64,
) -> Option<(f64, [f64; 2])> {
    let k = sc.truth.first()?.len();
    if a.is_empty() || b.is_empty() || (b.len() != 1 && b.len() != a.len()) {
        return None;
    }
    let truth: Vec<Vec<f32>> = sc
        .truth
        .iter()
        .map(|t| [t.as_slice(), t].concat())
        .collect();
    let joined: Vec<Vec<Vec<f32>>> = a
        .iter()
        .enumerate()
        .map(|(i, pa)| {
            let pb = b[if b.len() == 1 { 0 } else { i }];
            pa.iter()
                .zip(pb.iter())
                .map(|(x, y)| [x.as_slice(), y].concat())
                .collect()
        })
        .collect();
    let split = |t: &[Vec<f32>], p: &[Vec<f32>]| {
        let half = |rows: &[Vec<f32>], lo: usize| -> Vec<Vec<f32>> {
            rows.iter().map(|r| r[lo..lo + k].to_vec()).collect()
        };
        metric(&half(t, 0), &half(p, 0)) - metric(&half(t, k), &half(p, k))
    };
    let refs: Vec<&[Vec<f32>]> = joined.iter().map(Vec::as_slice).collect();
    let point = refs.iter().map(|p| split(&truth, p)).sum::<f64>() / refs.len() as f64;
    let i = by_scene(&sc.scene, &truth, &refs, split, rounds, seed);
    (i.lo.is_finite() && i.hi.is_finite()).then_some((point, [i.lo, i.hi]))
}

/// The differences a reader of the table asks about: the network against each model-free rule
/// on the scored split (`split`), and the full model against each smaller training fraction.
pub fn differences(
    evals: &[Evaluation],
    curve: &[(f64, Vec<Evaluation>)],
    split: &str,
    rounds: usize,
    seed: u64,
) -> Vec<DiffRow> {
    let Some(first) = evals.first() else {
        return Vec::new();
    };
    let task = first.task;
    let sc = &first.scored;
    let net: Vec<&[Vec<f32>]> = evals
        .iter()
        .map(|e| e.scored.multi_view.as_slice())
        .collect();
    let mut out = Vec::new();
    let metric = |t: &[Vec<f32>], p: &[Vec<f32>]| headline(task, &report(t, p));
    let mut push = |b: String, preds: Vec<&[Vec<f32>]>| {
        if let Some((mean, ci95)) = paired(&metric, sc, &net, &preds, rounds, seed) {
            out.push(DiffRow {
                a: "multi-view (MVCNN)".into(),
                b,
                set: split.into(),
                mean,
                ci95,
            });
        }
    };
    if !sc.sea.is_empty() {
        push("SEA".into(), vec![sc.sea.as_slice()]);
    }
    push("geometry-based".into(), vec![sc.geometry.as_slice()]);
    if task == Task::DirectionsContinuous {
        let constant = mean_rows(&sc.truth);
        push("predict the mean".into(), vec![constant.as_slice()]);
    }
    for (fraction, at) in curve {
        let same_rows = at.iter().all(|e| e.scored.truth == sc.truth);
        if same_rows && at.len() == evals.len() {
            push(
                format!(
                    "the MVCNN on {:.0} % of the training scenes",
                    fraction * 100.0
                ),
                at.iter().map(|e| e.scored.multi_view.as_slice()).collect(),
            );
        }
    }
    out
}

/// Table 5.7's layout: the network per scene type and size, mean over seeds.
pub fn by_param(evals: &[Evaluation]) -> Vec<ParamRow> {
    let Some(first) = evals.first() else {
        return Vec::new();
    };
    let task = first.task;
    let mut groups: BTreeMap<(String, u32), (usize, Vec<f64>, f64)> = BTreeMap::new();
    for (i, e) in evals.iter().enumerate() {
        for g in &e.by_param {
            let slot = groups.entry((g.kind.clone(), g.param)).or_insert((
                g.samples,
                Vec::new(),
                headline(task, &g.geometry),
            ));
            slot.1.push(headline(task, &g.multi_view));
            debug_assert!(slot.1.len() == i + 1, "every seed scores every group");
        }
    }
    groups
        .into_iter()
        .map(|((kind, param), (samples, xs, geometry))| ParamRow {
            kind,
            param,
            samples,
            mvcnn: Stat::of(&xs),
            geometry,
        })
        .collect()
}

/// The network's classes per output, confusion summed over seeds.
pub fn classes(evals: &[Evaluation]) -> Vec<ClassRow> {
    let Some(first) = evals.first() else {
        return Vec::new();
    };
    let names = outputs(first.task);
    (0..first.classes.len())
        .map(|k| {
            let cs: Vec<_> = evals.iter().filter_map(|e| e.classes.get(k)).collect();
            let sum =
                |f: &dyn Fn(&crate::metrics::ClassStats) -> u64| cs.iter().map(|c| f(c)).sum();
            let stat = |f: &dyn Fn(&crate::metrics::ClassStats) -> f64| {
                Stat::of(&cs.iter().map(|c| f(c)).collect::<Vec<_>>())
            };
            ClassRow {
                output: names.get(k).cloned().unwrap_or_else(|| "deletion".into()),
                confusion: [
                    sum(&|c| c.tp),
                    sum(&|c| c.fp),
                    sum(&|c| c.tn),
                    sum(&|c| c.fn_),
                ],
                precision_safe: stat(&|c| c.precision_safe),
                recall_safe: stat(&|c| c.recall_safe),
                precision_unsafe: stat(&|c| c.precision_unsafe),
                recall_unsafe: stat(&|c| c.recall_unsafe),
            }
        })
        .collect()
}

/// The network's ECE against the nominal label over seeds (binary tasks).
pub fn calibration_ece(evals: &[Evaluation]) -> Option<Stat> {
    let xs: Vec<f64> = evals
        .iter()
        .filter_map(|e| e.calibration.as_ref().map(|c| c.ece))
        .collect();
    (!xs.is_empty() && xs.len() == evals.len()).then(|| Stat::of(&xs))
}

/// Scenarios and distinct scenes scored.
pub fn scored_counts(e: &Evaluation) -> (usize, usize) {
    let mut scenes = e.scored.scene.clone();
    scenes.sort_unstable();
    scenes.dedup();
    (e.scored.truth.len(), scenes.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scored(n_scenes: u64, per_scene: usize) -> Scored {
        let mut sc = Scored::default();
        for scene in 0..n_scenes {
            for k in 0..per_scene {
                sc.scene.push(scene);
                sc.truth.push(vec![f32::from(u8::from(
                    (scene as usize + k).is_multiple_of(2),
                ))]);
            }
        }
        sc
    }

    #[test]
    fn a_sampled_row_has_an_interval_that_holds_its_figure() {
        let sc = scored(40, 3);
        let perfect = sc.truth.clone();
        let r = sampled_row("sim", "test", Task::Agnostic, &sc, &perfect, 200, 1);
        assert_eq!(r.figure.mean, 1.0);
        assert_eq!(r.figure.ci95, Some([1.0, 1.0]));
        // Wrong on every scenario of the first 10 scenes: an interval strictly around it.
        let mut some_wrong = perfect.clone();
        for (i, p) in some_wrong.iter_mut().enumerate() {
            if sc.scene[i] < 10 {
                p[0] = 1.0 - p[0];
            }
        }
        let r = sampled_row("sim", "test", Task::Agnostic, &sc, &some_wrong, 400, 1);
        let [lo, hi] = r.figure.ci95.unwrap();
        assert!(
            lo < r.figure.mean && r.figure.mean < hi,
            "{lo} {} {hi}",
            r.figure.mean
        );
        assert!(hi < 1.0, "{hi}");
        assert!(r.per_seed.is_empty());
    }

    #[test]
    fn a_paired_difference_is_resolved_only_when_its_interval_excludes_zero() {
        let sc = scored(30, 4);
        let f1 = |t: &[Vec<f32>], p: &[Vec<f32>]| headline(Task::Agnostic, &report(t, p));
        let right = sc.truth.clone();
        let wrong: Vec<Vec<f32>> = right.iter().map(|t| vec![1.0 - t[0]]).collect();
        let (d, [lo, hi]) = paired(&f1, &sc, &[&right, &right], &[&wrong], 200, 0).unwrap();
        assert!(
            (d - 1.0).abs() < 1e-9 && lo > 0.9 && hi <= 1.0 + 1e-9,
            "{d} [{lo}, {hi}]"
        );
        let (d, [lo, hi]) = paired(&f1, &sc, &[&right], &[&right], 200, 0).unwrap();
        assert_eq!((d, lo, hi), (0.0, 0.0, 0.0), "a method against itself");
        // Half the scenes right, half wrong against all right: a real, negative difference
        // whose paired interval is narrower than the two unpaired ones would suggest.
        let mixed: Vec<Vec<f32>> = right
            .iter()
            .zip(&sc.scene)
            .map(|(t, &s)| {
                if s % 2 == 0 {
                    t.clone()
                } else {
                    vec![1.0 - t[0]]
                }
            })
            .collect();
        let (d, [lo, hi]) = paired(&f1, &sc, &[&mixed], &[&right], 500, 0).unwrap();
        assert!(
            d < 0.0 && hi < 0.0 && lo <= d && d <= hi,
            "{d} [{lo}, {hi}]"
        );
        let row = DiffRow {
            a: "a".into(),
            b: "b".into(),
            set: "test".into(),
            mean: d,
            ci95: [lo, hi],
        };
        assert!(row.resolved());
        assert!(paired(
            &f1,
            &sc,
            &[&right, &right],
            &[&right, &right, &right],
            10,
            0
        )
        .is_none());
    }
}
