//! `mwr bench`: the paper's experiments, side by side for every controller,
//! and the performance figures.
//!
//! - [`paper`]: the suite on the lockstep twin.
//! - [`extended`]: paths as users draw them, and the geometry claim.
//! - [`findings`]: the paper's findings beside the twin's figures.
//! - [`report`]: `results.json`, `tables.md`, SVG figures.
//! - [`pool`]: the suites' worker pool.
//! - [`perf`]: control tick cost, lockstep speed, daemon loop timing under load.
//! - [`estop`]: the e-stop's answer time, alone and under big previews.
//! - [`tune`]: `mwr tune` judged on the unit it was tuned for.
//! - [`umbmark`]: UMBmark on twins with injected systematic errors, before and after the corrections.
//! - [`resources`]: descriptors and memory a daemon holds under REST and download load.

pub mod estop;
pub mod extended;
pub mod findings;
pub mod fleet;
pub mod paper;
pub mod perf;
pub mod report;
pub mod resources;
pub mod stats;
pub mod tune;
pub mod umbmark;
