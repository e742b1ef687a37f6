use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;
use mwr::control::path::{Preset, paper_line_angles};
use mwr::control::run::RunConfig;
use mwr::experiment::*;

fn main() {
    let lin = Linearizer::paper();
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(|s| s.as_str()).unwrap_or("all");
    let mut presets: Vec<(String, Preset)> = vec![
        ("eight".into(), Preset::Eight { size_mm: 200.0 }),
        ("infinity".into(), Preset::Infinity { size_mm: 200.0 }),
    ];
    for a in paper_line_angles() {
        presets.push((format!("line_{a}"), Preset::Line { alpha0_deg: a, length_mm: 300.0 }));
    }
    for (name, p) in &presets {
        if which != "all" && !name.starts_with(which) {
            continue;
        }
        let mut line = format!("{name:14}");
        for k in ControllerKind::ALL {
            let cfg = RunConfig { controller: k, ..paper_run_config(p) };
            let t = std::time::Instant::now();
            let r = run_trial(&paper_trial(p, cfg, 1, vec![]), &lin).unwrap();
            line += &format!(
                " | {:8} {} iae {:7.1} max {:5.1} dur {:5.1}s drift {:4.2}/{:4.0} ({:3}ms)",
                k.name(),
                if r.completed() { "ok " } else { "FAIL" },
                r.truth.iae,
                r.truth.max_error_mm,
                r.truth.duration_s,
                r.final_drift_mm,
                r.distance_mm,
                t.elapsed().as_millis()
            );
        }
        println!("{line}");
    }
}
