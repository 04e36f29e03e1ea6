//! The real server in this process, on port 0 with a fresh database, and typed calls that
//! validate every response against `api.yaml`.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use serde_json::Value;
use tillway::app::Application;
use tillway::config::Config;
use tillway::runtime::seed::Credentials;
use tokio_util::sync::CancellationToken;

use super::contract::contract;
use super::creds;
use super::db::{Engine, TestDb};
use super::demo::bananas;

/// An answer, already checked against `api.yaml`.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub content_type: String,
    pub body: Value,
    pub text: String,
}

/// The settings a test server starts from: `db` and its data dir, port 0, a quick shutdown and
/// no simulated shoppers or cashier; `extra` on top.
pub fn settings(db: &TestDb, extra: &[(&str, &str)]) -> HashMap<String, String> {
    let mut env: HashMap<String, String> = HashMap::new();
    env.insert("TILLWAY_BIND".into(), "127.0.0.1:0".into());
    env.insert("DATABASE_URL".into(), db.url.clone());
    env.insert(
        "TILLWAY_DATA_DIR".into(),
        db.data_dir.path().display().to_string(),
    );
    env.insert("TILLWAY_SHUTDOWN_GRACE_MS".into(), "2000".into());
    // Deterministic tests: no simulated shoppers or cashier (a test may turn them on).
    env.insert("TILLWAY_SIM_SHOPPERS".into(), "0".into());
    env.insert("TILLWAY_SIM_CASHIER".into(), "0".into());
    for (k, v) in extra {
        env.insert((*k).into(), (*v).into());
    }
    env
}

/// The server built from settings and running in this process until `stop` is cancelled.
pub struct Running {
    pub addr: SocketAddr,
    pub state: tillway::state::AppState,
    /// Where it writes the demo credentials.
    pub creds_path: PathBuf,
    pub stop: CancellationToken,
    pub done: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl Running {
    /// Builds the server from `env` (within 60 s) and runs it on a task.
    pub async fn start(env: &HashMap<String, String>) -> Self {
        let cfg = Config::from_lookup(|k| env.get(k).cloned()).expect("test config");
        let creds_path = cfg.credentials_path();
        let app = tokio::time::timeout(Duration::from_secs(60), Application::build(cfg))
            .await
            .expect("build within 60 s")
            .expect("build");
        let addr = app.local_addr();
        let state = app.state().clone();
        let stop = CancellationToken::new();
        let done = tokio::spawn(app.run_until(stop.clone().cancelled_owned()));
        Self {
            addr,
            state,
            creds_path,
            stop,
            done,
        }
    }
}

/// The real server on port 0 with a fresh database.
pub struct TestApp {
    pub addr: SocketAddr,
    pub http: reqwest::Client,
    pub creds: Option<Credentials>,
    pub db: TestDb,
    pub state: tillway::state::AppState,
    stop: CancellationToken,
    done: Option<tokio::task::JoinHandle<anyhow::Result<()>>>,
}

impl TestApp {
    /// The demo store on `engine` (`None`: PostgreSQL not configured).
    pub async fn spawn(engine: Engine) -> Option<Self> {
        Self::spawn_with(engine, &[]).await
    }

    /// Like [`TestApp::spawn`] with extra settings.
    pub async fn spawn_with(engine: Engine, extra: &[(&str, &str)]) -> Option<Self> {
        let db = TestDb::fresh(engine).await?;
        Some(Self::start_on(db, extra).await)
    }

    /// Starts a server on an existing test database (a restart).
    pub async fn start_on(db: TestDb, extra: &[(&str, &str)]) -> Self {
        if std::env::var_os("RUST_LOG").is_some() {
            let _ = tracing_subscriber::fmt()
                .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
                .with_test_writer()
                .try_init();
        }
        let run = Running::start(&settings(&db, extra)).await;
        let creds = creds::read(&run.creds_path).ok();
        Self {
            addr: run.addr,
            http: reqwest::Client::builder()
                .timeout(Duration::from_secs(15))
                .build()
                .expect("client"),
            creds,
            db,
            state: run.state,
            stop: run.stop,
            done: Some(run.done),
        }
    }

    /// Stops the server and waits for its shutdown; gives back the database for a restart.
    pub async fn stop(mut self) -> TestDb {
        self.stop.cancel();
        if let Some(done) = self.done.take() {
            tokio::time::timeout(Duration::from_secs(20), done)
                .await
                .expect("shutdown within 20 s")
                .expect("server task")
                .expect("clean shutdown");
        }
        // Move the database out without running Drop on it.
        std::mem::replace(
            &mut self.db,
            TestDb {
                url: String::new(),
                engine: Engine::Sqlite,
                data_dir: tempfile::tempdir().expect("temp dir"),
                pg: None,
            },
        )
    }

    /// Cancelling it starts the server's graceful shutdown.
    pub fn stop_handle(&self) -> CancellationToken {
        self.stop.clone()
    }

    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.addr, path)
    }

    pub fn admin(&self) -> String {
        self.creds.as_ref().expect("demo credentials").admin.clone()
    }

    pub fn cashier(&self) -> String {
        self.creds
            .as_ref()
            .expect("demo credentials")
            .cashier
            .clone()
    }

    pub fn scanner(&self, n: i64) -> String {
        creds::scanner(self.creds.as_ref().expect("demo credentials"), n)
    }

    pub fn trolley(&self, n: i64) -> String {
        creds::trolley(self.creds.as_ref().expect("demo credentials"), n)
    }

    /// Sends a request and checks the answer against `api.yaml`.
    pub async fn call(
        &self,
        method: &str,
        path: &str,
        token: Option<&str>,
        body: Option<Value>,
    ) -> Reply {
        let mut req = self
            .http
            .request(method.parse().expect("method"), self.url(path));
        if let Some(t) = token {
            req = req.bearer_auth(t);
        }
        if let Some(b) = &body {
            req = req.json(b);
        }
        let res = req.send().await.expect("request");
        let reply = self.finish(method, path, res).await;
        if let Some(b) = &body
            && (200..300).contains(&reply.status)
        {
            contract().check_request(method, path, b);
        }
        reply
    }

    /// Sends a raw body with a content type and checks the answer against `api.yaml`.
    pub async fn call_raw(
        &self,
        method: &str,
        path: &str,
        token: Option<&str>,
        content_type: &str,
        body: Vec<u8>,
    ) -> Reply {
        let mut req = self
            .http
            .request(method.parse().expect("method"), self.url(path))
            .header("content-type", content_type)
            .body(body);
        if let Some(t) = token {
            req = req.bearer_auth(t);
        }
        let res = req.send().await.expect("request");
        self.finish(method, path, res).await
    }

    pub async fn get(&self, path: &str, token: &str) -> Reply {
        self.call("GET", path, Some(token), None).await
    }

    pub async fn post(&self, path: &str, token: &str, body: Value) -> Reply {
        self.call("POST", path, Some(token), Some(body)).await
    }

    pub async fn finish(&self, method: &str, path: &str, res: reqwest::Response) -> Reply {
        let status = res.status().as_u16();
        let content_type = res
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_owned();
        let text = res.text().await.expect("body");
        let body = if content_type.contains("json") {
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("bad JSON ({e}): {text}"))
        } else {
            Value::Null
        };
        if status >= 400 {
            assert_eq!(
                content_type, "application/problem+json",
                "{method} {path} → {status} is not problem+json: {text}"
            );
            assert_eq!(body["status"], status, "{text}");
        }
        if status >= 500 {
            assert!(body.get("detail").is_none(), "5xx leaked a detail: {text}");
        }
        contract().check(method, path, status, &content_type, &body);
        Reply {
            status,
            content_type,
            body,
            text,
        }
    }
}

impl Drop for TestApp {
    fn drop(&mut self) {
        self.stop.cancel();
    }
}

/// Scans `code` onto trolley `n`'s bill with its scanner, `quantity` of it if given (the body
/// leaves `quantity` out otherwise); the answer, whatever it is.
pub async fn scan(
    app: &TestApp,
    n: i64,
    scan_id: &str,
    code: &str,
    quantity: Option<u32>,
) -> Reply {
    let mut body = serde_json::json!({"scan_id": scan_id, "code": code});
    if let Some(q) = quantity {
        body["quantity"] = serde_json::json!(q);
    }
    app.post(
        &format!("/api/v1/trolleys/{n}/bill/scans"),
        &app.scanner(n),
        body,
    )
    .await
}

/// [`scan`], which must be taken (201).
pub async fn scan_ok(
    app: &TestApp,
    n: i64,
    scan_id: &str,
    code: &str,
    quantity: Option<u32>,
) -> Reply {
    let r = scan(app, n, scan_id, code, quantity).await;
    assert_eq!(r.status, 201, "{}", r.text);
    r
}

/// `POST /api/v1/trolleys/{n}/checkout` with `token` and no body; the answer, whatever it is.
pub async fn checkout(app: &TestApp, n: i64, token: &str) -> Reply {
    app.call(
        "POST",
        &format!("/api/v1/trolleys/{n}/checkout"),
        Some(token),
        None,
    )
    .await
}

/// [`checkout`], which must be taken (200).
pub async fn checkout_ok(app: &TestApp, n: i64, token: &str) -> Reply {
    let r = checkout(app, n, token).await;
    assert_eq!(r.status, 200, "{}", r.text);
    r
}

/// Scans one product onto trolley `n`'s bill (checkout needs something to pay for).
pub async fn fill(app: &TestApp, n: i64) {
    let (_, code) = bananas();
    scan_ok(app, n, &format!("fill-{n}"), &code, None).await;
}

/// Fills and checks out trolley `n` over REST (a cashier may do both); the checkout's answer.
pub async fn fill_and_check_out(app: &TestApp, n: i64) -> Value {
    fill(app, n).await;
    let r = app
        .post(
            &format!("/api/v1/trolleys/{n}/checkout"),
            &app.cashier(),
            serde_json::json!({}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    r.body
}
