//! Foxglove as a remote control: a `geometry_msgs/Twist`-shaped JSON topic
//! the Teleop panel publishes (under the teleop deadman), the run defaults
//! as parameters, and the e-stop, its clear and stopping the run as
//! services — only with `--foxglove-control`, since the Foxglove port
//! carries no token.
//!
//! The server always offers the capabilities, so that a client's publish,
//! parameter write or call is answered: without the flag it is refused
//! with a status naming the flag (and the daemon logs the first refusal of
//! each kind). What the robot does is the daemon's to decide: this module
//! turns protocol messages into calls on a [`RobotControl`], bound once the
//! daemon's API exists (the server starts before it).
//!
//! A ROS `Twist` is in metres and radians, `x` forward and `y` to the left
//! (REP 103); mwr's robot frame is `x` to the right and `y` forward, in
//! mm. So `vx_mm_s = −linear.y·1000`, `vy_mm_s = linear.x·1000`,
//! `omega_deg_s = angular.z` in degrees.

use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use foxglove::Schema;
use foxglove::websocket::service::{Service, ServiceSchema};
use foxglove::websocket::{
    AnyClient, Client, ClientChannel, GetParametersResponder, Parameter, ParameterHandler, ParameterValue,
    SetParametersResponder, Status,
};
use serde::Deserialize;

use crate::control::run::RunConfig;
use crate::control::teleop::{self, TeleopCommand};

/// An answer the daemon gives later.
pub type Reply<T> = Pin<Box<dyn Future<Output = Result<T, String>> + Send>>;

/// What a Foxglove client may ask of the robot; the daemon implements it
/// on its API's state.
pub trait RobotControl: Send + Sync + 'static {
    /// A teleop command (it holds for the default lease).
    fn teleop(&self, c: TeleopCommand) -> Reply<()>;
    /// End the teleop session now.
    fn stop_teleop(&self) -> Reply<()>;
    /// Motors off, the run aborted, runs refused until cleared.
    fn estop(&self) -> Reply<String>;
    /// Runs allowed again.
    fn estop_clear(&self) -> Reply<String>;
    /// Stop the running run.
    fn stop_run(&self) -> Reply<String>;
    /// The defaults for new runs.
    fn run_defaults(&self) -> Reply<RunConfig>;
    /// New defaults, validated and stored as `PUT /api/config` does.
    fn set_run_defaults(&self, c: RunConfig) -> Reply<RunConfig>;
}

/// What the Foxglove server offers for control, and to whom it hands it.
pub struct ControlDoor {
    enabled: bool,
    control: OnceLock<Arc<dyn RobotControl>>,
    /// Which refusals were logged already (publish, parameters, services).
    logged: [AtomicBool; 3],
    /// Clients that drove, by id: their leaving stops the session.
    drivers: Mutex<Vec<u32>>,
}

/// The refusal a client reads without `--foxglove-control`.
pub const OFF: &str = "Foxglove control is off: start mwr with --foxglove-control to drive the robot, set \
    parameters or call services from Foxglove (the Foxglove port carries no token)";

/// The parameters' names: the run defaults' scalar fields.
const PREFIX: &str = "run.";

impl ControlDoor {
    /// A door, open for control when `enabled`.
    pub fn new(enabled: bool) -> Arc<Self> {
        Arc::new(Self {
            enabled,
            control: OnceLock::new(),
            logged: Default::default(),
            drivers: Mutex::default(),
        })
    }

    /// Hands the door the daemon's control (once; later calls are ignored).
    pub fn bind(&self, control: Arc<dyn RobotControl>) {
        let _ = self.control.set(control);
    }

    /// The control, when enabled and bound; otherwise the refusal, logged
    /// the first time for `kind`.
    fn control(&self, kind: usize) -> Result<Arc<dyn RobotControl>, String> {
        if !self.enabled {
            if !self.logged[kind].swap(true, Ordering::Relaxed) {
                let what = ["a teleop publish", "a parameter write", "a service call"][kind];
                tracing::warn!("refused {what} from a Foxglove client: {OFF}");
            }
            return Err(OFF.to_string());
        }
        self.control.get().cloned().ok_or_else(|| "the daemon is still starting".to_string())
    }

    /// The services: e-stop, its clear, stop the run (`std_srvs/Trigger`-shaped JSON).
    pub fn services(self: &Arc<Self>) -> Vec<Service> {
        type Call = fn(&dyn RobotControl) -> Reply<String>;
        let calls: [(&str, Call); 3] = [
            ("/mwr/estop", |c| c.estop()),
            ("/mwr/estop_clear", |c| c.estop_clear()),
            ("/mwr/stop_run", |c| c.stop_run()),
        ];
        calls
            .into_iter()
            .map(|(name, call)| {
                let door = self.clone();
                Service::builder(name, trigger_schema()).async_handler_fn(move |_req| {
                    let control = door.control(2);
                    async move {
                        let message = call(control?.as_ref()).await?;
                        Ok::<_, String>(
                            serde_json::json!({ "success": true, "message": message }).to_string(),
                        )
                    }
                })
            })
            .collect()
    }

    /// A client advertised a channel: only Twist-shaped JSON is driven.
    pub fn advertised(&self, client: &Client, ch: &ClientChannel) {
        if !is_twist(ch) {
            client.send_status(Status::warning(format!(
                "mwr ignores {} ({} {}): it drives from geometry_msgs/Twist JSON only (the Teleop panel)",
                ch.topic, ch.encoding, ch.schema_name
            )));
        } else if self.enabled {
            client.send_status(Status::info(format!(
                "mwr drives from {}: each message holds for {} ms, so publish at 5 Hz or more (the Teleop \
                 panel's publish rate)",
                ch.topic,
                teleop::LEASE_MS
            )));
        }
    }

    /// A client's message on `ch`.
    pub fn message(&self, client: &Client, ch: &ClientChannel, payload: &[u8]) {
        if !is_twist(ch) {
            return;
        }
        let control = match self.control(0) {
            Ok(c) => c,
            Err(why) => return client.send_status(Status::error(why)),
        };
        let cmd = match serde_json::from_slice::<Twist>(payload) {
            Ok(t) => t.command(),
            Err(e) => return client.send_status(Status::error(format!("{}: not a Twist: {e}", ch.topic))),
        };
        if let Ok(mut d) = self.drivers.lock()
            && !d.contains(&client.id().into())
        {
            d.push(client.id().into());
        }
        let client = client.clone();
        tokio::spawn(async move {
            if let Err(why) = control.teleop(cmd).await {
                client.send_status(Status::warning(format!("teleop refused: {why}")));
            }
        });
    }

    /// A client stopped publishing (unadvertised or left): if it drove,
    /// the session stops now rather than at the end of its lease.
    pub fn left(&self, client: &Client) {
        let drove = self.drivers.lock().is_ok_and(|mut d| {
            let before = d.len();
            d.retain(|id| *id != u32::from(client.id()));
            d.len() != before
        });
        if drove && let Some(c) = self.control.get().cloned() {
            tokio::spawn(async move {
                let _ = c.stop_teleop().await;
            });
        }
    }
}

/// Whether a client channel carries Twist-shaped JSON.
fn is_twist(ch: &ClientChannel) -> bool {
    ch.encoding == "json" && (ch.schema_name.ends_with("/Twist") || ch.schema_name == "Twist")
}

/// A `geometry_msgs/Twist` in JSON (ROS conventions: m/s, rad/s, x forward, y left).
#[derive(Debug, Default, Deserialize)]
struct Twist {
    #[serde(default)]
    linear: Vector3,
    #[serde(default)]
    angular: Vector3,
}

#[derive(Debug, Default, Deserialize)]
struct Vector3 {
    #[serde(default)]
    x: f64,
    #[serde(default)]
    y: f64,
    #[serde(default)]
    z: f64,
}

impl Twist {
    /// The teleop command, each part held to its bound (the robot's own
    /// limits apply after).
    fn command(&self) -> TeleopCommand {
        let clamp = |b: crate::bound::Bound, v: f64| if v.is_finite() { v.clamp(b.lo, b.hi) } else { 0.0 };
        TeleopCommand {
            vx_mm_s: clamp(teleop::VX, -self.linear.y * 1e3),
            vy_mm_s: clamp(teleop::VY, self.linear.x * 1e3),
            omega_deg_s: clamp(teleop::TURN, self.angular.z.to_degrees()),
            lease_ms: None,
        }
    }
}

/// `std_srvs/Trigger`'s shape in JSON Schema: no request, `{success, message}` back.
fn trigger_schema() -> ServiceSchema {
    let request = br#"{"type":"object","properties":{}}"#.to_vec();
    let response = br#"{"type":"object","properties":{"success":{"type":"boolean"},"message":{"type":"string"}},"required":["success","message"]}"#.to_vec();
    ServiceSchema::new("std_srvs/Trigger")
        .with_request("json", Schema::new("std_srvs/Trigger_Request", "jsonschema", request))
        .with_response("json", Schema::new("std_srvs/Trigger_Response", "jsonschema", response))
}

/// The run defaults as parameters: every scalar field of [`RunConfig`]'s
/// JSON, nested ones by dotted name (`run.lag_plus.ct_kp`).
fn to_parameters(c: &RunConfig) -> Vec<Parameter> {
    let mut out = Vec::new();
    if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(c) {
        flatten(PREFIX, &m, &mut out);
    }
    out
}

fn flatten(prefix: &str, m: &serde_json::Map<String, serde_json::Value>, out: &mut Vec<Parameter>) {
    for (k, v) in m {
        let name = format!("{prefix}{k}");
        match v {
            serde_json::Value::Object(inner) => flatten(&format!("{name}."), inner, out),
            serde_json::Value::Number(n) => out.push(Parameter::float64(name, n.as_f64().unwrap_or(0.0))),
            serde_json::Value::Bool(b) => out.push(Parameter::bool(name, *b)),
            serde_json::Value::String(s) => out.push(Parameter::string(name, s.clone())),
            _ => {}
        }
    }
}

/// `base` with the named parameters set, read back as a [`RunConfig`] (so
/// an unknown name or a wrong type is refused by name).
fn with_parameters(base: &RunConfig, params: &[Parameter]) -> Result<RunConfig, String> {
    let mut v = serde_json::to_value(base).map_err(|e| e.to_string())?;
    for p in params {
        let path = p
            .name
            .strip_prefix(PREFIX)
            .ok_or_else(|| format!("no parameter {} (they start with {PREFIX})", p.name))?;
        let value = match &p.value {
            Some(ParameterValue::Float64(x)) => serde_json::json!(x),
            Some(ParameterValue::Integer(i)) => serde_json::json!(i),
            Some(ParameterValue::Bool(b)) => serde_json::json!(b),
            Some(ParameterValue::String(s)) => serde_json::json!(s),
            _ => return Err(format!("parameter {}: a number, a boolean or a string", p.name)),
        };
        let mut at = &mut v;
        for key in path.split('.') {
            at = at.get_mut(key).ok_or_else(|| format!("no parameter {}", p.name))?;
        }
        *at = value;
    }
    crate::strict_json::from_value::<RunConfig>(&v).map_err(crate::strict_json::field_message)
}

/// The run defaults as Foxglove parameters.
pub struct Parameters(pub Arc<ControlDoor>);

impl ParameterHandler for Parameters {
    fn get(
        &self,
        _client: AnyClient,
        names: Vec<String>,
        _request_id: Option<String>,
        responder: GetParametersResponder,
    ) {
        let Some(c) = self.0.control.get().cloned() else { return responder.respond(Vec::new()) };
        tokio::spawn(async move {
            let all = c.run_defaults().await.map(|d| to_parameters(&d)).unwrap_or_default();
            let wanted: Vec<Parameter> =
                all.into_iter().filter(|p| names.is_empty() || names.contains(&p.name)).collect();
            responder.respond(wanted);
        });
    }

    fn set(
        &self,
        client: AnyClient,
        parameters: Vec<Parameter>,
        _request_id: Option<String>,
        responder: SetParametersResponder,
    ) {
        let c = match self.0.control(1) {
            Ok(c) => c,
            Err(why) => {
                client.send_error(why);
                return responder.respond(Vec::new());
            }
        };
        tokio::spawn(async move {
            let result = async {
                let base = c.run_defaults().await?;
                let new = with_parameters(&base, &parameters)?;
                c.set_run_defaults(new).await
            }
            .await;
            match result {
                Ok(d) => {
                    let asked = |p: &Parameter| parameters.iter().any(|q| q.name == p.name);
                    responder.respond(to_parameters(&d).into_iter().filter(asked).collect());
                }
                Err(why) => {
                    client.send_error(format!("parameters not set: {why}"));
                    responder.respond(Vec::new());
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ros_twist_becomes_the_robot_frames_command_within_its_bounds() {
        let t: Twist =
            serde_json::from_str(r#"{"linear":{"x":0.1,"y":0.05,"z":0},"angular":{"x":0,"y":0,"z":0.5}}"#)
                .unwrap();
        let c = t.command();
        assert!((c.vy_mm_s - 100.0).abs() < 1e-9, "forward is x: {c:?}");
        assert!((c.vx_mm_s + 50.0).abs() < 1e-9, "left is +y, the robot's x is to its right: {c:?}");
        assert!((c.omega_deg_s - 0.5f64.to_degrees()).abs() < 1e-9);
        let fast: Twist = serde_json::from_str(r#"{"linear":{"x":5},"angular":{"z":-100}}"#).unwrap();
        let c = fast.command();
        assert_eq!((c.vy_mm_s, c.omega_deg_s), (1000.0, -360.0), "held to the bounds");
        assert!(c.validate().is_ok());
    }

    #[test]
    fn parameters_are_the_run_defaults_and_writes_are_read_strictly() {
        let d = RunConfig::default();
        let ps = to_parameters(&d);
        let names: Vec<&str> = ps.iter().map(|p| p.name.as_str()).collect();
        for n in ["run.controller", "run.speed_mm_s", "run.pos_kp", "run.head_kp", "run.lag_plus.ct_kp"] {
            assert!(names.contains(&n), "{n} in {names:?}");
        }
        let set = |name: &str, v: ParameterValue| {
            with_parameters(&d, &[Parameter { name: name.into(), r#type: None, value: Some(v) }])
        };
        assert_eq!(set("run.pos_kp", ParameterValue::Float64(3.5)).unwrap().pos_kp, 3.5);
        assert_eq!(set("run.lag_plus.ct_kp", ParameterValue::Integer(4)).unwrap().lag_plus.ct_kp, 4.0);
        assert!(
            set("run.controller", ParameterValue::String("fast".into())).unwrap_err().contains("controller")
        );
        assert!(
            set("run.nothing", ParameterValue::Float64(1.0))
                .unwrap_err()
                .contains("no parameter run.nothing")
        );
        assert!(set("pos_kp", ParameterValue::Float64(1.0)).is_err());
    }
}
