//! The versioned store map (`store_map`): the current version, and appending a new one.

use super::Db;
use crate::domain::actor::Actor;
use crate::geometry::store_map::StoreMap;

/// A stored map version.
#[derive(Debug, Clone)]
pub struct MapVersion {
    /// 1, 2, …: one more than the version it replaced.
    pub version: i64,
    /// When it was stored [unix ms].
    pub created_ms: i64,
    /// The map.
    pub map: StoreMap,
    /// Who stored it (`None`: the seeded demo map, or stored before actors were recorded).
    pub actor: Option<Actor>,
}

const LATEST: &str =
    "select version, map, created_ms, actor from store_map order by version desc limit 1";
/// One statement, so on SQLite it takes the write lock at once: a read-then-write transaction
/// fails with SQLITE_BUSY (which busy_timeout cannot wait for) when another writer commits
/// between its read and its write.
const INSERT_NEXT: &str = "insert into store_map (version, map, created_ms, actor) \
     select coalesce(max(version), 0) + 1, $1, $2, $3 from store_map returning version";

/// The current (highest) version, if any map was ever stored.
pub async fn latest(db: &Db) -> Result<Option<MapVersion>, sqlx::Error> {
    let row: Option<(i64, String, i64, Option<String>)> =
        sqlx::query_as(LATEST).fetch_optional(db.pool()).await?;
    row.map(|(version, text, created_ms, actor)| {
        let map = serde_json::from_str(&text).map_err(|e| sqlx::Error::Decode(Box::new(e)))?;
        let actor = actor
            .as_deref()
            .map(serde_json::from_str)
            .transpose()
            .map_err(|e| sqlx::Error::Decode(Box::new(e)))?;
        Ok(MapVersion {
            version,
            created_ms,
            map,
            actor,
        })
    })
    .transpose()
}

/// Stores `map` as the next version, by `actor`, in one statement; returns it. Two writers
/// racing for the same version collide on the primary key (409), so no version is ever
/// overwritten.
pub async fn insert_next(
    db: &Db,
    map: &StoreMap,
    now_ms: i64,
    actor: Option<&Actor>,
) -> Result<MapVersion, sqlx::Error> {
    let text = serde_json::to_string(map).map_err(|e| sqlx::Error::Encode(Box::new(e)))?;
    let actor_json = actor
        .map(serde_json::to_string)
        .transpose()
        .map_err(|e| sqlx::Error::Encode(Box::new(e)))?;
    let (version,): (i64,) = sqlx::query_as(INSERT_NEXT)
        .bind(text)
        .bind(now_ms)
        .bind(actor_json)
        .fetch_one(db.pool())
        .await?;
    Ok(MapVersion {
        version,
        created_ms: now_ms,
        map: map.clone(),
        actor: actor.cloned(),
    })
}
