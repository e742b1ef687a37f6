//! The wire protocol's messages as mwr records them: JSON in a shape the
//! dashboard apps can read — a sample's counters named one by one (not an
//! array of arrays), a command as one object with a `kind` (not a Rust
//! enum's string-or-object) — converted back exactly for the replay.

use firmware_proto::{Flags, HostMsg, Sample};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One MCU sample as recorded: `firmware_proto::Sample`, field for field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SampleJson {
    /// Sequence number, counting every sample since the MCU booted.
    pub seq: u32,
    /// The MCU's clock, µs since boot (wraps).
    pub t_us: u32,
    /// Mouse 1's cumulative count along its sensor's x axis (wraps at 2¹⁶).
    pub mouse1_x: u16,
    /// Mouse 1's cumulative count along its sensor's y axis.
    pub mouse1_y: u16,
    /// Mouse 2's cumulative count along its sensor's x axis.
    pub mouse2_x: u16,
    /// Mouse 2's cumulative count along its sensor's y axis.
    pub mouse2_y: u16,
    /// The last `SetPwm` sequence number the MCU applied.
    pub applied_cmd_seq: u32,
    /// Status bits (PROTOCOL.md: watchdog tripped, mouse overflow and
    /// timeout, reset, motors idle, receive error).
    pub flags: u8,
    /// Battery voltage, mV.
    pub battery_mv: u16,
}

impl From<&Sample> for SampleJson {
    fn from(s: &Sample) -> Self {
        let [[mouse1_x, mouse1_y], [mouse2_x, mouse2_y]] = s.mice;
        SampleJson {
            seq: s.seq,
            t_us: s.t_us,
            mouse1_x,
            mouse1_y,
            mouse2_x,
            mouse2_y,
            applied_cmd_seq: s.applied_cmd_seq,
            flags: s.flags.0,
            battery_mv: s.battery_mv,
        }
    }
}

impl From<SampleJson> for Sample {
    fn from(s: SampleJson) -> Self {
        Sample {
            seq: s.seq,
            t_us: s.t_us,
            mice: [[s.mouse1_x, s.mouse1_y], [s.mouse2_x, s.mouse2_y]],
            applied_cmd_seq: s.applied_cmd_seq,
            flags: Flags(s.flags),
            battery_mv: s.battery_mv,
        }
    }
}

/// What a command was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CommandKind {
    /// `Hello`: the handshake.
    Hello,
    /// `SetPwm`: the four duties.
    SetPwm,
    /// `Stop`: every motor off.
    Stop,
    /// `Configure`: watchdog and sample period.
    Configure,
    /// `Ping`.
    Ping,
}

/// One message written to the MCU, as recorded: `firmware_proto::HostMsg`
/// as one object, `kind` saying which and the fields that kind has.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CommandJson {
    /// Which message.
    pub kind: CommandKind,
    /// `SetPwm`: its sequence number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seq: Option<u32>,
    /// `SetPwm`: the duties per motor channel, −255..255.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duty: Option<[i16; 4]>,
    /// `Hello`: the host's protocol version.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol_version: Option<u16>,
    /// `Configure`: the watchdog, ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub watchdog_ms: Option<u16>,
    /// `Configure`: the sample period, µs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_period_us: Option<u32>,
    /// `Ping`: its nonce.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nonce: Option<u32>,
}

impl From<&HostMsg> for CommandJson {
    fn from(m: &HostMsg) -> Self {
        let none = |kind| CommandJson {
            kind,
            seq: None,
            duty: None,
            protocol_version: None,
            watchdog_ms: None,
            sample_period_us: None,
            nonce: None,
        };
        match *m {
            HostMsg::Hello { protocol_version } => {
                CommandJson { protocol_version: Some(protocol_version), ..none(CommandKind::Hello) }
            }
            HostMsg::SetPwm { seq, duty } => {
                CommandJson { seq: Some(seq), duty: Some(duty), ..none(CommandKind::SetPwm) }
            }
            HostMsg::Stop => none(CommandKind::Stop),
            HostMsg::Configure { watchdog_ms, sample_period_us } => CommandJson {
                watchdog_ms: Some(watchdog_ms),
                sample_period_us: Some(sample_period_us),
                ..none(CommandKind::Configure)
            },
            HostMsg::Ping { nonce } => CommandJson { nonce: Some(nonce), ..none(CommandKind::Ping) },
        }
    }
}

impl TryFrom<CommandJson> for HostMsg {
    type Error = String;

    fn try_from(c: CommandJson) -> Result<Self, String> {
        let kind = c.kind;
        fn need<T>(v: Option<T>, kind: CommandKind, field: &str) -> Result<T, String> {
            v.ok_or_else(|| format!("a {kind:?} command without `{field}`"))
        }
        Ok(match c.kind {
            CommandKind::Hello => {
                HostMsg::Hello { protocol_version: need(c.protocol_version, kind, "protocol_version")? }
            }
            CommandKind::SetPwm => {
                HostMsg::SetPwm { seq: need(c.seq, kind, "seq")?, duty: need(c.duty, kind, "duty")? }
            }
            CommandKind::Stop => HostMsg::Stop,
            CommandKind::Configure => HostMsg::Configure {
                watchdog_ms: need(c.watchdog_ms, kind, "watchdog_ms")?,
                sample_period_us: need(c.sample_period_us, kind, "sample_period_us")?,
            },
            CommandKind::Ping => HostMsg::Ping { nonce: need(c.nonce, kind, "nonce")? },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_and_commands_convert_back_exactly() {
        let s = Sample {
            seq: 7,
            t_us: 4_000_123,
            mice: [[1, 65_535], [300, 2]],
            applied_cmd_seq: 5,
            flags: Flags::MOTORS_IDLE.with(Flags::RESET),
            battery_mv: 12_150,
        };
        assert_eq!(Sample::from(SampleJson::from(&s)), s);
        for m in [
            HostMsg::Hello { protocol_version: 2 },
            HostMsg::SetPwm { seq: 9, duty: [1, -2, 255, -255] },
            HostMsg::Stop,
            HostMsg::Configure { watchdog_ms: 100, sample_period_us: 5_000 },
            HostMsg::Ping { nonce: 3 },
        ] {
            let json = serde_json::to_string(&CommandJson::from(&m)).unwrap();
            let back: CommandJson = serde_json::from_str(&json).unwrap();
            assert_eq!(HostMsg::try_from(back), Ok(m), "{json}");
        }
    }
}
