//! The project's public scenario files: `tests/scenarios/*.json`, without `expected.json`.

use std::path::PathBuf;

/// The folder of the scenario files and their `expected.json`.
pub fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios")
}

/// `(file name, text)` of every scenario file, by file name. Panics when the folder or a file
/// cannot be read: they are part of the repository.
pub fn files() -> Vec<(String, String)> {
    let dir = dir();
    let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut out: Vec<(String, String)> = entries
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .filter(|p| p.file_name().is_some_and(|n| n != "expected.json"))
        .map(|p| {
            let text =
                std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            let name = p
                .file_name()
                .expect("a file name")
                .to_string_lossy()
                .into_owned();
            (name, text)
        })
        .collect();
    out.sort();
    out
}
