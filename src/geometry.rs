//! Frames, poses and the heading convention — written once, used everywhere.
//!
//! - **World frame**: x to the right (east), y up (north), millimetres; the
//!   origin is wherever localization was last reset (the robot's start).
//! - **Robot frame**: x to the robot's right, y forward, origin at the robot's
//!   centre (mouse 1).
//! - **Heading** `heading_rad`: the angle of the robot frame in the world frame,
//!   **counter-clockwise positive**, 0 when the robot faces world +y. The API
//!   reports it in degrees (`heading_deg`), also counter-clockwise.
//! - The paper (`docs/method.md` §2, §4) measures heading **clockwise**: its ψ is
//!   [`Pose::psi_deg`] = −heading, in [−180°, 180°). Only the LA-G angle θ uses it.

use serde::{Deserialize, Serialize};

/// A point or vector in millimetres.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Vec2 {
    /// x in mm.
    pub x: f64,
    /// y in mm.
    pub y: f64,
}

impl Vec2 {
    /// The zero vector.
    pub const ZERO: Vec2 = Vec2 { x: 0.0, y: 0.0 };

    /// A vector from its components.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Unit vector at `angle_rad` counter-clockwise from +x.
    pub fn from_angle(angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self { x: c, y: s }
    }

    /// Euclidean length.
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }

    /// Dot product.
    pub fn dot(self, o: Vec2) -> f64 {
        self.x * o.x + self.y * o.y
    }

    /// z of the 3-D cross product.
    pub fn cross(self, o: Vec2) -> f64 {
        self.x * o.y - self.y * o.x
    }

    /// Rotated counter-clockwise by `angle_rad`.
    pub fn rotated(self, angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self { x: c * self.x - s * self.y, y: s * self.x + c * self.y }
    }

    /// Angle counter-clockwise from +x, in (−π, π].
    pub fn angle(self) -> f64 {
        self.y.atan2(self.x)
    }

    /// `self * k`.
    pub fn scale(self, k: f64) -> Self {
        Self { x: self.x * k, y: self.y * k }
    }

    /// The same direction, shortened to at most `max_norm` long.
    pub fn clamped(self, max_norm: f64) -> Self {
        let n = self.norm();
        if n > max_norm { self.scale(max_norm / n) } else { self }
    }

    /// Whether both components are finite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

impl std::ops::Add for Vec2 {
    type Output = Vec2;
    fn add(self, o: Vec2) -> Vec2 {
        Vec2 { x: self.x + o.x, y: self.y + o.y }
    }
}

impl std::ops::Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2 { x: self.x - o.x, y: self.y - o.y }
    }
}

impl std::ops::AddAssign for Vec2 {
    fn add_assign(&mut self, o: Vec2) {
        self.x += o.x;
        self.y += o.y;
    }
}

/// The robot's pose in the world frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Pose {
    /// Position of the robot's centre, mm.
    pub pos: Vec2,
    /// Heading, radians, counter-clockwise positive, 0 = facing world +y.
    pub heading_rad: f64,
}

impl Pose {
    /// The origin, facing +y.
    pub const ORIGIN: Pose = Pose { pos: Vec2::ZERO, heading_rad: 0.0 };

    /// Heading in degrees, counter-clockwise, wrapped to [−180°, 180°).
    pub fn heading_deg(&self) -> f64 {
        wrap_deg_180(self.heading_rad.to_degrees())
    }

    /// The paper's ψ: heading in degrees, **clockwise** positive, in [−180°, 180°).
    pub fn psi_deg(&self) -> f64 {
        wrap_deg_180(-self.heading_rad.to_degrees())
    }

    /// A robot-frame vector expressed in the world frame.
    pub fn to_world(&self, v_robot: Vec2) -> Vec2 {
        v_robot.rotated(self.heading_rad)
    }

    /// A world-frame vector expressed in the robot frame.
    pub fn to_robot(&self, v_world: Vec2) -> Vec2 {
        v_world.rotated(-self.heading_rad)
    }
}

/// Wraps degrees to [0°, 360°).
pub fn wrap_deg_360(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    // rem_euclid can round up to exactly 360.0 for tiny negative inputs.
    if w >= 360.0 { 0.0 } else { w }
}

/// Wraps degrees to [−180°, 180°).
pub fn wrap_deg_180(deg: f64) -> f64 {
    wrap_deg_360(deg + 180.0) - 180.0
}

/// Wraps radians to [−π, π).
pub fn wrap_rad_pi(rad: f64) -> f64 {
    wrap_deg_180(rad.to_degrees()).to_radians()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_conventions() {
        let p = Pose { pos: Vec2::ZERO, heading_rad: 10f64.to_radians() };
        assert!((p.heading_deg() - 10.0).abs() < 1e-12);
        assert!((p.psi_deg() + 10.0).abs() < 1e-12);
        // Facing +y at heading 0: robot forward is world +y, robot right is world +x.
        let p0 = Pose::ORIGIN;
        assert_eq!(p0.to_world(Vec2::new(0.0, 1.0)), Vec2::new(0.0, 1.0));
        // Turned 90° counter-clockwise: robot forward points to world −x.
        let p90 = Pose { pos: Vec2::ZERO, heading_rad: std::f64::consts::FRAC_PI_2 };
        let f = p90.to_world(Vec2::new(0.0, 1.0));
        assert!((f.x + 1.0).abs() < 1e-12 && f.y.abs() < 1e-12);
        let back = p90.to_robot(f);
        assert!((back.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn wrapping() {
        assert_eq!(wrap_deg_360(-1e-18), 0.0);
        assert_eq!(wrap_deg_360(360.0), 0.0);
        assert_eq!(wrap_deg_360(-90.0), 270.0);
        assert_eq!(wrap_deg_180(180.0), -180.0);
        assert_eq!(wrap_deg_180(-180.0), -180.0);
        assert!((wrap_deg_180(190.0) + 170.0).abs() < 1e-12);
    }
}
