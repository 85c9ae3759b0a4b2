//! Rapier physics: building a world from a scene, settling it, and the deletion and extraction
//! experiments that produce labels.

pub mod agnostic;
pub mod extract;
pub mod judge;
pub mod settle;
pub mod shortcut;
pub mod world;

pub use agnostic::delete_and_measure;
pub(crate) use agnostic::deletion;
pub use extract::decided_m;
pub use extract::{
    extract_and_measure, extract_skewed, extract_to_end, held_load_shares, TARGET_ANGULAR_DAMPING,
};
pub use settle::{settle, SettleOutcome};
pub use shortcut::Until;
pub use world::SimWorld;
