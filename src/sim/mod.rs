//! The twin: a simulated Mecanum robot running the real firmware core.
//! This module models the robot only; [`crate::harness`] drives it.
//!
//! - [`config`]: one serde struct with documented defaults (the paper's robot).
//! - [`plant`]: motors, rigid body, ground truth.
//! - [`mice`]: the two ball mice, down to PS/2 packets.
//! - [`line`]: UART timing and line faults.
//! - [`twin`]: all of it around the firmware core.
//! - [`pty`]: the twin in real time behind a pseudo-terminal.
//! - [`at_pins`]: the plant and mice alone, for a firmware emulated elsewhere.
//! - [`fit`]: the twin fitted from a calibration; [`shadow`]: its plant
//!   stepped beside the robot (the supervisor's model error).

pub mod at_pins;
pub mod config;
pub mod fit;
pub mod line;
pub mod mice;
pub mod plant;
pub mod pty;
pub mod rng;
pub mod shadow;
pub mod twin;

pub use config::{FaultEvent, FaultKind, TwinConfig, TwinPreset};
pub use pty::{PtyTwin, TwinDriver};
pub use twin::{Truth, Twin};
