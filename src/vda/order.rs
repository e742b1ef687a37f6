//! The vehicle's order and instant actions, sans-IO: what master control
//! sends goes in, what to drive (or stop) comes out, and [`Vehicle::state`]
//! says where everything stands in the standard's words.
//!
//! An order is driven one edge at a time, each a run under the supervisor
//! like every other ([`super::legs`]). Its first node must be where the
//! robot is; each edge whose end node is released (the base) is driven in
//! sequence, and the robot waits at the base's end for an update that
//! extends it (same `orderId`, a higher `orderUpdateId`, starting at the
//! base's last node). What cannot be driven is rejected with the
//! standard's error types, kept in `errors` until an order is accepted.

use std::collections::VecDeque;

pub use super::check::MAX_COORD_MM;
use super::check::{check, init_position, param};
use super::frame::MapFrame;
use super::legs::{Leg, legs};
use super::messages::{
    Action, ActionState, EdgeState, ErrorReference, InstantActions, Node, NodeState, Order, VdaError,
};
use crate::geometry::Pose;

/// How far the first node of a new order may be from the robot when it
/// gives no `allowedDeviationXy`, m.
pub const START_DEVIATION_M: f64 = 0.1;
/// The warnings an order's rejection leaves, until an order is taken.
const REJECTIONS: [&str; 4] = ["validationError", "orderError", "orderUpdateError", "noRouteError"];
/// Action states kept (the oldest go first).
const MAX_ACTION_STATES: usize = 64;

/// The instant actions mwr does.
pub const INSTANT_ACTIONS: [&str; 6] =
    ["cancelOrder", "startPause", "stopPause", "stateRequest", "factsheetRequest", "initPosition"];

/// What the daemon is to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Start a run of this leg.
    Drive(Leg),
    /// Stop the leg's run (its end is reported back with [`Vehicle::leg_ended`]).
    Stop(String),
    /// Publish the factsheet.
    Factsheet,
}

#[derive(Debug, Clone)]
struct Active {
    id: String,
    update: u32,
    nodes: Vec<Node>,
    edges: Vec<crate::vda::messages::Edge>,
    /// Nodes `..reached` are traversed (the first as soon as it is taken).
    reached: usize,
    /// The rest of the edge being driven (its leg and a turn on the node).
    legs: VecDeque<Leg>,
    /// The order was cancelled or stopped: nothing more is driven.
    over: bool,
}

impl Active {
    /// The index of the last node of the base.
    fn base_end(&self) -> usize {
        self.nodes.iter().rposition(|n| n.released).unwrap_or(0)
    }

    /// Nothing of the base is left to drive.
    fn done(&self) -> bool {
        self.over || self.reached > self.base_end()
    }

    /// Nodes are left to reach, in the base or the horizon.
    fn active(&self) -> bool {
        !self.over && self.reached < self.nodes.len()
    }
}

/// What the robot is doing, as the daemon sees it.
#[derive(Debug, Clone, Default)]
pub struct Robot {
    /// The estimated world pose.
    pub pose: Pose,
}

/// The vehicle's side of the protocol.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Where the world sits in the fleet's map.
    pub frame: MapFrame,
    /// The current order, kept once it ends (the state names the last one).
    order: Option<Active>,
    last_node: (String, u32),
    paused: bool,
    /// A leg's run is driving (between `Drive` and `leg_ended`).
    running: bool,
    /// Instant actions waiting for the leg's run to stop: (id, type).
    stopping: Vec<(String, String)>,
    actions: Vec<ActionState>,
    errors: Vec<VdaError>,
}

fn reference(key: &str, value: impl ToString) -> ErrorReference {
    ErrorReference { reference_key: key.into(), reference_value: value.to_string() }
}

/// What an order's rejection refers to (master control matches it to the order).
fn order_refs(o: &Order) -> Vec<ErrorReference> {
    vec![
        reference("topic", "order"),
        reference("orderId", &o.order_id),
        reference("orderUpdateId", o.order_update_id),
    ]
}

fn warning(kind: &str, refs: Vec<ErrorReference>, description: String) -> VdaError {
    VdaError {
        error_type: kind.into(),
        error_references: refs,
        error_description: description,
        error_level: "WARNING",
    }
}

impl Vehicle {
    /// A vehicle with no order, placed in the map by `frame`.
    pub fn new(frame: MapFrame) -> Self {
        Self {
            frame,
            order: None,
            last_node: (String::new(), 0),
            paused: false,
            running: false,
            stopping: Vec::new(),
            actions: Vec::new(),
            errors: Vec::new(),
        }
    }

    /// The order being driven (its id): nodes are left to reach, in its
    /// base or its horizon.
    pub fn driving_order(&self) -> Option<&str> {
        self.order.as_ref().filter(|o| o.active()).map(|o| o.id.as_str())
    }

    /// Drops the warnings of these types.
    fn clear(&mut self, kinds: &[&str]) {
        self.errors.retain(|e| !kinds.contains(&e.error_type.as_str()));
    }

    /// A message that could not be read at all: a `validationError` until
    /// an order is taken.
    pub fn malformed(&mut self, topic: &str, why: String) {
        self.clear(&["validationError"]);
        self.errors.push(warning("validationError", vec![reference("topic", topic)], why));
    }

    /// A cancel or a pause waits for the leg's run to stop (and the
    /// robot to stand still): its action reports `FINISHED` then.
    pub fn stopping(&self) -> bool {
        !self.stopping.is_empty()
    }

    /// Paused by `startPause`.
    pub fn paused(&self) -> bool {
        self.paused
    }

    /// An order from master control. `busy` says why no run may start now
    /// (another run over REST, the e-stop), if one may not.
    pub fn order(&mut self, o: Order, now: Pose, busy: Option<String>) -> Vec<Effect> {
        let refs = order_refs(&o);
        let reject = |me: &mut Self, kind: &str, why: String| {
            me.clear(&REJECTIONS);
            me.errors.push(warning(kind, refs.clone(), why));
            Vec::new()
        };
        if let Err((kind, why)) = check(&o, &self.frame) {
            return reject(self, kind, why);
        }
        let same = self.order.as_ref().filter(|a| a.id == o.order_id).map(|a| a.update);
        match same {
            Some(u) if o.order_update_id == u => return Vec::new(),
            Some(u) if o.order_update_id < u => {
                return reject(
                    self,
                    "orderUpdateError",
                    format!("order {} is at update {u}; update {} is stale", o.order_id, o.order_update_id),
                );
            }
            Some(_) => return self.update(o),
            None => {}
        }
        if let Some(a) = self.order.as_ref().filter(|a| !a.done()) {
            return reject(
                self,
                "orderUpdateError",
                format!(
                    "order {} is still being driven; cancel it (cancelOrder) before order {}",
                    a.id, o.order_id
                ),
            );
        }
        if let Some(why) = busy {
            return reject(self, "orderError", format!("mwr cannot take order {} now: {why}", o.order_id));
        }
        let first = &o.nodes[0];
        let Some(p) = first.node_position.as_ref() else {
            return reject(self, "orderError", format!("node {} has no nodePosition", first.node_id));
        };
        let here = self.frame.to_map(now);
        let d = ((here.x_m - p.x).powi(2) + (here.y_m - p.y).powi(2)).sqrt();
        let allowed = p.allowed_deviation_xy.unwrap_or(START_DEVIATION_M).max(1e-3);
        if d > allowed {
            return reject(
                self,
                "noRouteError",
                format!(
                    "the first node {} is {d:.3} m from the robot, farther than {allowed:.3} m: start the order where the robot is",
                    first.node_id
                ),
            );
        }
        self.clear(&REJECTIONS);
        self.clear(&["noOrderToCancel"]);
        self.last_node = (first.node_id.clone(), first.sequence_id);
        self.order = Some(Active {
            id: o.order_id,
            update: o.order_update_id,
            nodes: o.nodes,
            edges: o.edges,
            reached: 1,
            legs: VecDeque::new(),
            over: false,
        });
        self.next()
    }

    /// An update of the active order: it must start at the base's last node.
    fn update(&mut self, o: Order) -> Vec<Effect> {
        let a = self.order.as_mut().expect("an order with this id");
        let end = a.base_end();
        let base_last = &a.nodes[end];
        let refused = if a.over {
            Some(format!("order {} was cancelled or stopped; send a new orderId", a.id))
        } else if o.nodes[0].node_id != base_last.node_id || o.nodes[0].sequence_id != base_last.sequence_id {
            Some(format!(
                "update {} starts at node {} (sequence {}), not at the base's last node {} (sequence {})",
                o.order_update_id,
                o.nodes[0].node_id,
                o.nodes[0].sequence_id,
                base_last.node_id,
                base_last.sequence_id
            ))
        } else {
            None
        };
        if let Some(why) = refused {
            let refs = order_refs(&o);
            self.errors.push(warning("orderUpdateError", refs, why));
            return Vec::new();
        }
        a.nodes.truncate(end + 1);
        a.nodes.extend(o.nodes.into_iter().skip(1));
        a.edges.truncate(end);
        a.edges.extend(o.edges);
        a.update = o.order_update_id;
        // An update comes from where the robot is: a `noRouteError` stays.
        self.clear(&REJECTIONS[..3]);
        self.next()
    }

    /// The next leg to drive, if there is one and nothing holds it.
    fn next(&mut self) -> Vec<Effect> {
        if self.paused || self.running {
            return Vec::new();
        }
        let frame = self.frame.clone();
        let Some(a) = self.order.as_mut() else { return Vec::new() };
        if a.over {
            return Vec::new();
        }
        if a.legs.is_empty() {
            let e = a.reached - 1;
            if a.reached > a.base_end() || e >= a.edges.len() || !a.edges[e].released {
                return Vec::new();
            }
            match legs(&frame, &a.nodes, &a.edges, e) {
                Ok(l) => a.legs = l.into(),
                Err(why) => {
                    a.over = true;
                    let refs = vec![reference("orderId", &a.id), reference("edgeId", &a.edges[e].edge_id)];
                    self.errors.push(warning("orderError", refs, why));
                    return Vec::new();
                }
            }
        }
        let leg = a.legs.front().cloned().expect("a leg");
        self.running = true;
        vec![Effect::Drive(leg)]
    }

    /// The run of the current leg ended: `completed` in tolerance, or not
    /// (the text says why). The robot is at `now`.
    pub fn leg_ended(&mut self, completed: Result<(), String>, now: Pose) -> Vec<Effect> {
        self.running = false;
        let mut cancelled = false;
        for (id, kind) in std::mem::take(&mut self.stopping) {
            cancelled |= kind == "cancelOrder";
            self.actions.iter_mut().filter(|s| s.action_id == id).for_each(|s| s.action_status = "FINISHED");
        }
        let last_node = self.last_node.0.clone();
        let Some(a) = self.order.as_mut() else { return Vec::new() };
        if cancelled {
            a.over = true;
            a.legs.clear();
            return Vec::new();
        }
        match completed {
            Ok(()) => {
                a.legs.pop_front();
                if a.legs.is_empty() {
                    let n = &a.nodes[a.reached];
                    self.last_node = (n.node_id.clone(), n.sequence_id);
                    a.reached += 1;
                }
                self.next()
            }
            Err(_) if self.paused => {
                // Paused mid-leg: the rest of it is driven on `stopPause`.
                if let Some(l) = a.legs.front_mut() {
                    *l = l.remaining(now);
                }
                Vec::new()
            }
            Err(why) => {
                a.over = true;
                a.legs.clear();
                let refs = vec![reference("orderId", &a.id), reference("lastNodeId", last_node)];
                self.errors.push(warning("driveError", refs, format!("the order stopped: {why}")));
                Vec::new()
            }
        }
    }

    /// Instant actions from master control, done in order.
    pub fn instant(&mut self, msg: InstantActions, now: Pose) -> Vec<Effect> {
        let mut out = Vec::new();
        for action in msg.actions {
            out.extend(self.one(action, now));
        }
        out
    }

    fn record(&mut self, a: &Action, status: &'static str, result: Option<String>) {
        self.actions.retain(|s| s.action_id != a.action_id);
        self.actions.push(ActionState {
            action_id: a.action_id.clone(),
            action_type: Some(a.action_type.clone()),
            action_status: status,
            result_description: result,
        });
        if self.actions.len() > MAX_ACTION_STATES {
            self.actions.remove(0);
        }
    }

    fn fail(&mut self, a: &Action, kind: &str, why: String) {
        self.record(a, "FAILED", Some(why.clone()));
        let refs = vec![reference("actionId", &a.action_id), reference("actionType", &a.action_type)];
        self.errors.push(warning(kind, refs, why));
    }

    fn one(&mut self, a: Action, now: Pose) -> Vec<Effect> {
        match a.action_type.as_str() {
            "stateRequest" => self.record(&a, "FINISHED", None),
            "factsheetRequest" => {
                self.record(&a, "FINISHED", None);
                return vec![Effect::Factsheet];
            }
            "initPosition" => match init_position(&a) {
                Ok((map_id, at)) => {
                    self.frame = MapFrame::placing(&map_id, now, at);
                    if let Some(last) = param(&a, "lastNodeId").and_then(|v| v.as_str().map(str::to_string)) {
                        self.last_node = (last, 0);
                    }
                    self.record(&a, "FINISHED", None);
                }
                Err(why) => self.fail(&a, "validationError", why),
            },
            "cancelOrder" => {
                let Some(id) = self.driving_order().map(str::to_string) else {
                    self.fail(&a, "noOrderToCancel", "there is no order to cancel".into());
                    return Vec::new();
                };
                if self.running {
                    self.record(&a, "RUNNING", None);
                    self.stopping.push((a.action_id.clone(), a.action_type.clone()));
                    return vec![Effect::Stop(format!("order {id} cancelled by master control"))];
                }
                if let Some(o) = self.order.as_mut() {
                    o.over = true;
                    o.legs.clear();
                }
                self.record(&a, "FINISHED", None);
            }
            "startPause" => {
                self.paused = true;
                if self.running {
                    self.record(&a, "RUNNING", None);
                    self.stopping.push((a.action_id.clone(), a.action_type.clone()));
                    return vec![Effect::Stop("paused by master control (startPause)".into())];
                }
                self.record(&a, "FINISHED", None);
            }
            "stopPause" => {
                self.paused = false;
                self.record(&a, "FINISHED", None);
                return self.next();
            }
            other => {
                let why =
                    format!("mwr does not do the action `{other}`; it does {}", INSTANT_ACTIONS.join(", "));
                self.fail(&a, "unsupportedActionType", why);
            }
        }
        Vec::new()
    }

    /// The order's part of `state`: ids, node and edge states, actions, errors, `paused`.
    pub fn order_state(&self) -> OrderState {
        let (node_states, edge_states) = match self.order.as_ref().filter(|o| !o.over) {
            Some(a) => (
                a.nodes[a.reached.min(a.nodes.len())..]
                    .iter()
                    .map(|n| NodeState {
                        node_id: n.node_id.clone(),
                        sequence_id: n.sequence_id,
                        released: n.released,
                        node_position: n.node_position.clone(),
                    })
                    .collect(),
                a.edges[(a.reached - 1).min(a.edges.len())..]
                    .iter()
                    .map(|e| EdgeState {
                        edge_id: e.edge_id.clone(),
                        sequence_id: e.sequence_id,
                        released: e.released,
                    })
                    .collect(),
            ),
            None => (Vec::new(), Vec::new()),
        };
        OrderState {
            // The order is kept once it ends: the state names the last one.
            order_id: self.order.as_ref().map_or_else(String::new, |a| a.id.clone()),
            order_update_id: self.order.as_ref().map_or(0, |a| a.update),
            last_node_id: self.last_node.0.clone(),
            last_node_sequence_id: self.last_node.1,
            node_states,
            edge_states,
            action_states: self.actions.clone(),
            errors: self.errors.clone(),
            paused: self.paused,
        }
    }
}

/// The order's part of the `state` message.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderState {
    /// The order's id.
    pub order_id: String,
    /// Its update.
    pub order_update_id: u32,
    /// The last node reached.
    pub last_node_id: String,
    /// Its sequence id.
    pub last_node_sequence_id: u32,
    /// Nodes to reach.
    pub node_states: Vec<NodeState>,
    /// Edges to drive.
    pub edge_states: Vec<EdgeState>,
    /// Actions.
    pub action_states: Vec<ActionState>,
    /// Errors and warnings.
    pub errors: Vec<VdaError>,
    /// Paused.
    pub paused: bool,
}
