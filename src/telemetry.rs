//! One control tick, declared once: the `/api/ws` message, a run's
//! telemetry row (SQLite, CSV, NDJSON), the Foxglove `/mwr/tick` message
//! and the ticks of a recording are all this struct, with these names.
//!
//! Storage (its SQL columns and named inserts), the downloads (serde, so
//! the CSV header is the field names) and the web UI come from the one
//! declaration below. Adding a field here and a migration in storage is the
//! whole change. It is flat — scalars only, a value that has none now left
//! out — so a CSV cell, a SQL column and a dashboard's plot path
//! (`/mwr/tick.error_mm`) all name a field directly.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Where the link to the robot stands (the supervisor moves it,
/// `supervisor::link`; every tick and the status carry it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LinkPhase {
    /// No port open; the adapter retries with backoff.
    Disconnected,
    /// Port open, `Hello` sent, no acceptable reply yet.
    Handshaking,
    /// Handshake done, samples flowing: jobs may run.
    Ready,
    /// Port open but samples stopped; a sample that arrives starts a new handshake.
    Stale,
    /// The robot speaks another protocol version; nothing is driven.
    Mismatch,
}

impl LinkPhase {
    /// The API name.
    pub const fn name(self) -> &'static str {
        match self {
            LinkPhase::Disconnected => "disconnected",
            LinkPhase::Handshaking => "handshaking",
            LinkPhase::Ready => "ready",
            LinkPhase::Stale => "stale",
            LinkPhase::Mismatch => "mismatch",
        }
    }

    /// Parses the API name.
    pub fn from_name(s: &str) -> Option<Self> {
        [Self::Disconnected, Self::Handshaking, Self::Ready, Self::Stale, Self::Mismatch]
            .into_iter()
            .find(|p| p.name() == s)
    }
}

/// A value of one telemetry column, as storage sees it.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnValue {
    /// No value.
    Null,
    /// A real number.
    Real(f64),
    /// An integer.
    Int(i64),
    /// Text.
    Text(String),
}

/// Conversion between a field and a [`ColumnValue`].
pub trait Column: Sized {
    /// The stored value.
    fn to_value(&self) -> ColumnValue;
    /// Back from storage (`None` when the stored type does not fit).
    fn from_value(v: ColumnValue) -> Option<Self>;
}

impl Column for f64 {
    fn to_value(&self) -> ColumnValue {
        ColumnValue::Real(*self)
    }
    fn from_value(v: ColumnValue) -> Option<Self> {
        match v {
            ColumnValue::Real(x) => Some(x),
            ColumnValue::Int(i) => Some(i as f64),
            _ => None,
        }
    }
}

/// Integers stored as SQL integers.
macro_rules! int_column {
    ($($t:ty),*) => {$(
        impl Column for $t {
            fn to_value(&self) -> ColumnValue {
                ColumnValue::Int(*self as i64)
            }
            fn from_value(v: ColumnValue) -> Option<Self> {
                match v {
                    ColumnValue::Int(i) => <$t>::try_from(i).ok(),
                    _ => None,
                }
            }
        }
    )*};
}

int_column!(i16, i64, u32);

impl Column for bool {
    fn to_value(&self) -> ColumnValue {
        ColumnValue::Int(*self as i64)
    }
    fn from_value(v: ColumnValue) -> Option<Self> {
        match v {
            ColumnValue::Int(i) => Some(i != 0),
            _ => None,
        }
    }
}

impl Column for LinkPhase {
    fn to_value(&self) -> ColumnValue {
        ColumnValue::Text(self.name().to_string())
    }
    fn from_value(v: ColumnValue) -> Option<Self> {
        match v {
            ColumnValue::Text(s) => LinkPhase::from_name(&s),
            _ => None,
        }
    }
}

impl<T: Column> Column for Option<T> {
    fn to_value(&self) -> ColumnValue {
        self.as_ref().map_or(ColumnValue::Null, Column::to_value)
    }
    fn from_value(v: ColumnValue) -> Option<Self> {
        match v {
            ColumnValue::Null => Some(None),
            v => T::from_value(v).map(Some),
        }
    }
}

macro_rules! tick {
    ($($(#[$doc:meta])* $name:ident : $ty:ty),* $(,)?) => {
        /// One control tick: what the robot believed, aimed at and commanded.
        /// The run's fields are there while a run drives.
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct Tick {
            $($(#[$doc])* pub $name: $ty,)*
        }

        impl Tick {
            /// Field names, in declaration order (= the CSV header, the SQL columns).
            pub const COLUMNS: &'static [&'static str] = &[$(stringify!($name)),*];

            /// The values, in [`COLUMNS`](Self::COLUMNS) order.
            pub fn values(&self) -> Vec<ColumnValue> {
                vec![$(Column::to_value(&self.$name)),*]
            }

            /// A tick from values in [`COLUMNS`](Self::COLUMNS) order; `None`
            /// if there are too few or one has the wrong type.
            pub fn from_values(values: Vec<ColumnValue>) -> Option<Self> {
                let mut it = values.into_iter();
                Some(Self { $($name: <$ty as Column>::from_value(it.next()?)?,)* })
            }
        }
    };
}

tick! {
    /// The loop's clock: seconds since the daemon started.
    t_s: f64,
    /// The run being driven.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    run_id: Option<i64>,
    /// Seconds since that run started (the robot's clock).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    run_t_s: Option<f64>,
    /// Estimated position, world x, mm.
    x_mm: f64,
    /// Estimated position, world y, mm.
    y_mm: f64,
    /// Estimated heading, degrees, counter-clockwise, 0 = facing world +y.
    heading_deg: f64,
    /// The run's reference point, world x, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ref_x_mm: Option<f64>,
    /// The run's reference point, world y, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ref_y_mm: Option<f64>,
    /// Cross-track error of the estimated pose from the run's path, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    error_mm: Option<f64>,
    /// The run's heading reference, degrees, counter-clockwise, 0 = facing world +y.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ref_heading_deg: Option<f64>,
    /// Heading error from that reference, degrees, counter-clockwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    heading_error_deg: Option<f64>,
    /// Velocity command of wheel 1 (45° pair velocity), mm/s.
    v1_mm_s: f64,
    /// Velocity command of wheel 2, mm/s.
    v2_mm_s: f64,
    /// Velocity command of wheel 3, mm/s.
    v3_mm_s: f64,
    /// Velocity command of wheel 4, mm/s.
    v4_mm_s: f64,
    /// PWM sent to wheel 1 (sign = direction; 0 after any stop).
    pwm1: i16,
    /// PWM sent to wheel 2.
    pwm2: i16,
    /// PWM sent to wheel 3.
    pwm3: i16,
    /// PWM sent to wheel 4.
    pwm4: i16,
    /// Heading priority is active: the robot only rotates.
    rotating: bool,
    /// Localization is degraded (samples lost on the link).
    degraded: bool,
    /// The e-stop is latched.
    estop: bool,
    /// The link's phase.
    link_state: LinkPhase,
    /// `seq` of the last MCU sample integrated into the pose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sample_seq: Option<u32>,
    /// Teleop: the velocity driven to the robot's right (after its limits), mm/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cmd_vx_mm_s: Option<f64>,
    /// Teleop: the velocity driven forward, mm/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cmd_vy_mm_s: Option<f64>,
    /// Teleop: the turn rate driven, degrees/s, counter-clockwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cmd_omega_deg_s: Option<f64>,
    /// Teleop: the velocity to the robot's right the mice measure (0.1 s), mm/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    meas_vx_mm_s: Option<f64>,
    /// Teleop: the velocity forward the mice measure, mm/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    meas_vy_mm_s: Option<f64>,
    /// Teleop: the turn rate the mice measure, degrees/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    meas_omega_deg_s: Option<f64>,
    /// Teleop: when the last command's lease ends (the deadman), on `t_s`'s clock.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    teleop_lease_until_s: Option<f64>,
    /// The shadow twin's predicted position (`control::model`), world x, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    model_x_mm: Option<f64>,
    /// Its predicted position, world y, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    model_y_mm: Option<f64>,
    /// Its predicted heading, degrees, counter-clockwise, 0 = facing world +y.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    model_heading_deg: Option<f64>,
    /// The model error: its prediction's distance from the estimated pose, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    model_error_mm: Option<f64>,
}

impl Tick {
    /// A tick with no run at `t_s`: the robot at `pose`, nothing commanded,
    /// the link ready.
    pub fn idle(t_s: f64, pose: crate::geometry::Pose) -> Self {
        Tick {
            t_s,
            run_id: None,
            run_t_s: None,
            x_mm: pose.pos.x,
            y_mm: pose.pos.y,
            heading_deg: pose.heading_deg(),
            ref_x_mm: None,
            ref_y_mm: None,
            error_mm: None,
            ref_heading_deg: None,
            heading_error_deg: None,
            v1_mm_s: 0.0,
            v2_mm_s: 0.0,
            v3_mm_s: 0.0,
            v4_mm_s: 0.0,
            pwm1: 0,
            pwm2: 0,
            pwm3: 0,
            pwm4: 0,
            rotating: false,
            degraded: false,
            estop: false,
            link_state: LinkPhase::Ready,
            sample_seq: None,
            cmd_vx_mm_s: None,
            cmd_vy_mm_s: None,
            cmd_omega_deg_s: None,
            meas_vx_mm_s: None,
            meas_vy_mm_s: None,
            meas_omega_deg_s: None,
            teleop_lease_until_s: None,
            model_x_mm: None,
            model_y_mm: None,
            model_heading_deg: None,
            model_error_mm: None,
        }
    }

    /// The four PWM values, wheel 1 first.
    pub fn pwm(&self) -> [i16; 4] {
        [self.pwm1, self.pwm2, self.pwm3, self.pwm4]
    }

    /// The four velocity commands, wheel 1 first, mm/s.
    pub fn v_mm_s(&self) -> [f64; 4] {
        [self.v1_mm_s, self.v2_mm_s, self.v3_mm_s, self.v4_mm_s]
    }

    /// The reference point, mm, while a run drives.
    pub fn reference_mm(&self) -> Option<[f64; 2]> {
        Some([self.ref_x_mm?, self.ref_y_mm?])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tick() -> Tick {
        Tick {
            t_s: 12.25,
            run_id: Some(3),
            run_t_s: Some(1.5),
            x_mm: -2.0,
            y_mm: 3.25,
            heading_deg: 0.5,
            ref_x_mm: Some(-2.5),
            ref_y_mm: Some(3.0),
            error_mm: Some(0.1),
            ref_heading_deg: Some(0.5),
            heading_error_deg: Some(0.0),
            v1_mm_s: 10.0,
            v2_mm_s: -10.0,
            v3_mm_s: -10.0,
            v4_mm_s: 10.0,
            pwm1: 70,
            pwm2: -80,
            pwm3: -81,
            pwm4: 71,
            rotating: false,
            degraded: false,
            estop: false,
            link_state: LinkPhase::Ready,
            sample_seq: Some(812),
            cmd_vx_mm_s: Some(1.0),
            cmd_vy_mm_s: Some(20.0),
            cmd_omega_deg_s: Some(-5.0),
            meas_vx_mm_s: Some(0.5),
            meas_vy_mm_s: Some(19.5),
            meas_omega_deg_s: Some(-4.75),
            teleop_lease_until_s: Some(12.5),
            model_x_mm: Some(-2.1),
            model_y_mm: Some(3.5),
            model_heading_deg: Some(0.75),
            model_error_mm: Some(0.27),
        }
    }

    #[test]
    fn columns_are_the_serde_field_names_in_order() {
        let json = serde_json::to_value(tick()).unwrap();
        let keys: Vec<&str> = json.as_object().unwrap().keys().map(String::as_str).collect();
        let mut columns = Tick::COLUMNS.to_vec();
        let mut sorted = keys.clone();
        sorted.sort_unstable();
        columns.sort_unstable();
        assert_eq!(sorted, columns, "every column is a JSON field and back");
    }

    #[test]
    fn values_round_trip_with_and_without_a_run() {
        let t = tick();
        assert_eq!(Tick::from_values(t.values()), Some(t));
        let idle = Tick { run_id: None, run_t_s: None, ref_x_mm: None, ref_y_mm: None, error_mm: None, ..t };
        assert_eq!(Tick::from_values(idle.values()), Some(idle));
        assert_eq!(Tick::from_values(t.values()[1..].to_vec()), None, "too few values");
        let json = serde_json::to_string(&idle).unwrap();
        assert!(!json.contains("null") && !json.contains("run_id"), "absent, not null: {json}");
        assert_eq!(serde_json::from_str::<Tick>(&json).unwrap(), idle);
    }
}
