//! The loop itself: one `select!` over the tick, the serial port and the
//! command channel (see the module above for the why).

use std::time::{Duration, Instant};

use bytes::Bytes;
use firmware_proto::{FaultCode, Flags, HostMsg};
use tokio::sync::{broadcast, mpsc};

use super::{CalJob, Command, LoopConfig, RunInfo, Snapshot, Tuning};
use crate::calibrate::procedure::Calibrator;
use crate::control::linearizer::Linearizer;
use crate::control::run::{Run, RunTick};
use crate::daemon::link::{Link, LinkState};
use crate::daemon::storage::{Db, StorageMsg, TelemetryRow};
use crate::daemon::telemetry::{PeriodStats, PointJson, PoseJson, TickMessage, WheelsJson};
use crate::daemon::ticker::Ticker;
use crate::session::{Event, Phase, Session, encode_into};

/// The MCU watchdog the daemon asks for: six lost 15 ms commands in a row.
const WATCHDOG_MS: u16 = 100;
/// The sample period the daemon asks for (the paper's 5 ms mice).
const SAMPLE_PERIOD_US: u32 = 5_000;

mod jobs;

enum Job {
    Run { id: i64, path_id: i64, run: Box<Run> },
    Calibration(Box<Calibrator>),
}

pub(super) struct ControlLoop {
    cfg: LoopConfig,
    db: Db,
    rx: mpsc::Receiver<Command>,
    cmd_tx: mpsc::Sender<Command>,
    telemetry: broadcast::Sender<Bytes>,
    realtime: bool,
    link: Link,
    state: LinkState,
    session: Session,
    linearizer: (String, Linearizer),
    job: Option<Job>,
    cal_job: Option<CalJob>,
    estop: bool,
    stats: PeriodStats,
    epoch: Instant,
    last_tick: Option<Instant>,
    last_hello: Option<Instant>,
    stale_ticks: u32,
    handshakes: u64,
    tx_buf: Vec<u8>,
    events: Vec<Event>,
    last_pwm: [i16; 4],
    last_tick_out: Option<RunTick>,
}

impl ControlLoop {
    pub(super) fn new(
        cfg: LoopConfig,
        db: Db,
        (cmd_tx, rx): (mpsc::Sender<Command>, mpsc::Receiver<Command>),
        telemetry: broadcast::Sender<Bytes>,
        realtime: bool,
    ) -> std::io::Result<Self> {
        Ok(Self {
            cmd_tx,
            link: Link::new(&cfg.serial_path, cfg.baud),
            session: Session::new(cfg.localizer),
            linearizer: cfg.linearizer.clone(),
            cfg,
            db,
            rx,
            telemetry,
            realtime,
            state: LinkState::Disconnected,
            job: None,
            cal_job: None,
            estop: false,
            stats: PeriodStats::default(),
            epoch: Instant::now(),
            last_tick: None,
            last_hello: None,
            stale_ticks: 0,
            handshakes: 0,
            tx_buf: Vec::with_capacity(64),
            events: Vec::with_capacity(16),
            last_pwm: [0; 4],
            last_tick_out: None,
        })
    }

    pub(super) async fn run(mut self) {
        let mut ticker = match Ticker::new(self.cfg.period) {
            Ok(t) => t,
            Err(e) => {
                tracing::error!(error = %e, "no timerfd: the control loop cannot run");
                return;
            }
        };
        tracing::info!(
            port = %self.link.path().display(),
            period_ms = self.cfg.period.as_secs_f64() * 1e3,
            realtime = self.realtime,
            "control loop started"
        );
        let mut buf = vec![0u8; 4096];
        loop {
            tokio::select! {
                biased;
                t = ticker.tick() => {
                    let missed = t.unwrap_or(1);
                    self.tick(missed);
                }
                r = self.link.read(&mut buf) => {
                    let now = Instant::now();
                    match r {
                        Ok(0) => self.lose_link("the port closed (end of file)".into(), now),
                        Ok(n) => self.on_bytes(n, &buf, now),
                        Err(e) => self.lose_link(format!("read failed: {e}"), now),
                    }
                }
                cmd = self.rx.recv() => match cmd {
                    Some(Command::Shutdown(reply)) => {
                        self.shutdown(&mut buf).await;
                        let _ = reply.send(());
                        return;
                    }
                    Some(c) => self.command(c),
                    None => return,
                },
            }
        }
    }

    pub(super) fn now_s(&self, now: Instant) -> f64 {
        (now - self.epoch).as_secs_f64()
    }

    pub(super) fn send(&mut self, msg: &HostMsg) {
        self.tx_buf.clear();
        encode_into(msg, &mut self.tx_buf);
        let buf = std::mem::take(&mut self.tx_buf);
        if let Err(e) = self.link.write_now(&buf) {
            self.lose_link(format!("write failed: {e}"), Instant::now());
        }
        self.tx_buf = buf;
    }

    fn on_bytes(&mut self, n: usize, buf: &[u8], now: Instant) {
        let t = self.now_s(now);
        self.session.on_bytes(&buf[..n], t, &mut self.events);
        let events = std::mem::take(&mut self.events);
        for e in &events {
            match *e {
                Event::Ready(r) => {
                    self.handshakes += 1;
                    self.state = LinkState::Ready;
                    tracing::info!(firmware = ?r.firmware_version, um_per_count = r.um_per_count, "robot ready");
                    // Whatever the firmware booted with, run with the settings
                    // the stale check and the tests assume.
                    if (r.watchdog_ms, r.sample_period_us) != (WATCHDOG_MS, SAMPLE_PERIOD_US) {
                        self.send(&HostMsg::Configure {
                            watchdog_ms: WATCHDOG_MS,
                            sample_period_us: SAMPLE_PERIOD_US,
                        });
                    }
                }
                Event::Configured { watchdog_ms, sample_period_us } => {
                    tracing::info!(watchdog_ms, sample_period_us, "robot configured");
                }
                Event::VersionMismatch { robot } => {
                    self.state = LinkState::Mismatch;
                    tracing::error!(
                        robot,
                        ours = firmware_proto::PROTOCOL_VERSION,
                        "protocol version mismatch: the robot speaks version {robot}, this daemon version {}; \
                         nothing will be driven until the firmware or daemon is updated",
                        firmware_proto::PROTOCOL_VERSION
                    );
                }
                Event::McuReset => {
                    self.fault("the robot's MCU reset");
                    self.state = LinkState::Handshaking;
                    self.last_hello = None;
                }
                Event::McuFault { code: FaultCode::WatchdogTripped, .. } if self.job.is_some() => {
                    self.fault("the robot's watchdog stopped the motors (commands not arriving)");
                }
                Event::McuFault { code, detail } => tracing::warn!(?code, detail, "robot fault"),
                Event::Sample(s) => {
                    if self.state == LinkState::Stale {
                        // Samples are back: start a fresh session.
                        self.state = LinkState::Handshaking;
                        let hello = self.session.hello();
                        self.send(&hello);
                        self.last_hello = Some(now);
                    }
                    if s.flags.contains(Flags::MOUSE1_TIMEOUT) || s.flags.contains(Flags::MOUSE2_TIMEOUT) {
                        self.fault("a mouse stopped reporting (timeout)");
                    }
                }
                Event::Pong(_) => {}
            }
        }
        self.events = events;
        self.events.clear();
        if self.session.localizer().mouse_fault() && self.job.is_some() {
            self.fault("mouse fault: the two mice disagree (one lifted or slipping)");
        }
    }

    fn lose_link(&mut self, why: String, now: Instant) {
        self.link.close(why.clone(), now);
        self.session.forget_link();
        self.state = LinkState::Disconnected;
        self.abort_job(&format!("serial link lost: {why}"));
    }

    /// Anything that makes driving unsafe: stop, abort with a reason.
    pub(super) fn fault(&mut self, reason: &str) {
        if self.job.is_some() {
            tracing::warn!(reason, "fault: motors stopped");
        }
        self.send(&HostMsg::Stop);
        self.last_pwm = [0; 4];
        self.abort_job(reason);
    }
}

impl ControlLoop {
    fn tick(&mut self, missed: u64) {
        let now = Instant::now();
        let nominal_ms = self.cfg.period.as_secs_f64() * 1e3;
        if let Some(last) = self.last_tick {
            self.stats.record((now - last).as_secs_f64() * 1e3, nominal_ms);
        }
        if missed > 1 {
            self.stats.overruns += 1;
        }
        self.last_tick = Some(now);
        let t = self.now_s(now);

        self.maintain_link(now, t);
        self.drive();
        self.publish(t);

        let took = now.elapsed();
        if took > self.cfg.period {
            self.stats.overruns += 1;
        }
        if let Some(last) = self.stats.last_ms()
            && last > 2.0 * nominal_ms
        {
            tracing::debug!(period_ms = last, missed, tick_us = took.as_micros() as u64, "late tick");
        }
    }

    fn maintain_link(&mut self, now: Instant, t: f64) {
        if !self.link.is_open() {
            if self.link.try_open(now) {
                tracing::info!(port = %self.link.path().display(), "serial port open");
                self.state = LinkState::Handshaking;
                self.last_hello = None;
            } else {
                return;
            }
        }
        if self.state == LinkState::Handshaking && self.session.phase() == Phase::Ready {
            self.state = LinkState::Ready;
        }
        match self.state {
            LinkState::Handshaking => {
                let due = self.last_hello.is_none_or(|h| now - h > Duration::from_millis(250));
                if due {
                    let hello = self.session.hello();
                    self.send(&hello);
                    self.last_hello = Some(now);
                }
            }
            LinkState::Ready => {
                // Judged only on ticks that came on time, two in a row. A late
                // tick means this thread was stalled (a busy VM host pauses
                // CPUs for tens of ms): whatever stalled it stalled the
                // embedded twin too, and a real robot's samples are waiting in
                // the port's buffer; the next on-time tick sees them. A dead
                // link stays dead: detected within the limit plus two ticks.
                let age = self.session.sample_age_s(t).unwrap_or(f64::INFINITY);
                let nominal_ms = self.cfg.period.as_secs_f64() * 1e3;
                let on_time = self.stats.last_ms().is_none_or(|p| (p - nominal_ms).abs() < 2.0);
                if age <= self.cfg.stale_after.as_secs_f64() {
                    self.stale_ticks = 0;
                } else if on_time {
                    self.stale_ticks += 1;
                }
                if self.stale_ticks >= 2 {
                    self.stale_ticks = 0;
                    let ms = if age.is_finite() { format!("{:.0} ms", age * 1e3) } else { "ever".into() };
                    self.fault(&format!("link stale: no sample from the robot for {ms}"));
                    self.state = LinkState::Stale;
                }
            }
            _ => {}
        }
    }

    fn publish(&mut self, t: f64) {
        let run_id = match &self.job {
            Some(Job::Run { id, .. }) => Some(*id),
            _ => None,
        };
        let pose = self.session.pose();
        let tick = self.last_tick_out;
        if let (Some(id), Some(k)) = (run_id, tick) {
            self.db.send(StorageMsg::Telemetry(TelemetryRow {
                run_id: id,
                t_s: k.t_s,
                x_mm: pose.pos.x,
                y_mm: pose.pos.y,
                heading_deg: pose.heading_deg(),
                ref_x_mm: k.target.pos.x,
                ref_y_mm: k.target.pos.y,
                error_mm: k.error_mm,
                v_mm_s: k.wheel_v_mm_s,
                pwm: k.pwm,
            }));
        }
        if self.telemetry.receiver_count() == 0 {
            return;
        }
        let msg = TickMessage {
            t_s: t,
            run_id,
            pose: PoseJson::from(pose),
            reference: tick.map(|k| PointJson::from(k.target.pos)),
            error_mm: tick.map(|k| k.error_mm),
            wheels: WheelsJson {
                v_mm_s: tick.map_or([0.0; 4], |k| k.wheel_v_mm_s),
                pwm: if self.estop { [0; 4] } else { self.last_pwm },
            },
            link_state: self.state.name(),
            rotating: tick.is_some_and(|k| k.rotating),
            estop: self.estop,
        };
        if let Ok(json) = serde_json::to_vec(&msg) {
            let _ = self.telemetry.send(Bytes::from(json));
        }
    }

    fn snapshot(&self) -> Snapshot {
        let stats = self.session.stats();
        let hello = self.session.hello_reply();
        let sample = self.session.last_sample();
        let run = match &self.job {
            Some(Job::Run { id, path_id, run }) => Some(RunInfo {
                id: *id,
                path_id: *path_id,
                state: "running",
                t_s: run.metrics().duration_s,
                metrics: *run.metrics(),
                tuning: Tuning {
                    controller: run.config().controller,
                    gains: run.config().gains,
                    speed_mm_s: run.config().speed_mm_s,
                },
            }),
            _ => None,
        };
        Snapshot {
            link_state: self.state,
            port: self.link.path().display().to_string(),
            frames_ok: stats.decoder.frames_ok,
            frames_bad: stats.decoder.frames_bad(),
            bytes_in: self.link.bytes_in,
            bytes_out: self.link.bytes_out,
            reconnects: self.handshakes.saturating_sub(1).max(self.link.reopens),
            samples_lost: stats.samples_lost,
            writes_dropped: self.link.writes_dropped,
            last_error: self.link.last_error.clone(),
            battery_mv: sample.map(|s| s.battery_mv),
            firmware: hello.map(|h| h.firmware_version),
            robot_protocol: hello.map(|h| h.protocol_version),
            ticks: self.stats.ticks,
            overruns: self.stats.overruns,
            periods_ms: self.stats.window(),
            jitter_buckets: self.stats.jitter_buckets.to_vec(),
            period_nominal_ms: self.cfg.period.as_secs_f64() * 1e3,
            realtime: self.realtime,
            pose: self.session.pose(),
            mouse_residual_mm: self.session.localizer().residual_mm(),
            mouse_fault: self.session.localizer().mouse_fault(),
            run,
            calibration_name: self.linearizer.0.clone(),
            calibration_job: self.cal_job.clone(),
            estop: self.estop,
            ws_clients: self.telemetry.receiver_count(),
        }
    }

    /// Stop everything and wait (bounded) for a sample confirming the motors are idle.
    async fn shutdown(&mut self, buf: &mut [u8]) {
        self.abort_job("the daemon is shutting down");
        self.send(&HostMsg::Stop);
        let deadline = tokio::time::Instant::now() + Duration::from_millis(500);
        while self.link.is_open() {
            let read = tokio::time::timeout_at(deadline, self.link.read(buf)).await;
            let Ok(Ok(n)) = read else { break };
            if n == 0 {
                break;
            }
            let t = self.now_s(Instant::now());
            self.session.on_bytes(&buf[..n], t, &mut self.events);
            let idle = self
                .events
                .iter()
                .any(|e| matches!(e, Event::Sample(s) if s.flags.contains(Flags::MOTORS_IDLE)));
            self.events.clear();
            if idle {
                tracing::info!("robot confirmed motors idle");
                return;
            }
        }
        tracing::warn!("no confirmation of idle motors from the robot before shutdown");
    }
}
