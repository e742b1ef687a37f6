//! What a tune found: the gains, the configuration to use, and the twin's
//! prediction per path; kept with the calibration it was tuned for
//! (`CalibrationFile::tunes`).

use serde::{Deserialize, Serialize};

use crate::control::controller::ControllerKind;
use crate::control::gain_space::{self, GainChange};
use crate::control::run::RunConfig;

/// One path's scores, the mean over the seeds (true pose of the twin run on).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PathScore {
    /// Integral of absolute cross-track error, mm·s.
    pub iae_mm_s: f64,
    /// Distance from the end when the run ended, mm.
    pub final_error_mm: f64,
    /// Run duration, s.
    pub duration_s: f64,
    /// Share of the seeds' runs that completed, 0–1.
    pub completed: f64,
}

/// One path: the defaults and the tuned gains, as the twin predicts them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PathPrediction {
    /// Path name (`eight`, `line_22.5`, …).
    pub path: String,
    /// With the gains the search started from.
    pub default: PathScore,
    /// With the tuned gains.
    pub tuned: PathScore,
    /// Change of IAE, % (negative: better).
    pub iae_change_pct: f64,
}

/// What a search found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct TuneResult {
    /// The controller tuned.
    pub controller: ControllerKind,
    /// The gains, from → to.
    pub gains: Vec<GainChange>,
    /// The configuration to use: the start's, with the tuned gains.
    pub config: RunConfig,
    /// Per path, predicted on the twin.
    pub paths: Vec<PathPrediction>,
    /// The tuned gains' cost (the defaults' is 1).
    pub cost: f64,
    /// Candidates evaluated.
    pub evaluations: usize,
    /// Noise seeds per candidate.
    pub seeds: Vec<u64>,
    /// Whether the search was stopped before its end.
    pub stopped: bool,
    /// The twin it was tuned on (`fitted from calibration "…"`).
    #[serde(default)]
    pub tuned_on: String,
}

impl TuneResult {
    /// `defaults` with this tune's controller and gains (what `--apply`
    /// and `"apply": true` make the defaults for new runs); the rest of
    /// `defaults` — speed, tolerances — stays.
    pub fn applied_to(&self, defaults: RunConfig) -> RunConfig {
        let mut c = RunConfig { controller: self.controller, ..defaults };
        for p in gain_space::params(self.controller) {
            (p.set)(&mut c, (p.get)(&self.config));
        }
        c
    }

    /// The report as a table for people.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{} tuned on {} ({} candidates × {} paths × {} seeds; cost {:.3}, the start's 1)\n",
            self.controller.name(),
            self.tuned_on,
            self.evaluations,
            self.paths.len(),
            self.seeds.len(),
            self.cost
        );
        for g in &self.gains {
            s += &format!("  {:<20} {:>8.3} → {:>8.3}\n", g.name, g.from, g.to);
        }
        s += &format!(
            "  {:<12} {:>22} {:>22} {:>16}\n",
            "path", "IAE mm·s (start → tuned)", "final mm", "time s"
        );
        for p in &self.paths {
            s += &format!(
                "  {:<12} {:>9.2} → {:>7.2} ({:+4.0} %) {:>6.2} → {:>5.2} {:>7.1} → {:>6.1}\n",
                p.path,
                p.default.iae_mm_s,
                p.tuned.iae_mm_s,
                p.iae_change_pct,
                p.default.final_error_mm,
                p.tuned.final_error_mm,
                p.default.duration_s,
                p.tuned.duration_s
            );
        }
        s
    }
}
