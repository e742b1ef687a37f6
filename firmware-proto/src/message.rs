//! The messages exchanged between the host and the MCU, both directions.
//!
//! Field order is wire order: postcard encodes struct fields in declaration
//! order and enum variants by their index, so **never reorder fields or
//! variants**; append new variants at the end and bump
//! [`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION) for any other change.
//! `PROTOCOL.md` documents every byte.

use serde::{Deserialize, Serialize};

/// Largest PWM magnitude; a duty is a signed value in `-MAX_DUTY..=MAX_DUTY`.
pub const MAX_DUTY: i16 = 255;

/// A message from the host to the MCU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum HostMsg {
    /// Opens a session. The MCU stops the motors, clears the
    /// [`Flags::RESET`] flag and answers with [`McuMsg::HelloReply`].
    /// Its encoding is frozen across protocol versions so that a mismatch
    /// can always be detected.
    Hello {
        /// The host's [`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION).
        protocol_version: u16,
    },
    /// Sets the four motor duties and feeds the watchdog.
    SetPwm {
        /// Host sequence number, echoed in [`Sample::applied_cmd_seq`]; wraps.
        seq: u32,
        /// Duty per wheel 1..4 (index 0 = wheel 1), `-255..=255`; the sign is
        /// the direction (positive = the wheel rolls the robot forward).
        duty: [i16; 4],
    },
    /// Stops all motors at once and disarms the watchdog.
    Stop,
    /// Sets the watchdog and sample period; the MCU clamps both to its
    /// supported range and answers with [`McuMsg::Configured`].
    Configure {
        /// Motors stop when no valid `SetPwm` arrives for this long.
        watchdog_ms: u16,
        /// Period of [`McuMsg::Sample`] messages, in microseconds.
        sample_period_us: u32,
    },
    /// Liveness check, answered with [`McuMsg::Pong`] carrying the nonce.
    Ping {
        /// Echoed back unchanged.
        nonce: u32,
    },
}

/// A message from the MCU to the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum McuMsg {
    /// Answer to [`HostMsg::Hello`]; frozen encoding, like `Hello`.
    HelloReply(HelloReply),
    /// One sampling period's worth of sensor data.
    Sample(Sample),
    /// Answer to [`HostMsg::Ping`].
    Pong {
        /// The nonce of the ping.
        nonce: u32,
    },
    /// Something the host should know went wrong on the MCU.
    Fault {
        /// What went wrong.
        code: FaultCode,
        /// Code-specific detail (see [`FaultCode`]).
        detail: u32,
    },
    /// Answer to [`HostMsg::Configure`] with the values actually applied.
    Configured {
        /// Applied watchdog timeout.
        watchdog_ms: u16,
        /// Applied sample period.
        sample_period_us: u32,
    },
}

/// What the MCU reports about itself at the start of a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HelloReply {
    /// The MCU's [`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION).
    pub protocol_version: u16,
    /// Firmware version, `[major, minor, patch]`.
    pub firmware_version: [u8; 3],
    /// Mouse resolution: micrometres of travel per count.
    pub um_per_count: u16,
    /// Current sample period.
    pub sample_period_us: u32,
    /// Current watchdog timeout.
    pub watchdog_ms: u16,
}

/// Sensor data for one sample period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sample {
    /// Sample sequence number, +1 per sample since boot; wraps.
    pub seq: u32,
    /// MCU clock at emission, microseconds since boot; wraps after ~71.6 min.
    pub t_us: u32,
    /// Each mouse's counts since boot, per axis, wrapping at 2¹⁶:
    /// `mice[m] = [x, y]` for mouse 1 (`m = 0`) and mouse 2 (`m = 1`), robot
    /// frame (x right, y forward). The host takes the difference of
    /// consecutive samples modulo 2¹⁶, so a lost sample loses no motion.
    pub mice: [[u16; 2]; 2],
    /// `seq` of the last `SetPwm` applied (0 before the first one).
    pub applied_cmd_seq: u32,
    /// Status bits, see [`Flags`].
    pub flags: Flags,
    /// Battery voltage in millivolts.
    pub battery_mv: u16,
}

/// Status bits carried by every [`Sample`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Flags(pub u8);

impl Flags {
    /// The watchdog stopped the motors and no `SetPwm` has re-armed it yet.
    pub const WATCHDOG_TRIPPED: Flags = Flags(1 << 0);
    /// Mouse 1 reported an overflowed axis since the previous sample.
    pub const MOUSE1_OVERFLOW: Flags = Flags(1 << 1);
    /// Mouse 2 reported an overflowed axis since the previous sample.
    pub const MOUSE2_OVERFLOW: Flags = Flags(1 << 2);
    /// Mouse 1 sent no packet for longer than the mouse timeout.
    pub const MOUSE1_TIMEOUT: Flags = Flags(1 << 3);
    /// Mouse 2 sent no packet for longer than the mouse timeout.
    pub const MOUSE2_TIMEOUT: Flags = Flags(1 << 4);
    /// The MCU has (re)booted since the last `Hello`.
    pub const RESET: Flags = Flags(1 << 5);
    /// Every motor duty is zero right now.
    pub const MOTORS_IDLE: Flags = Flags(1 << 6);
    /// A corrupt or unknown frame arrived since the previous sample.
    pub const RX_ERROR: Flags = Flags(1 << 7);

    /// No bit set.
    pub const fn empty() -> Self {
        Flags(0)
    }

    /// Whether every bit of `other` is set in `self`.
    pub const fn contains(self, other: Flags) -> bool {
        self.0 & other.0 == other.0
    }

    /// `self` with the bits of `other` set.
    pub const fn with(self, other: Flags) -> Self {
        Flags(self.0 | other.0)
    }

    /// `self` with the bits of `other` cleared.
    pub const fn without(self, other: Flags) -> Self {
        Flags(self.0 & !other.0)
    }

    /// The overflow flag of mouse `m` (0 or 1).
    pub const fn mouse_overflow(m: usize) -> Self {
        if m == 0 { Self::MOUSE1_OVERFLOW } else { Self::MOUSE2_OVERFLOW }
    }

    /// The timeout flag of mouse `m` (0 or 1).
    pub const fn mouse_timeout(m: usize) -> Self {
        if m == 0 { Self::MOUSE1_TIMEOUT } else { Self::MOUSE2_TIMEOUT }
    }
}

/// Why the MCU sent a [`McuMsg::Fault`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FaultCode {
    /// `Hello` carried a protocol version this firmware does not speak;
    /// `detail` is the host's version. Motors stay off.
    ProtocolMismatch,
    /// A `SetPwm` had a duty outside `-255..=255`; `detail` is its `seq`.
    /// The command was not applied and did not feed the watchdog.
    InvalidDuty,
    /// The watchdog stopped the motors; `detail` is the last applied `seq`.
    WatchdogTripped,
    /// A mouse stopped sending packets; `detail` is the mouse index (0 or 1).
    MouseTimeout,
    /// A mouse byte stream lost packet sync; `detail` is the mouse index.
    MouseSync,
}
