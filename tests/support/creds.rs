//! The demo credentials the server writes into its data dir (`demo-credentials.json`), and the
//! tokens in them.

use std::path::Path;

use tillway::runtime::seed::Credentials;

/// The credentials file at `path` (an error: the server wrote none there).
pub fn read(path: &Path) -> std::io::Result<Credentials> {
    let text = std::fs::read_to_string(path)?;
    Ok(serde_json::from_str(&text).expect("credentials JSON"))
}

/// Trolley `n`'s scanner token.
pub fn scanner(creds: &Credentials, n: i64) -> String {
    creds
        .scanners
        .get(&n.to_string())
        .unwrap_or_else(|| panic!("scanner token of trolley {n} in the credentials"))
        .clone()
}

/// Trolley `n`'s onboard-computer token.
pub fn trolley(creds: &Credentials, n: i64) -> String {
    creds
        .trolleys
        .get(&n.to_string())
        .unwrap_or_else(|| panic!("trolley token of trolley {n} in the credentials"))
        .clone()
}
