//! Calibration: build the linearizer from open-loop step responses (`docs/method.md` §3).
//!
//! - [`procedure`]: the sweep as a sans-IO state machine, ticked like a run.
//! - [`step`]: one step response and its eq. 8 velocity.
//! - [`fit`]: least-squares cubic PWM(v) with R², RMSE and outliers.
//! - [`file`]: the versioned JSON calibration file.
//! - [`plots`]: SVG figures after the paper's Figs. 4, 5 and 7.
//!
//! `harness::calibrate_twin` runs the whole procedure on the twin, through
//! the supervisor; this module knows nothing of the harness.

pub mod file;
pub mod fit;
pub mod plant_fit;
pub mod plots;
pub mod procedure;
pub mod step;

use file::{ActuationFit, Actuations, CALIBRATION_VERSION, CalibrationFile};
use fit::{FitError, fit_cubic};
use step::StepRecord;

use crate::robot::Actuation;

/// Why no calibration came out.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// An actuation could not be fitted.
    #[error("{actuation}: {source}")]
    Fit {
        /// Which one.
        actuation: &'static str,
        /// Why.
        source: FitError,
    },
    /// The fitted file does not make a linearizer.
    #[error(transparent)]
    File(#[from] file::CalibrationError),
}

/// Fits every actuation from the step records; marks outliers in them.
pub fn build_file(
    name: &str,
    mut steps: Vec<StepRecord>,
    complete: bool,
) -> Result<CalibrationFile, CalibrateError> {
    let mut fits = Vec::with_capacity(4);
    let mut v_top = f64::INFINITY;
    for a in Actuation::ALL {
        let idx: Vec<usize> =
            (0..steps.len()).filter(|&i| steps[i].actuation == a && steps[i].moved).collect();
        let points: Vec<(f64, f64)> = idx.iter().map(|&i| (steps[i].v_mm_s, steps[i].pwm as f64)).collect();
        let fit = fit_cubic(&points).map_err(|source| CalibrateError::Fit { actuation: a.name(), source })?;
        for &o in &fit.outliers {
            steps[idx[o]].outlier = true;
        }
        let dead_zone_pwm = idx.iter().map(|&i| steps[i].pwm).min().unwrap_or(0);
        let top = idx.iter().filter(|&&i| !steps[i].outlier).map(|&i| steps[i].v_mm_s).fold(0.0, f64::max);
        v_top = v_top.min(top);
        let outlier_pwms = fit.outliers.iter().map(|&o| steps[idx[o]].pwm).collect();
        fits.push(ActuationFit {
            coeffs: fit.cubic.coeffs,
            dead_zone_pwm,
            r2: Some(fit.r2),
            rmse_pwm: Some(fit.rmse_pwm),
            points: points.len(),
            outlier_pwms,
        });
    }
    let actuations = Actuations::from_fn(|a| fits[a.index()].clone());
    // Like the paper's 37 mm/s under W2W3_B's 37.5: the slowest actuation's top, rounded down.
    let v_max_mm_s = (v_top * 2.0).floor() / 2.0;
    let readings: Vec<f64> = steps.iter().filter_map(|s| s.battery_mv).collect();
    let battery_mv = (!readings.is_empty()).then(|| readings.iter().sum::<f64>() / readings.len() as f64);
    Ok(CalibrationFile {
        version: CALIBRATION_VERSION,
        name: name.to_string(),
        v_max_mm_s,
        actuations,
        steps,
        complete,
        battery_mv,
    })
}
