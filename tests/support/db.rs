//! A database made for one test: a SQLite file in a fresh data dir, or (with
//! `TEST_DATABASE_URL`) a fresh PostgreSQL database, dropped after the test.

use std::time::Duration;

use tempfile::TempDir;
use tokio::time::timeout;

/// Longest wait for one PostgreSQL step (connect, create, drop): a database that does not answer
/// fails the test instead of hanging it.
const PG_TIMEOUT: Duration = Duration::from_secs(15);

/// Which database a test runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    Sqlite,
    Postgres,
}

/// A database made for one test, dropped after it.
pub struct TestDb {
    pub url: String,
    pub engine: Engine,
    pub data_dir: TempDir,
    pub(super) pg: Option<(String, String)>,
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
                let mut conn = timeout(PG_TIMEOUT, sqlx::AnyConnection::connect(&maint))
                    .await
                    .expect("connect in time")
                    .expect("connect to TEST_DATABASE_URL");
                timeout(
                    PG_TIMEOUT,
                    conn.execute(sqlx::AssertSqlSafe(format!("create database {name}"))),
                )
                .await
                .expect("create in time")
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
                let Ok(Ok(mut c)) = timeout(PG_TIMEOUT, sqlx::AnyConnection::connect(&maint)).await
                else {
                    return;
                };
                let drop_db = format!("drop database if exists {name} with (force)");
                let _ = timeout(PG_TIMEOUT, c.execute(sqlx::AssertSqlSafe(drop_db))).await;
                let _ = c.close().await;
            });
        })
        .join();
    }
}
