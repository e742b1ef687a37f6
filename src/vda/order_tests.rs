//! The order machine against the standard's rules, without a broker.

use super::frame::MapFrame;
use super::legs::Route;
use super::messages::{Action, ActionParameter, InstantActions, Order};
use super::order::{Effect, Vehicle};
use crate::control::route::HeadingSpec;
use crate::geometry::{Pose, Vec2};

fn order(json: serde_json::Value) -> Order {
    serde_json::from_value(json).unwrap()
}

/// A straight order along map +x: nodes every 0.2 m, the first `released` of them in the base.
fn line(id: &str, update: u32, n: usize, released: usize) -> Order {
    let nodes: Vec<_> = (0..n)
        .map(|i| {
            serde_json::json!({"nodeId": format!("n{i}"), "sequenceId": 2 * i, "released": i < released,
            "nodePosition": {"x": 0.2 * i as f64, "y": 0.0, "mapId": "map"}, "actions": []})
        })
        .collect();
    let edges: Vec<_> = (1..n)
        .map(|i| {
            serde_json::json!({"edgeId": format!("e{i}"), "sequenceId": 2 * i - 1, "released": i < released,
            "startNodeId": format!("n{}", i - 1), "endNodeId": format!("n{i}"), "actions": []})
        })
        .collect();
    order(serde_json::json!({"orderId": id, "orderUpdateId": update, "nodes": nodes, "edges": edges}))
}

fn at(x_mm: f64, y_mm: f64) -> Pose {
    Pose { pos: Vec2::new(x_mm, y_mm), heading_rad: 0.0 }
}

fn drives(effects: &[Effect]) -> Vec<String> {
    effects
        .iter()
        .filter_map(|e| if let Effect::Drive(l) = e { Some(l.name.clone()) } else { None })
        .collect()
}

fn action(kind: &str, id: &str) -> InstantActions {
    InstantActions {
        actions: vec![Action {
            action_type: kind.into(),
            action_id: id.into(),
            blocking_type: "HARD".into(),
            action_parameters: vec![],
        }],
    }
}

fn status(v: &Vehicle, id: &str) -> &'static str {
    v.order_state().action_states.iter().find(|a| a.action_id == id).map_or("none", |a| a.action_status)
}

#[test]
fn an_order_is_driven_edge_by_edge_and_its_nodes_reported_in_order() {
    let mut v = Vehicle::new(MapFrame::default());
    let e = v.order(line("o1", 0, 3, 3), at(0.0, 0.0), None);
    assert_eq!(drives(&e), ["VDA 5050 edge e1 (n0 → n1)"]);
    let s = v.order_state();
    assert_eq!((s.last_node_id.as_str(), s.node_states.len(), s.edge_states.len()), ("n0", 2, 2));
    let e = v.leg_ended(Ok(()), at(200.0, 0.0));
    assert_eq!(drives(&e), ["VDA 5050 edge e2 (n1 → n2)"]);
    let s = v.order_state();
    assert_eq!(
        (s.last_node_id.as_str(), s.last_node_sequence_id, s.node_states[0].node_id.as_str()),
        ("n1", 2, "n2")
    );
    assert!(v.leg_ended(Ok(()), at(400.0, 0.0)).is_empty());
    let s = v.order_state();
    assert!(s.node_states.is_empty() && s.edge_states.is_empty(), "{s:?}");
    assert_eq!(s.last_node_id, "n2");
    assert_eq!(v.driving_order(), None);
}

#[test]
fn an_update_extends_the_base_and_a_stale_one_is_refused() {
    let mut v = Vehicle::new(MapFrame::default());
    v.order(line("o", 0, 3, 2), at(0.0, 0.0), None);
    v.leg_ended(Ok(()), at(200.0, 0.0));
    // At the base's end (n1), the horizon (n2) waits.
    let s = v.order_state();
    assert_eq!((s.node_states.len(), s.node_states[0].released), (1, false));
    assert_eq!(v.driving_order(), Some("o"), "a horizon left is an order still driven");
    // The update starts at n1 (sequence 2) and releases n2, n3.
    let mut u = line("o", 1, 4, 4);
    u.nodes.drain(..1);
    u.edges.drain(..1);
    let e = v.order(u.clone(), at(200.0, 0.0), None);
    assert_eq!(drives(&e), ["VDA 5050 edge e2 (n1 → n2)"]);
    assert_eq!(v.order_state().order_update_id, 1);
    // The same update again is ignored; an older one is refused.
    assert!(v.order(u, at(200.0, 0.0), None).is_empty());
    assert!(v.order_state().errors.is_empty());
    v.order(line("o", 0, 3, 3), at(200.0, 0.0), None);
    let s = v.order_state();
    assert_eq!(s.errors[0].error_type, "orderUpdateError", "{s:?}");
    assert_eq!(s.order_update_id, 1, "the previous order is kept");
}

#[test]
fn what_cannot_be_driven_is_rejected_with_the_standards_error_types() {
    let cases: [(Order, &str, &str); 5] = [
        (
            {
                let mut o = line("a", 0, 3, 3);
                o.edges.pop();
                o
            },
            "validationError",
            "3 nodes need 2 edges",
        ),
        (
            {
                let mut o = line("b", 0, 2, 2);
                o.nodes[1].sequence_id = 5;
                o
            },
            "validationError",
            "sequenceId",
        ),
        (
            {
                let mut o = line("c", 0, 2, 2);
                o.nodes[1].node_position.as_mut().unwrap().map_id = "other".into();
                o
            },
            "orderError",
            "on map \"other\"",
        ),
        (
            {
                let mut o = line("d", 0, 2, 2);
                o.nodes[1].node_position.as_mut().unwrap().x = 500.0;
                o
            },
            "orderError",
            "out of the map",
        ),
        (
            {
                let mut o = line("e", 0, 2, 2);
                o.edges[0].actions.push(action("pick", "p").actions.remove(0));
                o
            },
            "orderError",
            "`pick`",
        ),
    ];
    for (o, kind, words) in cases {
        let mut v = Vehicle::new(MapFrame::default());
        assert!(v.order(o.clone(), at(0.0, 0.0), None).is_empty());
        let errs = v.order_state().errors;
        assert_eq!(errs.len(), 1);
        assert_eq!(errs[0].error_type, kind, "{}", o.order_id);
        assert!(errs[0].error_description.contains(words), "{}: {}", o.order_id, errs[0].error_description);
        assert!(
            errs[0]
                .error_references
                .iter()
                .any(|r| r.reference_key == "orderId" && r.reference_value == o.order_id)
        );
    }
    let mut v = Vehicle::new(MapFrame::default());
    assert!(v.order(line("f", 0, 2, 2), at(500.0, 0.0), None).is_empty());
    assert_eq!(v.order_state().errors[0].error_type, "noRouteError");
    assert!(v.order(line("g", 0, 2, 2), at(0.0, 0.0), Some("run 4 is driving (REST)".into())).is_empty());
    assert!(v.order_state().errors[0].error_description.contains("run 4 is driving"));
    // An order that is taken clears the warnings.
    assert_eq!(drives(&v.order(line("h", 0, 2, 2), at(0.0, 0.0), None)).len(), 1);
    assert!(v.order_state().errors.is_empty());
}

#[test]
fn cancel_stops_the_leg_and_ends_the_order_when_the_run_has_stopped() {
    let mut v = Vehicle::new(MapFrame::default());
    v.order(line("o", 0, 3, 3), at(0.0, 0.0), None);
    let e = v.instant(action("cancelOrder", "c1"), at(80.0, 0.0));
    assert!(matches!(&e[..], [Effect::Stop(why)] if why.contains("cancelled")), "{e:?}");
    assert_eq!(status(&v, "c1"), "RUNNING");
    assert!(v.leg_ended(Err("aborted".into()), at(85.0, 0.0)).is_empty());
    assert_eq!(status(&v, "c1"), "FINISHED");
    let s = v.order_state();
    assert!(s.node_states.is_empty() && s.edge_states.is_empty());
    assert_eq!((s.order_id.as_str(), s.last_node_id.as_str()), ("o", "n0"), "the ids are kept");
    // Nothing left to cancel.
    v.instant(action("cancelOrder", "c2"), at(85.0, 0.0));
    assert_eq!(status(&v, "c2"), "FAILED");
    assert!(v.order_state().errors.iter().any(|e| e.error_type == "noOrderToCancel"));
    // A new order starts where the robot stands.
    let mut o = line("p", 0, 2, 2);
    o.nodes[0].node_position.as_mut().unwrap().x = 0.085;
    assert_eq!(drives(&v.order(o, at(85.0, 0.0), None)).len(), 1);
}

#[test]
fn a_pause_stops_the_leg_and_its_end_resumes_the_rest_of_it() {
    let mut v = Vehicle::new(MapFrame::default());
    v.order(line("o", 0, 2, 2), at(0.0, 0.0), None);
    assert!(matches!(&v.instant(action("startPause", "p"), at(50.0, 0.0))[..], [Effect::Stop(_)]));
    assert!(v.leg_ended(Err("aborted: paused".into()), at(60.0, 1.0)).is_empty());
    let s = v.order_state();
    assert!(s.paused && s.node_states.len() == 1, "{s:?}");
    assert_eq!(status(&v, "p"), "FINISHED");
    let e = v.instant(action("stopPause", "r"), at(60.0, 1.0));
    let [Effect::Drive(leg)] = &e[..] else { panic!("{e:?}") };
    let Route::Path { points_mm, .. } = &leg.route else { panic!() };
    assert_eq!(points_mm[0], Vec2::new(60.0, 1.0), "from where it stopped");
    assert_eq!(*points_mm.last().unwrap(), Vec2::new(200.0, 0.0));
    assert!(points_mm.len() == 2, "{points_mm:?}");
    v.leg_ended(Ok(()), at(200.0, 0.0));
    assert_eq!(v.order_state().last_node_id, "n1");
}

#[test]
fn instant_actions_mwr_cannot_do_fail_and_say_so() {
    let mut v = Vehicle::new(MapFrame::default());
    v.instant(action("startCharging", "x"), at(0.0, 0.0));
    assert_eq!(status(&v, "x"), "FAILED");
    let e = &v.order_state().errors[0];
    assert!(
        e.error_description.contains("startCharging") && e.error_references[0].reference_value == "x",
        "{e:?}"
    );
    assert_eq!(v.instant(action("factsheetRequest", "f"), at(0.0, 0.0)), vec![Effect::Factsheet]);
    v.instant(action("stateRequest", "s"), at(0.0, 0.0));
    assert_eq!(status(&v, "s"), "FINISHED");
}

#[test]
fn init_position_places_the_robot_in_the_map() {
    let mut v = Vehicle::new(MapFrame::default());
    let mut a = action("initPosition", "i");
    a.actions[0].action_parameters = [
        ("x", 3.0.into()),
        ("y", 4.0.into()),
        ("theta", 0.0.into()),
        ("mapId", "hall".into()),
        ("lastNodeId", "dock".into()),
    ]
    .map(|(k, value): (&str, serde_json::Value)| ActionParameter { key: k.into(), value })
    .to_vec();
    v.instant(a, at(100.0, 0.0));
    assert_eq!(status(&v, "i"), "FINISHED");
    let m = v.frame.to_map(at(100.0, 0.0));
    assert!((m.x_m - 3.0).abs() < 1e-9 && (m.y_m - 4.0).abs() < 1e-9 && m.theta_rad.abs() < 1e-9, "{m:?}");
    assert_eq!((v.frame.map_id.as_str(), v.order_state().last_node_id.as_str()), ("hall", "dock"));
    let mut bad = action("initPosition", "j");
    bad.actions[0].action_parameters = vec![ActionParameter { key: "x".into(), value: "3".into() }];
    v.instant(bad, at(0.0, 0.0));
    assert_eq!(status(&v, "j"), "FAILED");
}

#[test]
fn orientations_become_heading_modes_and_node_thetas_a_turn() {
    let mut o = line("o", 0, 3, 3);
    // e1: TANGENTIAL with a 90° offset; n1 has a theta, so a turn follows.
    o.edges[0].orientation_type = Some("TANGENTIAL".into());
    o.edges[0].orientation = Some(std::f64::consts::FRAC_PI_2);
    o.nodes[1].node_position.as_mut().unwrap().theta = Some(0.0);
    // e2: no orientation, node thetas at both ends: interpolated, waiting for n2's.
    o.nodes[2].node_position.as_mut().unwrap().theta = Some(std::f64::consts::PI);
    o.nodes[2].node_position.as_mut().unwrap().allowed_deviation_theta = Some(0.05);
    let mut v = Vehicle::new(MapFrame::default());
    let e = v.order(o, at(0.0, 0.0), None);
    let [Effect::Drive(l)] = &e[..] else { panic!() };
    let Route::Path { shape, .. } = &l.route else { panic!() };
    assert_eq!(shape.heading, HeadingSpec::Tangent { offset_deg: 90.0 });
    assert_eq!(l.heading_tolerance_deg, None);
    let e = v.leg_ended(Ok(()), at(200.0, 0.0));
    let [Effect::Drive(turn)] = &e[..] else { panic!() };
    let Route::Turn(t) = &turn.route else { panic!("{turn:?}") };
    // Map theta 0 (facing map +x) is world heading −90°.
    assert!((t.heading_deg.unwrap() + 90.0).abs() < 1e-9, "{t:?}");
    assert_eq!(v.order_state().last_node_id, "n0", "the node is reached once the turn ends");
    let e = v.leg_ended(Ok(()), at(200.0, 0.0));
    let [Effect::Drive(l)] = &e[..] else { panic!() };
    let Route::Path { shape, .. } = &l.route else { panic!() };
    let HeadingSpec::Waypoints { headings_deg } = &shape.heading else { panic!("{shape:?}") };
    assert!(
        (headings_deg[0].unwrap() + 90.0).abs() < 1e-9 && (headings_deg[1].unwrap() - 90.0).abs() < 1e-9,
        "{headings_deg:?}"
    );
    assert!((l.heading_tolerance_deg.unwrap() - 0.05f64.to_degrees()).abs() < 1e-9);
}

#[test]
fn a_nurbs_edge_is_driven_along_its_curve() {
    let mut o = line("o", 0, 2, 2);
    o.nodes[1].node_position.as_mut().unwrap().x = 0.3;
    o.nodes[1].node_position.as_mut().unwrap().y = 0.3;
    o.edges[0].trajectory = Some(serde_json::from_value(serde_json::json!({"degree": 2, "knotVector": [0, 0, 0, 1, 1, 1],
        "controlPoints": [{"x": 0.0, "y": 0.0}, {"x": 0.3, "y": 0.0, "weight": std::f64::consts::FRAC_1_SQRT_2}, {"x": 0.3, "y": 0.3}]})).unwrap());
    let mut v = Vehicle::new(MapFrame::default());
    let e = v.order(o, at(0.0, 0.0), None);
    let [Effect::Drive(l)] = &e[..] else { panic!() };
    let Route::Path { points_mm, .. } = &l.route else { panic!() };
    assert!(points_mm.len() > 400, "{}", points_mm.len());
    for p in points_mm {
        let r = (*p - Vec2::new(0.0, 300.0)).norm();
        assert!((r - 300.0).abs() < 1e-6, "{p:?} is {r} mm from the arc's centre");
    }
}
