//! Health, readiness, metrics, errors of the router itself, durability settings, shutdown.

use serde_json::json;

use crate::support::{Engine, TestApp, on_both};

on_both!(
    health_and_ready_answer,
    metrics_are_prometheus_text,
    unknown_route_is_problem_json_404,
    wrong_method_is_problem_json_405,
    restart_keeps_devices_and_trolleys,
);

async fn health_and_ready_answer(app: TestApp) {
    let r = app.call("GET", "/api/v1/health", None, None).await;
    assert_eq!(r.status, 200);
    assert_eq!(r.body["status"], "ok");
    let r = app.call("GET", "/api/v1/ready", None, None).await;
    assert_eq!(r.status, 200);
    let want = match app.db.engine {
        Engine::Sqlite => "sqlite",
        Engine::Postgres => "postgres",
    };
    assert_eq!(r.body["database"], want);
}

async fn metrics_are_prometheus_text(app: TestApp) {
    let token = app.admin();
    let _ = app.get("/api/v1/codes/4006381333931", &token).await;
    let r = app.call("GET", "/metrics", None, None).await;
    assert_eq!(r.status, 200);
    assert!(
        r.content_type.starts_with("text/plain"),
        "{}",
        r.content_type
    );
    assert!(
        r.text
            .contains("http_requests_total{method=\"GET\",route=\"/api/v1/codes/{code}\""),
        "{}",
        r.text
    );
    assert!(r.text.contains("http_request_duration_seconds_bucket"));
    assert!(r.text.contains("db_pool_max_connections 8"));
    assert!(r.text.contains("# TYPE tillway_scans_total counter"));
}

async fn unknown_route_is_problem_json_404(app: TestApp) {
    let r = app.call("GET", "/api/v1/nothing-here", None, None).await;
    assert_eq!(r.status, 404);
    let r = app.call("GET", "/index.html", None, None).await;
    assert_eq!(r.status, 200, "the static placeholder page is served");
}

async fn wrong_method_is_problem_json_405(app: TestApp) {
    let r = app.call("PATCH", "/api/v1/health", None, None).await;
    assert_eq!(r.status, 405);
    assert_eq!(r.body["title"], "Method Not Allowed");
}

async fn restart_keeps_devices_and_trolleys(app: TestApp) {
    let admin = app.admin();
    let r = app
        .post("/api/v1/trolleys", &admin, json!({"number": 77}))
        .await;
    assert_eq!(r.status, 201);
    let r = app
        .post(
            "/api/v1/devices",
            &admin,
            json!({"role": "scanner", "trolley": 77}),
        )
        .await;
    assert_eq!(r.status, 201);
    let scanner77 = r.body["token"].as_str().unwrap().to_owned();
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    // The demo is not seeded twice; the old tokens still work.
    assert!(app.creds.is_some());
    let r = app.get("/api/v1/trolleys/77/bill", &scanner77).await;
    assert_ne!(r.status, 401, "{}", r.text);
    let r = app
        .post("/api/v1/trolleys", &admin, json!({"number": 77}))
        .await;
    assert_eq!(r.status, 409);
}

#[tokio::test]
async fn sqlite_is_wal_with_full_sync() {
    let app = TestApp::spawn(Engine::Sqlite).await.unwrap();
    let (mode, sync) = app.state.db.sqlite_durability().await.unwrap().unwrap();
    assert_eq!(mode.to_lowercase(), "wal");
    assert_eq!(sync, 2, "PRAGMA synchronous: 2 is FULL");
}

#[tokio::test]
async fn demo_off_seeds_nothing() {
    let app = TestApp::spawn_with(Engine::Sqlite, &[("TILLWAY_DEMO", "0")])
        .await
        .unwrap();
    assert!(app.creds.is_none());
    assert!(app.state.devices.trolley_numbers().is_empty());
    assert!(app.state.catalogue.is_empty());
}

#[tokio::test]
async fn credentials_file_has_the_documented_shape() {
    let app = TestApp::spawn(Engine::Sqlite).await.unwrap();
    let path = app.db.data_dir.path().join("demo-credentials.json");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert_eq!(v["base_url"], format!("http://{}", app.addr));
    for key in ["admin", "cashier"] {
        assert!(v[key].as_str().unwrap().starts_with("tw_"));
    }
    for group in ["scanners", "trolleys"] {
        let m = v[group].as_object().unwrap();
        assert_eq!(m.len(), 20);
        assert!(m.contains_key("1") && m.contains_key("20"));
    }
}

#[tokio::test]
async fn shutdown_completes_while_idle() {
    let app = TestApp::spawn(Engine::Sqlite).await.unwrap();
    let r = app.call("GET", "/api/v1/health", None, None).await;
    assert_eq!(r.status, 200);
    let _db = app.stop().await;
}

/// The binary: `tillway serve` prints where it listens and where the credentials are, serves,
/// and exits cleanly on SIGTERM.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_binary_serves_and_stops_on_sigterm() {
    use std::io::{BufRead, BufReader};
    let dir = tempfile::tempdir().unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tillway"))
        .arg("serve")
        .env("TILLWAY_BIND", "127.0.0.1:0")
        .env("TILLWAY_DATA_DIR", dir.path())
        .env_remove("DATABASE_URL")
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("start tillway");
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().expect("a line").unwrap();
    let url = first
        .strip_prefix("tillway is serving the store at ")
        .unwrap_or_else(|| panic!("unexpected first line: {first}"))
        .to_owned();
    let second = lines.next().expect("a second line").unwrap();
    assert!(second.contains("demo-credentials.json"), "{second}");
    assert!(dir.path().join("tillway.db").exists());
    let res = reqwest::get(format!("{url}/api/v1/health")).await.unwrap();
    assert_eq!(res.status(), 200);
    let status = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let exit = tokio::task::spawn_blocking(move || child.wait())
        .await
        .unwrap()
        .unwrap();
    assert!(exit.success(), "exit after SIGTERM: {exit:?}");
}
