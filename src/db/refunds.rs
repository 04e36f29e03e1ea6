//! Refunds (migration 0007): recorded in ONE transaction with their receipt, read back whole.
//!
//! [`record`] locks the bill's row first (`update bill set state = state where id = $1 and
//! state = 'paid'`), so two refunds of one bill take turns: on PostgreSQL the second waits on
//! the row lock and, under read committed, each of its later statements sees the first's
//! commit; on SQLite the first write takes the database's write lock (`busy_timeout` waits for
//! it). Only then does it read what the bill's lines gave back before and let the caller decide
//! (`domain::refund::plan`), so no line is ever refunded beyond what was sold, however the
//! requests race. The receipt number is taken last (`db::receipts::issue`, the store's counter
//! row), so the counter is held for the shortest time; a refusal or a rollback gives it back.
//!
//! Rejected: checking in the handler and inserting after (two racing refunds both pass the
//! check), a `serializable` transaction (PostgreSQL would refuse one racer with a
//! serialization failure the caller must retry; the row lock makes it wait instead), and a
//! mutex in the process (it holds for one server only, and not across the database's own
//! writers).

use sqlx::{Any, Transaction};

use super::Db;
use super::receipts::{self, Kind, STORE};
use crate::domain::actor::Actor;
use crate::domain::bill::{Method, VatGroup};
use crate::domain::money::{Minor, VatRate};
use crate::domain::refund::{Prior, Refund, RefundLine};

/// A refund as stored, with its receipt.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredRefund {
    /// What it gave back.
    pub refund: Refund,
    /// Its receipt's number (the store's one sequence).
    pub receipt_number: i64,
    /// When it was committed [unix ms].
    pub created_ms: i64,
}

/// What [`record`] did.
#[derive(Debug)]
pub enum Recorded<E> {
    /// Written now, with its receipt.
    New(StoredRefund),
    /// The `refund_id` was recorded before (a retry, or another refund under that id):
    /// nothing written.
    Existing(StoredRefund),
    /// The bill is not paid: nothing written.
    NotPaid,
    /// The caller's decision refused it: nothing written.
    Refused(E),
}

const LOCK_BILL: &str = "update bill set state = state where id = $1 and state = 'paid'";
const EXISTS: &str = "select bill_id from refund where refund_id = $1";
const PRIOR: &str = "select line, quantity, amount_minor from refund_line where bill_id = $1";
const INSERT: &str = "insert into refund \
     (refund_id, bill_id, method, amount_minor, reason, till, actor, created_ms) \
     values ($1, $2, $3, $4, $5, $6, $7, $8)";
const INSERT_LINE: &str = "insert into refund_line \
     (refund_id, bill_id, line, quantity, amount_minor, vat_rate_bp, name, weight_g, \
     unit_price_minor, position) values ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)";
const INSERT_VAT: &str = "insert into refund_vat \
     (refund_id, vat_rate_bp, gross_minor, vat_minor, net_minor) values ($1, $2, $3, $4, $5)";
const FIND: &str = "select f.refund_id, f.bill_id, f.method, f.amount_minor, f.reason, f.till, \
     f.actor, f.created_ms, r.number from refund f \
     join receipt r on r.store = $2 and r.kind = 'refund' and r.source_id = f.refund_id \
     where f.refund_id = $1";
const LINES: &str = "select line, name, quantity, weight_g, unit_price_minor, amount_minor, \
     vat_rate_bp from refund_line where refund_id = $1 order by position";
const VAT: &str = "select vat_rate_bp, gross_minor, vat_minor, net_minor from refund_vat \
     where refund_id = $1 order by vat_rate_bp";
const OF_BILL: &str = "select f.refund_id from refund f \
     join receipt r on r.store = $2 and r.kind = 'refund' and r.source_id = f.refund_id \
     where f.bill_id = $1 order by r.number";

type RefundRow = (
    String,
    i64,
    String,
    i64,
    String,
    Option<i64>,
    Option<String>,
    i64,
    i64,
);
type LineRow = (i64, String, i64, Option<i64>, Option<i64>, i64, i64);

/// A stored value this code would never have written.
fn corrupt(what: String) -> sqlx::Error {
    sqlx::Error::Decode(what.into())
}

fn small(v: i64, what: &str) -> Result<u32, sqlx::Error> {
    u32::try_from(v).map_err(|_| corrupt(format!("refund {what} {v} out of range")))
}

fn rate(bp: i64) -> Result<VatRate, sqlx::Error> {
    VatRate::new(bp).map_err(|e| corrupt(format!("refund VAT rate {bp}: {e}")))
}

/// Records a refund of paid bill `bill_id` under `refund_id` (see the module doc): `decide`
/// gets what the bill's lines gave back before, inside the transaction, and answers the
/// refund to write (its `refund_id` and `bill_id` must be these) or why not.
pub async fn record<E>(
    db: &Db,
    bill_id: i64,
    refund_id: &str,
    now_ms: i64,
    decide: impl FnOnce(&[Prior]) -> Result<Refund, E>,
) -> Result<Recorded<E>, sqlx::Error> {
    let mut tx: Transaction<'_, Any> = db.pool().begin().await?;
    match attempt(&mut tx, bill_id, refund_id, now_ms, decide).await {
        Ok(Ok(())) => {}
        Ok(Err(outcome)) => {
            tx.rollback().await?;
            return match outcome {
                Early::NotPaid => Ok(Recorded::NotPaid),
                Early::Refused(e) => Ok(Recorded::Refused(e)),
                Early::Exists => existing(db, refund_id).await,
            };
        }
        Err(sqlx::Error::Database(d)) if d.is_unique_violation() => {
            // The same id on another bill, committed by a racing request after our check.
            drop(tx);
            return existing(db, refund_id).await;
        }
        Err(e) => return Err(e),
    }
    match tx.commit().await {
        Ok(()) => {}
        Err(sqlx::Error::Database(d)) if d.is_unique_violation() => {
            return existing(db, refund_id).await;
        }
        Err(e) => return Err(e),
    }
    let stored = find(db, refund_id)
        .await?
        .ok_or_else(|| corrupt(format!("refund `{refund_id}` not found after its commit")))?;
    Ok(Recorded::New(stored))
}

async fn existing<E>(db: &Db, refund_id: &str) -> Result<Recorded<E>, sqlx::Error> {
    let stored = find(db, refund_id).await?.ok_or_else(|| {
        corrupt(format!(
            "refund `{refund_id}` exists but cannot be read with its receipt"
        ))
    })?;
    Ok(Recorded::Existing(stored))
}

/// Why [`attempt`] stopped before writing.
enum Early<E> {
    NotPaid,
    Exists,
    Refused(E),
}

async fn attempt<E>(
    tx: &mut Transaction<'_, Any>,
    bill_id: i64,
    refund_id: &str,
    now_ms: i64,
    decide: impl FnOnce(&[Prior]) -> Result<Refund, E>,
) -> Result<Result<(), Early<E>>, sqlx::Error> {
    let locked = sqlx::query(LOCK_BILL)
        .bind(bill_id)
        .execute(&mut **tx)
        .await?;
    if locked.rows_affected() == 0 {
        return Ok(Err(Early::NotPaid));
    }
    let exists: Option<(i64,)> = sqlx::query_as(EXISTS)
        .bind(refund_id.to_owned())
        .fetch_optional(&mut **tx)
        .await?;
    if exists.is_some() {
        return Ok(Err(Early::Exists));
    }
    let rows: Vec<(i64, i64, i64)> = sqlx::query_as(PRIOR)
        .bind(bill_id)
        .fetch_all(&mut **tx)
        .await?;
    let prior = rows
        .into_iter()
        .map(|(line, quantity, amount)| {
            Ok(Prior {
                line: small(line, "line")?,
                quantity: small(quantity, "quantity")?,
                amount_minor: Minor(amount),
            })
        })
        .collect::<Result<Vec<_>, sqlx::Error>>()?;
    let refund = match decide(&prior) {
        Ok(r) => r,
        Err(e) => return Ok(Err(Early::Refused(e))),
    };
    if refund.refund_id != refund_id || refund.bill_id != bill_id {
        return Err(corrupt(format!(
            "refund `{}` of bill {} decided for `{refund_id}` of bill {bill_id}",
            refund.refund_id, refund.bill_id
        )));
    }
    let actor = refund
        .actor
        .as_ref()
        .map(serde_json::to_string)
        .transpose()
        .map_err(|e| corrupt(format!("refund actor: {e}")))?;
    sqlx::query(INSERT)
        .bind(refund_id.to_owned())
        .bind(bill_id)
        .bind(refund.method.as_str())
        .bind(refund.amount_minor.0)
        .bind(refund.reason.clone())
        .bind(refund.till.map(i64::from))
        .bind(actor)
        .bind(now_ms)
        .execute(&mut **tx)
        .await?;
    for (position, l) in refund.lines.iter().enumerate() {
        sqlx::query(INSERT_LINE)
            .bind(refund_id.to_owned())
            .bind(bill_id)
            .bind(i64::from(l.line))
            .bind(i64::from(l.quantity))
            .bind(l.amount_minor.0)
            .bind(i64::from(l.vat_rate_bp.bp()))
            .bind(l.name.clone())
            .bind(l.weight_g.map(i64::from))
            .bind(l.unit_price_minor.map(|m| m.0))
            .bind(position as i64)
            .execute(&mut **tx)
            .await?;
    }
    for g in &refund.vat {
        sqlx::query(INSERT_VAT)
            .bind(refund_id.to_owned())
            .bind(i64::from(g.vat_rate_bp.bp()))
            .bind(g.gross_minor.0)
            .bind(g.vat_minor.0)
            .bind(g.net_minor.0)
            .execute(&mut **tx)
            .await?;
    }
    receipts::issue(tx, Kind::Refund, bill_id, Some(refund_id), now_ms).await?;
    Ok(Ok(()))
}

/// The refund recorded under `refund_id`, with its receipt number.
pub async fn find(db: &Db, refund_id: &str) -> Result<Option<StoredRefund>, sqlx::Error> {
    let Some(row): Option<RefundRow> = sqlx::query_as(FIND)
        .bind(refund_id.to_owned())
        .bind(STORE)
        .fetch_optional(db.pool())
        .await?
    else {
        return Ok(None);
    };
    let (refund_id, bill_id, method, amount, reason, till, actor, created_ms, number) = row;
    let lines: Vec<LineRow> = sqlx::query_as(LINES)
        .bind(refund_id.clone())
        .fetch_all(db.pool())
        .await?;
    let vat: Vec<(i64, i64, i64, i64)> = sqlx::query_as(VAT)
        .bind(refund_id.clone())
        .fetch_all(db.pool())
        .await?;
    let lines = lines
        .into_iter()
        .map(|(line, name, quantity, weight_g, unit_price, amount, bp)| {
            Ok(RefundLine {
                line: small(line, "line")?,
                name,
                quantity: small(quantity, "quantity")?,
                weight_g: weight_g.map(|g| small(g, "weight")).transpose()?,
                unit_price_minor: unit_price.map(Minor),
                amount_minor: Minor(amount),
                vat_rate_bp: rate(bp)?,
            })
        })
        .collect::<Result<Vec<_>, sqlx::Error>>()?;
    let vat = vat
        .into_iter()
        .map(|(bp, gross, vat, net)| {
            Ok(VatGroup {
                vat_rate_bp: rate(bp)?,
                gross_minor: Minor(gross),
                vat_minor: Minor(vat),
                net_minor: Minor(net),
            })
        })
        .collect::<Result<Vec<_>, sqlx::Error>>()?;
    let method = Method::parse(&method)
        .ok_or_else(|| corrupt(format!("refund `{refund_id}`: method `{method}`")))?;
    let actor: Option<Actor> = actor
        .map(|a| serde_json::from_str(&a))
        .transpose()
        .map_err(|e| corrupt(format!("refund `{refund_id}`: actor: {e}")))?;
    Ok(Some(StoredRefund {
        refund: Refund {
            refund_id,
            bill_id,
            method,
            reason,
            lines,
            amount_minor: Minor(amount),
            vat,
            till: till.map(|t| small(t, "till")).transpose()?,
            actor,
        },
        receipt_number: number,
        created_ms,
    }))
}

/// Every refund of bill `bill_id`, in receipt order.
pub async fn of_bill(db: &Db, bill_id: i64) -> Result<Vec<StoredRefund>, sqlx::Error> {
    let ids: Vec<(String,)> = sqlx::query_as(OF_BILL)
        .bind(bill_id)
        .bind(STORE)
        .fetch_all(db.pool())
        .await?;
    let mut out = Vec::with_capacity(ids.len());
    for (id,) in ids {
        if let Some(r) = find(db, &id).await? {
            out.push(r);
        }
    }
    Ok(out)
}
