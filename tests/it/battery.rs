//! Battery compensation: a calibration records the voltage it was made at,
//! and the linearizer scales its commands by that over the voltage now.
//! On the realistic twin, with the battery sagging from 12.6 V to 11.4 V
//! over a run of the 8, `lag_plus` tracks within 1.2× its fresh-battery IAE.

use std::sync::Arc;

use mwr::control::controller::ControllerKind;
use mwr::control::path::Preset;
use mwr::control::run::RunConfig;
use mwr::experiment::{Trial, TrialResult, calibrated, paper_run_config, run_trial};
use mwr::sim::TwinConfig;

const START_MV: f64 = 12_600.0;
const END_MV: f64 = 11_400.0;

fn twin(drain_mv_per_min: f64) -> TwinConfig {
    let mut t = TwinConfig { seed: 4, ..TwinConfig::default() };
    t.battery.start_mv = Some(START_MV);
    t.battery.drain_mv_per_min = drain_mv_per_min;
    t
}

fn eight(twin: TwinConfig, lin: &mwr::control::linearizer::Linearizer, compensate: bool) -> TrialResult {
    eight_with(ControllerKind::LagPlus, twin, lin, compensate)
}

fn eight_with(
    controller: ControllerKind,
    twin: TwinConfig,
    lin: &mwr::control::linearizer::Linearizer,
    compensate: bool,
) -> TrialResult {
    let preset = Preset::Eight { size_mm: 200.0 };
    let run = RunConfig { controller, battery_compensation: compensate, ..paper_run_config(&preset) };
    let trial =
        Trial { twin, described: None, path: Arc::new(preset.build().unwrap()), run, keep_trace: true };
    run_trial(&trial, lin).unwrap()
}

#[test]
fn compensation_holds_the_tracking_while_the_battery_sags() {
    // Calibrated on a fresh battery, as a user would.
    let lin = calibrated(&twin(0.0)).unwrap();
    let cal_mv = lin.battery_ref_mv().expect("the calibration recorded its voltage");
    assert!((11_800.0..START_MV).contains(&cal_mv), "calibrated at {cal_mv:.0} mV (under load)");

    let fresh = eight(twin(0.0), &lin, true);
    // The 8 at 20 mm/s takes about 32 s; drain 1.2 V over it.
    let duration_s = fresh.end.metrics.duration_s;
    let drain = (START_MV - END_MV) / (duration_s / 60.0);
    let with = eight(twin(drain), &lin, true);
    let without = eight(twin(drain), &lin, false);
    for r in [&fresh, &with, &without] {
        assert!(r.completed(), "{:?}", r.end);
    }
    let (f, w, n) = (fresh.truth.iae_mm_s, with.truth.iae_mm_s, without.truth.iae_mm_s);
    eprintln!(
        "lag_plus on the 8, IAE: fresh {f:.2}, sagging 12.6→11.4 V with compensation {w:.2} (×{:.2}), \
         without {n:.2} (×{:.2}) mm·s; max error {:.2} / {:.2} / {:.2} mm",
        w / f,
        n / f,
        fresh.truth.max_error_mm,
        with.truth.max_error_mm,
        without.truth.max_error_mm
    );
    // The paper's P-only `lag` leans on the linearizer more (reported, not required).
    let lag = |drain, comp| eight_with(ControllerKind::Lag, twin(drain), &lin, comp).truth.iae_mm_s;
    let (lf, lw, ln) = (lag(0.0, true), lag(drain, true), lag(drain, false));
    eprintln!("lag on the 8, IAE: fresh {lf:.2}, sagging with compensation {lw:.2}, without {ln:.2} mm·s");
    assert!(w <= 1.2 * f, "with compensation ×{:.2} the fresh IAE", w / f);
    assert!(n > w, "compensation must help: {n:.2} without vs {w:.2} with");
}
