//! An edge's `trajectory`: a NURBS curve (non-uniform rational B-spline)
//! in map metres, evaluated by de Boor's algorithm on homogeneous
//! coordinates and sampled finely enough for the controllers' polyline.

/// Why a trajectory cannot be driven (each names the field).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NurbsError {
    /// `degree` below 1.
    #[error("trajectory.degree must be at least 1, got {0}")]
    Degree(i64),
    /// Too few control points for the degree.
    #[error("trajectory.controlPoints: degree {degree} needs at least {} control points, got {got}", degree + 1)]
    TooFewPoints {
        /// The degree.
        degree: usize,
        /// How many there were.
        got: usize,
    },
    /// The knot vector's length is not points + degree + 1.
    #[error("trajectory.knotVector must have {want} knots (control points + degree + 1), got {got}")]
    KnotCount {
        /// How many it needs.
        want: usize,
        /// How many it has.
        got: usize,
    },
    /// Knots decrease, or the curve's span is empty.
    #[error(
        "trajectory.knotVector must be non-decreasing with a span between knot {degree} and the one {degree} from the end"
    )]
    Knots {
        /// The degree.
        degree: usize,
    },
    /// A weight that is not a positive finite number, or a coordinate that is not finite.
    #[error("trajectory.controlPoints[{0}]: coordinates must be finite and the weight positive")]
    Point(usize),
    /// Too many control points.
    #[error("trajectory.controlPoints: at most {MAX_POINTS} control points, got {0}")]
    TooMany(usize),
}

/// Most control points accepted (the factsheet's `trajectory.controlPoints` limit).
pub const MAX_POINTS: usize = 1000;

/// A checked NURBS curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Nurbs {
    degree: usize,
    knots: Vec<f64>,
    /// Homogeneous control points: (w·x, w·y, w).
    points: Vec<[f64; 3]>,
}

impl Nurbs {
    /// A curve of `degree` through the control points `(x, y, weight)` over `knots`.
    pub fn new(degree: i64, knots: &[f64], points: &[(f64, f64, f64)]) -> Result<Self, NurbsError> {
        if degree < 1 {
            return Err(NurbsError::Degree(degree));
        }
        let p = degree as usize;
        if points.len() > MAX_POINTS {
            return Err(NurbsError::TooMany(points.len()));
        }
        if points.len() < p + 1 {
            return Err(NurbsError::TooFewPoints { degree: p, got: points.len() });
        }
        let want = points.len() + p + 1;
        if knots.len() != want {
            return Err(NurbsError::KnotCount { want, got: knots.len() });
        }
        let ordered = knots.iter().all(|k| k.is_finite()) && knots.windows(2).all(|w| w[0] <= w[1]);
        if !ordered || knots[p] >= knots[points.len()] {
            return Err(NurbsError::Knots { degree: p });
        }
        let mut hom = Vec::with_capacity(points.len());
        for (i, &(x, y, w)) in points.iter().enumerate() {
            if !(x.is_finite() && y.is_finite() && w.is_finite() && w > 0.0) {
                return Err(NurbsError::Point(i));
            }
            hom.push([w * x, w * y, w]);
        }
        Ok(Self { degree: p, knots: knots.to_vec(), points: hom })
    }

    /// An edge's `trajectory` (a control point without a weight weighs 1).
    pub fn of(t: &super::messages::Trajectory) -> Result<Self, NurbsError> {
        let cps: Vec<(f64, f64, f64)> =
            t.control_points.iter().map(|c| (c.x, c.y, c.weight.unwrap_or(1.0))).collect();
        Self::new(t.degree, &t.knot_vector, &cps)
    }

    /// The parameter range the curve is defined on.
    pub fn domain(&self) -> (f64, f64) {
        (self.knots[self.degree], self.knots[self.points.len()])
    }

    /// The point at parameter `u` (clamped to the domain).
    pub fn at(&self, u: f64) -> (f64, f64) {
        let (lo, hi) = self.domain();
        let u = u.clamp(lo, hi);
        let p = self.degree;
        let n = self.points.len();
        // The knot span k with knots[k] <= u < knots[k + 1], the last one at the end.
        let mut k = p;
        while k + 1 < n && self.knots[k + 1] <= u {
            k += 1;
        }
        let mut d: Vec<[f64; 3]> = (0..=p).map(|j| self.points[j + k - p]).collect();
        for r in 1..=p {
            for j in (r..=p).rev() {
                let i = j + k - p;
                let den = self.knots[i + p + 1 - r] - self.knots[i];
                let a = if den > 0.0 { (u - self.knots[i]) / den } else { 0.0 };
                let prev = d[j - 1];
                for (c, p) in d[j].iter_mut().zip(prev) {
                    *c = (1.0 - a) * p + a * *c;
                }
            }
        }
        let [wx, wy, w] = d[p];
        (wx / w, wy / w)
    }

    /// Points along the curve, from its start to its end, about `step_m`
    /// apart along it (at most `max` of them).
    pub fn sample(&self, step_m: f64, max: usize) -> Vec<(f64, f64)> {
        let (lo, hi) = self.domain();
        // A first pass finds the length; the second spaces the parameter to it.
        let coarse = 512;
        let mut len = 0.0;
        let mut prev = self.at(lo);
        for i in 1..=coarse {
            let q = self.at(lo + (hi - lo) * i as f64 / coarse as f64);
            len += ((q.0 - prev.0).powi(2) + (q.1 - prev.1).powi(2)).sqrt();
            prev = q;
        }
        let n = ((len / step_m.max(1e-6)).ceil() as usize).clamp(coarse, max.max(2));
        (0..=n).map(|i| self.at(lo + (hi - lo) * i as f64 / n as f64)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rational_quadratic_is_an_exact_circular_arc() {
        let w = std::f64::consts::FRAC_1_SQRT_2;
        let c = Nurbs::new(
            2,
            &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
            &[(1.0, 0.0, 1.0), (1.0, 1.0, w), (0.0, 1.0, 1.0)],
        )
        .unwrap();
        let pts = c.sample(0.001, 100_000);
        assert!(pts.len() > 1500, "{}", pts.len());
        for (x, y) in &pts {
            assert!(((x * x + y * y).sqrt() - 1.0).abs() < 1e-12, "({x}, {y})");
        }
        assert_eq!(pts[0], (1.0, 0.0));
        let last = pts[pts.len() - 1];
        assert!((last.0).abs() < 1e-12 && (last.1 - 1.0).abs() < 1e-12, "{last:?}");
    }

    #[test]
    fn degree_one_is_the_control_polygon() {
        let c =
            Nurbs::new(1, &[0.0, 0.0, 0.5, 1.0, 1.0], &[(0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (1.0, 1.0, 1.0)])
                .unwrap();
        assert_eq!(c.at(0.25), (0.5, 0.0));
        assert_eq!(c.at(0.5), (1.0, 0.0));
        assert_eq!(c.at(0.75), (1.0, 0.5));
    }

    #[test]
    fn a_cubic_with_equal_weights_is_a_bezier_curve() {
        let p = [(0.0, 0.0), (1.0, 2.0), (3.0, 2.0), (4.0, 0.0)];
        let c =
            Nurbs::new(3, &[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0], &p.map(|(x, y)| (x, y, 2.5))).unwrap();
        for u in [0.0f64, 0.2, 0.5, 0.9, 1.0] {
            let b = |i: usize| {
                let k = [1.0, 3.0, 3.0, 1.0][i];
                k * u.powi(i as i32) * (1.0 - u).powi(3 - i as i32)
            };
            let want = (0..4).fold((0.0, 0.0), |a, i| (a.0 + b(i) * p[i].0, a.1 + b(i) * p[i].1));
            let got = c.at(u);
            assert!(
                (got.0 - want.0).abs() < 1e-12 && (got.1 - want.1).abs() < 1e-12,
                "u {u}: {got:?} {want:?}"
            );
        }
    }

    #[test]
    fn a_bad_trajectory_is_refused_naming_the_field() {
        let pts = [(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)];
        assert_eq!(Nurbs::new(0, &[0.0, 1.0], &pts), Err(NurbsError::Degree(0)));
        assert_eq!(Nurbs::new(2, &[0.0; 5], &pts), Err(NurbsError::TooFewPoints { degree: 2, got: 2 }));
        assert_eq!(Nurbs::new(1, &[0.0, 0.0, 1.0], &pts), Err(NurbsError::KnotCount { want: 4, got: 3 }));
        assert_eq!(Nurbs::new(1, &[0.0, 1.0, 0.5, 1.0], &pts), Err(NurbsError::Knots { degree: 1 }));
        let bad = [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0)];
        assert_eq!(Nurbs::new(1, &[0.0, 0.0, 1.0, 1.0], &bad), Err(NurbsError::Point(1)));
        assert!(NurbsError::KnotCount { want: 4, got: 3 }.to_string().contains("trajectory.knotVector"));
    }
}
