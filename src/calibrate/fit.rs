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

/// Fits PWM(v) to `(v_mm_s, pwm)` points. Points whose velocity error in a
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

/// Iteratively reweighted: unweighted first, then twice with 1/slope² weights.
fn weighted(points: &[(f64, f64)], skip: &[usize]) -> Result<Cubic, FitError> {
    let mut c = solve(points, skip, None)?;
    for _ in 0..2 {
        let w: Vec<f64> = points.iter().map(|&(v, _)| 1.0 / c.slope(v).abs().max(0.05).powi(2)).collect();
        c = solve(points, skip, Some(&w))?;
    }
    Ok(c)
}

fn solve(points: &[(f64, f64)], skip: &[usize], weights: Option<&[f64]>) -> Result<Cubic, FitError> {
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
    fn too_few_points() {
        assert_eq!(fit_cubic(&[(1.0, 50.0), (2.0, 52.0)]), Err(FitError::TooFewPoints(2)));
        assert_eq!(fit_cubic(&[(1.0, 50.0); 6]).map(|_| ()), Err(FitError::Singular));
    }
}
