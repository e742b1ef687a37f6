//! The shadow twin beside every run: the twin fitted from a unit's
//! calibration, stepped with the duties the robot gets. On the unit it was
//! calibrated on, its model error stays small; with one motor 20 % weaker
//! than the calibration saw, it is several times larger and the run carries
//! a warning naming it — and still completes (never a stop by itself).

use std::sync::Arc;

use mwr::calibrate::procedure::CalibrationConfig;
use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::control::model::WARN_MM;
use mwr::control::path::Preset;
use mwr::control::run::RunConfig;
use mwr::experiment::{Trial, TrialResult, paper_run_config, run_trial_modelled};
use mwr::harness::calibrate_twin;
use mwr::sim::TwinConfig;
use mwr::sim::shadow::ShadowTwin;
use mwr::supervisor::SupervisorConfig;

fn unit(u: u64) -> TwinConfig {
    TwinConfig { seed: u, unit_seed: Some(u), ..TwinConfig::default() }
}

#[test]
fn a_matching_robot_stays_near_its_model_and_a_weaker_motor_shows_at_least_3x() {
    for u in [2u64, 5, 8] {
        let truth = unit(u);
        let cal = CalibrationConfig { single_wheel: true, ..CalibrationConfig::default() };
        let file = calibrate_twin(truth.clone(), cal, Linearizer::paper(), |_| {}).expect("calibration");
        let lin = file.linearizer().unwrap();
        let eight = Preset::Eight { size_mm: 400.0 };
        let drive = |twin: TwinConfig, controller: ControllerKind| -> TrialResult {
            let trial = Trial {
                twin,
                described: None,
                path: Arc::new(eight.build().unwrap()),
                run: RunConfig { controller, ..paper_run_config(&eight) },
                keep_trace: false,
            };
            let model = ShadowTwin::fitted(&file, &truth.robot);
            assert!(model.is_some(), "a calibration with traces fits a twin");
            run_trial_modelled(&trial, &lin, SupervisorConfig::default(), model).expect("the run ends")
        };
        for controller in [ControllerKind::Lag, ControllerKind::LagPlus, ControllerKind::Ik] {
            let same = drive(TwinConfig { seed: 40 + u, ..truth.clone() }, controller);
            let mut weak = TwinConfig { seed: 40 + u, ..truth.clone() };
            weak.actuators.motor_gain[0] = 0.8;
            let weak = drive(weak, controller);
            let (m_same, m_weak) = (same.end.metrics, weak.end.metrics);
            let (s, w) = (m_same.model_error_median_mm.unwrap(), m_weak.model_error_median_mm.unwrap());
            eprintln!(
                "unit {u} {}: model error median {s:.2} mm (max {:.2}) on the unit, {w:.2} mm (max {:.2}) with \
                 wheel 1 at 80 % (×{:.1}); warned {} / {}",
                controller.name(),
                m_same.model_error_max_mm.unwrap(),
                m_weak.model_error_max_mm.unwrap(),
                w / s,
                same.end.model_warning.is_some(),
                weak.end.model_warning.is_some(),
            );
            assert!(
                same.completed() && weak.completed(),
                "never a stop by itself: {:?} {:?}",
                same.end,
                weak.end
            );
            assert!(s < WARN_MM, "unit {u}: {s:.2} mm on a matching robot");
            assert!(same.end.model_warning.is_none(), "{:?}", same.end.model_warning);
            assert!(w >= 3.0 * s, "unit {u} {}: only ×{:.1}", controller.name(), w / s);
            let warning = weak.end.model_warning.clone().expect("the weak motor is warned about");
            assert!(warning.contains("no longer moves as its model predicts"), "{warning}");
        }
    }
}

/// Over HTTP: with a calibration that holds its steps active, every tick of
/// a run carries the shadow twin's prediction, the run's record its model
/// error, the recording the model — and `replay` recomputes the same model
/// error from the recording alone.
#[test]
fn the_daemon_runs_a_shadow_twin_and_the_replay_recomputes_its_error() {
    use crate::support::{Daemon, temp_dir};
    use mwr::dash::replay::{read, replay};
    use std::time::Duration;
    let d = Daemon::start(&temp_dir("shadow"), &["--stale-ms", "250"]);
    // The daemon's embedded twin, calibrated in lockstep (minutes of robot
    // time in a fraction of a second), uploaded as a user would.
    let twin = TwinConfig::default();
    let file = calibrate_twin(twin, CalibrationConfig::default(), Linearizer::paper(), |_| {}).unwrap();
    let (code, v) = d.send("PUT", "/api/calibration", &serde_json::to_string(&file).unwrap());
    assert_eq!(code, 200, "{v}");
    let (code, p) =
        d.send("POST", "/api/paths", r#"{"name":"eight","preset":{"kind":"eight","size_mm":100}}"#);
    assert_eq!(code, 201, "{p}");
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{},"speed_mm_s":20}}"#, p["id"]));
    assert_eq!(code, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    let r = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(120), |r| r["state"] != "running");
    assert_eq!(r["state"], "completed", "{r}");
    let m = &r["metrics"];
    let (median, max) = (m["model_error_median_mm"].as_f64(), m["model_error_max_mm"].as_f64());
    eprintln!(
        "the daemon's run: model error median {median:?} mm, max {max:?} mm, end {}",
        m["model_error_end_mm"]
    );
    let median = median.expect("the run's record carries its model error");
    assert!(median > 0.0 && max.unwrap() >= median, "{m}");
    // A model from the pairs' steps alone is shown, never judged.
    assert!(r.get("model_warning").is_none_or(|w| w.is_null()), "{r}");
    let (_, rows) = d.get_raw(&format!("/api/runs/{id}/telemetry?format=ndjson"));
    let rows: Vec<serde_json::Value> =
        String::from_utf8(rows).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let with_model =
        rows.iter().filter(|t| t["model_x_mm"].is_number() && t["model_error_mm"].is_number()).count();
    assert!(
        with_model + 2 >= rows.len() && rows.len() > 100,
        "{with_model} of {} ticks carry the model",
        rows.len()
    );
    let (code, bytes) = d.get_raw(&format!("/api/runs/{id}/recording.mcap"));
    assert_eq!(code, 200);
    let rec = read(&bytes).unwrap();
    assert!(rec.model.is_some(), "the recording keeps the model");
    let again = replay(&rec, None).unwrap();
    let diff = again.max_model_error_diff_mm.expect("both have a model error");
    let replayed = again.model_error_median_mm.expect("the replay ends with a median");
    eprintln!("replay: median {replayed:.4} mm (recorded {median:.4}), ticks within {diff:.2e} mm");
    assert!(diff < 1e-6, "the replay recomputes every tick's model error: {diff}");
    assert!((replayed - median).abs() < 1e-6, "{replayed} vs {median}");
}
