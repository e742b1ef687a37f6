//! The calibration file: versioned JSON the daemon loads (`--calibration`,
//! `PUT /api/calibration`).
//!
//! ```json
//! { "version": 2, "name": "...", "v_max_mm_s": 37.0,
//!   "actuations": { "W1W4_F": { "coeffs": [c3, c2, c1, c0], "dead_zone_pwm": 45,
//!                               "r2": 0.999, "rmse_pwm": 0.8 }, ... },
//!   "steps": [ raw step data ] }
//! ```
//! with PWM = c3·v³ + c2·v² + c1·v + c0, v in mm/s. Version 2 adds the
//! single-wheel steps (a step's `wheel`); version 1 files read as before.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::step::StepRecord;
use crate::control::linearizer::{ActuationCurve, Cubic, Linearizer};
use crate::robot::Actuation;

/// Largest dip of a fitted PWM(v), in PWM, a calibration may have.
pub const MAX_DROP_PWM: f64 = 2.0;

/// How far a fit may stray outside 0..255 at the ends of its range, PWM.
pub const FIT_OVERSHOOT_PWM: f64 = 10.0;

pub use crate::robot::V_MAX_LIMIT_MM_S;

/// The version this build writes; it reads this one and every earlier one.
pub const CALIBRATION_VERSION: u32 = 2;

/// One actuation's entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ActuationFit {
    /// `[c3, c2, c1, c0]`.
    #[schema(min_items = 4, max_items = 4)]
    pub coeffs: [f64; 4],
    /// First PWM that moves, 1..254.
    #[schema(minimum = 1, maximum = 254)]
    pub dead_zone_pwm: u8,
    /// Coefficient of determination of the fit (absent in hand-written files).
    #[serde(default)]
    pub r2: Option<f64>,
    /// RMS residual, PWM.
    #[serde(default)]
    pub rmse_pwm: Option<f64>,
    /// Moving steps used.
    #[serde(default)]
    #[schema(maximum = 1000000)]
    pub points: usize,
    /// Steps left out as outliers, by PWM.
    #[serde(default)]
    #[schema(schema_with = pwm_list)]
    pub outlier_pwms: Vec<u8>,
}

/// The four actuations' entries, keyed by the paper's names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Actuations {
    /// Wheels 1 and 4 forward.
    #[serde(rename = "W1W4_F")]
    pub w1w4_f: ActuationFit,
    /// Wheels 1 and 4 backward.
    #[serde(rename = "W1W4_B")]
    pub w1w4_b: ActuationFit,
    /// Wheels 2 and 3 forward.
    #[serde(rename = "W2W3_F")]
    pub w2w3_f: ActuationFit,
    /// Wheels 2 and 3 backward.
    #[serde(rename = "W2W3_B")]
    pub w2w3_b: ActuationFit,
}

impl Actuations {
    /// Built from one entry per actuation, in [`Actuation::ALL`] order.
    pub fn from_fn(mut f: impl FnMut(Actuation) -> ActuationFit) -> Self {
        Self {
            w1w4_f: f(Actuation::W1W4F),
            w1w4_b: f(Actuation::W1W4B),
            w2w3_f: f(Actuation::W2W3F),
            w2w3_b: f(Actuation::W2W3B),
        }
    }

    /// One actuation's entry.
    pub fn get(&self, a: Actuation) -> &ActuationFit {
        match a {
            Actuation::W1W4F => &self.w1w4_f,
            Actuation::W1W4B => &self.w1w4_b,
            Actuation::W2W3F => &self.w2w3_f,
            Actuation::W2W3B => &self.w2w3_b,
        }
    }

    /// One actuation's entry, mutable.
    pub fn get_mut(&mut self, a: Actuation) -> &mut ActuationFit {
        match a {
            Actuation::W1W4F => &mut self.w1w4_f,
            Actuation::W1W4B => &mut self.w1w4_b,
            Actuation::W2W3F => &mut self.w2w3_f,
            Actuation::W2W3B => &mut self.w2w3_b,
        }
    }
}

/// A calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Format version: [`CALIBRATION_VERSION`] when written; 1 (before
    /// single-wheel steps) still reads.
    #[schema(minimum = 1, maximum = 2)]
    pub version: u32,
    /// A label for people ("twin seed 1", "lab floor 2026-12-13").
    #[serde(default)]
    pub name: String,
    /// Velocity limit, mm/s.
    #[schema(exclusive_minimum = 0.0, maximum = 500.0)]
    pub v_max_mm_s: f64,
    /// Per actuation, keyed `W1W4_F`, `W1W4_B`, `W2W3_F`, `W2W3_B`.
    pub actuations: Actuations,
    /// The raw steps (may be empty in hand-written files).
    #[serde(default)]
    pub steps: Vec<StepRecord>,
    /// False when the procedure was stopped before the end.
    #[serde(default = "yes")]
    pub complete: bool,
    /// The battery voltage the steps were measured at (their mean), mV;
    /// the linearizer scales its commands by this over the voltage now
    /// (`docs/method.md` §3). Absent: no compensation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1000.0, maximum = 60000.0)]
    pub battery_mv: Option<f64>,
    /// What `mwr tune` found on the twin fitted from these steps, the
    /// latest per controller: gains tuned for this calibration stay with it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tunes: Vec<super::tunes::TuneResult>,
}

/// The schema of a list of PWM values (0..=255).
fn pwm_list() -> utoipa::openapi::schema::Array {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
    ArrayBuilder::new()
        .items(ObjectBuilder::new().schema_type(Type::Integer).minimum(Some(0)).maximum(Some(255)))
        .description(Some("Steps left out as outliers, by PWM."))
        .build()
}

fn yes() -> bool {
    true
}

/// Why a calibration file was refused.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// Not JSON of this shape.
    #[error("not a calibration file: {0}")]
    Parse(#[from] serde_json::Error),
    /// Another version.
    #[error(
        "calibration version {0} is not supported (this build reads versions 1 to {CALIBRATION_VERSION})"
    )]
    Version(u32),
    /// A value is unusable.
    #[error("{0}")]
    Invalid(String),
}

impl CalibrationFile {
    /// The paper's coefficients (eqs. 9–12) as a calibration.
    pub fn paper() -> Self {
        Self::from_linearizer("paper eqs. 9-12", &Linearizer::paper())
    }

    /// A file holding `lin`'s curves, without step data.
    pub fn from_linearizer(name: &str, lin: &Linearizer) -> Self {
        let actuations = Actuations::from_fn(|a| {
            let c = lin.curve(a);
            ActuationFit {
                coeffs: c.cubic.coeffs,
                dead_zone_pwm: c.dead_zone_pwm,
                r2: None,
                rmse_pwm: None,
                points: 0,
                outlier_pwms: Vec::new(),
            }
        });
        Self {
            version: CALIBRATION_VERSION,
            name: name.to_string(),
            v_max_mm_s: lin.v_max_mm_s(),
            actuations,
            steps: Vec::new(),
            complete: true,
            battery_mv: lin.battery_ref_mv(),
            tunes: Vec::new(),
        }
    }

    /// Keeps `tune` as this calibration's tune of its controller (the
    /// latest replaces an earlier one).
    pub fn keep_tune(&mut self, tune: super::tunes::TuneResult) {
        self.tunes.retain(|t| t.controller != tune.controller);
        self.tunes.push(tune);
    }

    /// JSON for people: the summary indented, each raw step on one line
    /// (indenting the traces would make the file ten times larger).
    pub fn to_json_pretty(&self) -> String {
        let head = CalibrationFile { steps: Vec::new(), ..self.clone() };
        let mut text = serde_json::to_string_pretty(&head).unwrap_or_default();
        let steps: Vec<String> = self.steps.iter().filter_map(|s| serde_json::to_string(s).ok()).collect();
        let list = if steps.is_empty() {
            "[]".to_string()
        } else {
            format!("[\n    {}\n  ]", steps.join(",\n    "))
        };
        text = text.replacen("\"steps\": []", &format!("\"steps\": {list}"), 1);
        text
    }

    /// Parses and validates.
    pub fn from_json(text: &str) -> Result<Self, CalibrationError> {
        let f: CalibrationFile = serde_json::from_str(text)?;
        f.linearizer()?;
        Ok(f)
    }

    /// The linearizer this file describes, after checking it.
    pub fn linearizer(&self) -> Result<Linearizer, CalibrationError> {
        if !(1..=CALIBRATION_VERSION).contains(&self.version) {
            return Err(CalibrationError::Version(self.version));
        }
        let v_max = self.v_max_mm_s;
        if !(v_max.is_finite() && v_max > 0.0 && v_max <= V_MAX_LIMIT_MM_S) {
            return Err(CalibrationError::Invalid(format!(
                "v_max_mm_s must be in (0, {V_MAX_LIMIT_MM_S}] mm/s, got {v_max}"
            )));
        }
        let mut curves = Vec::with_capacity(4);
        for a in Actuation::ALL {
            let e = self.actuations.get(a);
            let bad = |what: String| Err(CalibrationError::Invalid(format!("{}: {what}", a.name())));
            if e.coeffs.iter().any(|c| !c.is_finite()) {
                return bad("coefficients must be finite".into());
            }
            if !(1..=254).contains(&e.dead_zone_pwm) {
                return bad(format!("dead_zone_pwm must be in 1..254, got {}", e.dead_zone_pwm));
            }
            let cubic = Cubic::new(e.coeffs);
            // Over everything the linearizer can command: within the PWM
            // range, give or take a fit's overshoot at the ends, which the
            // linearizer clamps (the paper's own W2W3_B reaches 255.6 at
            // 37 mm/s; a fit's top lands within a few PWM of 255) …
            let (lo, hi) = cubic.range(0.0, v_max);
            if lo < -FIT_OVERSHOOT_PWM || hi > 255.0 + FIT_OVERSHOOT_PWM {
                return bad(format!(
                    "PWM(v) must stay within 0..255 over 0..{v_max} mm/s, but spans {lo:.4e}..{hi:.4e}"
                ));
            }
            // … non-decreasing … A fit may sag a little where the
            // characteristic is nearly flat (W2W3_F around 13 mm/s); the
            // linearizer commands the running maximum there, but more than
            // MAX_DROP_PWM would mean the fit is wrong.
            let drop = cubic.max_drop(0.0, v_max);
            if drop > MAX_DROP_PWM {
                return bad(format!(
                    "PWM(v) must not decrease over 0..{v_max} mm/s, but falls by {drop:.1} PWM (at most \
                     {MAX_DROP_PWM} allowed): the fit is not usable as a linearizer; sweep more PWM values"
                ));
            }
            // … and reaching the dead zone, or no command would move the wheels.
            if cubic.eval(v_max) < e.dead_zone_pwm as f64 {
                return bad(format!(
                    "PWM(v) never reaches the dead zone ({}) below v_max_mm_s ({v_max}): no command would move the wheels",
                    e.dead_zone_pwm
                ));
            }
            curves.push(ActuationCurve { cubic, dead_zone_pwm: e.dead_zone_pwm });
        }
        let curves: [ActuationCurve; 4] = curves
            .try_into()
            .map_err(|_| CalibrationError::Invalid("a calibration has exactly four actuations".into()))?;
        let lin = Linearizer::new(curves, self.v_max_mm_s);
        Ok(match self.battery_mv {
            None => lin,
            Some(mv) if mv.is_finite() && (1000.0..=60_000.0).contains(&mv) => lin.with_battery_ref(mv),
            Some(mv) => {
                return Err(CalibrationError::Invalid(format!(
                    "battery_mv must be in 1000..60000 mV, got {mv}"
                )));
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_round_trips_through_json() {
        let f = CalibrationFile::paper();
        let text = serde_json::to_string_pretty(&f).unwrap();
        assert!(text.contains("\"W2W3_B\"") && text.contains("\"coeffs\""));
        let back = CalibrationFile::from_json(&text).unwrap();
        assert_eq!(back.linearizer().unwrap(), Linearizer::paper());
    }

    #[test]
    fn pretty_json_keeps_every_step() {
        let mut f = CalibrationFile::paper();
        f.steps.push(StepRecord::new(Actuation::W1W4F, 80, 2.0, vec![[0.0, 0.0, 0.0], [1.0, -1.0, 1.0]]));
        f.steps.push(StepRecord::new(Actuation::W2W3B, 90, 2.0, vec![[0.0, 0.0, 0.0]]));
        let text = f.to_json_pretty();
        let back: CalibrationFile = serde_json::from_str(&text).unwrap();
        assert_eq!(back, f);
        assert!(text.contains("\n  \"actuations\""), "summary indented");
    }

    #[test]
    fn bad_files_say_what_is_wrong() {
        let mut f = CalibrationFile::paper();
        f.version = 3;
        assert!(f.linearizer().unwrap_err().to_string().contains("version 3"));
        f.version = 0;
        assert!(f.linearizer().is_err());
        f.version = 1;
        assert!(f.linearizer().is_ok(), "a version 1 file (before single wheels) still reads");
        let text = serde_json::to_string(&CalibrationFile::paper()).unwrap().replace("W1W4_B", "W1W4_X");
        assert!(CalibrationFile::from_json(&text).unwrap_err().to_string().contains("W1W4_B"));
        let mut f = CalibrationFile::paper();
        f.actuations.get_mut(Actuation::W2W3F).coeffs = [0.0, 0.0, -1.0, 60.0];
        assert!(f.linearizer().unwrap_err().to_string().contains("falls by"));
        assert!(CalibrationFile::from_json("{}").is_err());
        // What a hostile or broken upload would do to the wheels.
        let mut f = CalibrationFile::paper();
        f.actuations.get_mut(Actuation::W1W4B).coeffs = [1e308; 4];
        let e = f.linearizer().unwrap_err().to_string();
        assert!(e.contains("W1W4_B") && e.contains("0..255"), "{e}");
        let mut f = CalibrationFile::paper();
        f.actuations.get_mut(Actuation::W2W3B).coeffs = [0.0; 4];
        let e = f.linearizer().unwrap_err().to_string();
        assert!(e.contains("W2W3_B") && e.contains("never reaches the dead zone"), "{e}");
        let mut f = CalibrationFile::paper();
        f.actuations.get_mut(Actuation::W1W4F).dead_zone_pwm = 0;
        assert!(f.linearizer().unwrap_err().to_string().contains("W1W4_F: dead_zone_pwm"));
        let mut f = CalibrationFile::paper();
        f.v_max_mm_s = 1e9;
        assert!(f.linearizer().unwrap_err().to_string().contains("v_max_mm_s"));
    }
}
