//! The thesis' evaluation measures (§5.2): weighted F1 (scikit-learn's `average="weighted"`:
//! per-class F1 weighted by class support), Hamming loss, mean squared error, and the Random
//! Assignment and Pick Any baselines (§5.2.3); and a binary model's calibration: the expected
//! calibration error ([`ece`]) and the Brier score ([`brier`]), against the nominal labels or
//! against `p_safe` ([`calibration`]); and each output's confusion matrix with per-class
//! precision and recall ([`class_stats`]). Pure functions over plain slices.

use farm_schemas::rng::Stream;

/// F1 of one class (`positive`) of a binary problem; 0 when it is never predicted or present.
pub fn f1_class(truth: &[bool], pred: &[bool], positive: bool) -> f64 {
    debug_assert_eq!(truth.len(), pred.len());
    let (mut tp, mut fp, mut fneg) = (0u64, 0u64, 0u64);
    for (&t, &p) in truth.iter().zip(pred) {
        match (t == positive, p == positive) {
            (true, true) => tp += 1,
            (false, true) => fp += 1,
            (true, false) => fneg += 1,
            (false, false) => {}
        }
    }
    let denom = 2 * tp + fp + fneg;
    if denom == 0 {
        0.0
    } else {
        2.0 * tp as f64 / denom as f64
    }
}

/// Weighted F1 of a binary problem: each class's F1 weighted by its share of the truth.
pub fn weighted_f1(truth: &[bool], pred: &[bool]) -> f64 {
    if truth.is_empty() {
        return 0.0;
    }
    let n = truth.len() as f64;
    let pos = truth.iter().filter(|&&t| t).count() as f64;
    (pos / n) * f1_class(truth, pred, true) + ((n - pos) / n) * f1_class(truth, pred, false)
}

/// Weighted F1 of a binary problem as it would read on a set whose positive class has share
/// `balance`, with each class's recall kept: every positive of `truth` weighs `balance / p`,
/// every negative `(1 − balance) / (1 − p)` (p the positives' share here), and each class's
/// F1 is weighted by its new share. NaN when `truth` lacks a class (no recall to keep).
pub fn weighted_f1_at(truth: &[bool], pred: &[bool], balance: f64) -> f64 {
    debug_assert_eq!(truth.len(), pred.len());
    let n = truth.len() as f64;
    let pos = truth.iter().filter(|&&t| t).count() as f64;
    if pos == 0.0 || pos == n {
        return f64::NAN;
    }
    let (w1, w0) = (balance * n / pos, (1.0 - balance) * n / (n - pos));
    let (mut tp, mut fp, mut tn, mut fneg) = (0.0, 0.0, 0.0, 0.0);
    for (&t, &p) in truth.iter().zip(pred) {
        match (t, p) {
            (true, true) => tp += w1,
            (true, false) => fneg += w1,
            (false, true) => fp += w0,
            (false, false) => tn += w0,
        }
    }
    let f1 = |hit: f64, miss: f64| {
        if hit + miss == 0.0 {
            0.0
        } else {
            2.0 * hit / (2.0 * hit + miss)
        }
    };
    balance * f1(tp, fp + fneg) + (1.0 - balance) * f1(tn, fp + fneg)
}

/// Fraction of (sample, label) entries predicted wrongly; rows are samples.
pub fn hamming_loss(truth: &[Vec<bool>], pred: &[Vec<bool>]) -> f64 {
    let (mut wrong, mut all) = (0u64, 0u64);
    for (t, p) in truth.iter().zip(pred) {
        debug_assert_eq!(t.len(), p.len());
        wrong += t.iter().zip(p).filter(|(a, b)| a != b).count() as u64;
        all += t.len() as u64;
    }
    if all == 0 {
        0.0
    } else {
        wrong as f64 / all as f64
    }
}

/// Mean squared error over every entry.
pub fn mse(truth: &[Vec<f32>], pred: &[Vec<f32>]) -> f64 {
    let (mut sum, mut all) = (0f64, 0u64);
    for (t, p) in truth.iter().zip(pred) {
        for (a, b) in t.iter().zip(p) {
            sum += f64::from(a - b).powi(2);
            all += 1;
        }
    }
    if all == 0 {
        0.0
    } else {
        sum / all as f64
    }
}

/// Column `j` of a row-major table.
fn column<T: Copy>(rows: &[Vec<T>], j: usize) -> Vec<T> {
    rows.iter().filter_map(|r| r.get(j).copied()).collect()
}

/// Every figure of one evaluation, for any task: per-output weighted F1 (thresholded at 0.5
/// for continuous outputs and labels), their mean, Hamming loss and MSE.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Report {
    /// Scenarios evaluated.
    pub samples: usize,
    /// Weighted F1 per output (one for the agnostic task, five directions otherwise).
    pub f1: Vec<f64>,
    /// Mean of `f1`.
    pub mean_f1: f64,
    /// Hamming loss of the thresholded predictions.
    pub hamming: f64,
    /// Mean squared error of the predictions in [0, 1] against the labels.
    pub mse: f64,
    /// Mean squared error per output (Table 5.5 gives it per direction).
    #[serde(default)]
    pub mse_per_output: Vec<f64>,
}

/// Evaluates predictions in [0, 1] against labels in [0, 1] (rows are scenarios).
pub fn report(truth: &[Vec<f32>], pred: &[Vec<f32>]) -> Report {
    let outputs = truth.first().map_or(0, Vec::len);
    let bin = |rows: &[Vec<f32>]| -> Vec<Vec<bool>> {
        rows.iter()
            .map(|r| r.iter().map(|&v| v >= 0.5).collect())
            .collect()
    };
    let (tb, pb) = (bin(truth), bin(pred));
    let f1: Vec<f64> = (0..outputs)
        .map(|j| weighted_f1(&column(&tb, j), &column(&pb, j)))
        .collect();
    let mean_f1 = if f1.is_empty() {
        0.0
    } else {
        f1.iter().sum::<f64>() / f1.len() as f64
    };
    let one = |rows: &[Vec<f32>], j: usize| -> Vec<Vec<f32>> {
        rows.iter()
            .map(|r| r.get(j).copied().into_iter().collect())
            .collect()
    };
    Report {
        samples: truth.len(),
        f1,
        mean_f1,
        hamming: hamming_loss(&tb, &pb),
        mse: mse(truth, pred),
        mse_per_output: (0..outputs)
            .map(|j| mse(&one(truth, j), &one(pred, j)))
            .collect(),
    }
}

/// One output's confusion matrix and per-class precision and recall, the classes read at 0.5:
/// a label or prediction ≥ 0.5 is "safe", the positive class, else "unsafe". The encoding is
/// [`crate::batch::target`]'s: 1.0 is a stable deletion (`agnostic.stable`) or a safe pull at
/// the known friction (`safe`), 0.0 the opposite; a continuous target is thresholded the same way.
///
/// A precision whose class is never predicted, or a recall whose class has no member in the
/// truth, is 0.0 (scikit-learn's `zero_division=0`), not NaN.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct ClassStats {
    /// Output column (0 for the agnostic task; UP, FW, BK, LF, RT for directions).
    pub output: usize,
    /// Safe in the truth, predicted safe.
    pub tp: u64,
    /// Unsafe in the truth, predicted safe.
    pub fp: u64,
    /// Unsafe in the truth, predicted unsafe.
    pub tn: u64,
    /// Safe in the truth, predicted unsafe.
    #[serde(rename = "fn")]
    pub fn_: u64,
    /// tp / (tp + fp); 0 when nothing is predicted safe.
    pub precision_safe: f64,
    /// tp / (tp + fn); 0 when nothing is safe in the truth.
    pub recall_safe: f64,
    /// tn / (tn + fn); 0 when nothing is predicted unsafe.
    pub precision_unsafe: f64,
    /// tn / (tn + fp); 0 when nothing is unsafe in the truth.
    pub recall_unsafe: f64,
}

/// `num / den`, 0 when `den` is 0.
fn ratio(num: u64, den: u64) -> f64 {
    if den == 0 {
        0.0
    } else {
        num as f64 / den as f64
    }
}

/// [`ClassStats`] per output column of `truth` (its first row's width; rows are scenarios), the
/// predictions in the same order. An entry missing from a short row is not counted.
pub fn class_stats(truth: &[Vec<f32>], pred: &[Vec<f32>]) -> Vec<ClassStats> {
    let outputs = truth.first().map_or(0, Vec::len);
    (0..outputs)
        .map(|j| {
            let mut s = ClassStats {
                output: j,
                ..ClassStats::default()
            };
            for (t, p) in truth.iter().zip(pred) {
                let (Some(&t), Some(&p)) = (t.get(j), p.get(j)) else {
                    continue;
                };
                match (t >= 0.5, p >= 0.5) {
                    (true, true) => s.tp += 1,
                    (false, true) => s.fp += 1,
                    (false, false) => s.tn += 1,
                    (true, false) => s.fn_ += 1,
                }
            }
            s.precision_safe = ratio(s.tp, s.tp + s.fp);
            s.recall_safe = ratio(s.tp, s.tp + s.fn_);
            s.precision_unsafe = ratio(s.tn, s.tn + s.fn_);
            s.recall_unsafe = ratio(s.tn, s.tn + s.fp);
            s
        })
        .collect()
}

/// Pick Any (§5.2.3): every object is declared safe to extract.
pub fn pick_any(truth: &[Vec<f32>]) -> Report {
    let pred: Vec<Vec<f32>> = truth.iter().map(|r| vec![1.0; r.len()]).collect();
    report(truth, &pred)
}

/// Random Assignment (§5.2.3): each label drawn safe or not with probability ½ (a uniform
/// value in [0, 1] for continuous labels), averaged over `rounds` assignments (100 in the
/// thesis), seeded so it repeats.
pub fn random_assignment(truth: &[Vec<f32>], continuous: bool, rounds: u32, seed: u64) -> Report {
    let mut rng = Stream::from_words(&[seed, 0x6261_7365]);
    let rounds = rounds.max(1);
    let mut acc = Report {
        samples: truth.len(),
        f1: vec![0.0; truth.first().map_or(0, Vec::len)],
        mean_f1: 0.0,
        hamming: 0.0,
        mse: 0.0,
        mse_per_output: vec![0.0; truth.first().map_or(0, Vec::len)],
    };
    for _ in 0..rounds {
        let pred: Vec<Vec<f32>> = truth
            .iter()
            .map(|r| {
                r.iter()
                    .map(|_| {
                        let u = ((rng.next_u64() >> 40) as f32) / (1u64 << 24) as f32;
                        if continuous {
                            u
                        } else {
                            f32::from(u8::from(u < 0.5))
                        }
                    })
                    .collect()
            })
            .collect();
        let r = report(truth, &pred);
        for (x, y) in acc.f1.iter_mut().zip(&r.f1) {
            *x += y / f64::from(rounds);
        }
        acc.mean_f1 += r.mean_f1 / f64::from(rounds);
        acc.hamming += r.hamming / f64::from(rounds);
        acc.mse += r.mse / f64::from(rounds);
        for (x, y) in acc.mse_per_output.iter_mut().zip(&r.mse_per_output) {
            *x += y / f64::from(rounds);
        }
    }
    acc
}

/// Bins of the expected calibration error `farm eval` reports.
pub const ECE_BINS: usize = 10;

/// Expected calibration error: the predictions (in [0, 1]) fall in `bins` equal-width bins of
/// the predicted probability (bin k holds [k/bins, (k+1)/bins); the last one holds 1 too), and
/// each bin's |mean prediction − mean observed| is weighted by its share of the entries. An
/// observed 0/1 label makes a bin's mean the observed fraction of positives; an observed
/// `p_safe` makes it the bin's mean `p_safe`. 0 for no entries (or no bins).
pub fn ece(pred: &[f64], observed: &[f64], bins: usize) -> f64 {
    debug_assert_eq!(pred.len(), observed.len());
    if bins == 0 {
        return 0.0;
    }
    // Per bin: entries, sum of predictions, sum of observations.
    let mut acc = vec![(0u64, 0f64, 0f64); bins];
    let mut all = 0u64;
    for (&p, &o) in pred.iter().zip(observed) {
        // `as usize` saturates (a negative or NaN value lands in bin 0); 1 joins the last bin.
        let k = ((p * bins as f64).floor() as usize).min(bins - 1);
        acc[k].0 += 1;
        acc[k].1 += p;
        acc[k].2 += o;
        all += 1;
    }
    if all == 0 {
        return 0.0;
    }
    acc.iter()
        .filter(|(n, _, _)| *n > 0)
        .map(|&(n, p, o)| {
            let n = n as f64;
            (n / all as f64) * (p / n - o / n).abs()
        })
        .sum()
}

/// Brier score: the mean squared difference between the predicted probabilities and the
/// observations (0/1 labels, or `p_safe`); 0 for no entries.
pub fn brier(pred: &[f64], observed: &[f64]) -> f64 {
    debug_assert_eq!(pred.len(), observed.len());
    if pred.is_empty() {
        return 0.0;
    }
    pred.iter()
        .zip(observed)
        .map(|(p, o)| (p - o).powi(2))
        .sum::<f64>()
        / pred.len() as f64
}

/// A binary model's calibration on one split, every (scenario, output) entry pooled (one per
/// scenario for the agnostic task, five for directions), [`ECE_BINS`] bins.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// Bins of the predicted probability.
    pub bins: usize,
    /// (scenario, output) entries scored.
    pub entries: usize,
    /// ECE against the nominal labels (observed: the fraction of positives per bin).
    pub ece: f64,
    /// ECE against `p_safe` (observed: the mean `p_safe` per bin), when every scored label
    /// carries one.
    pub ece_p_safe: Option<f64>,
    /// Brier score against `p_safe`, when every scored label carries one (against the nominal
    /// labels it is the report's MSE).
    pub brier_p_safe: Option<f64>,
}

/// Calibration of predictions in [0, 1] against nominal 0/1 labels and, when given, against
/// `p_safe` (rows are scenarios, in the same order).
pub fn calibration(
    pred: &[Vec<f32>],
    nominal: &[Vec<f32>],
    p_safe: Option<&[Vec<f32>]>,
) -> Calibration {
    let flat =
        |rows: &[Vec<f32>]| -> Vec<f64> { rows.iter().flatten().map(|&v| f64::from(v)).collect() };
    let (p, y) = (flat(pred), flat(nominal));
    let soft = p_safe.map(flat).filter(|s| s.len() == p.len());
    Calibration {
        bins: ECE_BINS,
        entries: p.len(),
        ece: ece(&p, &y, ECE_BINS),
        ece_p_safe: soft.as_ref().map(|s| ece(&p, s, ECE_BINS)),
        brier_p_safe: soft.as_ref().map(|s| brier(&p, s)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mse_is_reported_per_output_and_overall() {
        // Output 0 off by 0.5 on one of two rows, output 1 exact: 0.125 and 0, overall 0.0625.
        let truth = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let pred = vec![vec![0.5, 0.0], vec![0.0, 1.0]];
        let r = report(&truth, &pred);
        assert_eq!(r.mse_per_output, vec![0.125, 0.0]);
        assert!((r.mse - 0.0625).abs() < 1e-12);
    }

    #[test]
    fn weighted_f1_at_a_balance_keeps_each_classs_recall() {
        // 8 negatives, 2 positives; 7 of 8 negatives and 1 of 2 positives right.
        let truth = [vec![false; 8], vec![true; 2]].concat();
        let mut pred = vec![false; 10];
        pred[0] = true;
        pred[8] = true;
        // At its own balance (0.2) it is the plain weighted F1.
        let plain = weighted_f1(&truth, &pred);
        assert!((weighted_f1_at(&truth, &pred, 0.2) - plain).abs() < 1e-12);
        // At 0.5: positives weigh 2.5, negatives 0.625 → tp 2.5, fn 2.5, fp 0.625, tn 4.375.
        //   F1+ = 5 / (5 + 3.125) = 0.6154; F1− = 8.75 / (8.75 + 3.125) = 0.7368.
        let at = weighted_f1_at(&truth, &pred, 0.5);
        let want = 0.5 * (5.0 / 8.125) + 0.5 * (8.75 / 11.875);
        assert!((at - want).abs() < 1e-12, "{at} {want}");
        assert!(weighted_f1_at(&[true, true], &[true, false], 0.5).is_nan());
    }

    #[test]
    fn weighted_f1_on_an_imbalanced_example_matches_the_hand_computed_value() {
        // 8 negatives, 2 positives. Predictions: 7 of 8 negatives right, 1 of 2 positives.
        //   positive class: tp 1, fp 1, fn 1 → F1 = 2/(2+1+1) = 0.5
        //   negative class: tp 7, fp 1, fn 1 → F1 = 14/16 = 0.875
        //   weighted: 0.2·0.5 + 0.8·0.875 = 0.8
        let truth = [
            true, true, false, false, false, false, false, false, false, false,
        ];
        let pred = [
            true, false, true, false, false, false, false, false, false, false,
        ];
        assert!((f1_class(&truth, &pred, true) - 0.5).abs() < 1e-12);
        assert!((f1_class(&truth, &pred, false) - 0.875).abs() < 1e-12);
        assert!((weighted_f1(&truth, &pred) - 0.8).abs() < 1e-12);
        // Predicting the majority everywhere: positive F1 0, negative 16/18.
        let all_neg = [false; 10];
        assert!((weighted_f1(&truth, &all_neg) - 0.8 * 16.0 / 18.0).abs() < 1e-12);
        assert!((weighted_f1(&truth, &truth) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn hamming_loss_and_mse_match_hand_computed_values() {
        let t = vec![vec![true, false, true], vec![false, false, true]];
        let p = vec![vec![true, true, true], vec![true, false, false]];
        assert!((hamming_loss(&t, &p) - 3.0 / 6.0).abs() < 1e-12);
        let t = vec![vec![1.0f32, 0.0], vec![0.5, 0.25]];
        let p = vec![vec![0.5f32, 0.0], vec![0.5, 0.75]];
        assert!((mse(&t, &p) - (0.25 + 0.25) / 4.0).abs() < 1e-9);
    }

    #[test]
    fn baselines_behave_as_the_thesis_describes() {
        // 3 safe of 12: Pick Any gets the positive class only: F1_pos = 2·3/(6+9) = 0.4.
        let truth: Vec<Vec<f32>> = (0..12).map(|i| vec![f32::from(u8::from(i < 3))]).collect();
        let pa = pick_any(&truth);
        assert!((pa.mean_f1 - 0.25 * 0.4).abs() < 1e-12);
        let ra = random_assignment(&truth, false, 100, 1);
        assert!(ra.mean_f1 > 0.35 && ra.mean_f1 < 0.65, "{}", ra.mean_f1);
        assert!(ra.hamming > 0.35 && ra.hamming < 0.65, "{}", ra.hamming);
        // Same seed, same figure.
        assert_eq!(ra, random_assignment(&truth, false, 100, 1));
    }

    #[test]
    fn report_thresholds_continuous_values_at_one_half() {
        let truth = vec![vec![0.9f32, 0.1], vec![0.2, 0.6]];
        let pred = vec![vec![0.7f32, 0.4], vec![0.1, 0.4]];
        let r = report(&truth, &pred);
        // Output 0 all right; output 1: truth [F, T], pred [F, F] → weighted F1 ½·(2/3) + ½·0.
        assert!((r.f1[0] - 1.0).abs() < 1e-12);
        assert!((r.f1[1] - 0.5 * (2.0 / 3.0)).abs() < 1e-12);
        assert!((r.hamming - 0.25).abs() < 1e-12);
    }
    #[test]
    fn class_stats_match_hand_computed_values() {
        // Output 0 (rows: truth, prediction): safe→safe ×3, safe→unsafe ×1, unsafe→safe ×2,
        // unsafe→unsafe ×4. tp 3, fn 1, fp 2, tn 4.
        //   safe:   precision 3/5, recall 3/4; unsafe: precision 4/5, recall 4/6.
        // Output 1 is never predicted safe and has no unsafe member: tp 0, fp 0, fn 10, tn 0;
        //   precision_safe and recall_safe 0 (tp 0), precision_unsafe 0/10, recall_unsafe 0
        //   (no member).
        let pairs = [
            (1.0, 1.0),
            (1.0, 0.9),
            (0.7, 0.5),
            (1.0, 0.2),
            (0.0, 0.6),
            (0.0, 1.0),
            (0.0, 0.0),
            (0.2, 0.1),
            (0.0, 0.49),
            (0.0, 0.0),
        ];
        let truth: Vec<Vec<f32>> = pairs.iter().map(|&(t, _)| vec![t, 1.0]).collect();
        let pred: Vec<Vec<f32>> = pairs.iter().map(|&(_, p)| vec![p, 0.0]).collect();
        let s = class_stats(&truth, &pred);
        assert_eq!(s.len(), 2);
        assert_eq!(
            (s[0].output, s[0].tp, s[0].fp, s[0].tn, s[0].fn_),
            (0, 3, 2, 4, 1)
        );
        assert!((s[0].precision_safe - 0.6).abs() < 1e-12);
        assert!((s[0].recall_safe - 0.75).abs() < 1e-12);
        assert!((s[0].precision_unsafe - 0.8).abs() < 1e-12);
        assert!((s[0].recall_unsafe - 4.0 / 6.0).abs() < 1e-12);
        assert_eq!(
            (s[1].output, s[1].tp, s[1].fp, s[1].tn, s[1].fn_),
            (1, 0, 0, 0, 10)
        );
        assert_eq!(
            (
                s[1].precision_safe,
                s[1].recall_safe,
                s[1].precision_unsafe,
                s[1].recall_unsafe
            ),
            (0.0, 0.0, 0.0, 0.0)
        );
        // The matrix agrees with the report's weighted F1: safe F1 = 2·3/(6+2+1) = 2/3,
        // unsafe F1 = 2·4/(8+1+2) = 8/11, weighted by support 4 and 6.
        let r = report(&truth, &pred);
        assert!((r.f1[0] - (0.4 * 2.0 / 3.0 + 0.6 * 8.0 / 11.0)).abs() < 1e-12);
        assert!(class_stats(&[], &[]).is_empty());
        // Serialised with `fn` as the false negatives' key.
        let json = serde_json::to_value(&s[0]).unwrap();
        assert_eq!(json["fn"], 1);
        assert!(json.get("fn_").is_none());
        let back: ClassStats = serde_json::from_value(json).unwrap();
        assert_eq!(back, s[0]);
    }

    #[test]
    fn a_perfectly_calibrated_model_has_no_calibration_error() {
        // Bin 2: four predictions of 0.25, one positive; bin 7: four of 0.75, three positive.
        let pred = [0.25, 0.25, 0.25, 0.25, 0.75, 0.75, 0.75, 0.75];
        let obs = [1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0];
        assert!(ece(&pred, &obs, 10).abs() < 1e-12);
        // Exactly 0 and exactly 1, each right: bins 0 and 9.
        assert!(ece(&[0.0, 1.0], &[0.0, 1.0], 10).abs() < 1e-12);
        assert_eq!(ece(&[], &[], 10), 0.0);
        assert_eq!(brier(&[], &[]), 0.0);
    }

    #[test]
    fn ece_matches_hand_computed_values() {
        // A constant 0.9 on 50 % positives: one bin, |0.9 − 0.5| = 0.4.
        let pred = [0.9; 10];
        let obs: Vec<f64> = (0..10).map(|i| f64::from(u8::from(i % 2 == 0))).collect();
        assert!((ece(&pred, &obs, 10) - 0.4).abs() < 1e-12);
        // Three bins: bin 0 {0.05 → 0}: 0.05 · ¼; bin 1 {0.15, 0.15 → 1, 0}: |0.15 − 0.5| · ½;
        // bin 9 {0.95 → 1}: 0.05 · ¼. ECE = 0.0125 + 0.175 + 0.0125 = 0.2.
        let pred = [0.05, 0.15, 0.15, 0.95];
        let obs = [0.0, 1.0, 0.0, 1.0];
        assert!((ece(&pred, &obs, 10) - 0.2).abs() < 1e-12);
        // 1.0 joins the last bin: {1.0, 0.95} against {1, 0} → |0.975 − 0.5| = 0.475.
        assert!((ece(&[1.0, 0.95], &[1.0, 0.0], 10) - 0.475).abs() < 1e-12);
        // Against p_safe the bin's mean p_safe is the observation: {0.3, 0.3} vs {0.25, 0.35}
        // is calibrated; the same predictions against their 0/1 labels {0, 1} are off by 0.2.
        assert!(ece(&[0.3, 0.3], &[0.25, 0.35], 10).abs() < 1e-12);
        assert!((ece(&[0.3, 0.3], &[0.0, 1.0], 10) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn brier_matches_hand_computed_values() {
        // (0.1² + 0.1² + 0.6²) / 3 = 0.38 / 3.
        let pred = [0.9, 0.1, 0.6];
        assert!((brier(&pred, &[1.0, 0.0, 0.0]) - 0.38 / 3.0).abs() < 1e-12);
        // Against p_safe {0.75, 0.25, 0.5}: (0.15² + 0.15² + 0.1²) / 3 = 0.055 / 3.
        assert!((brier(&pred, &[0.75, 0.25, 0.5]) - 0.055 / 3.0).abs() < 1e-12);
        assert_eq!(brier(&[0.5, 0.25], &[0.5, 0.25]), 0.0);
    }

    #[test]
    fn calibration_pools_every_output_and_needs_p_safe_on_every_entry() {
        // Two scenarios × two outputs; predictions 0.25 / 0.75 (exact in f32).
        let pred = vec![vec![0.25f32, 0.75], vec![0.75, 0.25]];
        let nominal = vec![vec![0.0f32, 1.0], vec![1.0, 0.0]];
        let p_safe = vec![vec![0.25f32, 0.75], vec![0.5, 0.0]];
        let c = calibration(&pred, &nominal, Some(&p_safe));
        assert_eq!((c.bins, c.entries), (10, 4));
        // Bin 2 {0.25, 0.25} vs {0, 0}: 0.25 · ½; bin 7 {0.75, 0.75} vs {1, 1}: 0.25 · ½.
        assert!((c.ece - 0.25).abs() < 1e-12);
        // Bin 2 vs p_safe {0.25, 0} → mean 0.125: 0.125 · ½; bin 7 vs {0.75, 0.5} → 0.625:
        // 0.125 · ½. Brier: (0 + 0 + 0.0625 + 0.0625) / 4.
        assert!((c.ece_p_safe.unwrap() - 0.125).abs() < 1e-12);
        assert!((c.brier_p_safe.unwrap() - 0.03125).abs() < 1e-12);
        let c = calibration(&pred, &nominal, None);
        assert_eq!((c.ece_p_safe, c.brier_p_safe), (None, None));
        assert!((c.ece - 0.25).abs() < 1e-12);
    }
}
