//! Where the robot should be now: a fixed target (step) or one moving along
//! the path (ramp) — `docs/method.md` §4.5.
//!
//! The ramp's target advances at the commanded speed but is held on a leash:
//! it does not run more than `max_lead_mm` ahead of the robot. While a
//! controller deliberately stops translating (heading priority) or the robot
//! is blocked, the target waits instead of racing ahead; otherwise the robot
//! would later cut straight across the curve to catch up.

use serde::{Deserialize, Serialize};

use crate::control::path::Path;
use crate::geometry::Vec2;

/// Step or ramp.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// One fixed target: the path's end point.
    Step,
    /// A target moving along the path at the commanded speed.
    #[default]
    Ramp,
}

impl ReferenceKind {
    /// Both kinds.
    pub const ALL: [ReferenceKind; 2] = [ReferenceKind::Step, ReferenceKind::Ramp];

    /// The API name.
    pub const fn name(self) -> &'static str {
        match self {
            ReferenceKind::Step => "step",
            ReferenceKind::Ramp => "ramp",
        }
    }

    /// Parses the API name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// The reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPoint {
    /// Target position, mm.
    pub pos: Vec2,
    /// Target velocity, mm/s (zero for a step).
    pub vel: Vec2,
    /// Arc length of the target along the path, mm.
    pub s_mm: f64,
    /// The target has reached the end of the path.
    pub at_end: bool,
}

/// A reference generator over one path.
#[derive(Debug, Clone)]
pub struct Reference {
    kind: ReferenceKind,
    speed_mm_s: f64,
    max_lead_mm: f64,
    s_mm: f64,
    last_t_s: Option<f64>,
}

/// Default leash of the ramp target, mm.
pub const DEFAULT_MAX_LEAD_MM: f64 = 25.0;

impl Reference {
    /// A reference of `kind` at `speed_mm_s`, starting at the path's start.
    pub fn new(kind: ReferenceKind, speed_mm_s: f64, max_lead_mm: f64) -> Self {
        Self { kind, speed_mm_s, max_lead_mm, s_mm: 0.0, last_t_s: None }
    }

    /// Changes the ramp speed (live tuning).
    pub fn set_speed(&mut self, speed_mm_s: f64) {
        self.speed_mm_s = speed_mm_s;
    }

    /// The target at time `t_s`, with the robot at `robot`.
    pub fn update(&mut self, path: &Path, t_s: f64, robot: Vec2) -> RefPoint {
        let len = path.length_mm();
        match self.kind {
            ReferenceKind::Step => RefPoint { pos: path.end(), vel: Vec2::ZERO, s_mm: len, at_end: true },
            ReferenceKind::Ramp => {
                let dt = self.last_t_s.map_or(0.0, |t0| (t_s - t0).max(0.0));
                self.last_t_s = Some(t_s);
                let lead = (path.point_at(self.s_mm) - robot).norm();
                let moving = lead < self.max_lead_mm && self.s_mm < len;
                if moving {
                    self.s_mm = (self.s_mm + self.speed_mm_s * dt).min(len);
                }
                let at_end = self.s_mm >= len;
                let vel = if at_end || !moving {
                    Vec2::ZERO
                } else {
                    path.tangent_at(self.s_mm).scale(self.speed_mm_s)
                };
                RefPoint { pos: path.point_at(self.s_mm), vel, s_mm: self.s_mm, at_end }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line() -> Path {
        Path::new(vec![Vec2::ZERO, Vec2::new(100.0, 0.0)]).unwrap()
    }

    #[test]
    fn ramp_moves_at_speed_and_stops_at_the_end() {
        let p = line();
        let mut r = Reference::new(ReferenceKind::Ramp, 20.0, 1e9);
        r.update(&p, 0.0, Vec2::ZERO);
        let q = r.update(&p, 1.0, Vec2::ZERO);
        assert!((q.pos.x - 20.0).abs() < 1e-9 && (q.vel.x - 20.0).abs() < 1e-9);
        let q = r.update(&p, 10.0, Vec2::ZERO);
        assert!(q.at_end && q.pos == p.end() && q.vel == Vec2::ZERO);
    }

    #[test]
    fn ramp_waits_for_a_robot_that_falls_behind() {
        let p = line();
        let mut r = Reference::new(ReferenceKind::Ramp, 20.0, 25.0);
        let mut t = 0.0;
        for _ in 0..300 {
            r.update(&p, t, Vec2::ZERO);
            t += 0.015;
        }
        let q = r.update(&p, t, Vec2::ZERO);
        assert!(q.s_mm < 25.5 && q.s_mm >= 25.0, "held at the leash: {}", q.s_mm);
        let q = r.update(&p, t + 0.1, Vec2::new(20.0, 0.0));
        assert!(q.s_mm > 26.0, "resumes once the robot catches up");
    }

    #[test]
    fn step_is_the_end_point() {
        let q = Reference::new(ReferenceKind::Step, 20.0, 25.0).update(&line(), 0.0, Vec2::ZERO);
        assert_eq!((q.pos, q.at_end), (Vec2::new(100.0, 0.0), true));
    }
}
