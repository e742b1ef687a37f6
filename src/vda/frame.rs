//! The fleet's map and mwr's world, and their units, converted in one place.
//!
//! VDA 5050 gives positions in metres and orientations in radians in a
//! right-handed map frame, an orientation of 0 meaning the vehicle's
//! forward (its x axis) along the map's +x. mwr's world is the frame dead
//! reckoning started in: millimetres, degrees counter-clockwise, a heading
//! of 0 facing world +y with the robot's forward (its +y) along it
//! (`docs/method.md` §1). The two are one rigid transform apart: the map
//! pose the robot had where dead reckoning started, facing its 0.
//!
//! The default puts that start at the map's origin facing the map's +y,
//! so the axes coincide: map x, y = world x, y / 1000, and
//! theta = heading + 90°.

use std::f64::consts::FRAC_PI_2;

use crate::geometry::{Pose, Vec2, wrap_rad_pi};

/// A pose in the fleet's map: metres, radians (0 = facing map +x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPose {
    /// Map x, m.
    pub x_m: f64,
    /// Map y, m.
    pub y_m: f64,
    /// Orientation, radians counter-clockwise from map +x, within ±π.
    pub theta_rad: f64,
}

/// Where mwr's world sits in the fleet's map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapFrame {
    /// The map's id (`nodePosition.mapId`, `agvPosition.mapId`).
    pub map_id: String,
    /// The map pose of mwr's world origin at heading 0.
    pub origin: MapPose,
}

impl Default for MapFrame {
    fn default() -> Self {
        Self { map_id: "map".into(), origin: MapPose { x_m: 0.0, y_m: 0.0, theta_rad: FRAC_PI_2 } }
    }
}

impl MapFrame {
    /// The world's +x in the map: the origin's orientation less 90°.
    fn axis_rad(&self) -> f64 {
        self.origin.theta_rad - FRAC_PI_2
    }

    /// The map position of a world position.
    pub fn point_to_map(&self, p_mm: Vec2) -> (f64, f64) {
        let (s, c) = self.axis_rad().sin_cos();
        let (x, y) = (p_mm.x / 1000.0, p_mm.y / 1000.0);
        (self.origin.x_m + c * x - s * y, self.origin.y_m + s * x + c * y)
    }

    /// The world position of a map position.
    pub fn point_to_world(&self, x_m: f64, y_m: f64) -> Vec2 {
        let (s, c) = self.axis_rad().sin_cos();
        let (dx, dy) = (x_m - self.origin.x_m, y_m - self.origin.y_m);
        Vec2::new((c * dx + s * dy) * 1000.0, (-s * dx + c * dy) * 1000.0)
    }

    /// The map orientation of a world heading (radians), within ±π.
    pub fn theta_to_map(&self, heading_rad: f64) -> f64 {
        wrap_rad_pi(heading_rad + self.origin.theta_rad)
    }

    /// The world heading (radians) of a map orientation, within ±π.
    pub fn theta_to_world(&self, theta_rad: f64) -> f64 {
        wrap_rad_pi(theta_rad - self.origin.theta_rad)
    }

    /// A world pose in the map.
    pub fn to_map(&self, pose: Pose) -> MapPose {
        let (x_m, y_m) = self.point_to_map(pose.pos);
        MapPose { x_m, y_m, theta_rad: self.theta_to_map(pose.heading_rad) }
    }

    /// A map pose in the world.
    pub fn to_world(&self, p: MapPose) -> Pose {
        Pose { pos: self.point_to_world(p.x_m, p.y_m), heading_rad: self.theta_to_world(p.theta_rad) }
    }

    /// The frame in which the robot, at world pose `now`, is at map pose
    /// `at` of map `map_id` (the `initPosition` instant action).
    pub fn placing(map_id: &str, now: Pose, at: MapPose) -> Self {
        let theta = wrap_rad_pi(at.theta_rad - now.heading_rad);
        let (s, c) = (theta - FRAC_PI_2).sin_cos();
        let (x, y) = (now.pos.x / 1000.0, now.pos.y / 1000.0);
        let origin =
            MapPose { x_m: at.x_m - (c * x - s * y), y_m: at.y_m - (s * x + c * y), theta_rad: theta };
        Self { map_id: map_id.into(), origin }
    }

    /// A velocity in the world (mm/s) as the standard gives it: in the
    /// vehicle's own frame (x forward, y left), m/s.
    pub fn velocity_in_vehicle(heading_rad: f64, v_world_mm_s: Vec2) -> (f64, f64) {
        // The robot's forward is world +y turned by its heading.
        let (s, c) = heading_rad.sin_cos();
        let forward = Vec2::new(-s, c);
        let left = Vec2::new(-c, -s);
        (forward.dot(v_world_mm_s) / 1000.0, left.dot(v_world_mm_s) / 1000.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn by_default_the_axes_coincide_and_theta_is_the_heading_plus_90() {
        let f = MapFrame::default();
        let m = f.to_map(Pose { pos: Vec2::new(1500.0, -250.0), heading_rad: 0.0 });
        assert!(close(m.x_m, 1.5) && close(m.y_m, -0.25), "{m:?}");
        // Heading 0 faces world +y, which is the map's +y: 90° from map +x.
        assert!(close(m.theta_rad, FRAC_PI_2), "{m:?}");
        let m = f.to_map(Pose { pos: Vec2::ZERO, heading_rad: -FRAC_PI_2 });
        assert!(close(m.theta_rad, 0.0), "facing world +x is facing map +x: {m:?}");
    }

    #[test]
    fn a_pose_goes_to_the_map_and_back_unchanged() {
        let f = MapFrame { map_id: "hall".into(), origin: MapPose { x_m: 12.5, y_m: -3.0, theta_rad: 2.4 } };
        for (x, y, h) in [(0.0, 0.0, 0.0), (1234.5, -987.0, 1.0), (-50.0, 20.0, -3.0)] {
            let p = Pose { pos: Vec2::new(x, y), heading_rad: h };
            let back = f.to_world(f.to_map(p));
            assert!(
                (back.pos - p.pos).norm() < 1e-6 && close(wrap_rad_pi(back.heading_rad - h), 0.0),
                "{p:?} → {back:?}"
            );
        }
        // And the other way.
        let m = MapPose { x_m: 14.0, y_m: -1.0, theta_rad: -0.5 };
        let back = f.to_map(f.to_world(m));
        assert!(close(back.x_m, 14.0) && close(back.y_m, -1.0) && close(back.theta_rad, -0.5), "{back:?}");
    }

    #[test]
    fn the_origin_is_the_map_pose_of_the_start() {
        let f = MapFrame { map_id: "m".into(), origin: MapPose { x_m: 2.0, y_m: 3.0, theta_rad: 0.0 } };
        // Facing map +x at the start: the world's +y is the map's +x, its +x the map's −y.
        let m = f.to_map(Pose { pos: Vec2::new(0.0, 1000.0), heading_rad: 0.0 });
        assert!(close(m.x_m, 3.0) && close(m.y_m, 3.0) && close(m.theta_rad, 0.0), "{m:?}");
        let (x, y) = f.point_to_map(Vec2::new(1000.0, 0.0));
        assert!(close(x, 2.0) && close(y, 2.0), "({x}, {y})");
    }

    #[test]
    fn placing_puts_the_robot_where_init_position_says() {
        let now = Pose { pos: Vec2::new(300.0, -40.0), heading_rad: 0.7 };
        let at = MapPose { x_m: 5.0, y_m: 6.0, theta_rad: -2.0 };
        let f = MapFrame::placing("floor2", now, at);
        let m = f.to_map(now);
        assert!(close(m.x_m, 5.0) && close(m.y_m, 6.0) && close(m.theta_rad, -2.0), "{m:?}");
        assert_eq!(f.map_id, "floor2");
    }

    #[test]
    fn velocity_is_given_in_the_vehicles_frame() {
        // Facing world +y, moving along +y: forward.
        let (vx, vy) = MapFrame::velocity_in_vehicle(0.0, Vec2::new(0.0, 20.0));
        assert!(close(vx, 0.02) && close(vy, 0.0));
        // Facing world +y, moving along −x: to the left.
        let (vx, vy) = MapFrame::velocity_in_vehicle(0.0, Vec2::new(-10.0, 0.0));
        assert!(close(vx, 0.0) && close(vy, 0.01));
        // Turned 90° left (facing −x), moving along −x: forward.
        let (vx, vy) = MapFrame::velocity_in_vehicle(FRAC_PI_2, Vec2::new(-10.0, 0.0));
        assert!(close(vx, 0.01) && close(vy, 0.0), "{vx} {vy}");
    }
}
