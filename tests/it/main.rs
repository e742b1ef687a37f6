//! The integration tests, in one binary: built once, linked once, and run
//! two at a time across all the modules (each module is what was a test
//! file of its own).
//!
//! - [`daemon`]: `mwr serve` over real HTTP and WebSocket.
//! - [`hostile`]: the daemon against a hostile tester; [`foxglove_port`]: the Foxglove port's guards;
//!   [`limits`]: the README's limits and the last small cases.
//! - [`recording`]: runs recorded as MCAP and replayed; [`damaged`]: damaged recordings; [`disk_full`]: a full disk.
//! - [`resources`]: descriptors and memory under REST and download load;
//!   [`heavy`]: big requests that must not wait in front of the e-stop or the loop.
//! - [`bringup`]: the bring-up against miswired twins.
//! - [`calibration`], [`closed_loop`], [`endings`], [`battery`], [`bench`]: the method on the twin;
//!   [`turning`]: paths that turn the robot, with the defaults; [`umbmark`]: the odometry's systematic error.
//! - [`teleop`]: driving by hand and go-to, the deadman measured from the ticks.
//! - [`twin`], [`sim_pty`]: the twin itself, and behind a real pty; [`shadow`]: the shadow twin beside a run.
//! - [`web_ui`]: the web UI in a real headless Chromium; [`web_drive`]: its Drive tab.

mod support;

mod battery;
mod bench;
mod bringup;
mod calibration;
mod closed_loop;
mod daemon;
mod damaged;
mod disk_full;
mod endings;
mod extended;
mod foxglove_port;
mod heavy;
mod hostile;
mod layers;
mod limits;
mod recording;
mod resources;
mod shadow;
mod sim_pty;
mod teleop;
mod tune;
mod turning;
mod twin;
mod umbmark;
mod web_drive;
mod web_ui;
mod wheels;
