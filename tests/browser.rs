//! The dashboard and the display board in a real browser: starts the real server in-process
//! (port 0, the demo store on a fresh SQLite file), then runs `tests/browser/dashboard.mjs`,
//! which drives Debian's `chromium` through `playwright-core` (never a downloaded browser).
//!
//! Without `/usr/bin/chromium` or `tests/browser/node_modules` the test prints a skip notice and
//! passes, unless `TILLWAY_REQUIRE_BROWSER=1` (CI sets it), which makes it fail instead.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use tillway::app::Application;
use tillway::config::Config;
use tokio_util::sync::CancellationToken;

const CHROMIUM: &str = "/usr/bin/chromium";
/// Generous: the script waits for trolleys to drive to a till on a busy 2-core machine.
const SCRIPT_DEADLINE: Duration = Duration::from_secs(300);

fn browser_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/browser")
}

/// Why the browser test cannot run here, if it cannot.
fn missing() -> Option<String> {
    if !Path::new(CHROMIUM).exists() {
        return Some(format!(
            "{CHROMIUM} is missing (apt-get install -y chromium)"
        ));
    }
    if !browser_dir().join("node_modules/playwright-core").is_dir() {
        return Some("tests/browser/node_modules is missing (cd tests/browser && npm ci)".into());
    }
    if std::process::Command::new("node")
        .arg("--version")
        .output()
        .is_err()
    {
        return Some("node is not installed".into());
    }
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_and_board_in_chromium() {
    if let Some(why) = missing() {
        if std::env::var("TILLWAY_REQUIRE_BROWSER").is_ok_and(|v| v == "1") {
            panic!("TILLWAY_REQUIRE_BROWSER=1 but {why}");
        }
        eprintln!("notice: skipping the browser test: {why}");
        return;
    }

    let data = tempfile::tempdir().expect("temp dir");
    let mut env: HashMap<&str, String> = HashMap::new();
    env.insert("TILLWAY_BIND", "127.0.0.1:0".into());
    env.insert(
        "DATABASE_URL",
        format!(
            "sqlite://{}?mode=rwc",
            data.path().join("tillway.db").display()
        ),
    );
    env.insert("TILLWAY_DATA_DIR", data.path().display().to_string());
    env.insert("TILLWAY_SHUTDOWN_GRACE_MS", "2000".into());
    // Quick tills, so the page sees a trolley reach its till within the deadline.
    env.insert("TILLWAY_SIM_SPEED", "4".into());
    // No simulated shoppers or cashier: the script drives its own trolleys and payments.
    env.insert("TILLWAY_SIM_SHOPPERS", "0".into());
    env.insert("TILLWAY_SIM_CASHIER", "0".into());
    let cfg = Config::from_lookup(|k| env.get(k).cloned()).expect("test config");
    let creds = cfg.credentials_path();
    let app = tokio::time::timeout(Duration::from_secs(60), Application::build(cfg))
        .await
        .expect("build within 60 s")
        .expect("build");
    let base = format!("http://{}", app.local_addr());
    let stop = CancellationToken::new();
    let server = tokio::spawn(app.run_until(stop.clone().cancelled_owned()));

    let shots = browser_dir().join("screenshots");
    std::fs::create_dir_all(&shots).expect("screenshot dir");
    let run = tokio::process::Command::new("node")
        .arg(browser_dir().join("dashboard.mjs"))
        .arg(&base)
        .arg(&creds)
        .arg(&shots)
        .current_dir(browser_dir())
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(SCRIPT_DEADLINE, run)
        .await
        .unwrap_or_else(|_| panic!("the browser script did not finish within {SCRIPT_DEADLINE:?}"))
        .expect("run node");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stdout}");
    stop.cancel();
    let _ = tokio::time::timeout(Duration::from_secs(20), server).await;
    assert!(
        out.status.success(),
        "the browser script failed ({}):\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        out.status
    );
}
