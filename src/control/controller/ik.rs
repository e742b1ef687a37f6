//! `ik`: the conventional baseline (paper §IV.A) — P control of the body
//! velocity, then Mecanum inverse kinematics, then the linearizer.
//!
//! It needs what LA-G does not: the wheel geometry. Position and heading are
//! controlled together (no priority). Gains mean the same as for `lag`:
//! `pos_kp` in mm/s per mm, `head_kp` in mm/s of wheel command per degree.

use super::contract::{ControlInput, ControlOutput, Controller, scale_to_limit};
use crate::robot::{SQRT_2, Twist, WheelGeometry};

/// Velocity P control through inverse kinematics.
#[derive(Debug, Clone)]
pub struct Ik {
    geometry: WheelGeometry,
}

impl Ik {
    /// With the robot's (nominal) wheel geometry.
    pub const fn new(geometry: WheelGeometry) -> Self {
        Self { geometry }
    }
}

impl Controller for Ik {
    fn update(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        let v_max = input.v_max();
        let e = input.target.pos - input.pose.pos;
        let v_world = e.scale(input.gains.pos_kp).clamped(v_max);
        // The rotation command is a 45° wheel velocity (P on the heading
        // error plus the reference's turn rate); its surface speed √2× that
        // turns the robot at ω = √2·h / L.
        let h = input.rotation_command(self.geometry);
        let omega = SQRT_2 * h / self.geometry.lever_mm();
        let twist = Twist { v_mm_s: input.pose.to_robot(v_world), omega_rad_s: omega };
        let surface = self.geometry.inverse(twist);
        let v45 = surface.map(|w| w / SQRT_2);
        ControlOutput { wheel_v_mm_s: scale_to_limit(v45, v_max), rotating: false }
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

    #[test]
    fn drives_toward_the_target_in_the_robot_frame() {
        let path = Path::new(vec![Vec2::ZERO, Vec2::new(1.0, 0.0)]).unwrap();
        let lin = Linearizer::paper();
        let g = WheelGeometry::default();
        // Target straight ahead in world +x; the robot faces +y, so it must go right.
        let input = ControlInput {
            dt_s: 0.015,
            pose: Pose::ORIGIN,
            target: RefPoint::at(Vec2::new(5.0, 0.0), 0.0),
            path: &path,
            progress: Nearest { distance_mm: 0.0, s_mm: 0.0, point: Vec2::ZERO },
            linearizer: &lin,
            gains: Gains::default(),
        };
        let w = Ik::new(g).update(&input).wheel_v_mm_s;
        let t = g.forward(w.map(|v| v * SQRT_2));
        assert!((t.v_mm_s - Vec2::new(10.0, 0.0)).norm() < 1e-9, "{t:?}");
        assert!(t.omega_rad_s.abs() < 1e-12);
    }
}
