//! What the robot sends — bytes, the handshake's reply, samples — and what
//! each says about the link and the job.

use firmware_proto::{FaultCode, Flags, HostMsg, PROTOCOL_VERSION, Sample};

use super::config::{SAMPLE_PERIOD_US, WATCHDOG_MS};
use super::{Actions, Job, Record, StopReason, Supervisor};
use crate::session;
use crate::telemetry::LinkPhase;

/// What one sample says is wrong for a job whose first command was
/// `first_seq` — the first reason the supervisor stops the job for, in
/// the order it judges them. `mice_matter` is false for the bring-up,
/// which reports a silent mouse as a finding instead.
fn sample_fault(
    s: &Sample,
    gap: u32,
    max_gap_samples: u32,
    first_seq: u32,
    mice_matter: bool,
) -> Option<StopReason> {
    if let Some(m) = (0..2).find(|&m| mice_matter && s.flags.contains(Flags::mouse_timeout(m))) {
        return Some(StopReason::MouseTimeout(m));
    }
    if gap > max_gap_samples {
        return Some(localization_gap(gap));
    }
    // The flag persists until a SetPwm re-arms the watchdog: only a trip
    // after this job's first command counts.
    if s.flags.contains(Flags::WATCHDOG_TRIPPED) && s.applied_cmd_seq.wrapping_sub(first_seq) < u32::MAX / 2 {
        return Some(StopReason::WatchdogTripped);
    }
    None
}

/// `gap` samples lost in a row, with the time they cover.
fn localization_gap(gap: u32) -> StopReason {
    StopReason::LocalizationGap(gap, gap as f64 * SAMPLE_PERIOD_US as f64 * 1e-3)
}

impl Supervisor {
    pub(super) fn on_bytes(&mut self, now_s: f64, bytes: &[u8], out: &mut Actions) {
        let mut events = std::mem::take(&mut self.scratch);
        self.session.on_bytes(bytes, now_s, &mut events);
        for e in events.drain(..) {
            match e {
                session::Event::HelloReply(r) => self.on_hello_reply(r, out),
                session::Event::Sample(s) => self.on_sample(now_s, &s, out),
                session::Event::McuFault { code: FaultCode::WatchdogTripped, .. } if self.job.is_some() => {
                    self.halt(StopReason::WatchdogTripped, out);
                }
                session::Event::McuFault { code, detail } => tracing::warn!(?code, detail, "robot fault"),
                session::Event::Configured { watchdog_ms, sample_period_us } => {
                    tracing::info!(watchdog_ms, sample_period_us, "robot configured");
                }
                session::Event::Pong(_) => {}
            }
        }
        self.scratch = events;
        // The bring-up is there to find out why the mice disagree.
        if self.session.localizer().mouse_fault()
            && matches!(self.job, Some(Job::Run { .. } | Job::Calibration { .. } | Job::Teleop(_)))
        {
            self.halt(StopReason::MiceDisagree, out);
        }
    }

    fn on_hello_reply(&mut self, r: firmware_proto::HelloReply, out: &mut Actions) {
        if !matches!(self.link.phase, LinkPhase::Handshaking | LinkPhase::Mismatch) {
            return; // a late reply to a repeated Hello
        }
        if r.protocol_version != PROTOCOL_VERSION {
            if self.link.phase != LinkPhase::Mismatch {
                tracing::error!(
                    robot = r.protocol_version,
                    ours = PROTOCOL_VERSION,
                    "protocol version mismatch: the robot speaks version {}, this daemon version {}; \
                     nothing will be driven until the firmware or the daemon is updated",
                    r.protocol_version,
                    PROTOCOL_VERSION
                );
            }
            self.link.enter(LinkPhase::Mismatch);
            self.link.robot_version = Some(r.protocol_version);
            return;
        }
        self.link.enter(LinkPhase::Ready);
        self.link.handshakes += 1;
        self.session.localizer_mut().set_um_per_count(r.um_per_count as f64);
        let [a, b, c] = r.firmware_version;
        tracing::info!(
            "robot ready: firmware {a}.{b}.{c}, {} µm per count (handshake {})",
            r.um_per_count,
            self.link.handshakes
        );
        // Whatever the firmware booted with, run with the settings the stale
        // check and the tests assume.
        if (r.watchdog_ms, r.sample_period_us) != (WATCHDOG_MS, SAMPLE_PERIOD_US) {
            out.send
                .push(HostMsg::Configure { watchdog_ms: WATCHDOG_MS, sample_period_us: SAMPLE_PERIOD_US });
        }
    }

    fn on_sample(&mut self, now_s: f64, s: &Sample, out: &mut Actions) {
        if let Some(Job::Run { id, .. }) = &self.job
            && self.cfg.record_samples
        {
            out.store.push(Record::Sample { run_id: *id, sample: *s });
        }
        if self.shutting_down && s.flags.contains(Flags::MOTORS_IDLE) {
            self.idle_confirmed = true;
        }
        match self.link.phase {
            LinkPhase::Stale => self.resume(now_s, s, out),
            LinkPhase::Ready if s.flags.contains(Flags::RESET) => {
                tracing::warn!("the robot's MCU reset (it boots with the motors off); handshaking again");
                self.link.enter(LinkPhase::Handshaking);
                self.halt(StopReason::McuReset, out);
                self.hello(now_s, out);
                return;
            }
            _ => {}
        }
        for m in 0..2 {
            let timed_out = s.flags.contains(Flags::mouse_timeout(m));
            if timed_out && !self.mouse_timeout[m] {
                tracing::warn!(mouse = m + 1, "mouse stopped reporting");
            }
            self.mouse_timeout[m] = timed_out;
        }
        if let Some(Job::Run { degraded, .. }) = &mut self.job {
            *degraded |= self.session.loss_fraction() > self.cfg.degraded_loss;
        }
        let gap = self.session.last_gap();
        let judged = match &self.job {
            Some(Job::Run { first_seq, .. } | Job::Calibration { first_seq, .. }) => Some((*first_seq, true)),
            Some(Job::Teleop(j)) => Some((j.first_seq, true)),
            // The bring-up reports a silent mouse as a finding.
            Some(Job::Doctor { first_seq, .. }) => Some((*first_seq, false)),
            None => None,
        };
        if let Some((first_seq, mice_matter)) = judged
            && let Some(reason) = sample_fault(s, gap, self.cfg.max_gap_samples, first_seq, mice_matter)
        {
            self.halt(reason, out);
        }
        self.outage_while_ready(now_s, gap, out);
    }

    /// A sample that ends a gap longer than a job may bridge, arriving
    /// while the link is ready: the line was out (cut, unplugged, a
    /// reflash) and the stale check did not see it — the loop was late
    /// while the robot was silent, or late bytes made the link ready again
    /// before the outage showed. An outage means a new handshake, whether
    /// or not the stale check saw it.
    fn outage_while_ready(&mut self, now_s: f64, gap: u32, out: &mut Actions) {
        if self.link.phase != LinkPhase::Ready || !self.session.continued() || gap <= self.cfg.max_gap_samples
        {
            return;
        }
        let reason = localization_gap(gap);
        tracing::warn!("{reason}: the link was out; handshaking again");
        self.link.enter(LinkPhase::Handshaking);
        self.halt(reason, out);
        self.hello(now_s, out);
    }

    /// Samples arrived again after the link was called stale.
    ///
    /// If the next one continues the sequence with none missing, the robot
    /// never stopped and nothing was lost: its bytes were late. That is
    /// what a loaded host does — the kernel moves serial bytes to the
    /// reader in a worker thread (a pty's and a USB adapter's alike) and,
    /// with every core busy, that worker can wait tens of milliseconds
    /// (measured: 66 ms with two busy loops on two cores). The session is
    /// intact, so the link is ready again at once, without a new
    /// handshake. Samples missing (a cut line) or a new sequence (a reboot)
    /// mean an outage: handshake again.
    fn resume(&mut self, now_s: f64, s: &Sample, out: &mut Actions) {
        let silent_ms = self.link.stale_since_s.take().map_or(0.0, |t| (now_s - t) * 1e3);
        let lost = self.session.last_gap();
        if self.session.continued() && lost == 0 && !s.flags.contains(Flags::RESET) {
            tracing::info!(
                "robot link back after {silent_ms:.0} ms without samples, none lost: the robot kept running \
                 and its bytes arrived late (a busy host?)"
            );
            self.link.enter(LinkPhase::Ready);
            self.link.late_deliveries += 1;
        } else {
            let why = if self.session.continued() {
                format!("{lost} samples lost")
            } else {
                "a new session".into()
            };
            tracing::info!("robot link back after {silent_ms:.0} ms ({why}); handshaking again");
            self.link.enter(LinkPhase::Handshaking);
            self.hello(now_s, out);
        }
    }
}
