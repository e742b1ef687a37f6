//! The bearer token. With one configured, every `/api` route but
//! `/api/health` — reads too — and `/metrics` need
//! `Authorization: Bearer <token>` (the scheme is case-insensitive, RFC 9110
//! §11.1). The WebSockets may pass `?token=` (percent-encoded) instead,
//! because browsers cannot set headers on it. The web UI's static files need
//! nothing. The token is compared in constant time and never logged.

use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::state::Shared;

/// Whether `path` is behind the token.
fn guarded(path: &str) -> bool {
    (path.starts_with("/api/") && path != "/api/health") || path == "/metrics"
}

/// The token a request presents, if any.
fn presented(req: &Request) -> Option<String> {
    let bearer = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(crate::access::bearer)
        .map(str::to_string);
    if bearer.is_some() || !matches!(req.uri().path(), "/api/ws" | "/api/teleop/ws") {
        return bearer;
    }
    crate::access::query_token(req.uri().query()?)
}

/// The middleware.
pub async fn auth(State(state): State<Shared>, req: Request, next: Next) -> Response {
    let Some(token) = state.token.as_deref() else { return next.run(req).await };
    if !guarded(req.uri().path()) {
        return next.run(req).await;
    }
    if presented(&req).is_some_and(|g| crate::access::token_ok(&g, token)) {
        next.run(req).await
    } else {
        ApiError(StatusCode::UNAUTHORIZED, "missing or wrong bearer token (Authorization: Bearer …)".into())
            .into_response()
    }
}

/// The Host and Origin checks ([`super::guard`]) as middleware.
pub async fn guard(State(state): State<Shared>, req: Request, next: Next) -> Response {
    match state.guard.check(req.headers()) {
        Ok(()) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(uri: &str, auth: Option<&str>) -> Request {
        let mut b = Request::builder().uri(uri);
        if let Some(a) = auth {
            b = b.header(header::AUTHORIZATION, a);
        }
        b.body(axum::body::Body::empty()).unwrap()
    }

    #[test]
    fn schemes_and_query_tokens() {
        assert_eq!(presented(&req("/api/runs", Some("bearer s3"))).as_deref(), Some("s3"));
        assert_eq!(presented(&req("/api/runs", Some("BEARER s3"))).as_deref(), Some("s3"));
        assert_eq!(presented(&req("/api/runs", Some("Basic s3"))), None);
        assert_eq!(presented(&req("/api/ws?token=a%2Fb%40c%2Bd%3D", None)).as_deref(), Some("a/b@c+d="));
        assert_eq!(presented(&req("/api/runs?token=x", None)), None, "query tokens only for the WebSocket");
        assert!(
            guarded("/api/status") && guarded("/metrics") && !guarded("/api/health") && !guarded("/app.js")
        );
    }
}
