//! Least-squares cubic PWM(v) (`docs/method.md` §3), with the goodness-of-fit
//! figures WPILib SysId reports and outliers flagged.
//!
//! The measured quantity is the velocity (PWM is commanded exactly), so the
//! fit minimises the error *in velocity*: each point's PWM residual is
//! weighted by 1/slope², the slope of the previous iterate. Unweighted, the
//! steep top of the curve — where 1 % of velocity noise is 6 PWM — would
//! drag the fit and spoil it at low speed, where 1 PWM is 7 % of 5 mm/s.
//!
//! v is scaled to [0, 1] before the normal equations are formed: with v in
//! mm/s up to ~40, the v⁶ terms of the raw normal matrix reach 4·10⁹ next to
//! a 1 in the corner, and the solve loses most of its digits.
//!
//! A linearizer needs PWM(v) that does not fall over 0..v_max, and a plain
//! cubic through a sparse or noisy sweep can dip — below the first moving
//! point, where no data pins it, or between two points a disturbed step put
//! out of order. The fit is then made monotone the way constrained least
//! squares is done by hand: where the slope is most negative it is pinned to
//! zero (a heavily weighted row in the normal equations), and the fit is
//! solved again, until no more than [`MONOTONE_TOL_PWM`] of fall is left.
//! Data that is monotone by itself is fitted exactly as before.

use serde::{Deserialize, Serialize};

use crate::control::linearizer::Cubic;

/// A fitted cubic and how well it fits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CubicFit {
    /// The fit, PWM = c3·v³ + c2·v² + c1·v + c0.
    pub cubic: Cubic,
    /// Coefficient of determination.
    pub r2: f64,
    /// Root mean square residual, PWM units.
    pub rmse_pwm: f64,
    /// Indices (into the input) of points left out as outliers.
    pub outliers: Vec<usize>,
}

/// Why a fit could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Fewer than five usable points (a cubic needs four, and one to spare).
    #[error("only {0} moving points; a cubic fit needs at least 5")]
    TooFewPoints(usize),
    /// The points do not determine a cubic (e.g. all at one velocity).
    #[error("the points do not determine a cubic (singular normal equations)")]
    Singular,
}

/// How much fall a fit may keep before it is made monotone, PWM: the
/// paper's own fits sag by up to ~1 PWM where the characteristic is flat,
/// which the linearizer absorbs; well under the file check's 2 PWM.
pub const MONOTONE_TOL_PWM: f64 = 1.0;

/// At most this many slope pins: a cubic's slope is a parabola, so one or
/// two pins normally do; the rest is for safety against a loop.
const MAX_PINS: usize = 8;

/// Fits PWM(v) to `(v_mm_s, pwm)` points, non-decreasing over `0..max v`. Points whose velocity error in a
/// first fit exceeds `max(3·RMS, 0.3 mm/s)` are flagged and left out of the second.
pub fn fit_cubic(points: &[(f64, f64)]) -> Result<CubicFit, FitError> {
    let first = weighted(points, &[])?;
    // Outliers by their error in velocity, the measured quantity.
    let v_err = |c: &Cubic, (v, p): (f64, f64)| (c.eval(v) - p) / c.slope(v).abs().max(0.05);
    let rms_v = (points.iter().map(|&q| v_err(&first, q).powi(2)).sum::<f64>() / points.len() as f64).sqrt();
    let limit = (3.0 * rms_v).max(0.3);
    let outliers: Vec<usize> =
        points.iter().enumerate().filter(|(_, q)| v_err(&first, **q).abs() > limit).map(|(i, _)| i).collect();
    // Never throw away so much that the fit would rest on too few points.
    let outliers = if points.len() - outliers.len() >= 5 { outliers } else { Vec::new() };
    let cubic = if outliers.is_empty() { first } else { weighted(points, &outliers)? };
    let kept: Vec<(f64, f64)> =
        points.iter().enumerate().filter(|(i, _)| !outliers.contains(i)).map(|(_, p)| *p).collect();
    let mean = kept.iter().map(|p| p.1).sum::<f64>() / kept.len() as f64;
    let ss_tot: f64 = kept.iter().map(|p| (p.1 - mean).powi(2)).sum();
    let ss_res: f64 = kept.iter().map(|&(v, p)| (cubic.eval(v) - p).powi(2)).sum();
    let r2 = if ss_tot > 0.0 { 1.0 - ss_res / ss_tot } else { 0.0 };
    Ok(CubicFit { cubic, r2, rmse_pwm: (ss_res / kept.len() as f64).sqrt(), outliers })
}

/// The reweighted fit, with slope pins added until it is monotone over
/// `0..` the fastest kept point.
fn weighted(points: &[(f64, f64)], skip: &[usize]) -> Result<Cubic, FitError> {
    let v_hi =
        points.iter().enumerate().filter(|(i, _)| !skip.contains(i)).map(|(_, p)| p.0).fold(0.0, f64::max);
    let mut pins = Vec::new();
    let mut c = reweighted(points, skip, &pins)?;
    while pins.len() < MAX_PINS && v_hi > 0.0 && c.max_drop(0.0, v_hi) > MONOTONE_TOL_PWM {
        let steepest_fall = (0..=400)
            .map(|i| v_hi * i as f64 / 400.0)
            .min_by(|a, b| c.slope(*a).total_cmp(&c.slope(*b)))
            .expect("a non-empty grid");
        pins.push(steepest_fall);
        c = reweighted(points, skip, &pins)?;
    }
    Ok(c)
}

/// Iteratively reweighted: unweighted first, then twice with 1/slope² weights.
fn reweighted(points: &[(f64, f64)], skip: &[usize], pins: &[f64]) -> Result<Cubic, FitError> {
    let mut c = solve(points, skip, None, pins)?;
    for _ in 0..2 {
        let w: Vec<f64> = points.iter().map(|&(v, _)| 1.0 / c.slope(v).abs().max(0.05).powi(2)).collect();
        c = solve(points, skip, Some(&w), pins)?;
    }
    Ok(c)
}

/// Weighted least squares; each of `pins` (velocities, mm/s) adds the
/// constraint slope = 0 there as a row weighted far above the data.
fn solve(
    points: &[(f64, f64)],
    skip: &[usize],
    weights: Option<&[f64]>,
    pins: &[f64],
) -> Result<Cubic, FitError> {
    let used: Vec<(f64, f64, f64)> = points
        .iter()
        .enumerate()
        .filter(|(i, _)| !skip.contains(i))
        .map(|(i, p)| (p.0, p.1, weights.map_or(1.0, |w| w[i])))
        .collect();
    if used.len() < 5 {
        return Err(FitError::TooFewPoints(used.len()));
    }
    let scale = used.iter().map(|p| p.0.abs()).fold(0.0, f64::max);
    if scale <= 0.0 {
        return Err(FitError::Singular);
    }
    // Normal equations in u = v / scale, unknowns a0..a3 (lowest power first).
    let mut m = [[0.0f64; 5]; 4];
    for &(v, p, w) in &used {
        let u = v / scale;
        let pow = [1.0, u, u * u, u * u * u];
        for r in 0..4 {
            for c in 0..4 {
                m[r][c] += w * pow[r] * pow[c];
            }
            m[r][4] += w * pow[r] * p;
        }
    }
    let heavy = 1e6 * (0..4).map(|r| m[r][r]).sum::<f64>();
    for &v in pins {
        let u = v / scale;
        let d = [0.0, 1.0, 2.0 * u, 3.0 * u * u];
        for r in 0..4 {
            for c in 0..4 {
                m[r][c] += heavy * d[r] * d[c];
            }
        }
    }
    let a = gauss(m).ok_or(FitError::Singular)?;
    // Back to v: a_k u^k = a_k / scale^k · v^k.
    Ok(Cubic::new([a[3] / scale.powi(3), a[2] / scale.powi(2), a[1] / scale, a[0]]))
}

/// Gaussian elimination with partial pivoting on a 4×4 augmented matrix.
fn gauss(mut m: [[f64; 5]; 4]) -> Option<[f64; 4]> {
    for col in 0..4 {
        let pivot = (col..4).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[pivot][col].abs() < 1e-12 {
            return None;
        }
        m.swap(col, pivot);
        let pivot_row = m[col];
        for row in m.iter_mut().skip(col + 1) {
            let f = row[col] / pivot_row[col];
            for (x, p) in row.iter_mut().zip(pivot_row).skip(col) {
                *x -= f * p;
            }
        }
    }
    let mut x = [0.0; 4];
    for r in (0..4).rev() {
        let s: f64 = (r + 1..4).map(|c| m[r][c] * x[c]).sum();
        x[r] = (m[r][4] - s) / m[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::linearizer::PAPER_CUBICS;

    #[test]
    fn recovers_an_exact_cubic() {
        let truth = PAPER_CUBICS[0];
        let pts: Vec<(f64, f64)> = (1..=20).map(|i| i as f64 * 2.0).map(|v| (v, truth.eval(v))).collect();
        let fit = fit_cubic(&pts).unwrap();
        for (a, b) in fit.cubic.coeffs.iter().zip(truth.coeffs) {
            assert!((a - b).abs() < 1e-6 * b.abs().max(1.0), "{:?} vs {:?}", fit.cubic, truth);
        }
        assert!(fit.r2 > 0.999_999 && fit.rmse_pwm < 1e-6 && fit.outliers.is_empty());
    }

    #[test]
    fn flags_an_outlier_and_fits_without_it() {
        let truth = PAPER_CUBICS[2];
        let mut pts: Vec<(f64, f64)> = (1..=15).map(|i| i as f64 * 2.5).map(|v| (v, truth.eval(v))).collect();
        pts[7].1 += 40.0;
        let fit = fit_cubic(&pts).unwrap();
        assert_eq!(fit.outliers, vec![7]);
        assert!((fit.cubic.eval(20.0) - truth.eval(20.0)).abs() < 1e-6);
    }

    #[test]
    fn a_sparse_sweep_that_would_dip_is_fitted_monotone() {
        // Monotone data, bunched at the top, one point near the dead zone:
        // the unconstrained cubic dips between 3 and 25 mm/s.
        let pts = [(3.0, 52.0), (25.0, 90.0), (29.0, 130.0), (31.5, 170.0), (33.0, 210.0), (34.0, 250.0)];
        let plain = reweighted(&pts, &[], &[]).unwrap();
        assert!(plain.max_drop(0.0, 34.0) > 5.0, "the test needs a dipping cubic: {plain:?}");
        let fit = fit_cubic(&pts).unwrap();
        assert!(fit.cubic.max_drop(0.0, 34.0) <= MONOTONE_TOL_PWM, "{:?}", fit.cubic);
        assert!(fit.r2 > 0.95, "still a fit of the data: r² {}", fit.r2);
        for (v, p) in pts {
            // Within 1.5 mm/s in velocity, the measured quantity (a cubic
            // cannot follow this knee exactly once it may not dip).
            let v_err = (fit.cubic.eval(v) - p) / fit.cubic.slope(v).max(1.0);
            assert!(v_err.abs() < 1.5, "{v}: {} vs {p}", fit.cubic.eval(v));
        }
    }

    #[test]
    fn the_paper_cubics_are_left_alone() {
        for truth in PAPER_CUBICS {
            let pts: Vec<(f64, f64)> = (1..=18).map(|i| i as f64 * 2.0).map(|v| (v, truth.eval(v))).collect();
            let fit = fit_cubic(&pts).unwrap();
            for (a, b) in fit.cubic.coeffs.iter().zip(truth.coeffs) {
                assert!((a - b).abs() < 1e-6 * b.abs().max(1.0), "{:?} vs {:?}", fit.cubic, truth);
            }
        }
    }

    #[test]
    fn too_few_points() {
        assert_eq!(fit_cubic(&[(1.0, 50.0), (2.0, 52.0)]), Err(FitError::TooFewPoints(2)));
        assert_eq!(fit_cubic(&[(1.0, 50.0); 6]).map(|_| ()), Err(FitError::Singular));
    }
}
