//! A stride-1 `k×k` convolution with zero padding `(k − 1) / 2` and a bias, as a custom op:
//! per chunk of images, im2col into a buffer and one matrix product with the weight, forward
//! and backward. Input `[N, C, H, W]` or channel-major `[C, N, H, W]`; output channel-major.

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};
use rayon::prelude::*;

use super::gemm::{matmul, View};
use super::{chunks, slice, with_data};

/// How the convolution's input is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Input {
    /// `[N, C, H, W]`: the network's input.
    Nchw,
    /// `[C, N, H, W]`: the previous block's output.
    Cnhw,
}

/// The convolution op: `(x, weight [Cout, C, k, k], bias [Cout])` → `[Cout, N, H, W]`.
pub(crate) struct Conv {
    pub input: Input,
}

/// im2col columns per chunk: about 512 KiB, so a chunk's columns stay in the core's cache
/// between the copy and the matrix product.
const CHUNK_BYTES: usize = 512 << 10;

/// Shapes and input strides.
#[derive(Debug, Clone, Copy)]
struct Geo {
    n: usize,
    c: usize,
    h: usize,
    w: usize,
    k: usize,
    /// Input stride between images and between channels.
    sn: usize,
    sc: usize,
}

impl Geo {
    fn new(input: Input, dims: &[usize], k: usize) -> candle_core::Result<Self> {
        let [a, b, h, w] = dims else {
            candle_core::bail!("conv input: expected 4 dimensions, got {dims:?}");
        };
        let (n, c) = match input {
            Input::Nchw => (*a, *b),
            Input::Cnhw => (*b, *a),
        };
        let hw = h * w;
        let (sn, sc) = match input {
            Input::Nchw => (c * hw, hw),
            Input::Cnhw => (hw, n * hw),
        };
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

    fn hw(&self) -> usize {
        self.h * self.w
    }

    /// Rows of the im2col matrix (the weight's fan-in).
    fn rows(&self) -> usize {
        self.c * self.k * self.k
    }

    fn chunks(&self) -> Vec<(usize, usize)> {
        chunks(self.n, CHUNK_BYTES / (4 * self.rows() * self.hw()).max(1))
    }

    /// The source column of output column `x` under kernel offset `dx`, or `None` in padding,
    /// as a row-segment copy: (first output column, first input column, length).
    fn segment(&self, d: usize) -> (usize, usize, usize) {
        let p = self.k / 2;
        if d < p {
            let s = p - d;
            (s, 0, self.w.saturating_sub(s))
        } else {
            let s = d - p;
            (0, s, self.w.saturating_sub(s))
        }
    }

    /// Fills `cols` (`rows × L`, `L = (n1 − n0)·H·W`) with images `n0..n1`.
    fn im2col(&self, x: &[f32], n0: usize, n1: usize, cols: &mut [f32]) {
        let (hw, w, k, p) = (self.hw(), self.w, self.k, self.k / 2);
        let l = (n1 - n0) * hw;
        for c in 0..self.c {
            for ky in 0..k {
                for kx in 0..k {
                    let r = (c * k + ky) * k + kx;
                    let row = &mut cols[r * l..(r + 1) * l];
                    let (o0, i0, len) = self.segment(kx);
                    for n in n0..n1 {
                        let src = &x[n * self.sn + c * self.sc..][..hw];
                        let dst = &mut row[(n - n0) * hw..][..hw];
                        for y in 0..self.h {
                            let out = &mut dst[y * w..(y + 1) * w];
                            let yy = y + ky;
                            if yy < p || yy - p >= self.h {
                                out.fill(0.0);
                                continue;
                            }
                            let s = &src[(yy - p) * w..][..w];
                            out[..o0].fill(0.0);
                            out[o0..o0 + len].copy_from_slice(&s[i0..i0 + len]);
                            out[o0 + len..].fill(0.0);
                        }
                    }
                }
            }
        }
    }

    /// Adds `dcols` (`rows × L`) back onto `dx` (`C × L`, images `n0..n1` channel-major).
    fn col2im(&self, dcols: &[f32], n0: usize, n1: usize, dx: &mut [f32]) {
        let (hw, w, k, p) = (self.hw(), self.w, self.k, self.k / 2);
        let l = (n1 - n0) * hw;
        for c in 0..self.c {
            let plane = &mut dx[c * l..(c + 1) * l];
            for ky in 0..k {
                for kx in 0..k {
                    let r = (c * k + ky) * k + kx;
                    let row = &dcols[r * l..(r + 1) * l];
                    let (o0, i0, len) = self.segment(kx);
                    for i in 0..n1 - n0 {
                        for y in 0..self.h {
                            let yy = y + ky;
                            if yy < p || yy - p >= self.h {
                                continue;
                            }
                            let g = &row[i * hw + y * w..][..w];
                            let d = &mut plane[i * hw + (yy - p) * w..][..w];
                            for (a, b) in d[i0..i0 + len].iter_mut().zip(&g[o0..o0 + len]) {
                                *a += b;
                            }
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

impl Conv {
    fn forward(&self, x: &[f32], g: Geo, weight: &[f32], bias: &[f32], cout: usize) -> Vec<f32> {
        let (hw, rows) = (g.hw(), g.rows());
        let parts: Vec<((usize, usize), Vec<f32>)> = g
            .chunks()
            .into_par_iter()
            .map(|(n0, n1)| {
                let l = (n1 - n0) * hw;
                let mut cols = vec![0f32; rows * l];
                g.im2col(x, n0, n1, &mut cols);
                let mut y = vec![0f32; cout * l];
                for (co, row) in y.chunks_mut(l.max(1)).enumerate() {
                    row.fill(bias[co]);
                }
                matmul(
                    &mut y,
                    View::rows(0, cout, l, l),
                    true,
                    weight,
                    View::rows(0, cout, rows, rows),
                    &cols,
                    View::rows(0, rows, l, l),
                );
                ((n0, n1), y)
            })
            .collect();
        gather(&parts, cout, g.n, hw)
    }

    /// Gradients of the weight, the bias and (when `want_dx`) the input, from `dy` `[Cout, N·HW]`.
    fn backward(
        &self,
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
                let mut cols = vec![0f32; rows * l];
                g.im2col(x, n0, n1, &mut cols);
                let dyv = View::rows(n0 * hw, cout, l, nhw);
                // dW = dy · colsᵀ, written column-major: the matrix product then packs dy (the
                // small operand) and reads the columns along their rows; a row-major dW made
                // it gather the columns across rows (a quarter of the step).
                let mut dw_cm = vec![0f32; cout * rows];
                matmul(
                    &mut dw_cm,
                    View::rows(0, rows, cout, cout).t(),
                    false,
                    dy,
                    dyv,
                    &cols,
                    View::rows(0, rows, l, l).t(),
                );
                let mut dw = vec![0f32; cout * rows];
                transpose(&dw_cm, rows, cout, &mut dw);
                let dx = want_dx.then(|| {
                    // dcols = Wᵀ · dy, then folded back onto the input's pixels.
                    matmul(
                        &mut cols,
                        View::rows(0, rows, l, l),
                        false,
                        weight,
                        View::rows(0, cout, rows, rows).t(),
                        dy,
                        dyv,
                    );
                    let mut dx = vec![0f32; g.c * l];
                    g.col2im(&cols, n0, n1, &mut dx);
                    dx
                });
                ((n0, n1), dw, dx)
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
            let cnhw = gather(&blocks, g.c, g.n, hw);
            match self.input {
                Input::Cnhw => cnhw,
                Input::Nchw => to_nchw(&cnhw, g.c, g.n, hw),
            }
        });
        (dw, db, dx)
    }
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

/// `[C, N, HW]` → `[N, C, HW]`.
fn to_nchw(x: &[f32], c: usize, n: usize, hw: usize) -> Vec<f32> {
    let mut out = vec![0f32; x.len()];
    out.par_chunks_mut((c * hw).max(1))
        .enumerate()
        .for_each(|(ni, img)| {
            for ci in 0..c {
                img[ci * hw..(ci + 1) * hw].copy_from_slice(&x[(ci * n + ni) * hw..][..hw]);
            }
        });
    out
}

impl CustomOp3 for Conv {
    fn name(&self) -> &'static str {
        "farm-conv"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (cout, cin, k, k2) = l2.shape().dims4()?;
        if k != k2 {
            candle_core::bail!("conv weight: square kernels only, got {k}×{k2}");
        }
        let g = Geo::new(self.input, l1.dims(), k)?;
        if g.c != cin || l3.dims() != [cout] {
            candle_core::bail!(
                "conv: input of {} channels, weight {:?}, bias {:?}",
                g.c,
                l2.dims(),
                l3.dims()
            );
        }
        let x = slice(s1, l1, "conv input")?;
        let weight = slice(s2, l2, "conv weight")?;
        let bias = slice(s3, l3, "conv bias")?;
        let y = self.forward(x, g, weight, bias, cout);
        Ok((CpuStorage::F32(y), Shape::from((cout, g.n, g.h, g.w))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        weight: &Tensor,
        _bias: &Tensor,
        _res: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (cout, _, k, _) = weight.dims4()?;
        let g = Geo::new(self.input, x.dims(), k)?;
        let want_dx = x.track_op();
        let (dw, db, dx) = with_data(x, "conv input", |xs| {
            with_data(weight, "conv weight", |ws| {
                with_data(dy, "conv gradient", |ds| {
                    Ok(self.backward(xs, g, ws, ds, cout, want_dx))
                })
            })
        })?;
        let dev = x.device();
        let dx = dx
            .map(|d| Tensor::from_vec(d, x.shape(), dev))
            .transpose()?;
        Ok((
            dx,
            Some(Tensor::from_vec(dw, weight.shape(), dev)?),
            Some(Tensor::from_vec(db, cout, dev)?),
        ))
    }
}
