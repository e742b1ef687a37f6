//! Trials on the lockstep twin, scored against the truth, and what the
//! suites are made of.
//!
//! - [`trial`]: one tracking trial through the [`Harness`](crate::harness::Harness);
//! - [`suite`]: the paper's paths by name;
//! - [`pool`]: the worker pool the suites and the tuner share.

pub mod pool;
pub mod suite;
pub mod trial;

pub use trial::*;
