//! The results document of an evaluation suite (`results/<name>.json`): every figure with its
//! spread over training seeds and its scene-resampled 95 % interval, the seeds, generator
//! version, commit, CPU and wall time; its check, and the markdown table generated from it
//! into the docs between `<!-- suite NAME -->` markers (docs/evaluation.md).

use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};
use crate::suite::ThesisRow;

mod markdown;
mod provenance;
pub use markdown::{begin_marker, end_marker, find_block, replace_block};
pub use provenance::{commit_object, index_markdown, replace_index, INDEX_BEGIN, INDEX_END};

/// Largest results document read (bytes).
const MAX_RESULTS_BYTES: usize = 4 << 20;

/// Everything one `farm suite run` measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteResults {
    /// The suite's name.
    pub suite: String,
    /// Its title.
    pub title: String,
    /// The thesis table it stands beside.
    pub thesis: String,
    /// The suite file, as given to `farm suite run`.
    pub suite_file: String,
    /// Generator version of the data.
    pub generator_version: String,
    /// `git describe --always --dirty` of the checkout that ran it (`unknown` outside one).
    pub commit: String,
    /// With a `-dirty` commit: the sha256 of its uncommitted changes (`farm suite run
    /// --allow-dirty`), so a table can say that it names no reproducible commit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diff_sha256: Option<String>,
    /// CPU model (`/proc/cpuinfo`) and the cores used.
    pub cpu: String,
    /// Cores available to the run.
    pub cores: usize,
    /// Wall time per phase.
    pub wall_s: Walls,
    /// What was scored.
    pub data: DataFacts,
    /// The trainer's task.
    pub task: String,
    /// The headline metric: `weighted F1` or `mean squared error`.
    pub metric: String,
    /// Output names (`UP`, `FW`, `BK`, `LF`, `RT`) when the task has several; empty otherwise.
    pub outputs: Vec<String>,
    /// Epochs per training run.
    pub epochs: u32,
    /// Training seeds, in the order of every `per_seed` list.
    pub seeds: Vec<u64>,
    /// Bootstrap rounds behind every interval.
    pub bootstrap_rounds: usize,
    /// Every method's figures.
    pub rows: Vec<ResultRow>,
    /// The thesis' own rows, quoted from the suite file.
    pub thesis_rows: Vec<ThesisRow>,
    /// The multi-view network and the geometry-based rule per scene type and size (Table 5.7's
    /// layout, trained on every size).
    pub by_param: Vec<ParamRow>,
    /// Trained on some sizes, tested on another (`train.leave_one_size_out`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub by_size: Vec<SizeRow>,
    /// The multi-view network's confusion and per-class precision and recall, per output.
    pub classes: Vec<ClassRow>,
    /// The multi-view network's expected calibration error against the nominal label.
    pub calibration_ece: Option<Stat>,
    /// Differences between methods on the same scenarios, each with its paired interval.
    #[serde(default)]
    pub differences: Vec<DiffRow>,
}

/// `a − b` on the same scenarios: the headline figure's difference (mean over seeds), and its
/// 95 % interval with both methods scored on the same scene resamples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffRow {
    /// The first method.
    pub a: String,
    /// The second.
    pub b: String,
    /// The test set both were scored on.
    pub set: String,
    /// Mean over seeds of `a − b`.
    pub mean: f64,
    /// Paired 95 % interval.
    pub ci95: [f64; 2],
}

impl DiffRow {
    /// Whether the interval excludes zero: only then is the difference shown to be real.
    pub fn resolved(&self) -> bool {
        self.ci95[0] > 0.0 || self.ci95[1] < 0.0
    }
}

/// Wall time (s) per phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Walls {
    /// Generating the data (for a dataset reused from an earlier invocation, its build time
    /// as recorded then).
    pub data_s: f64,
    /// Every training run (a reused run counts the training time its trainer recorded).
    pub train_s: f64,
    /// Every evaluation, baselines included.
    pub eval_s: f64,
    /// The whole command.
    pub total_s: f64,
}

/// What the figures were computed on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataFacts {
    /// The data job's seed.
    pub seed: u64,
    /// Scenarios per split: train, val, test.
    pub scenarios: [u64; 3],
    /// The split scored.
    pub split: String,
    /// Scenarios of it the task is scored on.
    pub scored: usize,
    /// Their scenes (the bootstrap's unit).
    pub scored_scenes: usize,
    /// The held-out test set's seed, when the suite has one.
    pub heldout_seed: Option<u64>,
    /// Its scored scenarios.
    pub heldout_scored: Option<usize>,
}

/// A figure over training seeds: mean, standard deviation (0 for a method with no seed), and
/// the 95 % interval of the mean under resampling the scored scenes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stat {
    /// Mean over seeds.
    pub mean: f64,
    /// Sample standard deviation over seeds (0 with one seed or none).
    pub sd: f64,
    /// 95 % bootstrap interval, scenes resampled.
    pub ci95: Option<[f64; 2]>,
}

impl Stat {
    /// Mean and sample standard deviation of `xs`, without an interval.
    pub fn of(xs: &[f64]) -> Stat {
        let n = xs.len() as f64;
        let mean = if xs.is_empty() {
            f64::NAN
        } else {
            xs.iter().sum::<f64>() / n
        };
        let sd = if xs.len() < 2 {
            0.0
        } else {
            (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        };
        Stat {
            mean,
            sd,
            ci95: None,
        }
    }

    /// The same with an interval.
    pub fn with_ci(self, lo: f64, hi: f64) -> Stat {
        Stat {
            ci95: Some([lo, hi]),
            ..self
        }
    }

    fn check(&self, at: &str) -> std::result::Result<(), String> {
        if !self.mean.is_finite() || !self.sd.is_finite() || self.sd < 0.0 {
            return Err(format!("{at}: expected a finite mean and sd, got {self:?}"));
        }
        if let Some([lo, hi]) = self.ci95 {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(format!(
                    "{at}: expected an interval lo <= hi, got [{lo}, {hi}]"
                ));
            }
        }
        Ok(())
    }
}

/// One method on one test set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResultRow {
    /// The method, named as the thesis names it where it has one.
    pub method: String,
    /// `test` (the split) or `held-out` (the unseen seed's test split).
    pub set: String,
    /// The headline figure.
    pub figure: Stat,
    /// Per output, when the task has several.
    pub per_output: Vec<Stat>,
    /// The headline figure of each training seed (empty for a method without one).
    pub per_seed: Vec<f64>,
}

/// One scene type and size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamRow {
    /// Scene type.
    pub kind: String,
    /// Layers (Tower, Jenga) or blocks (Clutter).
    pub param: u32,
    /// Scored scenarios.
    pub samples: usize,
    /// The multi-view network.
    pub mvcnn: Stat,
    /// The geometry-based rule.
    pub geometry: f64,
}

/// The network trained and validated on some sizes only, scored on the split's scenes of
/// another (Table 5.7 as the thesis does it), beside the suite's own model, trained on every
/// size, on the same scenes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SizeRow {
    /// Scene type.
    pub kind: String,
    /// The sizes trained and validated on.
    pub trained_on: Vec<u32>,
    /// The size tested on.
    pub tested_on: u32,
    /// Scored scenarios.
    pub samples: usize,
    /// The network trained on `trained_on`, over seeds.
    pub mvcnn: Stat,
    /// The suite's own network, trained on every size, on the same scenarios.
    pub every_size: Option<Stat>,
}

/// One output's classes (1 = safe).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassRow {
    /// Output name (`deletion` for the agnostic task).
    pub output: String,
    /// True safe, false safe, true unsafe, false unsafe: summed over the seeds.
    pub confusion: [u64; 4],
    /// Precision of "safe".
    pub precision_safe: Stat,
    /// Recall of "safe".
    pub recall_safe: Stat,
    /// Precision of "unsafe".
    pub precision_unsafe: Stat,
    /// Recall of "unsafe".
    pub recall_unsafe: Stat,
}

impl SuiteResults {
    /// Parses a results document; `path` names it in errors.
    pub fn parse(path: &str, text: &str) -> Result<Self> {
        if text.len() > MAX_RESULTS_BYTES {
            return Err(PlanError::spec(
                path,
                "<json>",
                format!("expected at most {MAX_RESULTS_BYTES} bytes"),
            ));
        }
        let mut de = serde_json::Deserializer::from_str(text);
        let r: SuiteResults = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let field = e.path().to_string();
            PlanError::spec(path, &field, e.inner().to_string())
        })?;
        r.check()
            .map_err(|m| PlanError::spec(path, "<results>", m))?;
        Ok(r)
    }

    /// Every figure finite, every interval ordered, every per-seed list one entry per seed.
    pub fn check(&self) -> std::result::Result<(), String> {
        if let Some(d) = &self.diff_sha256 {
            let hex = d.len() == 64 && d.bytes().all(|b| b.is_ascii_hexdigit());
            if !(hex && self.commit.ends_with("-dirty")) {
                return Err(
                    "diff_sha256: expected 64 hex digits, and only beside a `-dirty` commit".into(),
                );
            }
        }
        if self.seeds.is_empty() {
            return Err("seeds: expected at least one training seed".into());
        }
        for (i, r) in self.rows.iter().enumerate() {
            let at = format!("rows[{i}] ({})", r.method);
            r.figure.check(&at)?;
            for (k, s) in r.per_output.iter().enumerate() {
                s.check(&format!("{at}.per_output[{k}]"))?;
            }
            if !r.per_seed.is_empty() && r.per_seed.len() != self.seeds.len() {
                return Err(format!(
                    "{at}: expected {} per-seed figures, got {}",
                    self.seeds.len(),
                    r.per_seed.len()
                ));
            }
            if !self.outputs.is_empty() && r.per_output.len() != self.outputs.len() {
                return Err(format!(
                    "{at}: expected {} per-output figures, got {}",
                    self.outputs.len(),
                    r.per_output.len()
                ));
            }
        }
        if !self
            .rows
            .iter()
            .any(|r| r.per_seed.len() == self.seeds.len())
        {
            return Err("rows: expected the trained model's row, one figure per seed".into());
        }
        for (i, d) in self.differences.iter().enumerate() {
            let [lo, hi] = d.ci95;
            if !(d.mean.is_finite() && lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(format!(
                    "differences[{i}]: expected finite figures, lo <= hi"
                ));
            }
        }
        for (i, p) in self.by_param.iter().enumerate() {
            p.mvcnn.check(&format!("by_param[{i}]"))?;
        }
        for (i, p) in self.by_size.iter().enumerate() {
            p.mvcnn.check(&format!("by_size[{i}]"))?;
            if let Some(e) = &p.every_size {
                e.check(&format!("by_size[{i}].every_size"))?;
            }
        }
        for (i, c) in self.classes.iter().enumerate() {
            for s in [
                &c.precision_safe,
                &c.recall_safe,
                &c.precision_unsafe,
                &c.recall_unsafe,
            ] {
                s.check(&format!("classes[{i}]"))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn sample() -> SuiteResults {
        let s = Stat::of(&[0.9, 0.92]).with_ci(0.88, 0.94);
        SuiteResults {
            suite: "t".into(),
            title: "A table".into(),
            thesis: "Table 5.1".into(),
            suite_file: "suites/t.toml".into(),
            generator_version: "7".into(),
            commit: "abc".into(),
            diff_sha256: None,
            cpu: "Some CPU".into(),
            cores: 2,
            wall_s: Walls {
                data_s: 10.0,
                train_s: 100.0,
                eval_s: 5.0,
                total_s: 115.0,
            },
            data: DataFacts {
                seed: 1,
                scenarios: [10, 2, 8],
                split: "test".into(),
                scored: 8,
                scored_scenes: 3,
                heldout_seed: None,
                heldout_scored: None,
            },
            task: "agnostic".into(),
            metric: "weighted F1".into(),
            outputs: vec![],
            epochs: 2,
            seeds: vec![0, 1],
            bootstrap_rounds: 1000,
            rows: vec![ResultRow {
                method: "multi-view (MVCNN) | <b>".into(),
                set: "test".into(),
                figure: s,
                per_output: vec![],
                per_seed: vec![0.9, 0.92],
            }],
            thesis_rows: vec![],
            by_param: vec![],
            by_size: vec![],
            classes: vec![],
            calibration_ece: None,
            differences: vec![DiffRow {
                a: "x".into(),
                b: "y".into(),
                set: "test".into(),
                mean: 0.02,
                ci95: [-0.01, 0.05],
            }],
        }
    }

    #[test]
    fn stat_is_the_sample_mean_and_sd() {
        let s = Stat::of(&[1.0, 2.0, 3.0]);
        assert!((s.mean - 2.0).abs() < 1e-12 && (s.sd - 1.0).abs() < 1e-12);
        assert_eq!(Stat::of(&[0.5]).sd, 0.0);
    }

    #[test]
    fn a_block_is_replaced_in_place_and_found_again() {
        let r = sample();
        let doc = format!("intro\n{}\n{}\noutro\n", begin_marker("t"), end_marker("t"));
        let new = replace_block(&doc, &r).unwrap();
        assert!(new.starts_with("intro\n") && new.ends_with("outro\n"));
        assert_eq!(find_block(&new, "t"), Some(r.markdown().as_str()));
        assert!(new.contains("0.910 ± 0.014 [0.880, 0.940]"), "{new}");
        assert!(new.contains("\\| &lt;b>"), "cells are escaped: {new}");
        assert!(
            new.contains("| x − y | test | +0.020 | [-0.010, +0.050] | no |"),
            "{new}"
        );
        // Idempotent, and another suite's block is not touched.
        assert_eq!(replace_block(&new, &r).unwrap(), new);
        assert!(replace_block("no markers", &r)
            .unwrap_err()
            .contains("<!-- suite t -->"));
    }

    #[test]
    fn whether_the_network_beats_the_rule_is_said_in_words_per_set() {
        let mut r = sample();
        let diff = |set: &str, mean: f64, ci95: [f64; 2]| DiffRow {
            a: "multi-view (MVCNN)".into(),
            b: "geometry-based".into(),
            set: set.into(),
            mean,
            ci95,
        };
        r.differences = vec![
            diff("test", 0.03, [0.01, 0.05]),
            diff("test, at the thesis' balance", 0.01, [-0.01, 0.03]),
        ];
        let md = r.markdown();
        assert!(
            md.contains("On test, the network beats the geometry-based rule (weighted F1 +0.030 [+0.010, +0.050]).")
                && md.contains("On test, at the thesis' balance, the network does not beat the geometry-based rule"),
            "{md}"
        );
        // For an error, lower is better: a negative difference is the network's gain.
        r.metric = "mean squared error".into();
        r.differences = vec![diff("test", -0.02, [-0.03, -0.01])];
        assert!(r
            .markdown()
            .contains("On test, the network beats the geometry-based rule"));
    }

    #[test]
    fn a_results_document_round_trips_and_bad_ones_are_refused() {
        let r = sample();
        let text = serde_json::to_string_pretty(&r).unwrap();
        assert_eq!(SuiteResults::parse("r.json", &text).unwrap(), r);
        let mut bad = r.clone();
        bad.rows[0].per_seed.pop();
        let e = SuiteResults::parse("r.json", &serde_json::to_string(&bad).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("per-seed"), "{e}");
        let mut bad = r.clone();
        bad.rows[0].figure.ci95 = Some([0.9, 0.8]);
        assert!(SuiteResults::parse("r.json", &serde_json::to_string(&bad).unwrap()).is_err());
        let e = SuiteResults::parse("r.json", &text.replace("\"cores\"", "\"kores\""))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("r.json: "), "{e}");
    }
}
