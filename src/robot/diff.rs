//! A robot description against another, as the lines a person reviews.

use super::description::RobotDescription;

/// The lines of `new`'s TOML that differ from `old`'s, each under its
/// table header: `-` the line now, `+` the proposed one. Empty if equal.
///
/// Both are the same struct serialized the same way, so their lines pair
/// up one to one.
pub fn toml_diff(old: &RobotDescription, new: &RobotDescription) -> String {
    let (a, b) = (old.to_toml(), new.to_toml());
    let mut out = String::new();
    let mut table = "";
    let mut shown = "";
    for (x, y) in a.lines().zip(b.lines()) {
        if x.starts_with('[') {
            table = x;
            continue;
        }
        if x != y {
            if table != shown && !table.is_empty() {
                out += table;
                out.push('\n');
                shown = table;
            }
            out += &format!("-{x}\n+{y}\n");
        }
    }
    out
}
