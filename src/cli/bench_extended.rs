//! `mwr bench paper --suite extended`: runs the suite and prints its two
//! tables (what the README shows), writing them and every run beside.

use std::time::Instant;

use anyhow::Context;
use mwr::bench::extended::{ExtendedRun, Geometry, run_suite};
use mwr::bench::paper::PaperOptions;
use mwr::bench::report::stat;
use mwr::control::controller::ControllerKind;
use mwr::control::linearizer::Linearizer;

/// Runs the suite with `opts`' twin, repeats and threads.
pub fn run(opts: &PaperOptions, lin: &Linearizer, out: &std::path::Path) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let runs = run_suite(&opts.twin, lin, opts.repeats, opts.threads, |_, _| {});
    let wall = t0.elapsed().as_secs_f64();
    let tables = format!("{}\n{}", paths_table(&runs), geometry_table(&runs));
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let json = out.join("extended.json");
    std::fs::write(&json, serde_json::to_string_pretty(&runs)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let md = out.join("extended.md");
    std::fs::write(&md, &tables).with_context(|| format!("writing {}", md.display()))?;
    println!(
        "{} runs in {wall:.2} s wall ({} threads), unit {}\n",
        runs.len(),
        opts.threads,
        opts.twin.unit_seed.unwrap_or(0)
    );
    println!("{tables}");
    println!("wrote {}\nwrote {}", json.display(), md.display());
    Ok(())
}

fn of<'a>(runs: &'a [ExtendedRun], path: &str, c: ControllerKind, g: Geometry) -> Vec<&'a ExtendedRun> {
    runs.iter().filter(|r| r.path == path && r.controller == c.name() && r.geometry == g).collect()
}

fn worst(v: &[&ExtendedRun], f: impl Fn(&ExtendedRun) -> f64) -> f64 {
    v.iter().map(|r| f(r)).fold(0.0, f64::max)
}

/// Each path by each controller, description as built.
fn paths_table(runs: &[ExtendedRun]) -> String {
    let mut s = String::from(
        "| path | controller | completed | cross-track max, mm | IAE, mm·s | heading max, ° | worst corner, ° | longest still, s | time, s |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    let mut names: Vec<&str> = runs.iter().map(|r| r.path).collect();
    names.dedup();
    for p in names {
        for c in ControllerKind::ALL {
            let v = of(runs, p, c, Geometry::TRUE);
            if v.is_empty() {
                continue;
            }
            let ok = v.iter().filter(|r| r.completed).count();
            let corner = if v.iter().any(|r| r.corner_error_deg.is_some()) {
                format!("{:.1}", worst(&v, |r| r.corner_error_deg.unwrap_or(f64::INFINITY)))
            } else {
                "–".into()
            };
            s += &format!(
                "| {p} | {} | {ok}/{} | {:.1} | {:.1} | {:.1} | {corner} | {:.2} | {:.1} |\n",
                c.name(),
                v.len(),
                worst(&v, |r| r.truth.max_error_mm),
                stat(&v.iter().map(|r| r.truth.iae_mm_s).collect::<Vec<_>>()).mean,
                worst(&v, |r| r.heading_max_error_deg),
                worst(&v, |r| r.longest_still_s),
                stat(&v.iter().map(|r| r.duration_s).collect::<Vec<_>>()).mean,
            );
        }
    }
    s += "\n(true pose; headings against the path's heading where the true robot is; worst corner: at the \
          closest approach to each heading target; maxima are the worst over the repeats, IAE and time their mean)\n";
    s
}

/// `lag` and `ik` on the turning paths with the geometry as built and off.
fn geometry_table(runs: &[ExtendedRun]) -> String {
    let mut s = String::from(
        "| path | controller | as built | wheels + D +10 % | wheels + D −10 % | wheels +10 % | wheels −10 % |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let mut names: Vec<&str> = runs.iter().filter(|r| r.geometry != Geometry::TRUE).map(|r| r.path).collect();
    names.dedup();
    for p in names {
        for c in [ControllerKind::Lag, ControllerKind::Ik] {
            let cell = |g: Geometry| {
                let v = of(runs, p, c, g);
                let iae = stat(&v.iter().map(|r| r.truth.iae_mm_s).collect::<Vec<_>>()).mean;
                let failed = v.iter().filter(|r| !r.completed).count();
                (iae, worst(&v, |r| r.heading_vs_reference_max_deg), failed)
            };
            let base = cell(Geometry::TRUE);
            let show = |x: (f64, f64, usize), ratio: bool| {
                let f = if x.2 > 0 { format!(", {} failed", x.2) } else { String::new() };
                let r = if ratio { format!(" ×{:.2}", x.0 / base.0.max(1e-9)) } else { String::new() };
                format!("{:.0}{r}, {:.1}°{f}", x.0, x.1)
            };
            let cells: Vec<String> = Geometry::OFF.iter().map(|g| show(cell(*g), true)).collect();
            s += &format!("| {p} | {} | {} | {} |\n", c.name(), show(base, false), cells.join(" | "));
        }
    }
    s += "\n(each cell: true IAE in mm·s, its ratio to the run as built, and the largest true heading error \
          from the heading reference, which the robot believes it faces)\n";
    s
}
