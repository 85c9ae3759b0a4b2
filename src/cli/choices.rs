//! The CLI's closed choices as `clap::ValueEnum`s, so `--help` lists them and a wrong value
//! exits 2 naming the flag and every choice; each maps onto the library's own enum.

use clap::ValueEnum;

/// `--extraction`: the named models of `farm_schemas::ExtractionModel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExtractionArg {
    /// Driven as an infinite-mass body (the default).
    Kinematic,
    /// Orientation held, moved along the axis (datasets from before the models were named).
    Gripper,
    /// Only the motion along the axis imposed; the target may tip.
    Pull,
}

impl From<ExtractionArg> for farm_schemas::ExtractionModel {
    fn from(a: ExtractionArg) -> Self {
        match a {
            ExtractionArg::Gripper => farm_schemas::ExtractionModel::Gripper,
            ExtractionArg::Pull => farm_schemas::ExtractionModel::Pull,
            ExtractionArg::Kinematic => farm_schemas::ExtractionModel::Kinematic,
        }
    }
}

/// `--task`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TaskArg {
    /// Is deleting the target stable (binary cross-entropy).
    Agnostic,
    /// The five directions at known, high friction (five binary outputs).
    Directions,
    /// The five directions' mean over the three frictions (Huber loss).
    DirectionsContinuous,
    /// Per view and pixel, the blocks that move when the target is deleted (thesis §3.3; a
    /// fully convolutional head, weighted per-pixel cross-entropy).
    EffectMask,
}

impl TaskArg {
    /// The MVCNN's task; `None` for the effect-mask head, a network of its own.
    pub fn mvcnn(self) -> Option<farm_trainer::model::Task> {
        use farm_trainer::model::Task;
        match self {
            TaskArg::Agnostic => Some(Task::Agnostic),
            TaskArg::Directions => Some(Task::Directions),
            TaskArg::DirectionsContinuous => Some(Task::DirectionsContinuous),
            TaskArg::EffectMask => None,
        }
    }
}

/// `--target` of `farm train`: what a binary task's outputs learn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TargetArg {
    /// The nominal labels, 0 or 1 (the thesis).
    Nominal,
    /// Each label's p_safe, the fraction of the ensemble's perturbed rollouts that were safe
    /// (soft targets, the same binary cross-entropy; a dataset made with [labels.ensemble]).
    #[value(name = "p_safe", alias = "p-safe")]
    PSafe,
}

impl From<TargetArg> for farm_trainer::model::TargetKind {
    fn from(a: TargetArg) -> Self {
        match a {
            TargetArg::Nominal => Self::Nominal,
            TargetArg::PSafe => Self::PSafe,
        }
    }
}

/// `--model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelArg {
    /// The CPU-sized network (64 px views).
    Small,
    /// AlexNet's feature extractor (224 px views, a GPU).
    Alexnet,
}

impl From<ModelArg> for farm_trainer::model::Variant {
    fn from(a: ModelArg) -> Self {
        match a {
            ModelArg::Small => Self::Small,
            ModelArg::Alexnet => Self::Alexnet,
        }
    }
}

/// `--views` of `farm train`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ViewsArg {
    /// MVCNN: every view at once.
    Multi,
    /// One view at a time (the thesis' single-view models).
    Single,
}

impl From<ViewsArg> for farm_trainer::train::ViewMode {
    fn from(a: ViewsArg) -> Self {
        match a {
            ViewsArg::Multi => Self::Multi,
            ViewsArg::Single => Self::Single,
        }
    }
}

/// `--device`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DeviceArg {
    /// The CPU.
    Cpu,
    /// The first CUDA GPU (needs a build with `--features cuda`).
    Cuda,
}

impl DeviceArg {
    /// The device, checked before use: a missing GPU or a build without CUDA is bad input.
    pub fn open(self) -> anyhow::Result<candle_core::Device> {
        match self {
            DeviceArg::Cpu => Ok(candle_core::Device::Cpu),
            DeviceArg::Cuda => {
                farm_trainer::device::cuda(0).map_err(|e| super::InputError(e.to_string()).into())
            }
        }
    }
}

/// `--backend`: the OpenGL implementations of `farm_plan::render_config::Backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    /// Mesa's off-screen software rasteriser (CPU).
    Osmesa,
    /// EGL without a window system (Mesa surfaceless, or a GPU driver).
    Egl,
}

impl From<BackendArg> for farm_plan::render_config::Backend {
    fn from(a: BackendArg) -> Self {
        match a {
            BackendArg::Osmesa => Self::Osmesa,
            BackendArg::Egl => Self::Egl,
        }
    }
}
