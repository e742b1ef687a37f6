//! Dashboards and recordings: Foxglove live, every run as MCAP, replay.
//!
//! - [`channels`]: the topics and schemas, the same live and recorded.
//! - [`control`]: Foxglove as a remote control (teleop, parameters, services), behind `--foxglove-control`.
//! - [`front`]: the Foxglove port's front door (subprotocol names, limits);
//!   [`frames`]: its WebSocket-frame-aware pipe (message sizes, clients that do not read).
//! - [`journal`]: what a recording adds so a run can be replayed.
//! - [`live`]: the Foxglove WebSocket server, fed from what the loop publishes.
//! - [`recorder`]: one MCAP file per run, on its own thread.
//! - [`replay`]: a recording through localization and the fault judgement again.

pub mod channels;
pub mod control;
pub mod frames;
pub mod front;
pub mod journal;
pub mod live;
pub mod log_budget;
pub mod mcap_check;
pub mod recorder;
pub mod replay;
