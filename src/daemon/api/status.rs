//! Health, status and Prometheus metrics.

use std::fmt::Write;

use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use serde_json::{Value, json};

use super::{ApiError, ApiResult, Shared};
use crate::daemon::control::{Command, Snapshot};
use crate::daemon::telemetry::{JITTER_BUCKETS_MS, PoseJson, summarize};

/// `GET /api/health`: the daemon answers.
pub async fn health() -> Json<Value> {
    Json(json!({ "status": "ok", "version": env!("CARGO_PKG_VERSION") }))
}

pub(super) async fn snapshot(state: &Shared) -> ApiResult<Box<Snapshot>> {
    state.control.ask(Command::Status).await.ok_or_else(ApiError::unavailable)
}

/// `GET /api/status`.
pub async fn status(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    let s = snapshot(&state).await?;
    let p = summarize(&s.periods_ms, s.period_nominal_ms);
    Ok(Json(json!({
        "link": {
            "state": s.link_state.name(),
            "port": s.port,
            "frames_ok": s.frames_ok,
            "frames_bad": s.frames_bad,
            "reconnects": s.reconnects,
            "bytes_in": s.bytes_in,
            "bytes_out": s.bytes_out,
            "samples_lost": s.samples_lost,
            "writes_dropped": s.writes_dropped,
            "last_error": s.last_error,
            "battery_mv": s.battery_mv,
            "firmware": s.firmware.map(|f| format!("{}.{}.{}", f[0], f[1], f[2])),
            "robot_protocol": s.robot_protocol,
        },
        "loop": {
            "ticks": s.ticks,
            "overruns": s.overruns,
            "window": s.periods_ms.len(),
            "period_ms": { "nominal": s.period_nominal_ms, "p50": p.p50, "p99": p.p99, "max": p.max, "min": p.min },
            "jitter_ms": { "p99": p.p99_jitter },
            "realtime": s.realtime,
        },
        "pose": PoseJson::from(s.pose),
        "mice": { "residual_mm": s.mouse_residual_mm, "fault": s.mouse_fault },
        "run": s.run.as_ref().map(|r| json!({ "id": r.id, "state": r.state, "t_s": r.t_s, "metrics": r.metrics, "tuning": r.tuning })),
        "calibration": { "name": s.calibration_name, "job": s.calibration_job },
        "estop": s.estop,
        "ws_clients": s.ws_clients,
        "sim": state.twin.is_some(),
    })))
}

/// `GET /metrics`: Prometheus text format.
pub async fn metrics(State(state): State<Shared>) -> ApiResult<impl IntoResponse> {
    let s = snapshot(&state).await?;
    let runs = state
        .db
        .read(|c| {
            let mut st = c.prepare("SELECT state, COUNT(*) FROM runs GROUP BY state")?;
            st.query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?)))?
                .collect::<rusqlite::Result<Vec<_>>>()
        })
        .await?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# HELP mwr_loop_ticks_total Control ticks handled.\n# TYPE mwr_loop_ticks_total counter"
    );
    let _ = writeln!(out, "mwr_loop_ticks_total {}", s.ticks);
    let _ = writeln!(
        out,
        "# HELP mwr_loop_overruns_total Ticks that ran late.\n# TYPE mwr_loop_overruns_total counter"
    );
    let _ = writeln!(out, "mwr_loop_overruns_total {}", s.overruns);
    let _ = writeln!(
        out,
        "# HELP mwr_loop_jitter_seconds |period - nominal| of control ticks.\n# TYPE mwr_loop_jitter_seconds histogram"
    );
    let mut cum = 0;
    for (b, n) in JITTER_BUCKETS_MS.iter().zip(&s.jitter_buckets) {
        cum += n;
        let _ = writeln!(out, "mwr_loop_jitter_seconds_bucket{{le=\"{}\"}} {cum}", b / 1e3);
    }
    let _ = writeln!(out, "mwr_loop_jitter_seconds_bucket{{le=\"+Inf\"}} {}", s.ticks.saturating_sub(1));
    let _ = writeln!(out, "mwr_loop_jitter_seconds_count {}", s.ticks.saturating_sub(1));
    let p = summarize(&s.periods_ms, s.period_nominal_ms);
    let _ = writeln!(
        out,
        "# HELP mwr_loop_period_seconds Control period quantiles over the last 4000 ticks.\n# TYPE mwr_loop_period_seconds summary"
    );
    for (q, v) in [("0.5", p.p50), ("0.99", p.p99), ("1", p.max)] {
        let _ = writeln!(out, "mwr_loop_period_seconds{{quantile=\"{q}\"}} {}", v / 1e3);
    }
    for (name, help, v) in [
        ("mwr_link_frames_ok_total", "Frames decoded from the robot.", s.frames_ok),
        ("mwr_link_frames_bad_total", "Frames rejected (CRC, COBS, oversize, unknown).", s.frames_bad),
        ("mwr_link_bytes_in_total", "Bytes read from the serial port.", s.bytes_in),
        ("mwr_link_bytes_out_total", "Bytes written to the serial port.", s.bytes_out),
        ("mwr_link_reconnects_total", "Robot sessions re-established.", s.reconnects),
        ("mwr_link_samples_lost_total", "Samples missing from the sequence.", s.samples_lost),
    ] {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}");
    }
    let _ =
        writeln!(out, "# HELP mwr_link_ready 1 when the robot link is ready.\n# TYPE mwr_link_ready gauge");
    let _ = writeln!(out, "mwr_link_ready {}", (s.link_state.name() == "ready") as u8);
    let _ = writeln!(
        out,
        "# HELP mwr_ws_clients WebSocket subscribers.\n# TYPE mwr_ws_clients gauge\nmwr_ws_clients {}",
        s.ws_clients
    );
    let _ = writeln!(
        out,
        "# HELP mwr_estop 1 while the e-stop is latched.\n# TYPE mwr_estop gauge\nmwr_estop {}",
        s.estop as u8
    );
    let _ = writeln!(out, "# HELP mwr_runs Runs stored, by state.\n# TYPE mwr_runs gauge");
    for (st, n) in runs {
        let _ = writeln!(out, "mwr_runs{{state=\"{st}\"}} {n}");
    }
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out))
}
