//! Health, status and Prometheus metrics — read from the loop's published
//! state, never queued behind it.

use std::fmt::Write;
use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use serde::Serialize;
use utoipa::ToSchema;

use super::{ApiError, ApiResult, Shared};
use crate::control::metrics::MetricsJson;
use crate::control::run::RunState;
use crate::daemon::loop_stats::{JITTER_BUCKETS_MS, summarize};
use crate::daemon::robot_loop::LoopStatus;
use crate::daemon::storage;
use crate::supervisor::status::PoseJson;
use crate::supervisor::{CalJob, LinkPhase, Tuning};

/// `GET /api/health`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// Always `ok`.
    pub status: String,
    /// The daemon's version.
    pub version: String,
}

/// The robot link.
#[derive(Debug, Serialize, ToSchema)]
pub struct LinkJson {
    /// Phase.
    pub state: LinkPhase,
    /// Device path.
    pub port: String,
    /// Frames decoded.
    pub frames_ok: u64,
    /// Frames rejected (CRC, COBS, oversize, unknown).
    pub frames_bad: u64,
    /// Sessions re-established after the first (handshakes or port reopens).
    pub reconnects: u64,
    /// Times the link went stale and came back in the same session: the
    /// robot kept running but its bytes arrived late (a busy host).
    pub late_deliveries: u64,
    /// Bytes read.
    pub bytes_in: u64,
    /// Bytes written.
    pub bytes_out: u64,
    /// Samples missing from the sequence.
    pub samples_lost: u64,
    /// Commands dropped at a busy port.
    pub writes_dropped: u64,
    /// The last port error.
    pub last_error: Option<String>,
    /// Battery voltage in the latest sample, mV.
    pub battery_mv: Option<u16>,
    /// Firmware version, `major.minor.patch`.
    pub firmware: Option<String>,
    /// The MCU's protocol version after a mismatch.
    pub robot_protocol: Option<u16>,
    /// Fraction of the last second's samples lost on the line.
    pub loss_fraction: f64,
    /// Localization is degraded: too many samples lost (their motion is bridged).
    pub degraded: bool,
}

/// Loop periods over the last ticks, ms.
#[derive(Debug, Serialize, ToSchema)]
pub struct PeriodJson {
    /// Nominal.
    pub nominal: f64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Smallest.
    pub min: f64,
}

/// Jitter, ms.
#[derive(Debug, Serialize, ToSchema)]
pub struct JitterJson {
    /// 99th percentile of |period − nominal|.
    pub p99: f64,
}

/// The control loop.
#[derive(Debug, Serialize, ToSchema)]
pub struct LoopJson {
    /// Ticks handled.
    pub ticks: u64,
    /// Ticks that ran late.
    pub overruns: u64,
    /// Periods that had no tick at all (the timer expired while the loop
    /// was late, or the host paused it).
    pub missed_ticks: u64,
    /// Periods in the window.
    pub window: usize,
    /// Periods.
    pub period_ms: PeriodJson,
    /// Jitter.
    pub jitter_ms: JitterJson,
    /// Real-time scheduling granted.
    pub realtime: bool,
}

/// The mice.
#[derive(Debug, Serialize, ToSchema)]
pub struct MiceJson {
    /// Along-axis disagreement summed over the fault window, mm.
    pub residual_mm: f64,
    /// The mice disagree (one lifted or slipping).
    pub fault: bool,
    /// Per mouse: not reporting.
    pub timeout: [bool; 2],
    /// Each mouse's raw counts since the link came up, in its sensor's
    /// own axes: `[[x1, y1], [x2, y2]]`.
    pub counts: [[i64; 2]; 2],
    /// The mice's resolution as the MCU reports it, µm per count.
    pub um_per_count: f64,
}

/// The active run.
#[derive(Debug, Serialize, ToSchema)]
pub struct LiveRunJson {
    /// Run id.
    pub id: i64,
    /// Always `running`.
    pub state: RunState,
    /// Seconds since it started.
    pub t_s: f64,
    /// Metrics so far.
    pub metrics: MetricsJson,
    /// Live configuration.
    pub tuning: Tuning,
}

/// The linearizer.
#[derive(Debug, Serialize, ToSchema)]
pub struct CalibrationStatus {
    /// Name of the active calibration.
    pub name: String,
    /// Its velocity limit, mm/s.
    pub v_max_mm_s: f64,
    /// The calibration procedure, if one ran.
    pub job: Option<CalJob>,
}

/// `GET /api/status`.
#[derive(Debug, Serialize, ToSchema)]
pub struct StatusResponse {
    /// The robot link.
    pub link: LinkJson,
    /// The control loop.
    #[serde(rename = "loop")]
    pub control_loop: LoopJson,
    /// Estimated pose.
    pub pose: PoseJson,
    /// The mice.
    pub mice: MiceJson,
    /// The active run.
    pub run: Option<LiveRunJson>,
    /// The linearizer.
    pub calibration: CalibrationStatus,
    /// E-stop latched.
    pub estop: bool,
    /// Every active fault that keeps runs and calibrations from starting.
    pub faults: Vec<String>,
    /// Clients of `/api/ws` connected now (web UIs, scripts).
    pub ws_clients: usize,
    /// Foxglove clients connected to the Foxglove server now.
    pub foxglove_clients: usize,
    /// Whether the robot is the embedded twin.
    pub sim: bool,
    /// The Foxglove WebSocket server to open in Foxglove or Lichtblick
    /// (`ws://127.0.0.1:8765`), if it runs.
    pub foxglove_url: Option<String>,
    /// A link that opens the Foxglove app connected to it.
    pub foxglove_app_url: Option<String>,
}

/// The loop's state, or 503 once it has stopped.
pub(super) fn loop_status(state: &Shared) -> ApiResult<Arc<LoopStatus>> {
    let s = state.control.status();
    if s.alive { Ok(s) } else { Err(ApiError::unavailable()) }
}

/// `GET /api/health`: the daemon answers.
#[utoipa::path(get, path = "/api/health", tag = "status", operation_id = "health",
    responses((status = 200, description = "the daemon answers", body = Health)))]
pub async fn health() -> Json<Health> {
    Json(Health { status: "ok".into(), version: env!("CARGO_PKG_VERSION").into() })
}

/// `GET /api/status`: link, loop, pose, mice, run, calibration, e-stop.
#[utoipa::path(get, path = "/api/status", tag = "status", operation_id = "status",
    responses((status = 200, description = "the daemon's state", body = StatusResponse)))]
pub async fn status(State(state): State<Shared>) -> ApiResult<Json<StatusResponse>> {
    let s = loop_status(&state)?;
    let (sup, f) = (&s.sup, &s.figures);
    let p = summarize(&f.periods_ms, f.period_nominal_ms);
    Ok(Json(StatusResponse {
        link: LinkJson {
            state: sup.link,
            port: s.link.port.clone(),
            frames_ok: sup.frames_ok,
            frames_bad: sup.frames_bad,
            reconnects: sup.handshakes.saturating_sub(1).max(s.link.reopens),
            late_deliveries: sup.late_deliveries,
            bytes_in: s.link.bytes_in,
            bytes_out: s.link.bytes_out,
            samples_lost: sup.samples_lost,
            writes_dropped: s.link.writes_dropped,
            last_error: s.link.last_error.clone(),
            battery_mv: sup.battery_mv,
            firmware: sup.firmware.map(|v| format!("{}.{}.{}", v[0], v[1], v[2])),
            robot_protocol: sup.robot_protocol,
            loss_fraction: sup.loss_fraction,
            degraded: sup.degraded,
        },
        control_loop: LoopJson {
            ticks: f.ticks,
            overruns: f.overruns,
            missed_ticks: f.missed,
            window: f.periods_ms.len(),
            period_ms: PeriodJson {
                nominal: f.period_nominal_ms,
                p50: p.p50,
                p99: p.p99,
                max: p.max,
                min: p.min,
            },
            jitter_ms: JitterJson { p99: p.p99_jitter },
            realtime: f.realtime,
        },
        pose: PoseJson::from(sup.pose),
        mice: MiceJson {
            residual_mm: sup.mouse_residual_mm,
            fault: sup.mice_disagree,
            timeout: sup.mouse_timeout,
            counts: sup.mouse_counts,
            um_per_count: sup.um_per_count,
        },
        run: sup.run.as_ref().map(|r| LiveRunJson {
            id: r.id,
            state: RunState::Running,
            t_s: r.t_s,
            metrics: r.metrics.into(),
            tuning: r.tuning,
        }),
        calibration: CalibrationStatus {
            name: sup.calibration_name.clone(),
            v_max_mm_s: sup.v_max_mm_s,
            job: sup.calibration_job.clone(),
        },
        estop: sup.estop,
        faults: sup.faults.clone(),
        ws_clients: state.ws_clients.load(std::sync::atomic::Ordering::Relaxed),
        foxglove_clients: state.foxglove_clients.load(std::sync::atomic::Ordering::Relaxed),
        sim: state.twin.is_some(),
        foxglove_url: state.foxglove_url.as_ref().map(|u| u.0.clone()),
        foxglove_app_url: state.foxglove_url.as_ref().map(|u| u.1.clone()),
    }))
}

/// `GET /metrics`: Prometheus text format.
#[utoipa::path(get, path = "/metrics", tag = "status", operation_id = "metrics",
    responses((status = 200, description = "Prometheus text exposition format", content_type = "text/plain", body = String)))]
pub async fn metrics(State(state): State<Shared>) -> ApiResult<impl IntoResponse> {
    let s = loop_status(&state)?;
    let runs = state.db.read(storage::runs_by_state).await?;
    let (sup, f) = (&s.sup, &s.figures);
    let mut out = String::new();
    let mut counter = |name: &str, help: &str, v: u64| {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}");
    };
    counter("mwr_loop_ticks_total", "Control ticks handled.", f.ticks);
    counter("mwr_loop_overruns_total", "Ticks that ran late.", f.overruns);
    counter("mwr_loop_missed_ticks_total", "Periods that had no tick.", f.missed);
    counter("mwr_link_frames_ok_total", "Frames decoded from the robot.", sup.frames_ok);
    counter("mwr_link_frames_bad_total", "Frames rejected (CRC, COBS, oversize, unknown).", sup.frames_bad);
    counter("mwr_link_bytes_in_total", "Bytes read from the serial port.", s.link.bytes_in);
    counter("mwr_link_bytes_out_total", "Bytes written to the serial port.", s.link.bytes_out);
    counter(
        "mwr_link_reconnects_total",
        "Robot sessions re-established.",
        sup.handshakes.saturating_sub(1).max(s.link.reopens),
    );
    counter("mwr_link_samples_lost_total", "Samples missing from the sequence.", sup.samples_lost);
    let _ = writeln!(
        out,
        "# HELP mwr_loop_jitter_seconds |period - nominal| of control ticks.\n# TYPE mwr_loop_jitter_seconds histogram"
    );
    let mut cum = 0;
    for (b, n) in JITTER_BUCKETS_MS.iter().zip(&f.jitter_buckets) {
        cum += n;
        let _ = writeln!(out, "mwr_loop_jitter_seconds_bucket{{le=\"{}\"}} {cum}", b / 1e3);
    }
    let n = f.ticks.saturating_sub(1);
    let _ =
        writeln!(out, "mwr_loop_jitter_seconds_bucket{{le=\"+Inf\"}} {n}\nmwr_loop_jitter_seconds_count {n}");
    let p = summarize(&f.periods_ms, f.period_nominal_ms);
    let _ = writeln!(
        out,
        "# HELP mwr_loop_period_seconds Control period quantiles over the last 4000 ticks.\n# TYPE mwr_loop_period_seconds summary"
    );
    for (q, v) in [("0.5", p.p50), ("0.99", p.p99), ("1", p.max)] {
        let _ = writeln!(out, "mwr_loop_period_seconds{{quantile=\"{q}\"}} {}", v / 1e3);
    }
    let gauge = |out: &mut String, name: &str, help: &str, v: u64| {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} gauge\n{name} {v}");
    };
    gauge(
        &mut out,
        "mwr_link_ready",
        "1 when the robot link is ready.",
        (sup.link == LinkPhase::Ready) as u64,
    );
    gauge(
        &mut out,
        "mwr_ws_clients",
        "Clients of /api/ws connected now.",
        state.ws_clients.load(std::sync::atomic::Ordering::Relaxed) as u64,
    );
    gauge(
        &mut out,
        "mwr_foxglove_clients",
        "Foxglove clients connected now.",
        state.foxglove_clients.load(std::sync::atomic::Ordering::Relaxed) as u64,
    );
    gauge(&mut out, "mwr_estop", "1 while the e-stop is latched.", sup.estop as u64);
    let _ = writeln!(out, "# HELP mwr_runs Runs stored, by state.\n# TYPE mwr_runs gauge");
    for (st, n) in runs {
        let _ = writeln!(out, "mwr_runs{{state=\"{}\"}} {n}", st.name());
    }
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out))
}
