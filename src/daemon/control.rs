//! The control loop: one thread, one current-thread runtime, one `select!`.
//!
//! It owns the serial link, the protocol session (localization runs on every
//! sample as it arrives), the active job (a run or a calibration) and the
//! tick. Everything else talks to it through a channel: requests carry a
//! oneshot for the answer, which the loop sends without waiting for anyone.
//! It publishes by sending — telemetry to a broadcast channel that drops for
//! slow readers, rows to the storage thread — and never takes a lock a
//! request handler could hold.

use std::sync::Arc;
use std::time::{Duration, Instant};

use bytes::Bytes;
use firmware_proto::{FaultCode, Flags, HostMsg};
use serde::Serialize;
use tokio::sync::{broadcast, mpsc, oneshot};

use super::link::{Link, LinkState};
use super::storage::{Db, StorageMsg, TelemetryRow};
use super::telemetry::{PeriodStats, PointJson, PoseJson, TickMessage, WheelsJson};
use super::ticker::{Ticker, try_realtime};
use crate::calibrate::procedure::{CalCommand, CalibrationConfig, Calibrator, Progress};
use crate::control::controller::{ControllerKind, Gains};
use crate::control::linearizer::Linearizer;
use crate::control::localization::LocalizerConfig;
use crate::control::metrics::TrackingMetrics;
use crate::control::path::Path;
use crate::control::run::{Outcome, Run, RunConfig, RunTick};
use crate::geometry::Pose;
use crate::robot::WheelGeometry;
use crate::session::{Event, Phase, Session, encode_into};
use crate::sim::TwinDriver;
use std::sync::atomic::AtomicBool;

/// Static configuration of the loop.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Control period.
    pub period: Duration,
    /// No sample for this long while driving is a fault.
    pub stale_after: Duration,
    /// Serial device.
    pub serial_path: std::path::PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// Wheel geometry (for `ik`).
    pub geometry: WheelGeometry,
    /// Localization.
    pub localizer: LocalizerConfig,
    /// Initial linearizer and its name.
    pub linearizer: (String, Linearizer),
}

/// Why a run or calibration was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    /// Another job is active.
    #[error("another {0} is active")]
    Busy(&'static str),
    /// The e-stop is latched.
    #[error("the e-stop is latched; clear it first (POST /api/estop/clear)")]
    EStop,
    /// The robot is not connected.
    #[error("the robot link is {0}, not ready")]
    NotReady(&'static str),
}

/// Live tuning of the active run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tuning {
    /// Controller.
    pub controller: ControllerKind,
    /// Gains.
    pub gains: Gains,
    /// Ramp speed.
    pub speed_mm_s: f64,
}

/// Requests to the loop.
pub enum Command {
    /// A snapshot of everything.
    Status(oneshot::Sender<Box<Snapshot>>),
    /// Start a run (stored already with this id).
    StartRun {
        /// Run id.
        id: i64,
        /// Path id.
        path_id: i64,
        /// The path.
        path: Arc<Path>,
        /// How to drive.
        cfg: RunConfig,
        /// Accepted or why not.
        reply: oneshot::Sender<Result<(), Refused>>,
    },
    /// Stop a run; replies whether it was the active one.
    StopRun(i64, oneshot::Sender<bool>),
    /// Motors off at once, job aborted, new jobs refused.
    EStop,
    /// Allow jobs again.
    EStopClear,
    /// Change the active run's controller, gains or speed.
    Tune(Tuning),
    /// Use another linearizer from now on.
    SetLinearizer(String, Linearizer),
    /// Start a calibration.
    StartCalibration(CalibrationConfig, oneshot::Sender<Result<(), Refused>>),
    /// Stop the calibration (keeping what was measured).
    StopCalibration,
    /// A calibration job was fitted and stored (or failed).
    CalibrationResult(Result<(i64, String), String>),
    /// Restart dead reckoning at a pose (refused while a job runs).
    ResetPose(Pose, oneshot::Sender<Result<(), Refused>>),
    /// Abort, stop the motors, wait for the robot to confirm, then exit.
    Shutdown(oneshot::Sender<()>),
}

/// The active run as the API sees it.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    /// Id.
    pub id: i64,
    /// Path id.
    pub path_id: i64,
    /// Always `running` (finished runs are in storage).
    pub state: &'static str,
    /// Seconds since it started.
    pub t_s: f64,
    /// Metrics so far (estimated pose).
    pub metrics: TrackingMetrics,
    /// Live configuration.
    pub tuning: Tuning,
}

/// Calibration job state.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum CalJob {
    /// Stepping.
    Running {
        /// Progress.
        progress: Progress,
    },
    /// Fitting and storing.
    Fitting,
    /// Stored.
    Done {
        /// Stored calibration id.
        calibration_id: i64,
        /// Its name.
        name: String,
    },
    /// No usable result.
    Failed {
        /// Why.
        reason: String,
    },
}

/// Everything `/api/status` and `/metrics` report.
#[derive(Debug, Clone, Serialize)]
pub struct Snapshot {
    /// Link state.
    pub link_state: LinkState,
    /// Device path.
    pub port: String,
    /// Frames decoded.
    pub frames_ok: u64,
    /// Frames rejected.
    pub frames_bad: u64,
    /// Bytes in.
    pub bytes_in: u64,
    /// Bytes out.
    pub bytes_out: u64,
    /// Sessions re-established after the first.
    pub reconnects: u64,
    /// Samples missing from the sequence.
    pub samples_lost: u64,
    /// Commands dropped at a busy port.
    pub writes_dropped: u64,
    /// Last link error.
    pub last_error: Option<String>,
    /// Battery, mV.
    pub battery_mv: Option<u16>,
    /// MCU firmware version.
    pub firmware: Option<[u8; 3]>,
    /// MCU protocol version (when it differs from ours: the mismatch).
    pub robot_protocol: Option<u16>,
    /// Ticks.
    pub ticks: u64,
    /// Overruns.
    pub overruns: u64,
    /// The last periods, ms.
    #[serde(skip)]
    pub periods_ms: Vec<f32>,
    /// Jitter histogram.
    #[serde(skip)]
    pub jitter_buckets: Vec<u64>,
    /// Nominal period, ms.
    pub period_nominal_ms: f64,
    /// Real-time scheduling granted.
    pub realtime: bool,
    /// Estimated pose.
    pub pose: Pose,
    /// Mouse residual, mm.
    pub mouse_residual_mm: f64,
    /// Mouse fault.
    pub mouse_fault: bool,
    /// Active run.
    pub run: Option<RunInfo>,
    /// Active linearizer's name.
    pub calibration_name: String,
    /// Calibration job.
    pub calibration_job: Option<CalJob>,
    /// E-stop latched.
    pub estop: bool,
    /// WebSocket subscribers.
    pub ws_clients: usize,
}

/// Handle to the running loop.
#[derive(Clone)]
pub struct LoopHandle {
    /// Command channel.
    pub tx: mpsc::Sender<Command>,
    /// Telemetry stream (one JSON message per tick).
    pub telemetry: broadcast::Sender<Bytes>,
}

impl LoopHandle {
    /// Sends a request and waits for the answer.
    pub async fn ask<T>(&self, make: impl FnOnce(oneshot::Sender<T>) -> Command) -> Option<T> {
        let (tx, rx) = oneshot::channel();
        self.tx.send(make(tx)).await.ok()?;
        rx.await.ok()
    }

    /// Sends a command without waiting.
    pub async fn tell(&self, cmd: Command) {
        let _ = self.tx.send(cmd).await;
    }
}

/// Starts the loop on its own thread; an embedded twin's driver, if given,
/// runs as a task on the same thread (see [`crate::sim::PtyTwin::open`]).
pub fn spawn(
    cfg: LoopConfig,
    db: Db,
    twin: Option<(TwinDriver, Arc<AtomicBool>)>,
) -> std::io::Result<(LoopHandle, std::thread::JoinHandle<()>)> {
    let (tx, rx) = mpsc::channel(256);
    let (telemetry, _) = broadcast::channel(64);
    let handle = LoopHandle { tx: tx.clone(), telemetry: telemetry.clone() };
    let thread = std::thread::Builder::new().name("control".into()).spawn(move || {
        let realtime = try_realtime(20);
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("control runtime");
        rt.block_on(async move {
            if let Some((driver, stop)) = twin {
                tokio::spawn(driver.run(stop));
            }
            match ControlLoop::new(cfg, db, (tx, rx), telemetry, realtime) {
                Ok(l) => l.run().await,
                Err(e) => tracing::error!(error = %e, "control loop failed to start"),
            }
        });
    })?;
    Ok((handle, thread))
}

enum Job {
    Run { id: i64, path_id: i64, run: Box<Run> },
    Calibration(Box<Calibrator>),
}

struct ControlLoop {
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
    fn new(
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

    async fn run(mut self) {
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

    fn now_s(&self, now: Instant) -> f64 {
        (now - self.epoch).as_secs_f64()
    }

    fn send(&mut self, msg: &HostMsg) {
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
                Event::Pong(_) | Event::Configured { .. } => {}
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
    fn fault(&mut self, reason: &str) {
        if self.job.is_some() {
            tracing::warn!(reason, "fault: motors stopped");
        }
        self.send(&HostMsg::Stop);
        self.last_pwm = [0; 4];
        self.abort_job(reason);
    }

    fn abort_job(&mut self, reason: &str) {
        match self.job.take() {
            Some(Job::Run { id, mut run, .. }) => {
                run.abort(reason);
                self.finish_run(id, &run);
            }
            Some(Job::Calibration(cal)) => self.finish_calibration(*cal, Some(reason)),
            None => {}
        }
    }

    fn finish_run(&mut self, id: i64, run: &Run) {
        let (state, reason) = match run.outcome() {
            Some(Outcome::Completed) => ("completed", None),
            Some(Outcome::Aborted(r)) => ("aborted", Some(r.clone())),
            Some(Outcome::Failed(r)) => ("failed", Some(r.clone())),
            None => ("aborted", Some("ended without an outcome".into())),
        };
        tracing::info!(
            run = id,
            state,
            reason = reason.as_deref().unwrap_or(""),
            iae = run.metrics().iae,
            "run ended"
        );
        self.db.send(StorageMsg::FinishRun { id, state: state.into(), reason, metrics: *run.metrics() });
        self.send(&HostMsg::Stop);
        self.last_pwm = [0; 4];
    }

    fn finish_calibration(&mut self, cal: Calibrator, stopped_because: Option<&str>) {
        self.send(&HostMsg::Stop);
        self.last_pwm = [0; 4];
        let records = cal.records().to_vec();
        let complete = stopped_because.is_none();
        if let Some(why) = stopped_because {
            tracing::warn!(
                reason = why,
                steps = records.len(),
                "calibration stopped; fitting what was measured"
            );
        }
        self.cal_job = Some(CalJob::Fitting);
        let db = self.db.clone();
        let tx = self.rx_sender();
        tokio::task::spawn_blocking(move || {
            let name = format!("calibration {}", super::storage::unix_now() as u64);
            let result = match crate::calibrate::build_file(&name, records, complete) {
                Ok(file) => match serde_json::to_string(&file) {
                    Ok(json) => {
                        let (reply, rx) = oneshot::channel();
                        db.send(StorageMsg::SaveCalibration {
                            name: name.clone(),
                            json,
                            activate: false,
                            reply,
                        });
                        match rx.blocking_recv() {
                            Ok(Ok(id)) => Ok((id, name)),
                            Ok(Err(e)) => Err(e.to_string()),
                            Err(_) => Err("storage stopped".into()),
                        }
                    }
                    Err(e) => Err(e.to_string()),
                },
                Err(e) => Err(format!("not enough data to fit: {e}")),
            };
            let _ = tx.blocking_send(Command::CalibrationResult(result));
        });
    }

    fn rx_sender(&self) -> mpsc::Sender<Command> {
        self.cmd_tx.clone()
    }
}

impl ControlLoop {
    fn command(&mut self, c: Command) {
        match c {
            Command::Status(reply) => {
                let _ = reply.send(Box::new(self.snapshot()));
            }
            Command::StartRun { id, path_id, path, cfg, reply } => {
                let r = self.can_start();
                if r.is_ok() {
                    let run = Run::new(path, cfg, self.cfg.geometry);
                    tracing::info!(
                        run = id,
                        path = path_id,
                        controller = cfg.controller.name(),
                        "run started"
                    );
                    self.job = Some(Job::Run { id, path_id, run: Box::new(run) });
                }
                let _ = reply.send(r);
            }
            Command::StopRun(id, reply) => {
                let active = matches!(&self.job, Some(Job::Run { id: a, .. }) if *a == id);
                if active {
                    self.abort_job("stopped by request");
                }
                let _ = reply.send(active);
            }
            Command::EStop => {
                self.estop = true;
                self.send(&HostMsg::Stop);
                self.last_pwm = [0; 4];
                self.abort_job("e-stop");
                tracing::warn!("E-STOP latched");
            }
            Command::EStopClear => {
                self.estop = false;
                tracing::info!("e-stop cleared");
            }
            Command::Tune(t) => {
                if let Some(Job::Run { run, .. }) = &mut self.job {
                    run.set_gains(t.gains);
                    run.set_speed(t.speed_mm_s);
                    run.set_controller(t.controller, self.cfg.geometry);
                }
            }
            Command::SetLinearizer(name, lin) => {
                tracing::info!(calibration = %name, "linearizer changed");
                self.linearizer = (name, lin);
            }
            Command::StartCalibration(cfg, reply) => {
                let r = self.can_start();
                if r.is_ok() {
                    self.job =
                        Some(Job::Calibration(Box::new(Calibrator::new(cfg, self.linearizer.1.clone()))));
                    self.cal_job = None;
                }
                let _ = reply.send(r);
            }
            Command::StopCalibration => {
                if let Some(Job::Calibration(cal)) = self.job.take() {
                    self.finish_calibration(*cal, Some("stopped by request"));
                }
            }
            Command::CalibrationResult(r) => {
                self.cal_job = Some(match r {
                    Ok((calibration_id, name)) => CalJob::Done { calibration_id, name },
                    Err(reason) => CalJob::Failed { reason },
                });
            }
            Command::ResetPose(pose, reply) => {
                let r = match &self.job {
                    Some(Job::Run { .. }) => Err(Refused::Busy("run")),
                    Some(Job::Calibration(_)) => Err(Refused::Busy("calibration")),
                    None => {
                        self.session.localizer_mut().reset(pose);
                        Ok(())
                    }
                };
                let _ = reply.send(r);
            }
            Command::Shutdown(_) => {}
        }
    }

    fn can_start(&self) -> Result<(), Refused> {
        match &self.job {
            Some(Job::Run { .. }) => return Err(Refused::Busy("run")),
            Some(Job::Calibration(_)) => return Err(Refused::Busy("calibration")),
            None => {}
        }
        if self.estop {
            return Err(Refused::EStop);
        }
        if self.state != LinkState::Ready {
            return Err(Refused::NotReady(self.state.name()));
        }
        Ok(())
    }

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
        if let Some(last) = self.stats_last_period_ms()
            && last > 2.0 * nominal_ms
        {
            tracing::debug!(period_ms = last, missed, tick_us = took.as_micros() as u64, "late tick");
        }
    }

    fn stats_last_period_ms(&self) -> Option<f64> {
        self.stats.last_ms()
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

    fn drive(&mut self) {
        self.last_tick_out = None;
        if self.estop {
            self.send(&HostMsg::Stop);
            return;
        }
        if self.state != LinkState::Ready {
            return;
        }
        let pose = self.session.pose();
        // Jobs run on the robot's clock (its sample timestamps), not ours.
        let t = self.session.robot_time_s();
        let pwm = match &mut self.job {
            None => return,
            Some(Job::Run { run, .. }) => {
                let tick = run.tick(t, pose, &self.linearizer.1);
                self.last_tick_out = Some(tick);
                if run.outcome().is_some() {
                    if let Some(Job::Run { id, run, .. }) = self.job.take() {
                        self.finish_run(id, &run);
                    }
                    return;
                }
                tick.pwm
            }
            Some(Job::Calibration(cal)) => match cal.tick(t, pose) {
                CalCommand::Pwm(d) => {
                    self.cal_job = Some(CalJob::Running { progress: cal.progress() });
                    d
                }
                CalCommand::Done => {
                    if let Some(Job::Calibration(cal)) = self.job.take() {
                        self.finish_calibration(*cal, None);
                    }
                    return;
                }
            },
        };
        let msg = self.session.set_pwm(pwm);
        self.send(&msg);
        self.last_pwm = pwm;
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
