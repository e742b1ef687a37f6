//! What the vehicle tells master control: `state`, `visualization` and the
//! `factsheet`, from the order machine and what the daemon knows of the robot.

use super::frame::MapFrame;
use super::messages::{AgvPosition, BatteryState, SafetyState, State, VdaError, Velocity, Visualization};
use super::order::{INSTANT_ACTIONS, Vehicle};
use crate::geometry::{Pose, Vec2};
use crate::robot::RobotDescription;

/// The robot as the daemon sees it, for a report.
#[derive(Debug, Clone, Default)]
pub struct RobotView {
    /// The estimated world pose.
    pub pose: Pose,
    /// Its velocity in the world, mm/s.
    pub velocity_mm_s: Vec2,
    /// Its turn rate, rad/s counter-clockwise.
    pub omega_rad_s: f64,
    /// A run is moving the robot.
    pub driving: bool,
    /// The battery in the latest sample, mV.
    pub battery_mv: Option<f64>,
    /// The e-stop is latched.
    pub estop: bool,
    /// Faults that keep runs from starting, in words.
    pub faults: Vec<String>,
}

/// The battery voltages read as empty and full, mV (a 3S lithium pack,
/// the twin's: 12.2 V nominal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryRange {
    /// 0 %.
    pub empty_mv: f64,
    /// 100 %.
    pub full_mv: f64,
}

impl Default for BatteryRange {
    fn default() -> Self {
        Self { empty_mv: 9_600.0, full_mv: 12_600.0 }
    }
}

fn position(frame: &MapFrame, pose: Pose) -> AgvPosition {
    let m = frame.to_map(pose);
    AgvPosition {
        x: m.x_m,
        y: m.y_m,
        theta: m.theta_rad,
        map_id: frame.map_id.clone(),
        position_initialized: true,
    }
}

fn velocity(r: &RobotView) -> Velocity {
    let (vx, vy) = MapFrame::velocity_in_vehicle(r.pose.heading_rad, r.velocity_mm_s);
    Velocity { vx, vy, omega: r.omega_rad_s }
}

/// The `state` message's body.
pub fn state(v: &Vehicle, r: &RobotView, battery: BatteryRange) -> State {
    let o = v.order_state();
    let mut errors = o.errors;
    for f in &r.faults {
        errors.push(VdaError {
            error_type: "robotFault".into(),
            error_references: Vec::new(),
            error_description: f.clone(),
            error_level: "FATAL",
        });
    }
    let charge = r.battery_mv.map_or(0.0, |mv| {
        (100.0 * (mv - battery.empty_mv) / (battery.full_mv - battery.empty_mv)).clamp(0.0, 100.0)
    });
    State {
        order_id: o.order_id,
        order_update_id: o.order_update_id,
        last_node_id: o.last_node_id,
        last_node_sequence_id: o.last_node_sequence_id,
        driving: r.driving,
        paused: o.paused,
        new_base_request: false,
        operating_mode: "AUTOMATIC",
        node_states: o.node_states,
        edge_states: o.edge_states,
        agv_position: position(&v.frame, r.pose),
        velocity: velocity(r),
        loads: Vec::new(),
        action_states: o.action_states,
        battery_state: BatteryState {
            battery_charge: (charge * 10.0).round() / 10.0,
            battery_voltage: r.battery_mv.map(|mv| mv / 1000.0),
            charging: false,
        },
        errors,
        information: Vec::new(),
        safety_state: SafetyState { e_stop: if r.estop { "REMOTE" } else { "NONE" }, field_violation: false },
    }
}

/// The `visualization` message's body.
pub fn visualization(v: &Vehicle, r: &RobotView) -> Visualization {
    Visualization { agv_position: position(&v.frame, r.pose), velocity: velocity(r) }
}

/// The `factsheet` message's body, from the robot's description.
pub fn factsheet(
    robot: &RobotDescription,
    state_interval_s: f64,
    visualization_interval_s: f64,
) -> serde_json::Value {
    let w = &robot.wheels;
    let (length_m, width_m) = (
        (2.0 * w.half_wheelbase_mm + w.diameter_mm) / 1000.0,
        (2.0 * w.half_track_mm + 0.5 * w.diameter_mm) / 1000.0,
    );
    // Wheels 1..4: front-right, front-left, rear-right, rear-left (x forward, y left).
    let wheel = |x: f64, y: f64| {
        serde_json::json!({"type": "MECANUM", "isActiveDriven": true, "isActiveSteered": false,
            "position": {"x": x / 1000.0, "y": y / 1000.0, "theta": 0.0},
            "diameter": w.diameter_mm / 1000.0, "width": w.diameter_mm / 2000.0})
    };
    let (a, b) = (w.half_wheelbase_mm, w.half_track_mm);
    let instant = |t: &str| serde_json::json!({"actionType": t, "actionScopes": ["INSTANT"]});
    serde_json::json!({
        "typeSpecification": {
            "seriesName": robot.name, "seriesDescription": "mwr: a Mecanum-wheeled robot localized by two ball mice",
            "agvKinematic": "OMNI", "agvClass": "CARRIER", "maxLoadMass": 0.0,
            "localizationTypes": ["NATURAL"], "navigationTypes": ["AUTONOMOUS"]
        },
        "physicalParameters": {
            "speedMin": 0.0, "speedMax": robot.v_max_mm_s / 1000.0,
            "accelerationMax": robot.motion.accel_mm_s2 / 1000.0, "decelerationMax": robot.motion.accel_mm_s2 / 1000.0,
            "heightMax": 0.1, "width": width_m, "length": length_m
        },
        "protocolLimits": {
            "maxStringLens": {"topicSerialLen": 64, "topicElemLen": 64},
            "maxArrayLens": {"order.nodes": 1000, "order.edges": 999, "node.actions": 0, "edge.actions": 0,
                "trajectory.controlPoints": super::nurbs::MAX_POINTS, "instantActions": 100},
            "timing": {"minOrderInterval": 0.1, "minStateInterval": 0.1,
                "defaultStateInterval": state_interval_s, "visualizationInterval": visualization_interval_s}
        },
        "protocolFeatures": {
            "optionalParameters": [
                {"parameter": "order.edges.trajectory", "support": "SUPPORTED"},
                {"parameter": "order.edges.maxSpeed", "support": "SUPPORTED"},
                {"parameter": "order.edges.orientation", "support": "SUPPORTED"},
                {"parameter": "order.nodes.nodePosition", "support": "REQUIRED"}
            ],
            "agvActions": INSTANT_ACTIONS.map(instant).to_vec()
        },
        "agvGeometry": {"wheelDefinitions": [wheel(a, -b), wheel(a, b), wheel(-a, -b), wheel(-a, b)]}
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_says_the_battery_the_e_stop_and_the_faults_in_the_standards_words() {
        let v = Vehicle::new(MapFrame::default());
        let r = RobotView {
            pose: Pose { pos: Vec2::new(1000.0, 0.0), heading_rad: 0.0 },
            battery_mv: Some(11_100.0),
            estop: true,
            faults: vec!["the e-stop is latched".into(), "mouse 2 is not reporting".into()],
            ..RobotView::default()
        };
        let s = state(&v, &r, BatteryRange::default());
        assert_eq!(s.battery_state.battery_charge, 50.0);
        assert_eq!(s.battery_state.battery_voltage, Some(11.1));
        assert_eq!(s.safety_state.e_stop, "REMOTE");
        assert_eq!(s.errors.len(), 2);
        assert!(s.errors.iter().all(|e| e.error_level == "FATAL"));
        assert_eq!(s.errors[1].error_description, "mouse 2 is not reporting");
        assert!((s.agv_position.x - 1.0).abs() < 1e-12 && s.agv_position.map_id == "map");
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["safetyState"]["eStop"], "REMOTE", "the standard's spelling");
        assert!(json["agvPosition"]["positionInitialized"].as_bool().unwrap());
        let quiet = state(&v, &RobotView::default(), BatteryRange::default());
        assert_eq!((quiet.safety_state.e_stop, quiet.battery_state.battery_charge), ("NONE", 0.0));
    }

    #[test]
    fn the_factsheet_describes_four_mecanum_wheels_from_the_robot() {
        let robot = RobotDescription::default();
        let f = factsheet(&robot, 30.0, 0.015);
        assert_eq!(f["typeSpecification"]["agvKinematic"], "OMNI");
        let wheels = f["agvGeometry"]["wheelDefinitions"].as_array().unwrap();
        assert_eq!(wheels.len(), 4);
        assert!(wheels.iter().all(|w| w["type"] == "MECANUM"));
        // Wheel 1 is front-right: forward (+x) and to the right (−y) in the vehicle's frame.
        assert!(
            wheels[0]["position"]["x"].as_f64().unwrap() > 0.0
                && wheels[0]["position"]["y"].as_f64().unwrap() < 0.0
        );
        assert_eq!(f["physicalParameters"]["speedMax"], robot.v_max_mm_s / 1000.0);
        let actions: Vec<&str> = f["protocolFeatures"]["agvActions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["actionType"].as_str().unwrap())
            .collect();
        assert_eq!(actions, INSTANT_ACTIONS);
    }
}
