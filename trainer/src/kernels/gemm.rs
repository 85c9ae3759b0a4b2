//! One checked entry to the `gemm` crate's f32 matrix product (the one candle's CPU matmul
//! calls), over strided views of slices, so the kernels' unsafe code is in one place.

/// A strided `rows × cols` view: element `(r, c)` at `offset + r·rs + c·cs`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct View {
    pub offset: usize,
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
    pub cs: usize,
}

impl View {
    /// A row-major block of `rows × cols` starting at `offset`, rows `rs` apart.
    pub fn rows(offset: usize, rows: usize, cols: usize, rs: usize) -> Self {
        View {
            offset,
            rows,
            cols,
            rs,
            cs: 1,
        }
    }

    /// The same elements read as the transpose.
    pub fn t(self) -> Self {
        View {
            offset: self.offset,
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
    }

    /// One past the last element this view can touch.
    fn end(&self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            return self.offset;
        }
        self.offset + (self.rows - 1) * self.rs + (self.cols - 1) * self.cs + 1
    }
}

/// `dst = a · b` (or `dst += a · b` with `accumulate`), on one thread: callers parallelise over
/// independent blocks, so the sum order, and with it every bit, does not depend on the number
/// of threads.
///
/// Panics (a programming error, never input-dependent: shapes come from the network's own
/// layers) if the shapes do not chain or a view reaches past its slice.
pub(crate) fn matmul(
    dst: &mut [f32],
    d: View,
    accumulate: bool,
    a: &[f32],
    av: View,
    b: &[f32],
    bv: View,
) {
    assert!(
        d.rows == av.rows && d.cols == bv.cols && av.cols == bv.rows,
        "matmul shapes: {}×{} = {}×{} · {}×{}",
        d.rows,
        d.cols,
        av.rows,
        av.cols,
        bv.rows,
        bv.cols
    );
    assert!(d.end() <= dst.len() && av.end() <= a.len() && bv.end() <= b.len());
    if d.rows == 0 || d.cols == 0 {
        return;
    }
    if av.cols == 0 {
        if !accumulate {
            for r in 0..d.rows {
                for c in 0..d.cols {
                    dst[d.offset + r * d.rs + c * d.cs] = 0.0;
                }
            }
        }
        return;
    }
    // SAFETY: the assertions above keep every element each view can address inside its slice;
    // `dst` is borrowed mutably, so it aliases neither `a` nor `b`.
    unsafe {
        gemm::gemm(
            d.rows,
            d.cols,
            av.cols,
            dst.as_mut_ptr().add(d.offset),
            d.cs as isize,
            d.rs as isize,
            accumulate,
            a.as_ptr().add(av.offset),
            av.cs as isize,
            av.rs as isize,
            b.as_ptr().add(bv.offset),
            bv.cs as isize,
            bv.rs as isize,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strided_products_match_a_direct_sum() {
        // a: 3×4 row-major; b: read as the transpose of a 5×4 row-major block.
        let a: Vec<f32> = (0..12).map(|i| i as f32 * 0.5 - 2.0).collect();
        let b: Vec<f32> = (0..20).map(|i| (i as f32 * 0.25).sin()).collect();
        let av = View::rows(0, 3, 4, 4);
        let bv = View::rows(0, 5, 4, 4).t();
        let mut dst = vec![1.0f32; 3 * 5];
        let d = View::rows(0, 3, 5, 5);
        matmul(&mut dst, d, true, &a, av, &b, bv);
        for r in 0..3 {
            for c in 0..5 {
                let want: f32 = 1.0 + (0..4).map(|k| a[r * 4 + k] * b[c * 4 + k]).sum::<f32>();
                assert!((dst[r * 5 + c] - want).abs() < 1e-5, "({r},{c})");
            }
        }
        matmul(&mut dst, d, false, &a, av, &b, bv);
        let want: f32 = (0..4).map(|k| a[k] * b[k]).sum();
        assert!((dst[0] - want).abs() < 1e-5);
    }
}
