//! The topics a recording adds to the live ones, so a run can be replayed
//! through the code (`mwr replay`): the localizer's state at the start,
//! every raw MCU sample, every command written, every tick's stored row
//! with the last sample in its pose, and the end. All JSON, floats written
//! shortest-round-trip (they read back bit for bit).

use std::sync::Arc;

use firmware_proto::{HostMsg, Sample};
use foxglove::{Context, RawChannel};
use serde::{Deserialize, Serialize};

use super::channels::{json_channel, log_json};
use crate::control::run::RunState;
use crate::supervisor::ReplayStart;
use crate::telemetry::TelemetryRow;

/// The replay topics.
pub mod topic {
    /// The localizer at the start ([`ReplayStart`]).
    pub const START: &str = "/mwr/replay/start";
    /// Each raw sample, as the MCU sent it.
    pub const SAMPLE: &str = "/mcu/sample";
    /// Each message written to the MCU.
    pub const COMMAND: &str = "/mcu/command";
    /// Each tick's stored row ([`TickRow`](super::TickRow)).
    pub const TICK: &str = "/mwr/replay/tick";
    /// How the run ended ([`RunEnd`](super::RunEnd)).
    pub const END: &str = "/mwr/replay/end";
}

/// One tick of a run as stored, and the last sample integrated into it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TickRow {
    /// The row (the same as the SQLite telemetry).
    pub row: TelemetryRow,
    /// `seq` of the last sample in the pose (`None` before any).
    pub sample_seq: Option<u32>,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunEnd {
    /// Final state.
    pub state: RunState,
    /// Why.
    pub reason: Option<String>,
}

/// The replay topics on one context.
pub struct Journal {
    start: Arc<RawChannel>,
    sample: Arc<RawChannel>,
    command: Arc<RawChannel>,
    tick: Arc<RawChannel>,
    end: Arc<RawChannel>,
}

impl Journal {
    /// Advertises the topics on `ctx`.
    pub fn new(ctx: &Arc<Context>) -> Result<Self, foxglove::FoxgloveError> {
        Ok(Self {
            start: json_channel(ctx, topic::START, "mwr.RunStart", START_SCHEMA)?,
            sample: json_channel(ctx, topic::SAMPLE, "mwr.Sample", SAMPLE_SCHEMA)?,
            command: json_channel(ctx, topic::COMMAND, "mwr.HostMsg", COMMAND_SCHEMA)?,
            tick: json_channel(ctx, topic::TICK, "mwr.TickRow", TICK_SCHEMA)?,
            end: json_channel(ctx, topic::END, "mwr.RunEnd", END_SCHEMA)?,
        })
    }

    /// The run's start.
    pub fn start(&mut self, s: &ReplayStart, ns: u64) {
        log_json(&self.start, s, ns);
    }

    /// A raw sample.
    pub fn sample(&mut self, s: &Sample, ns: u64) {
        log_json(&self.sample, s, ns);
    }

    /// A message written to the MCU.
    pub fn sent(&mut self, m: &HostMsg, ns: u64) {
        log_json(&self.command, m, ns);
    }

    /// A tick's row.
    pub fn tick(&mut self, row: &TelemetryRow, sample_seq: Option<u32>, ns: u64) {
        log_json(&self.tick, &TickRow { row: *row, sample_seq }, ns);
    }

    /// The end.
    pub fn end(&self, state: RunState, reason: Option<&str>, ns: u64) {
        log_json(&self.end, &RunEnd { state, reason: reason.map(str::to_string) }, ns);
    }
}

const START_SCHEMA: &str = r#"{"type":"object","title":"mwr.RunStart","description":"the localizer's configuration and state when the run started, and the sample before it","properties":{
"run_id":{"type":"integer"},"localizer":{"type":"object"},"state":{"type":"object"},
"prev_sample":{"type":["object","null"]},"first_seq":{"type":"integer"},"max_gap_samples":{"type":"integer"}}}"#;

const SAMPLE_SCHEMA: &str = r#"{"type":"object","title":"mwr.Sample","description":"one MCU sample as received (firmware-proto Sample)","properties":{
"seq":{"type":"integer"},"t_us":{"type":"integer","description":"MCU clock, µs since boot, wraps"},
"mice":{"type":"array","items":{"type":"array","items":{"type":"integer"}},"description":"cumulative counts [[x1,y1],[x2,y2]], wrapping at 2^16"},
"applied_cmd_seq":{"type":"integer"},"flags":{"type":"integer"},"battery_mv":{"type":"integer"}}}"#;

const COMMAND_SCHEMA: &str = r#"{"title":"mwr.HostMsg","description":"a message written to the MCU (firmware-proto HostMsg): \"Stop\", {\"SetPwm\":{\"seq\",\"duty\"}}, {\"Hello\":…}, …","type":["object","string"]}"#;

const TICK_SCHEMA: &str = r#"{"type":"object","title":"mwr.TickRow","description":"the run's stored telemetry row for one tick, and the last sample integrated into its pose","properties":{
"row":{"type":"object","properties":{"t_s":{"type":"number"},"x_mm":{"type":"number"},"y_mm":{"type":"number"},"heading_deg":{"type":"number"},"error_mm":{"type":"number"}}},
"sample_seq":{"type":["integer","null"]}}}"#;

const END_SCHEMA: &str = r#"{"type":"object","title":"mwr.RunEnd","properties":{
"state":{"type":"string"},"reason":{"type":["string","null"]}}}"#;
