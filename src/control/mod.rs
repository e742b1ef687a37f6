//! The paper's method, sans-IO: no clock, no serial, no async. The daemon,
//! the twin's lockstep runner, calibration and the benchmarks all drive it.
//!
//! - [`localization`]: pose from two ball mice (`docs/method.md` §2).
//! - [`linearizer`]: velocity → PWM per elementary actuation (§3).
//! - [`angle_gain`]: the LA-G map θ → pair gains (§4.1–4.3).
//! - [`heading`]: heading P control with priority (§4.4).
//! - [`path`], [`reference`]: what to track (§4.5, §5).
//! - [`steering`]: where the robot faces along a path (§4.6).
//! - [`spline`], [`profile`]: smooth paths and the speed they allow (§4.7–4.8).
//! - [`route`]: a path as users give it (waypoints, smoothing, heading).
//! - [`controller`]: `lag`, `ik`, `lag_plus` behind one trait.
//! - [`metrics`]: IAE, ISE, max, RMS.
//! - [`model`]: what a shadow twin beside the robot must do, and its model error.
//! - [`ending`]: how a run ends (arrival deadband, settled, stalled).
//! - [`run`]: a run from start to outcome.
//! - [`teleop`]: driving by hand, under a deadman.

pub mod angle_gain;
pub mod bounds;
pub mod controller;
pub mod ending;
pub mod final_turn;
pub mod gain_space;
pub mod goto;
pub mod heading;
pub mod linearizer;
pub mod localization;
pub mod metrics;
pub mod model;
pub mod path;
pub mod profile;
pub mod reference;
pub mod route;
pub mod run;
pub mod spline;
pub mod steering;
pub mod teleop;
