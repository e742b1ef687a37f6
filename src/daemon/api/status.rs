//! Health, status and Prometheus metrics — read from the loop's published
//! state, never queued behind it.

use std::fmt::Write;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult};
use super::state::Shared;
use crate::daemon::loop_stats::JITTER_BUCKETS_MS;
use crate::daemon::storage;
use crate::status::{LoopStatus, Status};
use crate::telemetry::LinkPhase;

/// `GET /api/health`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// Always `ok`.
    pub status: String,
    /// The daemon's version.
    pub version: String,
}

/// `GET /api/status`: the daemon's published [`Status`], and what only the
/// HTTP side knows.
#[derive(Debug, Serialize, ToSchema)]
pub struct StatusResponse {
    /// The published state (also Foxglove's `/mwr/status`).
    #[serde(flatten)]
    pub status: Status,
    /// Clients of `/api/ws` connected now (web UIs, scripts).
    pub ws_clients: usize,
    /// Foxglove clients connected to the Foxglove server now.
    pub foxglove_clients: usize,
    /// Whether the robot is the embedded twin.
    pub sim: bool,
    /// The Foxglove WebSocket server to open in Foxglove or Lichtblick
    /// (`ws://127.0.0.1:8765`), if it runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub foxglove_url: Option<String>,
    /// A link that opens the Foxglove app connected to it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub foxglove_app_url: Option<String>,
}

/// The loop's state, or 503 once it has stopped.
pub(super) fn loop_status(state: &Shared) -> ApiResult<Arc<LoopStatus>> {
    let s = state.robot_loop.status();
    if s.alive { Ok(s) } else { Err(ApiError::unavailable()) }
}

/// `GET /api/health`: the daemon answers.
#[utoipa::path(get, path = "/api/health", tag = "status", operation_id = "health",
    responses((status = 200, description = "the daemon answers", body = Health)))]
pub async fn health() -> Json<Health> {
    Json(Health { status: "ok".into(), version: env!("CARGO_PKG_VERSION").into() })
}

/// `GET /api/status`: link, loop, pose, mice, run, calibration, bring-up,
/// e-stop, faults — the values Foxglove's `/mwr/status` carries.
#[utoipa::path(get, path = "/api/status", tag = "status", operation_id = "status",
    responses((status = 200, description = "the daemon's state", body = StatusResponse)))]
pub async fn status(State(state): State<Shared>) -> ApiResult<Json<StatusResponse>> {
    let s = loop_status(&state)?;
    Ok(Json(StatusResponse {
        status: s.status.clone(),
        ws_clients: state.ws_clients.load(Ordering::Relaxed),
        foxglove_clients: state.foxglove_clients.load(Ordering::Relaxed),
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
    let (link, f) = (&s.status.link, &s.status.control_loop);
    let mut out = String::new();
    let mut counter = |name: &str, help: &str, v: u64| {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}");
    };
    counter("mwr_loop_ticks_total", "Control ticks handled.", f.ticks);
    counter("mwr_loop_overruns_total", "Ticks that ran late.", f.overruns);
    counter("mwr_loop_missed_ticks_total", "Periods that had no tick.", f.missed_ticks);
    counter("mwr_link_frames_ok_total", "Frames decoded from the robot.", link.frames_ok);
    counter("mwr_link_frames_bad_total", "Frames rejected (CRC, COBS, oversize, unknown).", link.frames_bad);
    counter("mwr_link_bytes_in_total", "Bytes read from the serial port.", link.bytes_in);
    counter("mwr_link_bytes_out_total", "Bytes written to the serial port.", link.bytes_out);
    counter("mwr_link_reconnects_total", "Robot sessions re-established.", link.reconnects);
    counter(
        "mwr_link_late_deliveries_total",
        "Stale links that came back in the same session (bytes delivered late).",
        link.late_deliveries,
    );
    counter("mwr_link_samples_lost_total", "Samples missing from the sequence.", link.samples_lost);
    let _ = writeln!(
        out,
        "# HELP mwr_loop_jitter_seconds |period - nominal| of control ticks.\n# TYPE mwr_loop_jitter_seconds histogram"
    );
    let mut cum = 0;
    for (b, n) in JITTER_BUCKETS_MS.iter().zip(&s.jitter_buckets) {
        cum += n;
        let _ = writeln!(out, "mwr_loop_jitter_seconds_bucket{{le=\"{}\"}} {cum}", b / 1e3);
    }
    // Every recorded period is in +Inf, those beyond the last bucket too;
    // the buckets and the count are from the same snapshot.
    let (n, sum_s) = (s.jitter_count, s.jitter_sum_ms / 1e3);
    let _ = writeln!(
        out,
        "mwr_loop_jitter_seconds_bucket{{le=\"+Inf\"}} {n}\nmwr_loop_jitter_seconds_sum {sum_s}\nmwr_loop_jitter_seconds_count {n}"
    );
    let p = &f.period_ms;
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
        (link.state == LinkPhase::Ready) as u64,
    );
    gauge(
        &mut out,
        "mwr_ws_clients",
        "Clients of /api/ws connected now.",
        state.ws_clients.load(Ordering::Relaxed) as u64,
    );
    gauge(
        &mut out,
        "mwr_foxglove_clients",
        "Foxglove clients connected now.",
        state.foxglove_clients.load(Ordering::Relaxed) as u64,
    );
    gauge(&mut out, "mwr_estop", "1 while the e-stop is latched.", s.status.estop as u64);
    let _ = writeln!(out, "# HELP mwr_runs Runs stored, by state.\n# TYPE mwr_runs gauge");
    for (st, n) in runs {
        let _ = writeln!(out, "mwr_runs{{state=\"{}\"}} {n}", st.name());
    }
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out))
}
