//! The robot loop: the supervisor's I/O adapter, on its own thread with a
//! current-thread runtime and one `select!`.
//!
//! It reads bytes from the port and hands them to the [`Supervisor`],
//! ticks it every period from a `timerfd`, and carries out what it returns:
//! writes to the port, rows to the storage thread, telemetry to a
//! broadcast channel (which drops for slow readers), and its state to a
//! `watch` channel that `/api/status` and `/metrics` read without queueing
//! behind the loop. Requests that must be acknowledged (start, stop,
//! e-stop) come by channel with a oneshot reply; e-stop has a channel of
//! its own that the loop polls first, so it never waits behind anything.
//! The loop takes no lock a request handler could hold. All policy is the
//! supervisor's.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use bytes::Bytes;
use tokio::sync::{broadcast, mpsc, oneshot, watch};

use super::loop_stats::{PeriodStats, PeriodSummary, summarize};
use super::port::Port;
use super::storage::{Db, StorageMsg};
use super::ticker::{Ticker, try_realtime};
use crate::calibrate::step::StepRecord;
use crate::dash::live::now_ns;
use crate::dash::recorder::{RecorderHandle, RecorderMsg};
use crate::session::encode_into;
use crate::sim::TwinDriver;
use crate::status::{Jitter, LoopStatus, LoopTiming, Periods, Published};
use crate::supervisor::{
    Actions, CalibrationSaved, Command, Event, Record, Refused, Supervisor, SupervisorConfig,
};

/// Static configuration of the loop.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Serial device.
    pub serial_path: std::path::PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// The supervisor's configuration.
    pub supervisor: SupervisorConfig,
    /// Initial linearizer and its name.
    pub linearizer: (String, crate::control::linearizer::Linearizer),
    /// The id the first run this loop starts gets (storage's next one):
    /// a run gets its id, and its row, only once the supervisor took it.
    pub first_run_id: i64,
}

/// The loop has stopped (the daemon is shutting down).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the control loop has stopped")]
pub struct Gone;

struct Request {
    cmd: Command,
    reply: Reply,
}

/// How a command is answered.
enum Reply {
    /// Not at all.
    None,
    /// Done or refused.
    Done(oneshot::Sender<Result<(), Refused>>),
    /// A run started — with the id it got and its row's creation — or refused.
    Started(oneshot::Sender<Result<Started, Refused>>),
}

/// A run the loop started.
#[derive(Debug)]
pub struct Started {
    /// Its id.
    pub id: i64,
    /// Its row in storage, created before any of its telemetry: the id, or
    /// why it could not be stored (the run is then to be stopped).
    pub stored: oneshot::Receiver<Result<i64, crate::daemon::storage::StorageError>>,
}

/// Handle to the running loop.
#[derive(Clone)]
pub struct LoopHandle {
    cmd: mpsc::Sender<Request>,
    estop: mpsc::Sender<oneshot::Sender<f64>>,
    /// Telemetry stream (one message per tick); a reader that falls more
    /// than [`TELEMETRY_BACKLOG`] behind skips ahead.
    pub telemetry: broadcast::Sender<Arc<Published>>,
    status: watch::Receiver<Arc<LoopStatus>>,
}

impl LoopHandle {
    /// Sends a command and waits until the loop has handled it.
    pub async fn command(&self, cmd: Command) -> Result<Result<(), Refused>, Gone> {
        let (reply, rx) = oneshot::channel();
        self.cmd.send(Request { cmd, reply: Reply::Done(reply) }).await.map_err(|_| Gone)?;
        rx.await.map_err(|_| Gone)
    }

    /// Starts a run: the loop gives it the next run id (`start.id` is
    /// ignored) and creates its row, only if the supervisor takes it — a
    /// refused run uses no id and never shows as a run.
    pub async fn start_run(
        &self,
        start: crate::supervisor::RunStart,
    ) -> Result<Result<Started, Refused>, Gone> {
        let (reply, rx) = oneshot::channel();
        let cmd = Command::StartRun(Box::new(start));
        self.cmd.send(Request { cmd, reply: Reply::Started(reply) }).await.map_err(|_| Gone)?;
        rx.await.map_err(|_| Gone)
    }

    /// Sends a command without waiting for it to be handled.
    pub async fn tell(&self, cmd: Command) -> Result<(), Gone> {
        self.cmd.send(Request { cmd, reply: Reply::None }).await.map_err(|_| Gone)
    }

    /// E-stop, on the loop's priority channel; returns once the loop has
    /// sent `Stop`, with the loop's clock then (the ticks' `t_s`).
    pub async fn estop(&self) -> Result<f64, Gone> {
        let (reply, rx) = oneshot::channel();
        self.estop.send(reply).await.map_err(|_| Gone)?;
        rx.await.map_err(|_| Gone)
    }

    /// The loop's latest published state.
    pub fn status(&self) -> Arc<LoopStatus> {
        self.status.borrow().clone()
    }

    /// A receiver that wakes on every published state.
    pub fn watch(&self) -> watch::Receiver<Arc<LoopStatus>> {
        self.status.clone()
    }
}

/// Starts the loop on its own thread; an embedded twin's driver, if given,
/// runs as a task on the same thread (see [`crate::sim::PtyTwin::open`]).
pub fn spawn(
    cfg: LoopConfig,
    db: Db,
    twin: Option<(TwinDriver, Arc<AtomicBool>)>,
    recorder: Option<RecorderHandle>,
) -> std::io::Result<(LoopHandle, std::thread::JoinHandle<()>)> {
    let (cmd_tx, cmd_rx) = mpsc::channel(256);
    let (estop_tx, estop_rx) = mpsc::channel(16);
    let (telemetry, _) = broadcast::channel(TELEMETRY_BACKLOG);
    let sup = Supervisor::new(cfg.supervisor.clone(), cfg.linearizer.clone());
    let first_run_id = cfg.first_run_id;
    let port = Port::new(&cfg.serial_path, cfg.baud);
    let stats = PeriodStats::default();
    let first = loop_status(&sup, &port, &stats, &cfg, false, &Window::default());
    let (status_tx, status_rx) = watch::channel(Arc::new(first));
    let handle =
        LoopHandle { cmd: cmd_tx.clone(), estop: estop_tx, telemetry: telemetry.clone(), status: status_rx };
    let thread = std::thread::Builder::new().name("robot-loop".into()).spawn(move || {
        let realtime = try_realtime(20);
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("control runtime");
        rt.block_on(async move {
            if let Some((driver, stop)) = twin {
                tokio::spawn(driver.run(stop));
            }
            let mut l = RobotLoop {
                port,
                cfg,
                sup,
                db,
                cmd_tx,
                telemetry,
                status_tx,
                stats,
                realtime,
                epoch: Instant::now(),
                last_tick: None,
                tx_buf: Vec::with_capacity(64),
                window: Window::default(),
                recorder,
                recording: None,
                status_recorded: Instant::now(),
                epoch_unix_ns: now_ns(),
                write_fault: None,
                next_run_id: first_run_id,
            };
            l.run(cmd_rx, estop_rx).await;
        });
    })?;
    Ok((handle, thread))
}

struct RobotLoop {
    cfg: LoopConfig,
    sup: Supervisor,
    port: Port,
    db: Db,
    cmd_tx: mpsc::Sender<Request>,
    telemetry: broadcast::Sender<Arc<Published>>,
    status_tx: watch::Sender<Arc<LoopStatus>>,
    stats: PeriodStats,
    realtime: bool,
    epoch: Instant,
    last_tick: Option<Instant>,
    tx_buf: Vec<u8>,
    window: Window,
    recorder: Option<RecorderHandle>,
    /// The run being recorded.
    recording: Option<i64>,
    status_recorded: Instant,
    epoch_unix_ns: u64,
    /// What the supervisor was last told about the writes to disk.
    write_fault: Option<String>,
    /// The id the next run gets.
    next_run_id: i64,
}

/// Ticks the telemetry stream holds for a reader that falls behind (about
/// 7.7 s at 15 ms): the Foxglove publisher on a host stalled for seconds
/// catches up instead of skipping ticks. `/api/ws` skips what is older than
/// a second anyway.
pub const TELEMETRY_BACKLOG: usize = 512;

/// How often the status topics are recorded during a run.
const STATUS_RECORD_EVERY: Duration = Duration::from_millis(100);

/// How long shutdown waits for a sample confirming the motors idle.
const SHUTDOWN_CONFIRM: Duration = Duration::from_millis(500);

impl RobotLoop {
    async fn run(
        &mut self,
        mut cmd_rx: mpsc::Receiver<Request>,
        mut estop_rx: mpsc::Receiver<oneshot::Sender<f64>>,
    ) {
        let mut ticker = match Ticker::new(self.cfg.supervisor.period()) {
            Ok(t) => t,
            Err(e) => {
                tracing::error!(error = %e, "no timerfd: the control loop cannot run");
                return;
            }
        };
        tracing::info!(
            port = %self.port.path().display(),
            period_ms = self.cfg.supervisor.period_s * 1e3,
            realtime = self.realtime,
            "control loop started"
        );
        let mut buf = vec![0u8; 4096];
        loop {
            tokio::select! {
                biased;
                Some(reply) = estop_rx.recv() => {
                    let a = self.event(Event::Command(Command::EStop));
                    self.apply(a);
                    let _ = reply.send(self.now_s());
                }
                t = ticker.tick() => self.tick(t.unwrap_or(1)),
                r = self.port.read(&mut buf) => match r {
                    Ok(0) => self.close("the port closed (end of file)".into()),
                    Ok(n) => {
                        let a = self.event(Event::Bytes(&buf[..n]));
                        self.apply(a);
                    }
                    Err(e) => self.close(format!("read failed: {e}")),
                },
                req = cmd_rx.recv() => match req {
                    Some(Request { cmd: Command::Shutdown, reply }) => {
                        self.shutdown(&mut buf).await;
                        if let Reply::Done(r) = reply {
                            let _ = r.send(Ok(()));
                        }
                        break;
                    }
                    Some(Request { cmd: Command::StartRun(start), reply: Reply::Started(r) }) => {
                        let _ = r.send(self.start_run(start));
                    }
                    Some(Request { cmd, reply }) => {
                        let mut a = self.event(Event::Command(cmd));
                        let answer = a.answer.take().unwrap_or(Ok(()));
                        self.apply(a);
                        match reply {
                            Reply::Done(r) => { let _ = r.send(answer); }
                            // Only StartRun is answered with a start (matched above).
                            Reply::Started(r) => drop(r),
                            Reply::None => {}
                        }
                    }
                    None => break,
                },
            }
            self.publish_status();
        }
        let mut last = (**self.status_tx.borrow()).clone();
        last.alive = false;
        self.status_tx.send_replace(Arc::new(last));
    }

    /// A run with the next id: its row is created (first, so that its
    /// telemetry has a run to belong to) only if the supervisor takes it.
    fn start_run(&mut self, mut start: Box<crate::supervisor::RunStart>) -> Result<Started, Refused> {
        let id = self.next_run_id;
        start.id = id;
        let (path_id, config) = (start.path_id, start.cfg);
        let calibration = self.sup.linearizer().0.clone();
        let mut a = self.event(Event::Command(Command::StartRun(start)));
        let answer = a.answer.take().unwrap_or(Ok(()));
        let started = answer.map(|()| {
            let (reply, stored) = oneshot::channel();
            self.db.send(StorageMsg::CreateRun { id, path_id, config, calibration, reply });
            self.next_run_id += 1;
            Started { id, stored }
        });
        self.apply(a);
        started
    }

    fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn event(&mut self, e: Event<'_>) -> Actions {
        let now = self.now_s();
        self.sup.on_event(now, e)
    }

    fn close(&mut self, why: String) {
        self.port.close(why.clone(), Instant::now());
        let a = self.event(Event::PortClosed(why));
        self.apply(a);
    }

    fn tick(&mut self, missed: u64) {
        let now = Instant::now();
        let nominal_ms = self.cfg.supervisor.period_s * 1e3;
        if let Some(last) = self.last_tick {
            self.stats.record((now - last).as_secs_f64() * 1e3, nominal_ms);
        }
        if missed > 1 {
            self.stats.overruns += 1;
            self.stats.missed += missed - 1;
        }
        self.last_tick = Some(now);
        if !self.port.is_open() && self.port.try_open(now) {
            match self.port.reopens {
                0 => tracing::info!("serial port {} open", self.port.path().display()),
                n => tracing::info!("serial port {} open again (reconnect {n})", self.port.path().display()),
            }
            let a = self.event(Event::PortOpened);
            self.apply(a);
        }
        // Writes to disk (telemetry, the recording) failing or succeeding again.
        let write_fault =
            self.db.write_fault().or_else(|| self.recorder.as_ref().and_then(RecorderHandle::write_fault));
        if write_fault != self.write_fault {
            self.write_fault = write_fault.clone();
            let a = self.event(Event::Storage(write_fault));
            self.apply(a);
        }
        let a = self.sup.tick(self.now_s());
        self.apply(a);
        if self.stats.ticks.is_multiple_of(64) {
            self.window = Window::of(&self.stats, self.cfg.supervisor.period());
        }
        if now.elapsed() > self.cfg.supervisor.period() {
            self.stats.overruns += 1;
        }
    }

    /// Carries out what the supervisor decided: write, store, publish. A
    /// failed write closes the port after the batch, as a new event — the
    /// supervisor is never re-entered while its actions are being applied.
    fn apply(&mut self, a: Actions) {
        let mut failed = None;
        let ns = self.now_ns();
        for m in &a.send {
            self.tx_buf.clear();
            encode_into(m, &mut self.tx_buf);
            if let Err(e) = self.port.write_now(&self.tx_buf) {
                failed = Some(format!("write failed: {e}"));
                break;
            }
            self.record(ns, || RecorderMsg::Sent(*m));
        }
        // Before the records: the tick at which a run stops is still in its
        // recording (a replay judges the link's staleness at every tick).
        if let Some(t) = &a.telemetry {
            self.record(ns, || RecorderMsg::Tick(Box::new(*t)));
        }
        for r in a.store {
            match r {
                Record::RunStarted(r) => {
                    if let Some(rec) = &self.recorder {
                        self.recording = Some(r.id);
                        rec.send(ns, RecorderMsg::Start(r));
                    }
                }
                Record::Sample { sample, .. } => self.record(ns, || RecorderMsg::Sample(sample)),
                Record::Telemetry(tick) => self.db.send(StorageMsg::Telemetry(tick)),
                Record::RunEnded(end) => {
                    // The recording's last status is the run's outcome, as
                    // /api/status shows it from now on.
                    self.record_status(&loop_status(
                        &self.sup,
                        &self.port,
                        &self.stats,
                        &self.cfg,
                        self.realtime,
                        &self.window,
                    ));
                    self.record(ns, || RecorderMsg::End { state: end.state, reason: end.reason.clone() });
                    self.recording = None;
                    self.db.send(StorageMsg::FinishRun(end))
                }
                Record::CalibrationEnded { records, stopped_because, activate } => {
                    self.fit(records, stopped_because, activate)
                }
            }
        }
        if let Some(t) = a.telemetry
            && self.telemetry.receiver_count() > 0
            && let Ok(json) = serde_json::to_vec(&t)
        {
            let p = Published { at: Instant::now(), tick: t, json: Bytes::from(json) };
            let _ = self.telemetry.send(Arc::new(p));
        }
        if let Some(why) = failed {
            self.close(why);
        }
    }

    fn publish_status(&mut self) {
        let status = loop_status(&self.sup, &self.port, &self.stats, &self.cfg, self.realtime, &self.window);
        if self.status_recorded.elapsed() >= STATUS_RECORD_EVERY {
            self.record_status(&status);
        }
        self.status_tx.send_replace(Arc::new(status));
    }

    /// Records a status in the run's recording, if a run is being recorded.
    fn record_status(&mut self, status: &LoopStatus) {
        if self.recording.is_none() {
            return;
        }
        self.status_recorded = Instant::now();
        let (robot, path) = (status.robot.clone(), status.run_path.clone());
        let s = Box::new(status.status.clone());
        self.record(self.now_ns(), || RecorderMsg::Status { status: s, robot, path });
    }

    /// Unix nanoseconds now, on the loop's clock.
    fn now_ns(&self) -> u64 {
        self.epoch_unix_ns + self.epoch.elapsed().as_nanos() as u64
    }

    /// Hands a message to the recorder if a run is being recorded.
    fn record(&self, ns: u64, rec: impl FnOnce() -> RecorderMsg) {
        if self.recording.is_some()
            && let Some(r) = &self.recorder
        {
            r.send(ns, rec());
        }
    }

    /// Fits and stores a calibration off the loop; if the job asked for it
    /// and the sweep completed, the result becomes the active linearizer
    /// before the job reports done. A fit that is stored but not usable as a
    /// linearizer is still kept — its steps are the evidence of what went
    /// wrong — and the job fails naming it.
    fn fit(&self, records: Vec<StepRecord>, stopped_because: Option<String>, activate: bool) {
        let db = self.db.clone();
        let tx = self.cmd_tx.clone();
        let robot = self.sup.robot().clone();
        tokio::task::spawn_blocking(move || {
            let name = format!("calibration {}", crate::daemon::storage::unix_now() as u64);
            let complete = stopped_because.is_none();
            let result = crate::calibrate::build_file(&name, records, complete)
                .map_err(|e| format!("not enough data to fit: {e}"))
                .and_then(|file| {
                    let usable = file.linearizer().map_err(|e| e.to_string());
                    let json = serde_json::to_string(&file).map_err(|e| e.to_string())?;
                    let activate = activate && complete && usable.is_ok();
                    let (reply, rx) = oneshot::channel();
                    db.send(StorageMsg::SaveCalibration { name: name.clone(), json, activate, reply });
                    let id = match rx.blocking_recv() {
                        Ok(Ok(id)) => id,
                        Ok(Err(e)) => return Err(e.to_string()),
                        Err(_) => return Err("storage stopped".into()),
                    };
                    let lin = usable.map_err(|e| format!("stored as calibration {id}, but {e}"))?;
                    if activate {
                        let cmd = Command::SetLinearizer(name.clone(), Box::new(lin));
                        let _ = tx.blocking_send(Request { cmd, reply: Reply::None });
                        let model = crate::sim::shadow::ShadowTwin::fitted(&file, &robot);
                        let _ =
                            tx.blocking_send(Request { cmd: Command::SetModel(model), reply: Reply::None });
                    }
                    Ok(CalibrationSaved { id, name, active: activate })
                });
            let _ = tx.blocking_send(Request { cmd: Command::CalibrationResult(result), reply: Reply::None });
        });
    }

    /// Ends every job, stops the motors and waits (bounded) for a sample
    /// confirming them idle.
    async fn shutdown(&mut self, buf: &mut [u8]) {
        let a = self.event(Event::Command(Command::Shutdown));
        self.apply(a);
        let deadline = tokio::time::Instant::now() + SHUTDOWN_CONFIRM;
        while self.port.is_open() && !self.sup.idle_confirmed() {
            match tokio::time::timeout_at(deadline, self.port.read(buf)).await {
                Ok(Ok(n)) if n > 0 => {
                    let a = self.event(Event::Bytes(&buf[..n]));
                    self.apply(a);
                }
                _ => break,
            }
        }
        if self.sup.idle_confirmed() {
            tracing::info!("robot confirmed motors idle");
        } else {
            tracing::warn!("no confirmation of idle motors from the robot before shutdown");
        }
        self.publish_status();
    }
}

/// The last periods and their summary, refreshed every 64 ticks (sorting
/// 4000 periods is not for every event).
#[derive(Default)]
struct Window {
    periods_ms: Arc<Vec<f32>>,
    summary: PeriodSummary,
}

impl Window {
    fn of(stats: &PeriodStats, period: Duration) -> Self {
        let periods_ms = Arc::new(stats.window());
        let summary = summarize(&periods_ms, period.as_secs_f64() * 1e3);
        Window { periods_ms, summary }
    }
}

/// What the loop publishes: the supervisor's status with the port's
/// counters and the loop's timing, and the parts only the daemon needs.
fn loop_status(
    sup: &Supervisor,
    port: &Port,
    stats: &PeriodStats,
    cfg: &LoopConfig,
    realtime: bool,
    window: &Window,
) -> LoopStatus {
    let p = &window.summary;
    let timing = LoopTiming {
        ticks: stats.ticks,
        overruns: stats.overruns,
        missed_ticks: stats.missed,
        window: window.periods_ms.len() as u64,
        period_ms: Periods {
            nominal: cfg.supervisor.period_s * 1e3,
            p50: p.p50,
            p99: p.p99,
            max: p.max,
            min: p.min,
        },
        jitter_ms: Jitter { p99: p.p99_jitter },
        realtime,
    };
    LoopStatus {
        status: sup.status(&port.counters(), timing),
        robot: sup.robot().clone(),
        run_path: sup.run_path().cloned(),
        doctor: sup.doctor_job().cloned(),
        periods_ms: window.periods_ms.clone(),
        jitter_buckets: stats.jitter_buckets.to_vec(),
        jitter_count: stats.jitter_count,
        jitter_sum_ms: stats.jitter_sum_ms,
        alive: true,
    }
}
