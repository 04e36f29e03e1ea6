//! Cashier accounts and their login sessions. Only argon2id hashes of passwords and SHA-256
//! hashes of session secrets are stored.

use super::Db;

/// A cashier account row.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct AccountRow {
    /// Application-made id.
    pub id: i64,
    /// The login name.
    pub username: String,
    /// The argon2id PHC string of the password.
    pub password_hash: String,
}

/// A session row that is still live.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct SessionRow {
    /// Application-made id.
    pub id: i64,
    /// The account it belongs to.
    pub account: i64,
    /// The account's username.
    pub username: String,
    /// Hex SHA-256 of the secret.
    pub secret_sha256: String,
    /// When it stops working [unix ms].
    pub expires_ms: i64,
}

const BY_NAME: &str = "select id, username, password_hash from cashier_account where username = $1";
const INSERT_ACCOUNT: &str = "insert into cashier_account \
     (id, username, password_hash, created_ms, updated_ms) values ($1, $2, $3, $4, $4)";
const SET_PASSWORD: &str =
    "update cashier_account set password_hash = $2, updated_ms = $3 where id = $1";
const DELETE_SESSIONS: &str = "delete from cashier_session where account = $1";
const DELETE_ACCOUNT: &str = "delete from cashier_account where id = $1";
const INSERT_SESSION: &str = "insert into cashier_session \
     (id, account, secret_sha256, created_ms, expires_ms) values ($1, $2, $3, $4, $5)";
const END_SESSION: &str =
    "update cashier_session set ended_ms = $2 where id = $1 and ended_ms is null";
const END_ACCOUNT_SESSIONS: &str =
    "update cashier_session set ended_ms = $2 where account = $1 and ended_ms is null";
const LIVE_SESSIONS: &str = "select s.id, s.account, a.username, s.secret_sha256, s.expires_ms \
     from cashier_session s join cashier_account a on a.id = s.account \
     where s.ended_ms is null and s.expires_ms > $1 order by s.id";

/// The account called `username`.
pub async fn by_username(db: &Db, username: &str) -> Result<Option<AccountRow>, sqlx::Error> {
    sqlx::query_as(BY_NAME)
        .bind(username)
        .fetch_optional(db.pool())
        .await
}

/// Stores a new account; a taken username is a unique violation.
pub async fn insert_account(db: &Db, a: &AccountRow, now_ms: i64) -> Result<(), sqlx::Error> {
    sqlx::query(INSERT_ACCOUNT)
        .bind(a.id)
        .bind(&a.username)
        .bind(&a.password_hash)
        .bind(now_ms)
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Sets an account's password and ends its sessions, in one transaction.
pub async fn set_password(
    db: &Db,
    id: i64,
    password_hash: &str,
    now_ms: i64,
) -> Result<(), sqlx::Error> {
    let mut tx = db.pool().begin().await?;
    sqlx::query(SET_PASSWORD)
        .bind(id)
        .bind(password_hash)
        .bind(now_ms)
        .execute(&mut *tx)
        .await?;
    sqlx::query(END_ACCOUNT_SESSIONS)
        .bind(id)
        .bind(now_ms)
        .execute(&mut *tx)
        .await?;
    tx.commit().await
}

/// Deletes an account and its sessions; `false` when it did not exist.
pub async fn delete_account(db: &Db, id: i64) -> Result<bool, sqlx::Error> {
    let mut tx = db.pool().begin().await?;
    sqlx::query(DELETE_SESSIONS)
        .bind(id)
        .execute(&mut *tx)
        .await?;
    let r = sqlx::query(DELETE_ACCOUNT)
        .bind(id)
        .execute(&mut *tx)
        .await?;
    tx.commit().await?;
    Ok(r.rows_affected() > 0)
}

/// Stores a new session.
pub async fn insert_session(
    db: &Db,
    id: i64,
    account: i64,
    secret_sha256: &str,
    now_ms: i64,
    expires_ms: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query(INSERT_SESSION)
        .bind(id)
        .bind(account)
        .bind(secret_sha256)
        .bind(now_ms)
        .bind(expires_ms)
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Ends one session (logout).
pub async fn end_session(db: &Db, id: i64, now_ms: i64) -> Result<(), sqlx::Error> {
    sqlx::query(END_SESSION)
        .bind(id)
        .bind(now_ms)
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Every session neither ended nor expired at `now_ms` (loaded into the cache at start).
pub async fn live_sessions(db: &Db, now_ms: i64) -> Result<Vec<SessionRow>, sqlx::Error> {
    sqlx::query_as(LIVE_SESSIONS)
        .bind(now_ms)
        .fetch_all(db.pool())
        .await
}
