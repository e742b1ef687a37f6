//! Calibration on the lockstep twin (the calibration issue's *Done when*).

use std::sync::Arc;

use mwr::calibrate::procedure::CalibrationConfig;
use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::{Cubic, Linearizer};
use mwr::control::path::Preset;
use mwr::control::run::RunConfig;
use mwr::experiment::{Trial, paper_run_config, run_trial};
use mwr::harness::calibrate_twin;
use mwr::robot::Actuation;
use mwr::sim::TwinConfig;
use mwr::sim::config::ActuatorConfig;

/// The twin's true 45° velocity at a (continuous) PWM.
fn true_velocity(a: &ActuatorConfig, act: Actuation, pwm: f64) -> f64 {
    a.cubics[act.index()].solve_v(pwm, 80.0).unwrap_or(0.0) * a.speed_scale
}

#[test]
fn recovers_the_ideal_twins_characteristics() {
    let twin = TwinConfig::ideal();
    let truth = twin.actuators.clone();
    let cfg = CalibrationConfig::default();
    let file = calibrate_twin(twin, cfg.clone(), Linearizer::paper(), |_| {}).unwrap();
    assert!(file.complete);
    for a in Actuation::ALL {
        let e = file.actuations.get(a);
        let fit = Cubic::new(e.coeffs);
        for k in 0..=60 {
            let v = 5.0 + k as f64 * 0.5;
            let got = true_velocity(&truth, a, fit.eval(v));
            let rel = (got - v).abs() / v;
            assert!(
                rel < 0.03,
                "{}: commanding {v} mm/s gives {got:.3} mm/s ({:.1} % off)",
                a.name(),
                rel * 100.0
            );
        }
        let true_dz = truth.dead_zone_pwm[a.index()] as i32;
        let dz_err = (e.dead_zone_pwm as i32 - true_dz).abs();
        assert!(dz_err <= cfg.pwm_step as i32, "{}: dead zone {} vs {true_dz}", a.name(), e.dead_zone_pwm);
        let r2 = e.r2.expect("R² reported");
        assert!(r2 > 0.99, "{}: R² {r2}", a.name());
        assert!(e.rmse_pwm.is_some());
    }
    // The file round-trips through JSON and loads as a linearizer.
    let text = serde_json::to_string(&file).unwrap();
    let back = mwr::calibrate::file::CalibrationFile::from_json(&text).unwrap();
    assert!(back.linearizer().is_ok() && !back.steps.is_empty());
}

/// Motors 15 % faster and dead zones moved (each curve shifted by a few PWM,
/// so the characteristic stays continuous): the calibrated linearizer tracks
/// the 8 with well under 60 % of the paper coefficients' IAE.
#[test]
fn calibration_pays_off_on_a_perturbed_twin() {
    let mut twin = TwinConfig { seed: 3, ..TwinConfig::default() };
    twin.actuators.speed_scale = 1.15;
    for (i, shift) in [5.0, -5.0, 8.0, -6.0].into_iter().enumerate() {
        twin.actuators.cubics[i].coeffs[3] += shift;
        twin.actuators.dead_zone_pwm[i] = (twin.actuators.dead_zone_pwm[i] as f64 + shift) as u8;
    }
    let file =
        calibrate_twin(twin.clone(), CalibrationConfig::default(), Linearizer::paper(), |_| {}).unwrap();
    let calibrated = file.linearizer().unwrap();
    let eight = Preset::Eight { size_mm: 200.0 };
    let run = RunConfig { controller: ControllerKind::Lag, ..paper_run_config(&eight) };
    let trial =
        Trial { twin, described: None, path: Arc::new(eight.build().unwrap()), run, keep_trace: false };
    let paper = run_trial(&trial, &Linearizer::paper()).unwrap();
    let ours = run_trial(&trial, &calibrated).unwrap();
    assert!(ours.completed(), "{:?}", ours.end);
    let ratio = ours.truth.iae_mm_s / paper.truth.iae_mm_s;
    assert!(
        ratio <= 0.6,
        "IAE calibrated {:.1} vs paper {:.1} (×{ratio:.2})",
        ours.truth.iae_mm_s,
        paper.truth.iae_mm_s
    );
}

/// The time a user is shown: the plan's estimate before the start is
/// within 20 % of the duration on every unit of the realistic twin (whose
/// 15 ms ticks are a real-time robot's), and the live estimate — elapsed
/// plus remaining, from a quarter of the way in — within 10 %; the step
/// count is fixed from the start.
#[test]
fn the_estimate_and_the_step_count_hold_from_start_to_end() {
    let configs = [
        CalibrationConfig::default(),
        CalibrationConfig { step_s: 1.0, settle_s: 0.3, ..CalibrationConfig::default() },
        CalibrationConfig { pwm_step: 20, refine_dead_zones: false, ..CalibrationConfig::default() },
        CalibrationConfig { pwm_from: 40, pwm_step: 15, step_s: 3.0, ..CalibrationConfig::default() },
    ];
    for (k, cfg) in configs.into_iter().enumerate() {
        for seed in [1, 3, 5] {
            let twin = TwinConfig { seed, ..TwinConfig::default() };
            let mut h = mwr::harness::Harness::with_defaults(twin, Linearizer::paper()).unwrap();
            let t0 = h.time_s();
            let estimate = cfg.estimated_duration_s();
            let mut totals = std::collections::BTreeSet::new();
            let mut last_done = 0;
            let mut live = Vec::new();
            let (records, stopped) = h
                .calibrate(cfg.clone(), |p| {
                    totals.insert(p.steps_total);
                    last_done = p.steps_done;
                    live.push((p.steps_done as f64 / p.steps_total as f64, p.elapsed_s + p.remaining_s));
                })
                .unwrap();
            assert!(stopped.is_none(), "config {k}: stopped: {stopped:?}");
            let took = h.time_s() - t0;
            let off = (estimate - took) / took;
            let live_off = |from: f64| {
                live.iter().filter(|l| l.0 >= from).map(|l| (l.1 - took).abs() / took).fold(0.0, f64::max)
            };
            let (live_off, live_half) = (live_off(0.25), live_off(0.5));
            eprintln!(
                "config {k} seed {seed}: estimated {estimate:.1} s, took {took:.1} s ({:+.1} %), live within {:.1} % \
                 from 25 %, {:.1} % from 50 %, {} steps",
                off * 100.0,
                live_off * 100.0,
                live_half * 100.0,
                records.len()
            );
            assert!(off.abs() < 0.20, "config {k} seed {seed}: estimated {estimate:.1} s, took {took:.1} s");
            assert!(
                live_off < 0.10,
                "config {k} seed {seed}: the live estimate was {:.1} % off",
                live_off * 100.0
            );
            assert_eq!(totals.len(), 1, "config {k}: the step count changed: {totals:?}");
            let total = *totals.iter().next().unwrap();
            assert!(
                records.len() <= total && last_done <= total,
                "config {k}: {} records of {total}",
                records.len()
            );
        }
    }
}

/// A twin fitted from a calibration of a robot unlike the paper's (the
/// realistic twin with slower, laggier motors and moved dead zones) predicts
/// that robot's IAE on the 8 with `lag` within 25 %. (`lag_plus`'s is
/// reported: it tracks so closely that what steps of a pair cannot show —
/// each motor's own dead zone above all — dominates its error, and the
/// fitted twin predicts about half of it; see `docs/twin.md`.)
#[test]
fn a_twin_fitted_from_a_calibration_predicts_the_robot() {
    let mut truth = TwinConfig { seed: 6, ..TwinConfig::default() };
    truth.actuators.speed_scale = 0.9;
    truth.actuators.motor_tau_ms = 110.0;
    truth.actuators.dead_time_ms = 55.0;
    for (i, shift) in [4.0, -3.0, 6.0, -4.0].into_iter().enumerate() {
        truth.actuators.cubics[i].coeffs[3] += shift;
        truth.actuators.dead_zone_pwm[i] = (truth.actuators.dead_zone_pwm[i] as f64 + shift) as u8;
    }
    let file =
        calibrate_twin(truth.clone(), CalibrationConfig::default(), Linearizer::paper(), |_| {}).unwrap();
    let fit = mwr::sim::fit::fit_plant(&file, &truth.robot).unwrap();
    eprintln!(
        "fitted: dead time {:.1} ms (true 55), τ {:.1} ms (true 110), imbalance {:?}, rms {:.3} mm over {} steps",
        fit.dead_time_ms, fit.motor_tau_ms, fit.pair_imbalance, fit.response_rms_mm, fit.steps
    );
    assert!((fit.motor_tau_ms - 110.0).abs() < 30.0 && (fit.dead_time_ms - 55.0).abs() < 20.0);
    let lin = file.linearizer().unwrap();
    let eight = Preset::Eight { size_mm: 200.0 };
    for controller in [ControllerKind::Lag, ControllerKind::LagPlus] {
        let run = RunConfig { controller, ..paper_run_config(&eight) };
        let on = |twin: TwinConfig| {
            let trial = Trial {
                twin,
                described: None,
                path: Arc::new(eight.build().unwrap()),
                run,
                keep_trace: false,
            };
            run_trial(&trial, &lin).unwrap()
        };
        let (real, pred) = (on(truth.clone()), on(TwinConfig { seed: truth.seed, ..fit.twin.clone() }));
        let ratio = pred.truth.iae_mm_s / real.truth.iae_mm_s;
        eprintln!(
            "{}: IAE on the robot {:.2}, on its fitted twin {:.2} (×{ratio:.2})",
            controller.name(),
            real.truth.iae_mm_s,
            pred.truth.iae_mm_s
        );
        assert!(real.completed() && pred.completed(), "{:?} / {:?}", real.end, pred.end);
        if controller == ControllerKind::Lag {
            assert!((0.75..=1.25).contains(&ratio), "{}: predicted ×{ratio:.2}", controller.name());
        }
    }
}
