//! An evaluation suite file (`suites/*.toml`, docs/evaluation.md): the data job of one thesis
//! table, the training settings (epochs, not minutes, so a re-run repeats), the training seeds
//! and the evaluation. Parsed and bounded here; `farm suite run` runs it and writes the
//! results document of [`crate::results`].

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};
use crate::job_spec::JobSpec;

/// Largest suite file read (bytes): a suite is a job spec and a few tables.
const MAX_SUITE_BYTES: usize = 64 * 1024;
/// Most training seeds: three make an error bar; ten is already hours of CPU per table.
const MAX_SEEDS: usize = 10;
/// Most epochs per training run (the thesis trains 80).
const MAX_EPOCHS: u32 = 200;
/// Most bootstrap rounds: a bound on the work a suite file can ask for (the suites use 1 000).
const MAX_BOOTSTRAP_ROUNDS: usize = 20_000;

/// One suite: what `farm suite run FILE` regenerates, trains and scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteSpec {
    /// Short name: the results file is `results/<name>.json`, the generated block in the docs
    /// is `<!-- suite NAME -->`.
    pub name: String,
    /// What the table shows, in a line.
    pub title: String,
    /// The thesis table it stands beside (e.g. `Table 5.1, Jenga`), or empty.
    #[serde(default)]
    pub thesis: String,
    /// The data job, exactly as a job file (docs/job-spec.md); its `out` is ignored: the
    /// suite's work directory holds the data.
    pub data: JobSpec,
    /// A second test set: the same job at a seed the training data never used.
    #[serde(default)]
    pub heldout: Option<Heldout>,
    /// Training settings.
    pub train: TrainSettings,
    /// Evaluation settings.
    #[serde(default)]
    pub eval: EvalSettings,
    /// The thesis' own figures for this table, quoted exactly, shown beside ours.
    #[serde(default)]
    pub thesis_rows: Vec<ThesisRow>,
}

/// The held-out test set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Heldout {
    /// Its job seed; must differ from the data job's.
    pub seed: u64,
}

/// How each model is trained: one run per seed, each for exactly `epochs` epochs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainSettings {
    /// `agnostic`, `directions` or `directions-continuous` (the trainer's task names).
    pub task: String,
    /// Epochs per run; the run keeps the epoch with the best validation figure.
    pub epochs: u32,
    /// Training seeds (weights and shuffle): one run each.
    pub seeds: Vec<u64>,
    /// Network size: `small` or `alexnet`.
    #[serde(default = "default_model")]
    pub model: String,
    /// Scenarios per step.
    #[serde(default = "default_batch")]
    pub batch: usize,
    /// Adam learning rate.
    #[serde(default = "default_lr")]
    pub lr: f64,
    /// Final fraction of the epochs over which the learning rate falls to 2 %.
    #[serde(default)]
    pub decay: f64,
    /// `nominal` or `p_safe`.
    #[serde(default = "default_target")]
    pub target: String,
    /// `cpu` or `cuda` (a build with `--features cuda`); `farm suite run --device` overrides it.
    #[serde(default = "default_device")]
    pub device: String,
    /// Fractions of the training split's scenes to train on, each a row of its own (a
    /// data-size curve on the same test split); `[1.0]` trains on all of it.
    #[serde(default = "default_fractions")]
    pub fractions: Vec<f64>,
    /// Table 5.7 as the thesis does it: for each size listed (block count for Clutter, layer
    /// count for Jenga), one more run per seed trained and validated on the other listed sizes
    /// only, scored on the split's scenes of that size. Empty: none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub leave_one_size_out: Vec<u32>,
    /// Also train, per seed, the thesis' single-view network (a network of its own, every view
    /// a sample): its rows are Table 5.1's single-view and mean-view networks.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub single_view_network: bool,
}

fn default_device() -> String {
    "cpu".into()
}
fn default_fractions() -> Vec<f64> {
    vec![1.0]
}

fn default_model() -> String {
    "small".into()
}
fn default_batch() -> usize {
    32
}
fn default_lr() -> f64 {
    1e-4
}
fn default_target() -> String {
    "nominal".into()
}

/// How the trained models and the baselines are scored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSettings {
    /// The split scored (and whose scenes the bootstrap resamples).
    #[serde(default = "default_split")]
    pub split: String,
    /// Bootstrap rounds of the 95 % intervals (scenes resampled with replacement).
    #[serde(default = "default_rounds")]
    pub bootstrap_rounds: usize,
    /// Scenarios of the simulation-based baseline (the labeller on perceived poses, at the
    /// default noise), a stratified sample over every scene type and size; 0 leaves it out.
    #[serde(default)]
    pub simulation_sample: usize,
    /// The safe (stable) class's share per output in the thesis' own test split (Table 4.1
    /// for deletions, Table 4.2 per direction): the network and the geometry rule are also
    /// scored with each class re-weighted to it, so a figure leaning on the farm's majority
    /// class is read beside the one the thesis' balance gives. Empty: not scored so.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub thesis_balance: Vec<f64>,
}

fn default_split() -> String {
    "test".into()
}
fn default_rounds() -> usize {
    1000
}

impl Default for EvalSettings {
    fn default() -> Self {
        EvalSettings {
            split: default_split(),
            bootstrap_rounds: default_rounds(),
            simulation_sample: 0,
            thesis_balance: Vec::new(),
        }
    }
}

/// One row of the thesis' table, as printed there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThesisRow {
    /// The method as the thesis names it.
    pub method: String,
    /// The headline figure (the table's average column, or its one figure).
    pub figure: f64,
    /// Per-output figures (UP, FW, BK, LF, RT) where the table gives them.
    #[serde(default)]
    pub per_output: Vec<f64>,
    /// Where: table and page of the thesis.
    pub source: String,
}

impl SuiteSpec {
    /// Parses a suite file's text; `path` names it in errors.
    pub fn parse(path: &str, text: &str) -> Result<Self> {
        let spec: SuiteSpec = crate::job_spec::parse_toml(path, text, MAX_SUITE_BYTES)?;
        spec.validate(path)?;
        Ok(spec)
    }

    /// Reads and parses a suite file.
    pub fn read(path: &Path) -> Result<Self> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| PlanError::spec(&shown, "<file>", e.to_string()))?;
        Self::parse(&shown, &text)
    }

    fn validate(&self, path: &str) -> Result<()> {
        let bad = |field: &str, msg: String| Err(PlanError::spec(path, field, msg));
        let name_ok = !self.name.is_empty()
            && self.name.len() <= 64
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_');
        if !name_ok {
            return bad(
                "name",
                format!(
                    "expected 1-64 of a-z, 0-9, - and _ (it names results/<name>.json), got {:?}",
                    self.name
                ),
            );
        }
        let t = &self.train;
        if t.epochs == 0 || t.epochs > MAX_EPOCHS {
            return bad(
                "train.epochs",
                format!("expected 1..={MAX_EPOCHS}, got {}", t.epochs),
            );
        }
        if t.seeds.is_empty() || t.seeds.len() > MAX_SEEDS {
            return bad(
                "train.seeds",
                format!("expected 1..={MAX_SEEDS} seeds, got {}", t.seeds.len()),
            );
        }
        let mut seen = t.seeds.clone();
        seen.sort_unstable();
        seen.dedup();
        if seen.len() != t.seeds.len() {
            return bad(
                "train.seeds",
                format!("expected distinct seeds, got {:?}", t.seeds),
            );
        }
        if t.batch == 0 || t.batch > 4096 {
            return bad("train.batch", format!("expected 1..=4096, got {}", t.batch));
        }
        if !(t.lr.is_finite() && t.lr > 0.0 && t.lr < 1.0) {
            return bad("train.lr", format!("expected 0 < lr < 1, got {}", t.lr));
        }
        if !(0.0..=1.0).contains(&t.decay) {
            return bad(
                "train.decay",
                format!("expected a fraction in [0, 1], got {}", t.decay),
            );
        }
        if !["nominal", "p_safe"].contains(&t.target.as_str()) {
            return bad(
                "train.target",
                format!("expected nominal or p_safe, got {:?}", t.target),
            );
        }
        if !["cpu", "cuda"].contains(&t.device.as_str()) {
            return bad(
                "train.device",
                format!("expected cpu or cuda, got {:?}", t.device),
            );
        }
        let fractions_ok = !t.fractions.is_empty()
            && t.fractions.len() <= 5
            && t.fractions.iter().all(|f| *f > 0.0 && *f <= 1.0)
            && t.fractions.windows(2).all(|w| w[0] < w[1]);
        if !fractions_ok {
            return bad(
                "train.fractions",
                format!(
                    "expected 1-5 increasing fractions in (0, 1], got {:?}",
                    t.fractions
                ),
            );
        }
        let l = &t.leave_one_size_out;
        if !l.is_empty() {
            let distinct = l.iter().collect::<std::collections::BTreeSet<_>>().len() == l.len();
            if !(["agnostic", "directions"].contains(&t.task.as_str()) && l.len() >= 2 && distinct)
            {
                return bad(
                    "train.leave_one_size_out",
                    format!(
                        "expected 2 or more distinct sizes with task agnostic or directions, got {l:?} with task {:?}",
                        t.task
                    ),
                );
            }
        }
        // Keys the effect-mask suite does not read are refused, not ignored: its head and gate
        // are the small networks on nominal masks, trained on every training scene, and it has
        // no simulation-based row.
        if t.task == "effect-mask" {
            let unread = [
                ("train.model", t.model != default_model()),
                ("train.target", t.target != default_target()),
                ("train.fractions", t.fractions != default_fractions()),
                ("eval.simulation_sample", self.eval.simulation_sample != 0),
                ("train.single_view_network", t.single_view_network),
            ];
            if let Some((key, _)) = unread.iter().find(|(_, set)| *set) {
                return bad(
                    key,
                    "the effect-mask task does not read this key: remove it".into(),
                );
            }
        }
        let e = &self.eval;
        if !["train", "val", "test"].contains(&e.split.as_str()) {
            return bad(
                "eval.split",
                format!("expected train, val or test, got {:?}", e.split),
            );
        }
        if e.bootstrap_rounds < 100 || e.bootstrap_rounds > MAX_BOOTSTRAP_ROUNDS {
            return bad(
                "eval.bootstrap_rounds",
                format!(
                    "expected 100..={MAX_BOOTSTRAP_ROUNDS} (fewer give no usable 2.5 % tail), got {}",
                    e.bootstrap_rounds
                ),
            );
        }
        // An unknown task is refused by name where the task is read (`train.task`).
        let outputs = match self.train.task.as_str() {
            "agnostic" => Some(1),
            "directions" => Some(5),
            "directions-continuous" | "effect-mask" => Some(0),
            _ => None,
        };
        if let (Some(outputs), false) = (outputs, e.thesis_balance.is_empty()) {
            if e.thesis_balance.len() != outputs {
                return bad(
                    "eval.thesis_balance",
                    format!(
                        "expected one share per output of a weighted-F1 task (1 for agnostic, 5 for directions), got {} for task {:?}",
                        e.thesis_balance.len(),
                        self.train.task
                    ),
                );
            }
            if let Some(b) = e.thesis_balance.iter().find(|b| !(**b > 0.0 && **b < 1.0)) {
                return bad(
                    "eval.thesis_balance",
                    format!("expected shares strictly between 0 and 1, got {b}"),
                );
            }
        }
        if let (Some(h), Some(s)) = (&self.heldout, self.data.seed) {
            if h.seed == s {
                return bad(
                    "heldout.seed",
                    format!("expected a seed the training data never used, got the data job's own ({s})"),
                );
            }
        }
        for (i, r) in self.thesis_rows.iter().enumerate() {
            if !r.figure.is_finite() || r.per_output.iter().any(|f| !f.is_finite()) {
                return bad(
                    &format!("thesis_rows[{i}]"),
                    "expected finite figures".into(),
                );
            }
        }
        Ok(())
    }

    /// The suite as a suite file's text (what [`SuiteSpec::parse`] reads back).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| PlanError::spec("<suite>", "<toml>", e.to_string()))
    }

    /// The data job with its seed replaced: the held-out test set's job.
    pub fn heldout_job(&self) -> Option<JobSpec> {
        self.heldout.as_ref().map(|h| JobSpec {
            seed: Some(h.seed),
            ..self.data.clone()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"
name = "t"
title = "a test"
[data]
preset = "smoke"
seed = 5
[heldout]
seed = 6
[train]
task = "agnostic"
epochs = 1
seeds = [0, 1]
[[thesis_rows]]
method = "MVCNN"
figure = 0.981
source = "Table 5.1"
"#;

    #[test]
    fn a_suite_parses_with_its_defaults() {
        let s = SuiteSpec::parse("t.toml", SMALL).unwrap();
        assert_eq!(s.train.model, "small");
        assert_eq!(s.train.batch, 32);
        assert_eq!(s.eval, EvalSettings::default());
        assert_eq!(s.heldout_job().unwrap().seed, Some(6));
        assert_eq!(s.data.preset.as_deref(), Some("smoke"));
        let back = SuiteSpec::parse("again.toml", &s.to_toml().unwrap()).unwrap();
        assert_eq!(back, s, "written and read back");
    }

    #[test]
    fn bad_suites_are_refused_naming_the_field() {
        let cases = [
            (SMALL.replace("epochs = 1", "epochs = 0"), "train.epochs"),
            (SMALL.replace("seeds = [0, 1]", "seeds = []"), "train.seeds"),
            (
                SMALL.replace("seeds = [0, 1]", "seeds = [1, 1]"),
                "train.seeds",
            ),
            (SMALL.replace("name = \"t\"", "name = \"../x\""), "name"),
            (
                SMALL.replace("[heldout]\nseed = 6", "[heldout]\nseed = 5"),
                "heldout.seed",
            ),
            (SMALL.replace("preset = \"smoke\"", "presett = 1"), "data"),
            (
                format!("{SMALL}\n[eval]\nbootstrap_rounds = 3\n"),
                "eval.bootstrap_rounds",
            ),
            (format!("{SMALL}\n[eval]\nsplit = \"dev\"\n"), "eval.split"),
            (
                SMALL.replace(
                    "task = \"agnostic\"",
                    "task = \"agnostic\"\ntarget = \"soft\"",
                ),
                "train.target",
            ),
            (
                SMALL.replace(
                    "task = \"agnostic\"",
                    "task = \"agnostic\"\ndevice = \"tpu\"",
                ),
                "train.device",
            ),
            (
                SMALL.replace(
                    "task = \"agnostic\"",
                    "task = \"agnostic\"\nfractions = [0.5, 0.25]",
                ),
                "train.fractions",
            ),
            (
                SMALL.replace(
                    "task = \"agnostic\"",
                    "task = \"agnostic\"\nfractions = [0.0, 1.0]",
                ),
                "train.fractions",
            ),
        ];
        let cases = cases.into_iter().chain([
            (
                SMALL.replace(
                    "task = \"agnostic\"",
                    "task = \"agnostic\"\nleave_one_size_out = [5]",
                ),
                "train.leave_one_size_out",
            ),
            (
                SMALL.replace(
                    "task = \"agnostic\"",
                    "task = \"agnostic\"\nleave_one_size_out = [5, 5]",
                ),
                "train.leave_one_size_out",
            ),
        ]);
        let effect = SMALL.replace("task = \"agnostic\"", "task = \"effect-mask\"");
        assert!(SuiteSpec::parse("t.toml", &effect).is_ok());
        let cases = cases.into_iter().chain([
            (
                effect.replace(
                    "task = \"effect-mask\"",
                    "task = \"effect-mask\"\nmodel = \"alexnet\"",
                ),
                "train.model",
            ),
            (
                effect.replace(
                    "task = \"effect-mask\"",
                    "task = \"effect-mask\"\ntarget = \"p_safe\"",
                ),
                "train.target",
            ),
            (
                format!("{effect}\n[eval]\nsimulation_sample = 100\n"),
                "eval.simulation_sample",
            ),
        ]);
        for (text, field) in cases {
            let e = SuiteSpec::parse("t.toml", &text).unwrap_err().to_string();
            assert!(
                e.starts_with("t.toml: ") && e.contains(field),
                "{field}: {e}"
            );
        }
        let huge = "#".repeat(MAX_SUITE_BYTES + 1);
        assert!(SuiteSpec::parse("t.toml", &huge)
            .unwrap_err()
            .to_string()
            .contains("at most"));
    }
}
