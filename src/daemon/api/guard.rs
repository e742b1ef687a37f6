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

use std::net::{IpAddr, SocketAddr};

use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::{ApiError, Shared};

/// Who may talk to the daemon, besides itself.
#[derive(Debug, Clone, Default)]
pub struct Allowed {
    /// Extra host names (`robot.local`), matched without their port.
    pub hosts: Vec<String>,
    /// Extra origins (`http://dashboard.lan:3000`), matched exactly.
    pub origins: Vec<String>,
}

/// The checks, for the daemon bound at `bind`.
#[derive(Debug, Clone)]
pub struct Guard {
    bind: SocketAddr,
    allowed: Allowed,
}

impl Guard {
    /// A guard for a daemon bound at `bind`.
    pub fn new(bind: SocketAddr, allowed: Allowed) -> Self {
        let allowed = Allowed {
            hosts: allowed.hosts.iter().map(|h| h.to_ascii_lowercase()).collect(),
            origins: allowed.origins.iter().map(|o| o.trim_end_matches('/').to_ascii_lowercase()).collect(),
        };
        Self { bind, allowed }
    }

    /// Whether `host` (a `Host` header) names this daemon.
    pub fn host_ok(&self, host: &str) -> bool {
        let host = host.to_ascii_lowercase();
        let (name, port) = split_host(&host);
        let port_ok = match port {
            Some(p) => p == self.bind.port(),
            None => self.bind.port() == 80,
        };
        if !port_ok {
            return false;
        }
        let ip = self.bind.ip();
        let literal = name.trim_start_matches('[').trim_end_matches(']').parse::<IpAddr>().ok();
        if literal == Some(ip) || self.allowed.hosts.iter().any(|h| h == name) {
            return true;
        }
        let local_name = name == "localhost" || name.ends_with(".localhost");
        if ip.is_loopback() {
            return local_name || literal.is_some_and(|a| a.is_loopback());
        }
        // Bound to every address: any IP literal names this machine; names
        // (which DNS can rebind) only when allowed.
        ip.is_unspecified() && (literal.is_some() || local_name)
    }

    /// Checks one request; `Err` is the response to send instead.
    pub fn check(&self, headers: &HeaderMap) -> Result<(), ApiError> {
        let host = headers.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("");
        if !self.host_ok(host) {
            return Err(ApiError(
                StatusCode::MISDIRECTED_REQUEST,
                format!(
                    "Host `{host}` is not this daemon ({}); use its address or localhost, or start it with --allow-host",
                    self.bind
                ),
            ));
        }
        if let Some(origin) = headers.get(header::ORIGIN) {
            let origin = origin.to_str().unwrap_or("").trim_end_matches('/').to_ascii_lowercase();
            let own = format!("http://{}", host.to_ascii_lowercase());
            if origin != own && !self.allowed.origins.contains(&origin) {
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

/// `name` and `port` of a `Host` header (`[::1]:8080`, `localhost`, …).
fn split_host(host: &str) -> (&str, Option<u16>) {
    if let Some(rest) = host.strip_prefix('[') {
        return match rest.split_once(']') {
            Some((ip, tail)) => (&host[..ip.len() + 2], tail.strip_prefix(':').and_then(|p| p.parse().ok())),
            None => (host, None),
        };
    }
    match host.rsplit_once(':') {
        Some((name, port)) => match port.parse() {
            Ok(p) => (name, Some(p)),
            Err(_) => (host, Some(0)),
        },
        None => (host, None),
    }
}

/// The middleware.
pub async fn guard(State(state): State<Shared>, req: Request, next: Next) -> Response {
    match state.guard.check(req.headers()) {
        Ok(()) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(bind: &str) -> Guard {
        Guard::new(bind.parse().unwrap(), Allowed { hosts: vec!["Robot.local".into()], origins: vec![] })
    }

    #[test]
    fn hosts() {
        let l = g("127.0.0.1:8080");
        for ok in ["127.0.0.1:8080", "localhost:8080", "LOCALHOST:8080", "[::1]:8080", "robot.local:8080"] {
            assert!(l.host_ok(ok), "{ok}");
        }
        for bad in ["evil.example:8080", "127.0.0.1:9999", "127.0.0.1", "10.0.0.5:8080", "", "localhost:80x"]
        {
            assert!(!l.host_ok(bad), "{bad}");
        }
        let any = g("0.0.0.0:8080");
        assert!(any.host_ok("192.168.1.20:8080") && any.host_ok("localhost:8080"));
        assert!(!any.host_ok("rebind.evil.example:8080"));
        let lan = g("192.168.1.20:80");
        assert!(lan.host_ok("192.168.1.20") && !lan.host_ok("localhost"));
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
