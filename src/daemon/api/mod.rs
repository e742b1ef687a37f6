//! The HTTP and WebSocket API (axum). Units are in field names; headings
//! are degrees **counter-clockwise** (0 = facing world +y).
//!
//! Every handler is thin: validate, then ask the control loop or the
//! storage thread, never touching the robot itself.

mod assets;
mod calibration;
mod docs;
mod paths;
mod robot;
mod runs;
mod status;
mod ws;

use std::sync::Arc;

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderMap, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::de::DeserializeOwned;
use tokio::sync::RwLock;

use super::RunDefaults;
use super::control::LoopHandle;
use super::storage::{Db, StorageError};
use crate::sim::PtyTwin;

/// Largest request body.
pub const BODY_LIMIT: usize = 1 << 20;

/// Shared by every handler.
pub struct AppState {
    /// The control loop.
    pub control: LoopHandle,
    /// Storage.
    pub db: Db,
    /// The embedded twin, when no serial port was given.
    pub twin: Option<Arc<PtyTwin>>,
    /// Bearer token required for mutating requests, if set.
    pub token: Option<String>,
    /// Defaults for new runs (`/api/config`).
    pub defaults: RwLock<RunDefaults>,
    /// Velocity limit of the active linearizer, mm/s.
    pub v_max_mm_s: RwLock<f64>,
}

/// Shared state as handlers receive it.
pub type Shared = Arc<AppState>;

/// An error as the API reports it: a status and a sentence naming the problem.
#[derive(Debug)]
pub struct ApiError(pub StatusCode, pub String);

impl ApiError {
    /// 400.
    pub fn bad(msg: impl Into<String>) -> Self {
        Self(StatusCode::BAD_REQUEST, msg.into())
    }
    /// 422: well-formed but invalid.
    pub fn invalid(msg: impl Into<String>) -> Self {
        Self(StatusCode::UNPROCESSABLE_ENTITY, msg.into())
    }
    /// 404.
    pub fn not_found(what: impl Into<String>) -> Self {
        Self(StatusCode::NOT_FOUND, what.into())
    }
    /// 409.
    pub fn conflict(msg: impl Into<String>) -> Self {
        Self(StatusCode::CONFLICT, msg.into())
    }
    /// 503: the loop or storage is gone.
    pub fn unavailable() -> Self {
        Self(StatusCode::SERVICE_UNAVAILABLE, "the daemon is shutting down".into())
    }
}

impl From<StorageError> for ApiError {
    fn from(e: StorageError) -> Self {
        Self(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, axum::Json(serde_json::json!({ "error": self.1 }))).into_response()
    }
}

/// Result of a handler.
pub type ApiResult<T> = Result<T, ApiError>;

/// Parses a JSON body: 400 for malformed JSON, 422 naming the field for
/// well-formed JSON of the wrong shape.
pub fn parse_json<T: DeserializeOwned>(body: &[u8]) -> ApiResult<T> {
    let de = &mut serde_json::Deserializer::from_slice(body);
    match serde_path_to_error::deserialize::<_, T>(de) {
        Ok(v) => Ok(v),
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let at = if path == "." { String::new() } else { format!("field `{path}`: ") };
            if inner.is_syntax() || inner.is_eof() {
                Err(ApiError::bad(format!("malformed JSON: {inner}")))
            } else {
                Err(ApiError::invalid(format!("{at}{inner}")))
            }
        }
    }
}

/// Checks `lo < v ≤ hi` (or `lo ≤ v` when `lo_inclusive`), naming the field.
pub fn check_range(field: &str, v: f64, lo: f64, hi: f64, lo_inclusive: bool) -> ApiResult<f64> {
    let ok = v.is_finite() && v <= hi && if lo_inclusive { v >= lo } else { v > lo };
    if ok {
        Ok(v)
    } else {
        let open = if lo_inclusive { '[' } else { '(' };
        Err(ApiError::invalid(format!("field `{field}` must be a number in {open}{lo}, {hi}], got {v}")))
    }
}

/// With a token configured, mutating requests and the WebSocket need
/// `Authorization: Bearer <token>` (the WebSocket may pass `?token=` instead,
/// because browsers cannot set headers on it).
async fn auth(State(state): State<Shared>, headers: HeaderMap, req: Request, next: Next) -> Response {
    let Some(token) = state.token.as_deref() else { return next.run(req).await };
    let path = req.uri().path();
    let needs = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS) || path == "/api/ws";
    if !needs {
        return next.run(req).await;
    }
    let bearer = headers
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    let query = req.uri().query().and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("token=")));
    let given = bearer.or(if path == "/api/ws" { query } else { None });
    if given.is_some_and(|g| constant_time_eq(g.as_bytes(), token.as_bytes())) {
        next.run(req).await
    } else {
        ApiError(StatusCode::UNAUTHORIZED, "missing or wrong bearer token (Authorization: Bearer …)".into())
            .into_response()
    }
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Every route of the daemon.
pub fn router(state: Shared) -> Router {
    Router::new()
        .route("/api/health", get(status::health))
        .route("/api/status", get(status::status))
        .route("/metrics", get(status::metrics))
        .route("/api/paths", get(paths::list).post(paths::create))
        .route("/api/paths/{id}", get(paths::get_one).delete(paths::delete))
        .route("/api/runs", get(runs::list).post(runs::create))
        .route("/api/runs/{id}", get(runs::get_one))
        .route("/api/runs/{id}/stop", post(runs::stop))
        .route("/api/runs/{id}/telemetry", get(runs::telemetry))
        .route("/api/estop", post(robot::estop))
        .route("/api/estop/clear", post(robot::estop_clear))
        .route("/api/config", get(robot::get_config).put(robot::put_config))
        .route("/api/pose/reset", post(robot::reset_pose))
        .route("/api/calibration", get(calibration::get_active).put(calibration::put_active))
        .route("/api/calibration/run", get(calibration::job).post(calibration::start))
        .route("/api/calibration/stop", post(calibration::stop))
        .route("/api/calibrations", get(calibration::list))
        .route("/api/calibrations/{id}", get(calibration::get_one))
        .route("/api/calibrations/{id}/activate", post(calibration::activate))
        .route("/api/calibrations/{id}/plots/{name}", get(calibration::plot))
        .route("/api/sim/truth", get(robot::sim_truth))
        .route("/api/sim/faults", post(robot::sim_fault))
        .route("/api/sim/faults/clear", post(robot::sim_clear))
        .route("/api/ws", get(ws::upgrade))
        .route("/api/openapi.json", get(docs::openapi))
        .route("/api/docs", get(docs::page))
        .fallback(assets::serve)
        .layer(middleware::from_fn_with_state(state.clone(), auth))
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .with_state(state)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct Body {
        speed_mm_s: f64,
    }

    #[test]
    fn parse_errors_name_the_field() {
        let e = parse_json::<Body>(br#"{"speed_mm_s": "fast"}"#).unwrap_err();
        assert_eq!(e.0, StatusCode::UNPROCESSABLE_ENTITY);
        assert!(e.1.contains("speed_mm_s"), "{}", e.1);
        let e = parse_json::<Body>(br#"{"speed_mm_s": NaN}"#).unwrap_err();
        assert_eq!(e.0, StatusCode::BAD_REQUEST);
        let e = check_range("pos_kp", f64::INFINITY, 0.0, 20.0, false).unwrap_err();
        assert!(e.1.contains("pos_kp"));
    }
}
