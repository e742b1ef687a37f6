//! `mwr tune` judged on the robot it is for: a unit of the realistic twin
//! is calibrated, its twin fitted from the calibration, the gains tuned on
//! that fitted twin, and then the defaults and the tuned gains are run on
//! the unit itself (its true twin) with seeds the search never saw.
//! Shared by `mwr bench tune` and the test that holds the figures.

use crate::calibrate::procedure::CalibrationConfig;
use crate::control::controller::ControllerKind;
use crate::control::linearizer::Linearizer;
use crate::control::run::RunConfig;
use crate::harness::{HarnessError, calibrate_twin};
use crate::sim::TwinConfig;
use crate::tune::{
    Bench, DEFAULT_PATHS, PathScore, TuneRequest, TuneResult, fitted_bench, paths_named, tune,
};

/// Seeds the unit is judged with (the search uses 1, 2).
pub const JUDGE_SEEDS: [u64; 2] = [101, 202];

/// A calibrated unit and the twin fitted from its calibration.
pub struct Unit {
    /// Its `unit_seed`.
    pub unit: u64,
    /// The fitted twin, as a bench over the default paths.
    pub fitted: Bench,
    /// The unit itself, over the same paths, with [`JUDGE_SEEDS`].
    pub truth: Bench,
}

/// What one controller's tune did on one unit.
pub struct Judged {
    /// The search's report (its predictions are on the fitted twin).
    pub tune: TuneResult,
    /// Per path, the defaults on the unit itself.
    pub true_default: Vec<PathScore>,
    /// Per path, the tuned gains on the unit itself.
    pub true_tuned: Vec<PathScore>,
}

impl Judged {
    /// Change of the true IAE of path `i`, as a fraction (negative: better).
    pub fn true_change(&self, i: usize) -> f64 {
        self.true_tuned[i].iae_mm_s / self.true_default[i].iae_mm_s.max(1e-9) - 1.0
    }
}

/// Why a unit could not be judged.
#[derive(Debug, thiserror::Error)]
pub enum JudgeError {
    /// The calibration did not run.
    #[error("calibrating the unit: {0}")]
    Calibration(#[from] HarnessError),
    /// The fit or the search did not.
    #[error(transparent)]
    Tune(#[from] crate::tune::TuneError),
}

/// Calibrates unit `unit` of the realistic twin and fits its twin.
pub fn unit(unit: u64, threads: usize) -> Result<Unit, JudgeError> {
    let truth = TwinConfig { seed: unit, unit_seed: Some(unit), ..TwinConfig::default() };
    let file = calibrate_twin(truth.clone(), CalibrationConfig::default(), Linearizer::paper(), |_| {})?;
    let paths = paths_named(&DEFAULT_PATHS)?;
    let (fitted, _) = fitted_bench(&file, &truth.robot, paths, crate::tune::DEFAULT_SEEDS, threads)?;
    let truth = Bench { twin: truth, seeds: JUDGE_SEEDS.to_vec(), ..fitted.clone() };
    Ok(Unit { unit, fitted, truth })
}

/// Tunes `controller` on `u`'s fitted twin from the defaults and judges it on the unit.
pub fn judge(u: &Unit, controller: ControllerKind, max_evaluations: usize) -> Result<Judged, JudgeError> {
    let base = RunConfig { controller, ..RunConfig::default() };
    let tune = tune(&u.fitted, &TuneRequest { base, max_evaluations }, &mut |_| true)?;
    let true_default = u.truth.evaluate(&base).paths;
    let true_tuned = u.truth.evaluate(&tune.config).paths;
    Ok(Judged { tune, true_default, true_tuned })
}
