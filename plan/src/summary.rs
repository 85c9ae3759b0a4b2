//! Per-kind statistics of a labelling run: what `farm label` prints and writes as JSON.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use farm_schemas::{Direction, SceneKind};

use crate::outcome::SceneOutcome;

/// Statistics for one scene kind.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KindStats {
    /// Scenes attempted.
    pub scenes: u64,
    /// Scenes rejected, by reason.
    pub rejected: BTreeMap<String, u64>,
    /// Scenarios labelled.
    pub scenarios: u64,
    /// Scenarios whose deletion is stable.
    pub stable: u64,
    /// Scenarios with skill-specific labels.
    pub skill_scenarios: u64,
    /// Per direction: scenarios safe under each friction (low, medium, high).
    pub safe_by_friction: BTreeMap<String, [u64; 3]>,
    /// Per direction: sum of continuous labels (divide by `skill_scenarios` for the mean).
    pub continuous_sum: BTreeMap<String, f64>,
    /// Labels marked borderline (deletion labels and directional outcomes).
    #[serde(default)]
    pub borderline: u64,
    /// Agreement with the referee engine, deletion labels.
    #[serde(default, skip_serializing_if = "Agreement::is_empty")]
    pub cross_check_deletion: Agreement,
    /// Agreement with the referee engine, directional (direction, friction) outcomes.
    #[serde(default, skip_serializing_if = "Agreement::is_empty")]
    pub cross_check_directions: Agreement,
    /// Per friction (low, medium, high): directional outcomes of cross-checked scenes that the
    /// referee gave no verdict, because its untouched scene moves by itself at that friction
    /// or it could not reproduce the scene (docs/labels.md "The cross-check (MuJoCo referee)").
    #[serde(default, skip_serializing_if = "is_zeros")]
    pub cross_check_unjudged: [u64; 3],
    /// Per friction: directional outcomes of cross-checked scenes, judged or not.
    #[serde(default, skip_serializing_if = "is_zeros")]
    pub cross_check_meant: [u64; 3],
}

fn is_zeros(v: &[u64; 3]) -> bool {
    v.iter().all(|&n| n == 0)
}

/// How often the referee engine agreed, overall and outside the borderline band (labels whose
/// deciding magnitude, in either engine, is not within the band of its threshold).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// Labels compared.
    pub compared: u64,
    /// Of which both engines agreed.
    pub agreed: u64,
    /// Labels outside the band.
    pub clear: u64,
    /// Of which both engines agreed.
    pub clear_agreed: u64,
    /// Agreements where both engines call a pull unsafe though one of them saw no other block
    /// move past the threshold: its verdict is the load-share rule's, not a displacement.
    #[serde(default)]
    pub agreed_unsafe_unmoved: u64,
}

/// The Wilson score interval of `k` successes in `n` at 95 % (z = 1.96), as fractions; (0, 1)
/// when nothing was counted. Chosen over the normal interval because agreements near 100 %
/// put the normal one past 1.
pub fn wilson_95(k: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.96f64;
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let den = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / den;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / den;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

impl Agreement {
    /// Nothing compared.
    pub fn is_empty(&self) -> bool {
        self.compared == 0
    }

    /// Counts one comparison.
    pub fn add(&mut self, agreed: bool, clear: bool) {
        self.compared += 1;
        self.agreed += u64::from(agreed);
        self.clear += u64::from(clear);
        self.clear_agreed += u64::from(agreed && clear);
    }

    /// "98.1 % of 1 234, 95 % CI 97.2–98.7 % (99.5 % of 1 100 outside the band)", and how
    /// many agreements were unsafe with nothing moved in one engine.
    pub fn describe(&self) -> String {
        let (lo, hi) = wilson_95(self.agreed, self.compared);
        let mut out = format!(
            "{:.1} % of {}, 95 % CI {:.1}–{:.1} % ({:.1} % of {} outside the band)",
            100.0 * ratio(self.agreed, self.compared),
            self.compared,
            100.0 * lo,
            100.0 * hi,
            100.0 * ratio(self.clear_agreed, self.clear),
            self.clear
        );
        if self.agreed_unsafe_unmoved > 0 {
            out.push_str(&format!(
                "; {} of the agreements unsafe with nothing moved in one engine",
                self.agreed_unsafe_unmoved
            ));
        }
        out
    }
}

impl KindStats {
    /// Fraction of scenarios that are stable.
    pub fn stable_fraction(&self) -> f64 {
        ratio(self.stable, self.scenarios)
    }

    /// Total rejected scenes.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }

    /// Mean continuous label (fraction of safe extractions over the three frictions).
    pub fn safe_fraction(&self, d: Direction) -> Option<f64> {
        (self.skill_scenarios > 0).then(|| {
            self.continuous_sum.get(d.as_str()).copied().unwrap_or(0.0)
                / self.skill_scenarios as f64
        })
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// Statistics for a whole run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Per kind, by name.
    pub kinds: BTreeMap<String, KindStats>,
    /// Wall-clock seconds (0 until the run ends).
    pub elapsed_s: f64,
}

impl Summary {
    /// Adds one scene's outcome, with the default label settings' borderline band.
    pub fn add(&mut self, outcome: &SceneOutcome) {
        self.add_with(outcome, &crate::config::LabelConfig::default());
    }

    /// Adds one scene's outcome; `label` gives the thresholds and the borderline band.
    pub fn add_with(&mut self, outcome: &SceneOutcome, label: &crate::config::LabelConfig) {
        let kind = outcome.key().kind;
        let k = self.kinds.entry(kind.as_str().to_string()).or_default();
        k.scenes += 1;
        match outcome {
            SceneOutcome::Rejected { reason, .. } => {
                *k.rejected.entry(reason.as_str().to_string()).or_default() += 1;
            }
            SceneOutcome::Labelled { scenarios, .. } => {
                for s in scenarios {
                    k.scenarios += 1;
                    k.stable += u64::from(s.agnostic.stable);
                    k.borderline += u64::from(s.agnostic.borderline);
                    k.borderline += s
                        .skill
                        .iter()
                        .flat_map(|sk| &sk.directions)
                        .flat_map(|d| &d.outcomes)
                        .filter(|o| o.borderline)
                        .count() as u64;
                    if let Some(skill) = s
                        .skill
                        .as_ref()
                        .filter(|_| label.cross_check_selected(outcome.key()))
                    {
                        for d in &skill.directions {
                            for (i, o) in d.outcomes.iter().enumerate().take(3) {
                                k.cross_check_meant[i] += 1;
                                let judged = s.cross_check.as_ref().is_some_and(|c| {
                                    c.directions.iter().any(|r| {
                                        r.direction == d.direction && r.friction == o.friction
                                    })
                                });
                                k.cross_check_unjudged[i] += u64::from(!judged);
                            }
                        }
                    }
                    if let Some(c) = &s.cross_check {
                        let clear = |ours: f64, theirs: f64, t: f64| {
                            !label.is_borderline(ours, t) && !label.is_borderline(theirs, t)
                        };
                        let ours = label.deletion_severity(
                            s.agnostic.max_corner_displacement_m,
                            s.agnostic.peak_dv_mps,
                        );
                        k.cross_check_deletion.add(
                            c.agnostic_agrees,
                            clear(
                                ours,
                                c.agnostic_max_displacement_m
                                    / label.deletion.displacement_threshold_m,
                                1.0,
                            ),
                        );
                        for r in &c.directions {
                            let mine = s
                                .skill
                                .as_ref()
                                .and_then(|sk| sk.get(r.direction))
                                .and_then(|d| d.outcomes.iter().find(|o| o.friction == r.friction));
                            if let Some(o) = mine {
                                // Outside the band: neither side's deciding magnitude near
                                // its threshold (either may be a load share,
                                // `load_share_margin`), and neither verdict flipped by the
                                // friction-skew check (when it ran).
                                // The referee's deciding magnitude is its displacement
                                // unless it judged by the rule too.
                                let t = label.extraction.threshold_m;
                                let theirs = r.load_share.filter(|_| label.referee.rule);
                                k.cross_check_directions.add(
                                    r.agrees,
                                    !label.extraction_in_band(o)
                                        && !label.extraction_magnitudes_in_band(
                                            r.max_displacement_m,
                                            theirs,
                                        )
                                        && o.skew_robust(t)
                                        && r.skew_robust(t),
                                );
                                let unmoved =
                                    o.max_displacement_m <= t || r.max_displacement_m <= t;
                                k.cross_check_directions.agreed_unsafe_unmoved +=
                                    u64::from(r.agrees && !r.safe && unmoved);
                            }
                        }
                    }
                    let Some(skill) = &s.skill else { continue };
                    k.skill_scenarios += 1;
                    for d in &skill.directions {
                        let name = d.direction.as_str().to_string();
                        let counts = k.safe_by_friction.entry(name.clone()).or_default();
                        for (i, o) in d.outcomes.iter().enumerate().take(3) {
                            counts[i] += u64::from(o.safe);
                        }
                        *k.continuous_sum.entry(name).or_default() += d.continuous;
                    }
                }
            }
        }
    }

    /// Total scenarios.
    pub fn scenarios(&self) -> u64 {
        self.kinds.values().map(|k| k.scenarios).sum()
    }

    /// The human-readable table.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{:<9} {:>7} {:>8} {:>9} {:>7}  {:>5} {:>5} {:>5} {:>5} {:>5}",
            "type", "scenes", "rejected", "scenarios", "stable", "UP", "FW", "BK", "LF", "RT"
        );
        for kind in SceneKind::ALL {
            let Some(k) = self.kinds.get(kind.as_str()) else {
                continue;
            };
            let _ = write!(
                out,
                "{:<9} {:>7} {:>8} {:>9} {:>6.1}%",
                kind.as_str(),
                k.scenes,
                k.rejected_total(),
                k.scenarios,
                100.0 * k.stable_fraction()
            );
            for d in Direction::ALL {
                match k.safe_fraction(d) {
                    Some(f) => {
                        let _ = write!(out, " {:>5.2}", f);
                    }
                    None => out.push_str("     -"),
                }
            }
            out.push('\n');
            for (reason, n) in &k.rejected {
                let _ = writeln!(out, "          rejected {n} × {reason}");
            }
            if k.borderline > 0 {
                let _ = writeln!(out, "          {} borderline labels", k.borderline);
            }
            if !k.cross_check_deletion.is_empty() {
                let _ = writeln!(
                    out,
                    "          referee agrees: deletion {}",
                    k.cross_check_deletion.describe()
                );
            }
            if !k.cross_check_directions.is_empty() {
                let _ = writeln!(
                    out,
                    "          referee agrees: directions {}",
                    k.cross_check_directions.describe()
                );
            }
            if k.cross_check_meant.iter().any(|&n| n > 0) {
                let pct =
                    |i: usize| 100.0 * ratio(k.cross_check_unjudged[i], k.cross_check_meant[i]);
                let _ = writeln!(
                    out,
                    "          referee gave no verdict: {:.1} % / {:.1} % / {:.1} % of directions at low / medium / high friction",
                    pct(0),
                    pct(1),
                    pct(2)
                );
            }
        }
        let rate = if self.elapsed_s > 0.0 {
            self.scenarios() as f64 / self.elapsed_s
        } else {
            0.0
        };
        let _ = writeln!(
            out,
            "{} scenarios in {:.1} s: {:.1} scenarios/s (direction columns: mean safe fraction over low/medium/high friction)",
            self.scenarios(),
            self.elapsed_s,
            rate
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wilson_interval_matches_hand_computed_values() {
        let near = |(a, b): (f64, f64), (c, d): (f64, f64)| {
            assert!((a - c).abs() < 1e-4 && (b - d).abs() < 1e-4, "{a} {b}")
        };
        // 90 of 100: p = 0.9, centre 0.8852, half-width 0.0596.
        near(wilson_95(90, 100), (0.8256, 0.9448));
        // All 10 of 10: the interval stays inside [0, 1], unlike the normal one.
        near(wilson_95(10, 10), (0.7225, 1.0));
        near(wilson_95(0, 0), (0.0, 1.0));
        let a = Agreement {
            compared: 100,
            agreed: 90,
            clear: 50,
            clear_agreed: 49,
            agreed_unsafe_unmoved: 3,
        };
        let d = a.describe();
        assert!(
            d.contains("95 % CI 82.6–94.5 %") && d.contains("3 of the agreements"),
            "{d}"
        );
    }
}
