//! UMBmark on the twin: each injected systematic error shows in E_max,syst,
//! the analysis names the correction that explains it, and with that
//! correction applied the same twin's E_max,syst falls at least 5×.

use mwr::bench::umbmark::{bench, conditions};
use mwr::experiment::calibrated;
use mwr::sim::TwinConfig;

#[test]
fn each_injected_error_is_found_and_its_correction_cuts_e_max_at_least_5x() {
    let seed = 3;
    let linearizer = calibrated(&TwinConfig { seed, ..TwinConfig::default() }).expect("calibration");
    let results = bench(&conditions(seed), &linearizer, 1000.0, 5);
    assert_eq!(results.len(), 6);
    for (name, r) in results {
        let r = r.unwrap_or_else(|e| panic!("{name}: {e}"));
        let c = &r.before.corrections;
        eprintln!(
            "{name}: E_max {:.1} → {:.1} mm ({:.1}×), k {:.4}, bend {:.3}°/m, proposed {:?}",
            r.before.e_max_syst_mm,
            r.after.e_max_syst_mm,
            r.improvement(),
            c.turn_scale,
            c.bend_deg_per_m,
            r.before.diff
        );
        assert_eq!(r.before.cw.errors_mm.len(), 5, "{name}");
        if name == "as described" {
            // The realistic twin's own mice (+0.2 %, −0.1 %): a few mm.
            assert!(r.before.e_max_syst_mm < 15.0, "{name}: {}", r.before.e_max_syst_mm);
            continue;
        }
        assert!(r.before.e_max_syst_mm > 50.0, "{name}: the error shows ({:.1} mm)", r.before.e_max_syst_mm);
        assert!(r.improvement() >= 5.0, "{name}: only {:.1}×", r.improvement());
        let spacing = c.mouse_spacing_mm;
        match name.as_str() {
            "D +5 %" => assert!((spacing - 105.0).abs() < 0.6, "{name}: D {spacing}"),
            "D −5 %" => assert!((spacing - 95.0).abs() < 0.6, "{name}: D {spacing}"),
            // The turn scale of a mouse 2 counting 3 % long is a D 3 % long.
            "mouse 2 scale +3 %" => assert!((spacing - 103.0).abs() < 0.6, "{name}: D {spacing}"),
            "mouse 2 scale −3 %" => assert!((spacing - 97.0).abs() < 0.6, "{name}: D {spacing}"),
            "mouse 2 turned 2°" => {
                assert!((c.mouse2_rotation_deg - 2.0).abs() < 0.1, "{name}: {}", c.mouse2_rotation_deg);
                assert!((spacing - 100.0).abs() < 0.6, "{name}: D {spacing}");
            }
            other => panic!("an unexpected condition {other}"),
        }
    }
}
