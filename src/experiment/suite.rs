//! The paper's 34 paths by name (`docs/method.md` §5): the suite `mwr bench
//! paper` runs, and the names `mwr tune` and `/api/tune` accept.

use crate::control::path::{Preset, paper_line_angles};

/// The six straight paths nearest 90° and 270°, where the paper found LA-G
/// struggling (a small velocity difference between the pairs is needed).
pub const NEAR_90_270: [&str; 6] =
    ["line_73.125", "line_78.75", "line_84.375", "line_253.125", "line_258.75", "line_264.375"];

/// One path of the suite.
#[derive(Debug, Clone, PartialEq)]
pub struct SuitePath {
    /// `line_<angle>`, `eight` or `infinity`.
    pub name: String,
    /// The straight path's α0, if it is one.
    pub alpha0_deg: Option<f64>,
    /// The generator.
    pub preset: Preset,
}

/// The paper's 34 paths.
pub fn suite() -> Vec<SuitePath> {
    let mut v: Vec<SuitePath> = paper_line_angles()
        .into_iter()
        .map(|a| SuitePath {
            name: format!("line_{a}"),
            alpha0_deg: Some(a),
            preset: Preset::Line { alpha0_deg: a, length_mm: 300.0 },
        })
        .collect();
    v.push(SuitePath { name: "eight".into(), alpha0_deg: None, preset: Preset::Eight { size_mm: 200.0 } });
    v.push(SuitePath {
        name: "infinity".into(),
        alpha0_deg: None,
        preset: Preset::Infinity { size_mm: 200.0 },
    });
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suite_names_follow_the_spec() {
        let s = suite();
        assert_eq!(s.len(), 34);
        let names: Vec<&str> = s.iter().map(|p| p.name.as_str()).collect();
        for n in [
            "line_0",
            "line_5.625",
            "line_11.25",
            "line_84.375",
            "line_180",
            "line_264.375",
            "eight",
            "infinity",
        ] {
            assert!(names.contains(&n), "{n} missing");
        }
    }
}
