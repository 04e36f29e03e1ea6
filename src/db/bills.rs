//! Bills and their event log. Writes come only from the bill writer
//! (`runtime::bills`), one transaction per batch.

use sqlx::{Any, AssertSqlSafe, Transaction};

use super::Db;

/// A bill's header row.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct BillRow {
    /// Application-made id (the writer counts up from the highest).
    pub id: i64,
    /// The trolley it belongs to.
    pub trolley: i64,
    /// ISO 4217 code.
    pub currency: String,
}

/// One log row to append.
#[derive(Debug, Clone)]
pub struct EventRow {
    /// The bill.
    pub bill_id: i64,
    /// Position in the bill's log, from 0.
    pub seq: i64,
    /// The event's `type` (`scan`, `void`, `submit`, …).
    pub kind: &'static str,
    /// Its idempotency key, when it has one.
    pub scan_id: Option<String>,
    /// A payment's idempotency key (unique over every bill; migration 0005).
    pub payment_id: Option<String>,
    /// `domain::bill::BillEvent` as JSON.
    pub event: String,
    /// Who did it: `domain::actor::Actor` as JSON (migration 0008).
    pub actor: Option<String>,
}

/// A change to a bill header within a batch.
#[derive(Debug, Clone)]
pub enum HeaderChange {
    /// A bill seen for the first time.
    Insert {
        /// The new header.
        row: BillRow,
        /// Its state.
        state: String,
    },
    /// A new state.
    State {
        /// The bill.
        id: i64,
        /// Its new state.
        state: String,
    },
}

const MAX_ID: &str = "select coalesce(max(id), 0) from bill";
// Paid and abandoned bills are final: retired, never loaded as a trolley's current bill.
const LIVE: &str = "select id, trolley, currency from bill \
     where state not in ('paid', 'abandoned') order by trolley, id";
const LIVE_EVENTS: &str = "select e.bill_id, e.event from bill_event e \
     join bill b on b.id = e.bill_id where b.state not in ('paid', 'abandoned') \
     order by e.bill_id, e.seq";
const CURRENT: &str = "select id, trolley, currency from bill \
     where trolley = $1 and state not in ('paid', 'abandoned') order by id desc limit 1";
const OPEN_SINCE: &str = "select b.trolley, max(e.created_ms) from bill b \
     join bill_event e on e.bill_id = b.id where b.state = 'open' group by b.trolley";
const EVENTS: &str = "select event from bill_event where bill_id = $1 order by seq";
const EVENTS_WITH_ACTORS: &str =
    "select event, actor from bill_event where bill_id = $1 order by seq";
const INSERT_BILL: &str = "insert into bill (id, trolley, state, currency, opened_ms, updated_ms) \
     values ($1, $2, $3, $4, $5, $5)";
const UPDATE_STATE: &str = "update bill set state = $2, updated_ms = $3 where id = $1";

/// Rows per multi-row event insert (8 binds each: 3200 per statement, within SQLite's 32766).
const CHUNK: usize = 400;

/// The highest bill id so far (0 when none).
pub async fn max_id(db: &Db) -> Result<i64, sqlx::Error> {
    let (n,): (i64,) = sqlx::query_as(MAX_ID).fetch_one(db.pool()).await?;
    Ok(n)
}

/// Every bill not yet paid, and the JSON events of each (in log order).
pub async fn live(db: &Db) -> Result<Vec<(BillRow, Vec<String>)>, sqlx::Error> {
    let bills: Vec<BillRow> = sqlx::query_as(LIVE).fetch_all(db.pool()).await?;
    let events: Vec<(i64, String)> = sqlx::query_as(LIVE_EVENTS).fetch_all(db.pool()).await?;
    let mut by_bill: std::collections::HashMap<i64, Vec<String>> = std::collections::HashMap::new();
    for (id, e) in events {
        by_bill.entry(id).or_default().push(e);
    }
    Ok(bills
        .into_iter()
        .map(|b| {
            let ev = by_bill.remove(&b.id).unwrap_or_default();
            (b, ev)
        })
        .collect())
}

/// Every open bill's trolley and the time of its latest log entry [ms since the Unix epoch]:
/// the abandoned clock (`domain::abandoned`) after a restart or a lag.
pub async fn open_since(db: &Db) -> Result<Vec<(i64, i64)>, sqlx::Error> {
    sqlx::query_as(OPEN_SINCE).fetch_all(db.pool()).await
}

/// The current (unpaid) bill of a trolley with its JSON events.
pub async fn current(db: &Db, trolley: i64) -> Result<Option<(BillRow, Vec<String>)>, sqlx::Error> {
    let Some(row): Option<BillRow> = sqlx::query_as(CURRENT)
        .bind(trolley)
        .fetch_optional(db.pool())
        .await?
    else {
        return Ok(None);
    };
    with_events(db, row).await.map(Some)
}

/// A bill's JSON events, each with who did it (the JSON of `domain::actor::Actor`; `None` for
/// rows from before migration 0008).
pub type EventsWithActors = Vec<(String, Option<String>)>;

/// The current (unpaid) bill of a trolley with its events and who did each: the bill log.
pub async fn current_log(
    db: &Db,
    trolley: i64,
) -> Result<Option<(BillRow, EventsWithActors)>, sqlx::Error> {
    let row: Option<BillRow> = sqlx::query_as(CURRENT)
        .bind(trolley)
        .fetch_optional(db.pool())
        .await?;
    match row {
        Some(row) => with_actors(db, row).await.map(Some),
        None => Ok(None),
    }
}

/// A bill by id (paid or not) with its events and who did each, as [`current_log`].
pub async fn log_by_id(
    db: &Db,
    id: i64,
) -> Result<Option<(BillRow, EventsWithActors)>, sqlx::Error> {
    let row: Option<BillRow> = sqlx::query_as(BY_ID)
        .bind(id)
        .fetch_optional(db.pool())
        .await?;
    match row {
        Some(row) => with_actors(db, row).await.map(Some),
        None => Ok(None),
    }
}

async fn with_actors(db: &Db, row: BillRow) -> Result<(BillRow, EventsWithActors), sqlx::Error> {
    let events = sqlx::query_as(EVENTS_WITH_ACTORS)
        .bind(row.id)
        .fetch_all(db.pool())
        .await?;
    Ok((row, events))
}

/// Writes one batch — new bills, appended events, state changes, a sale receipt for each
/// payment — in ONE transaction.
/// Returns only after the commit did (on SQLite with `synchronous=FULL`: after the fsync).
pub async fn commit_batch(
    db: &Db,
    headers: &[HeaderChange],
    events: &[EventRow],
    now_ms: i64,
) -> Result<(), sqlx::Error> {
    let mut tx: Transaction<'_, Any> = db.pool().begin().await?;
    for h in headers {
        if let HeaderChange::Insert { row, state } = h {
            sqlx::query(INSERT_BILL)
                .bind(row.id)
                .bind(row.trolley)
                .bind(state.clone())
                .bind(row.currency.clone())
                .bind(now_ms)
                .execute(&mut *tx)
                .await?;
        }
    }
    for chunk in events.chunks(CHUNK) {
        let mut sql = String::from(
            "insert into bill_event (bill_id, seq, kind, scan_id, payment_id, event, actor, created_ms) values ",
        );
        for i in 0..chunk.len() {
            let b = i * 8;
            if i > 0 {
                sql.push(',');
            }
            sql.push_str(&format!(
                "(${},${},${},${},${},${},${},${})",
                b + 1,
                b + 2,
                b + 3,
                b + 4,
                b + 5,
                b + 6,
                b + 7,
                b + 8
            ));
        }
        // Only placeholders are generated; every value is bound.
        let mut q = sqlx::query(AssertSqlSafe(sql));
        for e in chunk {
            q = q
                .bind(e.bill_id)
                .bind(e.seq)
                .bind(e.kind)
                .bind(e.scan_id.clone())
                .bind(e.payment_id.clone())
                .bind(e.event.clone())
                .bind(e.actor.clone())
                .bind(now_ms);
        }
        q.execute(&mut *tx).await?;
    }
    // Each payment's receipt number, in the payment's own transaction (see db::receipts).
    for e in events.iter().filter(|e| e.kind == "paid") {
        super::receipts::issue(
            &mut tx,
            super::receipts::Kind::Sale,
            e.bill_id,
            e.payment_id.as_deref(),
            now_ms,
        )
        .await?;
    }
    for h in headers {
        if let HeaderChange::State { id, state } = h {
            sqlx::query(UPDATE_STATE)
                .bind(*id)
                .bind(state.clone())
                .bind(now_ms)
                .execute(&mut *tx)
                .await?;
        }
    }
    tx.commit().await
}

const BY_ID: &str = "select id, trolley, currency from bill where id = $1";
const PAYMENT: &str = "select e.bill_id, b.trolley, e.event from bill_event e \
     join bill b on b.id = e.bill_id where e.payment_id = $1";
const LATEST_STATES: &str = "select b.trolley, b.id, b.state from bill b \
     where b.id = (select max(c.id) from bill c where c.trolley = b.trolley)";

/// `row` with its JSON events, in log order.
async fn with_events(db: &Db, row: BillRow) -> Result<(BillRow, Vec<String>), sqlx::Error> {
    let events: Vec<(String,)> = sqlx::query_as(EVENTS)
        .bind(row.id)
        .fetch_all(db.pool())
        .await?;
    Ok((row, events.into_iter().map(|(e,)| e).collect()))
}

/// A bill by id (paid or not) with its JSON events.
pub async fn by_id(db: &Db, id: i64) -> Result<Option<(BillRow, Vec<String>)>, sqlx::Error> {
    let Some(row): Option<BillRow> = sqlx::query_as(BY_ID)
        .bind(id)
        .fetch_optional(db.pool())
        .await?
    else {
        return Ok(None);
    };
    with_events(db, row).await.map(Some)
}

/// The `paid` log row of payment `payment_id`: (bill id, trolley, event JSON).
pub async fn payment(db: &Db, payment_id: &str) -> Result<Option<(i64, i64, String)>, sqlx::Error> {
    sqlx::query_as(PAYMENT)
        .bind(payment_id)
        .fetch_optional(db.pool())
        .await
}

/// Every trolley's latest bill: (trolley, bill id, state).
pub async fn latest_states(db: &Db) -> Result<Vec<(i64, i64, String)>, sqlx::Error> {
    sqlx::query_as(LATEST_STATES).fetch_all(db.pool()).await
}

/// How many bills were closed as abandoned in `[from_ms, to_ms)`: their state is final, so their
/// last update is the closing [unix ms].
pub async fn abandoned_between(db: &Db, from_ms: i64, to_ms: i64) -> Result<u32, sqlx::Error> {
    let (n,): (i64,) = sqlx::query_as(
        "select count(*) from bill where state = 'abandoned' and updated_ms >= $1 and updated_ms < $2",
    )
    .bind(from_ms)
    .bind(to_ms)
    .fetch_one(db.pool())
    .await?;
    Ok(u32::try_from(n).unwrap_or(u32::MAX))
}
