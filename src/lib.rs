//! mwr: host daemon for a Mecanum-wheeled robot — ball-mouse localization,
//! linearized actuation and LA-G path tracking (see `../shared/paper`).
//!
//! - [`geometry`], [`robot`]: conventions and kinematics, written once.
//! - [`control`]: the method, sans-IO.
//! - [`session`]: the host side of the wire protocol, sans-IO.
//! - [`sim`]: the twin, a simulated robot running the real firmware core.
//! - [`experiment`]: one tracking trial on the twin, scored against the truth.
//! - [`calibrate`]: the linearizer from open-loop step responses (paper §III).
//! - [`svg`]: the figures.
//! - [`daemon`]: `mwr serve` — control loop, serial link, storage, HTTP/WebSocket API.
//! - [`bench`]: the paper's experiments and the performance figures.
#![warn(missing_docs)]

pub mod bench;
pub mod calibrate;
pub mod control;
pub mod daemon;
pub mod experiment;
pub mod geometry;
pub mod robot;
pub mod session;
pub mod sim;
pub mod svg;
