//! The topics mwr publishes to Foxglove — live and in every run's MCAP
//! file, from this one place, so a recording opens in the same layout as
//! the live robot.
//!
//! Geometry uses Foxglove's well-known schemas (protobuf): the pose, the
//! `world → base_link` transform, and scene primitives for the robot, its
//! path, its trail and the reference point. The rest is two JSON channels
//! whose messages are mwr's own types and whose JSON Schemas are derived
//! from them ([`json_schema`]): `/mwr/tick`, every control tick (the
//! [`Tick`] `/api/ws` sends and a run's telemetry rows hold), and
//! `/mwr/status`, the [`Status`] `/api/status` serves, ten times a second.
//! Foxglove's plot and state-transition panels read their fields directly
//! (`/mwr/tick.error_mm`, `/mwr/status.run.state`).
//!
//! Units are Foxglove's: metres and radians. Frames are mwr's own (the
//! README's Conventions): `world` x right, y forward; `base_link` is the
//! robot frame, x right, y forward, origin at mouse 1 (the robot's centre),
//! rotated by the heading about +z (counter-clockwise).

use std::sync::Arc;

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, FrameTransform, LinePrimitive, Point3, Pose, PoseInFrame,
    Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector3, line_primitive,
};
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema};
use schemars::JsonSchema;
use serde::Serialize;

use crate::control::path::Path;
use crate::robot::RobotDescription;
use crate::status::Status;
use crate::telemetry::Tick;

/// The world frame.
pub const WORLD: &str = "world";
/// The robot's frame.
pub const BASE_LINK: &str = "base_link";

/// Every live topic, for the docs, the layout and the tests.
pub mod topic {
    /// `foxglove.PoseInFrame`: the estimated pose.
    pub const POSE: &str = "/mwr/pose";
    /// `foxglove.FrameTransform`: `world → base_link`.
    pub const TF: &str = "/tf";
    /// `foxglove.SceneUpdate`: the robot's outline, wheels (numbered) and mice (in `base_link`).
    pub const ROBOT: &str = "/mwr/scene/robot";
    /// `foxglove.SceneUpdate`: the path being driven.
    pub const PATH: &str = "/mwr/scene/path";
    /// `foxglove.SceneUpdate`: where the robot has been during this run.
    pub const TRAIL: &str = "/mwr/scene/trail";
    /// `foxglove.SceneUpdate`: the reference point.
    pub const REFERENCE: &str = "/mwr/scene/reference";
    /// JSON `mwr.Tick`: every control tick.
    pub const TICK: &str = "/mwr/tick";
    /// JSON `mwr.Status`: the daemon's status, ten times a second.
    pub const STATUS: &str = "/mwr/status";

    /// Every one of them.
    pub const ALL: [&str; 8] = [POSE, TF, ROBOT, PATH, TRAIL, REFERENCE, TICK, STATUS];
}

/// What the status topic and the scene's slow parts are made from: the
/// published status, and the robot and path it is about.
#[derive(Debug, Clone)]
pub struct StatusView<'a> {
    /// The status.
    pub status: &'a Status,
    /// The robot being driven (for its outline).
    pub robot: &'a RobotDescription,
    /// The running run's path.
    pub path: Option<&'a Arc<Path>>,
}

/// How often the scene's slow parts (robot outline, path) are sent again,
/// for a panel that joins late: the Foxglove server does not latch.
const SCENE_REPEAT_NS: u64 = 1_000_000_000;
/// How often the trail is sent.
const TRAIL_EVERY_NS: u64 = 250_000_000;
/// Trail points closer than this are merged, m.
const TRAIL_STEP_M: f64 = 0.001;
/// Longest trail kept (points): ~20 m at 1 mm.
const TRAIL_MAX: usize = 20_000;

/// The channels on one [`Context`], and what they remember between
/// messages (the trail, when the slow parts were last sent).
pub struct Channels {
    pose: Channel<PoseInFrame>,
    tf: Channel<FrameTransform>,
    robot: Channel<SceneUpdate>,
    path: Channel<SceneUpdate>,
    trail: Channel<SceneUpdate>,
    reference: Channel<SceneUpdate>,
    tick: Arc<RawChannel>,
    status: Arc<RawChannel>,
    trail_points: Vec<Point3>,
    trail_run: Option<i64>,
    trail_sent_ns: u64,
    robot_sent: Option<(u64, RobotDescription)>,
    path_sent: Option<(u64, Arc<Path>)>,
}

impl Channels {
    /// Advertises every topic on `ctx`.
    pub fn new(ctx: &Arc<Context>) -> Result<Self, foxglove::FoxgloveError> {
        Ok(Self {
            pose: ctx.channel_builder(topic::POSE).build(),
            tf: ctx.channel_builder(topic::TF).build(),
            robot: ctx.channel_builder(topic::ROBOT).build(),
            path: ctx.channel_builder(topic::PATH).build(),
            trail: ctx.channel_builder(topic::TRAIL).build(),
            reference: ctx.channel_builder(topic::REFERENCE).build(),
            tick: json_channel::<Tick>(ctx, topic::TICK)?,
            status: json_channel::<Status>(ctx, topic::STATUS)?,
            trail_points: Vec::new(),
            trail_run: None,
            trail_sent_ns: 0,
            robot_sent: None,
            path_sent: None,
        })
    }

    /// One control tick, logged at `ns` (Unix nanoseconds).
    pub fn tick(&mut self, t: &Tick, ns: u64) {
        let ts = timestamp(ns);
        let meta = PartialMetadata::with_log_time(ns);
        let (x, y) = (t.x_mm * 1e-3, t.y_mm * 1e-3);
        let pose = pose_at(x, y, t.heading_deg.to_radians());
        self.pose.log_with_meta(
            &PoseInFrame { timestamp: Some(ts), frame_id: WORLD.into(), pose: Some(pose) },
            meta,
        );
        self.tf.log_with_meta(
            &FrameTransform {
                timestamp: Some(ts),
                parent_frame_id: WORLD.into(),
                child_frame_id: BASE_LINK.into(),
                translation: pose.position,
                rotation: pose.orientation,
            },
            meta,
        );
        if let Some(e) = reference_entity(t, ts) {
            self.reference.log_with_meta(&scene(e), meta);
        }
        log_json(&self.tick, t, ns);
        self.extend_trail(t.run_id, x, y, ns);
    }

    /// The status topic and the slow parts of the scene, logged at `ns`.
    pub fn status(&mut self, s: &StatusView<'_>, ns: u64) {
        log_json(&self.status, s.status, ns);
        let due = |sent: u64| ns.saturating_sub(sent) >= SCENE_REPEAT_NS;
        if self.robot_sent.as_ref().is_none_or(|(at, r)| due(*at) || r != s.robot) {
            self.robot.log_with_meta(
                &scene(robot_entity(s.robot, timestamp(ns))),
                PartialMetadata::with_log_time(ns),
            );
            self.robot_sent = Some((ns, s.robot.clone()));
        }
        if let Some(p) = s.path
            && self.path_sent.as_ref().is_none_or(|(at, q)| due(*at) || !Arc::ptr_eq(p, q))
        {
            self.log_path(p, ns);
        }
    }

    /// The path, now (a recording writes it once, at the start).
    pub fn log_path(&mut self, p: &Arc<Path>, ns: u64) {
        let points = p.points().iter().map(|v| Point3 { x: v.x * 1e-3, y: v.y * 1e-3, z: 0.0 }).collect();
        let line = line(points, rgba(0.3, 0.5, 0.9, 1.0), 0.003);
        let e = SceneEntity { lines: vec![line], ..entity(timestamp(ns), WORLD, "path") };
        self.path.log_with_meta(&scene(e), PartialMetadata::with_log_time(ns));
        self.path_sent = Some((ns, p.clone()));
    }

    fn extend_trail(&mut self, run_id: Option<i64>, x: f64, y: f64, ns: u64) {
        let Some(id) = run_id else { return };
        if self.trail_run != Some(id) {
            self.trail_run = Some(id);
            self.trail_points.clear();
        }
        let far = self.trail_points.last().is_none_or(|p| (p.x - x).hypot(p.y - y) >= TRAIL_STEP_M);
        if far && self.trail_points.len() < TRAIL_MAX {
            self.trail_points.push(Point3 { x, y, z: 0.0 });
        }
        if ns.saturating_sub(self.trail_sent_ns) >= TRAIL_EVERY_NS && self.trail_points.len() >= 2 {
            let line = line(self.trail_points.clone(), rgba(0.2, 0.75, 0.3, 1.0), 0.002);
            let e = SceneEntity { lines: vec![line], ..entity(timestamp(ns), WORLD, "trail") };
            self.trail.log_with_meta(&scene(e), PartialMetadata::with_log_time(ns));
            self.trail_sent_ns = ns;
        }
    }
}

/// A JSON channel carrying `T`, its JSON Schema derived from `T`.
pub fn json_channel<T: JsonSchema>(
    ctx: &Arc<Context>,
    topic: &str,
) -> Result<Arc<RawChannel>, foxglove::FoxgloveError> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(format!("mwr.{}", T::schema_name()), "jsonschema", json_schema::<T>()))
        .build_raw()
}

/// `T`'s JSON Schema as the dashboard apps read it: draft-07, every
/// definition inlined (the apps resolve no `$ref`), an `Option` field as
/// its value's type without `null` (mwr leaves an absent value out), and
/// an enum of strings as `enum` (never `oneOf`, which they read only for
/// numbers).
pub fn json_schema<T: JsonSchema>() -> Vec<u8> {
    let settings = schemars::generate::SchemaSettings::draft07().with(|s| s.inline_subschemas = true);
    let schema = settings.into_generator().into_root_schema_for::<T>();
    let mut value = serde_json::to_value(&schema).unwrap_or_default();
    for_the_apps(&mut value);
    serde_json::to_vec(&value).unwrap_or_default()
}

/// Rewrites, everywhere in a schema, what schemars makes of an `Option`
/// (`"type": [T, "null"]`, `anyOf: [S, {"type": "null"}]`, a `null` among
/// an enum's values) into the value's own schema, and a `oneOf` of string
/// constants (a documented enum) into `"type": "string"` with their `enum`.
fn for_the_apps(v: &mut serde_json::Value) {
    use serde_json::Value;
    let is_null = |s: &Value| s.get("type").and_then(Value::as_str) == Some("null");
    match v {
        Value::Array(items) => items.iter_mut().for_each(for_the_apps),
        Value::Object(map) => {
            if let Some(Value::Array(types)) = map.get_mut("type") {
                types.retain(|t| t != "null");
                if types.len() == 1 {
                    let t = types.remove(0);
                    map.insert("type".into(), t);
                }
            }
            if let Some(Value::Array(values)) = map.get_mut("enum") {
                values.retain(|v| !v.is_null());
            }
            let any_of = map.get("anyOf").and_then(Value::as_array).cloned();
            if let Some(alts) = any_of
                && alts.iter().any(is_null)
            {
                let rest: Vec<Value> = alts.into_iter().filter(|a| !is_null(a)).collect();
                map.remove("anyOf");
                if let [Value::Object(only)] = &rest[..] {
                    for (k, v) in only {
                        map.entry(k.clone()).or_insert_with(|| v.clone());
                    }
                } else {
                    map.insert("anyOf".into(), Value::Array(rest));
                }
            }
            let consts: Option<Vec<Value>> = map.get("oneOf").and_then(Value::as_array).and_then(|alts| {
                alts.iter().map(|a| a.get("const").filter(|c| c.is_string()).cloned()).collect()
            });
            if let Some(consts) = consts {
                map.remove("oneOf");
                map.insert("type".into(), Value::String("string".into()));
                map.insert("enum".into(), Value::Array(consts));
            }
            map.values_mut().for_each(for_the_apps);
        }
        _ => {}
    }
}

/// Logs `msg` as JSON at `ns`.
pub fn log_json<T: Serialize>(ch: &RawChannel, msg: &T, ns: u64) {
    if let Ok(bytes) = serde_json::to_vec(msg) {
        ch.log_with_meta(&bytes, PartialMetadata::with_log_time(ns));
    }
}

/// A Foxglove timestamp from Unix nanoseconds.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn pose_at(x: f64, y: f64, heading_rad: f64) -> Pose {
    let h = 0.5 * heading_rad;
    Pose {
        position: Some(Vector3 { x, y, z: 0.0 }),
        orientation: Some(Quaternion { x: 0.0, y: 0.0, z: h.sin(), w: h.cos() }),
    }
}

/// The run's reference: a dot where the robot should be and, once the run
/// has a heading reference, an arrow the way it should face (an arrow
/// points along its pose's +x; the robot's forward is its +y, a quarter
/// turn on).
fn reference_entity(t: &Tick, ts: Timestamp) -> Option<SceneEntity> {
    let [rx, ry] = t.reference_mm()?;
    let (x, y) = (rx * 1e-3, ry * 1e-3);
    let orange = rgba(0.95, 0.55, 0.1, 1.0);
    let dot = SpherePrimitive {
        pose: Some(pose_at(x, y, 0.0)),
        size: Some(Vector3 { x: 0.008, y: 0.008, z: 0.008 }),
        color: Some(orange),
    };
    let arrows = t
        .ref_heading_deg
        .map(|h| ArrowPrimitive {
            pose: Some(pose_at(x, y, h.to_radians() + std::f64::consts::FRAC_PI_2)),
            shaft_length: 0.03,
            shaft_diameter: 0.003,
            head_length: 0.012,
            head_diameter: 0.008,
            color: Some(orange),
        })
        .into_iter()
        .collect();
    Some(SceneEntity { spheres: vec![dot], arrows, ..entity(ts, WORLD, "reference") })
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

fn entity(ts: Timestamp, frame: &str, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: Some(ts),
        frame_id: frame.into(),
        id: id.into(),
        frame_locked: frame == BASE_LINK,
        ..Default::default()
    }
}

fn scene(e: SceneEntity) -> SceneUpdate {
    SceneUpdate { deletions: Vec::new(), entities: vec![e] }
}

fn line(points: Vec<Point3>, color: Color, thickness_m: f64) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(pose_at(0.0, 0.0, 0.0)),
        thickness: thickness_m,
        scale_invariant: false,
        points,
        color: Some(color),
        ..Default::default()
    }
}

/// The robot in `base_link`: the chassis outline through the wheel
/// centres, the four wheels, and the two mice.
fn robot_entity(r: &RobotDescription, ts: Timestamp) -> SceneEntity {
    let (hx, hy) = (r.wheels.half_track_mm * 1e-3, r.wheels.half_wheelbase_mm * 1e-3);
    let d = r.wheels.diameter_mm * 1e-3;
    let corner = |x: f64, y: f64| Point3 { x, y, z: 0.0 };
    let outline = LinePrimitive {
        r#type: line_primitive::Type::LineLoop as i32,
        ..line(
            vec![corner(-hx, -hy), corner(hx, -hy), corner(hx, hy), corner(-hx, hy)],
            rgba(0.85, 0.85, 0.85, 1.0),
            0.003,
        )
    };
    // Wheels 1..4 as the conventions number them (1 front-right, 2
    // front-left, 3 rear-right, 4 rear-left), each labelled.
    let at = r.geometry().positions_mm().map(|[x, y]| (x * 1e-3, y * 1e-3));
    let wheels = at
        .map(|(x, y)| CubePrimitive {
            pose: Some(pose_at(x, y, 0.0)),
            size: Some(Vector3 { x: 0.4 * d, y: d, z: 0.01 }),
            color: Some(rgba(0.25, 0.25, 0.25, 0.9)),
        })
        .to_vec();
    let labels = (1..=4)
        .zip(at)
        .map(|(n, (x, y))| TextPrimitive {
            pose: Some(Pose { position: Some(Vector3 { x, y, z: 0.02 }), ..pose_at(x, y, 0.0) }),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Some(rgba(1.0, 1.0, 1.0, 1.0)),
            text: n.to_string(),
        })
        .collect();
    let mouse = |y: f64| SpherePrimitive {
        pose: Some(pose_at(0.0, y, 0.0)),
        size: Some(Vector3 { x: 0.012, y: 0.012, z: 0.012 }),
        color: Some(rgba(0.8, 0.2, 0.2, 1.0)),
    };
    SceneEntity {
        lines: vec![outline],
        cubes: wheels,
        texts: labels,
        spheres: vec![mouse(0.0), mouse(r.mouse_spacing_mm * 1e-3)],
        metadata: vec![foxglove::messages::KeyValuePair { key: "name".into(), value: r.name.clone() }],
        ..entity(ts, BASE_LINK, "robot")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_go_out_in_metres_turned_counter_clockwise_and_a_run_starts_its_trail() {
        let ctx = Context::new();
        let mut ch = Channels::new(&ctx).unwrap();
        let t: Tick = serde_json::from_value(serde_json::json!({
            "t_s": 1.0, "run_id": 3, "x_mm": 120.0, "y_mm": -40.0, "heading_deg": 90.0,
            "ref_x_mm": 121.0, "ref_y_mm": -40.0, "error_mm": 1.0,
            "v1_mm_s": 1.0, "v2_mm_s": 1.0, "v3_mm_s": 1.0, "v4_mm_s": 1.0,
            "pwm1": 60, "pwm2": 60, "pwm3": 60, "pwm4": 60,
            "rotating": false, "degraded": false, "estop": false, "link_state": "ready"
        }))
        .unwrap();
        let pose = pose_at(t.x_mm * 1e-3, t.y_mm * 1e-3, t.heading_deg.to_radians());
        let p = pose.position.unwrap();
        assert_eq!((p.x, p.y), (0.12, -0.04));
        let q = pose.orientation.unwrap();
        // 90° counter-clockwise about +z.
        assert!((q.z - (0.5f64).sqrt()).abs() < 1e-12 && (q.w - (0.5f64).sqrt()).abs() < 1e-12);
        ch.tick(&t, 1);
        assert_eq!(ch.trail_run, Some(3));
        assert!(
            reference_entity(&t, timestamp(1)).unwrap().arrows.is_empty(),
            "no heading reference, no arrow"
        );
        let facing_plus_y = Tick { ref_heading_deg: Some(0.0), ..t };
        let e = reference_entity(&facing_plus_y, timestamp(1)).unwrap();
        let q = e.arrows[0].pose.unwrap().orientation.unwrap();
        // Heading 0 faces world +y: the arrow's +x turned 90° counter-clockwise.
        assert!((q.z - (0.5f64).sqrt()).abs() < 1e-12 && (q.w - (0.5f64).sqrt()).abs() < 1e-12);
    }

    /// The robot's wheels are drawn where the conventions put wheel 1..4,
    /// each labelled with its number.
    #[test]
    fn the_robot_numbers_its_wheels_by_the_convention() {
        let r = RobotDescription::default();
        let e = robot_entity(&r, timestamp(0));
        let labels: Vec<(String, f64, f64)> = e
            .texts
            .iter()
            .map(|t| {
                let p = t.pose.unwrap().position.unwrap();
                (t.text.clone(), p.x, p.y)
            })
            .collect();
        assert_eq!(labels.len(), 4);
        let (x, y) = (r.wheels.half_track_mm * 1e-3, r.wheels.half_wheelbase_mm * 1e-3);
        assert_eq!(labels[0], ("1".into(), x, y), "wheel 1 front-right");
        assert_eq!(labels[1], ("2".into(), -x, y), "wheel 2 front-left");
        assert_eq!(labels[2], ("3".into(), x, -y), "wheel 3 rear-right");
        assert_eq!(labels[3], ("4".into(), -x, -y), "wheel 4 rear-left");
        for (c, (_, lx, ly)) in e.cubes.iter().zip(&labels) {
            let p = c.pose.unwrap().position.unwrap();
            assert_eq!((p.x, p.y), (*lx, *ly), "each label on its wheel");
        }
    }
}
