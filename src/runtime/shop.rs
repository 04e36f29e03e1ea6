//! What a scanner gun, a trolley button and a till do, as methods of [`Shop`] (the handles they
//! reach, nothing more): the REST handlers call them, and so do the trolley's checkout button
//! and the simulated shoppers and cashier ([`ServiceShop`], [`ServiceCashier`]), so the living
//! demo runs exactly the code paths a real store does.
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
//! # Collecting
//! The customer takes the trolley at the pickup bay: its `collected` button or `POST
//! /api/v1/trolleys/{n}/collect` (the same call, [`Shop::collect`]) releases the trip, and the
//! fleet sends the trolley back to the trolley bay (`returning`, then `parked`). A repeat, or a
//! collect racing another, finds the trip already over (`released`, `returning`, `parked`) and
//! answers where the trolley is now, changing nothing; any other phase is refused. Rejected: an
//! idempotency key as for scans (a press carries none, and "the trip is over" is the state a
//! retry must find anyway).
//!
//! # Cancelling a checkout
//! `POST /api/v1/trolleys/{n}/checkout/cancel` and the trolley's `cancel` button
//! ([`Shop::cancel_checkout`]): while the trolley drives to its queue or waits in it, the bill
//! opens again (`cancel_checkout` in its log, durable first) and then the fleet takes the trolley
//! out of its queue and drives it back to where checkout was pressed (`shopping`). The bill goes
//! first because it is what a restart trusts: a trolley found queued with an open bill is
//! cancelled again by the reconciliation in `runtime::live`. Should the trolley be let into its
//! till between the two steps, the bill is frozen again (`submit`) and the answer is 409. A
//! repeat finds it `shopping` and answers `already_cancelled: true`; from `to_till` on it is 409.
//! A free (or shopping) trolley whose bill stayed submitted (a refused checkout: no open till)
//! just gets its bill opened.
//!
//! # Returning an abandoned trolley
//! `POST /api/v1/trolleys/{n}/return` (cashier, admin; [`Shop::return_trolley`]): a trolley
//! left in the store, shopping or free, with an open bill. The bill is closed as `abandoned`
//! first (durable, kept in the log, never paid, no receipt), then the fleet ends its trip and
//! sends it to the trolley bay (`returning`, `parked`), as after a collect; a restart that finds
//! a shopping trolley whose latest bill is abandoned sends it (`runtime::live`). A trolley
//! mid-checkout or paid (its trip under way, or its bill submitted) is 409. A repeat finds no
//! open bill and the trip over (`released`, `returning`, `parked`): `already_returned: true`,
//! nothing changed.
//!
//! # Payments
//! Idempotent on `payment_id`, also after the bill retired and after a restart: the `paid` log
//! row carries the id in `bill_event.payment_id` (unique, migration 0005), looked up first. Then
//! the trolley must be at this till; the bill goes `at_till` (a repeat is harmless) and `paid`
//! in the bill writer (durable before the answer), and only then does the fleet let the trolley
//! leave. A crash between the two is reconciled at start (`runtime::live`).
//!
//! The `paid` entry records who took the payment ([`Actor`]), and the same transaction that
//! writes it takes the store's next receipt number (`db::bills::commit_batch`,
//! `db::receipts`): a payment is committed with its number or not at all.
//!
//! Under audit rules that check ages (`age_check`, the default), a bill with an age-limited
//! line is paid only after the cashier confirmed an `ok` age check ([`Shop::confirm_audit`]);
//! the bill writer checks it in the same step that writes `paid` (`runtime::bills::Gate`), so
//! a cashier scan cannot slip an unchecked bottle in between. Until then the payment is 409
//! and says what to do; a refused check is 409 naming the lines to void.
//!
//! # Who did what
//! Every method that writes a bill event takes its [`Actor`] (the HTTP caller, the trolley's
//! device, the simulated shoppers and cashier); what the store does on its own (arrival at the
//! till, a restart's reconciliation) is [`Actor::System`]. Till open and close are recorded
//! here too ([`Shop::open_till`], [`Shop::close_till`], `db::tills`).
//!
//! # At the till
//! [`Shop::cashier_scan`] adds an item the customer brings to the till (a `cashier_scan` in the
//! log, idempotent on `scan_id` as a scan), [`Shop::cashier_void`] takes one off, both while the
//! bill is `submitted` or `at_till`; [`Shop::confirm_audit`] records what the cashier checked.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::db::Db;
use crate::db::tills::TillAction;
use crate::domain::actor::Actor;
use crate::domain::audit::{AgeOutcome, AuditCheck, CountOutcome, Decision};
use crate::domain::bill::{AgeCheckView, BillError, BillEvent, BillState, CountCheckView, ScanId};
use crate::domain::money::Minor;
use crate::domain::till_queue::{QueueError, Reassignment, TillId};
use crate::domain::trip::TripPhase;
use crate::runtime::audit::Audits;
use crate::runtime::bills::{BillAnswer, Bills, Gate, ScanAnswer, WriterError};
use crate::runtime::catalogue::Catalogue;
use crate::runtime::catalogue::CatalogueError;
use crate::runtime::devices::Devices;
use crate::runtime::fleet::sim::{CashierPort, ShopPort, SimError};
use crate::runtime::fleet::{FleetError, PhaseInfo};
use crate::runtime::live::{Live, LiveError};

/// Why a scan, a void, a checkout or a payment was refused. Wraps the errors of the services
/// it composes (the living store, the fleet, the bill writer, the database).
#[derive(Debug, thiserror::Error)]
pub enum ShopError {
    /// The request's `scan_id` is not a valid idempotency key.
    #[error(transparent)]
    BadScanId(BillError),
    /// A trolley number no trolley can have (beyond `u32`).
    #[error("trolley `{0}` not found")]
    UnknownTrolley(i64),
    /// Checkout: no till is open. The bill stays submitted.
    #[error("no till is open: the bill stays submitted; press checkout again once a till opens")]
    NoOpenTill,
    /// Checkout: the trolley's trip or the queues refuse it now. The bill stays submitted.
    #[error("{0}: the bill stays submitted; press checkout again when the trolley is free")]
    TrolleyBusy(FleetError),
    /// Collect: the trolley is not waiting at the pickup bay (nor is its trip over already).
    #[error(
        "trolley {trolley} is {phase}: only a trolley waiting at the pickup bay (ready_for_pickup) can be collected"
    )]
    NotReadyForPickup {
        /// The trolley.
        trolley: u32,
        /// Where its trip is (`free (no trip)` without one).
        phase: String,
    },
    /// Cancel: the trolley has been let into its till, or is past it.
    #[error(
        "trolley {trolley} is {phase}: a checkout can be cancelled only while the trolley drives to its till queue or waits in it (to_queue, queued)"
    )]
    NotCancellable {
        /// The trolley.
        trolley: u32,
        /// Where its trip is.
        phase: String,
    },
    /// Cancel: a free trolley with no checkout to undo.
    #[error("trolley {trolley} is {phase} and its bill is not checked out: nothing to cancel")]
    NothingToCancel {
        /// The trolley.
        trolley: u32,
        /// Where its trip is (`free (no trip)` without one).
        phase: String,
    },
    /// Return: the trolley's trip is under way or its bill is checked out or paid.
    #[error(
        "trolley {trolley} is {phase}: only a trolley left while shopping (or free) can be returned; one that checked out must be cancelled or paid first"
    )]
    NotReturnable {
        /// The trolley.
        trolley: u32,
        /// Where its trip is, or its bill's state.
        phase: String,
    },
    /// Payment: `payment_id` is not 1 to 64 printable ASCII characters.
    #[error("payment_id must be 1 to 64 printable ASCII characters")]
    BadPaymentId,
    /// Payment: a negative amount.
    #[error("amount_minor must not be negative")]
    NegativeAmount,
    /// Payment: cash handed over on a card payment.
    #[error("tendered_minor is for cash payments only")]
    TenderedByCard,
    /// Payment: less cash handed over than the amount.
    #[error("tendered_minor {tendered} is less than amount_minor {amount}")]
    ShortTender {
        /// Cash handed over [minor units].
        tendered: i64,
        /// The amount [minor units].
        amount: i64,
    },
    /// Payment: no till has this id.
    #[error("till `{0}` not found")]
    UnknownTill(TillId),
    /// Payment: the trolley named in the payment does not exist.
    #[error("trolley {0} does not exist")]
    PaymentForUnknownTrolley(i64),
    /// Payment: the fleet does not have the trolley.
    #[error("trolley {0} is not in the store")]
    NotInStore(u32),
    /// Payment: the trolley is not at this till.
    #[error("trolley {trolley} is not at till {till} (it is {phase})")]
    NotAtTill {
        /// The trolley.
        trolley: u32,
        /// The paying till.
        till: TillId,
        /// Where its trip is (`free` without one).
        phase: String,
    },
    /// Payment: the amount is not the bill's total.
    #[error("amount_minor {amount} is not the bill's total {total}")]
    WrongAmount {
        /// The amount paid [minor units].
        amount: i64,
        /// The bill's total [minor units].
        total: i64,
    },
    /// Payment: the `payment_id` was used for another trolley or till.
    #[error("payment_id `{payment_id}` was already used for trolley {trolley} at till {till}")]
    PaymentIdUsed {
        /// The idempotency key.
        payment_id: String,
        /// The trolley it paid for.
        trolley: i64,
        /// The till it was taken at.
        till: TillId,
    },
    /// A stored payment row cannot be read back.
    #[error("bill {bill}: {reason}")]
    CorruptPayment {
        /// The bill it belongs to.
        bill: i64,
        /// What is wrong with it.
        reason: String,
    },
    /// A committed payment was not found right after its commit.
    #[error("payment {0} not found after its commit")]
    LostPayment(String),
    /// The living store refused (no map yet).
    #[error(transparent)]
    Live(#[from] LiveError),
    /// The fleet refused.
    #[error(transparent)]
    Fleet(#[from] FleetError),
    /// The bill writer refused or failed.
    #[error(transparent)]
    Bills(#[from] WriterError),
    /// The database failed.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

/// The handles a scan, a checkout and a payment use. Cheap to clone (every one is).
#[derive(Debug, Clone)]
pub struct Shop {
    db: Db,
    devices: Devices,
    catalogue: Catalogue,
    bills: Bills,
    live: Live,
    audits: Audits,
}

impl Shop {
    /// Over the running services: payments are looked up in `db`, trolleys in `devices`,
    /// codes in `catalogue`; bills change through `bills`, trips through `live`'s fleet, and
    /// unknown-code scans are counted in `audits`.
    pub fn new(
        db: Db,
        devices: Devices,
        catalogue: Catalogue,
        bills: Bills,
        live: Live,
        audits: Audits,
    ) -> Self {
        Self {
            db,
            devices,
            catalogue,
            bills,
            live,
            audits,
        }
    }
}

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

/// What a collect answers: where the trolley is now.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct CollectAnswer {
    /// The trolley.
    pub trolley: u32,
    /// Its phase now: `returning` (on its way to its bay spot), `released` (waiting for a free
    /// spot), or on a repeat also `parked`.
    pub phase: TripPhase,
    /// Whether the trip was over before this call (a repeat: nothing changed).
    pub already_collected: bool,
}

/// What a checkout cancel answers: the bill, open again, and where the trolley is now.
#[derive(Debug, Clone, Serialize)]
pub struct CancelAnswer {
    /// The trolley.
    pub trolley: u32,
    /// Its phase now: `shopping` (driving back to where checkout was pressed), or `null` for a
    /// free trolley whose refused checkout left its bill submitted.
    pub phase: Option<TripPhase>,
    /// Whether the checkout was cancelled before this call (a repeat: nothing changed).
    pub already_cancelled: bool,
    /// The bill, `open`.
    pub bill: BillAnswer,
}

/// What a return answers: where the trolley is now and the bill it closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ReturnAnswer {
    /// The trolley.
    pub trolley: u32,
    /// Its phase now: `returning` (to its bay spot), `released` (every spot is held: it waits
    /// for one), or `parked`.
    pub phase: Option<TripPhase>,
    /// The bill closed as abandoned by this call (`None`: it had none open).
    pub abandoned_bill: Option<i64>,
    /// Whether the trolley was returned before this call (a repeat: nothing changed).
    pub already_returned: bool,
}

fn phase_name(p: Option<TripPhase>) -> String {
    p.map_or("free (no trip)".to_owned(), |p| p.to_string())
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

fn number(n: i64) -> Result<u32, ShopError> {
    u32::try_from(n).map_err(|_| ShopError::UnknownTrolley(n))
}

fn scan_id(s: String) -> Result<ScanId, ShopError> {
    ScanId::new(s).map_err(ShopError::BadScanId)
}

impl Shop {
    /// Checkout pressed on trolley `n` by `actor` (see the module doc).
    pub async fn checkout(&self, n: i64, actor: Actor) -> Result<CheckoutAnswer, ShopError> {
        let fleet = self.live.fleet()?;
        let number = number(n)?;
        let view = fleet.trolley(number).await?;
        if let Some(trip) = assigned(&view.phase) {
            let bill = self.bills.get(n).await?;
            return Ok(CheckoutAnswer { bill, trip });
        }
        let bill = self.bills.checkout_by(n, actor).await?;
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
                let view = fleet.trolley(number).await?;
                if let Some(trip) = assigned(&view.phase) {
                    return Ok(CheckoutAnswer { bill, trip });
                }
                Err(match refused {
                    FleetError::Queue(QueueError::NoOpenTill) => ShopError::NoOpenTill,
                    e @ (FleetError::Trip(_) | FleetError::Queue(_)) => ShopError::TrolleyBusy(e),
                    e => e.into(),
                })
            }
        }
    }

    /// The customer collects trolley `n` at the pickup bay (see the module doc).
    pub async fn collect(&self, n: i64) -> Result<CollectAnswer, ShopError> {
        let fleet = self.live.fleet()?;
        let number = number(n)?;
        let over = |phase: Option<TripPhase>, already_collected| {
            phase.filter(|p| p.is_over()).map(|phase| CollectAnswer {
                trolley: number,
                phase,
                already_collected,
            })
        };
        let refused = |phase: Option<TripPhase>| ShopError::NotReadyForPickup {
            trolley: number,
            phase: phase.map_or("free (no trip)".to_owned(), |p| p.to_string()),
        };
        let before = fleet.trolley(number).await?.phase.phase;
        if let Some(a) = over(before, true) {
            return Ok(a);
        }
        if before != Some(TripPhase::ReadyForPickup) {
            return Err(refused(before));
        }
        let taken = fleet.taken(number).await;
        let now = fleet.trolley(number).await?.phase.phase;
        match taken {
            Ok(()) => over(now, false).ok_or_else(|| refused(now)),
            // A concurrent collect released it first.
            Err(FleetError::Trip(_)) => over(now, true).ok_or_else(|| refused(now)),
            Err(e) => Err(e.into()),
        }
    }

    /// The customer (`actor`) cancels trolley `n`'s checkout (see the module doc).
    pub async fn cancel_checkout(&self, n: i64, actor: Actor) -> Result<CancelAnswer, ShopError> {
        let fleet = self.live.fleet()?;
        let number = number(n)?;
        let answer = |phase, already_cancelled, bill| CancelAnswer {
            trolley: number,
            phase,
            already_cancelled,
            bill,
        };
        let before = fleet.trolley(number).await?.phase.phase;
        match before {
            Some(TripPhase::ToQueue | TripPhase::Queued) => {}
            p if p.is_none_or(|p| p == TripPhase::Shopping || p.is_over()) => {
                let bill = self.bills.get(n).await?;
                if bill.view.state == BillState::Submitted {
                    // A refused checkout (no open till) left the bill submitted: open it again.
                    let (_, bill) = self
                        .bills
                        .event_by(n, BillEvent::CancelCheckout, actor)
                        .await?;
                    return Ok(answer(p, false, bill));
                }
                if p == Some(TripPhase::Shopping) {
                    // A repeat: shopping with its bill open already.
                    return Ok(answer(p, true, bill));
                }
                return Err(ShopError::NothingToCancel {
                    trolley: number,
                    phase: phase_name(p),
                });
            }
            p => {
                return Err(ShopError::NotCancellable {
                    trolley: number,
                    phase: phase_name(p),
                });
            }
        }
        let (_, bill) = self
            .bills
            .event_by(n, BillEvent::CancelCheckout, actor)
            .await?;
        match fleet.cancel_checkout(number).await {
            Ok(()) => {
                let now = fleet.trolley(number).await?.phase.phase;
                Ok(answer(now, false, bill))
            }
            Err(FleetError::Trip(_)) => {
                let now = fleet.trolley(number).await?.phase.phase;
                if now == Some(TripPhase::Shopping) {
                    // A concurrent cancel won.
                    return Ok(answer(now, true, self.bills.get(n).await?));
                }
                // Let into its till meanwhile: the cashier must find the bill frozen.
                self.bills.event(n, BillEvent::Submit).await?;
                Err(ShopError::NotCancellable {
                    trolley: number,
                    phase: phase_name(now),
                })
            }
            Err(e) => Err(e.into()),
        }
    }

    /// A cashier (`actor`) returns trolley `n`, left in the store (see the module doc).
    pub async fn return_trolley(&self, n: i64, actor: Actor) -> Result<ReturnAnswer, ShopError> {
        let fleet = self.live.fleet()?;
        let number = number(n)?;
        let before = fleet.trolley(number).await?.phase.phase;
        let refused = |phase: String| ShopError::NotReturnable {
            trolley: number,
            phase,
        };
        if !before.is_none_or(|p| p == TripPhase::Shopping || p.is_over()) {
            return Err(refused(phase_name(before)));
        }
        let bill = self.bills.get(n).await?;
        let abandoned_bill = match (bill.view.state, bill.id) {
            (BillState::Open, Some(id)) => {
                self.bills.event_by(n, BillEvent::Abandon, actor).await?;
                Some(id)
            }
            (BillState::Open, None) => None,
            (state, _) => {
                return Err(refused(format!(
                    "{} (its bill is {state})",
                    phase_name(before)
                )));
            }
        };
        let already_returned = abandoned_bill.is_none() && before.is_some_and(TripPhase::is_over);
        match fleet.send_back(number, abandoned_bill.is_some()).await {
            Ok(()) => {}
            // Checked out meanwhile (its bill, closed, cannot be): refuse as if it had been.
            Err(FleetError::Trip(_)) => {
                let now = fleet.trolley(number).await?.phase.phase;
                return Err(refused(phase_name(now)));
            }
            Err(e) => return Err(e.into()),
        }
        let phase = fleet.trolley(number).await?.phase.phase;
        Ok(ReturnAnswer {
            trolley: number,
            phase,
            abandoned_bill,
            already_returned,
        })
    }

    /// A scanner (`actor`) scans `code` into trolley `n`'s bill.
    pub async fn scan(
        &self,
        n: i64,
        id: String,
        code: &str,
        quantity: Option<u32>,
        actor: Actor,
    ) -> Result<ScanAnswer, ShopError> {
        let id = scan_id(id)?;
        let item = self.catalogue.find(code);
        let answer = self.bills.scan(n, id, item, quantity, (false, actor)).await;
        if let Err(WriterError::Item(CatalogueError::UnknownProduct(_))) = &answer {
            // An unknown code: the till audit counts these (see runtime::audit).
            self.audits.unknown_scan(n);
        }
        Ok(answer?)
    }

    /// A scanner (`actor`) takes `code` off trolley `n`'s bill.
    pub async fn void(
        &self,
        n: i64,
        id: String,
        code: &str,
        actor: Actor,
    ) -> Result<ScanAnswer, ShopError> {
        let id = scan_id(id)?;
        let item = self.catalogue.read(code);
        Ok(self.bills.void(n, id, item, actor).await?)
    }

    /// A cashier (`actor`) adds `code`, an item the customer brought to the till, to trolley
    /// `n`'s submitted or at-till bill (see the module doc). A retry of `id` answers the first
    /// answer, also after a restart (the bill's log holds it).
    pub async fn cashier_scan(
        &self,
        n: i64,
        id: String,
        code: &str,
        quantity: Option<u32>,
        actor: Actor,
    ) -> Result<ScanAnswer, ShopError> {
        let id = scan_id(id)?;
        let item = self.catalogue.find(code);
        Ok(self
            .bills
            .scan(n, id, item, quantity, (true, actor))
            .await?)
    }

    /// A cashier (`actor`) takes one unit (or a weighed or labelled item) off `line` of trolley
    /// `n`'s submitted or at-till bill, for `reason`. A retry of `id` answers the first outcome.
    pub async fn cashier_void(
        &self,
        n: i64,
        id: String,
        line: u32,
        reason: String,
        actor: Actor,
    ) -> Result<ScanAnswer, ShopError> {
        let scan_id = scan_id(id)?;
        let event = BillEvent::CashierVoid {
            scan_id: scan_id.clone(),
            line,
            reason,
        };
        let (outcome, _) = self.bills.event_by(n, event, actor).await?;
        Ok(ScanAnswer::from_outcome(scan_id, outcome))
    }

    /// The cashier (`actor`) confirms what they checked on trolley `n`'s submitted or at-till
    /// bill. An age check is for the bill's highest age limit now. The same confirmation again
    /// changes nothing (`already_confirmed`).
    pub async fn confirm_audit(
        &self,
        n: i64,
        req: ConfirmRequest,
        actor: Actor,
    ) -> Result<ConfirmAnswer, ShopError> {
        let before = self.bills.get(n).await?;
        let (check, already_confirmed) = match req {
            ConfirmRequest::AgeCheck { id_seen, outcome } => {
                let min_age = before
                    .view
                    .min_age
                    .ok_or(ShopError::Bills(WriterError::Bill(BillError::NoAgeLimit)))?;
                let same = before.view.age_check
                    == Some(AgeCheckView {
                        min_age,
                        id_seen,
                        outcome,
                    });
                let check = AuditCheck::AgeCheck {
                    min_age,
                    id_seen,
                    outcome,
                };
                (check, same)
            }
            ConfirmRequest::Partial {
                items_counted,
                outcome,
            } => {
                let same = before.view.count_check
                    == Some(CountCheckView {
                        items_counted,
                        outcome,
                    });
                let check = AuditCheck::Partial {
                    items_counted,
                    outcome,
                };
                (check, same)
            }
        };
        let (_, bill) = self
            .bills
            .event_by(n, BillEvent::AuditConfirm(check), actor)
            .await?;
        let payment_refused = match self.age_gate() {
            Gate::AgeChecked => bill.view.age_gate().err().map(|e| e.to_string()),
            Gate::None => None,
        };
        Ok(ConfirmAnswer {
            trolley: n,
            bill_id: bill.id,
            check,
            already_confirmed,
            payable: payment_refused.is_none(),
            payment_refused,
        })
    }

    /// What a payment must wait for under the audit rules.
    fn age_gate(&self) -> Gate {
        if self.audits.rules().age_check {
            Gate::AgeChecked
        } else {
            Gate::None
        }
    }

    /// A cashier (`actor`) opens till `t` (the back of longer queues may move over); recorded
    /// with its actor once the fleet has done it.
    pub async fn open_till(&self, t: TillId, actor: Actor) -> Result<Vec<Reassignment>, ShopError> {
        let moved = self.live.fleet()?.open_till(t).await?;
        crate::db::tills::record(&self.db, t, TillAction::Open, &actor, crate::db::now_ms())
            .await?;
        Ok(moved)
    }

    /// A cashier (`actor`) closes till `t` (its queue goes to the others); recorded with its
    /// actor once the fleet has done it.
    pub async fn close_till(
        &self,
        t: TillId,
        actor: Actor,
    ) -> Result<Vec<Reassignment>, ShopError> {
        let moved = self.live.fleet()?.close_till(t).await?;
        crate::db::tills::record(&self.db, t, TillAction::Close, &actor, crate::db::now_ms())
            .await?;
        Ok(moved)
    }
}

/// `POST /api/v1/trolleys/{n}/audit/confirm`: what the cashier checked. Tagged by `check`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(tag = "check", rename_all = "snake_case", deny_unknown_fields)]
pub enum ConfirmRequest {
    /// The customer's age: whether an ID was seen and the decision. The document's kind and
    /// the birth date are not asked for (nor kept).
    AgeCheck {
        /// Whether the cashier saw an ID (`ok` needs one).
        id_seen: bool,
        /// Old enough, or refused.
        outcome: AgeOutcome,
    },
    /// An item count against the bill.
    Partial {
        /// Items counted (1 to the bill's item count).
        items_counted: u32,
        /// Whether they matched the bill.
        outcome: CountOutcome,
    },
}

/// What a confirmation answers.
#[derive(Debug, Clone, Serialize)]
pub struct ConfirmAnswer {
    /// The trolley.
    pub trolley: i64,
    /// The bill.
    pub bill_id: Option<i64>,
    /// What was recorded (an age check with the age limit it was for).
    pub check: AuditCheck,
    /// Whether the same confirmation was recorded before (a repeat: nothing changed).
    pub already_confirmed: bool,
    /// Whether the age check lets the bill be paid now.
    pub payable: bool,
    /// Why not: the payment's 409 detail.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub payment_refused: Option<String>,
}

/// How a customer pays (the domain's, which refunds give money back by too).
pub use crate::domain::bill::Method;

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
    /// The paid bill (`GET /api/v1/bills/{id}`, its receipt `GET /api/v1/bills/{id}/receipt`).
    pub bill_id: i64,
    /// The sale receipt's number, taken in the payment's transaction (`db::receipts`).
    pub receipt_number: i64,
}

fn validate(req: &PaymentRequest) -> Result<(), ShopError> {
    let id = &req.payment_id;
    if id.is_empty() || id.len() > 64 || !id.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(ShopError::BadPaymentId);
    }
    if req.amount_minor < 0 {
        return Err(ShopError::NegativeAmount);
    }
    match (req.method, req.tendered_minor) {
        (Method::Card, Some(_)) => Err(ShopError::TenderedByCard),
        (Method::Cash, Some(t)) if t < req.amount_minor => Err(ShopError::ShortTender {
            tendered: t,
            amount: req.amount_minor,
        }),
        _ => Ok(()),
    }
}

/// The answer for a retried payment, or 409 when its id was used for another one.
fn same(
    found: PaymentAnswer,
    till: TillId,
    req: &PaymentRequest,
) -> Result<PaymentAnswer, ShopError> {
    if found.trolley == req.trolley && found.till == till {
        Ok(found)
    } else {
        Err(ShopError::PaymentIdUsed {
            payment_id: found.payment_id,
            trolley: found.trolley,
            till: found.till,
        })
    }
}

impl Shop {
    /// The stored payment `payment_id`, if any.
    async fn recorded(&self, payment_id: &str) -> Result<Option<PaymentAnswer>, ShopError> {
        let Some((bill_id, trolley, json)) =
            crate::db::bills::payment(&self.db, payment_id).await?
        else {
            return Ok(None);
        };
        let event: BillEvent =
            serde_json::from_str(&json).map_err(|e| ShopError::CorruptPayment {
                bill: bill_id,
                reason: format!("bad paid event: {e}"),
            })?;
        let BillEvent::Paid {
            payment_id,
            amount_minor,
            method,
            till,
            tendered_minor,
            actor: _,
        } = event
        else {
            return Err(ShopError::CorruptPayment {
                bill: bill_id,
                reason: "payment row is not a paid event".into(),
            });
        };
        let receipt_number = crate::db::receipts::number_of_payment(&self.db, &payment_id)
            .await?
            .ok_or_else(|| ShopError::CorruptPayment {
                bill: bill_id,
                reason: format!("payment `{payment_id}` has no receipt"),
            })?;
        Ok(Some(PaymentAnswer {
            receipt_number,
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

    /// Lets the paid trolley leave if the fleet still holds it at the till (retries and crashes).
    async fn release_paid(&self, till: TillId, trolley: i64) {
        let Some(fleet) = self.live.get() else { return };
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

    /// A till takes payment (see the module doc), recorded as taken by `actor`.
    /// `Ok((answer, true))` when it was new; a retry answers the first payment (and its actor).
    pub async fn pay(
        &self,
        till: TillId,
        req: PaymentRequest,
        actor: Actor,
    ) -> Result<(PaymentAnswer, bool), ShopError> {
        validate(&req)?;
        let fleet = self.live.fleet()?;
        let snap = fleet.snapshot().await?;
        if !snap.tills.iter().any(|t| t.id == till) {
            return Err(ShopError::UnknownTill(till));
        }
        if let Some(found) = self.recorded(&req.payment_id).await? {
            let found = same(found, till, &req)?;
            self.release_paid(till, found.trolley).await;
            return Ok((found, false));
        }
        if !self.devices.trolley_exists(req.trolley) {
            return Err(ShopError::PaymentForUnknownTrolley(req.trolley));
        }
        let n = number(req.trolley)?;
        let view = snap
            .trolleys
            .iter()
            .find(|t| t.number == n)
            .ok_or(ShopError::NotInStore(n))?;
        if view.phase.phase != Some(TripPhase::AtTill) || view.phase.till != Some(till) {
            let phase = view
                .phase
                .phase
                .map_or("free".to_owned(), |p| p.to_string());
            return Err(ShopError::NotAtTill {
                trolley: n,
                till,
                phase,
            });
        }
        let (_, bill) = self.bills.event(req.trolley, BillEvent::AtTill).await?;
        // Said before the amount, so the cashier learns first what to check.
        if self.age_gate() == Gate::AgeChecked {
            bill.view.age_gate().map_err(WriterError::Bill)?;
        }
        if bill.view.total_minor.0 != req.amount_minor {
            return Err(ShopError::WrongAmount {
                amount: req.amount_minor,
                total: bill.view.total_minor.0,
            });
        }
        let event = BillEvent::Paid {
            payment_id: req.payment_id.clone(),
            amount_minor: Minor(req.amount_minor),
            method: req.method.as_str().to_owned(),
            till: Some(till),
            tendered_minor: req.tendered_minor.map(Minor),
            actor: Some(actor.clone()),
        };
        match self
            .bills
            .gated(req.trolley, event, actor, self.age_gate())
            .await
        {
            Ok(_) => {}
            Err(e) => {
                // A concurrent retry of the same payment may have been written meanwhile.
                if let Some(found) = self.recorded(&req.payment_id).await? {
                    let found = same(found, till, &req)?;
                    self.release_paid(till, found.trolley).await;
                    return Ok((found, false));
                }
                return Err(e.into());
            }
        }
        let answer = self
            .recorded(&req.payment_id)
            .await?
            .ok_or_else(|| ShopError::LostPayment(req.payment_id.clone()))?;
        self.release_paid(till, req.trolley).await;
        Ok((answer, true))
    }
}

/// The simulated shoppers' scanner: scans and checkouts through [`Shop::scan`] and
/// [`Shop::checkout`].
#[derive(Clone)]
pub struct ServiceShop {
    shop: Shop,
    seq: Arc<std::sync::atomic::AtomicU64>,
}

impl ServiceShop {
    /// Over the running service.
    pub fn new(shop: Shop) -> Self {
        Self {
            shop,
            seq: Arc::default(),
        }
    }
}

fn sim_error(e: impl std::fmt::Display) -> SimError {
    SimError(e.to_string())
}

impl ShopPort for ServiceShop {
    async fn catalogue(&self) -> Vec<String> {
        self.shop.catalogue.codes(200)
    }

    async fn scan(&self, trolley: u32, code: &str) -> Result<(), SimError> {
        let k = self.seq.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let id = format!("sim-{:x}-{k}", std::process::id());
        self.shop
            .scan(i64::from(trolley), id, code, None, Actor::SimulatedShopper)
            .await
            .map(|_| ())
            .map_err(sim_error)
    }

    async fn checkout(&self, trolley: u32) -> Result<(), SimError> {
        self.shop
            .checkout(i64::from(trolley), Actor::SimulatedShopper)
            .await
            .map(|_| ())
            .map_err(sim_error)
    }

    async fn collect(&self, trolley: u32) -> Result<(), SimError> {
        self.shop
            .collect(i64::from(trolley))
            .await
            .map(|_| ())
            .map_err(sim_error)
    }
}

/// The simulated cashier: confirms what the audit asks (an age check as `ok` with an ID seen,
/// a count as matching) through [`Shop::confirm_audit`], as a real cashier must before
/// payment, then pays the bill's total by card through [`Shop::pay`].
#[derive(Clone)]
pub struct ServiceCashier {
    shop: Shop,
}

impl ServiceCashier {
    /// Over the running service.
    pub fn new(shop: Shop) -> Self {
        Self { shop }
    }
}

impl CashierPort for ServiceCashier {
    async fn take_payment(&self, till: TillId, trolley: u32) -> Result<(), SimError> {
        let n = i64::from(trolley);
        let shop = &self.shop;
        let audit = shop
            .audits
            .audit(&shop.db, &shop.bills, n)
            .await
            .map_err(sim_error)?;
        let (age, items) = match audit.audit.decision {
            Decision::Ready => (false, 0),
            Decision::Partial { items } => (false, items),
            Decision::AgeCheck { items, .. } => (true, items),
        };
        if age {
            let req = ConfirmRequest::AgeCheck {
                id_seen: true,
                outcome: AgeOutcome::Ok,
            };
            shop.confirm_audit(n, req, Actor::Simulated)
                .await
                .map_err(sim_error)?;
        }
        if items > 0 {
            let req = ConfirmRequest::Partial {
                items_counted: items,
                outcome: CountOutcome::Ok,
            };
            shop.confirm_audit(n, req, Actor::Simulated)
                .await
                .map_err(sim_error)?;
        }
        let bill = self.shop.bills.get(n).await.map_err(sim_error)?;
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
        self.shop
            .pay(till, req, Actor::Simulated)
            .await
            .map(|_| ())
            .map_err(sim_error)
    }
}
