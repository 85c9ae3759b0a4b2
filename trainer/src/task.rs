//! The trainer's task vocabulary, used across the crate and the CLI: what a model predicts
//! ([`Task`]), what its outputs learn ([`TargetKind`]) and which network ([`Variant`]).

use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainerError};

/// What the model predicts (thesis §4.2.1–4.2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// Skill-agnostic: is deleting the target stable? One logit, binary cross-entropy.
    Agnostic,
    /// Five directions, friction known (high, §4.2.2): five logits, binary cross-entropy.
    Directions,
    /// Five directions under a uniform friction prior: five values in [0, 1] (a sigmoid, see
    /// [`Mvcnn::loss`]), Huber loss.
    DirectionsContinuous,
}

impl Task {
    /// Every task name, as the CLI spells them.
    pub const NAMES: [&'static str; 3] = ["agnostic", "directions", "directions-continuous"];

    /// Parses a CLI name.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "agnostic" => Ok(Task::Agnostic),
            "directions" => Ok(Task::Directions),
            "directions-continuous" => Ok(Task::DirectionsContinuous),
            other => Err(TrainerError::config(
                "task",
                format!(
                    "unknown task `{other}`; expected one of: {}",
                    Task::NAMES.join(", ")
                ),
            )),
        }
    }

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Task::Agnostic => "agnostic",
            Task::Directions => "directions",
            Task::DirectionsContinuous => "directions-continuous",
        }
    }

    /// Outputs of the head.
    pub fn outputs(self) -> usize {
        match self {
            Task::Agnostic => 1,
            Task::Directions | Task::DirectionsContinuous => 5,
        }
    }
}

/// What a binary task's outputs are trained towards (`farm train --target`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum TargetKind {
    /// The nominal label, 0 or 1 (the thesis; the default).
    #[default]
    #[serde(rename = "nominal")]
    Nominal,
    /// The label's `p_safe` in [0, 1]: the fraction of the ensemble's perturbed rollouts that
    /// were safe (a dataset generated with `[labels.ensemble]`), a soft target under the same
    /// binary cross-entropy. Only for the binary tasks (`agnostic`, `directions`).
    #[serde(rename = "p_safe")]
    PSafe,
}

impl TargetKind {
    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            TargetKind::Nominal => "nominal",
            TargetKind::PSafe => "p_safe",
        }
    }

    /// Refuses a task this target kind does not apply to: `directions-continuous` has no
    /// `p_safe` target (its target is already a fraction, the mean over the three frictions).
    pub fn check(self, task: Task) -> Result<()> {
        if (task, self) == (Task::DirectionsContinuous, TargetKind::PSafe) {
            return Err(TrainerError::config(
                "target",
                "p_safe targets are for the binary tasks (agnostic, directions); \
                 directions-continuous already learns a fraction (the mean over the three \
                 frictions): train it with the nominal target",
            ));
        }
        Ok(())
    }

    /// Whether this is the default (`config.json` leaves the field out then, as runs from
    /// before the field did: they read back as nominal).
    pub fn is_nominal(&self) -> bool {
        *self == TargetKind::Nominal
    }
}

/// Network size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// A lossless 2×2 space-to-depth (5 × 64² → 20 × 32²), then four 3×3 convolutions (16–64
    /// channels), each with batch normalisation and 2×2 max pooling. Space-to-depth because
    /// the first layer's full-resolution activations dominated a CPU step (element-wise
    /// passes over 16 × 64² per view); the first convolution still sees every pixel, as a
    /// 6×6 stride-2 filter. Batch normalisation because a CPU budget allows a few epochs where
    /// the thesis ran 80 (docs/log/results-2026-12.md, docs/benchmarks.md).
    Small,
    /// AlexNet's feature extractor (64-192-384-256-256 channels, 11/5/3/3/3 kernels) with a
    /// 5-channel first layer; ≈0.7 G multiply-adds per 224 px view — a GPU model.
    Alexnet,
}

impl Variant {
    /// Parses a CLI name.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "small" => Ok(Variant::Small),
            "alexnet" => Ok(Variant::Alexnet),
            other => Err(TrainerError::config(
                "model",
                format!("unknown model `{other}`; expected small or alexnet"),
            )),
        }
    }
}
