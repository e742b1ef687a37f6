//! The bearer token: with one configured, mutating requests and the
//! WebSocket need `Authorization: Bearer <token>` (the WebSocket may pass
//! `?token=` instead, because browsers cannot set headers on it).

use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::{ApiError, Shared};

/// The middleware.
pub async fn auth(State(state): State<Shared>, headers: HeaderMap, req: Request, next: Next) -> Response {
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
