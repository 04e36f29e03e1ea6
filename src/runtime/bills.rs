//! The bill writer: one task that owns every live bill and writes their logs by group commit.
//!
//! Handlers send [`Cmd`]s over a bounded channel ([`Bills`] is the handle). The task takes
//! whatever has queued up (up to `scan_batch_max`), validates each command against the bill in
//! memory (`domain::bill::Bill::apply`, which also makes a retried `scan_id` a no-op with the
//! first answer), writes the whole batch's log rows in ONE transaction, and only then answers
//! — so no scan is acknowledged before it is on disk, and many scans share one fsync.
//!
//! Every command that writes carries its [`Actor`]: the log row keeps it beside the event
//! (`bill_event.actor`, migration 0008), so the bill log says who did what.
//!
//! On a failed commit every command of the batch is answered [`WriterError::NotSaved`] and the
//! bills it touched are reloaded from the log, so memory never runs ahead of the database.
//!
//! Rejected: a transaction per request (one fsync per scan caps SQLite at its single-row
//! commit rate, below the target once HTTP shares the cores) and a mutex per bill (the same
//! fsync per scan, and ordering across bills gets harder when queues come).

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::time::Instant;

use serde::Serialize;
use tokio::sync::{mpsc, oneshot};

use crate::db::bills::{BillRow, EventRow, HeaderChange};
use crate::db::{self, Db};
use crate::domain::actor::Actor;
use crate::domain::bill::{
    Bill, BillError, BillEvent, BillView, LineView, Outcome, Scan, ScanId, Void,
};
use crate::domain::gtin::Resolution;
use crate::domain::money::{Currency, Minor};
use crate::domain::product::Product;
use crate::runtime::catalogue::CatalogueError;
use crate::runtime::events::{Event, EventHub};
use crate::telemetry::ScanStats;

/// A bill as the API shows it: its id (none until the first write) and trolley, and the view.
#[derive(Debug, Clone, Serialize)]
pub struct BillAnswer {
    /// The bill's id; `None` while nothing has been scanned.
    pub id: Option<i64>,
    /// The trolley.
    pub trolley: i64,
    /// State, lines, totals, VAT.
    #[serde(flatten)]
    pub view: BillView,
}

/// The answer to a scan or void (the same on every retry of its `scan_id`).
#[derive(Debug, Clone, Serialize)]
pub struct ScanAnswer {
    /// The request's idempotency key.
    pub scan_id: ScanId,
    /// The line as it is after the request (`None` when a void removed it).
    pub line: Option<LineView>,
    /// Bill state after the request.
    pub state: crate::domain::bill::BillState,
    /// Bill total after the request [minor units].
    pub total_minor: Minor,
    /// Items on the bill after the request.
    pub item_count: u32,
}

impl ScanAnswer {
    /// The answer for `scan_id` after an event with outcome `o` (a cashier void's too).
    pub fn from_outcome(scan_id: ScanId, o: Outcome) -> Self {
        Self::new(scan_id, o)
    }

    fn new(scan_id: ScanId, o: Outcome) -> Self {
        Self {
            scan_id,
            line: o.line,
            state: o.state,
            total_minor: o.total_minor,
            item_count: o.item_count,
        }
    }
}

/// Why the bill writer refused or failed a command, or a stored bill could not be read.
#[derive(Debug, thiserror::Error)]
pub enum WriterError {
    /// The bill refuses the event: a conflict with its state, or a request it can never take.
    #[error(transparent)]
    Bill(#[from] BillError),
    /// The scanned code could not be read or has no product (the caller's lookup, answered
    /// only when the `scan_id` is new).
    #[error(transparent)]
    Item(#[from] CatalogueError),
    /// The writer is not running (it stopped at shutdown).
    #[error("the bill writer is not running")]
    NotRunning,
    /// The batch's commit failed: nothing of it was saved (`scan` or `bill`).
    #[error("the {0} was not saved: try again")]
    NotSaved(&'static str),
    /// No bill has this id.
    #[error("bill `{0}` not found")]
    UnknownBill(i64),
    /// The bill's total does not fit the money type.
    #[error("bill sum overflow")]
    Overflow,
    /// A stored bill's log cannot be replayed.
    #[error("a stored bill cannot be read: {0}")]
    Corrupt(anyhow::Error),
    /// The database failed.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

type Reply<T> = oneshot::Sender<Result<T, WriterError>>;

/// What the writer can be asked.
#[derive(Debug)]
pub enum Cmd {
    /// Add a scan (the customer's, or a cashier's at the till). `item` is the handler's code
    /// resolution and product lookup (its error is answered only if the `scan_id` is new: a
    /// retry gets its first answer).
    Scan {
        /// The trolley.
        trolley: i64,
        /// A cashier's scan at the till (`cashier_scan`) rather than the customer's.
        at_till: bool,
        /// Who scanned.
        actor: Actor,
        /// Idempotency key.
        scan_id: ScanId,
        /// The resolved code and its product, or why not.
        item: Result<(Resolution, Arc<Product>), CatalogueError>,
        /// Units (per-unit products only).
        quantity: Option<u32>,
        /// Where the answer goes.
        reply: Reply<ScanAnswer>,
    },
    /// Take one off.
    Void {
        /// The trolley.
        trolley: i64,
        /// Who voided.
        actor: Actor,
        /// Idempotency key.
        scan_id: ScanId,
        /// The resolved code, or why not.
        item: Result<Resolution, CatalogueError>,
        /// Where the answer goes.
        reply: Reply<ScanAnswer>,
    },
    /// Freeze the bill.
    Checkout {
        /// The trolley.
        trolley: i64,
        /// Who pressed checkout.
        actor: Actor,
        /// Where the answer goes.
        reply: Reply<BillAnswer>,
    },
    /// Any other bill event (cashier reopen or void, at-till, payment, cancelled checkout,
    /// abandon). A payment or an abandon retires the bill: the trolley's next scan opens a new
    /// one.
    Event {
        /// The trolley.
        trolley: i64,
        /// The event.
        event: BillEvent,
        /// Who did it.
        actor: Actor,
        /// What must hold of the bill first (checked in the writer, so nothing slips in
        /// between the check and the event).
        gate: Gate,
        /// The outcome and the bill as it is after the event (before retiring a paid one).
        reply: Reply<(Outcome, BillAnswer)>,
    },
    /// Read the bill (answered after the batch it is in commits).
    Get {
        /// The trolley.
        trolley: i64,
        /// Where the answer goes.
        reply: Reply<BillAnswer>,
    },
    /// Finish the queued commands and stop.
    Close {
        /// Answered when the writer has stopped.
        done: oneshot::Sender<()>,
    },
}

impl Cmd {
    fn trolley(&self) -> Option<i64> {
        match self {
            Cmd::Scan { trolley, .. }
            | Cmd::Void { trolley, .. }
            | Cmd::Checkout { trolley, .. }
            | Cmd::Event { trolley, .. }
            | Cmd::Get { trolley, .. } => Some(*trolley),
            Cmd::Close { .. } => None,
        }
    }

    /// Answers [`WriterError::NotRunning`] without doing anything.
    fn refuse(self) {
        match self {
            Cmd::Scan { reply, .. } | Cmd::Void { reply, .. } => {
                let _ = reply.send(Err(gone()));
            }
            Cmd::Checkout { reply, .. } | Cmd::Get { reply, .. } => {
                let _ = reply.send(Err(gone()));
            }
            Cmd::Event { reply, .. } => {
                let _ = reply.send(Err(gone()));
            }
            Cmd::Close { done } => {
                let _ = done.send(());
            }
        }
    }
}

/// What must hold of a bill before an event is applied to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gate {
    /// Nothing.
    None,
    /// The age check (`domain::bill::Bill::age_gate`): a payment under age-checking rules.
    AgeChecked,
}

/// The handle to the bill writer. Cheap to clone.
#[derive(Debug, Clone)]
pub struct Bills {
    tx: mpsc::Sender<Cmd>,
}

fn gone() -> WriterError {
    WriterError::NotRunning
}

impl Bills {
    /// Loads every unpaid bill from its log and starts the writer on `tasks`.
    pub async fn start(
        db: Db,
        currency: Currency,
        capacity: usize,
        batch_max: usize,
        stats: Arc<ScanStats>,
        events: EventHub,
        tasks: &tokio_util::task::TaskTracker,
    ) -> anyhow::Result<Self> {
        let mut live = HashMap::new();
        for (row, events) in db::bills::live(&db).await? {
            let bill = replay(&row, &events)?;
            live.insert(
                row.trolley,
                Live {
                    id: Some(row.id),
                    seq: events.len() as i64,
                    stored_state: bill.state(),
                    bill,
                },
            );
        }
        let next_id = db::bills::max_id(&db).await? + 1;
        tracing::info!(bills.live = live.len(), "bill writer loaded the open bills");
        let (tx, rx) = mpsc::channel(capacity);
        let writer = Writer {
            db,
            currency,
            live,
            next_id,
            batch_max,
            stats,
            events,
            stale: HashSet::new(),
        };
        tasks.spawn(tracing::Instrument::instrument(
            writer.run(rx),
            tracing::info_span!("bill_writer"),
        ));
        Ok(Self { tx })
    }

    async fn ask<T>(&self, make: impl FnOnce(Reply<T>) -> Cmd) -> Result<T, WriterError> {
        let (reply, rx) = oneshot::channel();
        self.tx.send(make(reply)).await.map_err(|_| gone())?;
        rx.await.map_err(|_| gone())?
    }

    /// Adds a scan by `actor`; `at_till`: a cashier's at the till (see [`Cmd::Scan`]).
    pub async fn scan(
        &self,
        trolley: i64,
        scan_id: ScanId,
        item: Result<(Resolution, Arc<Product>), CatalogueError>,
        quantity: Option<u32>,
        (at_till, actor): (bool, Actor),
    ) -> Result<ScanAnswer, WriterError> {
        self.ask(|reply| Cmd::Scan {
            trolley,
            at_till,
            actor,
            scan_id,
            item,
            quantity,
            reply,
        })
        .await
    }

    /// Takes one off, by `actor` (see [`Cmd::Void`]).
    pub async fn void(
        &self,
        trolley: i64,
        scan_id: ScanId,
        item: Result<Resolution, CatalogueError>,
        actor: Actor,
    ) -> Result<ScanAnswer, WriterError> {
        self.ask(|reply| Cmd::Void {
            trolley,
            actor,
            scan_id,
            item,
            reply,
        })
        .await
    }

    /// Freezes the bill, as the store system (see [`Bills::checkout_by`]).
    pub async fn checkout(&self, trolley: i64) -> Result<BillAnswer, WriterError> {
        self.checkout_by(trolley, Actor::System).await
    }

    /// Freezes the bill: `actor` pressed checkout.
    pub async fn checkout_by(&self, trolley: i64, actor: Actor) -> Result<BillAnswer, WriterError> {
        self.ask(|reply| Cmd::Checkout {
            trolley,
            actor,
            reply,
        })
        .await
    }

    /// Applies any other bill event as the store system (arrival at the till, a restart's
    /// reconciliation; see [`Bills::event_by`]).
    pub async fn event(
        &self,
        trolley: i64,
        event: BillEvent,
    ) -> Result<(Outcome, BillAnswer), WriterError> {
        self.event_by(trolley, event, Actor::System).await
    }

    /// Applies any other bill event, done by `actor` (see [`Cmd::Event`]).
    pub async fn event_by(
        &self,
        trolley: i64,
        event: BillEvent,
        actor: Actor,
    ) -> Result<(Outcome, BillAnswer), WriterError> {
        self.gated(trolley, event, actor, Gate::None).await
    }

    /// [`Bills::event_by`] once `gate` holds of the bill (else its [`BillError`]).
    pub async fn gated(
        &self,
        trolley: i64,
        event: BillEvent,
        actor: Actor,
        gate: Gate,
    ) -> Result<(Outcome, BillAnswer), WriterError> {
        self.ask(|reply| Cmd::Event {
            trolley,
            event,
            actor,
            gate,
            reply,
        })
        .await
    }

    /// The trolley's current bill.
    pub async fn get(&self, trolley: i64) -> Result<BillAnswer, WriterError> {
        self.ask(|reply| Cmd::Get { trolley, reply }).await
    }

    /// Answers what is queued, then stops the writer (shutdown, after HTTP drained).
    pub async fn close(&self) {
        let (done, rx) = oneshot::channel();
        if self.tx.send(Cmd::Close { done }).await.is_ok() {
            let _ = rx.await;
        }
    }
}

/// A bill by id as the database has it, also a paid (retired) one: the receipt. The writer
/// answers only after its commit, so this never lags an acknowledged change.
pub async fn stored(db: &Db, id: i64) -> Result<BillAnswer, WriterError> {
    let (row, events) = db::bills::by_id(db, id)
        .await?
        .ok_or(WriterError::UnknownBill(id))?;
    let bill = replay(&row, &events).map_err(WriterError::Corrupt)?;
    let view = bill.view().map_err(|_| WriterError::Overflow)?;
    Ok(BillAnswer {
        id: Some(row.id),
        trolley: row.trolley,
        view,
    })
}

fn replay(row: &BillRow, events: &[String]) -> anyhow::Result<Bill> {
    let currency = Currency::from_code(&row.currency)?;
    let parsed = events
        .iter()
        .map(|e| serde_json::from_str::<BillEvent>(e))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| anyhow::anyhow!("bill {}: unreadable log entry: {e}", row.id))?;
    Bill::from_log(currency, &parsed).map_err(|e| anyhow::anyhow!("bill {}: {e}", row.id))
}

/// One trolley's current bill in memory.
struct Live {
    /// `None` until the bill's first event is written.
    id: Option<i64>,
    /// Next log position.
    seq: i64,
    /// The state the database has.
    stored_state: crate::domain::bill::BillState,
    bill: Bill,
}

/// An answer waiting for its batch to commit.
enum Pending {
    Scan(Reply<ScanAnswer>, Result<ScanAnswer, WriterError>),
    Bill(Reply<BillAnswer>, Result<BillAnswer, WriterError>),
    Event(
        Reply<(Outcome, BillAnswer)>,
        Result<(Outcome, BillAnswer), WriterError>,
    ),
}

struct Writer {
    db: Db,
    currency: Currency,
    /// Trolley → its current bill. Owned by this task alone: no lock.
    live: HashMap<i64, Live>,
    next_id: i64,
    batch_max: usize,
    stats: Arc<ScanStats>,
    /// Trolleys whose bill could not be reloaded after a failed commit: reloaded before their
    /// next command, which is refused ([`WriterError::NotRunning`]) while that still fails.
    stale: HashSet<i64>,
    /// Committed bill changes are published here.
    events: EventHub,
}

fn event_kind(e: &BillEvent) -> (&'static str, Option<String>) {
    match e {
        BillEvent::Scan(s) => ("scan", Some(s.scan_id.as_str().to_owned())),
        BillEvent::Void(v) => ("void", Some(v.scan_id.as_str().to_owned())),
        BillEvent::Submit => ("submit", None),
        BillEvent::CancelCheckout => ("cancel_checkout", None),
        BillEvent::Abandon => ("abandon", None),
        BillEvent::Reopen { .. } => ("reopen", None),
        BillEvent::CashierVoid { scan_id, .. } => {
            ("cashier_void", Some(scan_id.as_str().to_owned()))
        }
        BillEvent::CashierScan(s) => ("cashier_scan", Some(s.scan_id.as_str().to_owned())),
        BillEvent::AuditConfirm(_) => ("audit_confirm", None),
        BillEvent::AtTill => ("at_till", None),
        BillEvent::Paid { .. } => ("paid", None),
    }
}

/// The payment id a log row is indexed by (`bill_event.payment_id`, unique).
fn payment_key(e: &BillEvent) -> Option<String> {
    match e {
        BillEvent::Paid { payment_id, .. } => Some(payment_id.clone()),
        _ => None,
    }
}

/// Rows and header changes a batch has produced so far.
#[derive(Default)]
struct Batch {
    events: Vec<EventRow>,
    headers: Vec<HeaderChange>,
    touched: HashSet<i64>,
    pending: Vec<Pending>,
    /// Bills paid (and retired from memory) in this batch, to announce after the commit.
    retired: Vec<Event>,
}

impl Writer {
    async fn run(mut self, mut rx: mpsc::Receiver<Cmd>) {
        let mut closing: Option<oneshot::Sender<()>> = None;
        while closing.is_none() {
            let Some(first) = rx.recv().await else { break };
            let mut batch = Batch::default();
            let mut cmds = vec![first];
            while cmds.len() < self.batch_max {
                match rx.try_recv() {
                    Ok(c) => cmds.push(c),
                    Err(_) => break,
                }
            }
            if !self.stale.is_empty() {
                let wanted: Vec<i64> = cmds
                    .iter()
                    .filter_map(Cmd::trolley)
                    .filter(|t| self.stale.contains(t))
                    .collect();
                for t in wanted {
                    self.reload(t).await;
                }
            }
            for cmd in cmds {
                match cmd {
                    Cmd::Close { done } => closing = Some(done),
                    cmd if cmd.trolley().is_some_and(|t| self.stale.contains(&t)) => {
                        cmd.refuse();
                    }
                    cmd => self.handle(cmd, &mut batch),
                }
            }
            self.commit(batch).await;
        }
        rx.close();
        // Anything still queued after Close gets a clear refusal, not silence.
        while let Ok(cmd) = rx.try_recv() {
            cmd.refuse();
        }
        tracing::info!("bill writer stopped");
        if let Some(done) = closing {
            let _ = done.send(());
        }
    }

    fn live_mut(&mut self, trolley: i64) -> &mut Live {
        let currency = self.currency;
        self.live.entry(trolley).or_insert_with(|| Live {
            id: None,
            seq: 0,
            stored_state: crate::domain::bill::BillState::Open,
            bill: Bill::new(currency),
        })
    }

    /// Applies `event` by `actor` to trolley's bill and queues its log row; `Err` leaves all
    /// unchanged.
    fn apply(
        &mut self,
        trolley: i64,
        event: BillEvent,
        actor: &Actor,
        batch: &mut Batch,
    ) -> Result<(Outcome, bool), BillError> {
        let mut new_id = None;
        if self.live.get(&trolley).is_none_or(|l| l.id.is_none()) {
            new_id = Some(self.next_id);
        }
        let live = self.live_mut(trolley);
        let applied = live.bill.apply(&event)?;
        if applied.duplicate {
            return Ok((applied.outcome, true));
        }
        if let Some(id) = new_id {
            live.id = Some(id);
            batch.headers.push(HeaderChange::Insert {
                row: BillRow {
                    id,
                    trolley,
                    currency: live.bill.currency().code().to_owned(),
                },
                state: crate::domain::bill::BillState::Open.to_string(),
            });
        }
        let id = live.id.unwrap_or_default();
        let (kind, scan_id) = event_kind(&event);
        // Serialising plain data cannot fail; if it ever did, the commit would be refused.
        let json = serde_json::to_string(&event).unwrap_or_default();
        batch.events.push(EventRow {
            bill_id: id,
            seq: live.seq,
            kind,
            scan_id,
            payment_id: payment_key(&event),
            event: json,
            actor: serde_json::to_string(actor).ok(),
        });
        live.seq += 1;
        if live.bill.state() != live.stored_state {
            live.stored_state = live.bill.state();
            batch.headers.push(HeaderChange::State {
                id,
                state: live.bill.state().to_string(),
            });
        }
        batch.touched.insert(trolley);
        if new_id.is_some() {
            self.next_id += 1;
        }
        Ok((applied.outcome, false))
    }

    fn answer_bill(&self, trolley: i64) -> Result<BillAnswer, WriterError> {
        let (id, view) = match self.live.get(&trolley) {
            Some(l) => (l.id, l.bill.view()),
            None => (None, Bill::new(self.currency).view()),
        };
        let view = view.map_err(|_| WriterError::Overflow)?;
        Ok(BillAnswer { id, trolley, view })
    }

    fn handle(&mut self, cmd: Cmd, batch: &mut Batch) {
        let stats = self.stats.clone();
        match cmd {
            Cmd::Scan {
                trolley,
                at_till,
                actor,
                scan_id,
                item,
                quantity,
                reply,
            } => {
                let result = self.scan(trolley, scan_id, item, quantity, (at_till, &actor), batch);
                match &result {
                    Ok((_, true)) => stats.duplicates.fetch_add(1, Relaxed),
                    Ok((_, false)) => stats.scans.fetch_add(1, Relaxed),
                    Err(_) => stats.refused.fetch_add(1, Relaxed),
                };
                batch
                    .pending
                    .push(Pending::Scan(reply, result.map(|(a, _)| a)));
            }
            Cmd::Void {
                trolley,
                actor,
                scan_id,
                item,
                reply,
            } => {
                let result = match item {
                    Err(e) => match self.retry_answer(trolley, &scan_id) {
                        Some(a) => Ok((a, true)),
                        None => Err(e.into()),
                    },
                    Ok(resolution) => {
                        let event = BillEvent::Void(Void::new(scan_id.clone(), &resolution));
                        self.apply(trolley, event, &actor, batch)
                            .map(|(o, dup)| (ScanAnswer::new(scan_id, o), dup))
                            .map_err(WriterError::from)
                    }
                };
                match &result {
                    Ok((_, true)) => stats.duplicates.fetch_add(1, Relaxed),
                    Ok((_, false)) => stats.voids.fetch_add(1, Relaxed),
                    Err(_) => stats.refused.fetch_add(1, Relaxed),
                };
                batch
                    .pending
                    .push(Pending::Scan(reply, result.map(|(a, _)| a)));
            }
            Cmd::Checkout {
                trolley,
                actor,
                reply,
            } => {
                let result = self
                    .apply(trolley, BillEvent::Submit, &actor, batch)
                    .map_err(WriterError::from)
                    .and_then(|_| self.answer_bill(trolley));
                if result.is_err() {
                    stats.refused.fetch_add(1, Relaxed);
                }
                batch.pending.push(Pending::Bill(reply, result));
            }
            Cmd::Get { trolley, reply } => {
                let result = self.answer_bill(trolley);
                batch.pending.push(Pending::Bill(reply, result));
            }
            Cmd::Event {
                trolley,
                event,
                actor,
                gate,
                reply,
            } => {
                // Paid and abandoned bills are final: retired like a payment.
                let paid = matches!(event, BillEvent::Paid { .. } | BillEvent::Abandon);
                let result = self
                    .check(trolley, gate)
                    .and_then(|()| self.apply(trolley, event, &actor, batch))
                    .map_err(WriterError::from)
                    .and_then(|(outcome, _)| Ok((outcome, self.answer_bill(trolley)?)));
                if result.is_err() {
                    stats.refused.fetch_add(1, Relaxed);
                }
                let retire = paid
                    && self.live.get(&trolley).is_some_and(|l| {
                        matches!(
                            l.bill.state(),
                            crate::domain::bill::BillState::Paid
                                | crate::domain::bill::BillState::Abandoned
                        )
                    });
                if retire && let Some(l) = self.live.remove(&trolley) {
                    // The next command of this trolley starts a new bill (a new id); if the
                    // commit fails, reload() brings the unpaid one back.
                    batch.retired.push(Event::Bill {
                        trolley,
                        state: l.bill.state(),
                        total_minor: l.bill.total().unwrap_or_default(),
                        item_count: l.bill.item_count(),
                    });
                }
                batch.pending.push(Pending::Event(reply, result));
            }
            Cmd::Close { .. } => {}
        }
    }

    /// Whether `gate` holds of trolley's bill now (a bill not yet written holds everything).
    fn check(&self, trolley: i64, gate: Gate) -> Result<(), BillError> {
        match (gate, self.live.get(&trolley)) {
            (Gate::AgeChecked, Some(l)) => l.bill.age_gate(),
            _ => Ok(()),
        }
    }

    fn retry_answer(&self, trolley: i64, scan_id: &ScanId) -> Option<ScanAnswer> {
        let live = self.live.get(&trolley)?;
        let o = live.bill.outcome_of(scan_id)?;
        Some(ScanAnswer::new(scan_id.clone(), o.clone()))
    }

    fn scan(
        &mut self,
        trolley: i64,
        scan_id: ScanId,
        item: Result<(Resolution, Arc<Product>), CatalogueError>,
        quantity: Option<u32>,
        (at_till, actor): (bool, &Actor),
        batch: &mut Batch,
    ) -> Result<(ScanAnswer, bool), WriterError> {
        let (resolution, product) = match item {
            Ok(found) => found,
            // A retry whose product has gone since still gets its first answer.
            Err(e) => {
                return self
                    .retry_answer(trolley, &scan_id)
                    .map(|a| (a, true))
                    .ok_or(e.into());
            }
        };
        let scan = match Scan::new(scan_id.clone(), &resolution, &product, quantity) {
            Ok(s) => s,
            Err(e) => {
                return self
                    .retry_answer(trolley, &scan_id)
                    .map(|a| (a, true))
                    .ok_or(e.into());
            }
        };
        let event = if at_till {
            BillEvent::CashierScan(scan)
        } else {
            BillEvent::Scan(scan)
        };
        self.apply(trolley, event, actor, batch)
            .map(|(o, dup)| (ScanAnswer::new(scan_id, o), dup))
            .map_err(WriterError::from)
    }

    async fn commit(&mut self, batch: Batch) {
        let Batch {
            events,
            headers,
            touched,
            pending,
            retired,
        } = batch;
        if !events.is_empty() || !headers.is_empty() {
            let start = Instant::now();
            let result = db::bills::commit_batch(&self.db, &headers, &events, db::now_ms()).await;
            self.stats.commit_latency.observe(start.elapsed());
            if let Err(e) = result {
                self.stats.commit_failures.fetch_add(1, Relaxed);
                tracing::error!(error = %e, commands = pending.len(), "bill commit failed; reloading the bills it touched");
                for trolley in touched {
                    self.reload(trolley).await;
                }
                for p in pending {
                    match p {
                        Pending::Scan(reply, _) => {
                            let _ = reply.send(Err(WriterError::NotSaved("scan")));
                        }
                        Pending::Bill(reply, _) => {
                            let _ = reply.send(Err(WriterError::NotSaved("bill")));
                        }
                        Pending::Event(reply, _) => {
                            let _ = reply.send(Err(WriterError::NotSaved("bill")));
                        }
                    }
                }
                return;
            }
            self.stats.commits.fetch_add(1, Relaxed);
            self.stats
                .committed_commands
                .fetch_add(events.len() as u64, Relaxed);
            for event in retired {
                self.events.publish(event);
            }
            for trolley in touched {
                if let Some(l) = self.live.get(&trolley)
                    && let Ok(total_minor) = l.bill.total()
                {
                    self.events.publish(Event::Bill {
                        trolley,
                        state: l.bill.state(),
                        total_minor,
                        item_count: l.bill.item_count(),
                    });
                }
            }
        }
        for p in pending {
            match p {
                Pending::Scan(reply, r) => {
                    let _ = reply.send(r);
                }
                Pending::Bill(reply, r) => {
                    let _ = reply.send(r);
                }
                Pending::Event(reply, r) => {
                    let _ = reply.send(r);
                }
            }
        }
    }

    /// Puts trolley's bill back to what the database holds.
    async fn reload(&mut self, trolley: i64) {
        self.stale.remove(&trolley);
        match db::bills::current(&self.db, trolley).await {
            Ok(Some((row, events))) => match replay(&row, &events) {
                Ok(bill) => {
                    self.live.insert(
                        trolley,
                        Live {
                            id: Some(row.id),
                            seq: events.len() as i64,
                            stored_state: bill.state(),
                            bill,
                        },
                    );
                }
                Err(e) => {
                    tracing::error!(trolley.number = trolley, error = %e, "cannot replay bill");
                    self.live.remove(&trolley);
                    self.stale.insert(trolley);
                }
            },
            Ok(None) => {
                self.live.remove(&trolley);
            }
            Err(e) => {
                // Keep nothing we cannot vouch for: try again before the next command.
                tracing::error!(trolley.number = trolley, error = %e, "cannot reload bill");
                self.live.remove(&trolley);
                self.stale.insert(trolley);
            }
        }
    }
}
