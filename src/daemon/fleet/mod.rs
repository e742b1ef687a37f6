//! `mwr serve --mqtt`: the robot as a VDA 5050 vehicle on a fleet's MQTT
//! broker. The protocol's decisions are [`crate::vda`]'s (sans-IO); here
//! are its I/O: the broker link ([`link`]) and the task that turns orders
//! into runs and the robot's state into messages ([`driver`]).
//!
//! Safety stays local: the 15 ms loop never waits on the broker. A broken
//! link only stops messages; the order in hand is driven to the end of its
//! base, as the standard asks, and the link reconnects with backoff and
//! says `ONLINE` again.

pub mod driver;
pub mod link;

use std::sync::Mutex;

use serde::Serialize;
use utoipa::ToSchema;

use crate::vda::Identity;
use crate::vda::frame::MapFrame;
use crate::vda::report::BatteryRange;

/// What `--mqtt` and the `--vda-*` options configure.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetConfig {
    /// The broker, `mqtt://HOST:PORT`.
    pub broker: Broker,
    /// The vehicle's topic levels.
    pub identity: Identity,
    /// Where the world sits in the fleet's map.
    pub frame: MapFrame,
    /// `state` at least this often, s (and on every event).
    pub state_interval_s: f64,
    /// `visualization` this often, s.
    pub visualization_interval_s: f64,
    /// The battery's empty and full voltages.
    pub battery: BatteryRange,
}

/// A broker's address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Broker {
    /// Host name or address.
    pub host: String,
    /// TCP port.
    pub port: u16,
    /// User name and password, from `mqtt://USER:PASSWORD@HOST:PORT`.
    pub credentials: Option<Credentials>,
}

/// A broker's user name and password; the password is never shown.
#[derive(Clone, PartialEq, Eq)]
pub struct Credentials {
    /// The user name.
    pub user: String,
    /// The password.
    pub password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:***", self.user)
    }
}

impl std::fmt::Display for Broker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "mqtt://{}:{}", self.host, self.port)
    }
}

impl Broker {
    /// `mqtt://HOST:PORT` (or `tcp://`; the port defaults to 1883).
    pub fn parse(url: &str) -> Result<Self, String> {
        let rest = url.strip_prefix("mqtt://").or_else(|| url.strip_prefix("tcp://")).ok_or_else(|| {
            format!("--mqtt {url:?}: give the broker as mqtt://HOST:PORT (TLS is not supported)")
        })?;
        let rest = rest.trim_end_matches('/');
        // `USER:PASSWORD@` first; errors show the address without the password.
        let (credentials, rest) = match rest.rsplit_once('@') {
            Some((user, rest)) => {
                let (user, password) = user.split_once(':').unwrap_or((user, ""));
                (Some(Credentials { user: user.into(), password: password.into() }), rest)
            }
            None => (None, rest),
        };
        let url = match &credentials {
            Some(c) => format!("mqtt://{}:***@{rest}", c.user),
            None => url.to_string(),
        };
        let port_of = |p: &str| {
            p.parse::<u16>().map_err(|_| format!("--mqtt {url:?}: the port {p:?} is not a port number"))
        };
        let (host, port) = if let Some(v6) = rest.strip_prefix('[') {
            let (h, tail) = v6.split_once(']').ok_or_else(|| format!("--mqtt {url:?}: an unclosed `[`"))?;
            (h.to_string(), if tail.is_empty() { 1883 } else { port_of(tail.trim_start_matches(':'))? })
        } else {
            match rest.rsplit_once(':') {
                Some((h, p)) => (h.to_string(), port_of(p)?),
                None => (rest.to_string(), 1883),
            }
        };
        if host.is_empty() || host.contains('/') {
            return Err(format!("--mqtt {url:?}: no host; give the broker as mqtt://HOST:PORT"));
        }
        Ok(Self { host, port, credentials })
    }
}

/// The link as the API shows it (`GET /api/fleet`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, ToSchema)]
pub struct FleetStatus {
    /// `off` (no `--mqtt`), `connecting`, `online` or `offline` (the
    /// broker went away; reconnecting).
    pub state: &'static str,
    /// The broker, `mqtt://HOST:PORT`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub broker: Option<String>,
    /// The vehicle's topics, `uagv/v2/MANUFACTURER/SERIAL`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub topic: Option<String>,
    /// The last link error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
    /// Connections made (the first and every reconnect).
    pub connects: u64,
    /// Messages received.
    pub messages_in: u64,
    /// Messages handed to the link: sent, or queued while the broker is away.
    pub messages_out: u64,
    /// Messages dropped because the link's queue was full (the broker away).
    pub messages_dropped: u64,
    /// The fleet order being driven; REST runs are refused meanwhile.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub order_id: Option<String>,
    /// The fleet's map the robot is placed in.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_id: Option<String>,
}

/// What the API and the fleet tasks share.
#[derive(Debug, Default)]
pub struct Door {
    status: Mutex<FleetStatus>,
}

impl Door {
    /// A door for a daemon without `--mqtt`.
    pub fn off() -> Self {
        Self { status: Mutex::new(FleetStatus { state: "off", ..FleetStatus::default() }) }
    }

    /// The link now.
    pub fn status(&self) -> FleetStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Changes the status.
    pub fn update(&self, f: impl FnOnce(&mut FleetStatus)) {
        if let Ok(mut s) = self.status.lock() {
            f(&mut s);
        }
    }

    /// Why a REST job may not start: a fleet order is being driven.
    pub fn busy(&self) -> Option<String> {
        let s = self.status();
        s.order_id.map(|id| {
            format!(
                "VDA 5050 order {id:?} from the fleet ({}) is being driven; cancel it there (cancelOrder) first",
                s.topic.unwrap_or_default()
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_broker_is_mqtt_host_port() {
        assert_eq!(
            Broker::parse("mqtt://127.0.0.1:1884").unwrap(),
            Broker { host: "127.0.0.1".into(), port: 1884, credentials: None }
        );
        let b = Broker::parse("mqtt://robot7:s3cret@broker.lan:1883").unwrap();
        assert_eq!(b.credentials, Some(Credentials { user: "robot7".into(), password: "s3cret".into() }));
        assert_eq!(b.host, "broker.lan");
        assert!(!b.to_string().contains("s3cret") && !format!("{b:?}").contains("s3cret"), "{b} {b:?}");
        let e = Broker::parse("mqtt://robot7:s3cret@broker.lan:x").unwrap_err();
        assert!(!e.contains("s3cret") && e.contains("robot7:***@"), "{e}");
        assert_eq!(Broker::parse("mqtt://broker.lan").unwrap().port, 1883);
        assert_eq!(Broker::parse("tcp://[::1]:1883").unwrap().host, "::1");
        assert!(Broker::parse("mqtts://x:8883").unwrap_err().contains("mqtt://HOST:PORT"));
        assert!(Broker::parse("mqtt://x:port").unwrap_err().contains("not a port"));
        assert!(Broker::parse("mqtt://").is_err());
    }
}
