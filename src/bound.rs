//! One setting's range and the error that names it: the single message
//! style of every refused setting (runs, calibrations, bring-ups, robot
//! descriptions, twins).
//!
//! Why a table of bounds rather than checks inline: the schema attributes
//! are literals that utoipa reads at compile time, so they cannot name a
//! constant; the next best thing is one table that both the check and the
//! schema test read, so a bound changed on one side only fails the test.

/// A number as a person reads it: `1e308`, not three hundred digits.
#[derive(Debug, Clone, Copy)]
pub struct Shown(pub f64);

impl std::fmt::Display for Shown {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if v.is_finite() && v != 0.0 && !(1e-6..1e15).contains(&v.abs()) {
            write!(f, "{v:e}")
        } else {
            write!(f, "{v}")
        }
    }
}

/// The range one setting may take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// The field's name on the wire.
    pub field: &'static str,
    /// Lower end.
    pub lo: f64,
    /// Whether `lo` itself is allowed (`[lo, hi]`) or not (`(lo, hi]`).
    pub lo_inclusive: bool,
    /// Upper end, always allowed.
    pub hi: f64,
}

/// A setting that cannot be used, naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingError {
    /// Outside its bound (or not a finite number).
    #[error("field `{field}` must be a number in {}{lo}, {hi}], got {}", if *lo_inclusive { '[' } else { '(' }, Shown(*got))]
    OutOfRange {
        /// Which field.
        field: &'static str,
        /// The bound's lower end.
        lo: f64,
        /// Whether the lower end is allowed.
        lo_inclusive: bool,
        /// The bound's upper end.
        hi: f64,
        /// What was asked.
        got: f64,
    },
    /// A speed the active calibration cannot give: in range, but not now
    /// (a calibration with a higher limit allows it).
    #[error("field `speed_mm_s` ({speed_mm_s}) exceeds the active calibration's limit of {v_max_mm_s} mm/s")]
    AboveCalibration {
        /// What was asked.
        speed_mm_s: f64,
        /// The active calibration's limit.
        v_max_mm_s: f64,
    },
    /// Each field is in range but together they cannot be used.
    #[error("{0}")]
    Inconsistent(&'static str),
}

impl Bound {
    /// A bound that excludes its lower end.
    pub const fn open(field: &'static str, lo: f64, hi: f64) -> Self {
        Self { field, lo, lo_inclusive: false, hi }
    }

    /// A bound that includes its lower end.
    pub const fn closed(field: &'static str, lo: f64, hi: f64) -> Self {
        Self { field, lo, lo_inclusive: true, hi }
    }

    /// Whether `v` is inside.
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite() && v <= self.hi && if self.lo_inclusive { v >= self.lo } else { v > self.lo }
    }

    /// `v` if it is inside, else the error that names the field and the range.
    pub fn check(&self, v: f64) -> Result<f64, SettingError> {
        if self.contains(v) {
            Ok(v)
        } else {
            Err(SettingError::OutOfRange {
                field: self.field,
                lo: self.lo,
                lo_inclusive: self.lo_inclusive,
                hi: self.hi,
                got: v,
            })
        }
    }
}
