//! Receipts and their number sequence (migration 0006).
//!
//! A receipt takes its number inside the transaction that writes what it is the receipt of
//! ([`issue`] takes that transaction): `update … returning` on the store's counter row. On
//! PostgreSQL the row lock makes concurrent transactions take numbers one after the other (the
//! second waits for the first to commit or roll back); on SQLite the database's write lock does.
//! A rollback or a crash before the commit takes the number back with the rest, so the numbers
//! have no gap and no repeat. Rejected: `max(number) + 1` (two PostgreSQL transactions under
//! read committed both read the same max; it would need a table lock) and a sequence (a rolled
//! back `nextval` is never given back: gaps).

use sqlx::{Any, Transaction};

use super::Db;

/// The store this server runs (one store per server; the counter has a row per store so that
/// a chain's database could hold several).
pub const STORE: i64 = 1;

/// A receipt of a sale or a refund.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The payment of a bill.
    Sale,
    /// Money given back on a bill (the receipt names the bill of the sale).
    Refund,
}

impl Kind {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Sale => "sale",
            Kind::Refund => "refund",
        }
    }
}

/// A stored receipt.
#[derive(Debug, Clone, PartialEq, Eq, sqlx::FromRow)]
pub struct ReceiptRow {
    /// Its number in the store's sequence, from 1.
    pub number: i64,
    /// `sale` or `refund`.
    pub kind: String,
    /// The bill it is about.
    pub bill_id: i64,
    /// When it was issued (the commit of what it records) [unix ms].
    pub created_ms: i64,
}

const NEXT: &str = "update receipt_counter set last_number = last_number + 1 where store = $1 returning last_number";
const INSERT: &str = "insert into receipt (store, number, kind, bill_id, source_id, created_ms) \
     values ($1, $2, $3, $4, $5, $6)";
const SALE_OF_BILL: &str = "select number, kind, bill_id, created_ms from receipt \
     where store = $1 and bill_id = $2 and kind = 'sale'";
const SALE_OF_PAYMENT: &str =
    "select number from receipt where store = $1 and kind = 'sale' and source_id = $2";

/// Takes the next number of `store` and records a receipt of `kind` for `bill_id` in `tx`;
/// returns the number. `source_id` is the idempotency key of what it records (the sale's
/// `payment_id`). Only valid until `tx` commits: a rollback gives the number back.
pub async fn issue(
    tx: &mut Transaction<'_, Any>,
    kind: Kind,
    bill_id: i64,
    source_id: Option<&str>,
    now_ms: i64,
) -> Result<i64, sqlx::Error> {
    let (number,): (i64,) = sqlx::query_as(NEXT)
        .bind(STORE)
        .fetch_one(&mut **tx)
        .await?;
    sqlx::query(INSERT)
        .bind(STORE)
        .bind(number)
        .bind(kind.as_str())
        .bind(bill_id)
        .bind(source_id.map(str::to_owned))
        .bind(now_ms)
        .execute(&mut **tx)
        .await?;
    Ok(number)
}

/// The sale receipt of bill `bill_id`, if it is paid.
pub async fn sale_of_bill(db: &Db, bill_id: i64) -> Result<Option<ReceiptRow>, sqlx::Error> {
    sqlx::query_as(SALE_OF_BILL)
        .bind(STORE)
        .bind(bill_id)
        .fetch_optional(db.pool())
        .await
}

/// The number of the sale receipt of payment `payment_id`, if it was recorded.
pub async fn number_of_payment(db: &Db, payment_id: &str) -> Result<Option<i64>, sqlx::Error> {
    let row: Option<(i64,)> = sqlx::query_as(SALE_OF_PAYMENT)
        .bind(STORE)
        .bind(payment_id)
        .fetch_optional(db.pool())
        .await?;
    Ok(row.map(|(n,)| n))
}

/// A receipt of a day, for the day's report.
#[derive(Debug, Clone, PartialEq, Eq, sqlx::FromRow)]
pub struct DayReceipt {
    /// Its number.
    pub number: i64,
    /// `sale` or `refund`.
    pub kind: String,
    /// The bill it is about.
    pub bill_id: i64,
    /// What it records: the sale's `payment_id`, the refund's `refund_id`.
    pub source_id: Option<String>,
}

const BETWEEN: &str = "select number, kind, bill_id, source_id from receipt \
     where store = $1 and created_ms >= $2 and created_ms < $3 order by number";

/// Every receipt issued in `[from_ms, to_ms)`, by number.
pub async fn between(db: &Db, from_ms: i64, to_ms: i64) -> Result<Vec<DayReceipt>, sqlx::Error> {
    sqlx::query_as(BETWEEN)
        .bind(STORE)
        .bind(from_ms)
        .bind(to_ms)
        .fetch_all(db.pool())
        .await
}

const VOIDS: &str = "select kind, count(*) from bill_event \
     where bill_id = $1 and kind in ('void', 'cashier_void') group by kind";

/// How many lines of bill `bill_id` its customer voided and a cashier voided.
pub async fn voids_of_bill(db: &Db, bill_id: i64) -> Result<(u32, u32), sqlx::Error> {
    let rows: Vec<(String, i64)> = sqlx::query_as(VOIDS)
        .bind(bill_id)
        .fetch_all(db.pool())
        .await?;
    let of = |kind: &str| {
        rows.iter()
            .find(|(k, _)| k == kind)
            .map_or(0, |(_, n)| u32::try_from(*n).unwrap_or(u32::MAX))
    };
    Ok((of("void"), of("cashier_void")))
}
