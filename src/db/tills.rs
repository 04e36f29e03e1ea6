//! Till open and close, with who did it (`till_event`, migration 0009): written after the
//! fleet accepted the change (`runtime::shop`), read back as each till's latest change.

use super::Db;
use crate::domain::actor::Actor;
use crate::domain::till_queue::TillId;

/// What was done to a till.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TillAction {
    /// Opened.
    Open,
    /// Closed.
    Close,
}

impl TillAction {
    fn as_str(self) -> &'static str {
        match self {
            TillAction::Open => "open",
            TillAction::Close => "close",
        }
    }
}

/// A till's latest open or close.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct TillChange {
    /// `open` or `close`.
    pub action: TillAction,
    /// Who did it.
    pub actor: Actor,
    /// When [unix ms].
    pub at_ms: i64,
}

/// One statement (as `db::maps`'s next version): the sequence number is taken where it is
/// written. Two writers racing for one number collide on the primary key; [`record`] retries.
const INSERT: &str = "insert into till_event (seq, till, action, actor, created_ms) \
     select coalesce(max(seq), 0) + 1, $1, $2, $3, $4 from till_event";
const LATEST: &str = "select e.till, e.action, e.actor, e.created_ms from till_event e \
     where e.seq = (select max(f.seq) from till_event f where f.till = e.till) order by e.till";

/// Records that `actor` did `action` to till `till` at `now_ms`.
pub async fn record(
    db: &Db,
    till: TillId,
    action: TillAction,
    actor: &Actor,
    now_ms: i64,
) -> Result<(), sqlx::Error> {
    let actor = serde_json::to_string(actor).map_err(|e| sqlx::Error::Encode(Box::new(e)))?;
    let mut tries = 0;
    loop {
        let r = sqlx::query(INSERT)
            .bind(i64::from(till))
            .bind(action.as_str())
            .bind(actor.clone())
            .bind(now_ms)
            .execute(db.pool())
            .await;
        match r {
            Err(sqlx::Error::Database(d)) if d.is_unique_violation() && tries < 5 => tries += 1,
            r => return r.map(|_| ()),
        }
    }
}

/// Every till's latest open or close, by till.
pub async fn latest(db: &Db) -> Result<Vec<(TillId, TillChange)>, sqlx::Error> {
    let rows: Vec<(i64, String, String, i64)> = sqlx::query_as(LATEST).fetch_all(db.pool()).await?;
    let mut out = Vec::with_capacity(rows.len());
    for (till, action, actor, at_ms) in rows {
        let action = match action.as_str() {
            "open" => TillAction::Open,
            _ => TillAction::Close,
        };
        let actor: Actor =
            serde_json::from_str(&actor).map_err(|e| sqlx::Error::Decode(Box::new(e)))?;
        let Ok(till) = TillId::try_from(till) else {
            continue;
        };
        out.push((
            till,
            TillChange {
                action,
                actor,
                at_ms,
            },
        ));
    }
    Ok(out)
}
