//! Owns the scene-resampled bootstrap: a 95 % interval for a figure averaged over training
//! seeds, each round drawing whole scenes (every scenario of a drawn scene together, so the
//! scenarios' dependence within a scene widens the interval as it should), on the farm's one
//! random generator, `farm_schemas::rng`.

use std::collections::BTreeMap;

use farm_schemas::rng::Stream;
use serde::{Deserialize, Serialize};

/// A closed interval of a figure.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Interval {
    /// Lower end (the 2.5th percentile of the bootstrap distribution).
    pub lo: f64,
    /// Upper end (the 97.5th percentile).
    pub hi: f64,
}

impl Interval {
    /// The interval of nothing: both ends NaN (what [`by_scene`] returns when it cannot draw).
    pub const NAN: Interval = Interval {
        lo: f64::NAN,
        hi: f64::NAN,
    };

    /// Whether `x` lies in [lo, hi] (false for a NaN interval or a NaN `x`).
    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    /// hi − lo (NaN for a NaN interval).
    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }
}

/// A word of the stream's key, so the bootstrap never shares draws with another purpose
/// seeded by the same number ("boot").
const PURPOSE: u64 = 0x626f_6f74;

/// The `q`-quantile (0 ≤ q ≤ 1) of sorted `v` by linear interpolation between the closest
/// ranks (numpy's default, `method="linear"`); `v` must not be empty.
fn quantile(v: &[f64], q: f64) -> f64 {
    let h = q * (v.len() - 1) as f64;
    let (i, frac) = (h.floor() as usize, h - h.floor());
    match v.get(i + 1) {
        Some(&next) if frac > 0.0 => v[i] + frac * (next - v[i]),
        _ => v[i],
    }
}

/// 95 % percentile interval of the mean over training seeds of `metric`, each bootstrap round
/// resampling the SCENES (not scenarios) with replacement; every scenario of a drawn scene comes
/// along, all seeds scored on the same draw.
///
/// `scenes[i]` is scenario `i`'s scene id, `truth[i]` its label row, and each `preds[s][i]` the
/// prediction row of training seed `s` (`metric(truth, pred)` scores one seed, e.g.
/// `|t, p| metrics::report(t, p).mean_f1`). A round draws as many scenes as there are distinct
/// ones, uniformly with replacement, gathers their scenarios (a scene drawn twice counts
/// twice), scores every seed on them and keeps the mean over seeds; the interval is the 2.5th
/// and 97.5th percentile of the `rounds` means (linear interpolation between ranks).
///
/// The draws come from a [`Stream`] keyed by `seed` alone: the same inputs and seed give the
/// same interval, bit for bit. Returns [`Interval::NAN`] when there is nothing to draw or
/// score: no scenario, no seed, `rounds` 0, or `scenes`, `truth` and a seed's predictions of
/// different lengths. A round whose metric is NaN sorts above every number (`f64::total_cmp`).
pub fn by_scene<F: Fn(&[Vec<f32>], &[Vec<f32>]) -> f64>(
    scenes: &[u64],
    truth: &[Vec<f32>],
    preds: &[&[Vec<f32>]],
    metric: F,
    rounds: usize,
    seed: u64,
) -> Interval {
    if scenes.is_empty()
        || preds.is_empty()
        || rounds == 0
        || scenes.len() != truth.len()
        || preds.iter().any(|p| p.len() != truth.len())
    {
        return Interval::NAN;
    }
    // Scenario indices per scene, scenes in id order (the draw does not depend on row order
    // beyond that).
    let mut groups: BTreeMap<u64, Vec<usize>> = BTreeMap::new();
    for (i, &s) in scenes.iter().enumerate() {
        groups.entry(s).or_default().push(i);
    }
    let groups: Vec<Vec<usize>> = groups.into_values().collect();
    let mut rng = Stream::from_words(&[seed, PURPOSE]);
    let mut means = Vec::with_capacity(rounds);
    let mut picked: Vec<usize> = Vec::with_capacity(scenes.len());
    for _ in 0..rounds {
        picked.clear();
        for _ in 0..groups.len() {
            let g = rng.below(groups.len() as u64) as usize;
            picked.extend(&groups[g]);
        }
        let t: Vec<Vec<f32>> = picked.iter().map(|&i| truth[i].clone()).collect();
        let sum: f64 = preds
            .iter()
            .map(|p| {
                let p: Vec<Vec<f32>> = picked.iter().map(|&i| p[i].clone()).collect();
                metric(&t, &p)
            })
            .sum();
        means.push(sum / preds.len() as f64);
    }
    means.sort_by(f64::total_cmp);
    Interval {
        lo: quantile(&means, 0.025),
        hi: quantile(&means, 0.975),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::report;

    fn wf1(t: &[Vec<f32>], p: &[Vec<f32>]) -> f64 {
        report(t, p).mean_f1
    }

    /// Scene ids, truth rows, and prediction rows per seed.
    type Case = (Vec<u64>, Vec<Vec<f32>>, Vec<Vec<Vec<f32>>>);

    /// `scenes` scenes of `per` scenarios each; the truth alternates safe / unsafe within a
    /// scene; seed `s` gets scene `k` entirely wrong when `wrong(s, k)`.
    fn case(scenes: u64, per: usize, seeds: usize, wrong: impl Fn(usize, u64) -> bool) -> Case {
        let mut ids = Vec::new();
        let mut truth = Vec::new();
        for k in 0..scenes {
            for j in 0..per {
                ids.push(k);
                truth.push(vec![f32::from(u8::from(j.is_multiple_of(2)))]);
            }
        }
        let preds = (0..seeds)
            .map(|s| {
                ids.iter()
                    .zip(&truth)
                    .map(|(&k, t)| {
                        if wrong(s, k) {
                            vec![1.0 - t[0]]
                        } else {
                            t.clone()
                        }
                    })
                    .collect()
            })
            .collect();
        (ids, truth, preds)
    }

    #[test]
    fn the_interval_contains_the_point_estimate() {
        // 30 scenes of 4; seed 0 gets every 4th scene wrong, seed 1 every 5th.
        let (ids, truth, preds) = case(30, 4, 2, |s, k| k % (4 + s as u64) == 1);
        let refs: Vec<&[Vec<f32>]> = preds.iter().map(Vec::as_slice).collect();
        let point = refs.iter().map(|p| wf1(&truth, p)).sum::<f64>() / 2.0;
        let ci = by_scene(&ids, &truth, &refs, wf1, 1000, 7);
        assert!(ci.contains(point), "{point} outside {ci:?}");
        assert!(ci.lo < ci.hi, "a non-trivial case has a spread: {ci:?}");
        assert!(ci.lo > 0.5 && ci.hi <= 1.0, "{ci:?}");
    }

    #[test]
    fn perfect_predictions_give_one_to_one() {
        let (ids, truth, preds) = case(12, 3, 3, |_, _| false);
        let refs: Vec<&[Vec<f32>]> = preds.iter().map(Vec::as_slice).collect();
        assert_eq!(
            by_scene(&ids, &truth, &refs, wf1, 200, 0),
            Interval { lo: 1.0, hi: 1.0 }
        );
    }

    #[test]
    fn the_same_seed_gives_the_same_interval_and_another_seed_another() {
        let (ids, truth, preds) = case(20, 5, 2, |s, k| (k + s as u64).is_multiple_of(3));
        let refs: Vec<&[Vec<f32>]> = preds.iter().map(Vec::as_slice).collect();
        let a = by_scene(&ids, &truth, &refs, wf1, 300, 11);
        assert_eq!(a, by_scene(&ids, &truth, &refs, wf1, 300, 11));
        assert_ne!(a, by_scene(&ids, &truth, &refs, wf1, 300, 12));
    }

    #[test]
    fn every_scenario_of_a_drawn_scene_comes_along() {
        // Scene k has k + 1 scenarios; each truth row carries (scene, position in the scene).
        let mut ids = Vec::new();
        let mut truth = Vec::new();
        for k in 0..8u64 {
            for j in 0..=k {
                ids.push(k);
                truth.push(vec![k as f32, j as f32]);
            }
        }
        let rows = truth.clone();
        let check = |t: &[Vec<f32>], p: &[Vec<f32>]| -> f64 {
            // The rows come scene by scene, each scene whole and in its own order.
            let mut at = 0;
            let mut draws = 0;
            while at < t.len() {
                let k = t[at][0] as usize;
                for j in 0..=k {
                    assert_eq!(t[at + j], vec![k as f32, j as f32], "{t:?}");
                }
                at += k + 1;
                draws += 1;
            }
            assert_eq!(draws, 8, "as many scenes drawn as there are");
            assert_eq!(t, p, "predictions drawn with their scenarios");
            1.0
        };
        let ci = by_scene(&ids, &truth, &[&rows, &rows], check, 50, 3);
        assert_eq!(ci, Interval { lo: 1.0, hi: 1.0 });
    }

    #[test]
    fn resampling_scenes_is_wider_than_resampling_scenarios_when_scenes_hang_together() {
        // 20 scenes of 10: a seed gets a whole scene right or wrong. Drawn by scene, each round
        // holds ~20 independent right-or-wrong units; drawn by scenario (every scenario its
        // own scene), ~200: the scene draw must be clearly wider.
        let (ids, truth, preds) = case(20, 10, 1, |_, k| k.is_multiple_of(4));
        let refs: Vec<&[Vec<f32>]> = preds.iter().map(Vec::as_slice).collect();
        let scenes = by_scene(&ids, &truth, &refs, wf1, 1000, 5);
        let alone: Vec<u64> = (0..ids.len() as u64).collect();
        let scenarios = by_scene(&alone, &truth, &refs, wf1, 1000, 5);
        assert!(
            scenes.width() > 2.0 * scenarios.width(),
            "by scene {scenes:?}, by scenario {scenarios:?}"
        );
    }

    #[test]
    fn nothing_to_draw_is_a_nan_interval() {
        let t = vec![vec![1.0f32]];
        let nan = |ci: Interval| ci.lo.is_nan() && ci.hi.is_nan();
        assert!(nan(by_scene(&[], &[], &[&[]], wf1, 100, 0)));
        assert!(nan(by_scene(&[0], &t, &[], wf1, 100, 0)));
        assert!(nan(by_scene(&[0], &t, &[&t], wf1, 0, 0)));
        assert!(nan(by_scene(&[0, 1], &t, &[&t], wf1, 100, 0)));
        assert!(nan(by_scene(&[0], &t, &[&[]], wf1, 100, 0)));
        assert!(!Interval::NAN.contains(0.0));
    }

    #[test]
    fn quantiles_interpolate_between_ranks() {
        let v = [0.0, 1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.0), 0.0);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert!((quantile(&v, 0.025) - 0.1).abs() < 1e-12);
        assert!((quantile(&v, 0.975) - 3.9).abs() < 1e-12);
        assert_eq!(quantile(&[2.5], 0.975), 2.5);
    }
}
