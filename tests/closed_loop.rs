//! The control core closed-loop on the lockstep twin (default plant, fixed
//! seeds): the control core's *Done when*.

use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::control::path::{Preset, paper_line_angles};
use mwr::control::run::{RunConfig, RunState};
use mwr::experiment::{TrialResult, paper_run_config, paper_trial, run_trial};
use mwr::sim::{FaultEvent, FaultKind};

const SEED: u64 = 11;

fn trial(preset: &Preset, controller: ControllerKind, faults: Vec<FaultEvent>, trace: bool) -> TrialResult {
    let cfg = RunConfig { controller, ..paper_run_config(preset) };
    let mut t = paper_trial(preset, cfg, SEED, faults);
    t.keep_trace = trace;
    run_trial(&t, &Linearizer::paper()).expect("twin handshake")
}

fn eight() -> Preset {
    Preset::Eight { size_mm: 200.0 }
}
fn infinity() -> Preset {
    Preset::Infinity { size_mm: 200.0 }
}
fn line(a: f64) -> Preset {
    Preset::Line { alpha0_deg: a, length_mm: 300.0 }
}

#[test]
fn lag_completes_every_paper_path_and_stays_within_10mm_on_the_complex_ones() {
    for a in paper_line_angles() {
        let r = trial(&line(a), ControllerKind::Lag, vec![], false);
        assert!(r.completed(), "line α0 = {a}°: {:?}", r.end);
    }
    for p in [eight(), infinity()] {
        let r = trial(&p, ControllerKind::Lag, vec![], false);
        assert!(r.completed(), "{p:?}: {:?}", r.end);
        assert!(r.truth.max_error_mm <= 10.0, "{p:?}: true max error {:.2} mm", r.truth.max_error_mm);
    }
}

#[test]
fn localization_drift_over_the_eight_is_under_1_percent_of_the_distance() {
    let r = trial(&eight(), ControllerKind::Lag, vec![], true);
    let worst = r.trace.iter().map(|p| (p.est - p.truth).norm()).fold(0.0, f64::max);
    assert!(r.distance_mm > 500.0);
    assert!(worst < 0.01 * r.distance_mm, "drift {worst:.2} mm over {:.0} mm", r.distance_mm);
}

#[test]
fn a_lifted_mouse_is_detected_within_half_a_second() {
    for mouse in [0, 1] {
        let at_s = 6.0;
        let lift = FaultEvent { at_s, duration_s: 20.0, kind: FaultKind::MouseLifted { mouse } };
        let r = trial(&eight(), ControllerKind::Lag, vec![lift], true);
        assert_eq!(r.end.state, RunState::Aborted, "mouse {mouse}: {:?}", r.end);
        let reason = r.reason().unwrap_or_default();
        assert!(reason.contains("mouse"), "{reason}");
        let latency = r.trace.last().unwrap().twin_t_s - at_s;
        eprintln!("mouse {mouse} lifted: detected after {:.0} ms", latency * 1e3);
        assert!((0.0..0.5).contains(&latency), "mouse {mouse}: detected {latency:.3} s after the lift");
    }
}

#[test]
fn lag_plus_halves_lag_iae_where_the_paper_struggles() {
    let mut cases = vec![eight(), infinity()];
    cases.extend([73.125, 78.75, 84.375, 253.125, 258.75, 264.375].map(line));
    for p in cases {
        let lag = trial(&p, ControllerKind::Lag, vec![], false);
        let plus = trial(&p, ControllerKind::LagPlus, vec![], false);
        assert!(plus.completed(), "{p:?}: lag_plus {:?}", plus.end);
        let ratio = plus.truth.iae / lag.truth.iae;
        assert!(
            ratio <= 0.5,
            "{p:?}: lag_plus IAE {:.2} vs lag {:.2} (×{ratio:.2})",
            plus.truth.iae,
            lag.truth.iae
        );
    }
}

#[test]
fn ik_baseline_completes_the_complex_paths() {
    for p in [eight(), infinity()] {
        let r = trial(&p, ControllerKind::Ik, vec![], false);
        assert!(r.completed(), "{p:?}: {:?}", r.end);
    }
}
