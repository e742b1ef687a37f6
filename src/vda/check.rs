//! Whether an order can be driven, and what an instant action's parameters
//! say: the standard's rules as checks that name what they refuse.

use super::frame::{MapFrame, MapPose};
use super::messages::{Action, Order};

/// Farthest a node may be from the world origin, mm (mwr's coordinate bound).
pub const MAX_COORD_MM: f64 = 100_000.0;

pub(super) fn param<'a>(a: &'a Action, key: &str) -> Option<&'a serde_json::Value> {
    a.action_parameters.iter().find(|p| p.key == key).map(|p| &p.value)
}

/// `initPosition`'s parameters: `x`, `y`, `theta` (numbers) and `mapId`.
pub(super) fn init_position(a: &Action) -> Result<(String, MapPose), String> {
    let num = |k: &str| {
        param(a, k)
            .and_then(serde_json::Value::as_f64)
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("initPosition needs the parameter `{k}` as a number"))
    };
    let (x_m, y_m, theta_rad) = (num("x")?, num("y")?, num("theta")?);
    let map_id = param(a, "mapId")
        .and_then(|v| v.as_str())
        .ok_or("initPosition needs the parameter `mapId` as a string")?;
    if x_m.abs() * 1000.0 > MAX_COORD_MM || y_m.abs() * 1000.0 > MAX_COORD_MM {
        return Err(format!("initPosition ({x_m}, {y_m}) m is outside ±{} m", MAX_COORD_MM / 1000.0));
    }
    Ok((map_id.to_string(), MapPose { x_m, y_m, theta_rad: crate::geometry::wrap_rad_pi(theta_rad) }))
}

/// Whether an order can be driven: its graph (a `validationError`), then
/// what mwr can do (an `orderError`).
pub(super) fn check(o: &Order, frame: &MapFrame) -> Result<(), (&'static str, String)> {
    let v = |why: String| Err(("validationError", why));
    if o.nodes.is_empty() {
        return v("an order needs at least one node".into());
    }
    if o.edges.len() + 1 != o.nodes.len() {
        return v(format!("{} nodes need {} edges, got {}", o.nodes.len(), o.nodes.len() - 1, o.edges.len()));
    }
    let s0 = o.nodes[0].sequence_id;
    for (i, n) in o.nodes.iter().enumerate() {
        if n.sequence_id != s0 + 2 * i as u32 {
            return v(format!(
                "node {} has sequenceId {}, expected {}",
                n.node_id,
                n.sequence_id,
                s0 + 2 * i as u32
            ));
        }
        if i > 0 && n.released && !o.nodes[i - 1].released {
            return v(format!("node {} is released after a node of the horizon", n.node_id));
        }
    }
    if !o.nodes[0].released {
        return v(format!("the first node {} must be released", o.nodes[0].node_id));
    }
    for (i, e) in o.edges.iter().enumerate() {
        let (a, b) = (&o.nodes[i], &o.nodes[i + 1]);
        if e.sequence_id != a.sequence_id + 1 || e.start_node_id != a.node_id || e.end_node_id != b.node_id {
            return v(format!(
                "edge {} must join node {} to node {} with sequenceId {}",
                e.edge_id,
                a.node_id,
                b.node_id,
                a.sequence_id + 1
            ));
        }
        if e.released != b.released {
            return v(format!(
                "edge {} and its end node {} must both be base or both horizon",
                e.edge_id, b.node_id
            ));
        }
    }
    let r = |why: String| Err(("orderError", why));
    for n in &o.nodes {
        let Some(p) = &n.node_position else {
            return r(format!("node {} has no nodePosition: mwr drives to positions", n.node_id));
        };
        if p.map_id != frame.map_id {
            return r(format!(
                "node {} is on map {:?}; this robot is on map {:?} (initPosition sets it)",
                n.node_id, p.map_id, frame.map_id
            ));
        }
        let w = frame.point_to_world(p.x, p.y);
        if !(w.x.abs() <= MAX_COORD_MM && w.y.abs() <= MAX_COORD_MM) {
            return r(format!(
                "node {} at ({}, {}) m is out of the map: farther than {} m from where the robot started",
                n.node_id,
                p.x,
                p.y,
                MAX_COORD_MM / 1000.0
            ));
        }
        if let Some(a) = n.actions.first() {
            return r(format!(
                "node {} asks for the action `{}`: mwr does no node actions",
                n.node_id, a.action_type
            ));
        }
    }
    for e in &o.edges {
        if let Some(a) = e.actions.first() {
            return r(format!(
                "edge {} asks for the action `{}`: mwr does no edge actions",
                e.edge_id, a.action_type
            ));
        }
        if let Some(t) = e.orientation_type.as_deref().filter(|t| !matches!(*t, "TANGENTIAL" | "GLOBAL")) {
            return r(format!("edge {}: orientationType {t:?} is neither TANGENTIAL nor GLOBAL", e.edge_id));
        }
        if let Some(v) = e.max_speed.filter(|v| !(v.is_finite() && *v > 0.0)) {
            return r(format!("edge {}: maxSpeed {v} is not a positive speed", e.edge_id));
        }
        if let Some(t) = &e.trajectory
            && let Err(why) = super::nurbs::Nurbs::of(t)
        {
            return r(format!("edge {}: {why}", e.edge_id));
        }
    }
    Ok(())
}
