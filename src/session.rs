//! The host's side of the wire protocol, sans-IO: frames in, typed events
//! out; samples integrated by localization as they arrive; commands numbered.
//!
//! The session knows nothing of policy: whether a reply is acceptable, what
//! a reset means or when the link is stale is decided by the
//! [`Supervisor`](crate::supervisor::Supervisor), which owns the session and
//! the link phase. Whoever moves the bytes (the daemon's serial port, the
//! lockstep twin's simulated line) therefore runs exactly this code.

use firmware_proto::{
    DecoderStats, FaultCode, Flags, HelloReply, HostMsg, MAX_FRAME_LEN, McuMsg, PROTOCOL_VERSION, Sample,
    StreamDecoder, encode_frame,
};

use crate::control::localization::{Localizer, LocalizerConfig};
use crate::geometry::Pose;

/// Something the MCU said.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The answer to `Hello` (any protocol version: the supervisor judges it).
    HelloReply(HelloReply),
    /// A sample arrived; its counts are already integrated.
    Sample(Sample),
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

/// Samples over which the loss fraction is judged: one second at 5 ms.
pub const LOSS_WINDOW: usize = 200;

/// Recent sample loss, over the last [`LOSS_WINDOW`] sample slots.
#[derive(Debug, Clone)]
struct LossWindow {
    /// Per slot: 1 lost, 0 received.
    slots: Vec<u8>,
    next: usize,
    lost: u32,
}

impl LossWindow {
    fn new() -> Self {
        Self { slots: vec![0; LOSS_WINDOW], next: 0, lost: 0 }
    }

    fn push(&mut self, lost: bool) {
        let old = std::mem::replace(&mut self.slots[self.next], lost as u8);
        self.lost = self.lost + lost as u32 - old as u32;
        self.next = (self.next + 1) % LOSS_WINDOW;
    }

    fn fraction(&self) -> f64 {
        self.lost as f64 / LOSS_WINDOW as f64
    }
}

/// One session with one robot.
#[derive(Debug)]
pub struct Session {
    hello: Option<HelloReply>,
    localizer: Localizer,
    decoder: StreamDecoder<McuMsg>,
    cmd_seq: u32,
    last_sample: Option<Sample>,
    last_sample_at_s: Option<f64>,
    samples_lost: u64,
    samples: u64,
    robot_time_us: u64,
    last_gap: u32,
    continued: bool,
    loss: LossWindow,
    mouse_counts: [[i64; 2]; 2],
}

impl Session {
    /// A session that has not yet said hello.
    pub fn new(localizer: LocalizerConfig) -> Self {
        Self {
            hello: None,
            localizer: Localizer::new(localizer),
            decoder: StreamDecoder::new(),
            cmd_seq: 0,
            last_sample: None,
            last_sample_at_s: None,
            samples_lost: 0,
            samples: 0,
            robot_time_us: 0,
            last_gap: 0,
            continued: false,
            loss: LossWindow::new(),
            mouse_counts: [[0; 2]; 2],
        }
    }

    /// Starts (or restarts) the handshake: forgets half-received frames and
    /// returns the message to send.
    pub fn hello(&mut self) -> HostMsg {
        self.decoder.reset();
        HostMsg::Hello { protocol_version: PROTOCOL_VERSION }
    }

    /// What the MCU said about itself in its last `HelloReply`.
    pub fn hello_reply(&self) -> Option<&HelloReply> {
        self.hello.as_ref()
    }

    /// The next `SetPwm`, with a fresh sequence number.
    pub fn set_pwm(&mut self, duty: [i16; 4]) -> HostMsg {
        self.cmd_seq = self.cmd_seq.wrapping_add(1);
        HostMsg::SetPwm { seq: self.cmd_seq, duty }
    }

    /// The sequence number the next `SetPwm` will carry.
    pub fn next_seq(&self) -> u32 {
        self.cmd_seq.wrapping_add(1)
    }

    /// Feeds received bytes at host time `now_s`; appends what happened to `events`.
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
                events.push(Event::HelloReply(r));
            }
            McuMsg::Sample(s) => {
                // The counters are cumulative: differencing against the last
                // sample received bridges any lost in between. Start afresh
                // on the first sample, after a reboot (counters restart; the
                // `RESET` flag rises, or the sequence goes backwards).
                self.last_gap = 0;
                self.continued = false;
                if let Some(prev) = self.last_sample {
                    let step = s.seq.wrapping_sub(prev.seq);
                    let rebooted = step == 0
                        || step >= u32::MAX / 2
                        || (s.flags.contains(Flags::RESET) && !prev.flags.contains(Flags::RESET));
                    if !rebooted {
                        self.continued = true;
                        self.last_gap = step - 1;
                        self.samples_lost += (step - 1) as u64;
                        for _ in 0..(step - 1).min(LOSS_WINDOW as u32) {
                            self.loss.push(true);
                        }
                        let d = |m: usize, a: usize| s.mice[m][a].wrapping_sub(prev.mice[m][a]) as i16;
                        let counts = [[d(0, 0), d(0, 1)], [d(1, 0), d(1, 1)]];
                        for (total, c) in self.mouse_counts.iter_mut().flatten().zip(counts.iter().flatten())
                        {
                            *total += *c as i64;
                        }
                        self.localizer.update(counts);
                    }
                    // Unwrap the MCU's 32-bit clock; a reboot (time going
                    // backwards) adds nothing rather than a near-2³² jump.
                    let dt = s.t_us.wrapping_sub(prev.t_us) as i32;
                    self.robot_time_us += dt.max(0) as u64;
                }
                self.loss.push(false);
                self.samples += 1;
                self.last_sample = Some(s);
                self.last_sample_at_s = Some(now_s);
                events.push(Event::Sample(s));
            }
            McuMsg::Fault { code, detail } => events.push(Event::McuFault { code, detail }),
            McuMsg::Pong { nonce } => events.push(Event::Pong(nonce)),
            McuMsg::Configured { watchdog_ms, sample_period_us } => {
                events.push(Event::Configured { watchdog_ms, sample_period_us })
            }
        }
    }

    /// Each mouse's counts since the session began, in its sensor's own
    /// axes (`[[x1, y1], [x2, y2]]`), across counter wraps and reboots: what
    /// the bring-up reads to judge the mounting.
    pub fn mouse_counts(&self) -> [[i64; 2]; 2] {
        self.mouse_counts
    }

    /// Whether the latest sample continued the previous one's session (not
    /// the first, not after a reboot).
    pub fn continued(&self) -> bool {
        self.continued
    }

    /// Samples missing just before the latest one (bridged by its counters).
    pub fn last_gap(&self) -> u32 {
        self.last_gap
    }

    /// Fraction of the last [`LOSS_WINDOW`] sample slots that were lost.
    pub fn loss_fraction(&self) -> f64 {
        self.loss.fraction()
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

    /// Puts the session where a recorded run found it (`mwr replay`): the
    /// sample the next one is differenced against (received at `at_s`),
    /// the robot clock so far, and the sequence number of the next `SetPwm`.
    pub fn resume_at(&mut self, prev: Option<Sample>, at_s: f64, robot_time_us: u64, next_seq: u32) {
        self.last_sample = prev;
        self.last_sample_at_s = prev.map(|_| at_s);
        self.robot_time_us = robot_time_us;
        self.cmd_seq = next_seq.wrapping_sub(1);
    }

    /// The robot clock, µs (what [`Self::robot_time_s`] reads).
    pub fn robot_time_us(&self) -> u64 {
        self.robot_time_us
    }

    /// Forgets sample timing and half-received frames (after the port
    /// closed), keeping the pose.
    pub fn forget_link(&mut self) {
        self.last_sample = None;
        self.last_sample_at_s = None;
        self.decoder.reset();
    }

    /// Pose estimate.
    pub fn pose(&self) -> Pose {
        self.localizer.pose()
    }

    /// The localizer (reset, residual, fault).
    pub fn localizer(&self) -> &Localizer {
        &self.localizer
    }

    /// The localizer, mutable (to reset the pose, set the resolution).
    pub fn localizer_mut(&mut self) -> &mut Localizer {
        &mut self.localizer
    }

    /// Counters.
    pub fn stats(&self) -> LinkStats {
        LinkStats { decoder: *self.decoder.stats(), samples_lost: self.samples_lost, samples: self.samples }
    }
}

/// Appends one framed message (a `HostMsg`, or an `McuMsg` for a replay)
/// to `out`.
pub fn encode_into<T: serde::Serialize>(msg: &T, out: &mut Vec<u8>) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    // Every message fits a frame (asserted by firmware-proto's tests).
    if let Ok(n) = encode_frame(msg, &mut buf) {
        out.extend_from_slice(&buf[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(msg: &McuMsg) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(msg, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    /// The MCU's counters at sample `seq`: both mice moved 10 counts forward per sample.
    fn sample(seq: u32, t_us: u32) -> McuMsg {
        let y = (seq * 10) as u16;
        McuMsg::Sample(Sample {
            seq,
            t_us,
            mice: [[0, y], [0, y]],
            applied_cmd_seq: 0,
            flags: Flags::empty(),
            battery_mv: 12_000,
        })
    }

    #[test]
    fn samples_are_integrated_counted_and_timed_by_the_robot() {
        let mut s = Session::new(LocalizerConfig::default());
        let mut events = Vec::new();
        let mut bytes = frame(&sample(1, 1_000));
        bytes.extend(frame(&sample(2, 6_000)));
        bytes.extend(frame(&sample(5, 21_000)));
        s.on_bytes(&bytes, 0.5, &mut events);
        assert_eq!(events.len(), 3);
        assert_eq!(s.stats().samples, 3);
        assert_eq!(s.stats().samples_lost, 2, "seq 3 and 4 are missing");
        assert_eq!(s.last_gap(), 2);
        assert!((s.robot_time_s() - 0.020).abs() < 1e-12);
        // From the first sample (the baseline) to seq 5: 4 × 10 counts × 10 µm,
        // the two lost samples' motion included.
        assert!((s.pose().pos.y - 0.4).abs() < 1e-9, "{}", s.pose().pos.y);
        assert_eq!(s.sample_age_s(0.75), Some(0.25));
        assert!((s.loss_fraction() - 2.0 / LOSS_WINDOW as f64).abs() < 1e-12);
    }

    #[test]
    fn counters_are_differenced_across_their_wrap_and_restart_after_a_reboot() {
        let mut s = Session::new(LocalizerConfig::default());
        let mut events = Vec::new();
        let at = |seq: u32, y: u16, flags: Flags| {
            frame(&McuMsg::Sample(Sample {
                seq,
                t_us: seq * 5000,
                mice: [[0, y], [0, y]],
                applied_cmd_seq: 0,
                flags,
                battery_mv: 12_000,
            }))
        };
        s.on_bytes(&at(1, 65_530, Flags::empty()), 0.0, &mut events);
        s.on_bytes(&at(2, 4, Flags::empty()), 0.0, &mut events);
        assert!((s.pose().pos.y - 0.10).abs() < 1e-9, "65530 → 4 is +10 counts: {}", s.pose().pos.y);
        // The MCU reboots: counters restart near 0, RESET rises; no jump.
        s.on_bytes(&at(1, 3, Flags::RESET), 0.0, &mut events);
        assert!((s.pose().pos.y - 0.10).abs() < 1e-9, "{}", s.pose().pos.y);
        s.on_bytes(&at(2, 8, Flags::RESET), 0.0, &mut events);
        assert!((s.pose().pos.y - 0.15).abs() < 1e-9, "{}", s.pose().pos.y);
        assert_eq!(s.mouse_counts(), [[0, 15], [0, 15]], "raw counts unwrapped, the reboot bridged");
    }

    #[test]
    fn any_hello_reply_is_reported_for_the_supervisor_to_judge() {
        let r = HelloReply {
            protocol_version: PROTOCOL_VERSION + 1,
            firmware_version: [9, 9, 9],
            um_per_count: 10,
            sample_period_us: 5000,
            watchdog_ms: 100,
        };
        let mut s = Session::new(LocalizerConfig::default());
        let mut events = Vec::new();
        s.on_bytes(&frame(&McuMsg::HelloReply(r)), 0.0, &mut events);
        assert_eq!(events, vec![Event::HelloReply(r)]);
        assert_eq!(s.hello_reply(), Some(&r));
    }
}
