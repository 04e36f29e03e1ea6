//! The dashboard and the display board in real browsers: each test starts the real server
//! in-process (port 0, the demo store on a fresh SQLite file), then runs
//! `tests/browser/dashboard.mjs`, which drives Debian's `chromium` (DevTools protocol) or
//! `firefox-esr` (WebDriver BiDi) through `puppeteer-core`, never a downloaded browser. The
//! script is the same for both: desktop, board, restart and tablet checks.
//!
//! A test whose browser, `node` or `tests/browser/node_modules` is missing prints a skip notice
//! and passes, unless `TILLWAY_REQUIRE_BROWSER=1` (CI sets it), which makes it fail instead.
//! The two tests take turns (a lock): two browsers and two servers at once on a busy 2-core
//! machine would only make both slower and flakier.

mod support;

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio_util::sync::CancellationToken;

use support::app::{Running, settings};
use support::{Engine, TestDb};

/// A browser the script can drive: its name on the script's command line, its executable and
/// the Debian package that installs it.
struct Browser {
    name: &'static str,
    path: &'static str,
    package: &'static str,
}

const CHROMIUM: Browser = Browser {
    name: "chromium",
    path: "/usr/bin/chromium",
    package: "chromium",
};
const FIREFOX: Browser = Browser {
    name: "firefox",
    path: "/usr/bin/firefox-esr",
    package: "firefox-esr",
};

/// One browser test at a time (see the module doc).
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
/// Generous: the script waits for trolleys to drive to a till on a busy 2-core machine.
const SCRIPT_DEADLINE: Duration = Duration::from_secs(420);

fn browser_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/browser")
}

/// Why the browser test cannot run here, if it cannot.
fn missing(browser: &Browser) -> Option<String> {
    if !Path::new(browser.path).exists() {
        return Some(format!(
            "{} is missing (apt-get install -y {})",
            browser.path, browser.package
        ));
    }
    if !browser_dir().join("node_modules/puppeteer-core").is_dir() {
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
    run(&CHROMIUM).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_and_board_in_firefox() {
    run(&FIREFOX).await;
}

/// Runs the script in `browser` against a fresh server, answering its restart requests.
async fn run(browser: &Browser) {
    if let Some(why) = missing(browser) {
        if std::env::var("TILLWAY_REQUIRE_BROWSER").is_ok_and(|v| v == "1") {
            panic!("TILLWAY_REQUIRE_BROWSER=1 but {why}");
        }
        eprintln!("notice: skipping the {} test: {why}", browser.name);
        return;
    }
    let _turn = ONE_AT_A_TIME.lock().await;

    let db = TestDb::fresh(Engine::Sqlite)
        .await
        .expect("sqlite always runs");
    let mut server = Server::start("127.0.0.1:0", &db).await;
    let addr = server.addr;
    let base = format!("http://{addr}");
    let shots = browser_dir().join("screenshots");
    std::fs::create_dir_all(&shots).expect("screenshot dir");
    let mut child = tokio::process::Command::new("node")
        .arg(browser_dir().join("dashboard.mjs"))
        .arg(&base)
        .arg(&server.creds)
        .arg(&shots)
        .arg(browser.name)
        .current_dir(browser_dir())
        .env("TILLWAY_BROWSER_HARNESS", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .expect("run node");
    let mut stdin = child.stdin.take().expect("stdin");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    let mut stderr = child.stderr.take().expect("stderr");
    let errors = tokio::spawn(async move {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text).await;
        text
    });
    let deadline = tokio::time::Instant::now() + SCRIPT_DEADLINE;
    let mut stdout = String::new();
    loop {
        let line = tokio::time::timeout_at(deadline, lines.next_line())
            .await
            .unwrap_or_else(|_| {
                panic!(
                    "the {} script did not finish within {SCRIPT_DEADLINE:?}:\n{stdout}",
                    browser.name
                )
            })
            .expect("read the script's output");
        let Some(line) = line else { break };
        eprintln!("{line}");
        stdout.push_str(&line);
        stdout.push('\n');
        // A restart in two steps, so the script sees both pages offline while the server is
        // down: STOP → the server stops → "stopped"; START → it starts on the same port.
        let answer = match line.trim() {
            "STOP" => {
                server.stop().await;
                Some("stopped\n")
            }
            "START" => {
                server = Server::start(&addr.to_string(), &db).await;
                Some("started\n")
            }
            _ => None,
        };
        if let Some(answer) = answer {
            stdin
                .write_all(answer.as_bytes())
                .await
                .expect("answer the script");
            stdin.flush().await.expect("flush");
        }
    }
    let status = tokio::time::timeout_at(deadline, child.wait())
        .await
        .expect("the script exits")
        .expect("wait for node");
    let stderr = errors.await.unwrap_or_default();
    server.stop().await;
    assert!(
        status.success(),
        "the {} script failed ({status}):\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        browser.name
    );
}

/// The server under test, on a data dir that outlives it (so it can be restarted).
struct Server {
    addr: SocketAddr,
    creds: PathBuf,
    stop: CancellationToken,
    done: Option<tokio::task::JoinHandle<anyhow::Result<()>>>,
}

impl Server {
    async fn start(bind: &str, db: &TestDb) -> Self {
        let env = settings(
            db,
            &[
                ("TILLWAY_BIND", bind),
                // Quick trips, so the page sees a trolley reach its till within the deadline.
                ("TILLWAY_SIM_SPEED", "4"),
                // The page takes the payments: no simulated cashier or shoppers in the way.
                ("TILLWAY_SIM_CASHIER", "0"),
                ("TILLWAY_SIM_SHOPPERS", "0"),
                // Trolleys 12 and 4 wait at their tills for the rest of the script: the server
                // raises `bill_long` for them, which the tablet's freshly opened dashboard must
                // show.
                ("TILLWAY_BILL_LONG_MS", "3000"),
            ],
        );
        let run = Running::start(&env).await;
        Self {
            addr: run.addr,
            creds: run.creds_path,
            stop: run.stop,
            done: Some(run.done),
        }
    }

    /// Stops the server and waits for its shutdown (again: nothing).
    async fn stop(&mut self) {
        self.stop.cancel();
        if let Some(done) = self.done.take() {
            let _ = tokio::time::timeout(Duration::from_secs(20), done).await;
        }
    }
}
