//! Speed along a path that respects the robot: limited by curvature
//! (lateral acceleration), by the wheel speed a turn leaves free, and by
//! acceleration and deceleration along the arc (`docs/method.md` §4.8).
//!
//! The limit is computed once per run at the path's vertices: the cruise
//! speed, √(a_lat/κ) where the path bends, and v_max/(1 + |ψ'|·L/√2) where
//! the heading turns (a rotation at ψ'·v takes ψ'·v·L/√2 of each wheel's
//! speed; [`FEEDBACK_SHARE`] of v_max is shared out, the rest is left to
//! the feedback). A vertex that turns more than [`CORNER_DEG`] is a corner: the
//! robot stops there. A forward and a backward pass then bound v² to grow
//! by at most 2·a per mm, so v² is linear in s between vertices — a
//! trapezoid on a straight line, the curve's envelope elsewhere.

use super::path::Path;
use crate::geometry::wrap_rad_pi;
use crate::robot::SQRT_2;

/// A vertex that turns the path more than this is a corner to stop at, degrees.
pub const CORNER_DEG: f64 = 15.0;

/// Share of the wheel limit the reference may use for translation and
/// turn together: the rest is left to the feedback that corrects errors.
pub const FEEDBACK_SHARE: f64 = 0.75;

/// Vertices on each side whose curvature also bounds a vertex's speed.
const NEIGHBOURS: usize = 3;

/// Largest spacing of the profile's knots, mm (longer paths: see [`MAX_KNOTS`]).
const GRID_MM: f64 = 2.0;

/// Knots the grid adds at most, besides the path's vertices.
const MAX_KNOTS: f64 = 200_000.0;

/// The limits a profile respects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileLimits {
    /// Cruise speed, mm/s.
    pub speed_mm_s: f64,
    /// Along-track acceleration and deceleration, mm/s².
    pub accel_mm_s2: f64,
    /// Lateral (centripetal) acceleration, mm/s².
    pub lateral_accel_mm_s2: f64,
    /// Largest wheel command, mm/s (45° pair velocity).
    pub v_max_mm_s: f64,
    /// Lever of rotation L = half wheelbase + half track, mm.
    pub lever_mm: f64,
}

/// The speed limit along one path.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedProfile {
    s_mm: Vec<f64>,
    v2: Vec<f64>,
    accel_mm_s2: f64,
}

impl SpeedProfile {
    /// The profile of `path`; `heading_rate(s)` is the heading's change per
    /// mm of arc there, rad/mm.
    pub fn new(path: &Path, limits: ProfileLimits, heading_rate: impl Fn(f64) -> f64) -> Self {
        let pts = path.points();
        let vs = path.vertex_s_mm();
        let n = pts.len();
        let cruise = limits.speed_mm_s.max(0.0);
        // Curvature at each vertex (infinite at a corner), then the limit
        // it sets, from the largest curvature of the vertex and its
        // NEIGHBOURS on each side: a sampled curve's vertices are unevenly
        // spaced, and one turn estimate alone can fall below the curve's own.
        let kappa: Vec<f64> = (0..n)
            .map(|i| {
                if i == 0 || i + 1 >= n {
                    return 0.0;
                }
                let (a, b) = (pts[i] - pts[i - 1], pts[i + 1] - pts[i]);
                let turn = wrap_rad_pi(b.angle() - a.angle()).abs();
                if turn > CORNER_DEG.to_radians() {
                    f64::INFINITY
                } else {
                    turn / (0.5 * (a.norm() + b.norm()))
                }
            })
            .collect();
        let at_vertex = |i: usize| -> f64 {
            if i == 0 || i + 1 >= n || kappa[i].is_infinite() {
                return 0.0;
            }
            let near = &kappa[i.saturating_sub(NEIGHBOURS)..(i + NEIGHBOURS + 1).min(n)];
            let k = near.iter().copied().filter(|k| k.is_finite()).fold(kappa[i], f64::max);
            if k > 0.0 { cruise.min((limits.lateral_accel_mm_s2 / k).sqrt()) } else { cruise }
        };
        // A grid of at most GRID_MM between knots, so that a long segment
        // can hold the ramps of its trapezoid.
        let grid = GRID_MM.max(path.length_mm() / MAX_KNOTS);
        let (mut s, mut v) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for i in 0..n {
            if i > 0 {
                let steps = ((vs[i] - vs[i - 1]) / grid).ceil().max(1.0) as usize;
                for k in 1..steps {
                    s.push(vs[i - 1] + (vs[i] - vs[i - 1]) * k as f64 / steps as f64);
                    v.push(cruise);
                }
            }
            s.push(vs[i]);
            v.push(at_vertex(i));
        }
        let turn_limit = |s: f64| {
            FEEDBACK_SHARE * limits.v_max_mm_s / (1.0 + heading_rate(s).abs() * limits.lever_mm / SQRT_2)
        };
        for (v, s) in v.iter_mut().zip(&s) {
            *v = v.min(turn_limit(*s));
        }
        let n = s.len();
        let a2 = 2.0 * limits.accel_mm_s2.max(0.0);
        for i in 1..n {
            v[i] = v[i].min((v[i - 1] * v[i - 1] + a2 * (s[i] - s[i - 1])).sqrt());
        }
        for i in (0..n.saturating_sub(1)).rev() {
            v[i] = v[i].min((v[i + 1] * v[i + 1] + a2 * (s[i + 1] - s[i])).sqrt());
        }
        Self { s_mm: s, v2: v.iter().map(|x| x * x).collect(), accel_mm_s2: limits.accel_mm_s2 }
    }

    /// The speed limit at arc length `s_mm`, mm/s.
    pub fn speed_at(&self, s_mm: f64) -> f64 {
        let n = self.s_mm.len();
        if n < 2 {
            return 0.0;
        }
        let i = self.s_mm.partition_point(|&c| c <= s_mm).clamp(1, n - 1);
        let (s0, s1) = (self.s_mm[i - 1], self.s_mm[i]);
        let k = if s1 > s0 { ((s_mm - s0) / (s1 - s0)).clamp(0.0, 1.0) } else { 1.0 };
        (self.v2[i - 1] + k * (self.v2[i] - self.v2[i - 1])).max(0.0).sqrt()
    }

    /// Along-track acceleration limit, mm/s².
    pub fn accel_mm_s2(&self) -> f64 {
        self.accel_mm_s2
    }

    /// The limit for a step from `s0_mm` to `s1_mm`: the limit where it
    /// ends, or 0 if it would pass a knot where the reference must stop (a
    /// corner, the end).
    fn step_limit(&self, s0_mm: f64, s1_mm: f64) -> f64 {
        let (a, b) = (self.s_mm.partition_point(|&c| c <= s0_mm), self.s_mm.partition_point(|&c| c < s1_mm));
        let passed = self.v2.get(a..b.max(a)).unwrap_or(&[]);
        if passed.iter().any(|v2| *v2 <= 0.0) { 0.0 } else { self.speed_at(s1_mm) }
    }

    /// The next speed of a reference moving at `v_mm_s` from `s_mm` for
    /// `dt_s`, which then moves it `v·dt_s`: no faster than the
    /// acceleration allows, and no faster than the limit where that step
    /// ends (so braking follows the limit, not one step behind it). The
    /// limit is 0 at the start, at corners and at the end, and a step never
    /// passes a corner: it ends short of it, and a creep of `a·dt/2` lets
    /// the reference set off from the start and go through each corner.
    /// (Judged only where the step ended, a step could jump a corner of a
    /// sampled curve's cusp at the speed of the straight beyond it: found
    /// by the spline property test, 23 mm/s² against a 20 mm/s² limit.)
    pub fn next_speed(&self, s_mm: f64, v_mm_s: f64, dt_s: f64) -> f64 {
        let up = v_mm_s + self.accel_mm_s2 * dt_s;
        let creep = 0.5 * self.accel_mm_s2 * dt_s;
        if up <= self.step_limit(s_mm, s_mm + up * dt_s) {
            return up;
        }
        // The largest v ≤ up within the limit of its step, by bisection.
        let (mut lo, mut hi) = (0.0, up);
        for _ in 0..24 {
            let mid = 0.5 * (lo + hi);
            if mid <= self.step_limit(s_mm, s_mm + mid * dt_s) { lo = mid } else { hi = mid }
        }
        lo.max(creep.min(up))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec2;

    fn limits() -> ProfileLimits {
        ProfileLimits {
            speed_mm_s: 20.0,
            accel_mm_s2: 40.0,
            lateral_accel_mm_s2: 20.0,
            v_max_mm_s: 37.0,
            lever_mm: 150.0,
        }
    }

    #[test]
    fn a_line_is_a_trapezoid() {
        let p = Path::new(vec![Vec2::ZERO, Vec2::new(100.0, 0.0)]).unwrap();
        let prof = SpeedProfile::new(&p, limits(), |_| 0.0);
        assert_eq!(prof.speed_at(0.0), 0.0);
        assert!((prof.speed_at(50.0) - 20.0).abs() < 1e-9, "cruise in the middle");
        // v² = 2·a·s: 20 mm/s is reached 5 mm in.
        assert!((prof.speed_at(2.5) - (2.0 * 40.0 * 2.5f64).sqrt()).abs() < 1e-9);
        assert_eq!(prof.speed_at(100.0), 0.0);
    }

    #[test]
    fn corners_stop_curves_slow_turns_slow() {
        let sq = Path::new(vec![Vec2::ZERO, Vec2::new(100.0, 0.0), Vec2::new(100.0, 100.0)]).unwrap();
        let prof = SpeedProfile::new(&sq, limits(), |_| 0.0);
        assert_eq!(prof.speed_at(100.0), 0.0, "a 90° corner is a stop");
        // Creeping up to it, the next step would end where the limit is
        // 1.0 mm/s again: it goes through at the creep, not at 0.9 mm/s.
        let v = prof.next_speed(99.999, 0.3, 0.015);
        assert!((v - 0.3).abs() < 1e-9, "through the corner at {v} mm/s");
        let circle = crate::control::path::Preset::Circle { radius_mm: 10.0 }.build().unwrap();
        let prof = SpeedProfile::new(&circle, limits(), |_| 0.0);
        let v = prof.speed_at(30.0);
        assert!((v - (20.0f64 * 10.0).sqrt()).abs() < 0.1, "√(a_lat·r) = 14.1 mm/s on r = 10 mm: {v}");
        let line = Path::new(vec![Vec2::ZERO, Vec2::new(1000.0, 0.0)]).unwrap();
        let turning = SpeedProfile::new(&line, limits(), |_| 0.01);
        let v = turning.speed_at(500.0);
        assert!(
            (v - FEEDBACK_SHARE * 37.0 / (1.0 + 1.5 / SQRT_2)).abs() < 1e-9,
            "wheel speed left by the turn: {v}"
        );
    }

    #[test]
    fn a_reference_starts_from_rest() {
        let p = Path::new(vec![Vec2::ZERO, Vec2::new(100.0, 0.0)]).unwrap();
        let prof = SpeedProfile::new(&p, limits(), |_| 0.0);
        let v = prof.next_speed(0.0, 0.0, 0.015);
        assert!((v - 0.6).abs() < 1e-9, "{v}");
        let v = prof.next_speed(99.999, 0.4, 0.015);
        assert!(v > 0.0, "it creeps up to the end, where the limit is 0");
    }

    use crate::control::reference::{Reference, ReferenceKind};
    use crate::control::route::{HeadingSpec, from_waypoints};
    use crate::geometry::Pose;
    use proptest::prelude::*;

    /// Ticks the positions are differenced over: 0.15 s, a few vertices
    /// of the sampled curve.
    const WINDOW: usize = 10;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]
        /// A profiled reference on a spline through random waypoints: its
        /// along-track and lateral accelerations, measured from where the
        /// reference is every 15 ms, stay within the limits, and it reaches
        /// the end. The measure is a second difference over 0.15 s of a
        /// curve sampled every 1 mm; 10 % covers its discretisation (1000
        /// cases at 5 % found at worst 21.1 mm/s² against 20). 96 cases here
        /// keep the test command short; `PROPTEST_CASES` does not override
        /// an explicit count, so edit it to search wider.
        #[test]
        fn a_spline_reference_respects_the_limits(
            raw in prop::collection::vec((-300.0f64..300.0, -300.0f64..300.0), 3..8),
            tangent in any::<bool>(),
        ) {
            let wp: Vec<Vec2> = raw.iter().map(|&(x, y)| Vec2::new(x, y)).collect();
            let heading = if tangent { HeadingSpec::Tangent { offset_deg: 0.0 } } else { HeadingSpec::Hold };
            let path = from_waypoints(&wp, true, &heading).unwrap();
            let lim = limits();
            let prof = SpeedProfile::new(&path, lim, |s| path.heading_at(s, 0.0).1);
            let mut r = Reference::new(ReferenceKind::Profile, lim.speed_mm_s, 25.0).with_profile(prof);
            let dt = 0.015;
            let (mut pos, mut at) = (Vec::new(), Vec::new());
            let mut pose = Pose { pos: path.start(), heading_rad: path.heading_at(0.0, 0.0).0 };
            let max_ticks = (4.0 * path.length_mm() / 1.0 / dt) as usize + 2000;
            let mut arrived = false;
            let mut s_robot = 0.0;
            for k in 0..max_ticks {
                let q = r.update(&path, k as f64 * dt, pose, s_robot);
                s_robot = q.s_mm;
                pos.push(q.pos);
                at.push(q.s_mm);
                pose = Pose { pos: q.pos, heading_rad: q.heading_rad };
                if q.at_end { arrived = true; break; }
            }
            prop_assert!(arrived, "the reference never reached the end of {:.0} mm", path.length_mm());
            // Velocity and acceleration from second differences of the
            // reference's positions (continuous, unlike a polyline's
            // tangent), split along and across the path's own direction at
            // the middle (where a tight hairpin reverses, that is braking
            // and setting off again: along the path).
            let (mut worst_t, mut worst_n) = (0.0f64, 0.0f64);
            let t_w = WINDOW as f64 * dt;
            for (k, w) in pos.windows(2 * WINDOW + 1).enumerate() {
                let va = (w[WINDOW] - w[0]).scale(1.0 / t_w);
                let vb = (w[2 * WINDOW] - w[WINDOW]).scale(1.0 / t_w);
                let a = (vb - va).scale(1.0 / t_w);
                let t = path.tangent_at(at[k + WINDOW]);
                worst_t = worst_t.max(a.dot(t).abs());
                worst_n = worst_n.max(a.cross(t).abs());
            }
            prop_assert!(worst_t <= lim.accel_mm_s2 * 1.10, "along-track {worst_t:.1} mm/s²");
            prop_assert!(worst_n <= lim.lateral_accel_mm_s2 * 1.10, "lateral {worst_n:.1} mm/s²");
        }
    }
}
