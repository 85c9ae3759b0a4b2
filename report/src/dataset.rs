//! The static dataset report behind `farm inspect DATASET --report OUT/`: the label
//! statistics of [`LabelStats`], image statistics per camera and a [`Gallery`] of random
//! samples, written as `index.html` beside its PNG plots, readable offline. Owns
//! [`ReportStats`] (accumulated sample by sample; memory bounded by the gallery's size) and
//! [`ReportStats::write`].

use std::fmt::Write as _;
use std::path::Path;

use farm_dataset::{Manifest, ShardSample};

use crate::error::{ReportError, Result};
use crate::gallery::Gallery;
use crate::html::escape;
use crate::labels::LabelStats;

/// Per-camera image figures.
#[derive(Default, Clone, Copy)]
struct Camera {
    views: u64,
    mean_rgb: f64,
    foreground: f64,
    mean_depth: f64,
}

/// Everything the report shows, gathered one sample at a time.
pub struct ReportStats {
    labels: LabelStats,
    cameras: Vec<Camera>,
    gallery: Gallery,
}

impl ReportStats {
    /// Empty statistics with a gallery of `gallery` samples (at most
    /// [`crate::MAX_GALLERY`]) drawn uniformly from the whole dataset by a stream keyed by
    /// `seed`.
    pub fn new(gallery: usize, seed: u64) -> Self {
        ReportStats {
            labels: LabelStats::new(),
            cameras: Vec::new(),
            gallery: Gallery::new(gallery, seed),
        }
    }

    /// Adds one sample of `split`; `sheet` draws its contact sheet (PNG bytes), called only for
    /// the samples the gallery keeps.
    pub fn add(
        &mut self,
        split: &str,
        s: &ShardSample,
        sheet: &dyn Fn(&ShardSample) -> std::io::Result<Vec<u8>>,
    ) -> Result<()> {
        self.labels.add(split, &s.label);
        if self.cameras.len() < s.views.len() {
            self.cameras.resize(s.views.len(), Camera::default());
        }
        for (cam, v) in self.cameras.iter_mut().zip(&s.views) {
            let px = v.segmentation.len().max(1) as f64;
            let rgb = v.rgb.iter().map(|&x| f64::from(x)).sum::<f64>() / (3.0 * px);
            let fg = v.segmentation.iter().filter(|&&x| x != 0).count() as f64 / px;
            let finite: Vec<f32> = v.depth.iter().copied().filter(|d| d.is_finite()).collect();
            let depth =
                finite.iter().map(|&d| f64::from(d)).sum::<f64>() / finite.len().max(1) as f64;
            let n = cam.views as f64;
            cam.mean_rgb = (cam.mean_rgb * n + rgb) / (n + 1.0);
            cam.foreground = (cam.foreground * n + fg) / (n + 1.0);
            cam.mean_depth = (cam.mean_depth * n + depth) / (n + 1.0);
            cam.views += 1;
        }
        self.gallery.offer(split, s, sheet)
    }

    /// Writes `index.html` and its PNGs into `out` (created), each file atomically.
    pub fn write(&self, manifest: &Manifest, source: &str, out: &Path) -> Result<()> {
        std::fs::create_dir_all(out).map_err(|e| ReportError::io(out, e))?;
        let put = |name: &str, bytes: &[u8]| -> Result<()> {
            let path = out.join(name);
            farm_dataset::atomic::write(&path, bytes).map_err(|e| ReportError::io(&path, e))
        };
        let mut html = String::new();
        let _ = write!(
            html,
            "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>farm dataset report: {src}</title>\n\
             <style>body{{font-family:sans-serif;margin:2em;max-width:1200px}}table{{border-collapse:collapse}}\
             td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}}figure{{display:inline-block;margin:8px;max-width:560px}}\
             figcaption{{font-size:90%}}img{{max-width:100%}}</style></head><body>\n\
             <h1>Dataset report</h1>\n<p>{src}: generator {gv}, format {fv}, extraction model {em}.</p>\n",
            src = escape(source),
            gv = escape(&manifest.generator_version),
            fv = manifest.format_version,
            em = escape(&manifest.extraction_model),
        );
        html.push_str("<h2>Splits</h2>\n<table><tr><th>split</th><th>scenes</th><th>scenarios</th><th>stable</th><th>shards</th></tr>\n");
        for (name, s) in &manifest.splits {
            let _ = writeln!(
                html,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.1} %</td><td>{}</td></tr>",
                escape(name),
                s.scenes,
                s.scenarios,
                100.0 * s.positives as f64 / s.scenarios.max(1) as f64,
                s.shards.len()
            );
        }
        html.push_str("</table>\n");

        let section = self.labels.section("")?;
        html.push_str(&section.html);
        for (name, png) in &section.images {
            put(name, png)?;
        }

        html.push_str("<h2>Images per camera</h2>\n<table><tr><th>camera</th><th>views</th><th>mean RGB</th><th>foreground</th><th>mean depth (m)</th></tr>\n");
        for (k, c) in self.cameras.iter().enumerate() {
            let _ = writeln!(
                html,
                "<tr><td>{k}</td><td>{}</td><td>{:.1}</td><td>{:.1} %</td><td>{:.3}</td></tr>",
                c.views,
                c.mean_rgb,
                100.0 * c.foreground,
                c.mean_depth
            );
        }
        html.push_str("</table>\n");

        let _ = writeln!(
            html,
            "<h2>Gallery</h2>\n<p>{} samples drawn uniformly from the {} read: each view's RGB, depth and segmentation, the target outlined and the blocks that move marked.</p>",
            self.gallery.items().len(),
            self.gallery.seen()
        );
        for (i, g) in self.gallery.items().iter().enumerate() {
            let name = format!("sample-{i:02}.png");
            put(&name, &g.png)?;
            let _ = writeln!(
                html,
                "<figure><img src=\"{name}\" alt=\"sample {i}\"><figcaption>{}: {}</figcaption></figure>",
                escape(&g.split),
                escape(&g.caption)
            );
        }
        html.push_str("</body></html>\n");
        put("index.html", html.as_bytes())
    }
}
