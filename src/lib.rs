//! mwr: host daemon for a Mecanum-wheeled robot — ball-mouse localization,
//! linearized actuation and LA-G path tracking. The method is written down
//! in `docs/method.md`.
//!
//! - [`geometry`], [`robot`]: conventions and kinematics, written once.
//! - [`access`]: who may talk to the daemon (Host, Origin, token), for every port.
//! - [`control`]: the method, sans-IO.
//! - [`session`]: the host side of the wire protocol, sans-IO.
//! - [`supervisor`]: every decision about faults, jobs and the link, sans-IO.
//! - [`status`]: the daemon's published state, defined once (`/api/status`, Foxglove, MCAP).
//! - [`telemetry`]: one control tick, defined once (`/api/ws`, a run's rows, Foxglove, MCAP).
//! - [`wire`]: the protocol's messages as recordings hold them.
//! - [`write_health`]: whether writes to disk succeed (a full disk stops the run).
//! - [`sim`]: the twin, a simulated robot running the real firmware core.
//! - [`harness`]: the twin under the supervisor, in lockstep.
//! - [`experiment`]: one tracking trial on the twin, scored against the truth.
//! - [`calibrate`]: the linearizer from open-loop step responses.
//! - [`doctor`]: bring-up — the mice judge the wiring against the robot description.
//! - [`svg`]: the figures.
//! - [`tagged`], [`strict_json`]: request bodies read as their JSON Schema says.
//! - [`dash`]: Foxglove live, every run recorded as MCAP, and replay.
//! - [`daemon`]: `mwr serve` — the supervisor's I/O: serial link, loop, storage, HTTP/WebSocket API.
//! - [`bench`]: the paper's experiments and the performance figures.
//! - [`tune`]: a controller's gains searched on the fitted twin (`mwr tune`).

pub mod access;
pub mod bench;
pub mod bound;
pub mod calibrate;
pub mod control;
pub mod daemon;
pub mod dash;
pub mod doctor;
pub mod experiment;
pub mod geometry;
pub mod harness;
pub mod robot;
pub mod session;
pub mod sim;
pub mod status;
pub mod strict_json;
pub mod supervisor;
pub mod svg;
pub mod tagged;
pub mod telemetry;
pub mod tune;
pub mod wire;
pub mod write_health;
