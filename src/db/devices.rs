//! Devices and their bearer tokens. Only SHA-256 hashes of tokens are stored.

use super::Db;

/// A device row.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct DeviceRow {
    /// Application-made id.
    pub id: i64,
    /// `admin`, `cashier`, `scanner` or `trolley`.
    pub role: String,
    /// The trolley a scanner or trolley device is bound to.
    pub trolley: Option<i64>,
    /// Hex SHA-256 of the token.
    pub token_sha256: String,
    /// When it was made [unix ms].
    pub created_ms: i64,
}

const INSERT: &str = "insert into device (id, role, trolley, token_sha256, created_ms) \
                      values ($1, $2, $3, $4, $5)";
const ACTIVE: &str = "select id, role, trolley, token_sha256, created_ms from device \
                      where revoked_ms is null order by id";
const REVOKE: &str = "update device set revoked_ms = $2 where id = $1 and revoked_ms is null";
const ROTATE: &str = "update device set token_sha256 = $2 where id = $1 and revoked_ms is null";
const GET: &str = "select id, role, trolley, token_sha256, created_ms from device where id = $1";
const COUNT: &str = "select count(*) from device";

/// Stores a new device.
pub async fn insert(db: &Db, d: &DeviceRow) -> Result<(), sqlx::Error> {
    sqlx::query(INSERT)
        .bind(d.id)
        .bind(&d.role)
        .bind(d.trolley)
        .bind(&d.token_sha256)
        .bind(d.created_ms)
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Every device not revoked (loaded into the token cache at start).
pub async fn active(db: &Db) -> Result<Vec<DeviceRow>, sqlx::Error> {
    sqlx::query_as(ACTIVE).fetch_all(db.pool()).await
}

/// Revokes a device; `false` when it does not exist or was revoked already.
pub async fn revoke(db: &Db, id: i64, now_ms: i64) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(REVOKE)
        .bind(id)
        .bind(now_ms)
        .execute(db.pool())
        .await?;
    Ok(r.rows_affected() > 0)
}

/// Replaces an active device's token hash; `None` when it does not exist or was revoked.
pub async fn rotate(
    db: &Db,
    id: i64,
    token_sha256: &str,
) -> Result<Option<DeviceRow>, sqlx::Error> {
    let r = sqlx::query(ROTATE)
        .bind(id)
        .bind(token_sha256)
        .execute(db.pool())
        .await?;
    if r.rows_affected() == 0 {
        return Ok(None);
    }
    sqlx::query_as(GET).bind(id).fetch_optional(db.pool()).await
}

/// How many devices were ever made (0 means an empty database).
pub async fn count(db: &Db) -> Result<i64, sqlx::Error> {
    let (n,): (i64,) = sqlx::query_as(COUNT).fetch_one(db.pool()).await?;
    Ok(n)
}
