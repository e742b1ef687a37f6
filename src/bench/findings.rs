//! The paper's findings (`docs/method.md` §5), each set beside what the
//! twin run shows, with the figure and whether it reproduces.
//!
//! Only `lag` is judged: the findings are about the paper's controller.

use serde::Serialize;

use super::paper::{BenchRun, PaperOptions, one};
use super::stats::stat;
use crate::control::controller::ControllerKind;
use crate::control::linearizer::Linearizer;
use crate::experiment::suite::{NEAR_90_270, SuitePath, suite};
use crate::robot::Actuation;

/// How much wider than the calibration says the ∞ check makes the
/// twin's W2W3_B dead zone, PWM.
pub const WIDENED_DEAD_ZONE_PWM: u8 = 12;

/// One finding of the paper against the twin.
#[derive(Debug, Clone, Serialize)]
pub struct PaperClaim {
    /// What the paper reports.
    pub paper: &'static str,
    /// What the twin run shows, with the figure.
    pub twin: String,
    /// Whether the twin reproduces it.
    pub reproduced: bool,
}

/// `lag` on the ∞ with the twin's W2W3_B dead zone widened beyond the
/// calibration's, one run per repeat (the same seeds as the suite's ∞).
pub fn widened_dead_zone_runs(opts: &PaperOptions, lin: &Linearizer) -> Vec<BenchRun> {
    let paths = suite();
    let Some((pi, inf)) = paths.iter().enumerate().find(|(_, p)| p.name == "infinity") else {
        return Vec::new();
    };
    (0..opts.repeats)
        .map(|r| {
            let mut twin = opts.twin.clone();
            twin.seed = opts.seed + 1000 * r as u64 + pi as u64;
            let dz = &mut twin.actuators.dead_zone_pwm[Actuation::W2W3B.index()];
            *dz = dz.saturating_add(WIDENED_DEAD_ZONE_PWM);
            let p: SuitePath = inf.clone();
            one(p, r, ControllerKind::Lag, &twin, lin)
        })
        .collect()
}

/// The findings, judged on the suite's `lag` runs and the widened-dead-zone ∞ runs.
pub fn judge(runs: &[BenchRun], widened: &[BenchRun]) -> Vec<PaperClaim> {
    let lag: Vec<&BenchRun> = runs.iter().filter(|r| r.controller == "lag").collect();
    if lag.is_empty() {
        return Vec::new();
    }
    let iae_of = |path: &str| -> Vec<f64> {
        lag.iter().filter(|r| r.path == path).map(|r| r.truth.iae_mm_s).collect()
    };
    let lines: Vec<SuitePath> = suite().into_iter().filter(|p| p.alpha0_deg.is_some()).collect();
    let mut out = Vec::new();

    let (mut near, mut others) = (Vec::new(), Vec::new());
    for p in &lines {
        let v = iae_of(&p.name);
        if NEAR_90_270.contains(&p.name.as_str()) { near.extend(v) } else { others.extend(v) }
    }
    let (n, o) = (stat(&near).mean, stat(&others).mean);
    out.push(PaperClaim {
        paper: "tracking deteriorates for α0 near 90° and 270° (every wheel turns the same way)",
        twin: format!(
            "mean IAE of the six lines nearest 90°/270° {n:.1} mm·s vs {o:.1} mm·s on the other 26 (×{:.2})",
            n / o
        ),
        reproduced: n >= 1.5 * o,
    });

    let normal: Vec<&BenchRun> = lag.iter().copied().filter(|r| r.path == "infinity").collect();
    let max = |v: &[&BenchRun]| v.iter().map(|r| r.truth.max_error_mm).fold(0.0, f64::max);
    let (m0, m1) = (max(&normal), max(&widened.iter().collect::<Vec<_>>()));
    let iae0 = stat(&normal.iter().map(|r| r.truth.iae_mm_s).collect::<Vec<_>>()).mean;
    let iae1 = stat(&widened.iter().map(|r| r.truth.iae_mm_s).collect::<Vec<_>>()).mean;
    out.push(PaperClaim {
        paper: "a W2W3_B dead zone causes a visible deviation on the ∞",
        twin: format!(
            "with W2W3_B's dead zone {WIDENED_DEAD_ZONE_PWM} PWM wider than calibrated: max error {m1:.1} mm \
             (IAE {iae1:.1}) vs {m0:.1} mm (IAE {iae0:.1}) as calibrated (×{:.2})",
            m1 / m0
        ),
        reproduced: m1 >= 1.5 * m0,
    });

    let covs: Vec<(f64, f64)> = lines
        .iter()
        .map(|p| (p.alpha0_deg.unwrap_or_default(), stat(&iae_of(&p.name)).cov))
        .filter(|(_, c)| c.is_finite())
        .collect();
    let above: Vec<String> = covs
        .iter()
        .filter(|(a, c)| *c >= 0.5 && *a != 84.375)
        .map(|(a, c)| format!("{a}° ({c:.2})"))
        .collect();
    let (worst_a, worst_c) = covs.iter().copied().fold((0.0, 0.0), |w, x| if x.1 > w.1 { x } else { w });
    let at_84 = covs.iter().find(|(a, _)| *a == 84.375).map_or(f64::NAN, |x| x.1);
    out.push(PaperClaim {
        paper: "COV of the IAE below 0.50 on every line except α0 = 84.375° (0.5022)",
        twin: if above.is_empty() {
            format!("largest COV {worst_c:.3} (α0 = {worst_a}°); at 84.375° {at_84:.3}")
        } else {
            format!("COV ≥ 0.50 at {}", above.join(", "))
        },
        reproduced: above.is_empty(),
    });

    let m8 = max(&lag.iter().copied().filter(|r| r.path == "eight").collect::<Vec<_>>());
    out.push(PaperClaim {
        paper: "the 8 and the ∞ are tracked within 10 mm",
        twin: format!("largest error {m8:.1} mm on the 8, {m0:.1} mm on the ∞"),
        reproduced: m8 <= 10.0 && m0 <= 10.0,
    });
    out
}

/// The findings as a Markdown table.
pub fn markdown(findings: &[PaperClaim]) -> String {
    let mut md = String::from("| the paper | the twin | reproduced |\n|---|---|---|\n");
    for f in findings {
        md += &format!("| {} | {} | {} |\n", f.paper, f.twin, if f.reproduced { "yes" } else { "**no**" });
    }
    md
}
