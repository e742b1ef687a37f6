//! Where the robot should be now, and which way it should face: a fixed
//! target (step), one moving along the path at the commanded speed (ramp,
//! the paper's), or one moving at the speed the robot allows there
//! (profile, §4.8) — `docs/method.md` §4.5.
//!
//! A moving target is held on a leash: it does not run more than
//! `max_lead_mm` ahead of the robot, nor on while the robot's heading is
//! more than [`MAX_HEADING_LEAD_DEG`] from the heading reference. While a
//! controller deliberately stops translating (heading priority) or the robot
//! is blocked, the target waits instead of racing ahead; otherwise the robot
//! would later cut straight across the curve to catch up. The heading
//! reference is the path's heading at the target (§4.6).

use serde::{Deserialize, Serialize};

use crate::control::path::Path;
use crate::control::profile::SpeedProfile;
use crate::geometry::{Pose, Vec2, wrap_rad_pi};

/// A moving target waits while the heading is farther than this from its
/// reference, degrees: the robot turns first (at the start of a path that
/// faces elsewhere, at a corner of a tangent path).
pub const MAX_HEADING_LEAD_DEG: f64 = 10.0;

/// Step, ramp or profile.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// One fixed target: the path's end point.
    Step,
    /// A target moving along the path at the commanded speed.
    #[default]
    Ramp,
    /// A target moving at the commanded speed where the robot's limits
    /// allow it: slower in curves and turns, stopping at corners,
    /// accelerating and braking within the robot description's `motion`.
    Profile,
}

impl ReferenceKind {
    /// Every kind.
    pub const ALL: [ReferenceKind; 3] = [ReferenceKind::Step, ReferenceKind::Ramp, ReferenceKind::Profile];

    /// The API name.
    pub const fn name(self) -> &'static str {
        match self {
            ReferenceKind::Step => "step",
            ReferenceKind::Ramp => "ramp",
            ReferenceKind::Profile => "profile",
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
    /// Heading reference, radians counter-clockwise, 0 = facing world +y.
    pub heading_rad: f64,
    /// Its rate of change, rad/s (the feed-forward of a turning path).
    pub heading_rate_rad_s: f64,
}

impl RefPoint {
    /// A target at `pos`, at rest, facing `heading_rad`.
    pub const fn at(pos: Vec2, heading_rad: f64) -> Self {
        Self { pos, vel: Vec2::ZERO, s_mm: 0.0, at_end: false, heading_rad, heading_rate_rad_s: 0.0 }
    }
}

/// A reference generator over one path.
#[derive(Debug, Clone)]
pub struct Reference {
    kind: ReferenceKind,
    speed_mm_s: f64,
    max_lead_mm: f64,
    s_mm: f64,
    v_mm_s: f64,
    profile: Option<SpeedProfile>,
    start_heading_rad: Option<f64>,
    last_t_s: Option<f64>,
}

/// Default leash of the ramp target, mm.
pub const DEFAULT_MAX_LEAD_MM: f64 = 25.0;

impl Reference {
    /// A reference of `kind` at `speed_mm_s`, starting at the path's start.
    pub fn new(kind: ReferenceKind, speed_mm_s: f64, max_lead_mm: f64) -> Self {
        Self {
            kind,
            speed_mm_s,
            max_lead_mm,
            s_mm: 0.0,
            v_mm_s: 0.0,
            profile: None,
            start_heading_rad: None,
            last_t_s: None,
        }
    }

    /// The speed limit a `profile` reference follows.
    pub fn with_profile(mut self, profile: SpeedProfile) -> Self {
        self.profile = Some(profile);
        self
    }

    /// Changes the ramp speed (live tuning).
    pub fn set_speed(&mut self, speed_mm_s: f64) {
        self.speed_mm_s = speed_mm_s;
    }

    /// The target at time `t_s`, with the robot at `robot` (the first
    /// call fixes the heading a `hold` path keeps).
    pub fn update(&mut self, path: &Path, t_s: f64, robot: Pose) -> RefPoint {
        let start = *self.start_heading_rad.get_or_insert(robot.heading_rad);
        let len = path.length_mm();
        let dt = self.last_t_s.map_or(0.0, |t0| (t_s - t0).max(0.0));
        self.last_t_s = Some(t_s);
        if self.kind == ReferenceKind::Step {
            let (heading_rad, _) = path.heading_at(len, start);
            let pos = path.end();
            return RefPoint { s_mm: len, at_end: true, ..RefPoint::at(pos, heading_rad) };
        }
        let lead = (path.point_at(self.s_mm) - robot.pos).norm();
        let (h_now, _) = path.heading_at(self.s_mm, start);
        let facing = wrap_rad_pi(h_now - robot.heading_rad).abs() < MAX_HEADING_LEAD_DEG.to_radians();
        let moving = lead < self.max_lead_mm && facing && self.s_mm < len;
        let v_prev = self.v_mm_s;
        self.v_mm_s = match (&self.profile, moving) {
            (_, false) => 0.0,
            // Live tuning can lower the cruise speed the profile was made for.
            (Some(p), true) if self.kind == ReferenceKind::Profile => {
                p.next_speed(self.s_mm, v_prev, dt).min(self.speed_mm_s)
            }
            (_, true) => self.speed_mm_s,
        };
        if moving {
            self.s_mm = (self.s_mm + self.v_mm_s * dt).min(len);
        }
        let at_end = self.s_mm >= len;
        if at_end {
            self.v_mm_s = 0.0;
        }
        let (heading_rad, per_mm) = path.heading_at(self.s_mm, start);
        RefPoint {
            pos: path.point_at(self.s_mm),
            vel: path.tangent_at(self.s_mm).scale(self.v_mm_s),
            s_mm: self.s_mm,
            at_end,
            heading_rad,
            heading_rate_rad_s: per_mm * self.v_mm_s,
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
        r.update(&p, 0.0, Pose::ORIGIN);
        let q = r.update(&p, 1.0, Pose::ORIGIN);
        assert!((q.pos.x - 20.0).abs() < 1e-9 && (q.vel.x - 20.0).abs() < 1e-9);
        let q = r.update(&p, 10.0, Pose::ORIGIN);
        assert!(q.at_end && q.pos == p.end() && q.vel == Vec2::ZERO);
    }

    #[test]
    fn ramp_waits_for_a_robot_that_falls_behind() {
        let p = line();
        let mut r = Reference::new(ReferenceKind::Ramp, 20.0, 25.0);
        let mut t = 0.0;
        for _ in 0..300 {
            r.update(&p, t, Pose::ORIGIN);
            t += 0.015;
        }
        let q = r.update(&p, t, Pose::ORIGIN);
        assert!(q.s_mm < 25.5 && q.s_mm >= 25.0, "held at the leash: {}", q.s_mm);
        let q = r.update(&p, t + 0.1, Pose { pos: Vec2::new(20.0, 0.0), heading_rad: 0.0 });
        assert!(q.s_mm > 26.0, "resumes once the robot catches up");
    }

    #[test]
    fn the_target_waits_for_the_robot_to_face_its_heading() {
        use crate::control::steering::{HeadingProfile, HeadingTarget};
        let turned = HeadingTarget { s_mm: 0.0, heading_rad: 90f64.to_radians() };
        let p = line().with_heading(HeadingProfile::Targets { targets: vec![turned] });
        let mut r = Reference::new(ReferenceKind::Ramp, 20.0, 25.0);
        r.update(&p, 0.0, Pose::ORIGIN);
        let q = r.update(&p, 1.0, Pose::ORIGIN);
        assert_eq!(q.s_mm, 0.0, "90° off: the target waits");
        assert!((q.heading_rad - turned.heading_rad).abs() < 1e-12);
        let q = r.update(&p, 2.0, Pose { pos: Vec2::ZERO, heading_rad: 85f64.to_radians() });
        assert!(q.s_mm > 0.0, "within 10°: it moves on");
    }

    #[test]
    fn step_is_the_end_point() {
        let q = Reference::new(ReferenceKind::Step, 20.0, 25.0).update(&line(), 0.0, Pose::ORIGIN);
        assert_eq!((q.pos, q.at_end), (Vec2::new(100.0, 0.0), true));
    }
}
