//! What `mwr bench paper` writes: `results.json`, `tables.md` (the paper's
//! Tables 1 and 2 per controller, side by side) and the SVG figures.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use serde_json::json;

use super::findings::{self, PaperClaim};
use super::paper::{BenchRun, PaperOptions};
pub use super::stats::{Stat, stat};
use crate::control::controller::ControllerKind;
use crate::control::path::Preset;
use crate::experiment::suite::{NEAR_90_270, suite};
use crate::svg::{COLORS, Plot, Series, Style, grid};

fn of<'a>(runs: &'a [BenchRun], controller: &str, path: &str) -> impl Iterator<Item = &'a BenchRun> {
    let (c, p) = (controller.to_string(), path.to_string());
    runs.iter().filter(move |r| r.controller == c && r.path == p)
}

fn present(runs: &[BenchRun]) -> Vec<ControllerKind> {
    ControllerKind::ALL.into_iter().filter(|k| runs.iter().any(|r| r.controller == k.name())).collect()
}

/// `results.json`.
pub fn results_json(runs: &[BenchRun], opts: &PaperOptions, wall_s: f64, findings: &[PaperClaim]) -> String {
    let doc = json!({
        "findings": findings,
        "suite": {
            "description": "docs/method.md §5 on the lockstep twin: 32 straight 300 mm paths (step reference), the 8 and the ∞ (200 mm, ramp 20 mm/s)",
            "repeats": opts.repeats,
            "seed": opts.seed,
            "controllers": present(runs).iter().map(|k| k.name()).collect::<Vec<_>>(),
            "wall_s": wall_s,
            "twin": opts.twin,
        },
        "runs": runs,
    });
    serde_json::to_string_pretty(&doc).unwrap_or_default()
}

/// `tables.md`.
pub fn tables_md(runs: &[BenchRun], found: &[PaperClaim]) -> String {
    let ctrls = present(runs);
    let mut md = String::new();
    let _ = writeln!(md, "# The paper's experiments on the twin\n");
    if !found.is_empty() {
        let _ = writeln!(md, "## The paper's findings on this twin (`lag`)\n\n{}", findings::markdown(found));
    }
    let _ = writeln!(
        md,
        "Cross-track error of the **true** pose (the twin's ground truth), mean over the repeats, \
         with the sample standard deviation (SD) and the coefficient of variation (COV = SD / mean), \
         as in the paper's Tables 1 and 2. Straight paths: 300 mm, step reference; α0 as the paper measures it.\n"
    );
    for (title, unit, pick) in [
        ("Table 1 — IAE", "mm·s", (|r: &BenchRun| r.truth.iae_mm_s) as fn(&BenchRun) -> f64),
        ("Table 2 — ISE", "mm²·s", |r: &BenchRun| r.truth.ise_mm2_s),
    ] {
        let _ = writeln!(md, "## {title} [{unit}]\n");
        let mut head = "| α0 [°] |".to_string();
        let mut rule = "|---:|".to_string();
        for k in &ctrls {
            head += &format!(" {0} mean | {0} SD | {0} COV |", k.name());
            rule += "---:|---:|---:|";
        }
        let _ = writeln!(md, "{head}\n{rule}");
        for p in suite().iter().filter(|p| p.alpha0_deg.is_some()) {
            let mut row = format!("| {} |", p.alpha0_deg.unwrap_or_default());
            for k in &ctrls {
                let v: Vec<f64> = of(runs, k.name(), &p.name).map(pick).collect();
                let s = stat(&v);
                row += &format!(" {:.2} | {:.2} | {:.3} |", s.mean, s.sd, s.cov);
            }
            let _ = writeln!(md, "{row}");
        }
        md.push('\n');
    }
    let _ = writeln!(md, "## The 8 and the ∞ (ramp, 20 mm/s)\n");
    let _ = writeln!(
        md,
        "| path | controller | completed | IAE mean ± SD [mm·s] | ISE mean ± SD [mm²·s] | max error [mm] (worst repeat) | RMS [mm] |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|");
    for path in ["eight", "infinity"] {
        for k in &ctrls {
            let rs: Vec<&BenchRun> = of(runs, k.name(), path).collect();
            let iae = stat(&rs.iter().map(|r| r.truth.iae_mm_s).collect::<Vec<_>>());
            let ise = stat(&rs.iter().map(|r| r.truth.ise_mm2_s).collect::<Vec<_>>());
            let max = rs.iter().map(|r| r.truth.max_error_mm).fold(0.0, f64::max);
            let rms = stat(&rs.iter().map(|r| r.truth.rms_error_mm).collect::<Vec<_>>());
            let ok = rs.iter().filter(|r| r.completed).count();
            let _ = writeln!(
                md,
                "| {path} | {} | {ok}/{} | {:.2} ± {:.2} | {:.2} ± {:.2} | {max:.2} | {:.2} |",
                k.name(),
                rs.len(),
                iae.mean,
                iae.sd,
                ise.mean,
                ise.sd,
                rms.mean
            );
        }
    }
    let _ = writeln!(md, "\n## Where the paper struggles: IAE of `lag_plus` and `ik` relative to `lag`\n");
    let _ = writeln!(md, "| path | lag IAE | ik / lag | lag_plus / lag |");
    let _ = writeln!(md, "|---|---:|---:|---:|");
    for path in ["eight", "infinity"].into_iter().chain(NEAR_90_270) {
        let mean = |k: &str| stat(&of(runs, k, path).map(|r| r.truth.iae_mm_s).collect::<Vec<_>>()).mean;
        let lag = mean("lag");
        let _ =
            writeln!(md, "| {path} | {lag:.2} | {:.2} | {:.2} |", mean("ik") / lag, mean("lag_plus") / lag);
    }
    let _ = writeln!(md, "\n## Completion and localization\n");
    let _ = writeln!(
        md,
        "| controller | runs completed | mean difference of IAE, estimated vs true pose [mm·s] |"
    );
    let _ = writeln!(md, "|---|---:|---:|");
    for k in &ctrls {
        let rs: Vec<&BenchRun> = runs.iter().filter(|r| r.controller == k.name()).collect();
        let ok = rs.iter().filter(|r| r.completed).count();
        let d = rs.iter().map(|r| (r.est.iae_mm_s - r.truth.iae_mm_s).abs()).sum::<f64>()
            / rs.len().max(1) as f64;
        let _ = writeln!(md, "| {} | {ok}/{} | {d:.2} |", k.name(), rs.len());
    }
    md
}

/// The figures: `(file name, SVG)`.
pub fn figures(runs: &[BenchRun]) -> Vec<(String, String)> {
    let ctrls = present(runs);
    let mut out = Vec::new();
    let lines: Vec<(f64, String)> =
        suite().into_iter().filter_map(|p| p.alpha0_deg.map(|a| (a, p.name))).collect();
    let groups = [(0.0, 45.0, "(a)"), (45.0, 90.0, "(b)"), (180.0, 225.0, "(c)"), (225.0, 270.0, "(d)")];
    for k in &ctrls {
        let panels: Vec<Plot> = groups
            .iter()
            .map(|&(lo, hi, tag)| {
                let mut p =
                    Plot::new(&format!("{tag} α0 {lo}°–{}° · {}", hi - 5.625, k.name()), "x [mm]", "y [mm]");
                p.equal_aspect = true;
                p.legend = false;
                for (i, (a, name)) in lines.iter().filter(|(a, _)| *a >= lo && *a < hi).enumerate() {
                    let dir = ((a + 180.0).to_radians().cos(), (a + 180.0).to_radians().sin());
                    p.series.push(Series::new(
                        "",
                        vec![(0.0, 0.0), (300.0 * dir.0, 300.0 * dir.1)],
                        Style::Dashed,
                        "#aaaaaa",
                    ));
                    if let Some(r) = of(runs, k.name(), name).find(|r| r.repeat == 0) {
                        let pts = r.trace.iter().map(|t| (t.truth.x, t.truth.y)).collect();
                        p.series.push(Series::new(name.as_str(), pts, Style::Line, COLORS[i % COLORS.len()]));
                    }
                }
                p
            })
            .collect();
        out.push((format!("fig16_lines_{}.svg", k.name()), grid(&panels, 2)));
    }
    for (path, preset) in
        [("eight", Preset::Eight { size_mm: 200.0 }), ("infinity", Preset::Infinity { size_mm: 200.0 })]
    {
        let reference: Vec<(f64, f64)> =
            preset.build().map(|p| p.points().iter().map(|q| (q.x, q.y)).collect()).unwrap_or_default();
        let panels: Vec<Plot> = ctrls
            .iter()
            .map(|k| {
                let mut p = Plot::new(&format!("{path} · {}", k.name()), "x [mm]", "y [mm]");
                p.equal_aspect = true;
                p.series.push(Series::new("reference", reference.clone(), Style::Dashed, "#888888"));
                if let Some(r) = of(runs, k.name(), path).find(|r| r.repeat == 0) {
                    let est = r.trace.iter().map(|t| (t.est.x, t.est.y)).collect();
                    p.series.push(Series::new("estimated pose", est, Style::Line, COLORS[0]));
                    let truth = r.trace.iter().map(|t| (t.truth.x, t.truth.y)).collect();
                    p.series.push(Series::new("true pose", truth, Style::Line, COLORS[1]));
                }
                p
            })
            .collect();
        out.push((format!("fig17_{path}.svg"), grid(&panels, ctrls.len().min(3))));
        let mut e =
            Plot::new(&format!("cross-track error over time · {path}"), "time [s]", "error [mm] (true pose)");
        for (i, k) in ctrls.iter().enumerate() {
            if let Some(r) = of(runs, k.name(), path).find(|r| r.repeat == 0) {
                let pts = r.trace.iter().map(|t| (t.t_s, t.true_error_mm)).collect();
                e.series.push(Series::new(k.name(), pts, Style::Line, COLORS[i]));
            }
        }
        out.push((format!("error_{path}.svg"), e.to_svg()));
    }
    let mut iae = Plot::new("IAE by α0 (mean over repeats)", "α0 [°]", "IAE [mm·s] (true pose)");
    for (i, k) in ctrls.iter().enumerate() {
        let pts = lines
            .iter()
            .map(|(a, name)| {
                (*a, stat(&of(runs, k.name(), name).map(|r| r.truth.iae_mm_s).collect::<Vec<_>>()).mean)
            })
            .collect();
        iae.series.push(Series::new(k.name(), pts, Style::Markers, COLORS[i]));
    }
    out.push(("iae_by_angle.svg".into(), iae.to_svg()));
    out
}

/// Writes everything into `dir`; returns the paths written.
pub fn write_all(
    dir: &Path,
    runs: &[BenchRun],
    opts: &PaperOptions,
    wall_s: f64,
    found: &[PaperClaim],
) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    let mut put = |name: &str, body: &str| -> std::io::Result<()> {
        let p = dir.join(name);
        std::fs::write(&p, body)?;
        written.push(p);
        Ok(())
    };
    put("results.json", &results_json(runs, opts, wall_s, found))?;
    put("tables.md", &tables_md(runs, found))?;
    for (name, svg) in figures(runs) {
        put(&name, &svg)?;
    }
    Ok(written)
}
