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
pub mod plots;
pub mod procedure;
pub mod step;
pub mod tunes;

use file::{ActuationFit, Actuations, CALIBRATION_VERSION, CalibrationFile};
use fit::{FitError, fit_cubic};
use step::StepRecord;

use crate::control::linearizer::Cubic;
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

/// The speed every actuation can be asked for: like the paper's 37 mm/s
/// under W2W3_B's 37.5, the slowest actuation's top, rounded down to
/// 0.5 mm/s — but no faster than where the first fit reaches full PWM.
/// Near 255 the speed hardly grows with PWM, so a few tenths of a mm/s of
/// noise in the top steps tilt the cubic steeply there; past the speed at
/// which the fit says 255 the linearizer could only clamp (and a short
/// sweep's fit can overshoot 255 by more than the file allows: a twin
/// sweep of 7 PWM values read 266 at its slowest top of 36.5 mm/s).
fn commandable_v_max(v_top: f64, fits: &[ActuationFit]) -> f64 {
    let full = fits.iter().filter_map(|f| Cubic::new(f.coeffs).solve_v(255.0, v_top)).fold(v_top, f64::min);
    (full * 2.0).floor() / 2.0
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
        let idx: Vec<usize> = (0..steps.len())
            .filter(|&i| steps[i].actuation == a && steps[i].wheel.is_none() && steps[i].moved)
            .collect();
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
    let v_max_mm_s = commandable_v_max(v_top, &fits);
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
        tunes: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::linearizer::PAPER_CUBICS;

    fn fits(cubics: [Cubic; 4]) -> Vec<ActuationFit> {
        cubics
            .iter()
            .map(|c| ActuationFit {
                coeffs: c.coeffs,
                dead_zone_pwm: 50,
                r2: None,
                rmse_pwm: None,
                points: 7,
                outlier_pwms: Vec::new(),
            })
            .collect()
    }

    #[test]
    fn v_max_ends_where_the_first_fit_reaches_full_pwm() {
        // Fits that stay under 255 up to the slowest top: the top, rounded down.
        let low =
            PAPER_CUBICS.map(|c| Cubic::new([c.coeffs[0], c.coeffs[1], c.coeffs[2], c.coeffs[3] - 30.0]));
        assert_eq!(commandable_v_max(37.4, &fits(low)), 37.0);
        // One fit steep at the top (the case seen on a short twin sweep):
        // reaching 255 before the top, it sets v_max, and no fit asks past 255.
        let mut steep = PAPER_CUBICS;
        steep[3] = Cubic::new([0.02, -0.9, 12.0, 45.0]);
        let v_full = steep[3].solve_v(255.0, 37.4).expect("reaches 255");
        assert!(v_full < 36.5, "{v_full}");
        let v_max = commandable_v_max(37.4, &fits(steep));
        assert!(v_max <= v_full && v_max > v_full - 0.5, "{v_max} for {v_full}");
        assert!(steep[3].range(0.0, v_max).1 <= 255.0);
    }
}
