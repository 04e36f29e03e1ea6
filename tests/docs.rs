//! The documentation keeps up with the code.
//!
//! * The settings table of `docs/configuration.md` names exactly the environment variables the
//!   server reads: every key [`Config::from_lookup`] asks for, plus the few read outside it.
//! * Every relative markdown link in `README.md` and `docs/*.md` points at something that exists.

use std::cell::RefCell;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use tillway::config::Config;

/// Settings read straight from the environment, outside `Config`:
/// * `RUST_LOG` and `TILLWAY_LOG_FORMAT`: `src/telemetry.rs` (`telemetry::init`);
/// * `TILLWAY_STATIC_DIR`: `src/http/mod.rs` (`http::static_dir`).
const READ_OUTSIDE_CONFIG: [&str; 3] = ["RUST_LOG", "TILLWAY_LOG_FORMAT", "TILLWAY_STATIC_DIR"];

/// Values tried for each key, to find keys `Config` reads only when another one is set (a
/// switch like `TILLWAY_DEMO=0`, a URL, `none`). Invalid ones only end a pass early.
const PROBES: [&str; 6] = ["0", "1", "none", "off", "postgres://u@localhost/db", "{}"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A settings reader: it asks `get` for the keys it wants (`Config::from_lookup`, or a test's).
type Reader<'a> = &'a dyn Fn(&dyn Fn(&str) -> Option<String>);

/// The keys one pass of `read` asks for, with `set` answered and every other key absent.
fn keys_read(read: Reader<'_>, set: Option<(&str, &str)>) -> BTreeSet<String> {
    let asked = RefCell::new(BTreeSet::new());
    read(&|key| {
        asked.borrow_mut().insert(key.to_owned());
        set.filter(|(k, _)| *k == key).map(|(_, v)| v.to_owned())
    });
    asked.into_inner()
}

/// Every key `read` asks for on some path: the keys of the all-absent pass, then, until nothing
/// new turns up, the keys asked with any one known key set to any probe value. (A key read only
/// when two others are set at once, or behind a value no probe has, would still be missed;
/// `src/config.rs` has neither today: every pass that succeeds reads every key.)
fn keys_on_any_path(read: Reader<'_>) -> BTreeSet<String> {
    let mut keys = keys_read(read, None);
    let mut tried = BTreeSet::new();
    loop {
        let fresh: Vec<String> = keys.difference(&tried).cloned().collect();
        if fresh.is_empty() {
            return keys;
        }
        for key in fresh {
            for probe in PROBES {
                keys.extend(keys_read(read, Some((&key, probe))));
            }
            tried.insert(key);
        }
    }
}

/// Every key `Config` reads on some path.
fn config_keys() -> BTreeSet<String> {
    assert!(
        Config::from_lookup(|_| None).is_ok(),
        "with every key absent, Config must take its defaults"
    );
    // Ok with the defaults, or an error for a probe the key refuses: either way, what was asked.
    keys_on_any_path(&|get| {
        let _ = Config::from_lookup(get);
    })
}

/// The variable names in the first column of the settings table: rows starting "| `".
fn documented_keys(doc: &str) -> BTreeSet<String> {
    doc.lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|rest| rest.split_once('`').map(|(name, _)| name.to_owned()))
        .collect()
}

#[test]
fn the_settings_table_names_every_setting_and_nothing_else() {
    let mut read_by_server = config_keys();
    read_by_server.extend(READ_OUTSIDE_CONFIG.map(String::from));
    let path = root().join("docs/configuration.md");
    let documented = documented_keys(&read(&path));
    let missing: Vec<_> = read_by_server.difference(&documented).collect();
    let unknown: Vec<_> = documented.difference(&read_by_server).collect();
    assert!(
        missing.is_empty() && unknown.is_empty(),
        "{} is out of step with the server's settings:\n  \
         read by the server but missing from the table: {missing:?}\n  \
         in the table but read by nothing: {unknown:?}",
        path.display()
    );
}

/// The markdown files the links of which are checked.
fn pages() -> Vec<PathBuf> {
    let mut out = vec![root().join("README.md")];
    let docs = root().join("docs");
    for entry in std::fs::read_dir(&docs).unwrap_or_else(|e| panic!("{}: {e}", docs.display())) {
        let path = entry.expect("a directory entry").path();
        if path.extension().is_some_and(|e| e == "md") {
            out.push(path);
        }
    }
    out.sort();
    out
}

/// The targets of the `](target)` links in `text`, outside fenced code blocks: (line, target).
fn link_targets(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut fenced = false;
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            rest = &rest[at + 2..];
            let Some(end) = rest.find(')') else { break };
            // `(path "title")`: the path is the first word.
            let target = rest[..end].split_whitespace().next().unwrap_or("");
            out.push((i + 1, target.to_owned()));
            rest = &rest[end..];
        }
    }
    out
}

#[test]
fn relative_links_point_at_files_that_exist() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for page in pages() {
        let dir = page.parent().expect("a page is in a folder");
        for (line, target) in link_targets(&read(&page)) {
            let external = ["http://", "https://", "mailto:"]
                .iter()
                .any(|s| target.starts_with(s));
            let path = target.split('#').next().unwrap_or("");
            if external || path.is_empty() {
                continue;
            }
            checked += 1;
            if !dir.join(path).exists() {
                broken.push(format!("{}:{line}: {target}", page.display()));
            }
        }
    }
    assert!(
        checked > 0,
        "no relative links found: is the parser broken?"
    );
    assert!(
        broken.is_empty(),
        "links to nothing:\n  {}",
        broken.join("\n  ")
    );
}

#[test]
fn the_link_parser_finds_links_and_skips_code() {
    let text = "See [a](docs/a.md) and ![b](b.png \"B\").\n```\n[c](nope.md)\n```\n[d](#top)";
    let found: Vec<String> = link_targets(text).into_iter().map(|(_, t)| t).collect();
    assert_eq!(found, ["docs/a.md", "b.png", "#top"]);
}

#[test]
fn the_table_parser_takes_the_first_column_of_setting_rows() {
    let table = "| `A_KEY` | `1` | x |\n| --- | --- | --- |\n| `B` | y | z |\n| not | a | key |";
    let keys: Vec<String> = documented_keys(table).into_iter().collect();
    assert_eq!(keys, ["A_KEY", "B"]);
}

#[test]
fn keys_read_only_behind_a_switch_are_found() {
    // B only when A is 0, C only when A is set at all, D never.
    let read = |get: &dyn Fn(&str) -> Option<String>| {
        let a = get("A");
        if a.as_deref() == Some("0") {
            get("B");
        }
        if a.is_some() {
            get("C");
        }
        if a.as_deref() == Some("never") {
            get("D");
        }
    };
    let keys: Vec<String> = keys_on_any_path(&read).into_iter().collect();
    assert_eq!(keys, ["A", "B", "C"]);
}
