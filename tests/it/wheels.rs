//! Single-wheel steps: each motor's own dead zone and speeds, so that the
//! twin fitted from the calibration predicts the true robot for every
//! controller — the pairs' steps alone cannot tell a pair's two motors
//! apart, and `lag_plus`, which tracks closest, meets exactly that.

use mwr::calibrate::procedure::CalibrationConfig;
use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::control::run::RunConfig;
use mwr::harness::calibrate_twin;
use mwr::sim::TwinConfig;
use mwr::tune::{Bench, fitted_bench, paths_named};

/// Predicted over true IAE for each controller and path on `unit`.
fn ratios(unit: u64, single_wheel: bool) -> Vec<(ControllerKind, &'static str, f64, f64)> {
    let truth = TwinConfig { seed: unit, unit_seed: Some(unit), ..TwinConfig::default() };
    let cfg = CalibrationConfig { single_wheel, ..CalibrationConfig::default() };
    let file = calibrate_twin(truth.clone(), cfg, Linearizer::paper(), |_| {}).expect("calibration");
    let wheel_steps = file.steps.iter().filter(|s| s.wheel.is_some()).count();
    assert_eq!(wheel_steps > 0, single_wheel, "{wheel_steps} single-wheel steps");
    let paths = paths_named(&["eight", "infinity"]).unwrap();
    let (fitted, _) = fitted_bench(&file, &truth.robot, paths, 2, 2).expect("fit");
    let real = Bench { twin: truth, seeds: vec![101, 202], ..fitted.clone() };
    let mut out = Vec::new();
    for controller in [ControllerKind::Lag, ControllerKind::LagPlus, ControllerKind::Ik] {
        let run = RunConfig { controller, ..RunConfig::default() };
        let (p, t) = (fitted.evaluate(&run).paths, real.evaluate(&run).paths);
        for (i, name) in ["8", "∞"].into_iter().enumerate() {
            out.push((controller, name, p[i].iae_mm_s, t[i].iae_mm_s));
        }
    }
    out
}

#[test]
fn with_single_wheel_steps_the_fitted_twin_predicts_every_controller_within_25_percent() {
    let mut worst: f64 = 0.0;
    for unit in [2u64, 5, 8] {
        for (c, path, pred, real) in ratios(unit, true) {
            let r = pred / real;
            eprintln!(
                "unit {unit} {:<8} {path}: predicted IAE {pred:.2}, true {real:.2} (×{r:.2})",
                c.name()
            );
            worst = worst.max((r - 1.0).abs());
        }
    }
    assert!(worst <= 0.25, "the worst prediction is {:.0} % off", worst * 100.0);
}

/// What the stage costs, in the robot's time: the twin's clock over the
/// sweep with and without it, against the plan's estimate.
#[test]
fn the_single_wheel_stage_takes_about_what_the_plan_says() {
    use mwr::harness::Harness;
    let mut took = Vec::new();
    for single_wheel in [false, true] {
        let twin = TwinConfig { seed: 2, unit_seed: Some(2), ..TwinConfig::default() };
        let mut h = Harness::with_defaults(twin, Linearizer::paper()).expect("handshake");
        let cfg = CalibrationConfig { single_wheel, ..CalibrationConfig::default() };
        let t0 = h.time_s();
        let (steps, stopped) = h.calibrate(cfg.clone(), |_| {}).expect("the sweep ends");
        assert!(stopped.is_none(), "{stopped:?}");
        let s = h.time_s() - t0;
        eprintln!(
            "single_wheel {single_wheel}: {} steps, {s:.0} s of robot time (planned {:.0} s)",
            steps.len(),
            cfg.estimated_duration_s()
        );
        took.push((s, cfg.estimated_duration_s()));
    }
    let (stage, planned) = (took[1].0 - took[0].0, took[1].1 - took[0].1);
    eprintln!("the single-wheel stage adds {stage:.0} s ({:.1} min), planned {planned:.0} s", stage / 60.0);
    assert!((stage / planned - 1.0).abs() < 0.25, "the plan says {planned:.0} s, it took {stage:.0} s");
}
