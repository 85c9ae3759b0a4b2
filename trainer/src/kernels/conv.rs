//! A stride-1 `k×k` convolution with zero padding `(k − 1) / 2` and a bias: per chunk of
//! images, im2col into a buffer and one matrix product with the weight, forward and backward.
//! Input and output channel-major, `[C, N, H, W]`.

use rayon::prelude::*;

use super::chunks;
use super::gemm::{matmul, View};

/// im2col columns per chunk: about 512 KiB, so a chunk's columns stay in the core's cache
/// between the copy and the matrix product.
const CHUNK_BYTES: usize = 512 << 10;

/// Shapes and input strides.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Geo {
    pub n: usize,
    pub c: usize,
    pub h: usize,
    pub w: usize,
    k: usize,
    /// Input stride between images and between channels.
    sn: usize,
    sc: usize,
}

impl Geo {
    /// The geometry of a `[C, N, H, W]` input under a `k×k` kernel.
    pub(crate) fn new(dims: &[usize], k: usize) -> candle_core::Result<Self> {
        let [c, n, h, w] = dims else {
            candle_core::bail!("conv input: expected 4 dimensions, got {dims:?}");
        };
        let (c, n) = (*c, *n);
        let hw = h * w;
        let (sn, sc) = (hw, n * hw);
        if k.is_multiple_of(2) {
            candle_core::bail!("conv: odd kernels only, got {k}");
        }
        Ok(Geo {
            n,
            c,
            h: *h,
            w: *w,
            k,
            sn,
            sc,
        })
    }

    /// Pixels per image plane.
    pub(crate) fn hw(&self) -> usize {
        self.h * self.w
    }

    /// Rows of the im2col matrix (the weight's fan-in).
    fn rows(&self) -> usize {
        self.c * self.k * self.k
    }

    fn chunks(&self) -> Vec<(usize, usize)> {
        chunks(self.n, CHUNK_BYTES / (4 * self.rows() * self.hw()).max(1))
    }

    /// For kernel offset `(ky, kx)`: the shift from an output pixel to its input pixel in a
    /// plane (`dy·W + dx`), the output rows whose input row exists, and the columns at each
    /// row's start and end whose input column is padding.
    fn shift(&self, ky: usize, kx: usize) -> (isize, usize, usize, usize, usize) {
        let p = self.k / 2;
        let (dy, dx) = (ky as isize - p as isize, kx as isize - p as isize);
        let y0 = (-dy).max(0) as usize;
        let y1 = (self.h as isize - dy).clamp(0, self.h as isize) as usize;
        let y0 = y0.min(y1);
        let (left, right) = ((-dx).max(0) as usize, dx.max(0) as usize);
        (
            dy * self.w as isize + dx,
            y0,
            y1,
            left.min(self.w),
            right.min(self.w),
        )
    }

    /// Fills `cols` (`rows × L`, `L = (n1 − n0)·H·W`) with images `n0..n1`. Each (channel,
    /// offset, image) is one shifted copy of the plane plus zeroed padding: a few long copies
    /// instead of one per pixel row (docs/benchmarks.md "Training the MVCNN").
    fn im2col(&self, x: &[f32], n0: usize, n1: usize, cols: &mut [f32]) {
        let (hw, w, k) = (self.hw(), self.w, self.k);
        let l = (n1 - n0) * hw;
        for c in 0..self.c {
            for ky in 0..k {
                for kx in 0..k {
                    let r = (c * k + ky) * k + kx;
                    let row = &mut cols[r * l..(r + 1) * l];
                    let (off, y0, y1, left, right) = self.shift(ky, kx);
                    for n in n0..n1 {
                        let src = &x[n * self.sn + c * self.sc..][..hw];
                        let dst = &mut row[(n - n0) * hw..][..hw];
                        dst[..y0 * w].fill(0.0);
                        dst[y1 * w..].fill(0.0);
                        // The copy's ends are kept inside the plane; the columns it wraps
                        // into from the neighbouring row are zeroed after.
                        let (i0, i1) = (y0 * w + left, (y1 * w).saturating_sub(right));
                        if i0 < i1 {
                            let (s0, s1) =
                                ((i0 as isize + off) as usize, (i1 as isize + off) as usize);
                            dst[i0..i1].copy_from_slice(&src[s0..s1]);
                        }
                        for y in y0..y1 {
                            dst[y * w..y * w + left].fill(0.0);
                            dst[(y + 1) * w - right..(y + 1) * w].fill(0.0);
                        }
                    }
                }
            }
        }
    }

    /// Adds `dcols` (`rows × L`) back onto `dx` (`C × L`, images `n0..n1` channel-major);
    /// zeroes the padding entries of `dcols` on the way (it is scratch).
    fn col2im(&self, dcols: &mut [f32], n0: usize, n1: usize, dx: &mut [f32]) {
        let (hw, w, k) = (self.hw(), self.w, self.k);
        let l = (n1 - n0) * hw;
        for c in 0..self.c {
            let plane = &mut dx[c * l..(c + 1) * l];
            for ky in 0..k {
                for kx in 0..k {
                    let r = (c * k + ky) * k + kx;
                    let row = &mut dcols[r * l..(r + 1) * l];
                    let (off, y0, y1, left, right) = self.shift(ky, kx);
                    let (i0, i1) = (y0 * w + left, (y1 * w).saturating_sub(right));
                    if i0 >= i1 {
                        continue;
                    }
                    for i in 0..n1 - n0 {
                        let g = &mut row[i * hw..][..hw];
                        // Padding outputs read no input pixel: drop their gradient before
                        // the one long add.
                        for y in y0..y1 {
                            g[y * w..y * w + left].fill(0.0);
                            g[(y + 1) * w - right..(y + 1) * w].fill(0.0);
                        }
                        let d = &mut plane[i * hw..][..hw];
                        let (s0, s1) = ((i0 as isize + off) as usize, (i1 as isize + off) as usize);
                        for (a, b) in d[s0..s1].iter_mut().zip(&g[i0..i1]) {
                            *a += b;
                        }
                    }
                }
            }
        }
    }
}

/// Copies per-chunk `[rows, (n1 − n0)·HW]` blocks into one `[rows, N·HW]` buffer, a row per task.
fn gather(parts: &[((usize, usize), Vec<f32>)], rows: usize, n: usize, hw: usize) -> Vec<f32> {
    let mut out = vec![0f32; rows * n * hw];
    out.par_chunks_mut((n * hw).max(1))
        .enumerate()
        .for_each(|(r, row)| {
            for ((n0, n1), part) in parts {
                let l = (n1 - n0) * hw;
                row[n0 * hw..n1 * hw].copy_from_slice(&part[r * l..(r + 1) * l]);
            }
        });
    out
}

/// Scratch for a chunk's columns, one per thread and kept between calls: a fresh zeroed buffer
/// per chunk cost a memset of every column (the columns are written in full before use).
fn with_scratch<R>(n: usize, f: impl FnOnce(&mut [f32]) -> R) -> R {
    thread_local! {
        static SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut v) => {
            if v.len() < n {
                v.resize(n, 0.0);
            }
            f(&mut v[..n])
        }
        // Only if a caller nested two uses on one thread: then a buffer of its own.
        Err(_) => f(&mut vec![0f32; n]),
    })
}

/// The forward pass: `[Cout, N·HW]` from `x` `[C, N, H, W]`, the weight `[Cout, C·k²]` and
/// the bias.
pub(crate) fn forward(x: &[f32], g: Geo, weight: &[f32], bias: &[f32], cout: usize) -> Vec<f32> {
    let (hw, rows) = (g.hw(), g.rows());
    let parts: Vec<((usize, usize), Vec<f32>)> = g
        .chunks()
        .into_par_iter()
        .map(|(n0, n1)| {
            let l = (n1 - n0) * hw;
            let mut y: Vec<f32> = bias
                .iter()
                .flat_map(|&b| std::iter::repeat_n(b, l))
                .collect();
            with_scratch(rows * l, |cols| {
                g.im2col(x, n0, n1, cols);
                matmul(
                    &mut y,
                    View::rows(0, cout, l, l),
                    true,
                    weight,
                    View::rows(0, cout, rows, rows),
                    cols,
                    View::rows(0, rows, l, l),
                );
            });
            ((n0, n1), y)
        })
        .collect();
    gather(&parts, cout, g.n, hw)
}

/// Gradients of the weight, the bias and (when `want_dx`) the input, from `dy` `[Cout, N·HW]`.
pub(crate) fn backward(
    x: &[f32],
    g: Geo,
    weight: &[f32],
    dy: &[f32],
    cout: usize,
    want_dx: bool,
) -> (Vec<f32>, Vec<f32>, Option<Vec<f32>>) {
    let (hw, rows, nhw) = (g.hw(), g.rows(), g.n * g.hw());
    type Part = ((usize, usize), Vec<f32>, Option<Vec<f32>>);
    let parts: Vec<Part> = g
        .chunks()
        .into_par_iter()
        .map(|(n0, n1)| {
            let l = (n1 - n0) * hw;
            let dyv = View::rows(n0 * hw, cout, l, nhw);
            with_scratch(rows * l, |cols| {
                g.im2col(x, n0, n1, cols);
                // dW = dy · colsᵀ, written column-major: the matrix product then packs dy
                // (the small operand) and reads the columns along their rows; a row-major
                // dW made it gather the columns across rows (docs/benchmarks.md "Training
                // the MVCNN").
                let mut dw_cm = vec![0f32; cout * rows];
                matmul(
                    &mut dw_cm,
                    View::rows(0, rows, cout, cout).t(),
                    false,
                    dy,
                    dyv,
                    cols,
                    View::rows(0, rows, l, l).t(),
                );
                let mut dw = vec![0f32; cout * rows];
                transpose(&dw_cm, rows, cout, &mut dw);
                let dx = want_dx.then(|| {
                    // dcols = Wᵀ · dy, then folded back onto the input's pixels.
                    matmul(
                        cols,
                        View::rows(0, rows, l, l),
                        false,
                        weight,
                        View::rows(0, cout, rows, rows).t(),
                        dy,
                        dyv,
                    );
                    let mut dx = vec![0f32; g.c * l];
                    g.col2im(cols, n0, n1, &mut dx);
                    dx
                });
                ((n0, n1), dw, dx)
            })
        })
        .collect();
    let mut dw = vec![0f32; cout * rows];
    for (_, part, _) in &parts {
        for (a, b) in dw.iter_mut().zip(part) {
            *a += b;
        }
    }
    let db: Vec<f32> = dy
        .chunks(nhw.max(1))
        .map(|row| row.iter().map(|&v| f64::from(v)).sum::<f64>() as f32)
        .collect();
    let dx = want_dx.then(|| {
        let blocks: Vec<((usize, usize), Vec<f32>)> = parts
            .into_iter()
            .filter_map(|(r, _, dx)| dx.map(|d| (r, d)))
            .collect();
        gather(&blocks, g.c, g.n, hw)
    });
    (dw, db, dx)
}

/// `dst` (`cols × rows`) = `src` (`rows × cols`) transposed, in cache-sized tiles.
fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    const TILE: usize = 16;
    for r0 in (0..rows).step_by(TILE) {
        for c0 in (0..cols).step_by(TILE) {
            for r in r0..(r0 + TILE).min(rows) {
                for c in c0..(c0 + TILE).min(cols) {
                    dst[c * rows + r] = src[r * cols + c];
                }
            }
        }
    }
}
