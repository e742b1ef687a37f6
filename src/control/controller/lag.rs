//! `lag`: the paper's controller, as published (`docs/method.md` §4, §5).
//!
//! P heading control has priority; otherwise θ = α + ψ goes through the LA-G
//! table and the P position output PosCO = PosKp·e is shared out by the
//! gains: M1 = M4 = PosCO·g14, M2 = M3 = PosCO·g23.
//!
//! PosCO saturates at the linearizer's limit (37 mm/s): the gains' ratio is
//! what sets the direction of motion, and clamping each pair separately
//! would turn every long step into a 45° or axis-aligned dash.
//!
//! On a path that turns the robot (`steering`, §4.6) stopping to rotate at
//! every degree would make it crawl, so the rotation command (P plus the
//! reference's turn rate) is added to the pairs' translation — which LA-G
//! still computes in the body frame, unchanged, within the wheel speed the
//! rotation leaves — and the priority takes over only beyond
//! [`STEERING_PRIORITY_DEG`]. A `hold` path is driven exactly as published.

use super::contract::{ControlInput, ControlOutput, Controller};
use crate::control::angle_gain::{gains, theta_deg};
use crate::control::heading::{HeadingPriority, rotation_wheels};
use crate::robot::WheelGeometry;

/// On a turning path, heading errors above this stop translation, degrees.
pub const STEERING_PRIORITY_DEG: f64 = 5.0;

/// LA-G with P position control and P heading control with priority.
#[derive(Debug, Clone, Default)]
pub struct Lag {
    heading: HeadingPriority,
    geometry: WheelGeometry,
}

impl Lag {
    /// With the described geometry (for a turning path's feed-forward).
    pub fn new(geometry: WheelGeometry) -> Self {
        Self { geometry, ..Self::default() }
    }
}

impl Controller for Lag {
    fn update(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        let v_max = input.v_max();
        let err_deg = input.heading_error_deg();
        let (rot, budget) = if input.steering() {
            let h = input.rotation_command(self.geometry);
            if err_deg.abs() > STEERING_PRIORITY_DEG {
                return ControlOutput { wheel_v_mm_s: rotation_wheels(h), rotating: true };
            }
            (h, v_max - h.abs())
        } else {
            let head_co = (input.gains.head_kp * err_deg).clamp(-v_max, v_max);
            if self.heading.update(err_deg, head_co, input.v_min_all()) {
                return ControlOutput { wheel_v_mm_s: rotation_wheels(head_co), rotating: true };
            }
            (0.0, v_max)
        };
        let robot = input.pose.pos;
        let target = input.target.pos;
        let g = gains(theta_deg(robot, target, input.pose.psi_deg()));
        let pos_co = (input.gains.pos_kp * (robot - target).norm()).min(budget.max(0.0));
        let (m14, m23) = (pos_co * g.g14, pos_co * g.g23);
        let r = rotation_wheels(rot);
        ControlOutput { wheel_v_mm_s: [m14 + r[0], m23 + r[1], m23 + r[2], m14 + r[3]], rotating: false }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::controller::Gains;
    use crate::control::linearizer::Linearizer;
    use crate::control::path::{Nearest, Path};
    use crate::control::reference::RefPoint;
    use crate::geometry::{Pose, Vec2};
    use proptest::prelude::*;

    fn input<'a>(path: &'a Path, lin: &'a Linearizer, pose: Pose, target: Vec2) -> ControlInput<'a> {
        ControlInput {
            dt_s: 0.015,
            pose,
            target: RefPoint::at(target, pose.heading_rad),
            path,
            progress: Nearest { distance_mm: 0.0, s_mm: 0.0, point: Vec2::ZERO },
            linearizer: lin,
            gains: Gains::default(),
        }
    }

    #[test]
    fn worked_example_k2_wheels() {
        let path = Path::new(vec![Vec2::ZERO, Vec2::new(-14.0, -14.0)]).unwrap();
        let lin = Linearizer::paper();
        // k = 2 of `docs/method.md` §4.3, with its heading as the setpoint so priority stays off.
        let pose = Pose { pos: Vec2::new(-8.0, -11.0), heading_rad: 15.3f64.to_radians() };
        let out = Lag::default().update(&input(&path, &lin, pose, Vec2::new(-14.0, -14.0)));
        // θ from the positions is 26.57 − 15.3 = 11.27° (the paper prints α = 26.7°).
        let w = out.wheel_v_mm_s;
        assert!((w[0] - 5.04).abs() < 0.05 && (w[1] + 8.38).abs() < 0.05, "{w:?}");
    }

    #[test]
    fn heading_error_takes_priority() {
        let path = Path::new(vec![Vec2::ZERO, Vec2::new(0.0, 100.0)]).unwrap();
        let lin = Linearizer::paper();
        let pose = Pose { pos: Vec2::ZERO, heading_rad: 0.0 };
        let mut inp = input(&path, &lin, pose, Vec2::new(0.0, 50.0));
        inp.target.heading_rad = 5f64.to_radians();
        let out = Lag::default().update(&inp);
        assert!(out.rotating);
        assert_eq!(out.wheel_v_mm_s, [5.0, -5.0, 5.0, -5.0]);
    }

    #[test]
    fn worked_example_turning_while_translating() {
        // `docs/method.md` §4.6: robot at the origin facing +y, target at
        // (−3, 10), heading reference 2° turning at 0.1 rad/s, L = 195 mm.
        let tangent = crate::control::steering::HeadingProfile::Tangent { offset_rad: 0.0 };
        let path = Path::new(vec![Vec2::ZERO, Vec2::new(0.0, 100.0)]).unwrap().with_heading(tangent);
        let lin = Linearizer::paper();
        let mut inp = input(&path, &lin, Pose::ORIGIN, Vec2::new(-3.0, 10.0));
        inp.target.heading_rad = 2f64.to_radians();
        inp.target.heading_rate_rad_s = 0.1;
        let geometry = WheelGeometry::default();
        assert_eq!(geometry.lever_mm(), 195.0);
        let h = inp.rotation_command(geometry);
        assert!((h - 15.79).abs() < 0.005, "H = 1.0·2 + 0.1·195/√2 = {h}");
        let out = Lag::new(geometry).update(&inp);
        let expect = [29.98, -9.10, 22.48, -1.60];
        for (w, e) in out.wheel_v_mm_s.iter().zip(expect) {
            assert!((w - e).abs() < 0.005, "{:?}", out.wheel_v_mm_s);
        }
        assert!(!out.rotating);
        inp.target.heading_rad = 6f64.to_radians();
        assert!(Lag::new(geometry).update(&inp).rotating, "beyond 5° the priority takes over");
    }

    proptest! {
        /// Pairs share a command (M1 = M4, M2 = M3) and nothing exceeds the limit.
        #[test]
        fn pairs_and_limit(x in -500.0f64..500.0, y in -500.0f64..500.0, h in -3.0f64..3.0) {
            let path = Path::new(vec![Vec2::ZERO, Vec2::new(1.0, 0.0)]).unwrap();
            let lin = Linearizer::paper();
            let pose = Pose { pos: Vec2::new(x, y), heading_rad: h };
            let w = Lag::default().update(&input(&path, &lin, pose, Vec2::ZERO)).wheel_v_mm_s;
            prop_assert_eq!(w[0], w[3]);
            prop_assert_eq!(w[1], w[2]);
            prop_assert!(w.iter().all(|v| v.abs() <= lin.v_max_mm_s() + 1e-12));
        }
    }
}
