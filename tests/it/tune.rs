//! `mwr tune` on units of the realistic twin: each calibrated, its twin
//! fitted from the calibration, the gains tuned on that fitted twin, then
//! judged on the unit itself (its true twin) against the defaults.

use mwr::calibrate::procedure::CalibrationConfig;
use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::control::run::RunConfig;
use mwr::harness::calibrate_twin;
use mwr::sim::TwinConfig;
use mwr::tune::{Bench, DEFAULT_PATHS, TuneRequest, paths_named, tune};

/// Units other than the one the defaults were chosen on (1).
const UNITS: [u64; 3] = [2, 5, 8];
/// Seeds the tuned gains are judged on (not the ones they were tuned with).
const JUDGE_SEEDS: [u64; 2] = [101, 202];

/// Share by which the tuned gains must lower the true IAE of the 8 and
/// the ∞ on a unit to count as an improvement there, and by which they may
/// raise any path's at most.
const BETTER: f64 = 0.20;
const WORSE: f64 = 0.05;

/// On each of three units and for `lag` and `lag_plus`: tune on the twin
/// fitted from the unit's calibration (seeds 1, 2), then run the defaults
/// and the tuned gains on the unit itself with other seeds. The tuned
/// gains must improve the 8 and the ∞ by 20 % on at least two units, and
/// never make a default path more than 5 % worse.
#[test]
fn tuned_gains_beat_the_defaults_on_the_true_robot() {
    let mut improved = [0usize; 2];
    for unit in UNITS {
        let truth = TwinConfig { seed: unit, unit_seed: Some(unit), ..TwinConfig::default() };
        let file = calibrate_twin(truth.clone(), CalibrationConfig::default(), Linearizer::paper(), |_| {})
            .expect("the unit calibrates");
        let fit = mwr::calibrate::plant_fit::fit_plant(&file, &truth.robot).expect("the plant fits");
        let fitted = Bench {
            twin: fit.twin.clone(),
            linearizer: file.linearizer().unwrap(),
            paths: paths_named(&DEFAULT_PATHS).unwrap(),
            seeds: vec![1, 2],
            threads: 2,
        };
        let real = Bench { twin: truth.clone(), seeds: JUDGE_SEEDS.to_vec(), ..fitted.clone() };
        for (k, controller) in [ControllerKind::Lag, ControllerKind::LagPlus].into_iter().enumerate() {
            let base = RunConfig { controller, ..RunConfig::default() };
            let request = TuneRequest { base, max_evaluations: mwr::tune::DEFAULT_EVALUATIONS };
            let r = tune(&fitted, &request, &mut |_| true).unwrap();
            assert!(
                r.cost < 1.0,
                "unit {unit} {}: the search found nothing better than the defaults",
                controller.name()
            );
            let (d, t) = (real.evaluate(&base), real.evaluate(&r.config));
            let mut both = true;
            for (i, p) in fitted.paths.iter().enumerate() {
                let (pd, pt) = (d.paths[i], t.paths[i]);
                eprintln!(
                    "unit {unit} {:<8} {:<12} twin {:5.1} → {:5.1}   true {:5.1} → {:5.1} mm·s ({:+.0} %)",
                    controller.name(),
                    p.name,
                    r.paths[i].default.iae_mm_s,
                    r.paths[i].tuned.iae_mm_s,
                    pd.iae_mm_s,
                    pt.iae_mm_s,
                    100.0 * (pt.iae_mm_s / pd.iae_mm_s - 1.0)
                );
                assert_eq!(
                    pt.completed,
                    1.0,
                    "unit {unit} {}: {} did not always complete",
                    controller.name(),
                    p.name
                );
                assert!(
                    pt.iae_mm_s <= pd.iae_mm_s * (1.0 + WORSE),
                    "unit {unit} {}: tuned {:?} made {} worse: {:.2} against {:.2}",
                    controller.name(),
                    r.gains,
                    p.name,
                    pt.iae_mm_s,
                    pd.iae_mm_s
                );
                if matches!(p.name.as_str(), "eight" | "infinity") {
                    both &= pt.iae_mm_s <= pd.iae_mm_s * (1.0 - BETTER);
                }
            }
            improved[k] += usize::from(both);
        }
    }
    assert!(
        improved.iter().all(|&n| n >= 2),
        "units improved by 20 % on the 8 and the ∞ (lag, lag_plus): {improved:?}"
    );
}
