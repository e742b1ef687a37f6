//! Bring-up: does the robot match its description? A short guided motion
//! test in which the mice judge the wiring — a motor turning the wrong way,
//! two channels swapped, a mouse turned or mirrored, a mouse that does not
//! see the floor — a hand turn that measures the mouse spacing, and a push
//! along a ruler that measures each mouse's scale. The
//! result is a proposed robot description, shown as a diff.
//!
//! - [`procedure`]: what to drive, tick by tick (sans-IO).
//! - [`scale`]: each mouse's scale from a push of a measured length.
//! - [`umbmark`]: the square driven both ways, E_max,syst, and the
//!   corrections to D and mouse 2's mount that explain it (sans-IO).
//! - [`analysis`]: what the counts say about the wiring (sans-IO); the
//!   hypotheses it weighs and what each means for the description live in
//!   `hypothesis` and `fix`.
//!
//! The supervisor runs the procedure as a job like a run or a calibration,
//! so the e-stop, the link checks and the watchdog guard it the same way;
//! `mwr doctor` and the UI's Robot tab drive it.

pub mod analysis;
mod finding;
mod fix;
mod hypothesis;
pub mod job;
pub mod procedure;
pub mod scale;
pub mod umbmark;

pub use analysis::{Diagnosis, Finding, Severity, diagnose};
pub use job::DoctorJob;
pub use procedure::{BringUp, DoctorConfig, Evidence, HandPush, MotionTest, Stage};
