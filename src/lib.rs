//! mwr: host daemon for a Mecanum-wheeled robot — ball-mouse localization,
//! linearized actuation and LA-G path tracking. The method is written down
//! in `docs/method.md`.
//!
//! ## Floors
//!
//! Each module stands on the floors below it: it imports from them and from
//! its own floor, never from above, and no files import each other in a
//! loop of any length. `tests/it/layers.rs` reads this table and holds the
//! code to it, naming the file and line of an import that breaks it.
//!
//! | floor | modules | what |
//! |---|---|---|
//! | 0 | [`geometry`], [`bound`], [`tagged`], [`strict_json`], [`partial`], [`wire`], [`svg`], [`access`], [`write_health`] | conventions, input rules (a body read as its schema says, some of a type's fields laid over it), the recorded wire messages, figures, who may talk to the daemon, whether disk writes succeed |
//! | 1 | [`robot`] | the robot description and its kinematics |
//! | 2 | [`control`] | the method, sans-IO: localization, linearizer, LA-G, paths, references, controllers, metrics, a run |
//! | 3 | [`session`], [`doctor`], [`calibrate`], [`vda`] | the protocol's host side, the bring-up, the calibration, the fleet protocol (VDA 5050) — sans-IO |
//! | 4 | [`telemetry`], [`status`] | one control tick and the daemon's published state, each defined once |
//! | 5 | [`supervisor`] | every decision about faults, jobs and the link, sans-IO |
//! | 6 | [`sim`] | the twin: a simulated robot running the real firmware core, and the twin fitted from a calibration |
//! | 7 | [`harness`] | the twin under the supervisor, in lockstep |
//! | 8 | [`experiment`], [`tune`] | trials on the twin scored against the truth, the suites' paths; gains searched on the fitted twin |
//! | 9 | [`dash`] | Foxglove live, every run recorded as MCAP, and replay |
//! | 10 | [`daemon`] | `mwr serve`: the supervisor's I/O — serial link, loop, storage, HTTP/WebSocket API |
//! | 11 | [`bench`] | the paper's experiments and the performance figures |
//! | 12 | `cli` | the subcommands (the binary) |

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
pub mod partial;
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
pub mod vda;
pub mod wire;
pub mod write_health;
