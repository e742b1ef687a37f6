//! An order's edges as the runs that drive them: one leg per edge (its
//! line or NURBS curve, faced as its orientation says), and a turn on the
//! spot after it when the node's `theta` asks for a heading the edge did
//! not end with.

use super::frame::MapFrame;
use super::messages::{Edge, Node};
use super::nurbs::Nurbs;
use crate::control::goto::Target;
use crate::control::route::{HeadingSpec, Shape};
use crate::geometry::{Pose, Vec2, wrap_deg_180};

/// Spacing of a trajectory's samples, m (the controllers' 1 mm).
const SAMPLE_M: f64 = 0.001;
/// Most samples of one trajectory.
const MAX_SAMPLES: usize = 20_000;
/// The heading tolerance at a node with a `theta` but no
/// `allowedDeviationTheta`, degrees.
pub const DEFAULT_THETA_TOLERANCE_DEG: f64 = 1.0;

/// How a leg's path is made.
#[derive(Debug, Clone, PartialEq)]
pub enum Route {
    /// Along these world points, faced as `shape` says.
    Path {
        /// World points, mm.
        points_mm: Vec<Vec2>,
        /// Straight segments, and the heading.
        shape: Shape,
    },
    /// A turn on the spot (with the step onto the node): a go-to from
    /// wherever the robot is when it starts.
    Turn(Target),
}

/// One run of an order.
#[derive(Debug, Clone, PartialEq)]
pub struct Leg {
    /// The edge it drives (its index in the order's edges).
    pub edge: usize,
    /// What the run is called.
    pub name: String,
    /// Its path.
    pub route: Route,
    /// The edge's `maxSpeed`, mm/s.
    pub max_speed_mm_s: Option<f64>,
    /// The end node's `allowedDeviationXy`, mm.
    pub tolerance_mm: Option<f64>,
    /// The heading the end waits for, degrees (a node's `theta`).
    pub heading_tolerance_deg: Option<f64>,
}

impl Leg {
    /// The waypoints and shape of the leg for a robot now at `now`.
    pub fn route(&self, now: Pose) -> (Vec<Vec2>, Shape) {
        match &self.route {
            Route::Path { points_mm, shape } => (points_mm.clone(), shape.clone()),
            Route::Turn(t) => t.route(now),
        }
    }

    /// The rest of the leg from where the robot is now (after a pause): its
    /// points from the nearest one on, the heading there first.
    pub fn remaining(&self, now: Pose) -> Leg {
        let Route::Path { points_mm, shape } = &self.route else { return self.clone() };
        let Ok(path) = shape.build(points_mm) else { return self.clone() };
        let s = path.nearest(now.pos).s_mm;
        let cum = path.vertex_s_mm();
        let from = cum.iter().position(|&c| c > s).unwrap_or(cum.len() - 1);
        let mut points = vec![now.pos];
        points.extend_from_slice(&path.points()[from..]);
        let heading = match &shape.heading {
            HeadingSpec::Waypoints { .. } => {
                let mut h = vec![None; points.len()];
                h[0] = Some(wrap_deg_180(path.heading_at(s, now.heading_rad).0.to_degrees()));
                let end = path.heading_at(path.length_mm(), now.heading_rad).0;
                h[points.len() - 1] = Some(wrap_deg_180(end.to_degrees()));
                HeadingSpec::Waypoints { headings_deg: h }
            }
            other => other.clone(),
        };
        Leg {
            route: Route::Path { points_mm: points, shape: Shape { smooth: false, heading } },
            ..self.clone()
        }
    }
}

/// The map position of a node (checked to be there before an order is taken).
fn position(frame: &MapFrame, n: &Node) -> Vec2 {
    n.node_position.as_ref().map_or(Vec2::ZERO, |p| frame.point_to_world(p.x, p.y))
}

/// A node's `theta` as a world heading, degrees.
fn theta_deg(frame: &MapFrame, n: &Node) -> Option<f64> {
    let t = n.node_position.as_ref()?.theta?;
    Some(frame.theta_to_world(t).to_degrees())
}

/// The world points of an edge: its trajectory's samples, or the line.
pub fn edge_points(frame: &MapFrame, edge: &Edge, from: &Node, to: &Node) -> Result<Vec<Vec2>, String> {
    match &edge.trajectory {
        None => Ok(vec![position(frame, from), position(frame, to)]),
        Some(t) => {
            let curve = Nurbs::of(t).map_err(|e| e.to_string())?;
            Ok(curve
                .sample(SAMPLE_M, MAX_SAMPLES)
                .into_iter()
                .map(|(x, y)| frame.point_to_world(x, y))
                .collect())
        }
    }
}

/// The legs of edge `e` of an order, from node `e` to node `e + 1`.
pub fn legs(frame: &MapFrame, nodes: &[Node], edges: &[Edge], e: usize) -> Result<Vec<Leg>, String> {
    let (edge, from, to) = (&edges[e], &nodes[e], &nodes[e + 1]);
    let points_mm = edge_points(frame, edge, from, to)?;
    let end_theta = theta_deg(frame, to);
    let pos = to.node_position.as_ref();
    let tolerance_mm = pos.and_then(|p| p.allowed_deviation_xy).map(|m| (m * 1000.0).clamp(0.5, 100.0));
    let theta_tol = || {
        let t = pos.and_then(|p| p.allowed_deviation_theta).map(|r| r.abs().to_degrees());
        Some(t.unwrap_or(DEFAULT_THETA_TOLERANCE_DEG).clamp(0.1, 45.0))
    };
    let n = points_mm.len();
    let ends = |a: Option<f64>, b: Option<f64>| {
        let mut h = vec![None; n];
        h[0] = a;
        h[n - 1] = b;
        h
    };
    // What the edge's own run faces, and whether it ends at the node's theta.
    let tangential = edge.orientation_type.as_deref() == Some("TANGENTIAL");
    let (heading, ends_at_theta) = match (edge.orientation, tangential) {
        (o, true) => (HeadingSpec::Tangent { offset_deg: o.unwrap_or(0.0).to_degrees() }, false),
        (Some(o), false) => {
            let g = frame.theta_to_world(o).to_degrees();
            (HeadingSpec::Waypoints { headings_deg: ends(Some(g), Some(g)) }, false)
        }
        (None, false) => match (theta_deg(frame, from), end_theta) {
            (None, None) => (HeadingSpec::Hold, false),
            (a, b) => (HeadingSpec::Waypoints { headings_deg: ends(a.or(b), b.or(a)) }, b.is_some()),
        },
    };
    let max_speed_mm_s = edge.max_speed.map(|v| v * 1000.0);
    let mut out = vec![Leg {
        edge: e,
        name: format!("VDA 5050 edge {} ({} → {})", edge.edge_id, from.node_id, to.node_id),
        route: Route::Path { points_mm, shape: Shape { smooth: false, heading } },
        max_speed_mm_s,
        tolerance_mm,
        heading_tolerance_deg: if ends_at_theta { theta_tol() } else { None },
    }];
    if let (Some(theta), false) = (end_theta, ends_at_theta) {
        let at = position(frame, to);
        out.push(Leg {
            edge: e,
            name: format!("VDA 5050 node {}: turn to θ", to.node_id),
            route: Route::Turn(Target { x_mm: at.x, y_mm: at.y, heading_deg: Some(wrap_deg_180(theta)) }),
            max_speed_mm_s,
            tolerance_mm,
            heading_tolerance_deg: theta_tol(),
        });
    }
    Ok(out)
}
