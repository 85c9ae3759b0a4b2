//! `farm bench STAGE`: one module per stage, each returning a serialisable report whose
//! figures docs/benchmarks.md records.

pub mod coordinator;
pub mod encode;
pub mod physics;
pub mod read;
pub mod render;
pub mod split;
pub mod train;
pub mod write;
