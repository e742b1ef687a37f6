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
//! would later cut straight across the curve to catch up.
//!
//! The heading reference is the path's heading **where the robot is** —
//! at its projection on the path, not at the target ahead of it (§4.6): a
//! target that leads by 25 mm on a curve of radius 80 mm would ask for a
//! heading 18° ahead of the one the path has at the robot, and a waypoint's
//! heading would be reached before the waypoint.

use serde::{Deserialize, Serialize};

use crate::control::path::Path;
use crate::control::profile::SpeedProfile;
use crate::geometry::{Pose, Vec2, wrap_rad_pi};

/// A moving target waits while the heading is farther than this from its
/// reference, degrees: the robot turns first (at a corner of a tangent
/// path; a large disturbance).
pub const MAX_HEADING_LEAD_DEG: f64 = 10.0;

/// At the start the target waits until the robot faces the path's heading
/// within this, degrees: a path that starts facing elsewhere begins with
/// a turn on the spot that ends before the robot sets off, rather than
/// one it finishes on the way.
pub const START_HEADING_LEAD_DEG: f64 = 3.0;

/// Step, ramp, profile — or `auto`, the one the path's shape asks for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// One fixed target: the path's end point.
    Step,
    /// A target moving along the path at the commanded speed.
    Ramp,
    /// A target moving at the commanded speed where the robot's limits
    /// allow it: slower in curves and turns, stopping at corners,
    /// accelerating and braking within the robot description's `motion`.
    Profile,
    /// The default: `profile` for a path that turns the robot (`heading`
    /// tangent or waypoints) or is `smooth`, `ramp` for the others (the
    /// paper's shapes, faced one way). A run records the one it used.
    #[default]
    Auto,
}

impl ReferenceKind {
    /// Every kind.
    pub const ALL: [ReferenceKind; 4] =
        [ReferenceKind::Step, ReferenceKind::Ramp, ReferenceKind::Profile, ReferenceKind::Auto];

    /// The API name.
    pub const fn name(self) -> &'static str {
        match self {
            ReferenceKind::Step => "step",
            ReferenceKind::Ramp => "ramp",
            ReferenceKind::Profile => "profile",
            ReferenceKind::Auto => "auto",
        }
    }

    /// The reference a run of `path` uses: `auto` resolved by the path's
    /// shape ([`AutoReference`]), any other kind as it is.
    pub fn resolve(self, path: &Path) -> ReferenceKind {
        match self {
            ReferenceKind::Auto => {
                AutoReference::for_shape(path.heading().steers(), path.is_curve()).reference
            }
            k => k,
        }
    }

    /// Parses the API name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// What `auto` picks for a path, and why (`GET /api/paths/{id}`, the Run tab).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct AutoReference {
    /// `profile` or `ramp`.
    pub reference: ReferenceKind,
    /// Why, in words.
    pub why: &'static str,
}

impl AutoReference {
    /// For a path that turns the robot (`steers`: a heading that is not
    /// `hold`) or is a smooth curve: `profile`, whose speed respects the
    /// turn and the curvature; else the paper's `ramp`.
    pub const fn for_shape(steers: bool, curve: bool) -> Self {
        match (steers, curve) {
            (true, _) => AutoReference {
                reference: ReferenceKind::Profile,
                why: "the path turns the robot: profile, whose speed leaves the wheels room to turn",
            },
            (false, true) => AutoReference {
                reference: ReferenceKind::Profile,
                why: "a smooth curve: profile, whose speed follows the curvature",
            },
            (false, false) => AutoReference {
                reference: ReferenceKind::Ramp,
                why: "the robot holds its heading on straight segments or a preset: ramp, at one speed",
            },
        }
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
    profile: Option<std::sync::Arc<SpeedProfile>>,
    start_heading_rad: Option<f64>,
    last_t_s: Option<f64>,
    /// The robot's last projection, mm, and its speed along the path, mm/s.
    robot_s_mm: Option<f64>,
    robot_speed_mm_s: f64,
}

/// Time constant of the robot's speed along the path, s: the heading
/// reference's rate is ψ'(s)·ṡ at the robot, and ṡ from one tick's
/// progress is quantised by the samples behind it.
const ROBOT_SPEED_TAU_S: f64 = 0.1;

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
            robot_s_mm: None,
            robot_speed_mm_s: 0.0,
        }
    }

    /// The speed limit a `profile` reference follows.
    pub fn with_profile(mut self, profile: impl Into<std::sync::Arc<SpeedProfile>>) -> Self {
        self.profile = Some(profile.into());
        self
    }

    /// Changes the ramp speed (live tuning).
    pub fn set_speed(&mut self, speed_mm_s: f64) {
        self.speed_mm_s = speed_mm_s;
    }

    /// The heading the robot started with (once the first target was asked for).
    pub fn start_heading_rad(&self) -> Option<f64> {
        self.start_heading_rad
    }

    /// The target at time `t_s`, with the robot at `robot`, `robot_s_mm`
    /// along the path (its projection); the first call fixes the heading a
    /// `hold` path keeps.
    pub fn update(&mut self, path: &Path, t_s: f64, robot: Pose, robot_s_mm: f64) -> RefPoint {
        let start = *self.start_heading_rad.get_or_insert(robot.heading_rad);
        let len = path.length_mm();
        let dt = self.last_t_s.map_or(0.0, |t0| (t_s - t0).max(0.0));
        self.last_t_s = Some(t_s);
        // Where the robot is, the path asks for this heading, and it
        // changes as fast as the robot moves along: ψ'(s)·ṡ (§4.6).
        let robot_s_mm = robot_s_mm.clamp(0.0, len);
        if dt > 0.0 {
            let ds_dt = (robot_s_mm - self.robot_s_mm.unwrap_or(robot_s_mm)) / dt;
            self.robot_speed_mm_s += (ds_dt - self.robot_speed_mm_s) * dt / (ROBOT_SPEED_TAU_S + dt);
        }
        self.robot_s_mm = Some(robot_s_mm);
        let (heading_rad, per_mm) = path.heading_at(robot_s_mm, start);
        let heading_rate_rad_s = per_mm * self.robot_speed_mm_s;
        if self.kind == ReferenceKind::Step {
            let pos = path.end();
            return RefPoint {
                s_mm: len,
                at_end: true,
                heading_rate_rad_s,
                ..RefPoint::at(pos, heading_rad)
            };
        }
        let lead = (path.point_at(self.s_mm) - robot.pos).norm();
        let gate_deg = if self.s_mm > 0.0 { MAX_HEADING_LEAD_DEG } else { START_HEADING_LEAD_DEG };
        let facing = wrap_rad_pi(heading_rad - robot.heading_rad).abs() < gate_deg.to_radians();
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
        RefPoint {
            pos: path.point_at(self.s_mm),
            vel: path.tangent_at(self.s_mm).scale(self.v_mm_s),
            s_mm: self.s_mm,
            at_end,
            heading_rad,
            heading_rate_rad_s,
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
        r.update(&p, 0.0, Pose::ORIGIN, 0.0);
        let q = r.update(&p, 1.0, Pose::ORIGIN, 0.0);
        assert!((q.pos.x - 20.0).abs() < 1e-9 && (q.vel.x - 20.0).abs() < 1e-9);
        let q = r.update(&p, 10.0, Pose::ORIGIN, 0.0);
        assert!(q.at_end && q.pos == p.end() && q.vel == Vec2::ZERO);
    }

    #[test]
    fn ramp_waits_for_a_robot_that_falls_behind() {
        let p = line();
        let mut r = Reference::new(ReferenceKind::Ramp, 20.0, 25.0);
        let mut t = 0.0;
        for _ in 0..300 {
            r.update(&p, t, Pose::ORIGIN, 0.0);
            t += 0.015;
        }
        let q = r.update(&p, t, Pose::ORIGIN, 0.0);
        assert!(q.s_mm < 25.5 && q.s_mm >= 25.0, "held at the leash: {}", q.s_mm);
        let q = r.update(&p, t + 0.1, Pose { pos: Vec2::new(20.0, 0.0), heading_rad: 0.0 }, 20.0);
        assert!(q.s_mm > 26.0, "resumes once the robot catches up");
    }

    #[test]
    fn the_target_waits_for_the_robot_to_face_its_heading() {
        use crate::control::steering::{HeadingProfile, HeadingTarget};
        let turned = HeadingTarget { s_mm: 0.0, heading_rad: 90f64.to_radians() };
        let p = line().with_heading(HeadingProfile::Targets { targets: vec![turned] });
        let mut r = Reference::new(ReferenceKind::Ramp, 20.0, 1e9);
        r.update(&p, 0.0, Pose::ORIGIN, 0.0);
        let q = r.update(&p, 1.0, Pose::ORIGIN, 0.0);
        assert_eq!(q.s_mm, 0.0, "90° off: the target waits");
        assert!((q.heading_rad - turned.heading_rad).abs() < 1e-12);
        let q = r.update(&p, 2.0, Pose { pos: Vec2::ZERO, heading_rad: 85f64.to_radians() }, 0.0);
        assert_eq!(q.s_mm, 0.0, "5° off at the start: it still waits");
        let q = r.update(&p, 3.0, Pose { pos: Vec2::ZERO, heading_rad: 88f64.to_radians() }, 0.0);
        assert!(q.s_mm > 0.0, "within 3° at the start: it sets off");
        let q = r.update(&p, 4.0, Pose { pos: Vec2::ZERO, heading_rad: 82f64.to_radians() }, 0.0);
        assert!(q.s_mm > 20.0, "under way, within 10°: it moves on");
        let q2 = r.update(&p, 5.0, Pose { pos: Vec2::ZERO, heading_rad: 75f64.to_radians() }, 0.0);
        assert_eq!(q2.s_mm, q.s_mm, "15° off: it waits again");
    }

    #[test]
    fn step_is_the_end_point() {
        let q = Reference::new(ReferenceKind::Step, 20.0, 25.0).update(&line(), 0.0, Pose::ORIGIN, 0.0);
        assert_eq!((q.pos, q.at_end), (Vec2::new(100.0, 0.0), true));
    }

    /// `docs/method.md` §4.6's worked example: a tight loop (the clockwise
    /// circle of radius 80 mm through the origin, facing along it), the
    /// robot at s = 100 mm while the target has run 25 mm ahead.
    #[test]
    fn worked_example_the_heading_is_the_paths_where_the_robot_is() {
        use crate::control::path::Preset;
        use crate::control::profile::{ProfileLimits, SpeedProfile};
        use crate::control::steering::HeadingProfile;
        let r_mm = 80.0;
        let p = Preset::Circle { radius_mm: r_mm }
            .build()
            .unwrap()
            .with_heading(HeadingProfile::Tangent { offset_rad: 0.0 });
        // Clockwise from facing +y: the path's heading is −s/R.
        let at = |s: f64| Pose { pos: p.point_at(s), heading_rad: -s / r_mm };
        let mut r = Reference::new(ReferenceKind::Ramp, 20.0, 25.0);
        let mut t = 0.0;
        // The robot keeps up with the target to s = 100 mm, then stops there.
        let mut q = r.update(&p, t, at(0.0), 0.0);
        while q.s_mm < 100.0 {
            t += 0.015;
            q = r.update(&p, t, at(q.s_mm), q.s_mm);
        }
        let stopped = q.s_mm;
        for _ in 0..400 {
            t += 0.015;
            q = r.update(&p, t, at(stopped), stopped);
        }
        assert!((stopped - 100.0).abs() < 0.5, "{stopped}");
        assert!((q.s_mm - stopped - 25.0).abs() < 1.0, "the target waits on its leash: {}", q.s_mm);
        // ψ(100) = −71.62°, not ψ(125) = −89.52° at the target: 17.9° apart.
        let expect = -(stopped / r_mm).to_degrees();
        assert!(
            (q.heading_rad.to_degrees() - expect).abs() < 0.1,
            "{} vs {expect}",
            q.heading_rad.to_degrees()
        );
        assert!((100f64 / r_mm - 125.0 / r_mm).to_degrees().abs() - 17.9 < 0.01);
        assert!(q.heading_rate_rad_s.abs() < 1e-6, "a robot that does not move along asks for no turn rate");
        // Moving along at 10 mm/s, the rate is ψ'·ṡ = −(1/80 rad/mm)·10 mm/s = −0.125 rad/s.
        let mut s = stopped;
        for _ in 0..100 {
            t += 0.015;
            s += 10.0 * 0.015;
            q = r.update(&p, t, at(s), s);
        }
        assert!((q.heading_rate_rad_s + 0.125).abs() < 0.002, "{}", q.heading_rate_rad_s);
        // The profile leaves the wheels room for that turn: with v_max 37
        // mm/s and L = 195 mm, 0.75·37/(1 + 195/(80·√2)) = 10.19 mm/s.
        let limits = ProfileLimits {
            speed_mm_s: 20.0,
            accel_mm_s2: 40.0,
            lateral_accel_mm_s2: 20.0,
            v_max_mm_s: 37.0,
            lever_mm: 195.0,
        };
        let prof = SpeedProfile::new(&p, limits, |s| p.heading_at(s, 0.0).1);
        let v = prof.speed_at(p.length_mm() / 2.0);
        assert!((v - 10.19).abs() < 0.05, "{v}");
    }
}
