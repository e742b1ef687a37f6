//! Runs end honestly on a robot that differs from its calibration: dead
//! zones +8/−6/+10/+5 PWM off the linearizer's, motors 10 % slower (or
//! faster). Every controller's line and 8 end `completed` — in tolerance or
//! stalled within the arrival radius, with the final error — within 2× the
//! nominal duration + 5 s;
//! `lag_plus` ends in tolerance; no wheel command reverses more than twice
//! in the last second.

use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::{Linearizer, PAPER_DEAD_ZONES};
use mwr::control::metrics::Settled;
use mwr::control::path::Preset;
use mwr::control::reference::ReferenceKind;
use mwr::control::run::RunConfig;
use mwr::experiment::{TrialResult, paper_run_config, paper_trial, run_trial};
use mwr::sim::TwinConfig;

const OFF: [i16; 4] = [8, -6, 10, 5];

fn mismatched(preset: &Preset, controller: ControllerKind, speed_scale: f64, seed: u64) -> TrialResult {
    let dead_zones = std::array::from_fn(|i| (PAPER_DEAD_ZONES[i] as i16 + OFF[i]) as u8);
    on_twin(preset, RunConfig { controller, ..paper_run_config(preset) }, dead_zones, speed_scale, seed)
}

fn on_twin(preset: &Preset, cfg: RunConfig, dead_zones: [u8; 4], speed_scale: f64, seed: u64) -> TrialResult {
    // The ideal twin, so that its dead zones are off the calibration by
    // exactly these offsets (the realistic one adds its own on top).
    on(TwinConfig { seed, ..TwinConfig::ideal() }, preset, cfg, dead_zones, speed_scale, seed)
}

fn on(
    twin: TwinConfig,
    preset: &Preset,
    cfg: RunConfig,
    dead_zones: [u8; 4],
    speed_scale: f64,
    seed: u64,
) -> TrialResult {
    let mut t = paper_trial(preset, cfg, seed, vec![]);
    t.twin = twin;
    t.twin.actuators.dead_zone_pwm = dead_zones;
    t.twin.actuators.speed_scale = speed_scale;
    t.keep_trace = true;
    run_trial(&t, &Linearizer::paper()).expect("twin handshake")
}

/// The duration a run is planned for: the ramp at its speed, the step
/// reference at the 10 mm/s `Run` assumes.
fn nominal_s(preset: &Preset, cfg: &RunConfig) -> f64 {
    let len = preset.build().unwrap().length_mm();
    match cfg.reference {
        ReferenceKind::Step => len / 10.0,
        _ => len / cfg.speed_mm_s,
    }
}

/// Sign changes of one wheel's PWM over the last second (zeros skipped).
fn reversals_in_last_second(r: &TrialResult, wheel: usize) -> usize {
    let end = r.trace.last().map_or(0.0, |p| p.t_s);
    let mut last = 0i16;
    let mut n = 0;
    for p in r.trace.iter().filter(|p| p.t_s >= end - 1.0) {
        let v = p.pwm[wheel];
        if v != 0 {
            if last != 0 && v.signum() != last.signum() {
                n += 1;
            }
            last = v;
        }
    }
    n
}

fn check(preset: Preset, controller: ControllerKind, speed_scale: f64) -> (Settled, f64) {
    let r = mismatched(&preset, controller, speed_scale, 7);
    let what = format!("{} on {preset:?}, speed ×{speed_scale}", controller.name());
    assert!(r.completed(), "{what}: {:?}", r.end);
    let settled = r.end.metrics.settled.unwrap_or_else(|| panic!("{what}: no `settled`"));
    let final_mm = r.end.metrics.final_error_mm.unwrap_or_else(|| panic!("{what}: no final error"));
    let limit = 2.0 * nominal_s(&preset, &paper_run_config(&preset)) + 5.0;
    assert!(
        r.end.metrics.duration_s <= limit,
        "{what}: took {:.1} s > {limit:.1} s",
        r.end.metrics.duration_s
    );
    for w in 0..4 {
        let n = reversals_in_last_second(&r, w);
        assert!(n <= 2, "{what}: wheel {} reversed {n}× in the last second", w + 1);
    }
    if settled == Settled::InTolerance {
        assert!(final_mm <= 3.0, "{what}: in tolerance at {final_mm:.2} mm");
    }
    let radius = paper_run_config(&preset).stall_accept_mm;
    assert!(final_mm <= radius, "{what}: completed {final_mm:.2} mm from the end, radius {radius} mm");
    eprintln!("{what}: {} at {final_mm:.2} mm after {:.1} s", settled.name(), r.end.metrics.duration_s);
    (settled, final_mm)
}

fn paths() -> [Preset; 3] {
    [
        Preset::Line { alpha0_deg: 0.0, length_mm: 300.0 },
        Preset::Line { alpha0_deg: 39.375, length_mm: 300.0 },
        Preset::Eight { size_mm: 200.0 },
    ]
}

#[test]
fn every_controller_ends_completed_on_a_robot_unlike_its_calibration() {
    for scale in [0.9, 1.1] {
        for p in paths() {
            for c in [ControllerKind::Lag, ControllerKind::Ik] {
                check(p, c, scale);
            }
        }
    }
}

#[test]
fn lag_plus_reaches_the_end_in_tolerance_despite_the_dead_zones() {
    for scale in [0.9, 1.1] {
        for p in paths() {
            let (settled, final_mm) = check(p, ControllerKind::LagPlus, scale);
            assert_eq!(settled, Settled::InTolerance, "lag_plus on {p:?} ×{scale}: {final_mm:.2} mm");
        }
    }
}

#[test]
fn the_run_record_says_where_it_ended() {
    let r = mismatched(&Preset::Line { alpha0_deg: 0.0, length_mm: 300.0 }, ControllerKind::Lag, 0.9, 3);
    let m = r.end.metrics;
    let truth_end = r.trace.last().unwrap().est;
    let end = Preset::Line { alpha0_deg: 0.0, length_mm: 300.0 }.build().unwrap().end();
    let expect = (truth_end - end).norm();
    let got = m.final_error_mm.unwrap();
    assert!((got - expect).abs() < 0.5, "final error {got:.2} mm, last estimate {expect:.2} mm from the end");
    assert_eq!(r.reason(), m.settled.map(|s| s.name()), "the reason names how it settled");
}

/// The step reference sits at the end from the first tick: a robot that
/// stalls on the way has not arrived, and the run says so as soon as the
/// stall is seen — not at the timeout, and not as `completed`.
#[test]
fn a_stall_far_from_the_end_fails_at_once_with_the_distance() {
    let preset = Preset::Line { alpha0_deg: 270.0, length_mm: 300.0 };
    let cfg = RunConfig {
        controller: ControllerKind::Lag,
        reference: ReferenceKind::Step,
        ..paper_run_config(&preset)
    };
    // The realistic twin (static friction, per-motor curves) with these
    // dead zones: the robot of the report.
    let r = on(TwinConfig { seed: 7, ..TwinConfig::default() }, &preset, cfg, [53, 39, 65, 60], 0.9, 7);
    assert_eq!(r.end.state, mwr::control::run::RunState::Failed, "{:?}", r.end);
    let why = r.reason().unwrap_or_default().to_string();
    // `stalled outside the arrival radius …; 182.4 mm from the end, 117.6 of 300.0 mm along the path`
    let d: f64 = why
        .strip_prefix("stalled outside the arrival radius")
        .and_then(|w| w.rsplit("; ").next())
        .and_then(|w| w.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{why}"));
    assert!(d > cfg.stall_accept_mm && why.contains("calibrate"), "{why}");
    let m = r.end.metrics.final_error_mm.unwrap();
    assert!((d - m).abs() < 0.06, "the reason's {d} mm is the final error, {m:.2} mm");
    // When it stalled: the last time the robot moved more than the mice's noise.
    let last = r.trace.last().unwrap();
    let stalled_at = r
        .trace
        .iter()
        .rev()
        .find(|p| (p.est - last.est).norm() > mwr::control::ending::STALL_MOTION_MM)
        .map_or(0.0, |p| p.t_s);
    let after = last.t_s - stalled_at;
    assert!(after <= cfg.stall_s + 1.0, "ended {after:.1} s after stalling (stall_s {})", cfg.stall_s);
    eprintln!("{why}; ended {after:.2} s after it stopped moving");
}
