//! The database: the [`Db`] handle over an sqlx `Any` pool, and one file per table group.
//!
//! sqlx only. All SQL lives in this module as `const &str` with `$N` placeholders, portable
//! between SQLite and PostgreSQL (see `migrations/`). Every function here is exercised by the
//! integration suite, which runs on both backends: `Any` has no compile-time query checks.

pub mod bills;
pub mod cashiers;
pub mod devices;
pub mod maps;
pub mod products;
pub mod receipts;
pub mod refunds;
pub mod stores;
pub mod tills;
pub mod trips;

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use sqlx::any::AnyPoolOptions;
use sqlx::{AnyConnection, AnyPool, Connection, Executor};

/// Which database engine the URL selected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// SQLite: WAL journal, `synchronous=FULL`.
    Sqlite,
    /// PostgreSQL.
    Postgres,
}

/// The database handle. Cheap to clone: the pool is reference-counted inside.
#[derive(Debug, Clone)]
pub struct Db {
    pool: AnyPool,
    backend: Backend,
    max_connections: u32,
}

/// Pool settings.
#[derive(Debug, Clone, Copy)]
pub struct PoolSettings {
    /// Most connections open at once.
    pub max_connections: u32,
    /// How long a query waits for a free connection.
    pub acquire_timeout: Duration,
}

impl Db {
    /// Connects, puts SQLite into WAL mode with full sync, and runs the migrations.
    pub async fn connect(url: &str, settings: PoolSettings) -> Result<Self, sqlx::Error> {
        sqlx::any::install_default_drivers();
        let backend = if url.starts_with("sqlite:") {
            Backend::Sqlite
        } else {
            Backend::Postgres
        };
        if backend == Backend::Sqlite {
            // The journal mode is persistent in the file and needs an exclusive lock that
            // busy_timeout cannot wait for, so set it once here, before the pool opens.
            let mut conn = AnyConnection::connect(url).await?;
            conn.execute("PRAGMA journal_mode=WAL").await?;
            conn.close().await?;
        }
        let pool = AnyPoolOptions::new()
            .max_connections(settings.max_connections)
            .acquire_timeout(settings.acquire_timeout)
            .after_connect(move |conn, _meta| {
                Box::pin(async move {
                    if backend == Backend::Sqlite {
                        // Per connection: an acknowledged commit is fsynced (WAL + FULL).
                        conn.execute("PRAGMA synchronous=FULL").await?;
                        conn.execute("PRAGMA busy_timeout=10000").await?;
                        conn.execute("PRAGMA foreign_keys=ON").await?;
                    }
                    Ok(())
                })
            })
            .connect(url)
            .await?;
        sqlx::migrate!().run(&pool).await?;
        Ok(Self {
            pool,
            backend,
            max_connections: settings.max_connections,
        })
    }

    /// The pool, for the other `db` modules.
    pub(crate) fn pool(&self) -> &AnyPool {
        &self.pool
    }

    /// Which engine this is.
    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// Readiness: one round trip to the database.
    pub async fn ping(&self) -> Result<(), sqlx::Error> {
        sqlx::query("select 1").execute(&self.pool).await?;
        Ok(())
    }

    /// `(open, idle, max)` connections of the pool.
    pub fn pool_stats(&self) -> crate::telemetry::PoolStats {
        crate::telemetry::PoolStats {
            size: self.pool.size(),
            idle: u32::try_from(self.pool.num_idle()).unwrap_or(u32::MAX),
            max: self.max_connections,
        }
    }

    /// SQLite's `journal_mode` and `synchronous` as one connection sees them (tests, docs/operations.md).
    pub async fn sqlite_durability(&self) -> Result<Option<(String, i64)>, sqlx::Error> {
        if self.backend != Backend::Sqlite {
            return Ok(None);
        }
        let mut conn = self.pool.acquire().await?;
        let (mode,): (String,) = sqlx::query_as("PRAGMA journal_mode")
            .fetch_one(&mut *conn)
            .await?;
        let (sync,): (i64,) = sqlx::query_as("PRAGMA synchronous")
            .fetch_one(&mut *conn)
            .await?;
        Ok(Some((mode, sync)))
    }

    /// Closes every connection (the last step of shutdown).
    pub async fn close(&self) {
        self.pool.close().await;
    }
}

/// Unix time in milliseconds, the schema's time type.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
        .unwrap_or(0)
}

/// Whether `e` says the write conflicts with what is stored: a unique or foreign-key
/// violation (both backends report these kinds; SQLite has no constraint names).
pub fn is_conflict(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.is_unique_violation() || d.is_foreign_key_violation())
}
