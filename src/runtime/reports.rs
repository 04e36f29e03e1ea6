//! The day's report (`domain::report`), from what the database holds: that day's receipts in
//! the store's time zone, each sale's bill (replayed from its log) and each refund as stored.

use crate::db::{self, Db};
use crate::domain::actor::Actor;
use crate::domain::money::Overflow;
use crate::domain::report::{self, DayReport, Refunded, Sale};
use crate::runtime::bills::{self, WriterError};
use crate::runtime::receipts::StoreConfig;

/// Why there is no report.
#[derive(Debug, thiserror::Error)]
pub enum ReportsError {
    /// The day does not exist in the store's time zone, or lies out of range.
    #[error("{0}: no such day in the store's time zone")]
    BadDay(String),
    /// A receipt's bill cannot be read.
    #[error(transparent)]
    Bill(#[from] WriterError),
    /// A receipt without what it records (a bug: both are written in one transaction).
    #[error("receipt {0} records nothing the database has")]
    Orphan(i64),
    /// The day's money does not fit.
    #[error(transparent)]
    Overflow(#[from] Overflow),
    /// The database failed.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

/// The first and the last instant of `date` in `store`'s zone, as `[from, to)` [unix ms].
pub fn day_window(
    store: &StoreConfig,
    date: jiff::civil::Date,
) -> Result<(i64, i64), ReportsError> {
    let bad = || ReportsError::BadDay(date.to_string());
    let start = date
        .to_zoned_datetime(store.time_zone.clone())
        .map_err(|_| bad())?
        .timestamp()
        .as_millisecond();
    let end = date
        .tomorrow()
        .and_then(|d| d.to_zoned_datetime(store.time_zone.clone()))
        .map_err(|_| bad())?
        .timestamp()
        .as_millisecond();
    Ok((start, end))
}

/// The report of `date`, a day in the store's time zone.
pub async fn day(
    db: &Db,
    store: &StoreConfig,
    date: jiff::civil::Date,
) -> Result<DayReport, ReportsError> {
    let (from, to) = day_window(store, date)?;
    let mut sales = Vec::new();
    let mut refunds = Vec::new();
    for r in db::receipts::between(db, from, to).await? {
        match r.kind.as_str() {
            "sale" => {
                let bill = bills::stored(db, r.bill_id).await?.view;
                let payment = bill
                    .payment
                    .as_ref()
                    .ok_or(ReportsError::Orphan(r.number))?;
                let (voids, cashier_voids) = db::receipts::voids_of_bill(db, r.bill_id).await?;
                sales.push(Sale {
                    number: r.number,
                    till: payment.till,
                    method: payment.method.clone(),
                    cashier: Actor::name_of(payment.actor.as_ref()),
                    total_minor: bill.total_minor,
                    vat: bill.vat.clone(),
                    items: bill.item_count,
                    voids,
                    cashier_voids,
                });
            }
            _ => {
                let id = r
                    .source_id
                    .as_deref()
                    .ok_or(ReportsError::Orphan(r.number))?;
                let stored = db::refunds::find(db, id)
                    .await?
                    .ok_or(ReportsError::Orphan(r.number))?;
                let f = stored.refund;
                refunds.push(Refunded {
                    number: r.number,
                    till: f.till,
                    method: f.method.as_str().to_owned(),
                    cashier: Actor::name_of(f.actor.as_ref()),
                    amount_minor: f.amount_minor,
                    vat: f.vat,
                });
            }
        }
    }
    let abandoned = db::bills::abandoned_between(db, from, to).await?;
    Ok(report::day(
        &date.to_string(),
        store.time_zone.iana_name().unwrap_or("UTC"),
        &sales,
        &refunds,
        abandoned,
    )?)
}
