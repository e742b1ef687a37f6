//! `mwr bench umbmark`: UMBmark on twins with injected systematic errors
//! (before and after the corrections it proposes), or, with `--serial`, the
//! guided procedure on a real robot.

use std::time::Instant;

use mwr::bench::umbmark::{bench, conditions};
use mwr::doctor::umbmark::{RUNS, SIDE_MM, Umbmark};
use mwr::experiment::calibrated;
use mwr::sim::TwinConfig;

pub use super::umbmark_args::UmbmarkArgs;

/// Runs it.
pub fn run(a: UmbmarkArgs) -> anyhow::Result<()> {
    super::bounds::flag(SIDE_MM, a.side_mm)?;
    super::bounds::flag(RUNS, a.runs as f64)?;
    if a.serial.is_some() || a.guided {
        return super::umbmark_guided::run(&a);
    }
    let t = Instant::now();
    let linearizer = calibrated(&TwinConfig { seed: a.seed, ..TwinConfig::default() })?;
    let results = bench(&conditions(a.seed), &linearizer, a.side_mm, a.runs);
    println!(
        "UMBmark on the twin: a {:.0} mm square, {} runs each way, driven as the paper's robot is described",
        a.side_mm, a.runs
    );
    println!(
        "{:<22} {:>14} {:>14} {:>8}   {:>7} {:>9} {:>7} {:>7}   proposed",
        "injected error", "E_max before", "E_max after", "factor", "k", "bend °/m", "D mm", "m2 °"
    );
    let mut failed = Vec::new();
    for (name, r) in results {
        match r {
            Ok(r) => {
                let c = &r.before.corrections;
                println!(
                    "{name:<22} {:>11.1} mm {:>11.1} mm {:>7.1}×   {:>7.4} {:>9.3} {:>7.1} {:>7.2}   {}",
                    r.before.e_max_syst_mm,
                    r.after.e_max_syst_mm,
                    r.improvement(),
                    c.turn_scale,
                    c.bend_deg_per_m,
                    c.mouse_spacing_mm,
                    c.mouse2_rotation_deg,
                    changes(&r.before),
                );
            }
            Err(e) => {
                println!("{name:<22} could not finish: {e}");
                failed.push(name);
            }
        }
    }
    println!(
        "({:.1} s wall; k: the estimate's turn over the true one; bend: each side's curve on the floor)",
        t.elapsed().as_secs_f64()
    );
    anyhow::ensure!(failed.is_empty(), "{} condition(s) did not finish: {}", failed.len(), failed.join(", "));
    Ok(())
}

/// The proposal's changed lines, on one line.
pub fn changes(u: &Umbmark) -> String {
    let lines: Vec<&str> = u.diff.lines().filter(|l| l.starts_with('+')).collect();
    if lines.is_empty() { "(none)".into() } else { lines.join(" ") }
}
