//! The arguments of `mwr bench umbmark`, shared by the twin benchmark and
//! the guided procedure.

use std::path::PathBuf;

/// Arguments of `mwr bench umbmark`.
#[derive(Debug, clap::Args)]
pub struct UmbmarkArgs {
    /// The square's side, mm (200..5000).
    #[arg(long, default_value_t = 1000.0)]
    pub side_mm: f64,
    /// Squares per direction (1..20).
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// The twins' seed.
    #[arg(long, default_value_t = 3)]
    pub seed: u64,
    /// A real robot: drive the square on it and ask for the measured return
    /// offsets (the guided procedure) instead of the twin benchmark.
    #[arg(long)]
    pub serial: Option<PathBuf>,
    /// The guided procedure on the twin behind a pty, in real time: the
    /// twin's ground truth is the measurement (to try the procedure).
    #[arg(long)]
    pub guided: bool,
    /// Guided: the robot description (default: as `mwr serve` finds it).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Guided: the calibration file (default: the paper's curves).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Guided: write the proposed description to this file.
    #[arg(long)]
    pub write: Option<PathBuf>,
}
