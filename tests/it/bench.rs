//! `mwr bench paper`'s artefacts: results.json's shape, what the benchmark
//! issue requires of a default run, and the paper's findings on the
//! realistic default twin (calibrated first, as `mwr bench paper` does).

use mwr::bench::findings::{judge, widened_dead_zone_runs};
use mwr::bench::paper::{PaperOptions, run_suite};
use mwr::bench::report::{figures, results_json, tables_md};
use mwr::experiment::calibrated;
use mwr::experiment::suite::NEAR_90_270;
use serde_json::Value;

#[test]
fn the_suite_writes_what_the_paper_reports() {
    let opts = PaperOptions::default();
    let lin = calibrated(&opts.twin).unwrap();
    let runs = run_suite(&opts, &lin, |_, _| {});
    assert_eq!(runs.len(), 34 * 3 * 3);
    let found = judge(&runs, &widened_dead_zone_runs(&opts, &lin));
    for f in &found {
        eprintln!("[{}] {} — {}", f.reproduced, f.paper, f.twin);
    }
    // The Done-when of the realistic twin: the 90°/270° deterioration, the
    // ∞'s dead-zone deviation and the 10 mm on the complex paths reproduce
    // (the COV finding is reported, not required).
    for i in [0, 1, 3] {
        assert!(found[i].reproduced, "{}: {}", found[i].paper, found[i].twin);
    }
    let doc: Value = serde_json::from_str(&results_json(&runs, &opts, 0.0, &found)).unwrap();
    assert_eq!(doc["findings"].as_array().map(Vec::len), Some(4));
    let rs = doc["runs"].as_array().unwrap();
    for r in rs {
        for k in ["controller", "path", "repeat", "seed", "completed", "duration_s"] {
            assert!(!r[k].is_null(), "{k} missing in {r}");
        }
        for side in ["true", "est"] {
            for k in ["iae_mm_s", "ise_mm2_s", "max_error_mm", "rms_error_mm"] {
                assert!(r[side][k].is_number(), "{side}.{k} missing in {r}");
            }
        }
    }
    let find = |c: &str, p: &str| rs.iter().find(|r| r["controller"] == c && r["path"] == p).unwrap();
    for p in ["line_0", "line_5.625", "line_11.25", "line_264.375", "eight", "infinity"] {
        assert!(find("lag", p)["completed"].as_bool().unwrap(), "{p}");
    }
    assert!(rs.iter().filter(|r| r["controller"] == "lag").all(|r| r["completed"] == true));
    for p in ["eight", "infinity"] {
        assert!(find("lag", p)["true"]["max_error_mm"].as_f64().unwrap() <= 10.0);
    }
    for p in ["eight", "infinity"].into_iter().chain(NEAR_90_270) {
        let ratio = find("lag_plus", p)["true"]["iae_mm_s"].as_f64().unwrap()
            / find("lag", p)["true"]["iae_mm_s"].as_f64().unwrap();
        assert!(ratio <= 0.5, "{p}: lag_plus/lag IAE {ratio:.2}");
    }
    let md = tables_md(&runs, &found);
    assert!(md.contains("The paper's findings"));
    assert!(md.contains("Table 1 — IAE") && md.contains("Table 2 — ISE") && md.contains("| 84.375 |"));
    let figs = figures(&runs);
    let names: Vec<&str> = figs.iter().map(|(n, _)| n.as_str()).collect();
    for n in [
        "fig16_lines_lag.svg",
        "fig17_eight.svg",
        "fig17_infinity.svg",
        "error_eight.svg",
        "iae_by_angle.svg",
    ] {
        assert!(names.contains(&n), "{n} not drawn");
    }
    assert!(
        figs.iter()
            .all(|(_, svg)| svg.starts_with("<svg") && (svg.contains("<path") || svg.contains("<circle")))
    );
}
