//! The module graph has no two-file loops: for every pair of files under
//! `src/`, at most one names the other (`crate::…` or `super::…` paths in
//! code, tests and comments left out). A loop means an item sits in the
//! wrong file; moving it down to where both can see it breaks the loop.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Module path (`control::run`) → the file's text without comments and tests.
fn modules() -> BTreeMap<String, String> {
    fn walk(dir: &Path, out: &mut BTreeMap<String, String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let rel = p.strip_prefix(concat!(env!("CARGO_MANIFEST_DIR"), "/src")).unwrap();
                let m = rel.with_extension("").to_string_lossy().replace('/', "::");
                let m = match m.strip_suffix("::mod") {
                    Some(dir) => dir.to_string(),
                    None if m == "lib" || m == "main" || m == "mod" => String::new(),
                    None => m,
                };
                let text = std::fs::read_to_string(&p).unwrap();
                let code = text.split("#[cfg(test)]").next().unwrap_or_default();
                let code: Vec<&str> =
                    code.lines().map(|l| l.split("//").next().unwrap_or_default()).collect();
                out.insert(m, code.join("\n"));
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/src")), &mut out);
    out
}

/// The module a `crate::…`/`super::…` path starting at `at` in `from` names:
/// the longest prefix that is a file.
fn target(files: &BTreeMap<String, String>, from: &str, path: &str) -> Option<String> {
    let mut base: Vec<&str> = from.split("::").filter(|s| !s.is_empty()).collect();
    let mut parts = path.split("::").peekable();
    match parts.peek() {
        Some(&"crate") => {
            base.clear();
            parts.next();
        }
        Some(&"super") => {
            while parts.peek() == Some(&"super") {
                base.pop();
                parts.next();
            }
        }
        _ => return None,
    }
    let rest: Vec<&str> = parts.collect();
    (0..=rest.len())
        .rev()
        .map(|i| [&base[..], &rest[..i]].concat().join("::"))
        .find(|m| files.contains_key(m))
}

#[test]
fn no_two_files_import_each_other() {
    let files = modules();
    assert!(files.len() > 50, "found only {} files", files.len());
    let mut edges = BTreeSet::new();
    for (m, code) in &files {
        for (i, _) in code.match_indices("crate::").chain(code.match_indices("super::")) {
            if code[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let path: String =
                code[i..].chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
            if let Some(t) = target(&files, m, path.trim_end_matches(':'))
                && t != *m
            {
                edges.insert((m.clone(), t));
            }
        }
    }
    assert!(
        edges.contains(&("daemon::api::runs".to_string(), "control::run".to_string())),
        "the scan finds nothing"
    );
    let loops: Vec<_> =
        edges.iter().filter(|(a, b)| a < b && edges.contains(&(b.clone(), a.clone()))).collect();
    assert!(loops.is_empty(), "files that import each other: {loops:?}");
}
