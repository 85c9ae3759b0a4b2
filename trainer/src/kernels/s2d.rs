//! The small model's 2×2 space-to-depth as a custom op that also changes the layout:
//! `[N, C, H, W]` → channel-major `[4C, N, H/2, W/2]`, channel `4c + 2·(y mod 2) + x mod 2`
//! (candle's `pixel_unshuffle` order). One pass per output channel in parallel, where candle's
//! reshape–permute–reshape was a single-threaded strided copy.

use candle_core::{CpuStorage, CustomOp1, Layout, Shape, Tensor};
use rayon::prelude::*;

use super::{slice, with_data};

/// The op.
pub(crate) struct SpaceToDepth;

fn dims(d: &[usize]) -> candle_core::Result<(usize, usize, usize, usize)> {
    match d {
        [n, c, h, w] if h % 2 == 0 && w % 2 == 0 => Ok((*n, *c, *h, *w)),
        _ => candle_core::bail!("space-to-depth: expected [N, C, even H, even W], got {d:?}"),
    }
}

/// Source index of output (channel `o`, image `n`, pixel `i`) in `[N, C, H, W]`.
fn source(o: usize, n: usize, i: usize, (c, h, w): (usize, usize, usize)) -> usize {
    let (ci, dy, dx) = (o / 4, (o / 2) % 2, o % 2);
    let (y, x) = (i / (w / 2), i % (w / 2));
    ((n * c + ci) * h + 2 * y + dy) * w + 2 * x + dx
}

impl CustomOp1 for SpaceToDepth {
    fn name(&self) -> &'static str {
        "farm-space-to-depth"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let (n, c, h, w) = dims(l.dims())?;
        let x = slice(s, l, "space-to-depth input")?;
        let q = (h / 2) * (w / 2);
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut((n * q).max(1))
            .enumerate()
            .for_each(|(o, plane)| {
                for (ni, img) in plane.chunks_mut(q.max(1)).enumerate() {
                    for (i, v) in img.iter_mut().enumerate() {
                        *v = x[source(o, ni, i, (c, h, w))];
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((4 * c, n, h / 2, w / 2))))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        let (n, c, h, w) = dims(arg.dims())?;
        let q = (h / 2) * (w / 2);
        let dx = with_data(grad, "space-to-depth gradient", |g| {
            let mut dx = vec![0f32; g.len()];
            // Image by image in parallel: each writes only its own `[C, H, W]`.
            dx.par_chunks_mut((c * h * w).max(1))
                .enumerate()
                .for_each(|(ni, img)| {
                    for o in 0..4 * c {
                        for i in 0..q {
                            img[source(o, 0, i, (c, h, w))] = g[(o * n + ni) * q + i];
                        }
                    }
                });
            Ok(dx)
        })?;
        Ok(Some(Tensor::from_vec(dx, arg.shape(), arg.device())?))
    }
}
