//! Who may talk to the daemon: the `Host`, `Origin` and token rules that
//! the HTTP API ([`crate::daemon::api::guard`], [`crate::daemon::api::auth`])
//! and the Foxglove port ([`crate::dash::front`]) both apply, written once.
//!
//! - **Host** must name this daemon — its bound address, `localhost` (on a
//!   loopback or any-address bind), any IP literal (on an any-address
//!   bind), or a name given with `--allow-host`. A page that rebinds its own
//!   DNS name to 127.0.0.1 sends its own name.
//! - **Origin**: a browser says which page sends the request. The API takes
//!   only its own origin; the Foxglove port takes pages served from this
//!   machine (`http://localhost:…`, `http://127.0.0.1:…` — the web UI, a
//!   local Lichtblick), the Foxglove web app that the daemon's own link
//!   opens, and what `--allow-origin` adds. `Origin: null` (a sandboxed
//!   frame, a `file:` page, a redirect) can be anyone, and is refused.
//! - **Token**: compared in constant time, never logged.

use std::net::{IpAddr, SocketAddr};

/// Who may talk to the daemon, besides itself.
#[derive(Debug, Clone, Default)]
pub struct Allowed {
    /// Extra host names (`robot.local`), matched without their port.
    pub hosts: Vec<String>,
    /// Extra origins (`http://dashboard.lan:3000`), matched exactly.
    pub origins: Vec<String>,
}

/// The Foxglove web app's origin: the daemon's `foxglove_app_url` opens it.
pub const FOXGLOVE_APP_ORIGIN: &str = "https://app.foxglove.dev";

/// The rules for one listening address.
#[derive(Debug, Clone)]
pub struct Access {
    bind: SocketAddr,
    allowed: Allowed,
}

impl Access {
    /// The rules for a server bound at `bind`.
    pub fn new(bind: SocketAddr, allowed: Allowed) -> Self {
        let allowed = Allowed {
            hosts: allowed.hosts.iter().map(|h| h.to_ascii_lowercase()).collect(),
            origins: allowed.origins.iter().map(|o| normal_origin(o)).collect(),
        };
        Self { bind, allowed }
    }

    /// The address the rules are for.
    pub fn bind(&self) -> SocketAddr {
        self.bind
    }

    /// Whether `host` (a `Host` header) names this server.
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

    /// Whether a request from `origin` to `host` is the server's own (or
    /// an allowed) origin: the API's rule.
    pub fn same_origin(&self, origin: &str, host: &str) -> bool {
        let origin = normal_origin(origin);
        origin == format!("http://{}", host.to_ascii_lowercase()) || self.allowed.origins.contains(&origin)
    }

    /// Whether a page of `origin` may read the Foxglove port: one served
    /// from this machine, the Foxglove web app, or an allowed one.
    pub fn dashboard_origin(&self, origin: &str) -> bool {
        let origin = normal_origin(origin);
        if origin == FOXGLOVE_APP_ORIGIN || self.allowed.origins.contains(&origin) {
            return true;
        }
        let Some(rest) = origin.strip_prefix("http://").or_else(|| origin.strip_prefix("https://")) else {
            return false;
        };
        let (name, _) = split_host(rest);
        let literal = name.trim_start_matches('[').trim_end_matches(']').parse::<IpAddr>().ok();
        name == "localhost" || name.ends_with(".localhost") || literal.is_some_and(|a| a.is_loopback())
    }
}

/// An origin as compared: lower case, no trailing slash.
fn normal_origin(o: &str) -> String {
    o.trim().trim_end_matches('/').to_ascii_lowercase()
}

/// Whether `presented` is `token`, in time that does not depend on where
/// they differ.
pub fn token_ok(presented: &str, token: &str) -> bool {
    let (a, b) = (presented.as_bytes(), token.as_bytes());
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The token of an `Authorization` header value (`Bearer <token>`, the
/// scheme case-insensitive, RFC 9110 §11.1).
pub fn bearer(value: &str) -> Option<&str> {
    value.split_once(' ').filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer")).map(|(_, t)| t.trim())
}

/// The `token=` parameter of a query string, percent-decoded: the way a
/// browser's WebSocket, which cannot set headers, presents the token.
pub fn query_token(query: &str) -> Option<String> {
    let raw = query.split('&').find_map(|kv| kv.strip_prefix("token="))?;
    percent_encoding::percent_decode_str(raw).decode_utf8().ok().map(|t| t.into_owned())
}

/// `name` and `port` of a `Host` header (`[::1]:8080`, `localhost`, …); a
/// port that does not parse is port 0, which no server is bound to.
pub fn split_host(host: &str) -> (&str, Option<u16>) {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn a(bind: &str) -> Access {
        Access::new(
            bind.parse().unwrap(),
            Allowed { hosts: vec!["Robot.local".into()], origins: vec!["http://Dash.lan:3000/".into()] },
        )
    }

    #[test]
    fn hosts() {
        let l = a("127.0.0.1:8080");
        for ok in ["127.0.0.1:8080", "localhost:8080", "LOCALHOST:8080", "[::1]:8080", "robot.local:8080"] {
            assert!(l.host_ok(ok), "{ok}");
        }
        for bad in ["evil.example:8080", "127.0.0.1:9999", "127.0.0.1", "10.0.0.5:8080", "", "localhost:80x"]
        {
            assert!(!l.host_ok(bad), "{bad}");
        }
        let any = a("0.0.0.0:8080");
        assert!(any.host_ok("192.168.1.20:8080") && any.host_ok("localhost:8080"));
        assert!(!any.host_ok("rebind.evil.example:8080"));
        let lan = a("192.168.1.20:80");
        assert!(lan.host_ok("192.168.1.20") && !lan.host_ok("localhost"));
    }

    #[test]
    fn origins() {
        let l = a("127.0.0.1:8765");
        assert!(l.same_origin("http://127.0.0.1:8080", "127.0.0.1:8080"));
        assert!(l.same_origin("http://dash.lan:3000", "127.0.0.1:8080"), "allowed");
        assert!(!l.same_origin("http://localhost:3000", "127.0.0.1:8080"));
        for ok in [
            "http://127.0.0.1:8080",
            "http://localhost:5173",
            "http://[::1]:8080",
            "https://app.foxglove.dev",
            "http://dash.lan:3000",
        ] {
            assert!(l.dashboard_origin(ok), "{ok}");
        }
        for bad in ["null", "http://evil.example", "https://app.foxglove.dev.evil.example", "file://", ""] {
            assert!(!l.dashboard_origin(bad), "{bad}");
        }
    }

    #[test]
    fn tokens() {
        assert!(
            token_ok("s3cret", "s3cret") && !token_ok("s3cre", "s3cret") && !token_ok("s3creT", "s3cret")
        );
        assert_eq!(bearer("bearer abc"), Some("abc"));
        assert_eq!(bearer("Basic abc"), None);
        assert_eq!(query_token("a=1&token=a%2Fb%40c").as_deref(), Some("a/b@c"));
        assert_eq!(query_token("a=1"), None);
    }
}
