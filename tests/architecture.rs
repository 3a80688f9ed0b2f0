//! The crate's module import graph has no circle: no module imports one that
//! imports it back, directly or through others (issue 22, step 4).
//!
//! The graph is read from the sources under `src/`: one node per module, a
//! file (`src/curve.rs`, `src/gpu/device.rs`) or a directory module
//! (`src/gpu/` with its `mod.rs`), and an edge for every path into another
//! module: `use crate::x::...`, `crate::x::item` in code, `super::x` and, in a
//! directory module's `mod.rs`, `x::...` for a child `x`. Paths through the
//! crate root's re-exports (`crate::SphereBSpline`) count as edges to the
//! module that defines the item. Comments and string literals are skipped.
//!
//! Cycles are looked for at two levels: between the top-level modules (a
//! directory module is one node there, its files' imports merged), and
//! between the files of each directory module.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A module path inside the crate, e.g. `["gpu", "device"]`.
type ModPath = Vec<String>;

/// Every `.rs` file under `dir`, recursively.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module a file under `src/` defines; `None` for the crate roots.
fn module_of(src: &Path, file: &Path) -> Option<ModPath> {
    let rel = file.strip_prefix(src).expect("file under src");
    let mut parts: ModPath = rel
        .iter()
        .map(|c| c.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop()?;
    let stem = last.strip_suffix(".rs")?.to_string();
    if parts.is_empty() && (stem == "lib" || stem == "main") {
        return None;
    }
    if stem != "mod" {
        parts.push(stem);
    }
    Some(parts)
}

/// The source without comments, string and character literals (each
/// replaced by a space), so that only code is searched for paths.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            out.push(' ');
        } else if b[i] == b'r' && (b[i..].starts_with(b"r\"") || b[i..].starts_with(b"r#")) {
            // Raw string: r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while j < b.len() && b[j] == b'#' {
                hashes += 1;
                j += 1;
            }
            if j < b.len() && b[j] == b'"' && (i == 0 || !is_ident(b[i - 1])) {
                let close: Vec<u8> = std::iter::once(b'"')
                    .chain(std::iter::repeat_n(b'#', hashes))
                    .collect();
                j += 1;
                while j < b.len() && !b[j..].starts_with(&close) {
                    j += 1;
                }
                i = j + close.len();
                out.push(' ');
            } else {
                out.push('r');
                i += 1;
            }
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push(' ');
        } else if b[i] == b'\'' {
            // A character literal ('x', '\n', '\u{..}'), or a lifetime.
            let end = if b.get(i + 1) == Some(&b'\\') {
                b[i + 2..]
                    .iter()
                    .position(|&c| c == b'\'')
                    .map(|p| i + 2 + p)
            } else if b.get(i + 2) == Some(&b'\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(e) => {
                    i = e + 1;
                    out.push(' ');
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

fn is_ident(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// The identifiers of a path written from byte `at` on (`a::b::{c, d}`:
/// the first segments up to a brace; enough to name modules).
fn path_at(code: &[u8], mut at: usize) -> Vec<String> {
    let mut segs = Vec::new();
    loop {
        while at < code.len() && code[at].is_ascii_whitespace() {
            at += 1;
        }
        let start = at;
        while at < code.len() && is_ident(code[at]) {
            at += 1;
        }
        if at == start {
            break;
        }
        segs.push(String::from_utf8_lossy(&code[start..at]).into_owned());
        while at < code.len() && code[at].is_ascii_whitespace() {
            at += 1;
        }
        if code[at..].starts_with(b"::") {
            at += 2;
        } else {
            break;
        }
    }
    segs
}

/// The module paths a file refers to, each as written after `crate::`,
/// `super::` (resolved against the enclosing module) or, for `use`
/// statements, a child module's name; with each, the fewest segments the
/// module it names may have (a child's path must name a child).
fn referenced_paths(code: &str, me: &ModPath) -> Vec<(ModPath, usize)> {
    let b = code.as_bytes();
    let mut out = Vec::new();
    // Inline modules (`mod tests { .. }`) change what `super` means: track
    // them by brace depth.
    let mut depth = 0usize;
    let mut inline: Vec<usize> = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let boundary = i == 0 || !(is_ident(b[i - 1]) || b[i - 1] == b':' || b[i - 1] == b'$');
        if c == b'{' {
            depth += 1;
            i += 1;
            continue;
        }
        if c == b'}' {
            if inline.last() == Some(&depth) {
                inline.pop();
            }
            depth = depth.saturating_sub(1);
            i += 1;
            continue;
        }
        if boundary && b[i..].starts_with(b"mod ") {
            let segs = path_at(b, i + 4);
            let mut j = i + 4;
            while j < b.len() && (is_ident(b[j]) || b[j].is_ascii_whitespace()) {
                j += 1;
            }
            if segs.len() == 1 && b.get(j) == Some(&b'{') {
                inline.push(depth + 1);
            }
            i = j;
            continue;
        }
        let dollar = i > 0 && b[i - 1] == b'$';
        let crate_boundary = i == 0 || !(is_ident(b[i - 1]) || b[i - 1] == b':') || dollar;
        if crate_boundary && b[i..].starts_with(b"crate::") {
            out.push((path_at(b, i + 7), 0));
            i += 7;
            continue;
        }
        if boundary && b[i..].starts_with(b"super::") {
            // `super` from inside an inline module of this file is this
            // file's module; from the file itself, its parent.
            let mut base = me.clone();
            if inline.is_empty() {
                base.pop();
            }
            let mut rest = path_at(b, i + 7);
            let mut j = i + 7;
            // super::super::..
            while rest.first().is_some_and(|s| s == "super") {
                base.pop();
                rest.remove(0);
                j += 7;
            }
            base.extend(rest);
            out.push((base, 0));
            i = j;
            continue;
        }
        if boundary && b[i..].starts_with(b"use ") && inline.is_empty() {
            let segs = path_at(b, i + 4);
            if let Some(first) = segs.first() {
                if !["crate", "super", "self", "std", "core", "alloc"].contains(&first.as_str()) {
                    // Possibly a child module (`use classic::interpolate`
                    // in a directory's mod.rs): kept only if it names one.
                    let mut p = me.clone();
                    p.extend(segs);
                    out.push((p, me.len() + 1));
                }
            }
            i += 4;
            continue;
        }
        i += 1;
    }
    out
}

/// The crate root's re-exports: item name to the module that defines it
/// (`pub use curve::{SphereBSpline, ..}` in `lib.rs`).
fn root_reexports(lib: &str) -> BTreeMap<String, String> {
    let code = code_only(lib);
    let mut map = BTreeMap::new();
    for stmt in code.split(';') {
        let s = stmt.trim();
        let Some(rest) = s.strip_prefix("pub use ") else {
            continue;
        };
        let Some((module, items)) = rest.split_once("::") else {
            continue;
        };
        let items = items.trim().trim_start_matches('{').trim_end_matches('}');
        for item in items.split(',') {
            let name = item.trim().rsplit("::").next().unwrap_or("").trim();
            if !name.is_empty() {
                map.insert(name.to_string(), module.trim().to_string());
            }
        }
    }
    map
}

/// The longest prefix of `path` that is a module, or `None`.
fn resolve(path: &[String], modules: &BTreeSet<ModPath>) -> Option<ModPath> {
    (1..=path.len())
        .rev()
        .map(|l| path[..l].to_vec())
        .find(|p| modules.contains(p))
}

/// The strongly connected components of more than one node (Tarjan).
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct Tarjan<'g> {
        graph: &'g BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'g str, usize>,
        low: BTreeMap<&'g str, usize>,
        stack: Vec<&'g str>,
        on_stack: BTreeSet<&'g str>,
        next: usize,
        found: Vec<Vec<String>>,
    }
    impl<'g> Tarjan<'g> {
        fn visit(&mut self, v: &'g str) {
            self.index.insert(v, self.next);
            self.low.insert(v, self.next);
            self.next += 1;
            self.stack.push(v);
            self.on_stack.insert(v);
            let graph = self.graph;
            for w in graph.get(v).into_iter().flatten() {
                let w = w.as_str();
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let lw = self.low[w];
                    let lv = self.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(lw);
                } else if self.on_stack.contains(w) {
                    let iw = self.index[w];
                    let lv = self.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(iw);
                }
            }
            if self.low[v] == self.index[v] {
                let mut scc = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on_stack.remove(w);
                    scc.push(w.to_string());
                    if w == v {
                        break;
                    }
                }
                if scc.len() > 1 {
                    scc.sort();
                    self.found.push(scc);
                }
            }
        }
    }
    let mut t = Tarjan {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        next: 0,
        found: Vec::new(),
    };
    for v in graph.keys() {
        if !t.index.contains_key(v.as_str()) {
            t.visit(v);
        }
    }
    t.found.sort();
    t.found
}

/// One edge of a cycle, with the file and path that make it.
fn describe(
    scc: &[String],
    graph: &BTreeMap<String, BTreeSet<String>>,
    why: &BTreeMap<(String, String), String>,
) -> String {
    let mut lines = vec![format!("  circle: {}", scc.join(", "))];
    for a in scc {
        for b in graph.get(a).into_iter().flatten() {
            if scc.contains(b) {
                lines.push(format!("    {a} -> {b} ({})", why[&(a.clone(), b.clone())]));
            }
        }
    }
    lines.join("\n")
}

/// The import graphs of the crate under `src`: the top-level one and one
/// per directory module, each with the reason for every edge.
#[allow(clippy::type_complexity)]
fn graphs(
    src: &Path,
) -> BTreeMap<
    String,
    (
        BTreeMap<String, BTreeSet<String>>,
        BTreeMap<(String, String), String>,
    ),
> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let modules: BTreeSet<ModPath> = files.iter().filter_map(|f| module_of(src, f)).collect();
    let lib = std::fs::read_to_string(src.join("lib.rs")).expect("src/lib.rs");
    let reexports = root_reexports(&lib);
    let mut out: BTreeMap<String, (BTreeMap<_, BTreeSet<_>>, BTreeMap<_, _>)> = BTreeMap::new();
    for file in &files {
        let Some(me) = module_of(src, file) else {
            continue;
        };
        let text = std::fs::read_to_string(file).expect("source file");
        let code = code_only(&text);
        let shown = file
            .strip_prefix(src.parent().unwrap_or(src))
            .unwrap_or(file);
        for (mut path, shortest) in referenced_paths(&code, &me) {
            if path.len() == 1 || resolve(&path[..1], &modules).is_none() {
                // `crate::Item`: through the root's re-exports.
                if let Some(m) = path.first().and_then(|p| reexports.get(p)) {
                    path = vec![m.clone()];
                }
            }
            let Some(target) = resolve(&path, &modules).filter(|t| t.len() >= shortest) else {
                continue;
            };
            if target == me {
                continue;
            }
            let reason = format!("{}: {}", shown.display(), path.join("::"));
            // Top level: the first segments.
            let (a, b) = (me[0].clone(), target[0].clone());
            if a != b {
                let (g, why) = out.entry(String::new()).or_default();
                g.entry(a.clone()).or_default().insert(b.clone());
                why.entry((a, b)).or_insert(reason.clone());
            } else if me.len() > 1 || target.len() > 1 {
                // Inside one directory module: files against each other.
                let (a, b) = (me.join("::"), target.join("::"));
                let dir = me[0].clone();
                let (g, why) = out.entry(dir).or_default();
                g.entry(a.clone()).or_default().insert(b.clone());
                why.entry((a, b)).or_insert(reason);
            }
        }
    }
    out
}

/// The circles still in the code, each the sorted members of one strongly
/// connected set, and why they are still there; the test fails on any other
/// circle, and on a listed one that is gone (so the list stays true). One is
/// left: `src/gpu/`'s files `use super::*` the types that `gpu/mod.rs`
/// declares while it re-exports theirs.
const KNOWN_CIRCLES: &[(&str, &[&str])] = &[(
    "gpu",
    &[
        "gpu",
        "gpu::device",
        "gpu::kernels",
        "gpu::layout",
        "gpu::prepare",
    ],
)];

#[test]
fn no_module_imports_one_that_imports_it_back() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut report = Vec::new();
    let mut known_seen = Vec::new();
    for (scope, (graph, why)) in graphs(&src) {
        for scc in cycles(&graph) {
            let mut members: Vec<&str> = scc.iter().map(String::as_str).collect();
            members.sort_unstable();
            if let Some(k) = KNOWN_CIRCLES
                .iter()
                .position(|(s, m)| *s == scope && *m == members.as_slice())
            {
                println!("known circle inside src/{scope}/: {members:?}");
                known_seen.push(k);
                continue;
            }
            let scope = if scope.is_empty() {
                "between top-level modules".to_string()
            } else {
                format!("inside src/{scope}/")
            };
            report.push(format!("{scope}:\n{}", describe(&scc, &graph, &why)));
        }
    }
    assert!(
        report.is_empty(),
        "import circles in src/:\n{}",
        report.join("\n")
    );
    for (k, (scope, members)) in KNOWN_CIRCLES.iter().enumerate() {
        assert!(
            known_seen.contains(&k),
            "the known circle inside src/{scope}/ {members:?} is gone: remove it from KNOWN_CIRCLES"
        );
    }
}

/// The reader itself, on a crate written for it: it must find the circles
/// there (else the test above would pass by seeing nothing).
#[test]
fn the_graph_reader_finds_circles_it_is_shown() {
    let dir = std::env::temp_dir().join(format!("sphspline-arch-{}", std::process::id()));
    let src = dir.join("src");
    std::fs::create_dir_all(src.join("d")).expect("temp dir");
    let files: [(&str, &str); 8] = [
        ("lib.rs", "mod a; mod b; mod c; mod d; mod e;\npub use c::Thing;\n"),
        // a -> b -> c -> a, through a re-export and a `$crate` macro path.
        ("a.rs", "use crate::b::f;\n// crate::e::ignored in a comment\n"),
        ("b.rs", "pub fn f() { $crate::c::g(); let s = \"crate::e\"; }\n"),
        ("c.rs", "pub struct Thing;\nfn g() { crate::a::h(); }\n#[cfg(test)]\nmod tests { use super::*; }\n"),
        // Inside d/: mod.rs -> x -> mod.rs; y only imports.
        ("d/mod.rs", "mod x; mod y;\npub use x::X;\npub struct Shared;\n"),
        ("d/x.rs", "use super::Shared;\npub struct X;\n"),
        ("d/y.rs", "use super::x::X;\nuse crate::Thing;\n"),
        // e imports c (no circle: c does not import e).
        ("e.rs", "use crate::Thing;\n"),
    ];
    for (name, text) in files {
        std::fs::write(src.join(name), text).expect("temp file");
    }
    let g = graphs(&src);
    let top = &g[""].0;
    assert_eq!(cycles(top), vec![vec!["a", "b", "c"]], "{top:?}");
    assert!(top["e"].contains("c") && top["d"].contains("c"), "{top:?}");
    let inner = &g["d"].0;
    assert_eq!(cycles(inner), vec![vec!["d", "d::x"]], "{inner:?}");
    assert!(inner["d::y"].contains("d::x"), "{inner:?}");
    std::fs::remove_dir_all(&dir).ok();
}
