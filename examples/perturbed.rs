use mwr::calibrate::{self, procedure::CalibrationConfig};
use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::control::path::Preset;
use mwr::control::run::RunConfig;
use mwr::experiment::*;
use mwr::sim::TwinConfig;
use std::sync::Arc;
fn main() {
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let mut twin = TwinConfig::default();
    twin.actuators.speed_scale = args.first().copied().unwrap_or(1.15);
    for i in 0..4 {
        let d = args.get(i + 1).copied().unwrap_or(0.0);
        twin.actuators.cubics[i].coeffs[3] += d;
        twin.actuators.dead_zone_pwm[i] = (twin.actuators.dead_zone_pwm[i] as f64 + d) as u8;
    }
    let f =
        calibrate::lockstep(twin.clone(), CalibrationConfig::default(), Linearizer::paper(), |_| {}).unwrap();
    let cal = f.linearizer().unwrap();
    for (n, e) in &f.actuations {
        println!("{n} dz {} coeffs {:?} r2 {:?}", e.dead_zone_pwm, e.coeffs, e.r2);
    }
    println!("vmax {}", f.v_max_mm_s);
    for p in [Preset::Eight { size_mm: 200.0 }, Preset::Infinity { size_mm: 200.0 }] {
        for k in ControllerKind::ALL {
            let run = RunConfig { controller: k, ..paper_run_config(&p) };
            let trial =
                Trial { twin: twin.clone(), path: Arc::new(p.build().unwrap()), run, keep_trace: false };
            let a = run_trial(&trial, &Linearizer::paper()).unwrap();
            let b = run_trial(&trial, &cal).unwrap();
            println!(
                "  outcomes {:?} / {:?}, dur {:.1} / {:.1}",
                a.outcome, b.outcome, a.truth.duration_s, b.truth.duration_s
            );
            println!(
                "{:?} {:8}: paper iae {:6.1} max {:4.1} {:?} | calibrated iae {:6.1} max {:4.1} {:?} ratio {:.2}",
                p,
                k.name(),
                a.truth.iae,
                a.truth.max_error_mm,
                a.completed(),
                b.truth.iae,
                b.truth.max_error_mm,
                b.completed(),
                b.truth.iae / a.truth.iae
            );
        }
    }
}
