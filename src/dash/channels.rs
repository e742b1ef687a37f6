//! The topics mwr publishes to Foxglove — live and in every run's MCAP
//! file, from this one place, so a recording opens in the same layout as
//! the live robot.
//!
//! Geometry uses Foxglove's well-known schemas (protobuf): the pose, the
//! `world → base_link` transform, and scene primitives for the robot, its
//! path, its trail and the reference point. Scalars (error, wheels, mice,
//! link, loop, run state) are JSON with a JSON Schema, which Foxglove's
//! plot and state-transition panels read directly.
//!
//! Units are Foxglove's: metres and radians. Frames are mwr's own
//! (`docs/conventions.md`): `world` x right, y forward; `base_link` is
//! the robot frame, x right, y forward, origin at mouse 1 (the robot's
//! centre), rotated by the heading about +z (counter-clockwise).

use std::sync::Arc;

use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, LinePrimitive, Point3, Pose, PoseInFrame, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive,
};
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema};
use serde::Serialize;

use crate::control::path::Path;
use crate::robot::RobotDescription;
use crate::supervisor::TickTelemetry;

/// The world frame.
pub const WORLD: &str = "world";
/// The robot's frame.
pub const BASE_LINK: &str = "base_link";

/// Every topic, for the docs, the layout and the tests.
pub mod topic {
    /// `foxglove.PoseInFrame`: the estimated pose.
    pub const POSE: &str = "/mwr/pose";
    /// `foxglove.FrameTransform`: `world → base_link`.
    pub const TF: &str = "/tf";
    /// `foxglove.SceneUpdate`: the robot's outline, wheels and mice (in `base_link`).
    pub const ROBOT: &str = "/mwr/scene/robot";
    /// `foxglove.SceneUpdate`: the path being driven.
    pub const PATH: &str = "/mwr/scene/path";
    /// `foxglove.SceneUpdate`: where the robot has been during this run.
    pub const TRAIL: &str = "/mwr/scene/trail";
    /// `foxglove.SceneUpdate`: the reference point.
    pub const REFERENCE: &str = "/mwr/scene/reference";
    /// JSON: cross-track error.
    pub const ERROR: &str = "/mwr/error";
    /// JSON: wheel PWM and velocity commands.
    pub const WHEELS: &str = "/mwr/wheels";
    /// JSON: raw mouse counts, residual, timeouts.
    pub const MICE: &str = "/mwr/mice";
    /// JSON: the link to the robot.
    pub const LINK: &str = "/mwr/link";
    /// JSON: the control loop.
    pub const LOOP: &str = "/mwr/loop";
    /// JSON: the run state (for a state-transitions panel).
    pub const RUN: &str = "/mwr/run";
}

/// The live state the status topics publish, taken from what the control
/// loop publishes (`/api/status`'s source) about ten times a second.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatusFrame {
    /// The link topic.
    pub link: LinkFrame,
    /// The loop topic.
    pub control_loop: LoopFrame,
    /// The mice topic.
    pub mice: MiceFrame,
    /// The run topic.
    pub run: RunFrame,
    /// The robot being driven (for its outline).
    #[serde(skip)]
    pub robot: RobotDescription,
    /// The active run's path.
    #[serde(skip)]
    pub path: Option<Arc<Path>>,
}

/// `/mwr/link`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkFrame {
    /// `disconnected`, `handshaking`, `ready`, `stale` or `mismatch`.
    pub state: &'static str,
    /// Handshakes since the daemon started.
    pub handshakes: u64,
    /// Frames decoded.
    pub frames_ok: u64,
    /// Frames rejected.
    pub frames_bad: u64,
    /// Samples received.
    pub samples: u64,
    /// Samples lost (bridged by the counters).
    pub samples_lost: u64,
    /// Fraction of the last second's samples lost.
    pub loss_fraction: f64,
    /// Battery, mV.
    pub battery_mv: Option<u16>,
    /// The e-stop is latched.
    pub estop: bool,
}

/// `/mwr/loop`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopFrame {
    /// Ticks handled.
    pub ticks: u64,
    /// Ticks that ran late.
    pub overruns: u64,
    /// Nominal period, ms.
    pub period_ms: f64,
    /// Real-time scheduling granted.
    pub realtime: bool,
}

/// `/mwr/mice`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MiceFrame {
    /// Raw counts since the link came up, sensor axes `[[x1, y1], [x2, y2]]`.
    pub counts: [[i64; 2]; 2],
    /// Along-axis disagreement over the fault window, mm.
    pub residual_mm: f64,
    /// The mice disagree (one lifted or slipping).
    pub disagree: bool,
    /// A mouse stopped reporting.
    pub timeout: [bool; 2],
}

/// `/mwr/run`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunFrame {
    /// `idle`, `running`, or how the last run ended (`completed`, …).
    pub state: String,
    /// The run this is about.
    pub run_id: Option<i64>,
    /// Why it ended, if it did.
    pub reason: Option<String>,
}

impl StatusFrame {
    /// The status of a replayed run: a ready link, the run running.
    pub fn replayed(robot: RobotDescription, path: Option<Arc<Path>>, run_id: i64) -> Self {
        StatusFrame {
            link: LinkFrame {
                state: "ready",
                handshakes: 0,
                frames_ok: 0,
                frames_bad: 0,
                samples: 0,
                samples_lost: 0,
                loss_fraction: 0.0,
                battery_mv: None,
                estop: false,
            },
            control_loop: LoopFrame { ticks: 0, overruns: 0, period_ms: 15.0, realtime: false },
            mice: MiceFrame { counts: [[0; 2]; 2], residual_mm: 0.0, disagree: false, timeout: [false; 2] },
            run: RunFrame { state: "running".into(), run_id: Some(run_id), reason: None },
            robot,
            path,
        }
    }

    /// From the loop's published state.
    pub fn from_status(s: &crate::daemon::robot_loop::LoopStatus) -> Self {
        let sup = &s.sup;
        let run = match (&sup.run, &sup.last_run) {
            (Some(r), _) => RunFrame { state: "running".into(), run_id: Some(r.id), reason: None },
            (None, Some(e)) => {
                RunFrame { state: e.state.name().into(), run_id: Some(e.id), reason: e.reason.clone() }
            }
            (None, None) => RunFrame { state: "idle".into(), run_id: None, reason: None },
        };
        StatusFrame {
            link: LinkFrame {
                state: sup.link.name(),
                handshakes: sup.handshakes,
                frames_ok: sup.frames_ok,
                frames_bad: sup.frames_bad,
                samples: sup.samples,
                samples_lost: sup.samples_lost,
                loss_fraction: sup.loss_fraction,
                battery_mv: sup.battery_mv,
                estop: sup.estop,
            },
            control_loop: LoopFrame {
                ticks: s.figures.ticks,
                overruns: s.figures.overruns,
                period_ms: s.figures.period_nominal_ms,
                realtime: s.figures.realtime,
            },
            mice: MiceFrame {
                counts: sup.mouse_counts,
                residual_mm: sup.mouse_residual_mm,
                disagree: sup.mice_disagree,
                timeout: sup.mouse_timeout,
            },
            run,
            robot: sup.robot.clone(),
            path: sup.run_path.clone(),
        }
    }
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
    error: Arc<RawChannel>,
    wheels: Arc<RawChannel>,
    mice: Arc<RawChannel>,
    link: Arc<RawChannel>,
    control_loop: Arc<RawChannel>,
    run: Arc<RawChannel>,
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
            error: json_channel(ctx, topic::ERROR, "mwr.Error", ERROR_SCHEMA)?,
            wheels: json_channel(ctx, topic::WHEELS, "mwr.Wheels", WHEELS_SCHEMA)?,
            mice: json_channel(ctx, topic::MICE, "mwr.Mice", MICE_SCHEMA)?,
            link: json_channel(ctx, topic::LINK, "mwr.Link", LINK_SCHEMA)?,
            control_loop: json_channel(ctx, topic::LOOP, "mwr.Loop", LOOP_SCHEMA)?,
            run: json_channel(ctx, topic::RUN, "mwr.RunState", RUN_SCHEMA)?,
            trail_points: Vec::new(),
            trail_run: None,
            trail_sent_ns: 0,
            robot_sent: None,
            path_sent: None,
        })
    }

    /// One control tick, logged at `ns` (Unix nanoseconds).
    pub fn tick(&mut self, t: &TickTelemetry, ns: u64) {
        let ts = timestamp(ns);
        let meta = PartialMetadata::with_log_time(ns);
        let (x, y) = (t.pose.x_mm * 1e-3, t.pose.y_mm * 1e-3);
        let pose = pose_at(x, y, t.pose.heading_deg.to_radians());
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
        if let Some(r) = t.reference {
            let dot = SpherePrimitive {
                pose: Some(pose_at(r.x_mm * 1e-3, r.y_mm * 1e-3, 0.0)),
                size: Some(Vector3 { x: 0.008, y: 0.008, z: 0.008 }),
                color: Some(rgba(0.95, 0.55, 0.1, 1.0)),
            };
            let e = SceneEntity { spheres: vec![dot], ..entity(ts, WORLD, "reference") };
            self.reference.log_with_meta(&scene(e), meta);
        }
        log_json(&self.error, &ErrorMsg { t_s: t.t_s, run_id: t.run_id, error_mm: t.error_mm }, ns);
        log_json(&self.wheels, &t.wheels, ns);
        self.extend_trail(t.run_id, x, y, ns);
    }

    /// The status topics and the slow parts of the scene, logged at `ns`.
    pub fn status(&mut self, s: &StatusFrame, ns: u64) {
        log_json(&self.link, &s.link, ns);
        log_json(&self.control_loop, &s.control_loop, ns);
        log_json(&self.mice, &s.mice, ns);
        log_json(&self.run, &s.run, ns);
        let due = |sent: u64| ns.saturating_sub(sent) >= SCENE_REPEAT_NS;
        if self.robot_sent.as_ref().is_none_or(|(at, r)| due(*at) || *r != s.robot) {
            self.robot.log_with_meta(
                &scene(robot_entity(&s.robot, timestamp(ns))),
                PartialMetadata::with_log_time(ns),
            );
            self.robot_sent = Some((ns, s.robot.clone()));
        }
        if let Some(p) = &s.path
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

/// A JSON channel with its JSON Schema.
pub fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    name: &str,
    schema: &'static str,
) -> Result<Arc<RawChannel>, foxglove::FoxgloveError> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", schema.as_bytes()))
        .build_raw()
}

/// Logs `msg` as JSON at `ns`.
pub fn log_json<T: Serialize>(ch: &RawChannel, msg: &T, ns: u64) {
    if let Ok(bytes) = serde_json::to_vec(msg) {
        ch.log_with_meta(&bytes, PartialMetadata::with_log_time(ns));
    }
}

#[derive(Serialize)]
struct ErrorMsg {
    t_s: f64,
    run_id: Option<i64>,
    error_mm: Option<f64>,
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
    // Wheels 1..4 as the robot description numbers them: front left,
    // front right, rear left, rear right.
    let wheels = [(-hx, hy), (hx, hy), (-hx, -hy), (hx, -hy)]
        .map(|(x, y)| CubePrimitive {
            pose: Some(pose_at(x, y, 0.0)),
            size: Some(Vector3 { x: 0.4 * d, y: d, z: 0.01 }),
            color: Some(rgba(0.25, 0.25, 0.25, 0.9)),
        })
        .to_vec();
    let mouse = |y: f64| SpherePrimitive {
        pose: Some(pose_at(0.0, y, 0.0)),
        size: Some(Vector3 { x: 0.012, y: 0.012, z: 0.012 }),
        color: Some(rgba(0.8, 0.2, 0.2, 1.0)),
    };
    SceneEntity {
        lines: vec![outline],
        cubes: wheels,
        spheres: vec![mouse(0.0), mouse(r.mouse_spacing_mm * 1e-3)],
        metadata: vec![foxglove::messages::KeyValuePair { key: "name".into(), value: r.name.clone() }],
        ..entity(ts, BASE_LINK, "robot")
    }
}

const ERROR_SCHEMA: &str = r#"{"type":"object","title":"mwr.Error","properties":{
"t_s":{"type":"number","description":"run time, s (robot clock)"},
"run_id":{"type":["integer","null"]},
"error_mm":{"type":["number","null"],"description":"cross-track error of the estimated pose, mm"}}}"#;

const WHEELS_SCHEMA: &str = r#"{"type":"object","title":"mwr.Wheels","properties":{
"v_mm_s":{"type":"array","items":{"type":"number"},"minItems":4,"maxItems":4,"description":"wheel velocity commands (45° pair velocity), mm/s, wheels 1-4"},
"pwm":{"type":"array","items":{"type":"integer"},"minItems":4,"maxItems":4,"description":"signed duty sent, wheels 1-4"}}}"#;

const MICE_SCHEMA: &str = r#"{"type":"object","title":"mwr.Mice","properties":{
"counts":{"type":"array","items":{"type":"array","items":{"type":"integer"}},"description":"raw counts since the link came up, [[x1,y1],[x2,y2]], sensor axes"},
"residual_mm":{"type":"number"},"disagree":{"type":"boolean"},
"timeout":{"type":"array","items":{"type":"boolean"}}}}"#;

const LINK_SCHEMA: &str = r#"{"type":"object","title":"mwr.Link","properties":{
"state":{"type":"string","enum":["disconnected","handshaking","ready","stale","mismatch"]},
"handshakes":{"type":"integer"},"frames_ok":{"type":"integer"},"frames_bad":{"type":"integer"},
"samples":{"type":"integer"},"samples_lost":{"type":"integer"},"loss_fraction":{"type":"number"},
"battery_mv":{"type":["integer","null"]},"estop":{"type":"boolean"}}}"#;

const LOOP_SCHEMA: &str = r#"{"type":"object","title":"mwr.Loop","properties":{
"ticks":{"type":"integer"},"overruns":{"type":"integer"},"period_ms":{"type":"number"},"realtime":{"type":"boolean"}}}"#;

const RUN_SCHEMA: &str = r#"{"type":"object","title":"mwr.RunState","properties":{
"state":{"type":"string","enum":["idle","running","completed","aborted","failed","interrupted"]},
"run_id":{"type":["integer","null"]},"reason":{"type":["string","null"]}}}"#;

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [&str; 12] = [
        topic::POSE,
        topic::TF,
        topic::ROBOT,
        topic::PATH,
        topic::TRAIL,
        topic::REFERENCE,
        topic::ERROR,
        topic::WHEELS,
        topic::MICE,
        topic::LINK,
        topic::LOOP,
        topic::RUN,
    ];

    /// The shipped layout names only topics (and fields) that exist: a
    /// renamed topic would leave a panel empty.
    #[test]
    fn the_layout_shows_topics_that_exist() {
        let layout: serde_json::Value =
            serde_json::from_str(include_str!("../../dashboards/mwr.foxglove-layout.json")).unwrap();
        let mut used = Vec::new();
        for (id, cfg) in layout["configById"].as_object().unwrap() {
            for p in cfg["paths"].as_array().into_iter().flatten() {
                used.push((id.clone(), p["value"].as_str().unwrap().to_string()));
            }
            for t in cfg["topics"].as_object().into_iter().flatten().map(|(t, _)| t) {
                used.push((id.clone(), t.clone()));
            }
            if let Some(t) = cfg["topicPath"].as_str() {
                used.push((id.clone(), t.to_string()));
            }
        }
        assert!(used.len() >= 10, "{used:?}");
        let fields: [(&str, &[&str]); 4] = [
            (topic::ERROR, &["error_mm"]),
            (topic::WHEELS, &["pwm", "v_mm_s"]),
            (topic::RUN, &["state"]),
            (topic::LINK, &["state"]),
        ];
        for (panel, path) in used {
            let (t, field) = path.split_once('.').unwrap_or((&path, ""));
            assert!(ALL.contains(&t), "{panel} shows {t}, which is not published");
            let field = field.split('[').next().unwrap();
            if let Some((_, known)) = fields.iter().find(|(ft, _)| *ft == t).filter(|_| !field.is_empty()) {
                assert!(known.contains(&field), "{panel}: {t} has no field {field}");
            }
        }
    }

    #[test]
    fn poses_go_out_in_metres_turned_counter_clockwise_and_a_run_starts_its_trail() {
        let ctx = Context::new();
        let mut ch = Channels::new(&ctx).unwrap();
        let t = TickTelemetry {
            t_s: 1.0,
            run_id: Some(3),
            pose: crate::supervisor::status::PoseJson { x_mm: 120.0, y_mm: -40.0, heading_deg: 90.0 },
            reference: Some(crate::supervisor::status::PointJson { x_mm: 121.0, y_mm: -40.0 }),
            error_mm: Some(1.0),
            wheels: crate::supervisor::status::WheelsJson { v_mm_s: [1.0; 4], pwm: [60; 4] },
            link_state: crate::supervisor::LinkPhase::Ready,
            rotating: false,
            estop: false,
            degraded: false,
        };
        let pose = pose_at(t.pose.x_mm * 1e-3, t.pose.y_mm * 1e-3, t.pose.heading_deg.to_radians());
        let p = pose.position.unwrap();
        assert_eq!((p.x, p.y), (0.12, -0.04));
        let q = pose.orientation.unwrap();
        // 90° counter-clockwise about +z.
        assert!((q.z - (0.5f64).sqrt()).abs() < 1e-12 && (q.w - (0.5f64).sqrt()).abs() < 1e-12);
        ch.tick(&t, 1);
        assert_eq!(ch.trail_run, Some(3));
    }
}
