//! The small MVCNN's CPU kernels as candle custom ops: one op per convolution block
//! ([`block`]: a stride-1 convolution as chunked im2col and matrix products, [`conv`], then
//! batch normalisation, ReLU and 2×2 max pooling in one pass, [`norm`]) and the model's
//! space-to-depth ([`s2d`]). Why: candle runs each of those as several single-threaded
//! element-wise passes with a temporary per pass, and the step spent most of its time there
//! (docs/benchmarks.md "Training the MVCNN"); these keep candle's autograd, optimiser and
//! checkpoints, and do the arithmetic in a few multi-threaded passes.
//!
//! Between the blocks activations are kept channel-major, `[C, N, H, W]` ("CNHW"): batch
//! statistics then read one contiguous plane per channel, and a convolution's matrix product
//! covers many images at once. Every reduction is split into fixed chunks that depend on the
//! shapes only and summed in chunk order, so results do not depend on the number of threads.

pub(crate) mod block;
pub(crate) mod conv;
pub(crate) mod gemm;
pub(crate) mod norm;
pub(crate) mod s2d;

use candle_core::{CpuStorage, Layout, Storage, Tensor};

/// The contiguous f32 data a custom op's argument holds.
fn slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> candle_core::Result<&'a [f32]> {
    let data = s.as_slice::<f32>()?;
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&data[a..b]),
        None => candle_core::bail!("{what}: expected a contiguous f32 tensor"),
    }
}

/// Runs `f` on a CPU tensor's contiguous f32 data (a copy only if it is not contiguous).
fn with_data<R>(
    t: &Tensor,
    what: &str,
    f: impl FnOnce(&[f32]) -> candle_core::Result<R>,
) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        Storage::Cpu(cpu) => f(slice(cpu, layout, what)?),
        _ => candle_core::bail!("{what}: the fast kernels run on the CPU only"),
    }
}

/// Splits `n` images into chunks of about `per_chunk` each: at least two chunks where there
/// are two images, so both cores work, and the same chunks whatever the thread count.
fn chunks(n: usize, per_chunk: usize) -> Vec<(usize, usize)> {
    let per = per_chunk.clamp(1, n.div_ceil(2).max(1));
    (0..n.div_ceil(per))
        .map(|i| (i * per, ((i + 1) * per).min(n)))
        .collect()
}
