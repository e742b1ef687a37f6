//! Paths that turn the robot, driven with the defaults a user gets (only
//! the controller chosen: the `auto` reference, 20 mm/s), judged where the
//! user looks: the true heading against the path's heading where the
//! true robot is, the heading at the closest approach to each waypoint's
//! target — and every ending short of the end says where it stopped.

use mwr::bench::extended::{at_closest_approach, longest_still_s, suite};
use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::control::path::{Path, Preset};
use mwr::control::route::{HeadingSpec, from_waypoints};
use mwr::control::run::{ALIGNED_DEG, RunConfig, UNDER_WAY_MM};
use mwr::experiment::{TracePoint, Trial, TrialResult, calibrated, run_trial};
use mwr::geometry::{Vec2, wrap_deg_180};
use mwr::sim::TwinConfig;
use std::sync::Arc;

/// Three units of the realistic twin, each calibrated as a user would.
fn units() -> Vec<(u64, TwinConfig, Linearizer)> {
    [2, 5, 8]
        .into_iter()
        .map(|u| {
            let twin = TwinConfig { seed: u, unit_seed: Some(u), ..TwinConfig::default() };
            let lin = calibrated(&twin).expect("the unit calibrates");
            (u, twin, lin)
        })
        .collect()
}

fn drive(twin: &TwinConfig, lin: &Linearizer, path: Arc<Path>, controller: ControllerKind) -> TrialResult {
    let run = RunConfig { controller, ..RunConfig::default() };
    let trial = Trial { twin: twin.clone(), described: None, path, run, keep_trace: true };
    run_trial(&trial, lin).expect("the twin answers")
}

/// The largest true heading error from the path's heading where the true
/// robot is, from the first tick the estimate faced its reference or the
/// robot was under way (the run's own rule).
fn heading_max_deg(trace: &[TracePoint]) -> f64 {
    let aligned = trace
        .iter()
        .position(|t| {
            t.ref_heading_deg.is_some_and(|r| wrap_deg_180(r - t.est_heading_deg).abs() <= ALIGNED_DEG)
                || t.true_s_mm > UNDER_WAY_MM
        })
        .unwrap_or(trace.len());
    trace[aligned..]
        .iter()
        .map(|t| wrap_deg_180(t.path_heading_deg - t.true_heading_deg).abs())
        .fold(0.0, f64::max)
}

#[test]
fn a_tight_tangent_loop_and_a_crab_path_face_where_the_path_goes_without_stopping() {
    let paths: Vec<_> =
        suite().into_iter().filter(|p| matches!(p.name, "loop_tangent" | "crab_loop")).collect();
    assert_eq!(paths.len(), 2);
    for (u, twin, lin) in units() {
        for p in &paths {
            for (c, limit_deg) in
                [(ControllerKind::LagPlus, 5.0), (ControllerKind::Ik, 5.0), (ControllerKind::Lag, 10.0)]
            {
                let r = drive(&twin, &lin, p.path.clone(), c);
                let what = format!("unit {u}, {} by {}", p.name, c.name());
                assert!(r.completed(), "{what}: {:?}", r.end);
                let worst = heading_max_deg(&r.trace);
                let still = longest_still_s(&r.trace, p.path.length_mm());
                eprintln!(
                    "{what}: heading within {worst:.2}° of the path's, longest still {still:.2} s, \
                     {:.1} s, {:.1} mm from the end",
                    r.truth.duration_s,
                    r.end.metrics.final_error_mm.unwrap_or(f64::NAN)
                );
                assert!(
                    worst <= limit_deg,
                    "{what}: the true heading strayed {worst:.2}° (limit {limit_deg}°)"
                );
                assert!(still <= 0.5, "{what}: stood still for {still:.2} s");
                // The run's own heading figure measures the same thing, on the estimate.
                assert!(r.end.metrics.heading_max_error_deg <= limit_deg, "{what}: {:?}", r.end.metrics);
            }
        }
    }
}

#[test]
fn heading_targets_are_reached_at_their_waypoints() {
    let square = suite().into_iter().find(|p| p.name == "square_corners").expect("the square");
    // A pair across ±180°: 170° to −170° is 20° the short way, through 180°.
    let wp = [Vec2::ZERO, Vec2::new(0.0, 150.0)];
    let across = HeadingSpec::Waypoints { headings_deg: vec![Some(170.0), Some(-170.0)] };
    let across = Arc::new(from_waypoints(&wp, false, &across).expect("a valid path"));
    for (u, twin, lin) in units() {
        for c in [ControllerKind::LagPlus, ControllerKind::Ik] {
            let r = drive(&twin, &lin, square.path.clone(), c);
            let what = format!("unit {u}, the square by {}", c.name());
            assert!(r.completed(), "{what}: {:?}", r.end);
            for &(corner, target) in &square.corners {
                let e = at_closest_approach(&r.trace, corner, target);
                eprintln!("{what}: {e:.2}° off {target}° at the corner {corner:?}");
                assert!(e <= 3.0, "{what}: {e:.2}° off {target}° at the corner {corner:?}");
            }
            let r = drive(&twin, &lin, across.clone(), c);
            let what = format!("unit {u}, 170° → −170° by {}", c.name());
            assert!(r.completed(), "{what}: {:?}", r.end);
            let aligned = r.trace.iter().position(|t| wrap_deg_180(t.true_heading_deg - 170.0).abs() < 2.0);
            let after = &r.trace[aligned.expect("it faced 170°")..];
            // The short way stays near ±180°; the long way passes 0°.
            let nearest_zero = after.iter().map(|t| t.true_heading_deg.abs()).fold(f64::INFINITY, f64::min);
            let end = at_closest_approach(&r.trace, wp[1], -170.0);
            eprintln!("{what}: never nearer 0° than {nearest_zero:.1}°, {end:.2}° off −170° at the end");
            assert!(nearest_zero >= 165.0, "{what}: turned the long way ({nearest_zero:.1}°)");
            assert!(end <= 3.0, "{what}: {end:.2}° off −170° at its waypoint");
        }
    }
}

/// A realistic unit calibrated as it is, then driven with some motors'
/// dead zones 10–30 PWM wider (per wheel and direction) and all motors
/// `speed` × as fast: what a robot drifts to after its calibration.
fn drifted(unit: u64, speed: f64) -> (TwinConfig, Linearizer) {
    let clean = TwinConfig { seed: unit, unit_seed: Some(unit), ..TwinConfig::default() };
    let lin = calibrated(&clean).expect("the unit calibrates");
    let mut twin = clean;
    twin.actuators.motor_dead_zone_offset_pwm = [[10, 30], [0, 20], [25, 0], [0, 15]];
    twin.actuators.speed_scale = speed;
    (twin, lin)
}

#[test]
fn near_the_end_a_robot_with_wider_dead_zones_stalls_or_arrives_and_is_never_called_miswired() {
    let lines: Vec<Preset> = [0.0, 22.5, 45.0, 67.5, 180.0, 202.5, 225.0, 247.5]
        .into_iter()
        .map(|alpha0_deg| Preset::Line { alpha0_deg, length_mm: 300.0 })
        .chain([Preset::Eight { size_mm: 200.0 }])
        .collect();
    let (mut completed, mut failed) = (0, 0);
    for unit in [2, 5] {
        for speed in [0.8, 1.15] {
            let (twin, lin) = drifted(unit, speed);
            for c in [ControllerKind::LagPlus, ControllerKind::Ik] {
                for p in &lines {
                    let r = drive(&twin, &lin, Arc::new(p.build().unwrap()), c);
                    let what = format!("unit {unit} ×{speed}, {p:?} by {}", c.name());
                    let reason = r.reason().unwrap_or_default();
                    eprintln!("{what}: {:?} {reason}", r.end.state);
                    assert!(!reason.contains("does not move as commanded"), "{what}: {reason}");
                    if r.completed() {
                        let final_mm = r.end.metrics.final_error_mm.unwrap_or(f64::INFINITY);
                        let radius = RunConfig::default().stall_accept_mm;
                        assert!(final_mm <= radius, "{what}: completed {final_mm:.1} mm from the end");
                        completed += 1;
                    } else {
                        assert_eq!(r.end.state.name(), "failed", "{what}: {reason}");
                        assert!(reason.contains("mm from the end"), "{what}: {reason}");
                        failed += 1;
                    }
                }
            }
        }
    }
    eprintln!("{completed} completed within the arrival radius, {failed} failed naming the distance");
}
