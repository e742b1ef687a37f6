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
use std::time::Duration;

use bytes::Bytes;
use serde::Serialize;
use tokio::sync::{broadcast, mpsc, oneshot};

mod task;

use super::link::LinkState;
use super::storage::Db;
use super::ticker::try_realtime;
use crate::calibrate::procedure::{CalibrationConfig, Progress};
use crate::control::controller::{ControllerKind, Gains};
use crate::control::linearizer::Linearizer;
use crate::control::localization::LocalizerConfig;
use crate::control::metrics::TrackingMetrics;
use crate::control::path::Path;
use crate::control::run::RunConfig;
use crate::geometry::Pose;
use crate::robot::WheelGeometry;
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
            match task::ControlLoop::new(cfg, db, (tx, rx), telemetry, realtime) {
                Ok(l) => l.run().await,
                Err(e) => tracing::error!(error = %e, "control loop failed to start"),
            }
        });
    })?;
    Ok((handle, thread))
}
