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
use crate::control::run::RunState;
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
