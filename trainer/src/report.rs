//! The static dataset report behind `farm inspect DATASET --report OUT/`: label balance per
//! scene type, size and split, directional safe fractions beside the thesis' Table 4.2, block
//! counts, `p_safe` where the labels carry it, image statistics per camera and a gallery of
//! random samples, written as `index.html` beside its PNG plots, readable offline. Owns
//! [`ReportStats`] (accumulated sample by sample; memory bounded by the gallery's size) and
//! [`ReportStats::write`].

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use farm_dataset::{Manifest, ShardSample};
use farm_schemas::rng::Stream;
use farm_schemas::{Direction, Friction};

use crate::error::{Result, TrainerError};
use crate::plot::{plot_bars, Bars};

/// The friction the directional tables are drawn at: the one the trainer's directions task
/// knows.
const FRICTION: Friction = crate::batch::KNOWN_FRICTION;

/// The thesis' Table 4.2, training split: safe scenarios per direction (UP, FW, BK, LF, RT) and
/// the split's total, per scene type.
const TABLE_4_2: [(&str, [u64; 5], u64); 2] = [
    ("clutter", [1475, 645, 663, 796, 816], 1552),
    ("jenga", [1541, 1005, 1013, 1134, 1084], 3095),
];

/// Most gallery samples: the report reads a bounded number, whatever the dataset's size.
pub const MAX_GALLERY: usize = 64;

const SPLIT_COLOURS: [[u8; 3]; 3] = [[31, 119, 180], [255, 127, 14], [44, 160, 44]];

/// One gallery entry: where it came from, its labels in words, its contact sheet (PNG).
struct Item {
    split: String,
    caption: String,
    png: Vec<u8>,
}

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
    /// (split, kind, param) → (scenarios, stable).
    balance: BTreeMap<(String, String, u32), (u64, u64)>,
    /// kind → per direction (judged, safe) at [`FRICTION`].
    directions: BTreeMap<String, [(u64, u64); 5]>,
    /// blocks per scene → scenarios.
    blocks: BTreeMap<u32, u64>,
    /// Deletion `p_safe` in ten bins.
    p_safe: [u64; 10],
    cameras: Vec<Camera>,
    gallery: Vec<Item>,
    capacity: usize,
    seen: u64,
    rng: Stream,
}

/// Escapes text for HTML: every string that comes from a dataset or a job spec goes through it.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn caption(s: &ShardSample) -> String {
    let l = &s.label;
    let mut c = format!(
        "{} {} (scene {}), target {}: deletion {}",
        l.key.kind,
        l.key.param,
        l.scene.0,
        l.target,
        if l.agnostic.stable {
            "stable"
        } else {
            "unstable"
        }
    );
    if !l.agnostic.effect.is_empty() {
        let moved: Vec<String> = l.agnostic.effect.iter().map(u32::to_string).collect();
        let _ = write!(c, " (moves {})", moved.join(", "));
    }
    if let Some(p) = l.agnostic.p_safe {
        let _ = write!(c, ", p_safe {p:.2}");
    }
    if let Some(skill) = &l.skill {
        let safe: Vec<&str> = skill
            .directions
            .iter()
            .filter(|d| d.outcomes.iter().any(|o| o.friction == FRICTION && o.safe))
            .map(|d| d.direction.as_str())
            .collect();
        let _ = write!(
            c,
            "; safe at µ {}: {}",
            FRICTION.as_str(),
            if safe.is_empty() {
                "none".to_string()
            } else {
                safe.join(" ")
            }
        );
    }
    c
}

impl ReportStats {
    /// Empty statistics with a gallery of `gallery` samples (at most [`MAX_GALLERY`]) drawn
    /// uniformly from the whole dataset by a stream keyed by `seed`.
    pub fn new(gallery: usize, seed: u64) -> Self {
        ReportStats {
            balance: BTreeMap::new(),
            directions: BTreeMap::new(),
            blocks: BTreeMap::new(),
            p_safe: [0; 10],
            cameras: Vec::new(),
            gallery: Vec::new(),
            capacity: gallery.min(MAX_GALLERY),
            seen: 0,
            rng: Stream::from_words(&[seed, 0x7e9_0e7]),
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
        let l = &s.label;
        let e = self
            .balance
            .entry((split.to_string(), l.key.kind.to_string(), l.key.param))
            .or_default();
        e.0 += 1;
        e.1 += u64::from(l.agnostic.stable);
        *self.blocks.entry(l.num_blocks).or_default() += 1;
        if let Some(p) = l.agnostic.p_safe {
            self.p_safe[((p.clamp(0.0, 1.0) * 10.0) as usize).min(9)] += 1;
        }
        if let Some(skill) = &l.skill {
            let d = self.directions.entry(l.key.kind.to_string()).or_default();
            for label in &skill.directions {
                let Some(k) = Direction::ALL.iter().position(|x| *x == label.direction) else {
                    continue;
                };
                if let Some(o) = label.outcomes.iter().find(|o| o.friction == FRICTION) {
                    d[k].0 += 1;
                    d[k].1 += u64::from(o.safe);
                }
            }
        }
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
        // Reservoir sampling: every sample equally likely to be kept, whatever the size.
        self.seen += 1;
        let slot = if self.gallery.len() < self.capacity {
            Some(self.gallery.len())
        } else if self.capacity > 0 {
            let j = self.rng.below(self.seen) as usize;
            (j < self.capacity).then_some(j)
        } else {
            None
        };
        if let Some(j) = slot {
            let item = Item {
                split: split.to_string(),
                caption: caption(s),
                png: sheet(s).map_err(|e| TrainerError::io(Path::new("<contact sheet>"), e))?,
            };
            if j == self.gallery.len() {
                self.gallery.push(item);
            } else {
                self.gallery[j] = item;
            }
        }
        Ok(())
    }

    /// Writes `index.html` and its PNGs into `out` (created), each file atomically.
    pub fn write(&self, manifest: &Manifest, source: &str, out: &Path) -> Result<()> {
        std::fs::create_dir_all(out).map_err(|e| TrainerError::io(out, e))?;
        let put = |name: &str, bytes: &[u8]| -> Result<()> {
            let path = out.join(name);
            farm_dataset::atomic::write(&path, bytes).map_err(|e| TrainerError::io(&path, e))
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

        // Label balance: stable fraction per (kind, param), one bar per split.
        let splits: Vec<String> = {
            let mut v: Vec<String> = self.balance.keys().map(|k| k.0.clone()).collect();
            v.sort_by_key(|s| {
                ["train", "val", "test"]
                    .iter()
                    .position(|x| x == s)
                    .unwrap_or(9)
            });
            v.dedup();
            v
        };
        let mut cats: Vec<(String, u32)> =
            self.balance.keys().map(|k| (k.1.clone(), k.2)).collect();
        cats.sort();
        cats.dedup();
        let names: Vec<String> = cats.iter().map(|(k, p)| format!("{k} {p}")).collect();
        let groups: Vec<Bars> = splits
            .iter()
            .enumerate()
            .map(|(i, sp)| {
                let vals = cats
                    .iter()
                    .map(|(k, p)| {
                        self.balance
                            .get(&(sp.clone(), k.clone(), *p))
                            .map_or(f64::NAN, |(n, st)| *st as f64 / (*n).max(1) as f64)
                    })
                    .collect();
                Bars::new(sp, SPLIT_COLOURS[i % 3], vals)
            })
            .collect();
        let png = plot_bars(
            "STABLE FRACTION PER SCENE TYPE AND SIZE",
            &names,
            &groups,
            Some(1.0),
        )
        .map_err(|e| TrainerError::io(out, e))?;
        put("balance.png", &png)?;
        html.push_str("<h2>Label balance</h2>\n<img src=\"balance.png\" alt=\"stable fraction per scene type, size and split\">\n<table><tr><th>scene</th><th>size</th>");
        for sp in &splits {
            let _ = write!(html, "<th>{} (stable / scenarios)</th>", escape(sp));
        }
        html.push_str("</tr>\n");
        for (k, p) in &cats {
            let _ = write!(html, "<tr><td>{}</td><td>{p}</td>", escape(k));
            for sp in &splits {
                let (n, st) = self
                    .balance
                    .get(&(sp.clone(), k.clone(), *p))
                    .copied()
                    .unwrap_or((0, 0));
                let _ = write!(html, "<td>{st} / {n}</td>");
            }
            html.push_str("</tr>\n");
        }
        html.push_str("</table>\n");

        if !self.directions.is_empty() {
            html.push_str(&format!(
                "<h2>Directions beside the thesis' Table 4.2</h2>\n<p>Safe fraction per direction at µ {} (every split), beside Table 4.2's training split.</p>\n",
                FRICTION.as_str()
            ));
            let dirs: Vec<String> = Direction::ALL
                .iter()
                .map(|d| d.as_str().to_string())
                .collect();
            for (kind, counts) in &self.directions {
                let ours: Vec<f64> = counts
                    .iter()
                    .map(|(n, s)| *s as f64 / (*n).max(1) as f64)
                    .collect();
                let mut groups = vec![Bars::new("FARM", [31, 119, 180], ours.clone())];
                let thesis = TABLE_4_2.iter().find(|(k, _, _)| k == kind);
                if let Some((_, safe, total)) = thesis {
                    groups.push(Bars::new(
                        "THESIS 4.2",
                        [150, 150, 150],
                        safe.iter().map(|s| *s as f64 / *total as f64).collect(),
                    ));
                }
                let file = format!(
                    "directions-{}.png",
                    escape(kind).replace(|c: char| !c.is_ascii_alphanumeric(), "_")
                );
                let png = plot_bars(
                    &format!("{} SAFE FRACTION PER DIRECTION", kind.to_uppercase()),
                    &dirs,
                    &groups,
                    Some(1.0),
                )
                .map_err(|e| TrainerError::io(out, e))?;
                put(&file, &png)?;
                let _ = write!(html, "<h3>{}</h3>\n<img src=\"{file}\" alt=\"safe fraction per direction\">\n<table><tr><th></th>", escape(kind));
                for d in &dirs {
                    let _ = write!(html, "<th>{d}</th>");
                }
                html.push_str("</tr>\n<tr><td>farm</td>");
                for v in &ours {
                    let _ = write!(html, "<td>{:.2}</td>", v);
                }
                html.push_str("</tr>\n");
                if let Some((_, safe, total)) = thesis {
                    html.push_str("<tr><td>thesis, Table 4.2 (train)</td>");
                    for s in safe {
                        let _ = write!(html, "<td>{:.2}</td>", *s as f64 / *total as f64);
                    }
                    html.push_str("</tr>\n");
                }
                html.push_str("</table>\n");
            }
        }

        let bnames: Vec<String> = self.blocks.keys().map(u32::to_string).collect();
        let bvals: Vec<f64> = self.blocks.values().map(|&n| n as f64).collect();
        let png = plot_bars(
            "SCENARIOS PER BLOCK COUNT",
            &bnames,
            &[Bars::new("SCENARIOS", [44, 160, 44], bvals)],
            None,
        )
        .map_err(|e| TrainerError::io(out, e))?;
        put("blocks.png", &png)?;
        html.push_str(
            "<h2>Block counts</h2>\n<img src=\"blocks.png\" alt=\"scenarios per block count\">\n",
        );

        if self.p_safe.iter().any(|&n| n > 0) {
            let names: Vec<String> = (0..10).map(|i| format!("{:.1}", i as f64 / 10.0)).collect();
            let vals: Vec<f64> = self.p_safe.iter().map(|&n| n as f64).collect();
            let png = plot_bars(
                "DELETION P_SAFE",
                &names,
                &[Bars::new("SCENARIOS", [148, 103, 189], vals)],
                None,
            )
            .map_err(|e| TrainerError::io(out, e))?;
            put("p_safe.png", &png)?;
            html.push_str(
                "<h2>p_safe</h2>\n<img src=\"p_safe.png\" alt=\"deletion p_safe histogram\">\n",
            );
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
            self.gallery.len(),
            self.seen
        );
        for (i, g) in self.gallery.iter().enumerate() {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn html_escapes_markup_and_quotes() {
        assert_eq!(
            escape("<script>alert('x')</script> & \"y\""),
            "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt; &amp; &quot;y&quot;"
        );
    }

    #[test]
    fn the_gallery_is_bounded() {
        assert_eq!(ReportStats::new(10_000, 0).capacity, MAX_GALLERY);
    }
}
