//! The floors hold: every import points down the layer map of `src/lib.rs`,
//! and no files import each other in a loop of any length.
//!
//! The scan follows the crate's `mod` declarations from `src/lib.rs` and
//! `src/main.rs`, so a `#[cfg(test)]` module (inline or in its own file) is
//! left out wherever it sits, and nothing else is. It tokenizes each file
//! (`proc-macro2`: comments and doc comments are not code, strings are
//! literals) and takes every path of every item that is not `#[cfg(test)]`:
//! `use` trees, and paths in signatures, bodies and macro arguments. A path
//! names a file when it starts at `crate`, `super`, `self`, `mwr` (from the
//! binary) or a child module, and the file it names is the longest prefix
//! that is one. Edges between files make the graph; a strongly connected
//! component of more than one file is a loop, reported as one concrete
//! cycle with the line of each import.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::Path;

use proc_macro2::{Delimiter, Spacing, TokenStream, TokenTree};

/// A file of the crate.
#[derive(Debug)]
struct File {
    /// `src/…`, for messages.
    shown: String,
    /// Module path without the crate (`control::run`); `""` for a crate root.
    module: String,
    /// The binary's files (`main.rs`, `cli/…`); the rest is the library.
    bin: bool,
}

/// One path in one file's code.
#[derive(Debug, Clone)]
struct Ref {
    /// The module it is resolved from (an inline module's own path).
    scope: String,
    segments: Vec<String>,
    line: usize,
}

/// The crate's files and the edges between them.
#[derive(Debug, Default)]
pub struct Graph {
    files: Vec<File>,
    /// (bin, module) → index into `files`, inline modules included.
    modules: BTreeMap<(bool, String), usize>,
    /// (from, to) → the first reference making it: (line, path as written).
    edges: BTreeMap<(usize, usize), (usize, String)>,
    /// Module (no crate) → floor, from the layer map.
    floors: BTreeMap<String, u32>,
}

/// Reads the crate under `src` (`lib.rs`, `main.rs` and what they declare).
pub fn scan(src: &Path) -> Result<Graph, String> {
    let mut g = Graph::default();
    let mut refs: Vec<(usize, Ref)> = Vec::new();
    for (root, bin) in [("lib.rs", false), ("main.rs", true)] {
        let p = src.join(root);
        if p.exists() {
            load(&mut g, &mut refs, src, &p, String::new(), bin)?;
        }
    }
    g.floors = floors(&std::fs::read_to_string(src.join("lib.rs")).map_err(|e| format!("src/lib.rs: {e}"))?)?;
    for (from, r) in refs {
        let bin = g.files[from].bin;
        if let Some(to) = g.resolve(bin, &r)
            && to != from
        {
            let shown = r.segments.join("::");
            g.edges.entry((from, to)).or_insert((r.line, shown));
        }
    }
    Ok(g)
}

/// Loads the file at `path` as module `module`, and the files it declares.
fn load(
    g: &mut Graph,
    refs: &mut Vec<(usize, Ref)>,
    src: &Path,
    path: &Path,
    module: String,
    bin: bool,
) -> Result<(), String> {
    let shown = format!("src/{}", path.strip_prefix(src).unwrap_or(path).display());
    let text = std::fs::read_to_string(path).map_err(|e| format!("{shown}: {e}"))?;
    let tokens: TokenStream = text.parse().map_err(|e| format!("{shown}: does not tokenize: {e:?}"))?;
    let id = g.files.len();
    g.files.push(File { shown: shown.clone(), module: module.clone(), bin });
    g.modules.insert((bin, module.clone()), id);
    // Children of `lib.rs`, `main.rs` and `mod.rs` sit beside them; of `x.rs`, in `x/`.
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let dir = if matches!(name, "lib.rs" | "main.rs" | "mod.rs") {
        path.parent().unwrap_or(src).to_path_buf()
    } else {
        path.with_extension("")
    };
    let mut children = Vec::new();
    items(g, id, &tokens.into_iter().collect::<Vec<_>>(), &module, bin, refs, &mut children)?;
    for (child, line) in children {
        let sub = if module.is_empty() { child.clone() } else { format!("{module}::{child}") };
        let candidates = [dir.join(format!("{child}.rs")), dir.join(&child).join("mod.rs")];
        let file = candidates
            .iter()
            .find(|p| p.exists())
            .ok_or_else(|| format!("{shown}:{line}: `mod {child};` has no file"))?
            .clone();
        load(g, refs, src, &file, sub, bin)?;
    }
    Ok(())
}

/// Walks the items of one module (a file, or an inline module's braces):
/// `#[cfg(test)]` items are skipped whole, `mod x;` is collected in
/// `children`, an inline `mod x { … }` is walked as module `module::x`, and
/// every other item's paths are collected in `refs`.
fn items(
    g: &mut Graph,
    file: usize,
    tokens: &[TokenTree],
    module: &str,
    bin: bool,
    refs: &mut Vec<(usize, Ref)>,
    children: &mut Vec<(String, usize)>,
) -> Result<(), String> {
    let mut i = 0;
    while i < tokens.len() {
        // Attributes: `#[…]` and `#![…]`.
        let mut test_only = false;
        while let Some(TokenTree::Punct(p)) = tokens.get(i)
            && p.as_char() == '#'
        {
            let mut j = i + 1;
            if matches!(tokens.get(j), Some(TokenTree::Punct(b)) if b.as_char() == '!') {
                j += 1;
            }
            match tokens.get(j) {
                Some(TokenTree::Group(a)) if a.delimiter() == Delimiter::Bracket => {
                    test_only |= is_cfg_test(a.stream());
                    i = j + 1;
                }
                _ => break,
            }
        }
        // The item: up to a `;` or a brace group at this level.
        let start = i;
        while i < tokens.len() {
            let end = match &tokens[i] {
                TokenTree::Punct(p) => p.as_char() == ';',
                TokenTree::Group(b) => b.delimiter() == Delimiter::Brace,
                _ => false,
            };
            i += 1;
            if end {
                break;
            }
        }
        let item = &tokens[start..i];
        if test_only || item.is_empty() {
            continue;
        }
        // `mod name;` or `mod name { … }`, after any visibility.
        let words: Vec<String> = item
            .iter()
            .take_while(|t| !matches!(t, TokenTree::Punct(p) if p.as_char() == ';'))
            .filter_map(|t| match t {
                TokenTree::Ident(id) => Some(id.to_string()),
                _ => None,
            })
            .collect();
        let mod_at = words.iter().position(|w| w == "mod");
        let is_mod =
            mod_at.is_some_and(|k| words[..k].iter().all(|w| w == "pub" || w == "crate" || w == "super"));
        if let (true, Some(k)) = (is_mod, mod_at) {
            let name = words.get(k + 1).cloned().ok_or("`mod` without a name")?;
            match item.last() {
                Some(TokenTree::Group(body)) if body.delimiter() == Delimiter::Brace => {
                    let sub = if module.is_empty() { name } else { format!("{module}::{name}") };
                    g.modules.insert((bin, sub.clone()), file);
                    let inner: Vec<TokenTree> = body.stream().into_iter().collect();
                    items(g, file, &inner, &sub, bin, refs, children)?;
                }
                _ => children.push((name, line_of(item))),
            }
            continue;
        }
        paths(item, module, file, refs);
    }
    Ok(())
}

/// Whether an attribute's brackets hold `cfg(test)`.
fn is_cfg_test(attr: TokenStream) -> bool {
    let t: Vec<TokenTree> = attr.into_iter().collect();
    matches!(&t[..], [TokenTree::Ident(cfg), TokenTree::Group(args)]
        if cfg == "cfg" && args.stream().to_string().trim() == "test")
}

fn line_of(item: &[TokenTree]) -> usize {
    item.first().map_or(0, |t| t.span().start().line)
}

fn is_sep(tokens: &[TokenTree], i: usize) -> bool {
    matches!((tokens.get(i), tokens.get(i + 1)),
        (Some(TokenTree::Punct(a)), Some(TokenTree::Punct(b)))
            if a.as_char() == ':' && a.spacing() == Spacing::Joint && b.as_char() == ':')
}

/// Every path in `tokens` (and the groups inside them): `use` trees
/// expanded to their leaves, and every `a::b…` that does not continue
/// another path.
fn paths(tokens: &[TokenTree], scope: &str, file: usize, refs: &mut Vec<(usize, Ref)>) {
    let mut i = 0;
    while i < tokens.len() {
        match &tokens[i] {
            TokenTree::Group(grp) => {
                let inner: Vec<TokenTree> = grp.stream().into_iter().collect();
                paths(&inner, scope, file, refs);
                i += 1;
            }
            TokenTree::Ident(id) if id == "use" => {
                let end = (i + 1..tokens.len())
                    .find(|&j| matches!(&tokens[j], TokenTree::Punct(p) if p.as_char() == ';'))
                    .unwrap_or(tokens.len());
                let line = id.span().start().line;
                for segments in use_tree(&tokens[i + 1..end], Vec::new()) {
                    refs.push((file, Ref { scope: scope.to_string(), segments, line }));
                }
                i = end;
            }
            TokenTree::Ident(id) if is_sep(tokens, i + 1) && !(i >= 2 && is_sep(tokens, i - 2)) => {
                let line = id.span().start().line;
                let mut segments = vec![id.to_string()];
                let mut j = i + 1;
                while is_sep(tokens, j)
                    && let Some(TokenTree::Ident(next)) = tokens.get(j + 2)
                {
                    segments.push(next.to_string());
                    j += 3;
                }
                refs.push((file, Ref { scope: scope.to_string(), segments, line }));
                i = j;
            }
            _ => i += 1,
        }
    }
}

/// The leaves of a `use` tree, each as its full path (`self` in braces is
/// the prefix itself; a glob names the prefix).
fn use_tree(tokens: &[TokenTree], prefix: Vec<String>) -> Vec<Vec<String>> {
    let mut path = prefix;
    let mut i = 0;
    if is_sep(tokens, 0) {
        i = 2;
    }
    while i < tokens.len() {
        match &tokens[i] {
            TokenTree::Ident(id) if id == "as" => break,
            TokenTree::Ident(id) if id == "self" && !path.is_empty() => {}
            TokenTree::Ident(id) => path.push(id.to_string()),
            TokenTree::Group(g) if g.delimiter() == Delimiter::Brace => {
                let inner: Vec<TokenTree> = g.stream().into_iter().collect();
                return inner
                    .split(|t| matches!(t, TokenTree::Punct(p) if p.as_char() == ','))
                    .filter(|part| !part.is_empty())
                    .flat_map(|part| use_tree(part, path.clone()))
                    .collect();
            }
            TokenTree::Punct(p) if p.as_char() == '*' => break,
            _ => {}
        }
        i += 1;
    }
    vec![path]
}

impl Graph {
    /// The file a path names, if it names one of this crate's.
    fn resolve(&self, bin: bool, r: &Ref) -> Option<usize> {
        let mut base: Vec<&str> = r.scope.split("::").filter(|s| !s.is_empty()).collect();
        let mut crate_bin = bin;
        let mut rest: &[String] = &r.segments;
        match rest.first().map(String::as_str) {
            Some("crate") => {
                base.clear();
                rest = &rest[1..];
            }
            Some("mwr") if bin => {
                base.clear();
                crate_bin = false;
                rest = &rest[1..];
            }
            Some("super") => {
                while rest.first().is_some_and(|s| s == "super") {
                    base.pop()?;
                    rest = &rest[1..];
                }
            }
            Some("self") => rest = &rest[1..],
            Some(first) => {
                let child = [&base[..], &[first]].concat().join("::");
                if !self.modules.contains_key(&(bin, child)) {
                    return None;
                }
            }
            None => return None,
        }
        (0..=rest.len()).rev().find_map(|k| {
            let m: Vec<&str> = base.iter().copied().chain(rest[..k].iter().map(String::as_str)).collect();
            self.modules.get(&(crate_bin, m.join("::"))).copied()
        })
    }

    /// A file's floor: its module's, or the nearest enclosing one's on the map.
    fn floor(&self, f: usize) -> Option<u32> {
        let m = &self.files[f].module;
        if m.is_empty() {
            return Some(u32::MAX);
        }
        let parts: Vec<&str> = m.split("::").collect();
        (1..=parts.len()).rev().find_map(|k| self.floors.get(&parts[..k].join("::")).copied())
    }

    /// Whether `from` imports `to` (module paths, library or binary).
    pub fn has_edge(&self, from: &str, to: &str) -> bool {
        let id = |m: &str| self.files.iter().position(|f| f.module == m);
        matches!((id(from), id(to)), (Some(a), Some(b)) if self.edges.contains_key(&(a, b)))
    }

    /// Files scanned.
    pub fn file_count(&self) -> usize {
        self.files.len()
    }

    /// Every file off the map, and every import that points up it.
    pub fn upward(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (f, file) in self.files.iter().enumerate() {
            if self.floor(f).is_none() {
                out.push(format!(
                    "{}: module `{}` is not on the layer map of src/lib.rs",
                    file.shown, file.module
                ));
            }
        }
        for (&(a, b), (line, name)) in &self.edges {
            if let (Some(fa), Some(fb)) = (self.floor(a), self.floor(b))
                && fb > fa
            {
                out.push(format!(
                    "{}:{line}: `{name}` points up: `{}` is on floor {fa}, `{}` on floor {fb}",
                    self.files[a].shown, self.files[a].module, self.files[b].module
                ));
            }
        }
        out
    }

    /// One cycle per loop of files, each import with its line.
    pub fn cycles(&self) -> Vec<String> {
        let n = self.files.len();
        let mut next: Vec<Vec<usize>> = vec![Vec::new(); n];
        for &(a, b) in self.edges.keys() {
            next[a].push(b);
        }
        let mut out = Vec::new();
        for scc in tarjan(&next) {
            if scc.len() < 2 {
                continue;
            }
            let members: BTreeSet<usize> = scc.iter().copied().collect();
            let start = *members.iter().next().unwrap_or(&0);
            // The shortest way back to `start` within the component.
            let mut prev = vec![usize::MAX; n];
            let mut queue = VecDeque::from([start]);
            let mut back = None;
            while let Some(v) = queue.pop_front() {
                for &w in &next[v] {
                    if w == start {
                        back = Some(v);
                        queue.clear();
                        break;
                    }
                    if members.contains(&w) && prev[w] == usize::MAX {
                        prev[w] = v;
                        queue.push_back(w);
                    }
                }
            }
            let Some(mut v) = back else { continue };
            let mut chain = vec![start];
            while v != start {
                chain.push(v);
                v = prev[v];
            }
            chain[1..].reverse();
            chain.push(start);
            let steps: Vec<String> = chain
                .windows(2)
                .map(|w| {
                    let (line, name) = &self.edges[&(w[0], w[1])];
                    format!("{}:{line} `{name}`", self.files[w[0]].shown)
                })
                .collect();
            out.push(format!(
                "{} files: {} → back to {}",
                scc.len(),
                steps.join(" → "),
                self.files[start].shown
            ));
        }
        out
    }
}

/// Strongly connected components (Tarjan), iteratively.
fn tarjan(next: &[Vec<usize>]) -> Vec<Vec<usize>> {
    let n = next.len();
    let (mut index, mut low, mut on) = (vec![usize::MAX; n], vec![0; n], vec![false; n]);
    let (mut stack, mut out, mut counter) = (Vec::new(), Vec::new(), 0);
    for root in 0..n {
        if index[root] != usize::MAX {
            continue;
        }
        let mut work = vec![(root, 0usize)];
        while let Some(&mut (v, ref mut k)) = work.last_mut() {
            if *k == 0 {
                index[v] = counter;
                low[v] = counter;
                counter += 1;
                stack.push(v);
                on[v] = true;
            }
            if let Some(&w) = next[v].get(*k) {
                *k += 1;
                if index[w] == usize::MAX {
                    work.push((w, 0));
                } else if on[w] {
                    low[v] = low[v].min(index[w]);
                }
                continue;
            }
            work.pop();
            if let Some(&(u, _)) = work.last() {
                low[u] = low[u].min(low[v]);
            }
            if low[v] == index[v] {
                let mut scc = Vec::new();
                while let Some(w) = stack.pop() {
                    on[w] = false;
                    scc.push(w);
                    if w == v {
                        break;
                    }
                }
                out.push(scc);
            }
        }
    }
    out
}

/// The layer map: the rows `| N | `a`, `b` … |` of the *Floors* table in
/// `lib.rs`'s docs.
fn floors(lib: &str) -> Result<BTreeMap<String, u32>, String> {
    let mut out = BTreeMap::new();
    for line in lib.lines().filter_map(|l| l.strip_prefix("//! |")) {
        let mut cells = line.split('|');
        let Some(Ok(floor)) = cells.next().map(|c| c.trim().parse::<u32>()) else { continue };
        let names = cells.next().unwrap_or_default();
        for name in names.split('`').skip(1).step_by(2) {
            if out.insert(name.to_string(), floor).is_some() {
                return Err(format!("src/lib.rs: `{name}` is on the layer map twice"));
            }
        }
    }
    if out.is_empty() {
        return Err("src/lib.rs has no layer map (rows `| N | `module` … |`)".into());
    }
    Ok(out)
}

/// Every function under `src` longer than `max` lines (signature to
/// closing brace, tests included): `(file:line, name, lines)`.
pub fn long_functions(src: &Path, max: usize) -> Vec<(String, String, usize)> {
    fn walk(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    fn fns(tokens: &[TokenTree], file: &str, max: usize, out: &mut Vec<(String, String, usize)>) {
        for (i, t) in tokens.iter().enumerate() {
            if let TokenTree::Group(g) = t {
                fns(&g.stream().into_iter().collect::<Vec<_>>(), file, max, out);
            }
            let (TokenTree::Ident(kw), Some(TokenTree::Ident(name))) = (t, tokens.get(i + 1)) else {
                continue;
            };
            if kw != "fn" {
                continue;
            }
            let body = tokens[i + 2..].iter().find_map(|t| match t {
                TokenTree::Punct(p) if p.as_char() == ';' => Some(None),
                TokenTree::Group(g) if g.delimiter() == Delimiter::Brace => Some(Some(g)),
                _ => None,
            });
            if let Some(Some(body)) = body {
                let (from, to) = (kw.span().start().line, body.span().end().line);
                if to - from + 1 > max {
                    out.push((format!("{file}:{from}"), name.to_string(), to - from + 1));
                }
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let shown = format!("src/{}", f.strip_prefix(src).unwrap_or(&f).display());
        let Ok(tokens) = std::fs::read_to_string(&f).unwrap_or_default().parse::<TokenStream>() else {
            continue;
        };
        fns(&tokens.into_iter().collect::<Vec<_>>(), &shown, max, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    fn src() -> PathBuf {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/src"))
    }

    #[test]
    fn every_import_points_down_and_no_files_import_each_other_in_a_loop() {
        let g = scan(&src()).unwrap();
        assert!(g.file_count() > 100, "found only {} files", g.file_count());
        // The scan sees imports wherever they sit: the supervisor's are below
        // its `#[cfg(test)] mod tests;`, the binary's name the library as `mwr`.
        assert!(g.has_edge("daemon::api::runs", "control::run"), "the scan finds nothing");
        assert!(g.has_edge("supervisor", "session"), "the scan stops at a `#[cfg(test)]`");
        assert!(g.has_edge("cli::serve", "daemon"), "the scan does not follow `mwr::` from the binary");
        let up = g.upward();
        assert!(up.is_empty(), "imports up the layer map:\n{}", up.join("\n"));
        let cycles = g.cycles();
        assert!(cycles.is_empty(), "files that import each other in a loop:\n{}", cycles.join("\n"));
    }

    /// A function longer than a screenful or two hides what it does: split
    /// it into named steps.
    #[test]
    fn no_function_is_longer_than_100_lines() {
        let long = long_functions(&src(), 100);
        assert!(long.is_empty(), "functions over 100 lines: {long:?}");
        // The count is real: the scan finds the longest ones.
        assert!(!long_functions(&src(), 60).is_empty(), "the scan finds no function at all");
    }

    /// A crate under a temporary directory: `files` as (path under `src/`, text).
    fn fixture(name: &str, files: &[(&str, &str)]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("mwr-layers-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for (path, text) in files {
            let p = dir.join(path);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, text).unwrap();
        }
        dir
    }

    const MAP: &str = "//! | floor | modules |\n//! |---|---|\n//! | 0 | `a`, `b`, `c` |\n//! | 1 | `top` |\n\
                       pub mod a;\npub mod b;\npub mod c;\npub mod top;\n";

    #[test]
    fn a_planted_loop_of_three_files_fails() {
        let dir = fixture(
            "loop",
            &[
                ("lib.rs", MAP),
                ("a.rs", "use crate::b::B;\npub struct A;\n"),
                // A test module first, then the import: the scan reads past it.
                ("b.rs", "#[cfg(test)]\nmod tests;\npub struct B;\nfn f() { let _ = super::c::inner::I; }\n"),
                ("c/mod.rs", "pub mod inner;\npub struct C;\n"),
                (
                    "c/inner.rs",
                    "/// crate::top::T in a doc comment is not code\nuse crate::{top as _, a::{self, A}};\n",
                ),
                ("top.rs", "pub struct T;\n#[cfg(test)]\nmod t { use crate::a::A; }\n"),
            ],
        );
        let g = scan(&dir).unwrap();
        let cycles = g.cycles();
        assert_eq!(cycles.len(), 1, "{cycles:?}");
        for file in
            ["src/a.rs:1 `crate::b::B`", "src/b.rs:4 `super::c::inner::I`", "src/c/inner.rs:2 `crate::a`"]
        {
            assert!(cycles[0].contains(file), "{} lacks {file}", cycles[0]);
        }
        // c/inner.rs names `top` (floor 1) from floor 0; the doc comment and
        // top's test module do not count.
        let up = g.upward();
        assert_eq!(up.len(), 1, "{up:?}");
        assert!(up[0].starts_with("src/c/inner.rs:2: `crate::top` points up"), "{}", up[0]);
        assert!(!g.has_edge("top", "a"), "a test module counted");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_planted_upward_import_in_the_real_crate_fails() {
        let copy = std::env::temp_dir().join(format!("mwr-layers-copy-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&copy);
        copy_dir(&src(), &copy.join("src"));
        let geometry = copy.join("src/geometry.rs");
        let mut text = std::fs::read_to_string(&geometry).unwrap();
        text.push_str("\n#[cfg(test)]\nmod planted_test { use crate::daemon::Daemon; }\n");
        text.push_str("\npub fn planted() -> usize { crate::daemon::http::planted() }\n");
        std::fs::write(&geometry, text).unwrap();
        let g = scan(&copy.join("src")).unwrap();
        let up = g.upward();
        assert_eq!(up.len(), 1, "{up:?}");
        assert!(
            up[0].starts_with("src/geometry.rs:")
                && up[0].contains("`crate::daemon::http::planted` points up")
        );
        std::fs::remove_dir_all(copy).unwrap();
    }

    fn copy_dir(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let p = e.unwrap().path();
            let dest = to.join(p.file_name().unwrap());
            if p.is_dir() {
                copy_dir(&p, &dest);
            } else {
                std::fs::copy(&p, dest).unwrap();
            }
        }
    }
}
