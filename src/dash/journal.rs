//! The topics a recording adds to the live ones, so a run can be replayed
//! through the code (`mwr replay`): the localizer's state at the start,
//! every raw MCU sample, every command written, and the end (the ticks are
//! the live `/mwr/tick`). All JSON with schemas derived from the types
//! below, floats written shortest-round-trip (they read back bit for bit).
//!
//! The wire types of `firmware-proto` are recorded in the shape of
//! [`crate::wire`], which the dashboard apps can read.

use std::sync::Arc;

use firmware_proto::{HostMsg, Sample};
use foxglove::{Context, RawChannel};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::channels::{json_channel, log_json};
use crate::control::linearizer::{ActuationCurve, Linearizer};
use crate::control::run::{RunConfig, RunState};
use crate::supervisor::ReplayStart;
use crate::wire::{CommandJson, SampleJson};

/// The replay topics.
pub mod topic {
    /// The localizer at the start ([`ReplayStart`](crate::supervisor::ReplayStart)).
    pub const START: &str = "/mwr/replay/start";
    /// Each raw sample, as the MCU sent it ([`SampleJson`](crate::wire::SampleJson)).
    pub const SAMPLE: &str = "/mcu/sample";
    /// Each message written to the MCU ([`CommandJson`](crate::wire::CommandJson)).
    pub const COMMAND: &str = "/mcu/command";
    /// How the run ended ([`RunEnd`](super::RunEnd)).
    pub const END: &str = "/mwr/replay/end";

    /// Every one of them.
    pub const ALL: [&str; 4] = [START, SAMPLE, COMMAND, END];
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RunEnd {
    /// Final state.
    pub state: RunState,
    /// Why (absent for a run completed in tolerance without more to say).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// The `run.json` attachment: how the run was driven.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunAttachment {
    /// The path's id.
    pub path_id: i64,
    /// The run's settings as it started.
    pub config: RunConfig,
}

/// The `calibration.json` attachment: the linearizer the run used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationAttachment {
    /// The calibration's name.
    pub name: String,
    /// Its velocity limit as the run used it, mm/s.
    pub v_max_mm_s: f64,
    /// The four curves, [`Actuation::ALL`](crate::robot::Actuation::ALL) order.
    pub actuations: [ActuationCurve; 4],
    /// The battery voltage they were measured at, mV (absent: no battery
    /// compensation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_ref_mv: Option<f64>,
}

impl CalibrationAttachment {
    /// The linearizer it describes, named.
    pub fn linearizer(&self) -> (String, Linearizer) {
        let lin = Linearizer::new(self.actuations, self.v_max_mm_s);
        let lin = match self.battery_ref_mv {
            Some(mv) => lin.with_battery_ref(mv),
            None => lin,
        };
        (self.name.clone(), lin)
    }
}

/// The replay topics on one context.
pub struct Journal {
    start: Arc<RawChannel>,
    sample: Arc<RawChannel>,
    command: Arc<RawChannel>,
    end: Arc<RawChannel>,
}

impl Journal {
    /// Advertises the topics on `ctx`.
    pub fn new(ctx: &Arc<Context>) -> Result<Self, foxglove::FoxgloveError> {
        Ok(Self {
            start: json_channel::<ReplayStart>(ctx, topic::START)?,
            sample: json_channel::<SampleJson>(ctx, topic::SAMPLE)?,
            command: json_channel::<CommandJson>(ctx, topic::COMMAND)?,
            end: json_channel::<RunEnd>(ctx, topic::END)?,
        })
    }

    /// The run's start.
    pub fn start(&mut self, s: &ReplayStart, ns: u64) {
        log_json(&self.start, s, ns);
    }

    /// A raw sample.
    pub fn sample(&mut self, s: &Sample, ns: u64) {
        log_json(&self.sample, &SampleJson::from(s), ns);
    }

    /// A message written to the MCU.
    pub fn sent(&mut self, m: &HostMsg, ns: u64) {
        log_json(&self.command, &CommandJson::from(m), ns);
    }

    /// The end.
    pub fn end(&self, state: RunState, reason: Option<&str>, ns: u64) {
        log_json(&self.end, &RunEnd { state, reason: reason.map(str::to_string) }, ns);
    }
}
