//! The split planner's tests: proportions, stratification, determinism, balancing, and the
//! class-grouped search against a scan of every pair.

use super::*;
use farm_schemas::rng::Stream;

/// Synthetic labels: `n` scenes of 2–20 scenarios, stable with probability `p`.
fn synthetic(n: u64, p: f64, seed: u64) -> Vec<ScenarioClass> {
    let mut s = Stream::from_words(&[seed]);
    let mut out = Vec::new();
    for scene in 0..n {
        let k = 2 + s.below(19) as u32;
        for target in 0..k {
            out.push(ScenarioClass {
                scene: SceneId(scene),
                target,
                stable: s.uniform() < p,
            });
        }
    }
    out
}

#[test]
fn splits_are_scene_disjoint_proportioned_and_stratified() {
    let data = synthetic(2000, 0.57, 1);
    let plan = plan(7, &data, &SplitConfig::default()).unwrap();
    assert_eq!(plan.scenes.len(), 2000);
    let per: Vec<u64> = plan.stats.iter().map(|s| s.scenes).collect();
    assert_eq!(per, vec![1400, 300, 300]);
    for st in &plan.stats {
        let gap = (st.stable_fraction() - plan.overall_stable_fraction).abs() * 100.0;
        assert!(gap <= 1.0, "gap {gap} pp");
    }
    // Every scenario is kept in exactly the split of its scene.
    let mut seen = std::collections::BTreeSet::new();
    for (split, list) in &plan.kept {
        for (scene, target) in list {
            assert_eq!(plan.scenes[scene], *split);
            assert!(seen.insert((*scene, *target)));
        }
    }
    assert_eq!(seen.len(), data.len());
}

#[test]
fn plans_are_deterministic_and_independent_of_input_order() {
    let data = synthetic(300, 0.4, 2);
    let mut rev = data.clone();
    rev.reverse();
    let a = plan(3, &data, &SplitConfig::default()).unwrap();
    let b = plan(3, &rev, &SplitConfig::default()).unwrap();
    let c = plan(4, &data, &SplitConfig::default()).unwrap();
    assert_eq!(a, b);
    assert_ne!(a.scenes, c.scenes);
}

#[test]
fn equal_balance_is_exactly_half_and_reports_drops() {
    let data = synthetic(500, 0.7, 3);
    let cfg = SplitConfig {
        balance: Balance::Equal,
        ..Default::default()
    };
    let plan = plan(5, &data, &cfg).unwrap();
    let mut dropped = 0;
    for st in &plan.stats {
        assert_eq!(st.stable * 2, st.scenarios, "{st:?}");
        dropped += st.dropped;
    }
    assert_eq!(dropped as usize, plan.dropped.len());
    let kept: usize = plan.kept.values().map(Vec::len).sum();
    assert_eq!(kept + plan.dropped.len(), data.len());
}

/// The search as first written: every pair of scenes scanned for every swap.
fn scan_every_pair(
    members: &[Vec<(u32, u32)>],
    counts: &mut [(i64, i64); 3],
    overall: f64,
    tol: f64,
) -> Vec<(usize, usize, usize, usize)> {
    let mut m = members.to_vec();
    let mut swaps = Vec::new();
    for _ in 0..MAX_SWAPS {
        let current = gap_of(counts, overall);
        if current <= tol {
            break;
        }
        let mut best: Option<(f64, usize, usize, usize, usize)> = None;
        for a in 0..3 {
            for b in a + 1..3 {
                for (ia, &(sa, na)) in m[a].iter().enumerate() {
                    for (ib, &(sb, nb)) in m[b].iter().enumerate() {
                        if sa * nb == sb * na && na == nb {
                            continue;
                        }
                        let mut c = *counts;
                        c[a].0 += sb as i64 - sa as i64;
                        c[a].1 += nb as i64 - na as i64;
                        c[b].0 += sa as i64 - sb as i64;
                        c[b].1 += na as i64 - nb as i64;
                        let g = gap_of(&c, overall);
                        if g < current - 1e-12 && best.is_none_or(|(bg, ..)| g < bg) {
                            best = Some((g, a, ia, b, ib));
                        }
                    }
                }
            }
        }
        let Some((_, a, ia, b, ib)) = best else { break };
        let ((sa, na), (sb, nb)) = (m[a][ia], m[b][ib]);
        counts[a].0 += sb as i64 - sa as i64;
        counts[a].1 += nb as i64 - na as i64;
        counts[b].0 += sa as i64 - sb as i64;
        counts[b].1 += na as i64 - nb as i64;
        m[a][ia] = (sb, nb);
        m[b][ib] = (sa, na);
        swaps.push((a, ia, b, ib));
    }
    swaps
}

#[test]
fn the_class_grouped_search_makes_exactly_the_swaps_of_a_scan_of_every_pair() {
    let mut r = Stream::from_words(&[47, 49]);
    let mut searched = 0;
    for case in 0..60 {
        // Skewed splits (so there is something to fix), few or many classes.
        let sizes = [
            20 + r.below(60) as usize,
            3 + r.below(25) as usize,
            3 + r.below(25) as usize,
        ];
        let max_n = 1 + r.below(if case % 2 == 0 { 3 } else { 12 });
        let p = [0.2 + 0.6 * r.uniform(), r.uniform(), r.uniform()];
        let members: Vec<Vec<(u32, u32)>> = (0..3)
            .map(|s| {
                (0..sizes[s])
                    .map(|_| {
                        let n = 1 + r.below(max_n);
                        let st = (0..n).filter(|_| r.uniform() < p[s]).count() as u32;
                        (st, n as u32)
                    })
                    .collect()
            })
            .collect();
        let mut counts = [(0i64, 0i64); 3];
        for (s, m) in members.iter().enumerate() {
            for (st, n) in m {
                counts[s].0 += *st as i64;
                counts[s].1 += *n as i64;
            }
        }
        let total: (i64, i64) = counts.iter().fold((0, 0), |t, c| (t.0 + c.0, t.1 + c.1));
        let overall = total.0 as f64 / total.1 as f64;
        let tol = [0.0, 0.002, 0.01][case % 3];
        let (mut c1, mut c2) = (counts, counts);
        let fast = local_search(&members, &mut c1, overall, tol);
        let slow = scan_every_pair(&members, &mut c2, overall, tol);
        assert_eq!(fast, slow, "case {case}");
        assert_eq!(c1, c2, "case {case}");
        searched += fast.len();
    }
    assert!(searched > 100, "the cases made swaps: {searched}");
}

#[test]
fn tiny_inputs_are_sensible() {
    let one = [ScenarioClass {
        scene: SceneId(9),
        target: 0,
        stable: true,
    }];
    let p = plan(1, &one, &SplitConfig::default()).unwrap();
    assert_eq!(p.scenes[&SceneId(9)], Split::Train);
    assert_eq!(p.stats[0].scenarios, 1);
    let eq = plan(
        1,
        &one,
        &SplitConfig {
            balance: Balance::Equal,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(eq.stats[0].scenarios, 0);
    assert_eq!(eq.dropped, vec![(SceneId(9), 0)]);
    let empty = plan(1, &[], &SplitConfig::default()).unwrap();
    assert!(empty.scenes.is_empty());
    let bad = SplitConfig {
        fractions: [0.5, 0.5, 0.5],
        ..Default::default()
    };
    assert!(plan(1, &one, &bad)
        .unwrap_err()
        .to_string()
        .contains("split.fractions"));
}

/// Balancing as first written: each split's classes sorted by (hash, scene, target) and the
/// first `n` of each kept.
fn balance_by_sorting(seed: u64, p: &SplitPlan, data: &[ScenarioClass]) -> SplitPlan {
    let mut out = p.clone();
    out.dropped.clear();
    for (i, split) in Split::ALL.iter().enumerate() {
        let mut list: Vec<ScenarioClass> = data
            .iter()
            .filter(|s| p.scenes[&s.scene] == *split)
            .copied()
            .collect();
        list.sort_by_key(|s| (s.scene, s.target));
        let n_stable = list.iter().filter(|s| s.stable).count();
        let n = n_stable.min(list.len() - n_stable);
        let mut keep = Vec::new();
        for want in [true, false] {
            let mut class: Vec<(u64, ScenarioClass)> = list
                .iter()
                .filter(|s| s.stable == want)
                .map(|s| {
                    let h = Stream::from_words(&[seed, s.scene.0, u64::from(s.target), 0xba1])
                        .next_u64();
                    (h, *s)
                })
                .collect();
            class.sort_by_key(|(h, s)| (*h, s.scene, s.target));
            out.dropped
                .extend(class[n..].iter().map(|(_, s)| (s.scene, s.target)));
            keep.extend(class[..n].iter().map(|(_, s)| *s));
        }
        keep.sort_by_key(|s| (s.scene, s.target));
        out.stats[i].dropped = (list.len() - keep.len()) as u64;
        out.stats[i].scenarios = keep.len() as u64;
        out.stats[i].stable = keep.iter().filter(|s| s.stable).count() as u64;
        out.kept
            .insert(*split, keep.iter().map(|s| (s.scene, s.target)).collect());
    }
    out.dropped.sort();
    out
}

#[test]
fn the_histogram_cut_keeps_exactly_what_sorting_every_scenario_keeps() {
    let eq = SplitConfig {
        balance: Balance::Equal,
        ..Default::default()
    };
    for (case, (n, p)) in [(1, 0.5), (7, 0.9), (300, 0.3), (2000, 0.7), (5000, 0.55)]
        .into_iter()
        .enumerate()
    {
        let data = synthetic(n, p, 40 + case as u64);
        let seed = 9 + case as u64;
        let unbalanced = plan(seed, &data, &SplitConfig::default()).unwrap();
        let want = balance_by_sorting(seed, &unbalanced, &data);
        let got = plan(seed, &data, &eq).unwrap();
        assert_eq!(got, want, "case {case}: {n} scenes, p = {p}");
    }
}
