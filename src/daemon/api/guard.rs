//! Cross-origin protection that holds without a token.
//!
//! A web page the operator has open can send requests to the daemon on
//! loopback. Three checks stop it from driving the robot:
//!
//! 1. **Host**: the `Host` header must name this daemon — its bound
//!    address, `localhost` (on a loopback or any-address bind), any IP
//!    literal (on an any-address bind), or a name given with
//!    `--allow-host`. A page that rebinds its own DNS name to 127.0.0.1
//!    sends its own name, and gets 421.
//! 2. **Origin**: a request that says where it comes from must come from
//!    the daemon's own origin (`http://<Host>`) or one given with
//!    `--allow-origin`; otherwise 403. Scripts and curl send no `Origin`.
//! 3. **Content-Type** (checked by the body extractors, [`content_type`]):
//!    every request with a body must carry `application/json` (415
//!    otherwise). A page may send a form or `text/plain` across origins
//!    without asking (a CORS "simple request"); `application/json` makes the
//!    browser ask first (a preflight), and the daemon never says yes.

use std::net::SocketAddr;

use axum::http::{HeaderMap, Method, StatusCode, header};

use super::error::ApiError;
use crate::access::Access;
pub use crate::access::Allowed;

/// The checks, for the daemon bound at `bind` (the rules: [`crate::access`]).
#[derive(Debug, Clone)]
pub struct Guard(Access);

impl Guard {
    /// A guard for a daemon bound at `bind`.
    pub fn new(bind: SocketAddr, allowed: Allowed) -> Self {
        Self(Access::new(bind, allowed))
    }

    /// Checks one request; `Err` is the response to send instead.
    pub fn check(&self, headers: &HeaderMap) -> Result<(), ApiError> {
        let host = headers.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("");
        if !self.0.host_ok(host) {
            return Err(ApiError(
                StatusCode::MISDIRECTED_REQUEST,
                format!(
                    "Host `{host}` is not this daemon ({}); use its address or localhost, or start it with --allow-host",
                    self.0.bind()
                ),
            ));
        }
        if let Some(origin) = headers.get(header::ORIGIN) {
            let origin = origin.to_str().unwrap_or("");
            if !self.0.same_origin(origin, host) {
                return Err(ApiError(
                    StatusCode::FORBIDDEN,
                    format!(
                        "requests from origin `{origin}` are refused; start the daemon with --allow-origin to allow it"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Refuses a body that is not declared `application/json` (415).
pub fn content_type(method: &Method, headers: &HeaderMap) -> Result<(), ApiError> {
    let ctype = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    let media = ctype.split(';').next().unwrap_or("").trim();
    if media.eq_ignore_ascii_case("application/json") {
        return Ok(());
    }
    let got = if ctype.is_empty() { "none".to_string() } else { format!("`{ctype}`") };
    Err(ApiError(
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        format!(
            "{method} needs `Content-Type: application/json` (got {got}); send `{{}}` when there is nothing to say"
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(bind: &str) -> Guard {
        Guard::new(bind.parse().unwrap(), Allowed { hosts: vec!["Robot.local".into()], origins: vec![] })
    }

    #[test]
    fn origins_and_content_types() {
        let l = g("127.0.0.1:8080");
        let mut h = HeaderMap::new();
        h.insert(header::HOST, "127.0.0.1:8080".parse().unwrap());
        assert!(l.check(&h).is_ok());
        h.insert(header::ORIGIN, "http://127.0.0.1:8080".parse().unwrap());
        assert!(l.check(&h).is_ok(), "same origin");
        h.insert(header::ORIGIN, "http://evil.example".parse().unwrap());
        assert_eq!(l.check(&h).unwrap_err().0, StatusCode::FORBIDDEN);
        h.remove(header::ORIGIN);
        h.insert(header::CONTENT_TYPE, "text/plain".parse().unwrap());
        assert_eq!(content_type(&Method::POST, &h).unwrap_err().0, StatusCode::UNSUPPORTED_MEDIA_TYPE);
        h.insert(header::CONTENT_TYPE, "application/json; charset=utf-8".parse().unwrap());
        assert!(content_type(&Method::POST, &h).is_ok());
        h.remove(header::CONTENT_TYPE);
        assert_eq!(content_type(&Method::PUT, &h).unwrap_err().0, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    }
}
