//! The farm's one random-number generator, shared by the worker (scenes, noise, rendering), the
//! planner (splits, shard order) and the trainer (shuffles, initialisation, dropout).
//!
//! Counter-based streams: every draw derives from a key of words (job seed, scene key, purpose,
//! ...) and a counter, never from scheduling order, so a dataset or an epoch's order does not
//! depend on how work was split. The draws are part of the data contract: changing a constant
//! here changes every dataset, which `tests/golden.rs` catches (see ARCHITECTURE.md, "Pinned
//! outputs").

use crate::SceneKey;

/// What a stream is used for; part of its key so purposes never share draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// Scene layout (poses, patterns).
    Layout = 1,
    /// Noise options (position / dimension jitter).
    Noise = 2,
    /// Render randomisation of a scenario (colours, texture, lights).
    Render = 3,
    /// Per-scene camera jitter.
    CameraJitter = 4,
    /// Per-view depth noise.
    DepthNoise = 5,
    /// The perturbations of an ensemble rollout (`p_safe`).
    Ensemble = 6,
}

/// SplitMix64 finaliser: a bijective 64-bit mixer with full avalanche.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A deterministic stream of random numbers keyed by a tuple of integers.
#[derive(Debug, Clone)]
pub struct Stream {
    key: u64,
    counter: u64,
}

impl Stream {
    /// A stream keyed by an arbitrary list of words.
    pub fn from_words(words: &[u64]) -> Self {
        let mut key = 0x9e37_79b9_7f4a_7c15_u64;
        for w in words {
            key = mix(key ^ mix(w.wrapping_add(0x632b_e59b_d9b4_e019)));
        }
        Stream { key, counter: 0 }
    }

    /// The stream for one scene and purpose.
    pub fn for_scene(seed: u64, key: SceneKey, purpose: Purpose) -> Self {
        Self::for_scene_with(seed, key, purpose as u64, &[])
    }

    /// A stream for one scene, a purpose word and further words (target, view, ...).
    pub fn for_scene_with(seed: u64, key: SceneKey, purpose: u64, extra: &[u64]) -> Self {
        let mut words = vec![
            seed,
            key.kind as u64,
            u64::from(key.param),
            u64::from(key.ordinal),
            purpose,
        ];
        words.extend_from_slice(extra);
        Self::from_words(&words)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.counter = self.counter.wrapping_add(1);
        mix(self.key ^ mix(self.counter))
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n); `n` must be > 0.
    pub fn below(&mut self, n: u64) -> u64 {
        debug_assert!(n > 0);
        // Lemire's multiply-shift: bias below 2^-64 * n, irrelevant here.
        ((u128::from(self.next_u64()) * u128::from(n)) >> 64) as u64
    }

    /// Fisher–Yates shuffle in place.
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i as u64 + 1) as usize;
            items.swap(i, j);
        }
    }

    /// Standard normal draw (Box–Muller; one value per call keeps the stream stateless).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// A uniformly distributed unit quaternion (w, x, y, z): a normalised 4-D normal draw.
    pub fn unit_quaternion(&mut self) -> [f64; 4] {
        loop {
            let q = [self.normal(), self.normal(), self.normal(), self.normal()];
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if n > 1e-6 {
                return [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_deterministic_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(Stream::from_words(&[1, 2]), |s, _| Some(s.next_u64()))
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(Stream::from_words(&[1, 2]), |s, _| Some(s.next_u64()))
            .collect();
        let c: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(Stream::from_words(&[2, 1]), |s, _| Some(s.next_u64()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn uniform_and_normal_have_the_right_moments() {
        let mut s = Stream::from_words(&[7]);
        let n = 20_000;
        let (mut su, mut sn, mut sn2) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let u = s.uniform();
            assert!((0.0..1.0).contains(&u));
            su += u;
            let g = s.normal();
            sn += g;
            sn2 += g * g;
        }
        let n = n as f64;
        assert!((su / n - 0.5).abs() < 0.01);
        assert!((sn / n).abs() < 0.03);
        assert!((sn2 / n - 1.0).abs() < 0.05);
    }
}
