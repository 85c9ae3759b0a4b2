//! Batch normalisation, ReLU and 2×2 max pooling (stride 2, odd edges dropped) in one pass
//! over a channel-major `[C, N, H, W]` activation, forward and backward, one channel per task.
//! Training normalises with the batch's statistics (biased variance, as candle's `BatchNorm`)
//! and hands them back for the running averages; evaluation uses the running ones.

use rayon::prelude::*;

/// candle's `BatchNormConfig::default()` ε, which the reference path uses.
pub(crate) const EPS: f64 = 1e-5;

/// Per-channel (mean, biased variance).
pub(crate) type Stats = Vec<(f64, f64)>;

/// A channel-major activation's shape.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Geo {
    c: usize,
    n: usize,
    h: usize,
    w: usize,
}

impl Geo {
    pub(crate) fn new(dims: &[usize]) -> candle_core::Result<Self> {
        match dims {
            [c, n, h, w] if *h >= 2 && *w >= 2 => Ok(Geo {
                c: *c,
                n: *n,
                h: *h,
                w: *w,
            }),
            _ => candle_core::bail!("norm-relu-pool: expected [C, N, H ≥ 2, W ≥ 2], got {dims:?}"),
        }
    }
    pub(crate) fn plane(&self) -> usize {
        self.n * self.h * self.w
    }
    pub(crate) fn out_plane(&self) -> usize {
        self.n * (self.h / 2) * (self.w / 2)
    }
    /// The pooled output's dimensions.
    pub(crate) fn out_dims(&self) -> (usize, usize, usize, usize) {
        (self.c, self.n, self.h / 2, self.w / 2)
    }
}

/// Mean and biased variance of one channel's plane (two passes: sums in 16 f32 lanes per
/// block of 4 096 values, blocks summed in f64, so long planes keep their precision and the
/// loops vectorise).
fn moments(x: &[f32]) -> (f64, f64) {
    fn lanes(x: &[f32], f: impl Fn(f32) -> f32) -> f64 {
        let mut total = 0f64;
        for block in x.chunks(4096) {
            let mut acc = [0f32; 16];
            let mut it = block.chunks_exact(16);
            for c in &mut it {
                for (a, &v) in acc.iter_mut().zip(c) {
                    *a += f(v);
                }
            }
            let rest: f32 = it.remainder().iter().map(|&v| f(v)).sum();
            total += acc.iter().map(|&a| f64::from(a)).sum::<f64>() + f64::from(rest);
        }
        total
    }
    let m = x.len().max(1) as f64;
    let mean = lanes(x, |v| v) / m;
    let mf = mean as f32;
    let var = lanes(x, |v| (v - mf) * (v - mf)) / m;
    (mean, var)
}

/// Every 2×2 pooling window of one channel's plane, in output order: its four flat indices,
/// row by row (odd edges dropped).
fn windows(g: Geo) -> impl Iterator<Item = [usize; 4]> {
    let (h2, w2, hw, w) = (g.h / 2, g.w / 2, g.h * g.w, g.w);
    (0..g.n).flat_map(move |n| {
        (0..h2).flat_map(move |y| {
            let r0 = n * hw + 2 * y * w;
            (0..w2).map(move |x| {
                [
                    r0 + 2 * x,
                    r0 + 2 * x + 1,
                    r0 + w + 2 * x,
                    r0 + w + 2 * x + 1,
                ]
            })
        })
    })
}

/// Each pooling window's largest normalised value after the ReLU (`f` maps a raw value to
/// its normalised one), in output order.
fn pool_plane(x: &[f32], g: Geo, f: impl Fn(f32) -> f32, out: &mut [f32]) {
    for (o, [a, b, c, d]) in windows(g).enumerate() {
        out[o] = f(x[a]).max(f(x[b])).max(f(x[c]).max(f(x[d]))).max(0.0);
    }
}

/// The backward's routing: each window's upstream gradient to its maximum (the first, on ties)
/// where that maximum passed the ReLU, into `dz` (zeroed); returns Σdz and Σdz·x. Branch-free
/// selects: a window's maximum and its ReLU gate are coin flips to a branch predictor, and
/// branches made this loop the normalisation backward's largest cost (docs/benchmarks.md
/// "Training the MVCNN").
#[inline(never)]
fn route(x: &[f32], up: &[f32], g: Geo, scale: f32, shift: f32, dz: &mut [f32]) -> (f64, f64) {
    let (mut sdz, mut sdzx) = (0f64, 0f64);
    for (o, cand) in windows(g).enumerate() {
        let mut best = cand[0];
        let mut bv = x[best] * scale + shift;
        for &i in &cand[1..] {
            let v = x[i] * scale + shift;
            // A mask, not a branch or a select (which compiled to a branch).
            let take = usize::from(v > bv).wrapping_neg();
            best ^= (best ^ i) & take;
            bv = bv.max(v);
        }
        let d = up[o] * f32::from(u8::from(bv > 0.0));
        dz[best] = d;
        sdz += f64::from(d);
        sdzx += f64::from(d) * f64::from(x[best]);
    }
    (sdz, sdzx)
}

/// The forward pass: `x` `[C, N, H, W]` → `[C, N, H/2, W/2]`, normalised by `running`
/// (evaluation) or by the batch's own statistics, which it returns (training).
pub(crate) fn forward(
    x: &[f32],
    g: Geo,
    gamma: &[f32],
    beta: &[f32],
    running: Option<(&[f32], &[f32])>,
) -> (Vec<f32>, Stats) {
    let (plane, out_plane) = (g.plane(), g.out_plane());
    let mut out = vec![0f32; g.c * out_plane];
    let stats: Stats = out
        .par_chunks_mut(out_plane.max(1))
        .enumerate()
        .map(|(c, dst)| {
            let src = &x[c * plane..(c + 1) * plane];
            let (mean, var) = match running {
                None => moments(src),
                Some((rm, rv)) => (f64::from(rm[c]), f64::from(rv[c])),
            };
            let scale = f64::from(gamma[c]) * (1.0 / (var + EPS).sqrt());
            let shift = f64::from(beta[c]) - mean * scale;
            let (scale, shift) = (scale as f32, shift as f32);
            pool_plane(src, g, |v| v * scale + shift, dst);
            (mean, var)
        })
        .collect();
    (out, stats)
}

/// The training backward pass from the pooled output's gradient `dout`: the input's
/// gradient and Σ over each channel of dγ and dβ.
pub(crate) fn backward(
    x: &[f32],
    g: Geo,
    gamma: &[f32],
    beta: &[f32],
    stats: &Stats,
    dout: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (plane, out_plane) = (g.plane(), g.out_plane());
    let m = plane.max(1) as f64;
    let mut dx = vec![0f32; g.c * plane];
    let sums: Vec<(f32, f32)> = dx
        .par_chunks_mut(plane.max(1))
        .enumerate()
        .map(|(c, dxc)| {
            let src = &x[c * plane..(c + 1) * plane];
            let up = &dout[c * out_plane..(c + 1) * out_plane];
            let (mean, var) = stats[c];
            let inv = 1.0 / (var + EPS).sqrt();
            // The forward's own affine map, so the same window maxima and the same ReLU gates.
            let scale = f64::from(gamma[c]) * inv;
            let shift = f64::from(beta[c]) - mean * scale;
            // dz, the gradient at the normalised value, lands on each window's maximum where
            // it passed the ReLU; Σdz and Σdz·x are taken there, the only places dz is not 0.
            let (sdz, sdzx) = route(src, up, g, scale as f32, shift as f32, dxc);
            // Σdz·x̂ = inv·(Σdz·x − mean·Σdz).
            let sdzx = inv * (sdzx - mean * sdz);
            let (a, b) = (sdz / m, sdzx / m);
            // dx = scale·(dz − a − x̂·b), as one affine map of (dz, x).
            let ka = scale as f32;
            let kb = (-scale * inv * b) as f32;
            let kc = (scale * (inv * b * mean - a)) as f32;
            for (d, &v) in dxc.iter_mut().zip(src) {
                *d = ka * *d + kb * v + kc;
            }
            (sdzx as f32, sdz as f32)
        })
        .collect();
    let (dgamma, dbeta) = sums.into_iter().unzip();
    (dx, dgamma, dbeta)
}
