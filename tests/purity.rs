//! The layers hold: the pure core (`domain`, `geometry`, `planner`, `svg`, and `device` but
//! for its IO edge) imports no IO framework, no module imports from a layer above it, and no
//! two source files import each other, directly or round a longer loop.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const FORBIDDEN: [&str; 6] = ["tokio", "sqlx", "axum", "std::fs", "std::net", "reqwest"];

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("source directory") {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs")
            // A `tests.rs` is a `#[cfg(test)] mod tests;` of its parent: test code, not code.
            && path.file_name().is_some_and(|n| n != "tests.rs")
        {
            out.push(path);
        }
    }
}

#[test]
fn pure_modules_import_no_io() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    for module in ["domain", "geometry", "planner", "svg", "device"] {
        rust_files(&src.join(module), &mut files);
    }
    // The one IO edge inside a pure module: the trolley simulator's socket and clock. Its
    // body, link, protocol and driver stay pure, and this file only carries out what they say.
    let io_edges = [src.join("device/mod.rs")];
    files.retain(|f| !io_edges.contains(f));
    assert!(!files.is_empty());
    let mut offences = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).expect("readable source");
        // Test modules may read the shared scenario files; only the code above them counts.
        let code = text.split("#[cfg(test)]").next().unwrap_or_default();
        for (n, line) in code.lines().enumerate() {
            let line = line.trim_start();
            if line.starts_with("//") {
                continue;
            }
            for word in FORBIDDEN {
                if line.contains(&format!("{word}::")) || line.contains(&format!("use {word}")) {
                    offences.push(format!("{}:{}: {line}", file.display(), n + 1));
                }
            }
        }
    }
    assert!(
        offences.is_empty(),
        "IO in the pure core:\n{}",
        offences.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// Layers and cycles, from the `use` lines and `crate::…` paths of every source file.

/// What each top-level module may import (besides itself). Lower layers first; `app`, `lib`
/// and `main` tie everything together and are not listed. The order, bottom up:
/// geometry, telemetry, device → domain → planner → svg → simulate | db → runtime → config →
/// state → http (which holds the HTTP error, `http/error.rs`).
const LAYERS: [(&str, &[&str]); 12] = [
    ("geometry", &[]),
    // A client of the server like any trolley: it knows the server by its messages only.
    ("device", &[]),
    ("telemetry", &[]),
    ("domain", &["geometry"]),
    ("planner", &["geometry"]),
    ("svg", &["geometry", "planner"]),
    ("simulate", &["geometry", "planner", "svg"]),
    ("db", &["domain", "geometry", "telemetry"]),
    (
        "runtime",
        &["db", "domain", "geometry", "planner", "svg", "telemetry"],
    ),
    ("config", &["domain", "geometry", "runtime", "telemetry"]),
    ("state", &["config", "db", "runtime", "telemetry"]),
    (
        "http",
        &[
            "config",
            "db",
            "domain",
            "geometry",
            "planner",
            "runtime",
            "simulate",
            "state",
            "svg",
            "telemetry",
        ],
    ),
];

/// A source file's module path: `src/runtime/fleet/mod.rs` → `["runtime", "fleet"]`.
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The code of a file without its tests and comments (doc links are not imports).
fn code_of(text: &str) -> String {
    let code = text.split("#[cfg(test)]").next().unwrap_or_default();
    code.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// `a::{b, c::{d, e}}` → `a::b`, `a::c::d`, `a::c::e` (whitespace already removed).
fn expand(path: &str) -> Vec<String> {
    let Some(open) = path.find('{') else {
        return vec![path.to_string()];
    };
    let (prefix, inner) = (&path[..open], &path[open + 1..path.len() - 1]);
    let (mut parts, mut depth, mut current) = (Vec::new(), 0, String::new());
    for ch in inner.chars() {
        match ch {
            '{' => depth += 1,
            '}' => depth -= 1,
            _ => {}
        }
        if ch == ',' && depth == 0 {
            parts.push(std::mem::take(&mut current));
        } else {
            current.push(ch);
        }
    }
    parts.push(current);
    parts
        .iter()
        .filter(|p| !p.is_empty())
        .flat_map(|p| expand(&format!("{prefix}{p}")))
        .collect()
}

/// Every path this file's code names: the expanded `use` trees (but not a module file's
/// `pub use` re-exports, which are its face, not its needs) and inline `crate::`/`super::`
/// paths.
fn named_paths(code: &str, is_module_file: bool) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(at) = rest.find("use ") {
        let before = &rest[..at];
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let head = before[line_start..].trim();
        let end = rest[at..].find(';').map_or(rest.len(), |i| at + i);
        let is_statement = head.is_empty() || head.starts_with("pub");
        if is_statement && !(is_module_file && head.starts_with("pub")) {
            let tree: String = rest[at + 4..end]
                .chars()
                .filter(|c| !c.is_whitespace())
                .collect();
            out.extend(expand(&tree));
        }
        rest = &rest[end.min(rest.len())..];
        if rest.is_empty() {
            break;
        }
        rest = &rest[1..];
    }
    for prefix in ["crate::", "super::"] {
        let mut from = 0;
        while let Some(i) = code[from..].find(prefix) {
            let start = from + i;
            let preceded = code[..start]
                .chars()
                .next_back()
                .is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':');
            let len = code[start..]
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(code.len() - start);
            if !preceded {
                out.push(code[start..start + len].trim_end_matches(':').to_string());
            }
            from = start + len.max(1);
        }
    }
    out
}

/// The file a path leads to: the longest prefix of it that is a module with a file.
fn resolve(
    path: &str,
    here: &[String],
    is_module_file: bool,
    files: &BTreeMap<Vec<String>, PathBuf>,
) -> Option<PathBuf> {
    let segs: Vec<&str> = path.split("::").collect();
    // The module that `self` means: a file's own; `super` is one up from there.
    let mut base: Vec<String> = here.to_vec();
    let mut rest: &[&str] = &segs;
    match segs.first() {
        Some(&"crate") => {
            base.clear();
            rest = &segs[1..];
        }
        Some(&"self") => rest = &segs[1..],
        Some(&"super") => {
            while rest.first() == Some(&"super") {
                base.pop();
                rest = &rest[1..];
            }
        }
        Some(first) => {
            // A bare path: a child module of this file's module, or an outside crate.
            let parent: Vec<String> = if is_module_file {
                here.to_vec()
            } else {
                here[..here.len().saturating_sub(1)].to_vec()
            };
            let mut child = parent.clone();
            child.push(first.to_string());
            if !files.contains_key(&child) {
                return None;
            }
            base = parent;
        }
        None => return None,
    }
    let mut full = base;
    full.extend(rest.iter().map(|s| s.to_string()));
    (1..=full.len())
        .rev()
        .find_map(|n| files.get(&full[..n]).cloned())
}

/// The import graph of `src/`, file to files.
fn import_graph() -> (PathBuf, BTreeMap<PathBuf, BTreeSet<PathBuf>>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut paths = Vec::new();
    rust_files(&src, &mut paths);
    let files: BTreeMap<Vec<String>, PathBuf> = paths
        .iter()
        .map(|p| (module_of(&src, p), p.clone()))
        .collect();
    let mut graph = BTreeMap::new();
    for (module, file) in &files {
        let is_module_file = file
            .file_name()
            .is_some_and(|n| n == "mod.rs" || n == "lib.rs" || n == "main.rs");
        let text = std::fs::read_to_string(file).expect("readable source");
        let code = code_of(&text);
        let targets: BTreeSet<PathBuf> = named_paths(&code, is_module_file)
            .iter()
            .filter_map(|p| resolve(p, module, is_module_file, &files))
            .filter(|t| t != file)
            .collect();
        graph.insert(file.clone(), targets);
    }
    (src, graph)
}

fn top_module(src: &Path, file: &Path) -> String {
    module_of(src, file)
        .first()
        .cloned()
        .unwrap_or_else(|| "lib".into())
}

#[test]
fn no_module_imports_from_a_layer_above_it() {
    let (src, graph) = import_graph();
    let rules: BTreeMap<&str, &[&str]> = LAYERS.into_iter().collect();
    let mut offences = Vec::new();
    for (file, targets) in &graph {
        let from = top_module(&src, file);
        let Some(allowed) = rules.get(from.as_str()) else {
            assert!(
                ["app", "lib", "main"].contains(&from.as_str()),
                "{}: module `{from}` is not in LAYERS; give it its place",
                file.display()
            );
            continue;
        };
        for target in targets {
            let to = top_module(&src, target);
            if to != from && !allowed.contains(&to.as_str()) {
                offences.push(format!(
                    "{} imports {} (`{from}` may import only {allowed:?})",
                    file.display(),
                    target.display()
                ));
            }
        }
    }
    assert!(
        offences.is_empty(),
        "upward imports:\n{}",
        offences.join("\n")
    );
}

#[test]
fn no_two_source_files_import_each_other() {
    let (_, graph) = import_graph();
    // Tarjan's strongly connected components: any with two or more files is a cycle.
    struct Search<'a> {
        graph: &'a BTreeMap<PathBuf, BTreeSet<PathBuf>>,
        index: BTreeMap<&'a PathBuf, usize>,
        low: BTreeMap<&'a PathBuf, usize>,
        stack: Vec<&'a PathBuf>,
        cycles: Vec<Vec<&'a PathBuf>>,
    }
    impl<'a> Search<'a> {
        fn visit(&mut self, v: &'a PathBuf) {
            let i = self.index.len();
            self.index.insert(v, i);
            self.low.insert(v, i);
            self.stack.push(v);
            for w in self.graph.get(v).into_iter().flatten() {
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let lw = self.low[w];
                    let lv = self.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(lw);
                } else if self.stack.contains(&w) {
                    let iw = self.index[w];
                    let lv = self.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(iw);
                }
            }
            if self.low[v] == self.index[v] {
                let mut component = Vec::new();
                while let Some(w) = self.stack.pop() {
                    component.push(w);
                    if w == v {
                        break;
                    }
                }
                if component.len() > 1 {
                    self.cycles.push(component);
                }
            }
        }
    }
    let mut search = Search {
        graph: &graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        cycles: Vec::new(),
    };
    for file in graph.keys() {
        if !search.index.contains_key(file) {
            search.visit(file);
        }
    }
    let described: Vec<String> = search
        .cycles
        .iter()
        .map(|c| {
            let mut names: Vec<String> = c.iter().map(|p| p.display().to_string()).collect();
            names.sort();
            format!("  {}", names.join(" ↔ "))
        })
        .collect();
    assert!(
        described.is_empty(),
        "import cycles:\n{}",
        described.join("\n")
    );
}

#[test]
fn the_import_graph_sees_what_it_must() {
    // The checks above are only as good as the graph: it must see the imports there are.
    let (src, graph) = import_graph();
    let edge = |from: &str, to: &str| graph[&src.join(from)].contains(&src.join(to));
    assert!(
        edge("planner/world.rs", "planner/route.rs"),
        "use super::route::…"
    );
    assert!(
        edge("runtime/fleet/trolley.rs", "runtime/fleet/controller.rs"),
        "use super::controller::Cmd"
    );
    assert!(edge("runtime/live.rs", "db/mod.rs") || edge("runtime/live.rs", "db/trips.rs"));
    assert!(
        edge("svg/chart.rs", "svg/draw.rs"),
        "inline super::draw::rows"
    );
    assert!(
        edge("http/mod.rs", "state.rs"),
        "use crate::state::AppState"
    );
    assert!(
        !edge("runtime/fleet/mod.rs", "runtime/fleet/events.rs"),
        "a re-export is not a need"
    );
    assert_eq!(
        expand("a::{b,c::{d,e},f}"),
        ["a::b", "a::c::d", "a::c::e", "a::f"]
    );
}
