//! What a scanner gun, a trolley button and a till do, as functions over [`AppState`]: the REST
//! handlers call them, and so do the simulated shoppers and cashier ([`ServiceShop`],
//! [`ServiceCashier`]), so the living demo runs exactly the code paths a real store does.
//!
//! # Checkout
//! A press freezes the bill (durably) and then asks the fleet for a till. A press on a trolley
//! that already has a till (to its queue, queued, entering, at the till) freezes nothing again
//! and answers where it is. When the fleet refuses (no open till, a trip still running) the
//! answer is 409 and the bill STAYS `submitted`: the next press (or the restart reconciliation in
//! `runtime::live`) queues it, because `Submit` on a submitted bill is a harmless repeat.
//! Rejected: asking the fleet first with a dry-run choice (the till could close between the
//! choice and the freeze, the same 409 with a bill that would then be open: two states to retry
//! from instead of one).
//!
//! # Payments
//! Idempotent on `payment_id`, also after the bill retired and after a restart: the `paid` log
//! row carries the id in `bill_event.payment_id` (unique, migration 0005), looked up first. Then
//! the trolley must be at this till; the bill goes `at_till` (a repeat is harmless) and `paid`
//! in the bill writer (durable before the answer), and only then does the fleet let the trolley
//! leave. A crash between the two is reconciled at start (`runtime::live`).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::domain::bill::{BillEvent, ScanId};
use crate::domain::gtin::{Resolution, resolve};
use crate::domain::money::Minor;
use crate::domain::product::Product;
use crate::domain::till_queue::{QueueError, TillId};
use crate::domain::trip::TripPhase;
use crate::error::ApiError;
use crate::runtime::bills::{BillAnswer, ScanAnswer};
use crate::runtime::catalogue::{MAX_CODE_CHARS, code_error};
use crate::runtime::fleet::sim::{CashierPort, ShopPort, SimError};
use crate::runtime::fleet::{FleetError, PhaseInfo};
use crate::runtime::live::fleet_error;
use crate::state::AppState;

/// The checkout answer: the frozen bill and where the trolley is sent.
#[derive(Debug, Clone, Serialize)]
pub struct CheckoutAnswer {
    /// The bill.
    #[serde(flatten)]
    pub bill: BillAnswer,
    /// The till and place.
    pub trip: TripAnswer,
}

/// Where a checked-out trolley goes.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TripAnswer {
    /// The till.
    pub till: TillId,
    /// 1 = next to enter, 0 = at the till.
    pub queue_position: u32,
    /// From reaching the queue to entering the till (first press only) [ms].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimated_wait_ms: Option<u64>,
    /// From now until the bill is done (first press only) [ms].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimated_finish_ms: Option<u64>,
}

/// The trip of a trolley that already has a till.
fn assigned(p: &PhaseInfo) -> Option<TripAnswer> {
    let has_till = matches!(
        p.phase,
        Some(TripPhase::ToQueue | TripPhase::Queued | TripPhase::ToTill | TripPhase::AtTill)
    );
    let till = p.till.filter(|_| has_till)?;
    Some(TripAnswer {
        till,
        queue_position: p.queue_position.unwrap_or(0),
        estimated_wait_ms: None,
        estimated_finish_ms: None,
    })
}

fn number(n: i64) -> Result<u32, ApiError> {
    u32::try_from(n).map_err(|_| ApiError::not_found("trolley", n))
}

/// Checkout pressed on trolley `n` (see the module doc).
pub async fn checkout(st: &AppState, n: i64) -> Result<CheckoutAnswer, ApiError> {
    let fleet = st.live.fleet()?;
    let number = number(n)?;
    let view = fleet.trolley(number).await.map_err(fleet_error)?;
    if let Some(trip) = assigned(&view.phase) {
        let bill = st.bills.get(n).await?;
        return Ok(CheckoutAnswer { bill, trip });
    }
    let bill = st.bills.checkout(n).await?;
    let lines = u32::try_from(bill.view.lines.len()).unwrap_or(u32::MAX);
    match fleet.checkout(number, lines).await {
        Ok(a) => Ok(CheckoutAnswer {
            bill,
            trip: TripAnswer {
                till: a.till,
                queue_position: a.queue_position,
                estimated_wait_ms: Some(a.estimated_wait_ms),
                estimated_finish_ms: Some(a.estimated_finish_ms),
            },
        }),
        Err(refused) => {
            // A concurrent press may have queued it meanwhile.
            let view = fleet.trolley(number).await.map_err(fleet_error)?;
            if let Some(trip) = assigned(&view.phase) {
                return Ok(CheckoutAnswer { bill, trip });
            }
            Err(match refused {
                FleetError::Queue(QueueError::NoOpenTill) => ApiError::Conflict(
                    "no till is open: the bill stays submitted; press checkout again once a till opens"
                        .into(),
                ),
                e @ (FleetError::Trip(_) | FleetError::Queue(_)) => ApiError::Conflict(format!(
                    "{e}: the bill stays submitted; press checkout again when the trolley is free"
                )),
                e => fleet_error(e),
            })
        }
    }
}

fn scan_id(s: String) -> Result<ScanId, ApiError> {
    ScanId::new(s).map_err(|e| ApiError::Invalid(e.to_string()))
}

fn read_code(st: &AppState, code: &str) -> Result<Resolution, ApiError> {
    if code.chars().count() > MAX_CODE_CHARS {
        return Err(ApiError::Invalid(format!(
            "code too long: at most {MAX_CODE_CHARS} characters"
        )));
    }
    resolve(code, st.catalogue.layouts()).map_err(code_error)
}

fn find(st: &AppState, code: &str) -> Result<(Resolution, Arc<Product>), ApiError> {
    let r = read_code(st, code)?;
    let gtin = r.item.gtin();
    let p = st
        .catalogue
        .get(&gtin)
        .ok_or_else(|| ApiError::not_found("product", gtin))?;
    Ok((r, p))
}

/// A scanner scans `code` into trolley `n`'s bill.
pub async fn scan(
    st: &AppState,
    n: i64,
    id: String,
    code: &str,
    quantity: Option<u32>,
) -> Result<ScanAnswer, ApiError> {
    let id = scan_id(id)?;
    let item = find(st, code);
    let answer = st.bills.scan(n, id, item, quantity).await;
    if let Err(ApiError::NotFound { .. }) = &answer {
        // An unknown code: the till audit counts these (see runtime::audit).
        st.audits.unknown_scan(n);
    }
    answer
}

/// A scanner takes `code` off trolley `n`'s bill.
pub async fn void(st: &AppState, n: i64, id: String, code: &str) -> Result<ScanAnswer, ApiError> {
    let id = scan_id(id)?;
    let item = read_code(st, code);
    st.bills.void(n, id, item).await
}

/// How a customer pays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// By card.
    Card,
    /// In cash (`tendered_minor` may say how much was handed over).
    Cash,
}

impl Method {
    fn as_str(self) -> &'static str {
        match self {
            Method::Card => "card",
            Method::Cash => "cash",
        }
    }
}

/// `POST /api/v1/tills/{id}/payments`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaymentRequest {
    /// The trolley at the till.
    pub trolley: i64,
    /// Card or cash.
    pub method: Method,
    /// Must equal the bill's total [minor units].
    pub amount_minor: i64,
    /// The till's idempotency key (1–64 printable ASCII).
    pub payment_id: String,
    /// Cash handed over (cash only), at least the amount [minor units].
    #[serde(default)]
    pub tendered_minor: Option<i64>,
}

/// A recorded payment (the same on every retry of its `payment_id`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PaymentAnswer {
    /// The idempotency key.
    pub payment_id: String,
    /// The till.
    pub till: TillId,
    /// The trolley.
    pub trolley: i64,
    /// `card` or `cash`.
    pub method: String,
    /// Paid [minor units].
    pub amount_minor: Minor,
    /// Cash handed over [minor units].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tendered_minor: Option<Minor>,
    /// Change given back [minor units].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub change_minor: Option<Minor>,
    /// The paid bill (`GET /api/v1/bills/{id}` for the receipt).
    pub bill_id: i64,
}

fn validate(req: &PaymentRequest) -> Result<(), ApiError> {
    let id = &req.payment_id;
    if id.is_empty() || id.len() > 64 || !id.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(ApiError::Invalid(
            "payment_id must be 1 to 64 printable ASCII characters".into(),
        ));
    }
    if req.amount_minor < 0 {
        return Err(ApiError::Invalid(
            "amount_minor must not be negative".into(),
        ));
    }
    match (req.method, req.tendered_minor) {
        (Method::Card, Some(_)) => Err(ApiError::Invalid(
            "tendered_minor is for cash payments only".into(),
        )),
        (Method::Cash, Some(t)) if t < req.amount_minor => Err(ApiError::Invalid(format!(
            "tendered_minor {t} is less than amount_minor {}",
            req.amount_minor
        ))),
        _ => Ok(()),
    }
}

/// The stored payment `payment_id`, if any.
async fn recorded(st: &AppState, payment_id: &str) -> Result<Option<PaymentAnswer>, ApiError> {
    let Some((bill_id, trolley, json)) = crate::db::bills::payment(&st.db, payment_id).await?
    else {
        return Ok(None);
    };
    let event: BillEvent = serde_json::from_str(&json)
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("bill {bill_id}: bad paid event: {e}")))?;
    let BillEvent::Paid {
        payment_id,
        amount_minor,
        method,
        till,
        tendered_minor,
    } = event
    else {
        return Err(ApiError::Internal(anyhow::anyhow!(
            "bill {bill_id}: payment row is not a paid event"
        )));
    };
    Ok(Some(PaymentAnswer {
        payment_id,
        till: till.unwrap_or(0),
        trolley,
        method,
        amount_minor,
        tendered_minor,
        change_minor: tendered_minor.map(|t| Minor(t.0 - amount_minor.0)),
        bill_id,
    }))
}

/// The answer for a retried payment, or 409 when its id was used for another one.
fn same(
    found: PaymentAnswer,
    till: TillId,
    req: &PaymentRequest,
) -> Result<PaymentAnswer, ApiError> {
    if found.trolley == req.trolley && found.till == till {
        Ok(found)
    } else {
        Err(ApiError::Conflict(format!(
            "payment_id `{}` was already used for trolley {} at till {}",
            found.payment_id, found.trolley, found.till
        )))
    }
}

/// Lets the paid trolley leave if the fleet still holds it at the till (retries and crashes).
async fn release_paid(st: &AppState, till: TillId, trolley: i64) {
    let Some(fleet) = st.live.get() else { return };
    let Ok(n) = u32::try_from(trolley) else {
        return;
    };
    if let Ok(v) = fleet.trolley(n).await
        && v.phase.phase == Some(TripPhase::AtTill)
        && v.phase.till == Some(till)
        && let Err(e) = fleet.paid(n).await
    {
        tracing::warn!(trolley.id = n, error = %e, "the fleet refused a paid trolley");
    }
}

/// A till takes payment (see the module doc). `Ok((answer, true))` when it was new.
pub async fn pay(
    st: &AppState,
    till: TillId,
    req: PaymentRequest,
) -> Result<(PaymentAnswer, bool), ApiError> {
    validate(&req)?;
    let fleet = st.live.fleet()?;
    let snap = fleet.snapshot().await.map_err(fleet_error)?;
    if !snap.tills.iter().any(|t| t.id == till) {
        return Err(ApiError::not_found("till", till));
    }
    if let Some(found) = recorded(st, &req.payment_id).await? {
        let found = same(found, till, &req)?;
        release_paid(st, till, found.trolley).await;
        return Ok((found, false));
    }
    if !st.devices.trolley_exists(req.trolley) {
        return Err(ApiError::Invalid(format!(
            "trolley {} does not exist",
            req.trolley
        )));
    }
    let n = number(req.trolley)?;
    let view = snap
        .trolleys
        .iter()
        .find(|t| t.number == n)
        .ok_or_else(|| ApiError::Invalid(format!("trolley {n} is not in the store")))?;
    if view.phase.phase != Some(TripPhase::AtTill) || view.phase.till != Some(till) {
        let phase = view
            .phase
            .phase
            .map_or("free".to_owned(), |p| p.to_string());
        return Err(ApiError::Conflict(format!(
            "trolley {n} is not at till {till} (it is {phase})"
        )));
    }
    let (_, bill) = st.bills.event(req.trolley, BillEvent::AtTill).await?;
    if bill.view.total_minor.0 != req.amount_minor {
        return Err(ApiError::Invalid(format!(
            "amount_minor {} is not the bill's total {}",
            req.amount_minor, bill.view.total_minor.0
        )));
    }
    let event = BillEvent::Paid {
        payment_id: req.payment_id.clone(),
        amount_minor: Minor(req.amount_minor),
        method: req.method.as_str().to_owned(),
        till: Some(till),
        tendered_minor: req.tendered_minor.map(Minor),
    };
    match st.bills.event(req.trolley, event).await {
        Ok(_) => {}
        Err(e) => {
            // A concurrent retry of the same payment may have been written meanwhile.
            if let Some(found) = recorded(st, &req.payment_id).await? {
                let found = same(found, till, &req)?;
                release_paid(st, till, found.trolley).await;
                return Ok((found, false));
            }
            return Err(e);
        }
    }
    let answer = recorded(st, &req.payment_id).await?.ok_or_else(|| {
        ApiError::Internal(anyhow::anyhow!(
            "payment {} not found after its commit",
            req.payment_id
        ))
    })?;
    release_paid(st, till, req.trolley).await;
    Ok((answer, true))
}

/// The simulated shoppers' scanner: scans and checkouts through [`scan`] and [`checkout`].
#[derive(Clone)]
pub struct ServiceShop {
    st: AppState,
    seq: Arc<std::sync::atomic::AtomicU64>,
}

impl ServiceShop {
    /// Over the running service.
    pub fn new(st: AppState) -> Self {
        Self {
            st,
            seq: Arc::default(),
        }
    }
}

fn sim_error(e: ApiError) -> SimError {
    SimError(e.to_string())
}

impl ShopPort for ServiceShop {
    async fn catalogue(&self) -> Vec<String> {
        self.st.catalogue.codes(200)
    }

    async fn scan(&self, trolley: u32, code: &str) -> Result<(), SimError> {
        let k = self.seq.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let id = format!("sim-{:x}-{k}", std::process::id());
        scan(&self.st, i64::from(trolley), id, code, None)
            .await
            .map(|_| ())
            .map_err(sim_error)
    }

    async fn checkout(&self, trolley: u32) -> Result<(), SimError> {
        checkout(&self.st, i64::from(trolley))
            .await
            .map(|_| ())
            .map_err(sim_error)
    }
}

/// The simulated cashier: pays the bill's total by card through [`pay`].
#[derive(Clone)]
pub struct ServiceCashier {
    st: AppState,
}

impl ServiceCashier {
    /// Over the running service.
    pub fn new(st: AppState) -> Self {
        Self { st }
    }
}

impl CashierPort for ServiceCashier {
    async fn take_payment(&self, till: TillId, trolley: u32) -> Result<(), SimError> {
        let n = i64::from(trolley);
        let bill = self.st.bills.get(n).await.map_err(sim_error)?;
        let id = bill
            .id
            .ok_or_else(|| SimError(format!("trolley {n} has no bill")))?;
        let req = PaymentRequest {
            trolley: n,
            method: Method::Card,
            amount_minor: bill.view.total_minor.0,
            payment_id: format!("sim-{id}"),
            tendered_minor: None,
        };
        pay(&self.st, till, req)
            .await
            .map(|_| ())
            .map_err(sim_error)
    }
}
