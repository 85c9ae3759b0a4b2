//! The stratified sample behind `--simulation-limit` and a suite's `simulation_sample`: equal
//! per (scene type, size parameter), spread over each stratum's scenes, deterministic.

use std::collections::BTreeMap;

use farm_schemas::rng::Stream;
use farm_schemas::SceneKind;

/// A key word of [`stratified_sample`]'s streams, so they share no draws with another purpose
/// seeded by the same number ("strata").
const STRATA: u64 = 0x7374_7261_7461;

/// A deterministic stratified sample of at most `n` of `items` (each a scenario's scene type,
/// size parameter and scene id), as indices into `items` in ascending order; every index when
/// `n` ≥ `items.len()`.
///
/// Each (type, parameter) stratum gets the same number of scenarios, as equal as `n` allows:
/// `n` is dealt one at a time round the strata that still have scenarios left (a small
/// stratum gives what it has, the rest go to the others), the deal starting from a shuffled
/// stratum order so the remainder favours no scene type. Within a stratum the scenarios are
/// spread over its scenes: the scenes in a shuffled order, one scenario of each (drawn at
/// random within the scene), then a second of each, and so on. Every draw comes from a
/// [`Stream`] keyed by `seed` (and the stratum), so the same items and seed give the same
/// sample, and a stratum's scenes are chosen whatever the other strata hold.
pub fn stratified_sample(items: &[(SceneKind, u32, u64)], n: usize, seed: u64) -> Vec<usize> {
    if n >= items.len() {
        return (0..items.len()).collect();
    }
    // Per stratum (in key order), per scene (in id order): its scenarios' indices.
    type Stratum = (SceneKind, u32);
    let mut strata: BTreeMap<Stratum, BTreeMap<u64, Vec<usize>>> = BTreeMap::new();
    for (i, &(kind, param, scene)) in items.iter().enumerate() {
        strata
            .entry((kind, param))
            .or_default()
            .entry(scene)
            .or_default()
            .push(i);
    }
    let strata: Vec<(Stratum, Vec<Vec<usize>>)> = strata
        .into_iter()
        .map(|(key, scenes)| (key, scenes.into_values().collect()))
        .collect();
    let sizes: Vec<usize> = strata
        .iter()
        .map(|(_, scenes)| scenes.iter().map(Vec::len).sum())
        .collect();
    // Deal the quota.
    let mut order: Vec<usize> = (0..strata.len()).collect();
    Stream::from_words(&[seed, STRATA]).shuffle(&mut order);
    let mut quota = vec![0usize; strata.len()];
    let mut left = n;
    while left > 0 {
        let mut dealt = false;
        for &k in &order {
            if left > 0 && quota[k] < sizes[k] {
                quota[k] += 1;
                left -= 1;
                dealt = true;
            }
        }
        if !dealt {
            break;
        }
    }
    // Spread each stratum's quota over its scenes.
    let mut out = Vec::with_capacity(n);
    for (((kind, param), scenes), &want) in strata.iter().zip(&quota) {
        let mut rng = Stream::from_words(&[seed, STRATA, *kind as u64, u64::from(*param)]);
        let mut scenes = scenes.clone();
        rng.shuffle(&mut scenes);
        for scene in &mut scenes {
            rng.shuffle(scene);
        }
        let mut taken = 0;
        let mut depth = 0;
        while taken < want {
            for scene in &scenes {
                if taken < want {
                    if let Some(&i) = scene.get(depth) {
                        out.push(i);
                        taken += 1;
                    }
                }
            }
            depth += 1;
        }
    }
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `scenes` scenes of `per` scenarios for each (kind, param); scene ids in order.
    fn items(strata: &[(SceneKind, u32, u64, usize)]) -> Vec<(SceneKind, u32, u64)> {
        let mut id = 0;
        let mut out = Vec::new();
        for &(kind, param, scenes, per) in strata {
            for _ in 0..scenes {
                for _ in 0..per {
                    out.push((kind, param, id));
                }
                id += 1;
            }
        }
        out
    }

    fn count(
        items: &[(SceneKind, u32, u64)],
        picked: &[usize],
    ) -> BTreeMap<(SceneKind, u32), usize> {
        let mut c = BTreeMap::new();
        for &i in picked {
            *c.entry((items[i].0, items[i].1)).or_insert(0) += 1;
        }
        c
    }

    #[test]
    fn the_stratified_sample_takes_as_many_from_every_stratum_as_it_can() {
        use SceneKind::{Clutter, Jenga, Tower};
        // Strata of 10, 60, 40 and 90 scenarios (ids grow with the parameter, as a job's do).
        let all = items(&[
            (Tower, 2, 5, 2),
            (Clutter, 3, 20, 3),
            (Jenga, 5, 4, 10),
            (Jenga, 6, 6, 15),
        ]);
        let picked = stratified_sample(&all, 40, 9);
        assert_eq!(picked.len(), 40);
        assert!(
            picked.windows(2).all(|w| w[0] < w[1]),
            "ascending, distinct"
        );
        let c = count(&all, &picked);
        assert!(c.values().all(|&k| k == 10), "{c:?}");
        // 70: the tower stratum gives its 10, the other three 20 each.
        let c = count(&all, &stratified_sample(&all, 70, 9));
        assert_eq!(c[&(Tower, 2)], 10, "{c:?}");
        assert!(
            [(Clutter, 3), (Jenga, 5), (Jenga, 6)]
                .iter()
                .all(|k| c[k] == 20),
            "{c:?}"
        );
        // 42 = 4 · 10 + 2: two strata get one more, the rest 10.
        let c = count(&all, &stratified_sample(&all, 42, 9));
        let mut sizes: Vec<usize> = c.values().copied().collect();
        sizes.sort_unstable();
        assert_eq!(sizes, vec![10, 10, 11, 11], "{c:?}");
        // The first N in id order would have been all tower and clutter.
        assert!(c.contains_key(&(Jenga, 6)));
    }

    #[test]
    fn the_stratified_sample_spreads_over_scenes_and_repeats() {
        use SceneKind::Jenga;
        // One stratum of 6 scenes × 10 scenarios: 12 picks are two per scene.
        let all = items(&[(Jenga, 5, 6, 10)]);
        let picked = stratified_sample(&all, 12, 3);
        let mut per_scene: BTreeMap<u64, usize> = BTreeMap::new();
        for &i in &picked {
            *per_scene.entry(all[i].2).or_insert(0) += 1;
        }
        assert_eq!(per_scene.len(), 6);
        assert!(per_scene.values().all(|&k| k == 2), "{per_scene:?}");
        // 4 picks: four different scenes.
        let picked4 = stratified_sample(&all, 4, 3);
        let scenes: std::collections::BTreeSet<u64> = picked4.iter().map(|&i| all[i].2).collect();
        assert_eq!(scenes.len(), 4);
        // Deterministic; another seed draws another sample; not simply the first scenarios.
        assert_eq!(picked, stratified_sample(&all, 12, 3));
        assert_ne!(picked, stratified_sample(&all, 12, 4));
        assert_ne!(picked4, vec![0, 10, 20, 30]);
        // Enough for everything: everything, in order; nothing asked: nothing.
        assert_eq!(stratified_sample(&all, 60, 3), (0..60).collect::<Vec<_>>());
        assert_eq!(stratified_sample(&all, 100, 3).len(), 60);
        assert!(stratified_sample(&all, 0, 3).is_empty());
        assert!(stratified_sample(&[], 5, 3).is_empty());
    }
}
