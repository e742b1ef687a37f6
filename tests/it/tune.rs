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

/// `POST /api/tune` on a daemon: on the embedded twin while no calibration
/// is stored; then on the twin fitted from an uploaded calibration, the
/// result kept with that calibration and applied to `/api/config`; one tune
/// at a time, a stop answers with the best so far, bad fields are named.
#[test]
fn the_daemon_tunes_keeps_the_result_with_its_calibration_and_applies_it() {
    use crate::support::{Daemon, temp_dir};
    use serde_json::json;
    use std::time::Duration;
    let d = Daemon::start(&temp_dir("tune"), &["--stale-ms", "250"]);
    let done =
        |d: &Daemon| d.wait_for("/api/tune", Duration::from_secs(120), |v| v["job"]["state"] != "running");

    let (code, v) =
        d.send("POST", "/api/tune", &json!({ "paths": ["line_0"], "evaluations": 3 }).to_string());
    assert_eq!(code, 202, "{v}");
    assert!(v["tuned_on"].as_str().unwrap().contains("embedded twin"), "{v}");
    let j = done(&d)["job"].clone();
    assert_eq!((j["state"].as_str(), j["calibration_id"].as_i64()), (Some("done"), None), "{j}");
    assert_eq!(j["result"]["paths"][0]["path"], "line_0");

    let truth = TwinConfig { seed: 4, unit_seed: Some(4), ..TwinConfig::default() };
    let file = calibrate_twin(truth, CalibrationConfig::default(), Linearizer::paper(), |_| {}).unwrap();
    let (code, v) = d.send("PUT", "/api/calibration", &serde_json::to_string(&file).unwrap());
    assert_eq!(code, 200, "{v}");
    let cal = v["id"].as_i64().unwrap();
    let body = json!({ "controller": "lag", "paths": ["eight", "line_0"], "evaluations": 8, "apply": true });
    let (code, v) = d.send("POST", "/api/tune", &body.to_string());
    assert_eq!(code, 202, "{v}");
    let j = done(&d)["job"].clone();
    assert_eq!(
        (j["state"].as_str(), j["calibration_id"].as_i64(), j["applied"].as_bool()),
        (Some("done"), Some(cal), Some(true)),
        "{j}"
    );
    assert!(j["tuned_on"].as_str().unwrap().contains("fitted from calibration"), "{j}");
    let tuned_kp = j["result"]["config"]["pos_kp"].as_f64().unwrap();
    let (_, config) = d.get("/api/config");
    assert_eq!(
        (config["controller"].as_str(), config["pos_kp"].as_f64()),
        (Some("lag"), Some(tuned_kp)),
        "{config}"
    );
    let (_, stored) = d.get(&format!("/api/calibrations/{cal}"));
    let tunes = stored["tunes"].as_array().expect("the calibration keeps its tune");
    assert_eq!((tunes.len(), &tunes[0]["config"]["pos_kp"]), (1, &json!(tuned_kp)), "{tunes:?}");

    let (code, _) = d.send("POST", "/api/tune", &json!({ "evaluations": 500, "seeds": 8 }).to_string());
    assert_eq!(code, 202);
    let (code, e) = d.send("POST", "/api/tune", "{}");
    assert_eq!(code, 409, "{e}");
    let (_, s) = d.send("POST", "/api/tune/stop", "{}");
    assert_eq!(s["stopping"], true);
    let j = done(&d)["job"].clone();
    assert_eq!((j["state"].as_str(), j["result"]["stopped"].as_bool()), (Some("stopped"), Some(true)), "{j}");

    for (bad, names) in [
        (json!({ "paths": ["line_7"] }), "line_7"),
        (json!({ "seeds": 0 }), "seeds"),
        (json!({ "evaluations": 501 }), "evaluations"),
        (json!({ "paths": [] }), "paths"),
        (json!({ "controller": "pid" }), "controller"),
    ] {
        let (code, e) = d.send("POST", "/api/tune", &bad.to_string());
        assert!(code == 422 || code == 400, "{bad}: {code} {e}");
        assert!(e["error"].as_str().unwrap_or_default().contains(names), "{bad}: {e}");
    }
}
