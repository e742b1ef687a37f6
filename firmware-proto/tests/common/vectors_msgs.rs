// The messages of PROTOCOL.md's test vectors (shared by tests/vectors.rs and
// examples/vectors.rs).
use firmware_proto::{FaultCode, Flags, HelloReply, HostMsg, McuMsg, Sample};

pub const HOST: &[HostMsg] = &[
    HostMsg::Hello { protocol_version: 2 },
    HostMsg::SetPwm { seq: 300, duty: [120, -120, 0, -255] },
    HostMsg::Stop,
    HostMsg::Configure { watchdog_ms: 100, sample_period_us: 5000 },
    HostMsg::Ping { nonce: 0xDEAD_BEEF },
];

pub const MCU: &[McuMsg] = &[
    McuMsg::HelloReply(HelloReply {
        protocol_version: 2,
        firmware_version: [0, 2, 0],
        um_per_count: 10,
        sample_period_us: 5000,
        watchdog_ms: 100,
    }),
    McuMsg::Sample(Sample {
        seq: 1234,
        t_us: 6_170_000,
        mice: [[65_518, 25], [40_000, 3]],
        applied_cmd_seq: 300,
        flags: Flags(Flags::MOUSE2_OVERFLOW.0 | Flags::MOTORS_IDLE.0),
        battery_mv: 12_200,
    }),
    McuMsg::Pong { nonce: 0xDEAD_BEEF },
    McuMsg::Fault { code: FaultCode::InvalidDuty, detail: 300 },
    McuMsg::Configured { watchdog_ms: 100, sample_period_us: 5000 },
];

/// `Hello` and `HelloReply` of protocol version 1: frozen, so a host of any
/// version reads them and can name the MCU's version.
pub const FROZEN_HOST: HostMsg = HostMsg::Hello { protocol_version: 1 };
/// See [`FROZEN_HOST`].
pub const FROZEN_MCU: McuMsg = McuMsg::HelloReply(HelloReply {
    protocol_version: 1,
    firmware_version: [0, 1, 0],
    um_per_count: 10,
    sample_period_us: 5000,
    watchdog_ms: 100,
});
