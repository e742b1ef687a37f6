//! Errors as the API reports them — `{"error": "…"}` with the status the
//! OpenAPI document gives — for the handlers' own errors, the extractors'
//! rejections, and (as a safety net) anything else that would leave the
//! server as plain text.

use axum::body::Body;
use axum::extract::Request;
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use crate::control::bounds::SettingError;
use crate::daemon::robot_loop::Gone;
use crate::daemon::storage::StorageError;
use crate::supervisor::Refused;

/// The body of every error response.
#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorBody {
    /// What went wrong, naming the field or resource.
    pub error: String,
}

/// An error: a status and a sentence naming the problem.
#[derive(Debug)]
pub struct ApiError(pub StatusCode, pub String);

impl ApiError {
    /// 500: something that should not happen did (the text says what).
    pub fn internal(msg: impl Into<String>) -> Self {
        ApiError(StatusCode::INTERNAL_SERVER_ERROR, msg.into())
    }

    /// 400: the request is malformed.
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
    /// 409: the request conflicts with the robot's current state.
    pub fn conflict(msg: impl Into<String>) -> Self {
        Self(StatusCode::CONFLICT, msg.into())
    }
    /// 503: the control loop or storage is gone.
    pub fn unavailable() -> Self {
        Self(StatusCode::SERVICE_UNAVAILABLE, "the daemon is shutting down".into())
    }
}

impl From<StorageError> for ApiError {
    fn from(e: StorageError) -> Self {
        match e {
            StorageError::Closed => Self::unavailable(),
            e @ StorageError::Pool(_) => Self(StatusCode::SERVICE_UNAVAILABLE, format!("{e}; try again")),
            e => Self(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
        }
    }
}

impl From<Gone> for ApiError {
    fn from(_: Gone) -> Self {
        Self::unavailable()
    }
}

impl From<Refused> for ApiError {
    fn from(r: Refused) -> Self {
        match r {
            Refused::ShuttingDown => Self::unavailable(),
            Refused::Invalid(why) => Self::invalid(why),
            r => Self::conflict(r.to_string()),
        }
    }
}

impl From<SettingError> for ApiError {
    /// As the supervisor would refuse it: 422 out of bounds, 409 above the
    /// active calibration.
    fn from(e: SettingError) -> Self {
        Refused::from(e).into()
    }
}

impl IntoResponse for ApiError {
    /// A 503 (busy, or shutting down) says when to try again.
    fn into_response(self) -> Response {
        let mut r = (self.0, axum::Json(ErrorBody { error: self.1 })).into_response();
        if self.0 == StatusCode::SERVICE_UNAVAILABLE {
            r.headers_mut().insert(header::RETRY_AFTER, header::HeaderValue::from_static("1"));
        }
        r
    }
}

/// Result of a handler.
pub type ApiResult<T> = Result<T, ApiError>;

/// Error responses that are not JSON (axum's own: 405, a body over the
/// limit, …) are rewritten as `{"error": …}`, keeping status and headers.
pub async fn json_errors(req: Request, next: Next) -> Response {
    if let Some(len) = declared_length(&req)
        && len > super::limits::BODY_LIMIT as u64
    {
        return too_large(req, len).await;
    }
    let what = format!("{} {}", req.method(), req.uri().path());
    let res = next.run(req).await;
    let status = res.status();
    let is_json = res
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if status.as_u16() < 400 || is_json {
        return res;
    }
    let (mut parts, body) = res.into_parts();
    let text = axum::body::to_bytes(body, 64 * 1024).await.unwrap_or_default();
    let text = String::from_utf8_lossy(&text).trim().to_string();
    let error = match (status, text.is_empty()) {
        (StatusCode::METHOD_NOT_ALLOWED, _) => format!("{what}: method not allowed for this path"),
        (_, true) => format!("{what}: {}", status.canonical_reason().unwrap_or("error")),
        (_, false) => text,
    };
    let body = serde_json::to_vec(&ErrorBody { error }).unwrap_or_default();
    parts.headers.insert(header::CONTENT_TYPE, header::HeaderValue::from_static("application/json"));
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(parts, Body::from(body))
}

/// The declared `Content-Length`, if any.
fn declared_length(req: &Request) -> Option<u64> {
    req.headers().get(header::CONTENT_LENGTH)?.to_str().ok()?.parse().ok()
}

/// Bodies over the limit but under this are read to their end before the
/// 413 goes out; beyond it the connection is simply closed.
const DRAIN_AT_MOST: u64 = 64 << 20;
/// How long a refused body may take to arrive.
const DRAIN_FOR: std::time::Duration = std::time::Duration::from_secs(10);

/// A JSON 413 for a body declared larger than the limit — after reading
/// (and dropping) the body, so that the client, still writing it, reads
/// the answer instead of a connection reset (RFC 9112 §9.6's lingering
/// close). The connection is closed after it.
async fn too_large(req: Request, len: u64) -> Response {
    use futures_util::StreamExt;
    if len <= DRAIN_AT_MOST {
        let mut body = req.into_body().into_data_stream();
        let drain = async { while let Some(Ok(_)) = body.next().await {} };
        let _ = tokio::time::timeout(DRAIN_FOR, drain).await;
    }
    let msg =
        format!("request body too large: {len} bytes declared, at most {} bytes", super::limits::BODY_LIMIT);
    let mut res = ApiError(StatusCode::PAYLOAD_TOO_LARGE, msg).into_response();
    res.headers_mut().insert(header::CONNECTION, header::HeaderValue::from_static("close"));
    res
}
