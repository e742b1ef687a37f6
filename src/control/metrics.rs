//! Tracking metrics of a run: cross-track error integrals (paper Tables 1–2).

use serde::{Deserialize, Serialize};

/// How a completed run came to rest (`docs/method.md` §6, `control::ending`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Settled {
    /// Stopped within the arrival tolerance of the end point.
    InTolerance,
    /// Stopped outside it: no motion beyond noise while the commands stayed
    /// put (inside the dead zones, or the error no longer shrinking).
    Stalled,
}

impl Settled {
    /// Both values.
    pub const ALL: [Settled; 2] = [Settled::InTolerance, Settled::Stalled];

    /// The API (and database) name.
    pub const fn name(self) -> &'static str {
        match self {
            Settled::InTolerance => "in_tolerance",
            Settled::Stalled => "stalled",
        }
    }

    /// Parses the API name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// IAE, ISE, max, RMS and duration of a run's cross-track error, and where
/// it ended.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema, schemars::JsonSchema,
)]
pub struct TrackingMetrics {
    /// Integral of absolute error, mm·s: Σ|e|·Δt.
    #[serde(alias = "iae")]
    pub iae_mm_s: f64,
    /// Integral of squared error, mm²·s: Σe²·Δt.
    #[serde(alias = "ise")]
    pub ise_mm2_s: f64,
    /// Largest error, mm.
    pub max_error_mm: f64,
    /// Root mean square error over time, mm: √(ISE / duration).
    pub rms_error_mm: f64,
    /// Time covered, s.
    pub duration_s: f64,
    /// Distance of the estimated position from the path's end point when the
    /// run ended, mm; absent while it runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_error_mm: Option<f64>,
    /// How a completed run came to rest; absent unless completed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settled: Option<Settled>,
    /// Integral of the absolute heading error from the heading reference,
    /// degree·s, from the first tick the robot faced it (`docs/method.md` §4.6).
    #[serde(default)]
    pub heading_iae_deg_s: f64,
    /// Largest heading error over that time, degrees.
    #[serde(default)]
    pub heading_max_error_deg: f64,
    /// The largest model error of the run, mm: how far the shadow twin's
    /// prediction came from the measured pose within one horizon
    /// (`control::model`); absent without a model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_error_max_mm: Option<f64>,
    /// The model error at the run's end, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_error_end_mm: Option<f64>,
    /// The median of the run's window-end model errors, mm: what a robot
    /// that no longer matches its model raises in every window, not in a few.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_error_median_mm: Option<f64>,
}

impl TrackingMetrics {
    /// Adds one tick's heading error, degrees, held for `dt_s`.
    pub fn add_heading(&mut self, e_deg: f64, dt_s: f64) {
        if !(e_deg.is_finite() && dt_s.is_finite() && dt_s >= 0.0) {
            return;
        }
        self.heading_iae_deg_s += e_deg.abs() * dt_s;
        self.heading_max_error_deg = self.heading_max_error_deg.max(e_deg.abs());
    }

    /// Adds one tick: error `e_mm` held for `dt_s`.
    pub fn add(&mut self, e_mm: f64, dt_s: f64) {
        if !(e_mm.is_finite() && dt_s.is_finite() && dt_s >= 0.0) {
            return;
        }
        let e = e_mm.abs();
        self.iae_mm_s += e * dt_s;
        self.ise_mm2_s += e * e * dt_s;
        self.max_error_mm = self.max_error_mm.max(e);
        self.duration_s += dt_s;
        self.rms_error_mm =
            if self.duration_s > 0.0 { (self.ise_mm2_s / self.duration_s).sqrt() } else { 0.0 };
    }
}

/// A run's metrics as the API reports them: the fields of
/// [`TrackingMetrics`], and for one release (until mwr 0.3) the old names
/// of the two integrals, which carried no unit. Reading one, the old names
/// are this struct's own fields, so the metrics' aliases for them never
/// see a second copy.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema, schemars::JsonSchema,
)]
pub struct MetricsJson {
    /// The metrics.
    #[serde(flatten)]
    pub metrics: TrackingMetrics,
    /// Deprecated: the same as `iae_mm_s` (removed in mwr 0.3).
    #[schema(deprecated)]
    #[serde(default)]
    pub iae: f64,
    /// Deprecated: the same as `ise_mm2_s` (removed in mwr 0.3).
    #[schema(deprecated)]
    #[serde(default)]
    pub ise: f64,
}

impl std::ops::Deref for MetricsJson {
    type Target = TrackingMetrics;

    fn deref(&self) -> &TrackingMetrics {
        &self.metrics
    }
}

impl From<TrackingMetrics> for MetricsJson {
    fn from(m: TrackingMetrics) -> Self {
        MetricsJson { metrics: m, iae: m.iae_mm_s, ise: m.ise_mm2_s }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrals() {
        let mut m = TrackingMetrics::default();
        m.add(2.0, 0.5);
        m.add(-4.0, 0.5);
        assert_eq!((m.iae_mm_s, m.ise_mm2_s, m.max_error_mm, m.duration_s), (3.0, 10.0, 4.0, 1.0));
        assert!((m.rms_error_mm - 10f64.sqrt()).abs() < 1e-12);
        m.add(f64::NAN, 1.0);
        assert_eq!(m.duration_s, 1.0, "non-finite samples are ignored");
    }

    #[test]
    fn the_api_shape_is_the_metrics_and_the_old_names_beside_them() {
        let mut m = TrackingMetrics::default();
        m.add(2.0, 0.5);
        let json = serde_json::to_value(MetricsJson::from(m)).unwrap();
        assert_eq!(json["iae_mm_s"], 1.0);
        assert_eq!(json["iae"], 1.0);
        assert_eq!(json["ise"], json["ise_mm2_s"]);
        let back: MetricsJson = serde_json::from_value(json).unwrap();
        assert_eq!(back, MetricsJson::from(m), "reads back what it wrote");
        assert!(json_is_flat(&schemars::schema_for!(MetricsJson).to_value()));
    }

    /// The dashboards' parsers want one object of properties, no `allOf`.
    fn json_is_flat(schema: &serde_json::Value) -> bool {
        schema.get("allOf").is_none() && schema["properties"].get("iae_mm_s").is_some()
    }
}
