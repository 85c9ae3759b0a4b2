//! The thesis' evaluation measures (§5.2): weighted F1 (scikit-learn's `average="weighted"`:
//! per-class F1 weighted by class support), Hamming loss, mean squared error, and the Random
//! Assignment and Pick Any baselines (§5.2.3). Pure functions over plain slices.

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
}
