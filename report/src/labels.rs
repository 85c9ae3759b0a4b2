//! [`LabelStats`]: a dataset's or a running job's labels counted one at a time — stable
//! fraction per scene type, size and split, directional safe fractions per direction and
//! friction beside the thesis' Table 4.2, block counts, `p_safe` histograms — and drawn as an
//! HTML section with its PNG plots ([`LabelStats::section`]).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use farm_schemas::label::KNOWN_FRICTION;
use farm_schemas::{Direction, Friction, ScenarioLabel};

use crate::error::{ReportError, Result};
use crate::html::escape;
use crate::plot::{plot_bars, Bars};

/// The thesis' Table 4.2, training split: safe scenarios per direction (UP, FW, BK, LF, RT) and
/// the split's total, per scene type.
pub const TABLE_4_2: [(&str, [u64; 5], u64); 2] = [
    ("clutter", [1475, 645, 663, 796, 816], 1552),
    ("jenga", [1541, 1005, 1013, 1134, 1084], 3095),
];

const SPLIT_COLOURS: [[u8; 3]; 3] = [[31, 119, 180], [255, 127, 14], [44, 160, 44]];

/// (judged, safe) per direction (in [`Direction::ALL`] order) and friction ([`Friction::ALL`]).
type DirectionCounts = [[(u64, u64); 3]; 5];

/// Label counts, accumulated label by label; memory grows with the number of distinct scene
/// types, sizes and block counts, never with the labels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelStats {
    /// (split, kind, param) → (scenarios, stable).
    balance: BTreeMap<(String, String, u32), (u64, u64)>,
    /// kind → per direction and friction (judged, safe).
    directions: BTreeMap<String, DirectionCounts>,
    /// blocks per scene → scenarios.
    blocks: BTreeMap<u32, u64>,
    /// Deletion `p_safe` in ten bins.
    p_safe: [u64; 10],
    /// Directional `p_safe` (every direction and friction) in ten bins.
    p_safe_directions: [u64; 10],
    scenarios: u64,
}

/// An HTML section and the PNGs its `<img>` tags name.
#[derive(Debug, Clone, Default)]
pub struct Section {
    /// The markup; every dataset or spec string in it escaped.
    pub html: String,
    /// (file name, PNG bytes).
    pub images: Vec<(String, Vec<u8>)>,
}

fn bin(p: f64) -> usize {
    ((p.clamp(0.0, 1.0) * 10.0) as usize).min(9)
}

fn split_rank(s: &str) -> usize {
    ["train", "val", "test"]
        .iter()
        .position(|x| *x == s)
        .unwrap_or(3)
}

impl LabelStats {
    /// No labels yet.
    pub fn new() -> Self {
        LabelStats::default()
    }

    /// Scenarios counted.
    pub fn scenarios(&self) -> u64 {
        self.scenarios
    }

    /// Drops the per-split balance counts (to count them again by split: [`Self::add_balance`]).
    pub fn clear_balance(&mut self) {
        self.balance.clear();
    }

    /// Adds `scenarios` of a (split, kind, parameter) to the balance counts alone, `stable` of
    /// them stable: a coordinator that has planned the split counts them from its per-scene
    /// tallies, with no label at hand.
    pub fn add_balance(
        &mut self,
        split: &str,
        kind: &str,
        param: u32,
        scenarios: u64,
        stable: u64,
    ) {
        let e = self
            .balance
            .entry((split.to_string(), kind.to_string(), param))
            .or_default();
        e.0 += scenarios;
        e.1 += stable;
    }

    /// Counts one scenario's labels under `split` (`train`, `val`, `test`, or a job's
    /// `unsplit` before its split is planned).
    pub fn add(&mut self, split: &str, l: &ScenarioLabel) {
        self.scenarios += 1;
        let e = self
            .balance
            .entry((split.to_string(), l.key.kind.to_string(), l.key.param))
            .or_default();
        e.0 += 1;
        e.1 += u64::from(l.agnostic.stable);
        *self.blocks.entry(l.num_blocks).or_default() += 1;
        if let Some(p) = l.agnostic.p_safe {
            self.p_safe[bin(p)] += 1;
        }
        if let Some(skill) = &l.skill {
            let d = self.directions.entry(l.key.kind.to_string()).or_default();
            for label in &skill.directions {
                let Some(k) = Direction::ALL.iter().position(|x| *x == label.direction) else {
                    continue;
                };
                for o in &label.outcomes {
                    let Some(f) = Friction::ALL.iter().position(|x| *x == o.friction) else {
                        continue;
                    };
                    d[k][f].0 += 1;
                    d[k][f].1 += u64::from(o.safe);
                    if let Some(p) = o.p_safe {
                        self.p_safe_directions[bin(p)] += 1;
                    }
                }
            }
        }
    }

    /// (scenarios, stable) of `split`, `kind` and `param`.
    pub fn balance(&self, split: &str, kind: &str, param: u32) -> (u64, u64) {
        self.balance
            .get(&(split.to_string(), kind.to_string(), param))
            .copied()
            .unwrap_or((0, 0))
    }

    /// (judged, safe) of `kind` pulled along `direction` at `friction`.
    pub fn direction(&self, kind: &str, direction: Direction, friction: Friction) -> (u64, u64) {
        let (Some(k), Some(f)) = (
            Direction::ALL.iter().position(|x| *x == direction),
            Friction::ALL.iter().position(|x| *x == friction),
        ) else {
            return (0, 0);
        };
        self.directions.get(kind).map_or((0, 0), |d| d[k][f])
    }

    /// The splits seen, train / val / test first.
    fn splits(&self) -> Vec<String> {
        let mut v: Vec<String> = self.balance.keys().map(|k| k.0.clone()).collect();
        v.sort_by_key(|s| (split_rank(s), s.clone()));
        v.dedup();
        v
    }

    /// The section: label balance, directions beside Table 4.2, block counts and `p_safe`, each
    /// plot named `PREFIX` + a fixed file name in its `<img src>` (`""` for files beside the
    /// page, a URL path for a server).
    pub fn section(&self, img_prefix: &str) -> Result<Section> {
        let mut out = Section::default();
        let plot_err = |e| ReportError::io(Path::new("<plot>"), e);
        let img = |html: &mut String, name: &str, alt: &str| {
            let _ = writeln!(
                html,
                "<img src=\"{}{name}\" alt=\"{}\">",
                escape(img_prefix),
                escape(alt)
            );
        };
        let html = &mut out.html;

        // Label balance: stable fraction per (kind, param), one bar per split.
        let splits = self.splits();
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
                        let (n, st) = self.balance(sp, k, *p);
                        if n == 0 {
                            f64::NAN
                        } else {
                            st as f64 / n as f64
                        }
                    })
                    .collect();
                Bars::new(sp, SPLIT_COLOURS[i % 3], vals)
            })
            .collect();
        let png = plot_bars(
            "stable fraction per scene type and size",
            &names,
            &groups,
            Some(1.0),
        )
        .map_err(plot_err)?;
        out.images.push(("balance.png".into(), png));
        html.push_str("<h2>Label balance</h2>\n");
        img(
            html,
            "balance.png",
            "stable fraction per scene type, size and split",
        );
        html.push_str("<table><tr><th>scene</th><th>size</th>");
        for sp in &splits {
            let _ = write!(html, "<th>{} (stable / scenarios)</th>", escape(sp));
        }
        html.push_str("</tr>\n");
        for (k, p) in &cats {
            let _ = write!(html, "<tr><td>{}</td><td>{p}</td>", escape(k));
            for sp in &splits {
                let (n, st) = self.balance(sp, k, *p);
                let _ = write!(html, "<td>{st} / {n}</td>");
            }
            html.push_str("</tr>\n");
        }
        html.push_str("</table>\n");

        if !self.directions.is_empty() {
            let known = Friction::ALL
                .iter()
                .position(|f| *f == KNOWN_FRICTION)
                .unwrap_or(2);
            let _ = writeln!(
                html,
                "<h2>Directions beside the thesis' Table 4.2</h2>\n<p>Safe fraction per direction and friction (every split); the plot is at µ {} (the friction the thesis' direction labels assume), beside Table 4.2's training split.</p>",
                KNOWN_FRICTION.as_str()
            );
            let dirs: Vec<String> = Direction::ALL
                .iter()
                .map(|d| d.as_str().to_string())
                .collect();
            for (kind, counts) in &self.directions {
                let frac = |(n, s): (u64, u64)| s as f64 / n.max(1) as f64;
                let ours: Vec<f64> = counts.iter().map(|d| frac(d[known])).collect();
                let mut groups = vec![Bars::new("farm", [31, 119, 180], ours)];
                let thesis = TABLE_4_2.iter().find(|(k, _, _)| k == kind);
                if let Some((_, safe, total)) = thesis {
                    groups.push(Bars::new(
                        "thesis, Table 4.2",
                        [150, 150, 150],
                        safe.iter().map(|s| *s as f64 / *total as f64).collect(),
                    ));
                }
                let file = format!(
                    "directions-{}.png",
                    kind.replace(|c: char| !c.is_ascii_alphanumeric(), "_")
                );
                let png = plot_bars(
                    &format!("{kind}: safe fraction per direction"),
                    &dirs,
                    &groups,
                    Some(1.0),
                )
                .map_err(plot_err)?;
                let _ = writeln!(html, "<h3>{}</h3>", escape(kind));
                img(html, &file, "safe fraction per direction");
                out.images.push((file, png));
                html.push_str("<table><tr><th></th>");
                for d in &dirs {
                    let _ = write!(html, "<th>{d}</th>");
                }
                html.push_str("</tr>\n");
                for (f, fr) in Friction::ALL.iter().enumerate() {
                    let _ = write!(html, "<tr><td>farm, µ {}</td>", fr.as_str());
                    for d in counts {
                        let _ = write!(
                            html,
                            "<td title=\"{} of {}\">{:.2}</td>",
                            d[f].1,
                            d[f].0,
                            frac(d[f])
                        );
                    }
                    html.push_str("</tr>\n");
                }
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
            "scenarios per block count",
            &bnames,
            &[Bars::new("scenarios", [44, 160, 44], bvals)],
            None,
        )
        .map_err(plot_err)?;
        out.images.push(("blocks.png".into(), png));
        html.push_str("<h2>Block counts</h2>\n");
        img(html, "blocks.png", "scenarios per block count");

        let bins: Vec<String> = (0..10).map(|i| format!("{:.1}", i as f64 / 10.0)).collect();
        for (hist, file, title, what) in [
            (&self.p_safe, "p_safe.png", "deletion p_safe", "deletion"),
            (
                &self.p_safe_directions,
                "p_safe-directions.png",
                "directional p_safe",
                "directional",
            ),
        ] {
            if hist.iter().all(|&n| n == 0) {
                continue;
            }
            let vals: Vec<f64> = hist.iter().map(|&n| n as f64).collect();
            let png = plot_bars(
                title,
                &bins,
                &[Bars::new("labels", [148, 103, 189], vals)],
                None,
            )
            .map_err(plot_err)?;
            let _ = writeln!(html, "<h2>{what} p_safe</h2>");
            img(html, file, &format!("{what} p_safe histogram"));
            out.images.push((file.into(), png));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use farm_schemas::{
        AgnosticLabel, DirectionLabel, ExtractionModel, ExtractionOutcome, SceneId, SceneKey,
        SceneKind, SkillLabels,
    };

    /// A Jenga label whose pull is safe only along `safe_dir` and only at `safe_at`.
    fn label(stable: bool, safe_dir: Direction, safe_at: Friction, p: f64) -> ScenarioLabel {
        let directions = Direction::ALL
            .into_iter()
            .map(|direction| DirectionLabel {
                direction,
                outcomes: Friction::ALL
                    .into_iter()
                    .map(|friction| ExtractionOutcome {
                        friction,
                        mu: 0.5,
                        safe: direction == safe_dir && friction == safe_at,
                        max_displacement_m: 0.0,
                        effect: vec![],
                        borderline: false,
                        skewed_displacement_m: None,
                        load_share: None,
                        p_safe: Some(p),
                    })
                    .collect(),
                continuous: 0.0,
            })
            .collect();
        ScenarioLabel {
            scene: SceneId(0),
            key: SceneKey {
                kind: SceneKind::Jenga,
                param: 6,
                ordinal: 0,
            },
            name: None,
            target: 0,
            num_blocks: 18,
            agnostic: AgnosticLabel {
                stable,
                max_corner_displacement_m: 0.0,
                peak_dv_mps: 0.0,
                effect: vec![],
                borderline: false,
                p_safe: Some(p),
            },
            skill: Some(SkillLabels { directions }),
            extraction: ExtractionModel::default(),
            cross_check: None,
        }
    }

    #[test]
    fn counts_are_kept_per_split_direction_and_friction() {
        let mut s = LabelStats::new();
        s.add("train", &label(true, Direction::Up, Friction::High, 0.95));
        s.add("train", &label(false, Direction::Up, Friction::Low, 0.05));
        s.add("test", &label(true, Direction::Lf, Friction::High, 0.55));
        assert_eq!(s.scenarios(), 3);
        assert_eq!(s.balance("train", "jenga", 6), (2, 1));
        assert_eq!(s.balance("test", "jenga", 6), (1, 1));
        assert_eq!(s.balance("val", "jenga", 6), (0, 0));
        assert_eq!(s.direction("jenga", Direction::Up, Friction::High), (3, 1));
        assert_eq!(s.direction("jenga", Direction::Up, Friction::Low), (3, 1));
        assert_eq!(s.direction("jenga", Direction::Lf, Friction::High), (3, 1));
        assert_eq!(
            s.direction("jenga", Direction::Fw, Friction::Medium),
            (3, 0)
        );
        assert_eq!(s.p_safe[9] + s.p_safe[0] + s.p_safe[5], 3);
        assert_eq!(s.p_safe_directions.iter().sum::<u64>(), 3 * 15);
    }

    #[test]
    fn the_section_sets_directions_beside_table_4_2_and_names_its_plots() {
        let mut s = LabelStats::new();
        s.add("train", &label(true, Direction::Up, Friction::High, 0.9));
        let sec = s.section("/p/").unwrap();
        assert!(
            sec.html.contains("thesis, Table 4.2 (train)"),
            "{}",
            sec.html
        );
        // 1541 of 3095 Jenga training scenarios are safe pulled UP (Table 4.2).
        assert!(sec.html.contains("<td>0.50</td>"), "{}", sec.html);
        for f in Friction::ALL {
            assert!(sec.html.contains(&format!("farm, µ {}", f.as_str())));
        }
        let names: Vec<&str> = sec.images.iter().map(|(n, _)| n.as_str()).collect();
        for n in [
            "balance.png",
            "directions-jenga.png",
            "blocks.png",
            "p_safe.png",
            "p_safe-directions.png",
        ] {
            assert!(names.contains(&n), "{names:?}");
            assert!(sec.html.contains(&format!("src=\"/p/{n}\"")), "{n}");
        }
        assert!(sec
            .images
            .iter()
            .all(|(_, png)| png.starts_with(b"\x89PNG")));
    }
}
