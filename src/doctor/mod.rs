//! Bring-up: does the robot match its description? A short guided motion
//! test in which the mice judge the wiring — a motor turning the wrong way,
//! two channels swapped, a mouse turned or mirrored, a mouse that does not
//! see the floor — and a hand turn that measures the mouse spacing. The
//! result is a proposed robot description, shown as a diff.
//!
//! - [`procedure`]: what to drive, tick by tick (sans-IO).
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
pub mod procedure;

pub use analysis::{Diagnosis, Finding, Severity, diagnose};
pub use procedure::{BringUp, DoctorConfig, Evidence, MotionTest, Stage};

use crate::robot::RobotDescription;

/// Wheel names by 0-based index.
pub fn wheel_name(index: usize) -> &'static str {
    ["front-right", "front-left", "rear-right", "rear-left"][index & 3]
}

/// The lines of `new`'s TOML that differ from `old`'s, each under its
/// table header: `-` the line now, `+` the proposed one. Empty if equal.
///
/// Both are the same struct serialized the same way, so their lines pair
/// up one to one.
pub fn toml_diff(old: &RobotDescription, new: &RobotDescription) -> String {
    let (a, b) = (old.to_toml(), new.to_toml());
    let mut out = String::new();
    let mut table = "";
    let mut shown = "";
    for (x, y) in a.lines().zip(b.lines()) {
        if x.starts_with('[') {
            table = x;
            continue;
        }
        if x != y {
            if table != shown && !table.is_empty() {
                out += table;
                out.push('\n');
                shown = table;
            }
            out += &format!("-{x}\n+{y}\n");
        }
    }
    out
}
