//! Refunds of paid bills: record one (idempotent on `refund_id`), list a bill's, and put
//! together a refund's receipt.
//!
//! The rules are `domain::refund`'s; the transaction that makes them hold against racing
//! requests is `db::refunds::record`'s. A paid bill is retired from the bill writer (it never
//! changes again), so a refund does not go through the writer: it writes its own rows, in its
//! own transaction, after locking the bill's row.
//!
//! # Idempotency
//! The `refund_id` is looked up first: a retry (the same bill, lines, reason, method and till)
//! answers the stored refund, also after a restart; the same id for anything else is
//! [`RefundsError::IdUsed`] (409). A retry racing its first attempt finds the first inside the
//! transaction (or by the unique key) and answers it the same way.

use crate::db::refunds::{Recorded, StoredRefund};
use crate::db::{self, Db};
use crate::domain::actor::Actor;
use crate::domain::bill::BillState;
use crate::domain::receipt::RefundReceipt;
use crate::domain::refund::{self, Refund, RefundError, RefundRequest};
use crate::domain::till_queue::TillId;
use crate::runtime::bills::{self, WriterError};
use crate::runtime::fleet::FleetError;
use crate::runtime::live::{Live, LiveError};
use crate::runtime::receipts::{StoreConfig, local_time};

/// A recorded refund as the API shows it (the same on every retry of its `refund_id`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RefundAnswer {
    /// What it gave back, how, why, by whom.
    #[serde(flatten)]
    pub refund: Refund,
    /// Its receipt's number: `GET /api/v1/refunds/{refund_id}/receipt`.
    pub receipt_number: i64,
    /// The number of the sale receipt it refunds.
    pub sale_receipt_number: i64,
    /// When it was recorded [unix ms].
    pub created_ms: i64,
}

/// Why a refund was refused, or cannot be shown.
#[derive(Debug, thiserror::Error)]
pub enum RefundsError {
    /// The refund rules refuse it (`domain::refund`).
    #[error(transparent)]
    Refund(#[from] RefundError),
    /// No bill has this id, or it cannot be read.
    #[error(transparent)]
    Bill(#[from] WriterError),
    /// The `refund_id` was used for another refund.
    #[error(
        "refund_id `{refund_id}` was already used for another refund (of bill {bill_id}): \
         a retry must repeat the same bill, lines, reason, method and till"
    )]
    IdUsed {
        /// The idempotency key.
        refund_id: String,
        /// The bill it refunded.
        bill_id: i64,
    },
    /// No refund has this id.
    #[error("refund `{0}` not found")]
    UnknownRefund(String),
    /// The request names a till the store does not have.
    #[error("till `{0}` not found")]
    UnknownTill(TillId),
    /// The living store cannot say which tills exist (no map yet).
    #[error(transparent)]
    Live(#[from] LiveError),
    /// The fleet did not answer.
    #[error(transparent)]
    Fleet(#[from] FleetError),
    /// A paid bill without its sale receipt (a bug: both are written in one transaction).
    #[error("paid bill {0} has no sale receipt")]
    NoSaleReceipt(i64),
    /// A stored time out of range.
    #[error("refund `{refund_id}`: bad time {created_ms}")]
    BadTime {
        /// The refund.
        refund_id: String,
        /// The stored time [unix ms].
        created_ms: i64,
    },
    /// The database failed.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

/// What a cashier sends: the key, what to give back, and where.
#[derive(Debug, Clone)]
pub struct NewRefund {
    /// The till's idempotency key (1–64 printable ASCII).
    pub refund_id: String,
    /// Lines, reason and method.
    pub request: RefundRequest,
    /// The till it is given at, if the request says.
    pub till: Option<TillId>,
}

async fn answer(db: &Db, stored: StoredRefund) -> Result<RefundAnswer, RefundsError> {
    let bill_id = stored.refund.bill_id;
    let sale = db::receipts::sale_of_bill(db, bill_id)
        .await?
        .ok_or(RefundsError::NoSaleReceipt(bill_id))?;
    Ok(RefundAnswer {
        refund: stored.refund,
        receipt_number: stored.receipt_number,
        sale_receipt_number: sale.number,
        created_ms: stored.created_ms,
    })
}

/// The stored refund when `new` repeats it; [`RefundsError::IdUsed`] when it is another one.
async fn retry(
    db: &Db,
    bill_id: i64,
    new: &NewRefund,
    stored: StoredRefund,
) -> Result<RefundAnswer, RefundsError> {
    if stored.refund.answers(bill_id, &new.request, new.till) {
        answer(db, stored).await
    } else {
        Err(RefundsError::IdUsed {
            refund_id: stored.refund.refund_id,
            bill_id: stored.refund.bill_id,
        })
    }
}

/// Refunds lines of paid bill `bill_id`, given by `actor` (see the module doc).
/// `Ok((answer, true))` when it was recorded now; a retry answers the first refund.
pub async fn refund(
    db: &Db,
    live: &Live,
    bill_id: i64,
    new: NewRefund,
    actor: Actor,
) -> Result<(RefundAnswer, bool), RefundsError> {
    refund::check_refund_id(&new.refund_id)?;
    refund::check_request(&new.request)?;
    if let Some(stored) = db::refunds::find(db, &new.refund_id).await? {
        return Ok((retry(db, bill_id, &new, stored).await?, false));
    }
    let bill = bills::stored(db, bill_id).await?;
    if bill.view.state != BillState::Paid {
        return Err(RefundError::NotPaid(bill.view.state).into());
    }
    if let Some(till) = new.till {
        let snapshot = live.fleet()?.snapshot().await?;
        if !snapshot.tills.iter().any(|t| t.id == till) {
            return Err(RefundsError::UnknownTill(till));
        }
    }
    let recorded = db::refunds::record(db, bill_id, &new.refund_id, db::now_ms(), |prior| {
        let plan = refund::plan(&bill.view, prior, &new.request)?;
        Ok::<_, RefundError>(Refund {
            refund_id: new.refund_id.clone(),
            bill_id,
            method: new.request.method,
            reason: new.request.reason.trim().to_owned(),
            lines: plan.lines,
            amount_minor: plan.total_minor,
            vat: plan.vat,
            till: new.till,
            actor: Some(actor.clone()),
        })
    })
    .await?;
    match recorded {
        Recorded::New(stored) => {
            tracing::info!(
                bill.id = bill_id,
                refund.amount_minor = stored.refund.amount_minor.0,
                refund.method = stored.refund.method.as_str(),
                receipt.number = stored.receipt_number,
                "refund recorded"
            );
            Ok((answer(db, stored).await?, true))
        }
        Recorded::Existing(stored) => Ok((retry(db, bill_id, &new, stored).await?, false)),
        Recorded::Refused(e) => Err(e.into()),
        Recorded::NotPaid => {
            let state = bills::stored(db, bill_id).await?.view.state;
            Err(RefundError::NotPaid(state).into())
        }
    }
}

/// Every refund of bill `bill_id`, in receipt order (404 for an unknown bill).
pub async fn of_bill(db: &Db, bill_id: i64) -> Result<Vec<RefundAnswer>, RefundsError> {
    bills::stored(db, bill_id).await?;
    let mut out = Vec::new();
    for stored in db::refunds::of_bill(db, bill_id).await? {
        out.push(answer(db, stored).await?);
    }
    Ok(out)
}

/// The receipt of refund `refund_id`, naming the sale it refunds.
pub async fn receipt(
    db: &Db,
    store: &StoreConfig,
    refund_id: &str,
) -> Result<RefundReceipt, RefundsError> {
    let stored = db::refunds::find(db, refund_id)
        .await?
        .ok_or_else(|| RefundsError::UnknownRefund(refund_id.to_owned()))?;
    let bill_id = stored.refund.bill_id;
    let bill = bills::stored(db, bill_id).await?;
    let sale = db::receipts::sale_of_bill(db, bill_id)
        .await?
        .ok_or(RefundsError::NoSaleReceipt(bill_id))?;
    let time = |ms: i64| {
        local_time(store, ms).ok_or_else(|| RefundsError::BadTime {
            refund_id: refund_id.to_owned(),
            created_ms: ms,
        })
    };
    Ok(RefundReceipt {
        number: stored.receipt_number,
        issued: time(stored.created_ms)?,
        sale_number: sale.number,
        sale_issued: time(sale.created_ms)?,
        trolley: bill.trolley,
        currency: bill.view.currency,
        refund: stored.refund,
    })
}
