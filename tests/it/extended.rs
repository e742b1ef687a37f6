//! Paths as users draw them on the realistic twin, each unit calibrated
//! first and every run with the defaults: the 8 facing along the path,
//! the square turning to heading targets at its corners, the spline
//! slalom, a tight loop facing along it and the same loop driven sideways
//! (`mwr bench paper --suite extended`, `docs/method.md` §4.6–4.8).

use mwr::bench::extended::{ExtendedRun, Geometry, run_suite};
use mwr::experiment::calibrated;
use mwr::sim::TwinConfig;

/// Three units other than each other (unit 1 is the one the defaults were chosen on).
const UNITS: [u64; 3] = [1, 4, 7];

fn runs(unit: u64) -> Vec<ExtendedRun> {
    let twin = TwinConfig { seed: unit, unit_seed: Some(unit), ..TwinConfig::default() };
    let lin = calibrated(&twin).expect("the twin calibrates");
    run_suite(&twin, &lin, 2, 2, |_, _| {})
}

#[test]
fn turning_paths_are_tracked_in_position_and_heading() {
    for unit in UNITS {
        let all = runs(unit);
        let as_built: Vec<&ExtendedRun> = all.iter().filter(|r| r.geometry == Geometry::TRUE).collect();
        assert_eq!(as_built.len(), 5 * 3 * 2, "five paths, three controllers, two repeats");
        for r in &as_built {
            assert!(r.completed, "unit {unit}: {} {} did not complete: {:?}", r.path, r.controller, r.reason);
        }
        for r in as_built.iter().filter(|r| r.path == "eight_tangent" && r.controller != "lag") {
            assert!(
                r.truth.max_error_mm <= 10.0 && r.heading_max_error_deg <= 5.0,
                "unit {unit}: the 8 facing along the path by {}: cross-track max {:.1} mm, heading max {:.1}°",
                r.controller,
                r.truth.max_error_mm,
                r.heading_max_error_deg
            );
        }
        for r in as_built.iter().filter(|r| r.path == "square_corners" && r.controller != "lag") {
            let c = r.corner_error_deg.expect("the square has corners");
            assert!(
                c <= 3.0,
                "unit {unit}: {} was {c:.1}° off a corner's heading at the corner",
                r.controller
            );
        }
    }
}

#[test]
fn every_completed_run_ends_within_its_arrival_radius() {
    // The default run's radius: the larger of tolerance_mm (3) and stall_accept_mm (5).
    let radius = 5.0;
    for r in runs(UNITS[1]).iter().filter(|r| r.completed) {
        let end = r.final_error_mm.expect("an ended run has a final error");
        assert!(
            end <= radius,
            "{} {} ({:?}) completed {end:.1} mm from the end",
            r.path,
            r.controller,
            r.geometry
        );
    }
}
