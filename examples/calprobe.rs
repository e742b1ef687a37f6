use mwr::calibrate::{self, procedure::CalibrationConfig};
use mwr::control::linearizer::{Cubic, Linearizer};
use mwr::robot::Actuation;
use mwr::sim::TwinConfig;
fn main() {
    let twin = TwinConfig::default();
    let truth = twin.actuators.clone();
    let t = std::time::Instant::now();
    let f = calibrate::lockstep(twin, CalibrationConfig::default(), Linearizer::paper(), |_| {}).unwrap();
    println!("wall {:?}, {} steps, v_max {}", t.elapsed(), f.steps.len(), f.v_max_mm_s);
    for a in Actuation::ALL {
        let e = &f.actuations[a.name()];
        let c = Cubic::new(e.coeffs);
        let mut worst: f64 = 0.0;
        for k in 0..=30 {
            let v = 5.0 + k as f64;
            let pwm = c.eval(v);
            let vt = truth.cubics[a.index()].solve_v(pwm, 80.0).unwrap_or(0.0) * truth.speed_scale;
            worst = worst.max(((vt - v) / v).abs());
        }
        println!(
            "{} dz {} (true {}) r2 {:.5} rmse {:.2} n {} outl {:?} worst {:.2}%",
            a.name(),
            e.dead_zone_pwm,
            truth.dead_zone_pwm[a.index()],
            e.r2.unwrap(),
            e.rmse_pwm.unwrap(),
            e.points,
            e.outlier_pwms,
            worst * 100.0
        );
    }
    let moved: Vec<_> = f
        .steps
        .iter()
        .map(|s| {
            (
                s.actuation.name(),
                s.pwm,
                (s.v_mm_s * 100.0).round() / 100.0,
                s.t_s.map(|t| (t * 1000.0).round()),
            )
        })
        .collect();
    println!("{:?}", &moved[..12]);
    for s in &f.steps {
        if s.moved {
            let vt = truth.cubics[s.actuation.index()].solve_v(s.pwm as f64, 80.0).unwrap_or(0.0);
            println!(
                "{} {:3} meas {:6.2} true {:6.2} err {:+5.1}% t_s {:?} xf {:.1} yf {:.1}",
                s.actuation.name(),
                s.pwm,
                s.v_mm_s,
                vt,
                (s.v_mm_s / vt - 1.0) * 100.0,
                s.t_s,
                s.x_f,
                s.y_f
            );
        }
    }
    calibrate::plots::write(&f, std::path::Path::new("/tmp/calplots")).unwrap();
}
#[allow(dead_code)]
fn unused() {}
