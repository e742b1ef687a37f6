//! `mwr bench paper`'s artefacts: results.json's shape and what the
//! benchmark issue requires of a default run (one repeat here, for time).

use mwr::bench::paper::{NEAR_90_270, PaperOptions, run_suite};
use mwr::bench::report::{figures, results_json, tables_md};
use mwr::control::linearizer::Linearizer;
use serde_json::Value;

#[test]
fn the_suite_writes_what_the_paper_reports() {
    let opts = PaperOptions { repeats: 1, ..PaperOptions::default() };
    let runs = run_suite(&opts, &Linearizer::paper(), |_, _| {});
    assert_eq!(runs.len(), 34 * 3);
    let doc: Value = serde_json::from_str(&results_json(&runs, &opts, 0.0)).unwrap();
    let rs = doc["runs"].as_array().unwrap();
    for r in rs {
        for k in ["controller", "path", "repeat", "seed", "completed", "duration_s"] {
            assert!(!r[k].is_null(), "{k} missing in {r}");
        }
        for side in ["true", "est"] {
            for k in ["iae", "ise", "max_error_mm", "rms_error_mm"] {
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
        let ratio = find("lag_plus", p)["true"]["iae"].as_f64().unwrap()
            / find("lag", p)["true"]["iae"].as_f64().unwrap();
        assert!(ratio <= 0.5, "{p}: lag_plus/lag IAE {ratio:.2}");
    }
    let md = tables_md(&runs);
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
