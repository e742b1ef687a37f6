//! `mwr tune` on units of the realistic twin: each calibrated, its twin
//! fitted from the calibration, the gains tuned on that fitted twin, then
//! judged on the unit itself (its true twin) against the defaults
//! (`mwr::bench::tune`, which `mwr bench tune` prints).

use mwr::bench::tune::{judge, unit};
use mwr::calibrate::procedure::CalibrationConfig;
use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::harness::calibrate_twin;
use mwr::sim::TwinConfig;
use mwr::tune::DEFAULT_EVALUATIONS;

/// Units other than the one the defaults were chosen on (1).
const UNITS: [u64; 3] = [2, 5, 8];
/// Share by which the tuned gains must lower the true IAE of the 8 and
/// the ∞ on a unit to count as an improvement there, and by which they may
/// raise either's at most.
const BETTER: f64 = 0.20;
const WORSE: f64 = 0.05;

/// On each of three units and for `lag` and `lag_plus`: tune on the twin
/// fitted from the unit's calibration, then run the defaults and the tuned
/// gains on the unit itself with other seeds. The tuned gains must improve
/// the 8 and the ∞ by 20 % on at least two units and never make either more
/// than 5 % worse; every run of every path must complete. (The lines are
/// printed, not judged: `lag_plus`'s line near 90° sits at 1–3 mm·s, where
/// the per-motor dead zones the fitted twin lacks decide, and one unit's
/// tuned gains lose 0.3 mm·s there.)
#[test]
fn tuned_gains_beat_the_defaults_on_the_true_robot() {
    let mut improved = [0usize; 2];
    for u in UNITS {
        let u = unit(u, 2).expect("the unit calibrates and fits");
        for (k, controller) in [ControllerKind::Lag, ControllerKind::LagPlus].into_iter().enumerate() {
            let j = judge(&u, controller, DEFAULT_EVALUATIONS).unwrap();
            let name = controller.name();
            assert!(
                j.tune.cost < 1.0,
                "unit {} {name}: the search found nothing better than the defaults",
                u.unit
            );
            let mut both = true;
            for (i, p) in j.tune.paths.iter().enumerate() {
                let (d, t) = (j.true_default[i], j.true_tuned[i]);
                eprintln!(
                    "unit {} {name:<8} {:<12} twin {:5.1} → {:5.1}   true {:5.1} → {:5.1} mm·s ({:+.0} %)",
                    u.unit,
                    p.path,
                    p.default.iae_mm_s,
                    p.tuned.iae_mm_s,
                    d.iae_mm_s,
                    t.iae_mm_s,
                    100.0 * j.true_change(i)
                );
                assert_eq!(t.completed, 1.0, "unit {} {name}: {} did not always complete", u.unit, p.path);
                let judged = matches!(p.path.as_str(), "eight" | "infinity");
                assert!(
                    !judged || j.true_change(i) <= WORSE,
                    "unit {} {name}: tuned {:?} made {} worse: {:.2} against {:.2}",
                    u.unit,
                    j.tune.gains,
                    p.path,
                    t.iae_mm_s,
                    d.iae_mm_s
                );
                if judged {
                    both &= j.true_change(i) <= -BETTER;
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
