//! VDA 5050, version 2.0.0: the vehicle's side of the interface between a
//! fleet's master control and mwr, sans-IO. The daemon's `fleet` module
//! carries it over MQTT; everything here is plain data and decisions, so it
//! is tested without a broker.
//!
//! - [`messages`]: the messages, field for field as the standard's JSON
//!   schemas name them.
//! - [`frame`]: the one place metres and radians of the fleet's map become
//!   mwr's millimetres and degrees, and back.
//! - [`nurbs`]: an edge's NURBS trajectory, sampled into the polyline a run drives.
//! - [`legs`]: an edge as the runs that drive it.
//! - `check`: an order's graph and fields checked, an instant action's parameters read.
//! - [`order`]: an order's graph checked and cut into legs, one run per
//!   edge; updates, cancel, pause and the instant actions.
//! - [`report`]: `state`, `visualization` and the `factsheet`.
//! - [`clock`]: the header's ISO 8601 timestamps.
//!
//! Version 2.0.0, not 2.1: it is the version master controls speak, and
//! the one `vda-5050-lib` (the master controller the tests drive mwr with)
//! implements.

mod check;
pub mod clock;
pub mod frame;
pub mod legs;
pub mod messages;
pub mod nurbs;
pub mod order;
pub mod report;

/// The protocol version mwr implements (the header's `version`).
pub const VERSION: &str = "2.0.0";
/// The topic level of the major version.
pub const MAJOR: &str = "v2";
/// The standard's suggested interface name (the first topic level).
pub const INTERFACE: &str = "uagv";

/// Who a vehicle is on the broker: its manufacturer and serial number,
/// the third and fourth topic levels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// The first topic level (`uagv`).
    pub interface: String,
    /// The manufacturer.
    pub manufacturer: String,
    /// The serial number.
    pub serial: String,
}

/// Why an identity cannot be used in a topic.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{field} {value:?} cannot be a topic level: 1 to 64 characters, none of `/`, `+`, `#` or a control character"
)]
pub struct BadIdentity {
    /// Which field.
    pub field: &'static str,
    /// What it was.
    pub value: String,
}

impl Identity {
    /// An identity whose parts are each a valid topic level.
    pub fn new(interface: &str, manufacturer: &str, serial: &str) -> Result<Self, BadIdentity> {
        for (field, value) in [("interface", interface), ("manufacturer", manufacturer), ("serial", serial)] {
            let ok = !value.is_empty()
                && value.chars().count() <= 64
                && !value.chars().any(|c| matches!(c, '/' | '+' | '#') || c.is_control());
            if !ok {
                return Err(BadIdentity { field, value: value.to_string() });
            }
        }
        Ok(Self { interface: interface.into(), manufacturer: manufacturer.into(), serial: serial.into() })
    }

    /// The default serial number for a robot named `name`: its name with
    /// every run of characters a topic level should avoid made one `-`.
    pub fn serial_from_name(name: &str) -> String {
        let mut out = String::new();
        for c in name.chars() {
            if c.is_ascii_alphanumeric() || c == '_' || c == '.' {
                out.push(c);
            } else if !out.ends_with('-') {
                out.push('-');
            }
        }
        let s = out.trim_matches('-');
        if s.is_empty() { "mwr".into() } else { s.chars().take(64).collect() }
    }

    /// The topic of `sub` (`order`, `state`, …) for this vehicle.
    pub fn topic(&self, sub: &str) -> String {
        format!("{}/{MAJOR}/{}/{}/{sub}", self.interface, self.manufacturer, self.serial)
    }

    /// `uagv/v2/ACME/robot-1`, for messages.
    pub fn shown(&self) -> String {
        format!("{}/{MAJOR}/{}/{}", self.interface, self.manufacturer, self.serial)
    }
}

#[cfg(test)]
mod order_tests;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_follow_the_standards_levels() {
        let id = Identity::new("uagv", "ACME", "mwr-01").unwrap();
        assert_eq!(id.topic("state"), "uagv/v2/ACME/mwr-01/state");
        assert_eq!(id.shown(), "uagv/v2/ACME/mwr-01");
    }

    #[test]
    fn a_level_with_a_wildcard_or_slash_is_refused_by_name() {
        let e = Identity::new("uagv", "AC/ME", "1").unwrap_err();
        assert_eq!(e.field, "manufacturer");
        assert!(Identity::new("uagv", "ACME", "a+b").is_err());
        assert!(Identity::new("uagv", "ACME", "").is_err());
    }

    #[test]
    fn the_default_serial_is_the_robots_name_made_a_topic_level() {
        assert_eq!(Identity::serial_from_name("paper robot"), "paper-robot");
        assert_eq!(Identity::serial_from_name("  #1 / left  "), "1-left");
        assert_eq!(Identity::serial_from_name("///"), "mwr");
    }
}
