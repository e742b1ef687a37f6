//! The host's side of the protocol, sans-IO: handshake, sample intake and
//! localization, command sequencing.
//!
//! Bytes in, events and messages out; whoever owns the serial port (the
//! daemon) or the simulated line (the lockstep twin) moves the bytes. Both
//! therefore run exactly this code.

use firmware_proto::{
    DecoderStats, FaultCode, Flags, HelloReply, HostMsg, MAX_FRAME_LEN, McuMsg, PROTOCOL_VERSION, Sample,
    StreamDecoder, encode_frame,
};

use crate::control::localization::{Localizer, LocalizerConfig};
use crate::geometry::Pose;

/// Where the handshake stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// `Hello` sent (or not yet), no reply.
    Handshaking,
    /// The MCU answered with our protocol version.
    Ready,
    /// The MCU speaks another protocol version; nothing will be driven.
    Mismatch {
        /// The MCU's version.
        robot: u16,
    },
}

/// Something the caller may want to act on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// Handshake completed.
    Ready(HelloReply),
    /// Handshake failed: the MCU speaks `robot`, we speak [`PROTOCOL_VERSION`].
    VersionMismatch {
        /// The MCU's version.
        robot: u16,
    },
    /// A sample arrived and was integrated.
    Sample(Sample),
    /// A sample shows the MCU rebooted since our `Hello`.
    McuReset,
    /// The MCU reported a fault.
    McuFault {
        /// What.
        code: FaultCode,
        /// Detail (see [`FaultCode`]).
        detail: u32,
    },
    /// Answer to a ping.
    Pong(u32),
    /// Answer to `Configure`.
    Configured {
        /// Applied watchdog, ms.
        watchdog_ms: u16,
        /// Applied sample period, µs.
        sample_period_us: u32,
    },
}

/// Link counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frame decoder counts.
    pub decoder: DecoderStats,
    /// Samples missing from the sequence (lost or rejected on the way).
    pub samples_lost: u64,
    /// Samples received.
    pub samples: u64,
}

/// One session with one robot.
#[derive(Debug)]
pub struct Session {
    phase: Phase,
    hello: Option<HelloReply>,
    localizer: Localizer,
    decoder: StreamDecoder<McuMsg>,
    cmd_seq: u32,
    last_sample: Option<Sample>,
    last_sample_at_s: Option<f64>,
    samples_lost: u64,
    samples: u64,
    robot_time_us: u64,
}

impl Session {
    /// A session that has not yet said hello.
    pub fn new(localizer: LocalizerConfig) -> Self {
        Self {
            phase: Phase::Handshaking,
            hello: None,
            localizer: Localizer::new(localizer),
            decoder: StreamDecoder::new(),
            cmd_seq: 0,
            last_sample: None,
            last_sample_at_s: None,
            samples_lost: 0,
            samples: 0,
            robot_time_us: 0,
        }
    }

    /// Starts (or restarts) the handshake: the message to send.
    pub fn hello(&mut self) -> HostMsg {
        self.phase = Phase::Handshaking;
        self.decoder.reset();
        HostMsg::Hello { protocol_version: PROTOCOL_VERSION }
    }

    /// Handshake state.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// What the MCU said about itself.
    pub fn hello_reply(&self) -> Option<&HelloReply> {
        self.hello.as_ref()
    }

    /// The next `SetPwm`, with a fresh sequence number.
    pub fn set_pwm(&mut self, duty: [i16; 4]) -> HostMsg {
        self.cmd_seq = self.cmd_seq.wrapping_add(1);
        HostMsg::SetPwm { seq: self.cmd_seq, duty }
    }

    /// Feeds received bytes at time `now_s`; appends what happened to `events`.
    pub fn on_bytes(&mut self, bytes: &[u8], now_s: f64, events: &mut Vec<Event>) {
        self.decoder.extend(bytes);
        while let Some(msg) = self.decoder.next_message() {
            self.on_message(msg, now_s, events);
        }
    }

    fn on_message(&mut self, msg: McuMsg, now_s: f64, events: &mut Vec<Event>) {
        match msg {
            McuMsg::HelloReply(r) => {
                self.hello = Some(r);
                if r.protocol_version == PROTOCOL_VERSION {
                    self.phase = Phase::Ready;
                    self.localizer.set_um_per_count(r.um_per_count as f64);
                    events.push(Event::Ready(r));
                } else {
                    self.phase = Phase::Mismatch { robot: r.protocol_version };
                    events.push(Event::VersionMismatch { robot: r.protocol_version });
                }
            }
            McuMsg::Sample(s) => {
                if let Some(prev) = self.last_sample {
                    let gap = s.seq.wrapping_sub(prev.seq);
                    if gap > 1 && gap < u32::MAX / 2 {
                        self.samples_lost += (gap - 1) as u64;
                    }
                }
                self.samples += 1;
                if let Some(prev) = self.last_sample {
                    // Unwrap the MCU's 32-bit clock; a reboot (time going
                    // backwards) adds nothing rather than a near-2³² jump.
                    let dt = s.t_us.wrapping_sub(prev.t_us) as i32;
                    self.robot_time_us += dt.max(0) as u64;
                }
                self.last_sample = Some(s);
                self.last_sample_at_s = Some(now_s);
                self.localizer.update(s.mice);
                if self.phase == Phase::Ready && s.flags.contains(Flags::RESET) {
                    self.phase = Phase::Handshaking;
                    events.push(Event::McuReset);
                }
                events.push(Event::Sample(s));
            }
            McuMsg::Fault { code, detail } => events.push(Event::McuFault { code, detail }),
            McuMsg::Pong { nonce } => events.push(Event::Pong(nonce)),
            McuMsg::Configured { watchdog_ms, sample_period_us } => {
                events.push(Event::Configured { watchdog_ms, sample_period_us })
            }
        }
    }

    /// The latest sample.
    pub fn last_sample(&self) -> Option<&Sample> {
        self.last_sample.as_ref()
    }

    /// The robot's own clock, seconds: the MCU's sample timestamps, unwrapped,
    /// since the first sample of this session. Runs and calibrations are
    /// timed by it, so host scheduling jitter does not distort velocities.
    pub fn robot_time_s(&self) -> f64 {
        self.robot_time_us as f64 * 1e-6
    }

    /// Seconds since the last sample arrived (`None` before the first).
    pub fn sample_age_s(&self, now_s: f64) -> Option<f64> {
        self.last_sample_at_s.map(|t| now_s - t)
    }

    /// Forgets sample timing (after a reconnect), keeping the pose.
    pub fn forget_link(&mut self) {
        self.last_sample = None;
        self.last_sample_at_s = None;
        self.decoder.reset();
        self.phase = Phase::Handshaking;
    }

    /// Pose estimate.
    pub fn pose(&self) -> Pose {
        self.localizer.pose()
    }

    /// The localizer (reset, residual, fault).
    pub fn localizer(&self) -> &Localizer {
        &self.localizer
    }

    /// The localizer, mutable (to reset the pose).
    pub fn localizer_mut(&mut self) -> &mut Localizer {
        &mut self.localizer
    }

    /// Counters.
    pub fn stats(&self) -> LinkStats {
        LinkStats { decoder: *self.decoder.stats(), samples_lost: self.samples_lost, samples: self.samples }
    }
}

/// Appends one framed message to `out`.
pub fn encode_into(msg: &HostMsg, out: &mut Vec<u8>) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    // Every HostMsg fits a frame (asserted by firmware-proto's tests).
    if let Ok(n) = encode_frame(msg, &mut buf) {
        out.extend_from_slice(&buf[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reply(version: u16) -> Vec<u8> {
        let msg = McuMsg::HelloReply(HelloReply {
            protocol_version: version,
            firmware_version: [9, 9, 9],
            um_per_count: 10,
            sample_period_us: 5000,
            watchdog_ms: 100,
        });
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(&msg, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    #[test]
    fn a_protocol_mismatch_is_refused() {
        let mut s = Session::new(LocalizerConfig::default());
        s.hello();
        let mut events = Vec::new();
        s.on_bytes(&reply(PROTOCOL_VERSION + 1), 0.0, &mut events);
        assert_eq!(events, vec![Event::VersionMismatch { robot: PROTOCOL_VERSION + 1 }]);
        assert_eq!(s.phase(), Phase::Mismatch { robot: PROTOCOL_VERSION + 1 });
        s.hello();
        events.clear();
        s.on_bytes(&reply(PROTOCOL_VERSION), 1.0, &mut events);
        assert_eq!(s.phase(), Phase::Ready);
    }
}
