//! The messages of VDA 5050 2.0.0, named field for field as its JSON
//! schemas name them. What comes in (`order`, `instantActions`) is read
//! leniently — the standard lets a master control add fields — and checked
//! by [`super::order`]; what goes out is built to validate against the
//! schemas (the test command checks every message a session publishes).

use serde::{Deserialize, Serialize};

/// The header every message carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Header {
    /// Counts the messages of one topic, from 0.
    pub header_id: u32,
    /// ISO 8601, UTC.
    pub timestamp: String,
    /// The protocol version.
    pub version: String,
    /// The vehicle's manufacturer.
    pub manufacturer: String,
    /// Its serial number.
    pub serial_number: String,
}

impl Header {
    /// The header of message `header_id` of a topic, stamped now.
    pub fn now(header_id: u32, manufacturer: &str, serial_number: &str) -> Self {
        Self {
            header_id,
            timestamp: super::clock::iso8601(super::clock::unix_now_s()),
            version: super::VERSION.into(),
            manufacturer: manufacturer.into(),
            serial_number: serial_number.into(),
        }
    }
}

/// An action (on a node, an edge, or instant).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Action {
    /// What to do.
    pub action_type: String,
    /// Its id.
    pub action_id: String,
    /// `NONE`, `SOFT` or `HARD`.
    #[serde(default)]
    pub blocking_type: String,
    /// Its parameters.
    #[serde(default)]
    pub action_parameters: Vec<ActionParameter>,
}

/// One parameter of an action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionParameter {
    /// The key.
    pub key: String,
    /// The value (a number, string, boolean or array).
    pub value: serde_json::Value,
}

/// A node's position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct NodePosition {
    /// Map x, m.
    pub x: f64,
    /// Map y, m.
    pub y: f64,
    /// The vehicle's orientation on the node, rad; absent: any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// How far from the node counts as on it, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub allowed_deviation_xy: Option<f64>,
    /// How far from `theta` counts as on it, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub allowed_deviation_theta: Option<f64>,
    /// The map.
    pub map_id: String,
}

/// A node of an order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Node {
    /// Its id.
    pub node_id: String,
    /// Its place in the order's sequence (even, from 0).
    pub sequence_id: u32,
    /// Part of the base (`true`) or the horizon.
    pub released: bool,
    /// Where it is.
    #[serde(default)]
    pub node_position: Option<NodePosition>,
    /// What to do there.
    #[serde(default)]
    pub actions: Vec<Action>,
}

/// A NURBS control point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlPoint {
    /// Map x, m.
    pub x: f64,
    /// Map y, m.
    pub y: f64,
    /// Its weight; absent: 1.
    #[serde(default)]
    pub weight: Option<f64>,
}

/// An edge's NURBS trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Trajectory {
    /// Its degree.
    pub degree: i64,
    /// Its knots, within 0..1.
    pub knot_vector: Vec<f64>,
    /// Its control points.
    pub control_points: Vec<ControlPoint>,
}

/// An edge of an order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Edge {
    /// Its id.
    pub edge_id: String,
    /// Its place in the order's sequence (odd).
    pub sequence_id: u32,
    /// Part of the base (`true`) or the horizon.
    pub released: bool,
    /// The node it leaves.
    pub start_node_id: String,
    /// The node it reaches.
    pub end_node_id: String,
    /// Fastest along it, m/s.
    #[serde(default)]
    pub max_speed: Option<f64>,
    /// The orientation on it, rad: from the tangent (`TANGENTIAL`) or the map (`GLOBAL`).
    #[serde(default)]
    pub orientation: Option<f64>,
    /// `TANGENTIAL` (the default) or `GLOBAL`.
    #[serde(default)]
    pub orientation_type: Option<String>,
    /// Whether the vehicle may turn on it.
    #[serde(default)]
    pub rotation_allowed: Option<bool>,
    /// The curve to follow; absent: the straight line.
    #[serde(default)]
    pub trajectory: Option<Trajectory>,
    /// What to do on it.
    #[serde(default)]
    pub actions: Vec<Action>,
}

/// An order (the header's fields are not needed to drive it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Order {
    /// Its id.
    pub order_id: String,
    /// Which update of it.
    pub order_update_id: u32,
    /// Its nodes, in sequence.
    pub nodes: Vec<Node>,
    /// Its edges, in sequence.
    pub edges: Vec<Edge>,
}

/// Instant actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstantActions {
    /// The actions, done in order. Read under version 1.1's name
    /// `instantActions` too: `vda-5050-lib`'s master controller (1.4.0)
    /// still sends that name in 2.0.0 messages.
    #[serde(alias = "instantActions")]
    pub actions: Vec<Action>,
}

/// A node still to be reached, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct NodeState {
    /// Its id.
    pub node_id: String,
    /// Its sequence id.
    pub sequence_id: u32,
    /// Base or horizon.
    pub released: bool,
    /// Where it is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub node_position: Option<NodePosition>,
}

/// An edge still to be driven, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct EdgeState {
    /// Its id.
    pub edge_id: String,
    /// Its sequence id.
    pub sequence_id: u32,
    /// Base or horizon.
    pub released: bool,
}

/// The vehicle's pose in the map.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct AgvPosition {
    /// Map x, m.
    pub x: f64,
    /// Map y, m.
    pub y: f64,
    /// Orientation, rad, within ±π.
    pub theta: f64,
    /// The map.
    pub map_id: String,
    /// Whether the pose is known in that map.
    pub position_initialized: bool,
}

/// The vehicle's velocity in its own frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Velocity {
    /// Forward, m/s.
    pub vx: f64,
    /// To the left, m/s.
    pub vy: f64,
    /// Turning, rad/s counter-clockwise.
    pub omega: f64,
}

/// What an action is doing.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct ActionState {
    /// Its id.
    pub action_id: String,
    /// Its type.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub action_type: Option<String>,
    /// `WAITING`, `INITIALIZING`, `RUNNING`, `PAUSED`, `FINISHED` or `FAILED`.
    pub action_status: &'static str,
    /// What it came to, in words.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub result_description: Option<String>,
}

/// The battery.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct BatteryState {
    /// State of charge, %.
    pub battery_charge: f64,
    /// Voltage, V.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub battery_voltage: Option<f64>,
    /// Charging.
    pub charging: bool,
}

/// A key and value an error refers to.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct ErrorReference {
    /// What it names (`orderId`, `actionId`, `topic`, …).
    pub reference_key: String,
    /// Its value.
    pub reference_value: String,
}

/// An error or warning, in `state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct VdaError {
    /// Its type (`validationError`, `orderError`, `orderUpdateError`, …).
    pub error_type: String,
    /// What it refers to.
    pub error_references: Vec<ErrorReference>,
    /// In words.
    pub error_description: String,
    /// `WARNING` or `FATAL`.
    pub error_level: &'static str,
}

/// The safety state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct SafetyState {
    /// The e-stop's acknowledgement: `NONE` (not active) or `REMOTE`
    /// (cleared over the API).
    #[serde(rename = "eStop")]
    pub e_stop: &'static str,
    /// A protective field is violated.
    pub field_violation: bool,
}

/// The `state` message, but its header.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct State {
    /// The current (or last) order's id; `""` before any.
    pub order_id: String,
    /// Its update id.
    pub order_update_id: u32,
    /// The last node reached; `""` before any.
    pub last_node_id: String,
    /// Its sequence id.
    pub last_node_sequence_id: u32,
    /// The vehicle is moving.
    pub driving: bool,
    /// Paused by `startPause`.
    pub paused: bool,
    /// The base is nearly driven and the horizon waits.
    pub new_base_request: bool,
    /// `AUTOMATIC`: driven by master control.
    pub operating_mode: &'static str,
    /// Nodes still to reach.
    pub node_states: Vec<NodeState>,
    /// Edges still to drive.
    pub edge_states: Vec<EdgeState>,
    /// The pose in the map.
    pub agv_position: AgvPosition,
    /// The velocity.
    pub velocity: Velocity,
    /// Loads (mwr carries none it knows of).
    pub loads: Vec<serde_json::Value>,
    /// The actions' states.
    pub action_states: Vec<ActionState>,
    /// The battery.
    pub battery_state: BatteryState,
    /// Errors and warnings.
    pub errors: Vec<VdaError>,
    /// Information.
    pub information: Vec<serde_json::Value>,
    /// Safety.
    pub safety_state: SafetyState,
}

/// A message with its header: the header's fields first, then the body's.
#[derive(Debug, Clone, Serialize)]
pub struct Stamped<'a, T: Serialize> {
    /// The header.
    #[serde(flatten)]
    pub header: &'a Header,
    /// The body.
    #[serde(flatten)]
    pub body: &'a T,
}

/// The `connection` message, but its header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Connection {
    /// `ONLINE`, `OFFLINE` or `CONNECTIONBROKEN`.
    pub connection_state: &'static str,
}

/// The `visualization` message, but its header.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Visualization {
    /// The pose in the map.
    pub agv_position: AgvPosition,
    /// The velocity.
    pub velocity: Velocity,
}
