//! The linear angle-to-gain map (`docs/method.md` §4.1–4.3).
//!
//! θ = α + ψ, where α is the direction of the robot *as seen from the target*
//! (counter-clockwise from +x, in [0°, 360°)) and ψ the paper's clockwise
//! heading. θ is the direction from the robot to the target, in the robot's
//! own frame, plus 180°; five linear segments map it to the gains of the two
//! diagonal pairs.

use crate::geometry::{Vec2, wrap_deg_360};

/// Gains of the two pairs: wheels 1 and 4 share `g14`, wheels 2 and 3 `g23`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairGains {
    /// Gain of wheels 1 and 4.
    pub g14: f64,
    /// Gain of wheels 2 and 3.
    pub g23: f64,
}

/// One row of the gain table: `θ ∈ [from, to)`, linear from `θ_lb` to `θ_ub`.
struct Segment {
    from: f64,
    to: f64,
    theta_lb: f64,
    theta_ub: f64,
    g14: (f64, f64),
    g23: (f64, f64),
}

/// `docs/method.md` §4.2.
const TABLE: [Segment; 5] = [
    Segment { from: 0.0, to: 45.0, theta_lb: 0.0, theta_ub: 44.9, g14: (0.50, 0.01), g23: (-0.50, -0.99) },
    Segment {
        from: 45.0,
        to: 135.0,
        theta_lb: 45.0,
        theta_ub: 134.9,
        g14: (0.0, -0.99),
        g23: (-1.00, -0.01),
    },
    Segment {
        from: 135.0,
        to: 225.0,
        theta_lb: 135.0,
        theta_ub: 224.9,
        g14: (-1.00, -0.01),
        g23: (0.0, 0.99),
    },
    Segment { from: 225.0, to: 315.0, theta_lb: 225.0, theta_ub: 314.9, g14: (0.0, 0.99), g23: (1.00, 0.01) },
    Segment {
        from: 315.0,
        to: 360.0,
        theta_lb: 315.0,
        theta_ub: 359.9,
        g14: (1.00, 0.51),
        g23: (0.0, -0.49),
    },
];

/// eq. 13 for both pairs; θ in degrees, any value (wrapped to [0°, 360°)).
pub fn gains(theta_deg: f64) -> PairGains {
    let theta = wrap_deg_360(theta_deg);
    let seg = TABLE.iter().find(|s| theta >= s.from && theta < s.to).unwrap_or(&TABLE[0]);
    let lerp = |(lb, ub): (f64, f64)| (theta - seg.theta_lb) * (ub - lb) / (seg.theta_ub - seg.theta_lb) + lb;
    PairGains { g14: lerp(seg.g14), g23: lerp(seg.g23) }
}

/// α: direction of `robot` as seen from `target`, degrees in [0°, 360°).
pub fn alpha_deg(robot: Vec2, target: Vec2) -> f64 {
    wrap_deg_360((robot - target).angle().to_degrees())
}

/// θ = α + ψ (eq. 16), wrapped to [0°, 360°); `psi_deg` is the paper's clockwise heading.
pub fn theta_deg(robot: Vec2, target: Vec2, psi_deg: f64) -> f64 {
    wrap_deg_360(alpha_deg(robot, target) + psi_deg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `docs/method.md` §4.3, the worked example. Gains are printed to 4 places; e,
    /// PosCO and M to 2, so those are checked to half a unit of the last place.
    #[test]
    fn worked_example() {
        let target = Vec2::new(-14.0, -14.0);
        let kp = 2.0;
        // (robot, ψ, α printed, θ printed, g14, g23, e, PosCO, M1, M2)
        let rows = [
            (Vec2::new(0.0, 0.0), 0.0, 45.0, 45.0, 0.0, -1.0, 19.80, 39.60, 0.0, -39.60),
            (Vec2::new(-7.0, -3.0), 8.9, 57.5, 66.4, -0.2357, -0.7643, 13.04, 26.08, -6.15, -19.93),
            (Vec2::new(-8.0, -11.0), -15.3, 26.7, 11.4, 0.3756, -0.6244, 6.71, 13.42, 5.04, -8.38),
        ];
        for (robot, psi, alpha, theta, g14, g23, e, posco, m1, m2) in rows {
            // α from the positions agrees with the printed value (the paper rounds loosely).
            assert!((alpha_deg(robot, target) - alpha).abs() < 0.2);
            assert!((theta_deg(robot, target, psi) - theta).abs() < 0.2);
            let g = gains(theta);
            assert!((g.g14 - g14).abs() < 1e-3, "g14 at θ={theta}: {}", g.g14);
            assert!((g.g23 - g23).abs() < 1e-3, "g23 at θ={theta}: {}", g.g23);
            let err = (robot - target).norm();
            assert!((err - e).abs() <= 0.005, "e {err}");
            let co = kp * err;
            assert!((co - posco).abs() <= 0.005, "PosCO {co}");
            assert!((co * g.g14 - m1).abs() <= 0.005, "M1 {}", co * g.g14);
            assert!((co * g.g23 - m2).abs() <= 0.005, "M2 {}", co * g.g23);
        }
    }

    #[test]
    fn cardinal_directions_drive_toward_the_target() {
        // Robot north of the target (θ = 90°): both pairs backward, equally → −y.
        let g = gains(90.0);
        assert!(g.g14 < 0.0 && g.g23 < 0.0 && (g.g14 - g.g23).abs() < 0.01);
        // Robot south (θ = 270°): both forward → +y.
        let g = gains(270.0);
        assert!(g.g14 > 0.0 && g.g23 > 0.0);
        // Robot east (θ = 0°): 1+4 forward, 2+3 backward → −x.
        let g = gains(0.0);
        assert!(g.g14 > 0.0 && g.g23 < 0.0 && (g.g14 + g.g23).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn pairs_bounded_and_piecewise_linear(theta in 0.0f64..360.0) {
            let g = gains(theta);
            prop_assert!(g.g14.abs() <= 1.0 && g.g23.abs() <= 1.0);
            // Linear within a segment: the midpoint of two nearby angles in the
            // same segment maps to the mean of their gains.
            let seg_start = [0.0, 45.0, 135.0, 225.0, 315.0].iter().rev().find(|s| theta >= **s).copied().unwrap();
            let seg_end = [45.0, 135.0, 225.0, 315.0, 360.0].iter().find(|e| theta < **e).copied().unwrap();
            let a = theta.max(seg_start);
            let b = (theta + 0.5).min(seg_end - 1e-9);
            let (ga, gb, gm) = (gains(a), gains(b), gains(0.5 * (a + b)));
            prop_assert!((gm.g14 - 0.5 * (ga.g14 + gb.g14)).abs() < 1e-9);
            prop_assert!((gm.g23 - 0.5 * (ga.g23 + gb.g23)).abs() < 1e-9);
            // Wrapping: θ and θ ± 360° are the same angle.
            for other in [gains(theta + 360.0), gains(theta - 360.0)] {
                prop_assert!((other.g14 - g.g14).abs() < 1e-9 && (other.g23 - g.g23).abs() < 1e-9);
            }
        }
    }
}
