//! The description of *the* robot: how its mice are mounted, where its
//! wheels are, how its motors are wired. Read from `robot.toml`
//! (`--robot FILE`, or a `[robot]` table in `--config`); every value
//! defaults to the paper's robot. Localization, the controllers, the
//! calibration, the UI and the twin all take their geometry from here.
//!
//! ```toml
//! name = "lab robot"
//! mouse_spacing_mm = 100.0        # mouse 1 (centre) → mouse 2, along the forward axis
//! pwm_limit = 255                 # largest duty ever sent
//! v_max_mm_s = 37.0               # cap on the linearizer's limit
//!
//! [wheels]
//! half_wheelbase_mm = 90.0
//! half_track_mm = 105.0
//! diameter_mm = 60.0
//!
//! [motors.wheel1]                 # front-right; wheel2 front-left, wheel3 rear-right, wheel4 rear-left
//! channel = 0                     # the MCU's motor channel (0..3) it is wired to
//! inverted = false                # true if positive duty turns it backward
//!
//! [mice.mouse1]                   # at the centre; mouse2 is D ahead
//! rotation_deg = 0.0              # the sensor's x axis, counter-clockwise from the robot's x (right)
//! mirror_x = false                # the sensor's x axis reversed
//! mirror_y = false                # the sensor's y axis reversed
//! counts_scale = 1.0              # mm of travel per nominal mm counted
//! ```

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::kinematics::WheelGeometry;
use crate::bound::{Bound, SettingError};
use crate::geometry::Vec2;

/// How one mouse's sensor axes sit on the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct MouseMount {
    /// The sensor's x axis, degrees counter-clockwise from the robot's x
    /// (right), before any mirroring. Default 0.
    #[schema(minimum = -360.0, maximum = 360.0)]
    pub rotation_deg: f64,
    /// The sensor's x axis is reversed. Default false.
    pub mirror_x: bool,
    /// The sensor's y axis is reversed. Default false.
    pub mirror_y: bool,
    /// Millimetres of travel per nominal millimetre counted (the mouse's
    /// true resolution relative to what the MCU reports). Default 1.
    #[schema(minimum = 0.5, maximum = 2.0)]
    pub counts_scale: f64,
}

impl Default for MouseMount {
    fn default() -> Self {
        Self { rotation_deg: 0.0, mirror_x: false, mirror_y: false, counts_scale: 1.0 }
    }
}

impl MouseMount {
    /// The sensor's unit axes in the robot frame.
    pub fn axes(&self) -> (Vec2, Vec2) {
        let r = self.rotation_deg.to_radians();
        let (mx, my) = (if self.mirror_x { -1.0 } else { 1.0 }, if self.mirror_y { -1.0 } else { 1.0 });
        (Vec2::new(mx, 0.0).rotated(r), Vec2::new(0.0, my).rotated(r))
    }

    /// A reading `(sx, sy)` in nominal millimetres → the robot-frame
    /// displacement of the mouse's point.
    pub fn to_robot(&self, sx_mm: f64, sy_mm: f64) -> Vec2 {
        let (ex, ey) = self.axes();
        (ex.scale(sx_mm) + ey.scale(sy_mm)).scale(self.counts_scale)
    }

    /// A robot-frame displacement → what the sensor reads, nominal mm.
    pub fn to_sensor(&self, d: Vec2) -> (f64, f64) {
        let (ex, ey) = self.axes();
        (d.dot(ex) / self.counts_scale, d.dot(ey) / self.counts_scale)
    }
}

/// Both mice.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Mice {
    /// Mouse 1, at the robot's centre.
    pub mouse1: MouseMount,
    /// Mouse 2, `mouse_spacing_mm` ahead of mouse 1.
    pub mouse2: MouseMount,
}

impl Mice {
    /// `[mouse1, mouse2]`.
    pub fn both(&self) -> [MouseMount; 2] {
        [self.mouse1, self.mouse2]
    }
}

/// Where the wheels are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Wheels {
    /// Half the distance between front and rear axles, mm. Default 90.
    #[schema(minimum = 10.0, maximum = 2000.0)]
    pub half_wheelbase_mm: f64,
    /// Half the distance between left and right wheels, mm. Default 105.
    #[schema(minimum = 10.0, maximum = 2000.0)]
    pub half_track_mm: f64,
    /// Wheel diameter, mm. Default 60.
    #[schema(minimum = 5.0, maximum = 1000.0)]
    pub diameter_mm: f64,
}

impl Default for Wheels {
    fn default() -> Self {
        let g = WheelGeometry::default();
        Self { half_wheelbase_mm: g.half_wheelbase_mm, half_track_mm: g.half_track_mm, diameter_mm: 60.0 }
    }
}

/// How hard the robot may be driven along a path: the limits of the
/// `profile` reference (`docs/method.md` §4.8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Motion {
    /// Acceleration and braking along the path, mm/s². Default 40.
    #[schema(minimum = 1.0, maximum = 10000.0)]
    pub accel_mm_s2: f64,
    /// Centripetal acceleration in curves, mm/s². Default 20.
    #[schema(minimum = 1.0, maximum = 10000.0)]
    pub lateral_accel_mm_s2: f64,
}

impl Default for Motion {
    fn default() -> Self {
        Self { accel_mm_s2: 40.0, lateral_accel_mm_s2: 20.0 }
    }
}

/// How one wheel's motor is wired to the MCU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MotorWiring {
    /// The MCU's motor channel, 0..3 (each channel drives one wheel).
    #[schema(minimum = 0, maximum = 3)]
    pub channel: u8,
    /// Positive duty turns this wheel backward (the motor's leads are swapped).
    #[serde(default)]
    pub inverted: bool,
}

/// The four motors, by wheel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Motors {
    /// Wheel 1, front-right.
    pub wheel1: MotorWiring,
    /// Wheel 2, front-left.
    pub wheel2: MotorWiring,
    /// Wheel 3, rear-right.
    pub wheel3: MotorWiring,
    /// Wheel 4, rear-left.
    pub wheel4: MotorWiring,
}

impl Default for Motors {
    fn default() -> Self {
        let m = |channel| MotorWiring { channel, inverted: false };
        Self { wheel1: m(0), wheel2: m(1), wheel3: m(2), wheel4: m(3) }
    }
}

impl Motors {
    /// By wheel, wheel 1 first.
    pub fn all(&self) -> [MotorWiring; 4] {
        [self.wheel1, self.wheel2, self.wheel3, self.wheel4]
    }

    /// From four, wheel 1 first.
    pub fn from_array(m: [MotorWiring; 4]) -> Self {
        Self { wheel1: m[0], wheel2: m[1], wheel3: m[2], wheel4: m[3] }
    }
}

/// The longest robot name, characters.
pub const NAME_MAX_CHARS: usize = 200;

/// A robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RobotDescription {
    /// A label: 1 to 200 printable characters, not all blank. Default "paper robot".
    #[schema(min_length = 1, max_length = 200, pattern = "\\S")]
    pub name: String,
    /// Mouse 1 → mouse 2 along the forward axis (D), mm. Default 100.
    #[schema(minimum = 10.0, maximum = 2000.0)]
    pub mouse_spacing_mm: f64,
    /// Largest duty ever sent to a motor, 1..=255. Default 255.
    #[schema(minimum = 1, maximum = 255)]
    pub pwm_limit: u8,
    /// Commands never exceed this, mm/s, whatever the calibration allows. Default 37.
    #[schema(minimum = 1.0, maximum = 500.0)]
    pub v_max_mm_s: f64,
    /// Wheel placement.
    pub wheels: Wheels,
    /// Motor wiring.
    pub motors: Motors,
    /// Mouse mounting.
    pub mice: Mice,
    /// Acceleration limits of profiled paths.
    pub motion: Motion,
}

impl Default for RobotDescription {
    fn default() -> Self {
        Self {
            name: "paper robot".into(),
            mouse_spacing_mm: 100.0,
            pwm_limit: 255,
            v_max_mm_s: PAPER_V_MAX_MM_S,
            wheels: Wheels::default(),
            motors: Motors::default(),
            mice: Mice::default(),
            motion: Motion::default(),
        }
    }
}

/// The paper's velocity limit: the slowest actuation (W2W3_B) tops out near 37.5 mm/s.
pub const PAPER_V_MAX_MM_S: f64 = 37.0;

/// Largest velocity limit a description or a calibration may give, mm/s:
/// beyond any robot of this class (a 60 mm wheel would need ~160 RPM), so a
/// larger one is a mistake.
pub const V_MAX_LIMIT_MM_S: f64 = 500.0;

/// The bounds of a description's numbers, named as in `robot.toml` and
/// `PUT /api/robot` (a test holds the OpenAPI schema to them).
pub const ROBOT_BOUNDS: [Bound; 16] = [
    Bound::closed("mouse_spacing_mm", 10.0, 2000.0),
    Bound::closed("pwm_limit", 1.0, 255.0),
    Bound::closed("v_max_mm_s", 1.0, V_MAX_LIMIT_MM_S),
    Bound::closed("wheels.half_wheelbase_mm", 10.0, 2000.0),
    Bound::closed("wheels.half_track_mm", 10.0, 2000.0),
    Bound::closed("wheels.diameter_mm", 5.0, 1000.0),
    Bound::closed("motors.wheel1.channel", 0.0, 3.0),
    Bound::closed("motors.wheel2.channel", 0.0, 3.0),
    Bound::closed("motors.wheel3.channel", 0.0, 3.0),
    Bound::closed("motors.wheel4.channel", 0.0, 3.0),
    Bound::closed("mice.mouse1.rotation_deg", -360.0, 360.0),
    Bound::closed("mice.mouse1.counts_scale", 0.5, 2.0),
    Bound::closed("mice.mouse2.rotation_deg", -360.0, 360.0),
    Bound::closed("mice.mouse2.counts_scale", 0.5, 2.0),
    Bound::closed("motion.accel_mm_s2", 1.0, 10000.0),
    Bound::closed("motion.lateral_accel_mm_s2", 1.0, 10000.0),
];

/// A robot description that cannot be used, naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DescriptionError {
    /// Not TOML of a description (the parser's words).
    #[error("robot description: {0}")]
    Toml(String),
    /// A number outside its bound.
    #[error("robot description: {0}")]
    Setting(#[from] SettingError),
    /// An empty, blank, over-long or unprintable name.
    #[error(
        "robot description: field `name` must be 1 to {NAME_MAX_CHARS} printable characters, not all blank"
    )]
    Name,
    /// Two wheels on one motor channel.
    #[error(
        "robot description: `motors.wheel{wheel}.channel` is {channel}, already the channel of wheel{other}: \
         each channel drives one wheel"
    )]
    SharedChannel {
        /// The wheel (1-based) whose channel repeats another's.
        wheel: usize,
        /// The channel.
        channel: u8,
        /// The wheel (1-based) that has it already.
        other: usize,
    },
}

impl RobotDescription {
    /// Parses TOML and validates.
    pub fn from_toml(text: &str) -> Result<Self, DescriptionError> {
        let d: RobotDescription =
            toml::from_str(text).map_err(|e| DescriptionError::Toml(e.message().to_string()))?;
        d.validate()?;
        Ok(d)
    }

    /// As TOML, every field written out.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Refuses what cannot describe a robot, naming the field (the file
    /// loader and `PUT /api/robot` alike).
    pub fn validate(&self) -> Result<(), DescriptionError> {
        let n = self.name.chars().count();
        if n == 0
            || n > NAME_MAX_CHARS
            || self.name.trim().is_empty()
            || self.name.chars().any(char::is_control)
        {
            return Err(DescriptionError::Name);
        }
        let [spacing, pwm, v_max, wheelbase, track, diameter, channels @ .., r1, s1, r2, s2, accel, lateral] =
            &ROBOT_BOUNDS;
        spacing.check(self.mouse_spacing_mm)?;
        pwm.check(self.pwm_limit as f64)?;
        v_max.check(self.v_max_mm_s)?;
        wheelbase.check(self.wheels.half_wheelbase_mm)?;
        track.check(self.wheels.half_track_mm)?;
        diameter.check(self.wheels.diameter_mm)?;
        let mut owner: [Option<usize>; 4] = [None; 4];
        for (i, (m, b)) in self.motors.all().iter().zip(channels).enumerate() {
            b.check(m.channel as f64)?;
            let c = m.channel as usize;
            if let Some(j) = owner[c] {
                return Err(DescriptionError::SharedChannel {
                    wheel: i + 1,
                    channel: m.channel,
                    other: j + 1,
                });
            }
            owner[c] = Some(i);
        }
        for (m, (rotation, scale)) in self.mice.both().iter().zip([(r1, s1), (r2, s2)]) {
            rotation.check(m.rotation_deg)?;
            scale.check(m.counts_scale)?;
        }
        accel.check(self.motion.accel_mm_s2)?;
        lateral.check(self.motion.lateral_accel_mm_s2)?;
        Ok(())
    }

    /// The wheel geometry kinematics needs.
    pub fn geometry(&self) -> WheelGeometry {
        WheelGeometry {
            half_wheelbase_mm: self.wheels.half_wheelbase_mm,
            half_track_mm: self.wheels.half_track_mm,
        }
    }

    /// Per-wheel duties (wheel 1 first) → per-channel duties, as the MCU
    /// takes them, clamped to the PWM limit.
    pub fn to_channels(&self, wheel_duty: [i16; 4]) -> [i16; 4] {
        let lim = self.pwm_limit as i16;
        let mut out = [0i16; 4];
        for (m, d) in self.motors.all().iter().zip(wheel_duty) {
            let d = d.clamp(-lim, lim);
            out[m.channel as usize & 3] = if m.inverted { -d } else { d };
        }
        out
    }

    /// Per-channel duties → what each wheel (wheel 1 first) receives.
    pub fn to_wheels(&self, channel_duty: [i16; 4]) -> [i16; 4] {
        self.motors.all().map(|m| {
            let d = channel_duty[m.channel as usize & 3];
            if m.inverted { -d } else { d }
        })
    }

    /// The mounting of mouse `m` (0 or 1).
    pub fn mouse(&self, m: usize) -> MouseMount {
        self.mice.both()[m.min(1)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_robot_and_round_trip() {
        let d = RobotDescription::default();
        d.validate().unwrap();
        assert_eq!(RobotDescription::from_toml(&d.to_toml()).unwrap(), d);
        assert_eq!(RobotDescription::from_toml("").unwrap(), d, "every key is optional");
        assert_eq!(d.to_channels([1, 2, 3, 4]), [1, 2, 3, 4]);
    }

    #[test]
    fn bad_values_name_their_field() {
        let e = |t: &str| RobotDescription::from_toml(t).unwrap_err().to_string();
        assert!(e("mouse_spacing_mm = -5").contains("`mouse_spacing_mm`"));
        assert!(e("color = 'red'").contains("unknown field `color`"));
        let twice = "[motors.wheel1]\nchannel = 2\n[motors.wheel3]\nchannel = 2\n";
        let m = e(twice);
        assert!(m.contains("motors.wheel3.channel") && m.contains("wheel1"), "{m}");
        assert!(e("[mice.mouse2]\ncounts_scale = 0").contains("mice.mouse2.counts_scale"));
        assert!(e("[wheels]\ndiameter_mm = 0").contains("wheels.diameter_mm"));
    }

    #[test]
    fn wiring_maps_wheels_to_channels_and_back() {
        let mut d = RobotDescription::default();
        d.motors.wheel1 = MotorWiring { channel: 1, inverted: true };
        d.motors.wheel2 = MotorWiring { channel: 0, inverted: false };
        d.pwm_limit = 200;
        let ch = d.to_channels([255, -10, 30, 40]);
        assert_eq!(ch, [-10, -200, 30, 40]);
        assert_eq!(d.to_wheels(ch), [200, -10, 30, 40]);
    }

    #[test]
    fn mounts_transform_both_ways() {
        let m = MouseMount { rotation_deg: 90.0, mirror_x: true, mirror_y: false, counts_scale: 1.0 };
        let d = Vec2::new(3.0, 4.0);
        let (sx, sy) = m.to_sensor(d);
        assert!((m.to_robot(sx, sy) - d).norm() < 1e-12);
        // Turned 90°: the sensor's y axis points to the robot's −x.
        let turned = MouseMount { rotation_deg: 90.0, ..MouseMount::default() };
        let (sx, sy) = turned.to_sensor(Vec2::new(-1.0, 0.0));
        assert!((sx.abs() < 1e-12) && (sy - 1.0).abs() < 1e-12, "{sx} {sy}");
    }
}
