//! The control core closed-loop on the lockstep twin (the realistic default
//! plant, calibrated first as the paper's robot was; fixed seeds).

use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::control::path::{Preset, paper_line_angles};
use mwr::control::run::{RunConfig, RunState};
use mwr::experiment::{TrialResult, calibrated, paper_run_config, paper_trial, run_trial};
use mwr::sim::{FaultEvent, FaultKind};

const SEED: u64 = 11;

/// The realistic twin of `SEED`, calibrated once (the paper's protocol).
fn linearizer() -> &'static Linearizer {
    static LIN: std::sync::OnceLock<Linearizer> = std::sync::OnceLock::new();
    LIN.get_or_init(|| calibrated(&paper_trial(&eight(), RunConfig::default(), SEED, vec![]).twin).unwrap())
}

fn trial(preset: &Preset, controller: ControllerKind, faults: Vec<FaultEvent>, trace: bool) -> TrialResult {
    let cfg = RunConfig { controller, ..paper_run_config(preset) };
    let mut t = paper_trial(preset, cfg, SEED, faults);
    t.keep_trace = trace;
    run_trial(&t, linearizer()).expect("twin handshake")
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
        let ratio = plus.truth.iae_mm_s / lag.truth.iae_mm_s;
        assert!(
            ratio <= 0.5,
            "{p:?}: lag_plus IAE {:.2} vs lag {:.2} (×{ratio:.2})",
            plus.truth.iae_mm_s,
            lag.truth.iae_mm_s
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

/// Protocol 2's cumulative counters: a sample lost to line noise loses no
/// motion. On a link with 1 % of bytes corrupted (both ways), the estimate
/// follows the truth as closely as on a clean one, and the run reports the
/// samples it lost.
#[test]
fn a_noisy_link_loses_samples_but_not_motion() {
    let drift = |rate: f64| {
        let p = eight();
        let cfg = RunConfig { controller: ControllerKind::LagPlus, ..paper_run_config(&p) };
        let mut t = paper_trial(&p, cfg, SEED, vec![]);
        t.twin.faults.corrupt_byte_rate = rate;
        t.keep_trace = true;
        let r = run_trial(&t, linearizer()).expect("twin handshake");
        // The estimate against the truth at the estimate's own instant (the
        // stamp of its latest sample); at the tick, lost samples also make
        // the estimate older, which is latency, not lost motion.
        let worst =
            r.trace.iter().filter_map(|p| Some((p.est - p.truth_at_sample?).norm())).fold(0.0, f64::max);
        let at_tick = r.trace.iter().map(|p| (p.est - p.truth).norm()).fold(0.0, f64::max);
        (r, worst, at_tick)
    };
    let (clean, clean_worst, clean_tick) = drift(0.0);
    let (noisy, noisy_worst, noisy_tick) = drift(0.01);
    eprintln!(
        "8 with lag_plus: max |estimate − truth| at the sample {clean_worst:.3} mm clean, {noisy_worst:.3} mm at \
         1 % corruption; at the tick {clean_tick:.3} / {noisy_tick:.3} mm ({} samples lost, degraded: {})",
        noisy.end.samples_lost, noisy.end.degraded
    );
    assert!(clean.completed() && noisy.completed(), "{:?} / {:?}", clean.end, noisy.end);
    assert_eq!(clean.end.samples_lost, 0);
    assert!(noisy.end.samples_lost > 100, "the noise must actually cost samples: {:?}", noisy.end);
    assert!(noisy_worst < 0.5, "estimate {noisy_worst:.3} mm from the truth");
    assert!(clean_worst < 0.5, "estimate {clean_worst:.3} mm from the truth");
}
