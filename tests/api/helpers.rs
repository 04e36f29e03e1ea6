//! The test harness: a fresh database, the real server on port 0, typed calls that validate
//! every response against `api.yaml`.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};
use std::time::Duration;

use serde_json::Value;
use tempfile::TempDir;
use tillway::app::Application;
use tillway::config::Config;
use tillway::runtime::seed::Credentials;
use tokio_util::sync::CancellationToken;

/// Which database a test runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    Sqlite,
    Postgres,
}

/// Defines one `sqlite` and one `postgres` test per listed `async fn name(app: TestApp)`.
macro_rules! on_both {
    ($($name:ident),* $(,)?) => { $(
        mod $name {
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                let app = crate::helpers::TestApp::spawn(crate::helpers::Engine::Sqlite).await;
                super::$name(app.expect("sqlite always runs")).await;
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                if let Some(app) =
                    crate::helpers::TestApp::spawn(crate::helpers::Engine::Postgres).await
                {
                    super::$name(app).await;
                }
            }
        }
    )* };
}
pub(crate) use on_both;

/// A database made for one test, dropped after it.
pub struct TestDb {
    pub url: String,
    pub engine: Engine,
    pub data_dir: TempDir,
    pg: Option<(String, String)>,
}

impl TestDb {
    /// `None` when PostgreSQL is asked for but `TEST_DATABASE_URL` is unset (and not required).
    pub async fn fresh(engine: Engine) -> Option<Self> {
        let data_dir = tempfile::tempdir().expect("temp dir");
        match engine {
            Engine::Sqlite => Some(Self {
                url: format!(
                    "sqlite://{}?mode=rwc",
                    data_dir.path().join("tillway.db").display()
                ),
                engine,
                data_dir,
                pg: None,
            }),
            Engine::Postgres => {
                let Some(maint) = std::env::var("TEST_DATABASE_URL")
                    .ok()
                    .filter(|u| u.starts_with("postgres"))
                else {
                    if std::env::var("TILLWAY_REQUIRE_POSTGRES").is_ok_and(|v| v == "1") {
                        panic!(
                            "TILLWAY_REQUIRE_POSTGRES=1 but TEST_DATABASE_URL is not a postgres URL"
                        );
                    }
                    eprintln!("notice: skipping the PostgreSQL run: TEST_DATABASE_URL is not set");
                    return None;
                };
                use sqlx::{Connection, Executor};
                sqlx::any::install_default_drivers();
                let name = format!("tillway_test_{}", hex::encode(rand::random::<[u8; 8]>()));
                let mut conn = sqlx::AnyConnection::connect(&maint)
                    .await
                    .expect("connect to TEST_DATABASE_URL");
                conn.execute(sqlx::AssertSqlSafe(format!("create database {name}")))
                    .await
                    .expect("create test database");
                let _ = conn.close().await;
                let base = maint.split('?').next().unwrap_or(&maint);
                let (prefix, _) = base.rsplit_once('/').expect("database URL with a path");
                Some(Self {
                    url: format!("{prefix}/{name}"),
                    engine,
                    data_dir,
                    pg: Some((maint, name)),
                })
            }
        }
    }
}

impl Drop for TestDb {
    fn drop(&mut self) {
        let Some((maint, name)) = self.pg.take() else {
            return;
        };
        // Drop runs inside the test's runtime: use a thread with its own.
        let _ = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async move {
                use sqlx::{Connection, Executor};
                if let Ok(mut c) = sqlx::AnyConnection::connect(&maint).await {
                    let _ = c
                        .execute(sqlx::AssertSqlSafe(format!(
                            "drop database if exists {name} with (force)"
                        )))
                        .await;
                    let _ = c.close().await;
                }
            });
        })
        .join();
    }
}

/// An answer, already checked against `api.yaml`.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub content_type: String,
    pub body: Value,
    pub text: String,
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
        let creds = std::fs::read_to_string(&creds_path)
            .ok()
            .map(|t| serde_json::from_str(&t).expect("credentials JSON"));
        Self {
            addr,
            http: reqwest::Client::builder()
                .timeout(Duration::from_secs(15))
                .build()
                .expect("client"),
            creds,
            db,
            state,
            stop,
            done: Some(done),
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
        self.creds.as_ref().expect("demo credentials").scanners[&n.to_string()].clone()
    }

    pub fn trolley(&self, n: i64) -> String {
        self.creds.as_ref().expect("demo credentials").trolleys[&n.to_string()].clone()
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

/// `api.yaml` as JSON, with compiled response schemas.
pub struct Contract {
    pub doc: Value,
    validators: Mutex<HashMap<String, std::sync::Arc<jsonschema::Validator>>>,
}

pub fn api_yaml_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("api.yaml")
}

/// The contract, loaded once per test binary.
pub fn contract() -> &'static Contract {
    static C: OnceLock<Contract> = OnceLock::new();
    C.get_or_init(|| {
        let text = std::fs::read_to_string(api_yaml_path()).expect("api.yaml");
        let doc: Value = serde_yaml::from_str(&text).expect("api.yaml is YAML");
        Contract {
            doc,
            validators: Mutex::new(HashMap::new()),
        }
    })
}

/// Whether a concrete path matches a template such as `/api/v1/products/{gtin}`.
pub fn matches_template(template: &str, path: &str) -> bool {
    let path = path.split('?').next().unwrap_or(path);
    let t: Vec<&str> = template.split('/').collect();
    let p: Vec<&str> = path.split('/').collect();
    t.len() == p.len()
        && t.iter()
            .zip(&p)
            .all(|(a, b)| (a.starts_with('{') && a.ends_with('}') && !b.is_empty()) || a == b)
}

fn pointer_escape(s: &str) -> String {
    // A JSON pointer inside a URI fragment: escape `~` and `/`, then percent-encode braces.
    s.replace('~', "~0")
        .replace('/', "~1")
        .replace('{', "%7B")
        .replace('}', "%7D")
}

impl Contract {
    /// The templated path of `api.yaml` that `path` is, preferring literal segments.
    pub fn template_for(&self, path: &str) -> Option<String> {
        let paths = self.doc["paths"].as_object()?;
        let mut best: Option<(&String, usize)> = None;
        for t in paths.keys() {
            if matches_template(t, path) {
                let literal = t.split('/').filter(|s| !s.starts_with('{')).count();
                if best.is_none_or(|(_, l)| literal > l) {
                    best = Some((t, literal));
                }
            }
        }
        best.map(|(t, _)| t.clone())
    }

    /// Panics if an accepted request body breaks its documented schema (the schema would then
    /// refuse input the server takes).
    pub fn check_request(&self, method: &str, path: &str, body: &Value) {
        let Some(template) = self.template_for(path) else {
            return;
        };
        let m = method.to_lowercase();
        let schema = &self.doc["paths"][&template][&m]["requestBody"]["content"]["application/json"]
            ["schema"];
        if schema.is_null() {
            return;
        }
        let pointer = format!(
            "#/paths/{}/{m}/requestBody/content/application~1json/schema",
            pointer_escape(&template)
        );
        let validator = self.validator(&pointer);
        let errors: Vec<String> = validator
            .iter_errors(body)
            .map(|e| format!("{} at {}", e, e.instance_path()))
            .collect();
        assert!(
            errors.is_empty(),
            "{method} {template}: an accepted body breaks the request schema:\n{}\nbody: {body}",
            errors.join("\n")
        );
    }

    /// What is wrong with `value` under the schema at `pointer` (a JSON pointer into api.yaml).
    pub fn errors_at(&self, pointer: &str, value: &Value) -> Vec<String> {
        self.validator(pointer)
            .iter_errors(value)
            .map(|e| format!("{} at {}", e, e.instance_path()))
            .collect()
    }

    fn validator(&self, pointer: &str) -> std::sync::Arc<jsonschema::Validator> {
        let mut cache = self.validators.lock().unwrap();
        cache
            .entry(pointer.to_owned())
            .or_insert_with(|| {
                let mut root = self.doc.clone();
                root["$schema"] = "https://json-schema.org/draft/2020-12/schema".into();
                root["$ref"] = pointer.into();
                std::sync::Arc::new(
                    jsonschema::draft202012::new(&root)
                        .unwrap_or_else(|e| panic!("schema at {pointer}: {e}")),
                )
            })
            .clone()
    }

    /// Panics unless `status` is documented for the operation and `body` matches its schema.
    pub fn check(&self, method: &str, path: &str, status: u16, content_type: &str, body: &Value) {
        let Some(template) = self.template_for(path) else {
            if path.starts_with("/api/") {
                assert_eq!(
                    status, 404,
                    "{method} {path} is not in api.yaml but answered {status}"
                );
            }
            return;
        };
        let m = method.to_lowercase();
        let op = &self.doc["paths"][&template][&m];
        if op.is_null() {
            assert_eq!(
                status, 405,
                "{method} {template} is not in api.yaml but answered {status}"
            );
            return;
        }
        let code = status.to_string();
        let responses = &op["responses"];
        let key = if !responses[&code].is_null() {
            code
        } else if !responses["default"].is_null() {
            "default".to_owned()
        } else {
            panic!(
                "{method} {template}: status {status} is not documented in api.yaml; body {body}"
            );
        };
        let mut response = responses[&key].clone();
        if let Some(r) = response.get("$ref").and_then(Value::as_str) {
            let ptr = r.trim_start_matches('#');
            response = self
                .doc
                .pointer(ptr)
                .cloned()
                .expect("response $ref resolves");
        }
        let media = content_type
            .split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_owned();
        let Some(content) = response.get("content").and_then(Value::as_object) else {
            assert!(
                body.is_null() || body.as_str() == Some(""),
                "{method} {template} {status}: api.yaml documents no body"
            );
            return;
        };
        let Some(media_obj) = content.get(&media) else {
            panic!("{method} {template} {status}: content type {media} not documented");
        };
        if media_obj.get("schema").is_none() || !media.contains("json") {
            return;
        }
        let pointer = if responses[&key].get("$ref").is_some() {
            format!(
                "{}/content/{}/schema",
                responses[&key]["$ref"].as_str().unwrap_or(""),
                pointer_escape(&media)
            )
        } else {
            format!(
                "#/paths/{}/{m}/responses/{key}/content/{}/schema",
                pointer_escape(&template),
                pointer_escape(&media)
            )
        };
        let validator = self.validator(&pointer);
        let errors: Vec<String> = validator
            .iter_errors(body)
            .map(|e| format!("{} at {}", e, e.instance_path()))
            .collect();
        assert!(
            errors.is_empty(),
            "{method} {template} {status}: body breaks its schema:\n{}\nbody: {body}",
            errors.join("\n")
        );
    }
}

/// Scans one product onto trolley `n`'s bill (checkout needs something to pay for).
pub async fn fill(app: &TestApp, n: i64) {
    let p = tillway::domain::demo::catalogue()
        .into_iter()
        .find(|p| p.name == "Bananas")
        .expect("demo bananas");
    let code =
        tillway::domain::demo::code_to_scan(&p, &tillway::domain::demo::label_layouts(), 1180)
            .unwrap();
    let r = app
        .post(
            &format!("/api/v1/trolleys/{n}/bill/scans"),
            &app.scanner(n),
            serde_json::json!({"scan_id": format!("fill-{n}"), "code": code.short_form()}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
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
