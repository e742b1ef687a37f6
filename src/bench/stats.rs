//! The paper's statistics over repeated runs (mean, SD and COV), and the
//! benchmarks' percentiles.

/// Mean, sample standard deviation and coefficient of variation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Sample SD (n − 1).
    pub sd: f64,
    /// SD / mean.
    pub cov: f64,
}

/// Statistics of a sample.
pub fn stat(v: &[f64]) -> Stat {
    let n = v.len() as f64;
    if v.is_empty() {
        return Stat { mean: f64::NAN, sd: f64::NAN, cov: f64::NAN };
    }
    let mean = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    Stat { mean, sd, cov: if mean != 0.0 { sd / mean } else { f64::NAN } }
}

/// The `p`th percentile (0..=100) of a sample, nearest rank; NaN if empty.
pub fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics() {
        let s = stat(&[1.0, 2.0, 3.0]);
        assert_eq!(s.mean, 2.0);
        assert!((s.sd - 1.0).abs() < 1e-12);
        assert!((s.cov - 0.5).abs() < 1e-12);
        assert!(stat(&[]).mean.is_nan());
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let mut v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        assert_eq!(percentile(&mut v, 50.0), 50.0);
        assert_eq!(percentile(&mut v, 99.0), 99.0);
        assert_eq!(percentile(&mut v, 100.0), 100.0);
        assert_eq!(percentile(&mut [3.0], 99.0), 3.0);
        assert!(percentile(&mut [], 50.0).is_nan());
    }
}
