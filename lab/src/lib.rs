//! The farm's lab, outside the product: the benchmark harnesses `farm bench` runs (`bench`,
//! one module per stage, each timing the product's own code beside a bare baseline where one
//! exists) and, under `examples/`, the one-off experiments whose runs docs/physics.md cites.
//! Product library crates never depend on this one; only the `farm` binary does, for
//! `farm bench`.

pub mod bench;
pub mod error;

pub use error::{LabError, Result};
