//! The per-tick telemetry row of a run, defined once.
//!
//! Storage (its SQL columns and named inserts), the CSV and NDJSON downloads
//! (serde, so the header is the field names) and the web UI's replay (which
//! reads the NDJSON) all come from the one declaration below. Adding a
//! column here and a migration in storage is the whole change.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A value of one telemetry column, as storage sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ColumnValue {
    /// A real number.
    Real(f64),
    /// An integer.
    Int(i64),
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
        }
    }
}

impl Column for i16 {
    fn to_value(&self) -> ColumnValue {
        ColumnValue::Int(*self as i64)
    }
    fn from_value(v: ColumnValue) -> Option<Self> {
        match v {
            ColumnValue::Int(i) => i16::try_from(i).ok(),
            ColumnValue::Real(_) => None,
        }
    }
}

impl Column for bool {
    fn to_value(&self) -> ColumnValue {
        ColumnValue::Int(*self as i64)
    }
    fn from_value(v: ColumnValue) -> Option<Self> {
        match v {
            ColumnValue::Int(i) => Some(i != 0),
            ColumnValue::Real(_) => None,
        }
    }
}

macro_rules! telemetry_row {
    ($($(#[$doc:meta])* $name:ident : $ty:ty),* $(,)?) => {
        /// One control tick of a run: what the robot believed, aimed at and commanded.
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
        #[serde(deny_unknown_fields)]
        pub struct TelemetryRow {
            $($(#[$doc])* pub $name: $ty,)*
        }

        impl TelemetryRow {
            /// Column names, in declaration order (= the CSV header).
            pub const COLUMNS: &'static [&'static str] = &[$(stringify!($name)),*];

            /// The values, in [`COLUMNS`](Self::COLUMNS) order.
            pub fn values(&self) -> Vec<ColumnValue> {
                vec![$(Column::to_value(&self.$name)),*]
            }

            /// A row from values in [`COLUMNS`](Self::COLUMNS) order; `None`
            /// if there are too few or one has the wrong type.
            pub fn from_values(values: &[ColumnValue]) -> Option<Self> {
                let mut it = values.iter().copied();
                Some(Self { $($name: <$ty as Column>::from_value(it.next()?)?,)* })
            }
        }
    };
}

telemetry_row! {
    /// Seconds since the run started (robot clock).
    t_s: f64,
    /// Estimated position, world x, mm.
    x_mm: f64,
    /// Estimated position, world y, mm.
    y_mm: f64,
    /// Estimated heading, degrees, counter-clockwise, 0 = facing world +y.
    heading_deg: f64,
    /// Reference point, world x, mm.
    ref_x_mm: f64,
    /// Reference point, world y, mm.
    ref_y_mm: f64,
    /// Cross-track error of the estimated pose, mm.
    error_mm: f64,
    /// Velocity command of wheel 1 (45° pair velocity), mm/s.
    v1_mm_s: f64,
    /// Velocity command of wheel 2, mm/s.
    v2_mm_s: f64,
    /// Velocity command of wheel 3, mm/s.
    v3_mm_s: f64,
    /// Velocity command of wheel 4, mm/s.
    v4_mm_s: f64,
    /// PWM sent to wheel 1 (sign = direction).
    pwm1: i16,
    /// PWM sent to wheel 2.
    pwm2: i16,
    /// PWM sent to wheel 3.
    pwm3: i16,
    /// PWM sent to wheel 4.
    pwm4: i16,
    /// Localization was degraded (samples lost on the link).
    degraded: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row() -> TelemetryRow {
        TelemetryRow {
            t_s: 1.5,
            x_mm: -2.0,
            y_mm: 3.25,
            heading_deg: 0.5,
            ref_x_mm: -2.5,
            ref_y_mm: 3.0,
            error_mm: 0.1,
            v1_mm_s: 10.0,
            v2_mm_s: -10.0,
            v3_mm_s: -10.0,
            v4_mm_s: 10.0,
            pwm1: 70,
            pwm2: -80,
            pwm3: -81,
            pwm4: 71,
            degraded: false,
        }
    }

    #[test]
    fn columns_are_the_serde_field_names_in_order() {
        let json = serde_json::to_string(&row()).unwrap();
        let keys: Vec<String> = json
            .trim_matches(|c| c == '{' || c == '}')
            .split(',')
            .map(|kv| kv.split(':').next().unwrap().trim_matches('"').to_string())
            .collect();
        assert_eq!(keys, TelemetryRow::COLUMNS);
    }

    #[test]
    fn values_round_trip() {
        let r = row();
        assert_eq!(TelemetryRow::from_values(&r.values()), Some(r));
        assert_eq!(TelemetryRow::from_values(&r.values()[1..]), None, "too few values");
    }
}
