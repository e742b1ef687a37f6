//! Mecanum kinematics: the wheels, their diagonal pairs and actuations,
//! and the body twist they make (`docs/method.md` §1).

use serde::{Deserialize, Serialize};

use crate::geometry::Vec2;

/// Wheel names by 0-based index (wheel 1 is index 0).
pub fn wheel_name(index: usize) -> &'static str {
    ["front-right", "front-left", "rear-right", "rear-left"][index & 3]
}

/// Wheel diameter of the paper's robot, mm.
pub const WHEEL_DIAMETER_MM: f64 = 60.0;

/// `√2`, the ratio between a wheel's surface speed and its pair's 45° velocity.
pub const SQRT_2: f64 = std::f64::consts::SQRT_2;

/// The two diagonal wheel pairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Pair {
    /// Wheels 1 and 4; forward drives the robot toward (−1, +1)/√2.
    W1W4,
    /// Wheels 2 and 3; forward drives the robot toward (+1, +1)/√2.
    W2W3,
}

impl Pair {
    /// The pair a wheel (0-based index) belongs to.
    pub const fn of_wheel(index: usize) -> Pair {
        match index {
            0 | 3 => Pair::W1W4,
            _ => Pair::W2W3,
        }
    }

    /// Robot-frame unit direction of the pair driven forward.
    pub fn forward_dir(self) -> Vec2 {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        match self {
            Pair::W1W4 => Vec2::new(-h, h),
            Pair::W2W3 => Vec2::new(h, h),
        }
    }
}

/// The four elementary actuations (paper Fig. 3): a pair, forward or backward.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
    schemars::JsonSchema,
)]
pub enum Actuation {
    /// Wheels 1 and 4 forward.
    #[serde(rename = "W1W4_F")]
    W1W4F,
    /// Wheels 1 and 4 backward.
    #[serde(rename = "W1W4_B")]
    W1W4B,
    /// Wheels 2 and 3 forward.
    #[serde(rename = "W2W3_F")]
    W2W3F,
    /// Wheels 2 and 3 backward.
    #[serde(rename = "W2W3_B")]
    W2W3B,
}

impl Actuation {
    /// All four, in the paper's order (eqs. 9–12).
    pub const ALL: [Actuation; 4] = [Actuation::W1W4F, Actuation::W1W4B, Actuation::W2W3F, Actuation::W2W3B];

    /// Index into arrays ordered like [`Actuation::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The paper's name, e.g. `W2W3_B`.
    pub const fn name(self) -> &'static str {
        match self {
            Actuation::W1W4F => "W1W4_F",
            Actuation::W1W4B => "W1W4_B",
            Actuation::W2W3F => "W2W3_F",
            Actuation::W2W3B => "W2W3_B",
        }
    }

    /// Parses the paper's name.
    pub fn from_name(name: &str) -> Option<Actuation> {
        Actuation::ALL.into_iter().find(|a| a.name() == name)
    }

    /// The actuation a wheel (0-based) uses when turning with the sign of `v`.
    pub fn of_wheel(index: usize, v: f64) -> Actuation {
        let forward = v >= 0.0;
        match (Pair::of_wheel(index), forward) {
            (Pair::W1W4, true) => Actuation::W1W4F,
            (Pair::W1W4, false) => Actuation::W1W4B,
            (Pair::W2W3, true) => Actuation::W2W3F,
            (Pair::W2W3, false) => Actuation::W2W3B,
        }
    }

    /// The pair this actuation drives.
    pub const fn pair(self) -> Pair {
        match self {
            Actuation::W1W4F | Actuation::W1W4B => Pair::W1W4,
            Actuation::W2W3F | Actuation::W2W3B => Pair::W2W3,
        }
    }

    /// +1 forward, −1 backward.
    pub const fn sign(self) -> f64 {
        match self {
            Actuation::W1W4F | Actuation::W2W3F => 1.0,
            Actuation::W1W4B | Actuation::W2W3B => -1.0,
        }
    }

    /// Robot-frame unit direction of the motion this actuation produces.
    pub fn direction(self) -> Vec2 {
        self.pair().forward_dir().scale(self.sign())
    }

    /// Signed duties that drive only this actuation's pair at `pwm`.
    pub fn duties(self, pwm: u8) -> [i16; 4] {
        let d = self.sign() as i16 * pwm as i16;
        match self.pair() {
            Pair::W1W4 => [d, 0, 0, d],
            Pair::W2W3 => [0, d, d, 0],
        }
    }
}

/// Body motion: robot-frame velocity and turn rate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Twist {
    /// Robot-frame velocity, mm/s (x right, y forward).
    pub v_mm_s: Vec2,
    /// Turn rate, rad/s, counter-clockwise positive.
    pub omega_rad_s: f64,
}

/// Wheel placement, the one piece of geometry inverse kinematics needs (LA-G does not).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelGeometry {
    /// Half the distance between front and rear axles, mm.
    pub half_wheelbase_mm: f64,
    /// Half the distance between left and right wheels, mm.
    pub half_track_mm: f64,
}

impl Default for WheelGeometry {
    /// A small robot of the paper's class: 180 mm wheelbase, 210 mm track.
    fn default() -> Self {
        Self { half_wheelbase_mm: 90.0, half_track_mm: 105.0 }
    }
}

impl WheelGeometry {
    /// Each wheel's centre in the robot frame (x right, y forward), mm,
    /// wheel 1 first: 1 front-right, 2 front-left, 3 rear-right, 4 rear-left.
    pub fn positions_mm(&self) -> [[f64; 2]; 4] {
        let (x, y) = (self.half_track_mm, self.half_wheelbase_mm);
        [[x, y], [-x, y], [x, -y], [-x, -y]]
    }

    /// `L` = half wheelbase + half track, the lever arm of rotation.
    pub fn lever_mm(&self) -> f64 {
        self.half_wheelbase_mm + self.half_track_mm
    }

    /// Forward kinematics: wheel surface speeds (mm/s) → body twist.
    pub fn forward(&self, w: [f64; 4]) -> Twist {
        let [w1, w2, w3, w4] = w;
        Twist {
            v_mm_s: Vec2::new((-w1 + w2 + w3 - w4) / 4.0, (w1 + w2 + w3 + w4) / 4.0),
            omega_rad_s: (w1 - w2 + w3 - w4) / (4.0 * self.lever_mm()),
        }
    }

    /// Inverse kinematics: body twist → wheel surface speeds (mm/s).
    pub fn inverse(&self, t: Twist) -> [f64; 4] {
        let (r, f) = (t.v_mm_s.x, t.v_mm_s.y);
        let lw = self.lever_mm() * t.omega_rad_s;
        [f - r + lw, f + r - lw, f + r + lw, f - r - lw]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_move_along_their_diagonals_at_s_over_root_2() {
        let g = WheelGeometry::default();
        let s = 10.0;
        let t = g.forward([s, 0.0, 0.0, s]);
        assert!((t.v_mm_s.norm() - s / SQRT_2).abs() < 1e-12);
        let d = Actuation::W1W4F.direction();
        assert!((t.v_mm_s.scale(1.0 / t.v_mm_s.norm()) - d).norm() < 1e-12);
        assert_eq!(t.omega_rad_s, 0.0);
        let t = g.forward([0.0, -s, -s, 0.0]);
        assert!((t.v_mm_s.scale(SQRT_2 / s) - Actuation::W2W3B.direction()).norm() < 1e-12);
    }

    #[test]
    fn rotation_drives_1_and_3_against_2_and_4() {
        let g = WheelGeometry::default();
        let t = g.forward([5.0, -5.0, 5.0, -5.0]);
        assert!(t.v_mm_s.norm() < 1e-12);
        assert!(t.omega_rad_s > 0.0, "1 and 3 forward turns counter-clockwise");
    }

    #[test]
    fn inverse_undoes_forward() {
        let g = WheelGeometry::default();
        let t = Twist { v_mm_s: Vec2::new(3.0, -7.0), omega_rad_s: 0.05 };
        let back = g.forward(g.inverse(t));
        assert!((back.v_mm_s - t.v_mm_s).norm() < 1e-12);
        assert!((back.omega_rad_s - t.omega_rad_s).abs() < 1e-15);
    }

    #[test]
    fn actuation_names_round_trip() {
        for a in Actuation::ALL {
            assert_eq!(Actuation::from_name(a.name()), Some(a));
            assert_eq!(serde_json::to_string(&a).unwrap(), format!("\"{}\"", a.name()));
        }
        assert_eq!(Actuation::of_wheel(1, -3.0), Actuation::W2W3B);
        assert_eq!(Actuation::W2W3B.duties(60), [0, -60, -60, 0]);
    }
}
