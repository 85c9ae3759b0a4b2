//! A sample fitted to what a trainer batches: a chosen number of views and a chosen view size,
//! so samples of a mixed dataset (3 and 5 views, any render size) stack. Readers do this, not
//! the shards: a shard keeps its one render size, and the training size is the trainer's
//! choice per run (docs/benchmarks.md "Training the MVCNN").

use crate::error::{Result, TrainerError};
use crate::tensor::{Sample, CHANNELS};

/// What to fit samples to; `None` keeps the sample's own.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ViewFit {
    /// Views per sample: the first cameras in order, or every camera repeated in order up to
    /// the count (a repeat changes no element-wise maximum over views, the thesis' view
    /// pooling).
    pub views: Option<usize>,
    /// (height, width) of every view, px: an area-weighted average of the pixels each output
    /// pixel covers (RGB, depth, target and effect masks; a mask becomes the fraction of the
    /// pixel it covers), the nearest pixel for instance ids.
    pub size: Option<(usize, usize)>,
}

impl ViewFit {
    /// Refuses counts and sizes no network can take (names the field).
    pub fn validate(&self) -> Result<()> {
        if self.views.is_some_and(|v| v == 0 || v > 64) {
            return Err(TrainerError::config("views", "expected 1..=64 views"));
        }
        if self
            .size
            .is_some_and(|(h, w)| h == 0 || w == 0 || h > 4096 || w > 4096)
        {
            return Err(TrainerError::config(
                "size",
                "expected a view size of 1..=4096 px",
            ));
        }
        Ok(())
    }

    /// Whether it changes anything.
    pub fn is_identity(&self) -> bool {
        self.views.is_none() && self.size.is_none()
    }

    /// `s` with its views chosen and resized.
    pub fn apply(&self, mut s: Sample) -> Result<Sample> {
        if self.is_identity() {
            return Ok(s);
        }
        let have = s.view_count();
        if let Some(k) = self.views.filter(|&k| k != have) {
            if have == 0 {
                return Err(TrainerError::config(
                    "views",
                    format!("{} #{} has no views to choose from", s.shard, s.index),
                ));
            }
            let n = s.width * s.height;
            let pick = |data: &[f32], per: usize| -> Vec<f32> {
                (0..k)
                    .flat_map(|i| data[(i % have) * per..][..per].iter().copied())
                    .collect()
            };
            s.rgbdm = pick(&s.rgbdm, CHANNELS * n);
            s.effect = pick(&s.effect, n);
            s.segmentation = (0..k)
                .flat_map(|i| s.segmentation[(i % have) * n..][..n].iter().copied())
                .collect();
        }
        if let Some((h, w)) = self.size.filter(|&hw| hw != (s.height, s.width)) {
            let (rows, cols) = (weights(s.height, h), weights(s.width, w));
            let plane = s.height * s.width;
            let area = |data: &[f32]| -> Vec<f32> {
                data.chunks_exact(plane.max(1))
                    .flat_map(|p| resample(p, s.width, &rows, &cols))
                    .collect()
            };
            s.rgbdm = area(&s.rgbdm);
            s.effect = area(&s.effect);
            s.segmentation = s
                .segmentation
                .chunks_exact(plane.max(1))
                .flat_map(|p| nearest(p, (s.height, s.width), (h, w)))
                .collect();
            (s.height, s.width) = (h, w);
        }
        Ok(s)
    }
}

/// For each of `to` output pixels along an axis of `from` input pixels: the input pixels it
/// covers and the fraction of its width each covers (summing to 1).
fn weights(from: usize, to: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = from as f64 / to as f64;
    (0..to)
        .map(|o| {
            let (a, b) = (o as f64 * scale, (o + 1) as f64 * scale);
            let mut w = Vec::new();
            let mut i = a.floor() as usize;
            while (i as f64) < b && i < from {
                let cover = (b.min((i + 1) as f64) - a.max(i as f64)) / scale;
                if cover > 0.0 {
                    w.push((i, cover as f32));
                }
                i += 1;
            }
            w
        })
        .collect()
}

/// One plane (`width` wide) resampled by row and column weights: columns first, then rows.
fn resample(
    p: &[f32],
    width: usize,
    rows: &[Vec<(usize, f32)>],
    cols: &[Vec<(usize, f32)>],
) -> Vec<f32> {
    let height = p.len() / width.max(1);
    let mut across = vec![0f32; height * cols.len()];
    for y in 0..height {
        let src = &p[y * width..(y + 1) * width];
        for (x, ws) in cols.iter().enumerate() {
            across[y * cols.len() + x] = ws.iter().map(|&(i, f)| src[i] * f).sum();
        }
    }
    let mut out = vec![0f32; rows.len() * cols.len()];
    for (y, ws) in rows.iter().enumerate() {
        let dst = &mut out[y * cols.len()..(y + 1) * cols.len()];
        for &(i, f) in ws {
            for (d, s) in dst
                .iter_mut()
                .zip(&across[i * cols.len()..(i + 1) * cols.len()])
            {
                *d += s * f;
            }
        }
    }
    out
}

/// One plane of ids resampled to the nearest input pixel of each output pixel's centre.
fn nearest(p: &[u8], (h0, w0): (usize, usize), (h, w): (usize, usize)) -> Vec<u8> {
    let at = |o: usize, to: usize, from: usize| (((2 * o + 1) * from) / (2 * to)).min(from - 1);
    (0..h)
        .flat_map(|y| (0..w).map(move |x| p[at(y, h, h0) * w0 + at(x, w, w0)]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::tests::label;

    fn sample(views: usize, h: usize, w: usize) -> Sample {
        let n = h * w;
        Sample {
            label: label(false, None),
            width: w,
            height: h,
            rgbdm: (0..views * CHANNELS * n).map(|i| i as f32).collect(),
            effect: (0..views * n).map(|i| (i % 2) as f32).collect(),
            segmentation: (0..views * n).map(|i| (i % 7) as u8).collect(),
            blocks: Vec::new(),
            global_position: 0,
            shard: "s".into(),
            index: 0,
        }
    }

    #[test]
    fn views_are_the_first_cameras_or_every_camera_repeated_in_order() {
        let s = sample(3, 2, 2);
        let five = ViewFit {
            views: Some(5),
            size: None,
        }
        .apply(s.clone())
        .unwrap();
        assert_eq!(five.view_count(), 5);
        let v: Vec<_> = five.views().collect();
        let o: Vec<_> = s.views().collect();
        assert_eq!((v[3].rgbdm, v[4].rgbdm), (o[0].rgbdm, o[1].rgbdm));
        let two = ViewFit {
            views: Some(2),
            size: None,
        }
        .apply(s.clone())
        .unwrap();
        assert_eq!(two.rgbdm, s.rgbdm[..2 * CHANNELS * 4]);
        assert_eq!(two.segmentation.len(), 2 * 4);
    }

    #[test]
    fn a_halving_is_the_mean_of_each_two_by_two_block_and_areas_are_kept() {
        let s = sample(1, 4, 6);
        let r = ViewFit {
            views: None,
            size: Some((2, 3)),
        }
        .apply(s.clone())
        .unwrap();
        assert_eq!((r.height, r.width, r.rgbdm.len()), (2, 3, CHANNELS * 6));
        for c in 0..CHANNELS {
            for y in 0..2 {
                for x in 0..3 {
                    let src = |yy: usize, xx: usize| s.rgbdm[c * 24 + yy * 6 + xx];
                    let want = (src(2 * y, 2 * x)
                        + src(2 * y, 2 * x + 1)
                        + src(2 * y + 1, 2 * x)
                        + src(2 * y + 1, 2 * x + 1))
                        / 4.0;
                    assert!((r.rgbdm[c * 6 + y * 3 + x] - want).abs() < 1e-3);
                }
            }
        }
        // A non-integer factor (224 → 64 is 3.5) keeps every plane's mean.
        let big = sample(1, 14, 14);
        let r = ViewFit {
            views: None,
            size: Some((4, 4)),
        }
        .apply(big.clone())
        .unwrap();
        let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
        assert!((mean(&r.effect) - mean(&big.effect)).abs() < 1e-5);
        assert!((mean(&r.rgbdm[..16]) - mean(&big.rgbdm[..196])).abs() < 1e-2);
        assert!(r.segmentation.iter().all(|&id| id < 7), "ids stay ids");
    }

    #[test]
    fn bad_counts_and_sizes_are_refused_by_name() {
        for (f, field) in [
            (
                ViewFit {
                    views: Some(0),
                    size: None,
                },
                "views",
            ),
            (
                ViewFit {
                    views: None,
                    size: Some((0, 64)),
                },
                "size",
            ),
            (
                ViewFit {
                    views: None,
                    size: Some((64, 100_000)),
                },
                "size",
            ),
        ] {
            let err = f.validate().unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
        assert!(ViewFit::default().is_identity());
    }
}
