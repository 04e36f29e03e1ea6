//! What each runtime service's refusal means in HTTP: one `From<…> for ApiError` per error
//! type, one match each, so the statuses live in `http` and nowhere else.
//!
//! The rule of thumb: an unknown id is 404, a refusal because of the current state is 409, a
//! request that can never succeed is 422, a service that cannot take it now is 503, a bug or
//! a corrupt record is 500. Database failures go through `From<sqlx::Error> for ApiError`
//! (unique violation 409, busy 503, …), so every route answers them alike. A message shown in
//! a `detail` is the runtime error's own text unless the match says otherwise.

use axum::http::StatusCode;

use super::error::ApiError;
use crate::domain::bill::{BillError, BillErrorKind};
use crate::domain::gtin::{CodeError, CodeErrorKind};
use crate::domain::till_queue::QueueError;
use crate::runtime::audit::AuditError;
use crate::runtime::bills::WriterError;
use crate::runtime::catalogue::CatalogueError;
use crate::runtime::devices::DeviceError;
use crate::runtime::fleet::FleetError;
use crate::runtime::live::LiveError;
use crate::runtime::sessions::SessionError;
use crate::runtime::shop::ShopError;

impl From<CodeError> for ApiError {
    fn from(e: CodeError) -> Self {
        match e.kind() {
            CodeErrorKind::Malformed
            | CodeErrorKind::BadCheckDigit
            | CodeErrorKind::NotAProduct => ApiError::Invalid(e.to_string()),
        }
    }
}

impl From<CatalogueError> for ApiError {
    fn from(e: CatalogueError) -> Self {
        match e {
            CatalogueError::UnknownProduct(gtin) => ApiError::not_found("product", gtin),
            CatalogueError::Code(c) => c.into(),
            CatalogueError::Db(d) => d.into(),
            e @ (CatalogueError::CodeTooLong
            | CatalogueError::NotOnSale(_)
            | CatalogueError::SoldByWeight(_)
            | CatalogueError::ZeroWeight
            | CatalogueError::PriceOutOfRange
            | CatalogueError::SoldPerPiece(_)) => ApiError::Invalid(e.to_string()),
        }
    }
}

impl From<DeviceError> for ApiError {
    fn from(e: DeviceError) -> Self {
        match e {
            DeviceError::UnknownTrolley(n) => ApiError::not_found("trolley", n),
            DeviceError::UnknownDevice(id) => ApiError::not_found("device", id),
            e @ DeviceError::TrolleyExists(_) => ApiError::Conflict(e.to_string()),
            e @ (DeviceError::BadTrolleyNumber
            | DeviceError::NeedsTrolley(_)
            | DeviceError::NotBound(_)) => ApiError::Invalid(e.to_string()),
            e @ DeviceError::BadStoredRole(_) => ApiError::Internal(e.into()),
            DeviceError::Db(d) => d.into(),
        }
    }
}

impl From<SessionError> for ApiError {
    fn from(e: SessionError) -> Self {
        match e {
            e @ (SessionError::BadUsername | SessionError::BadPassword(_)) => {
                ApiError::Invalid(e.to_string())
            }
            SessionError::TooManyFailures { retry_after_s, .. } => ApiError::Limited {
                status: StatusCode::TOO_MANY_REQUESTS,
                detail: e.to_string(),
                retry_after_s,
            },
            SessionError::WrongLogin => ApiError::Unauthorized,
            e @ SessionError::CreatedConcurrently(_) => ApiError::Conflict(e.to_string()),
            SessionError::UnknownCashier(username) => ApiError::not_found("cashier", username),
            e @ (SessionError::Hashing(_) | SessionError::Blocking(_)) => {
                ApiError::Internal(e.into())
            }
            SessionError::Db(d) => d.into(),
        }
    }
}

impl From<BillError> for ApiError {
    fn from(e: BillError) -> Self {
        match e.kind() {
            BillErrorKind::Conflict => ApiError::Conflict(e.to_string()),
            BillErrorKind::Invalid => ApiError::Invalid(e.to_string()),
        }
    }
}

impl From<WriterError> for ApiError {
    fn from(e: WriterError) -> Self {
        match e {
            WriterError::Bill(b) => b.into(),
            WriterError::Item(c) => c.into(),
            e @ (WriterError::NotRunning | WriterError::NotSaved(_)) => {
                ApiError::Unavailable(e.to_string())
            }
            WriterError::UnknownBill(id) => ApiError::not_found("bill", id),
            e @ WriterError::Overflow => ApiError::Internal(e.into()),
            WriterError::Corrupt(e) => ApiError::Internal(e),
            WriterError::Db(d) => d.into(),
        }
    }
}

impl From<AuditError> for ApiError {
    fn from(e: AuditError) -> Self {
        match e {
            e @ AuditError::UnreadableEntry { .. } => ApiError::Internal(e.into()),
            AuditError::Bills(w) => w.into(),
            AuditError::Db(d) => d.into(),
        }
    }
}

/// Unknown ids 404, illegal steps 409, bad maps 422, shutdown 503.
impl From<FleetError> for ApiError {
    fn from(e: FleetError) -> Self {
        match e {
            FleetError::UnknownTrolley(n) => ApiError::not_found("trolley", n),
            FleetError::Queue(QueueError::UnknownTill(t)) => ApiError::not_found("till", t),
            FleetError::Map(m) => ApiError::Invalid(m.to_string()),
            e @ FleetError::TillsChanged(_) => ApiError::Invalid(e.to_string()),
            FleetError::BadPosition => ApiError::Invalid("position is not a finite point".into()),
            FleetError::Closed => ApiError::Unavailable("the store is shutting down".into()),
            e @ (FleetError::DuplicateTrolley(_)
            | FleetError::Trip(_)
            | FleetError::Queue(_)
            | FleetError::NobodyAtTill(_)) => ApiError::Conflict(e.to_string()),
        }
    }
}

impl From<LiveError> for ApiError {
    fn from(e: LiveError) -> Self {
        match e {
            e @ LiveError::NoMap => {
                ApiError::Conflict(format!("{e}: an admin must PUT /api/v1/map first"))
            }
            e @ LiveError::TrolleyOutOfRange(_) => ApiError::Invalid(e.to_string()),
            LiveError::Fleet(f) => f.into(),
        }
    }
}

impl From<ShopError> for ApiError {
    fn from(e: ShopError) -> Self {
        match e {
            ShopError::UnknownTrolley(n) => ApiError::not_found("trolley", n),
            ShopError::UnknownTill(t) => ApiError::not_found("till", t),
            e @ (ShopError::NoOpenTill
            | ShopError::TrolleyBusy(_)
            | ShopError::NotAtTill { .. }
            | ShopError::NotReadyForPickup { .. }
            | ShopError::NotCancellable { .. }
            | ShopError::NothingToCancel { .. }
            | ShopError::NotReturnable { .. }
            | ShopError::PaymentIdUsed { .. }) => ApiError::Conflict(e.to_string()),
            e @ (ShopError::BadScanId(_)
            | ShopError::BadPaymentId
            | ShopError::NegativeAmount
            | ShopError::TenderedByCard
            | ShopError::ShortTender { .. }
            | ShopError::PaymentForUnknownTrolley(_)
            | ShopError::NotInStore(_)
            | ShopError::WrongAmount { .. }) => ApiError::Invalid(e.to_string()),
            e @ (ShopError::CorruptPayment { .. } | ShopError::LostPayment(_)) => {
                ApiError::Internal(e.into())
            }
            ShopError::Live(l) => l.into(),
            ShopError::Fleet(f) => f.into(),
            ShopError::Bills(w) => w.into(),
            ShopError::Db(d) => d.into(),
        }
    }
}

// --- Receipts (engineer "receipts").
impl From<crate::runtime::receipts::ReceiptsError> for ApiError {
    fn from(e: crate::runtime::receipts::ReceiptsError) -> Self {
        use crate::runtime::receipts::ReceiptsError;
        match e {
            ReceiptsError::Bill(b) => b.into(),
            e @ ReceiptsError::NotPaid(_) => ApiError::Conflict(e.to_string()),
            e @ (ReceiptsError::Missing(_) | ReceiptsError::BadTime { .. }) => {
                ApiError::Internal(e.into())
            }
            ReceiptsError::Db(d) => d.into(),
        }
    }
}

// --- Refunds (issue 13).
impl From<crate::domain::refund::RefundError> for ApiError {
    fn from(e: crate::domain::refund::RefundError) -> Self {
        use crate::domain::refund::{RefundError, RefundErrorKind};
        match (e.kind(), e) {
            (_, e @ RefundError::Overflow) => ApiError::Internal(e.into()),
            (RefundErrorKind::Conflict, e) => ApiError::Conflict(e.to_string()),
            (RefundErrorKind::Invalid, e) => ApiError::Invalid(e.to_string()),
        }
    }
}

impl From<crate::runtime::refunds::RefundsError> for ApiError {
    fn from(e: crate::runtime::refunds::RefundsError) -> Self {
        use crate::runtime::refunds::RefundsError;
        match e {
            RefundsError::Refund(r) => r.into(),
            RefundsError::Bill(b) => b.into(),
            e @ RefundsError::IdUsed { .. } => ApiError::Conflict(e.to_string()),
            RefundsError::UnknownRefund(id) => ApiError::not_found("refund", id),
            RefundsError::UnknownTill(t) => ApiError::not_found("till", t),
            RefundsError::Live(l) => l.into(),
            RefundsError::Fleet(f) => f.into(),
            e @ (RefundsError::NoSaleReceipt(_) | RefundsError::BadTime { .. }) => {
                ApiError::Internal(e.into())
            }
            RefundsError::Db(d) => d.into(),
        }
    }
}

// --- The day's report (issue 13).
impl From<crate::runtime::reports::ReportsError> for ApiError {
    fn from(e: crate::runtime::reports::ReportsError) -> Self {
        use crate::runtime::reports::ReportsError;
        match e {
            e @ ReportsError::BadDay(_) => ApiError::Invalid(e.to_string()),
            ReportsError::Bill(b) => b.into(),
            e @ (ReportsError::Orphan(_) | ReportsError::Overflow(_)) => {
                ApiError::Internal(e.into())
            }
            ReportsError::Db(d) => d.into(),
        }
    }
}

impl From<crate::runtime::map::MapUpdateError> for ApiError {
    fn from(e: crate::runtime::map::MapUpdateError) -> Self {
        use crate::runtime::map::MapUpdateError as E;
        match e {
            E::Invalid(m) => ApiError::Invalid(m.to_string()),
            E::Db(d) => d.into(),
            e @ E::Closed => ApiError::Unavailable(e.to_string()),
        }
    }
}

impl From<crate::runtime::simulations::SimError> for ApiError {
    fn from(e: crate::runtime::simulations::SimError) -> Self {
        use crate::runtime::simulations::SimError as E;
        match e {
            E::Plan(p) => ApiError::Invalid(p.to_string()),
            e @ E::Busy(_) => ApiError::Unavailable(e.to_string()),
            e @ E::Failed(_) => ApiError::Internal(e.into()),
        }
    }
}

#[cfg(test)]
mod tests {
    //! The mappings whose status, text or headers http supplies rather than the runtime error,
    //! checked as a client sees them. The rest is covered route by route in tests/api.

    use axum::http::header::RETRY_AFTER;
    use axum::response::IntoResponse;

    use super::*;
    use crate::domain::gtin::Gtin;

    async fn answer(e: impl Into<ApiError>) -> (u16, Option<String>, Option<String>) {
        let r = e.into().into_response();
        let status = r.status().as_u16();
        let retry = r
            .headers()
            .get(RETRY_AFTER)
            .map(|v| v.to_str().unwrap().to_owned());
        let bytes = axum::body::to_bytes(r.into_body(), 1 << 16).await.unwrap();
        let body: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        let detail = body["detail"].as_str().map(str::to_owned);
        (status, detail, retry)
    }

    #[tokio::test]
    async fn http_adds_what_the_runtime_does_not_say() {
        let (s, d, _) = answer(LiveError::NoMap).await;
        assert_eq!(s, 409);
        assert_eq!(
            d.as_deref(),
            Some(
                "the store has no map yet, so no trolley can drive: an admin must PUT /api/v1/map first"
            )
        );
        let (s, d, _) = answer(FleetError::BadPosition).await;
        assert_eq!(
            (s, d.as_deref()),
            (422, Some("position is not a finite point"))
        );
        let (s, d, _) = answer(SessionError::WrongLogin).await;
        assert_eq!(
            (s, d.as_deref()),
            (401, Some("a valid bearer token is required"))
        );
    }

    #[tokio::test]
    async fn a_login_lockout_is_429_with_retry_after() {
        let e = SessionError::TooManyFailures {
            on: "on this account",
            retry_after_s: 3,
        };
        let (s, d, retry) = answer(e).await;
        assert_eq!(s, 429);
        assert_eq!(
            d.as_deref(),
            Some("too many failed logins on this account; try again in 3 s")
        );
        assert_eq!(retry.as_deref(), Some("3"));
    }

    #[tokio::test]
    async fn nested_errors_keep_their_meaning() {
        let gtin = Gtin::parse("4006381333931").unwrap();
        let unknown = ShopError::Bills(WriterError::Item(CatalogueError::UnknownProduct(gtin)));
        let (s, d, _) = answer(unknown).await;
        assert_eq!(
            (s, d.as_deref()),
            (404, Some("product `04006381333931` not found"))
        );
        let (s, d, _) = answer(ShopError::Fleet(FleetError::Closed)).await;
        assert_eq!((s, d), (503, None), "5xx carry no detail");
        let (s, d, _) = answer(AuditError::Bills(WriterError::NotSaved("bill"))).await;
        assert_eq!((s, d), (503, None));
        let (s, d, _) = answer(DeviceError::TrolleyExists(4)).await;
        assert_eq!((s, d.as_deref()), (409, Some("trolley 4 already exists")));
    }

    #[tokio::test]
    async fn a_busy_planner_and_a_closing_map_are_unavailable() {
        use crate::runtime::map::MapUpdateError;
        use crate::runtime::simulations::SimError;
        let (s, d, _) = answer(SimError::Busy(2)).await;
        assert_eq!((s, d), (503, None));
        let (s, d, _) = answer(MapUpdateError::Closed).await;
        assert_eq!((s, d), (503, None));
        let (s, _, _) = answer(MapUpdateError::Db(sqlx::Error::PoolClosed)).await;
        assert_eq!(s, 503, "as every route answers a closed pool");
    }
}
