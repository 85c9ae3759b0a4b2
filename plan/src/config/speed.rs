//! The labeller's speed techniques (docs/labels.md "Speed").

use serde::{Deserialize, Serialize};

/// Two ways to label faster (docs/labels.md "Speed"; what they cost in labels:
/// docs/benchmarks.md "Labelling speed"). Each can move a verdict only where a block's
/// displacement lies within a creep of its threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedConfig {
    /// Stop a deletion or a pull once its drive is over (the block is gone; the pulled block
    /// touches nothing) and every other block has stayed under the settle thresholds for the
    /// settle window: what is left of the window would move nothing further.
    pub rest_stop: bool,
    /// Make fixed, for one deletion, every block wholly below the target that does not touch
    /// it (those only lose load); should a block touch a frozen one that did not, the deletion
    /// runs again with nothing frozen. Not for pulls: how much of the load above a driven
    /// target takes depends on how the blocks under it give, and a frozen base changed that
    /// (docs/labels.md "Speed").
    pub freeze_unreached: bool,
    /// Stop a pull once another block's centre has moved by more than the threshold times
    /// `borderline_ratio` squared: its verdict is then decided, and its `effect` lists the
    /// blocks displaced so far (the deletion's effect, the thesis' effect mask, always covers
    /// the whole window).
    pub stop_when_decided: bool,
}

impl Default for SpeedConfig {
    fn default() -> Self {
        SpeedConfig {
            rest_stop: true,
            freeze_unreached: true,
            stop_when_decided: true,
        }
    }
}

impl SpeedConfig {
    /// Both techniques off: every experiment runs its whole window with every block free.
    pub const OFF: SpeedConfig = SpeedConfig {
        rest_stop: false,
        freeze_unreached: false,
        stop_when_decided: false,
    };
}
