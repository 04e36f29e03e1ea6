//! The till audit as the service runs it: the rules from the config, the count of unknown-code
//! scans per trolley (the bill log does not hold refused scans), and the reading of a bill's log
//! for the dashboard (scans and voids with their ids, cashier actions with their reasons).
//!
//! The unknown-scan count lives in memory: it is cleared when the trolley's bill is paid (seen
//! on the event hub) and lost on a restart (the audit then errs towards `ready`; the voids,
//! which are in the log, still count). A retried unknown-code scan counts again.
//!
//! Rejected: logging refused scans into the bill log (the log is the bill's fold; a refused scan
//! is not a bill event, and replay would have to skip it).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use serde::Serialize;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

use crate::db::{self, Db};
use crate::domain::actor::Actor;
use crate::domain::audit::{AgeOutcome, Audit, AuditCheck, AuditFacts, AuditRules, decide};
use crate::domain::bill::{AgeCheckView, Amount, BillEvent, BillState, CountCheckView};
use crate::domain::money::Minor;
use crate::runtime::bills::{Bills, WriterError};
use crate::runtime::events::{Event, EventHub};

/// Why a trolley's audit or bill log could not be read.
#[derive(Debug, thiserror::Error)]
pub enum AuditError {
    /// An entry of the stored log is not a bill event.
    #[error("bill {bill}: unreadable log entry: {source}")]
    UnreadableEntry {
        /// The bill.
        bill: i64,
        /// Why it does not parse.
        source: serde_json::Error,
    },
    /// The bill writer could not answer the bill.
    #[error(transparent)]
    Bills(#[from] WriterError),
    /// The database failed.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

/// The handle. Cheap to clone.
#[derive(Debug, Clone)]
pub struct Audits {
    rules: Arc<AuditRules>,
    /// Trolley → unknown-code scans on its current bill. Short critical sections only.
    unknown: Arc<Mutex<HashMap<i64, u32>>>,
}

/// A trolley's audit: the decision and its reasons, for its current bill.
#[derive(Debug, Clone, Serialize)]
pub struct AuditAnswer {
    /// The trolley.
    pub trolley: i64,
    /// The bill audited (`None`: nothing scanned).
    pub bill_id: Option<i64>,
    /// The decision and reasons.
    #[serde(flatten)]
    pub audit: Audit,
    /// Customer voids in the bill's log.
    pub customer_voids: u32,
    /// Unknown-code scans refused on this bill.
    pub unknown_scans: u32,
    /// The age check the cashier confirmed, if any (`POST …/audit/confirm`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub age_check: Option<AgeCheckView>,
    /// The item count the cashier confirmed, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub count_check: Option<CountCheckView>,
    /// Whether the age check lets the bill be paid (always, when the rules check no ages).
    pub payable: bool,
}

/// One entry of a bill's log as the dashboard shows it.
#[derive(Debug, Clone, Serialize)]
pub struct LogEntry {
    /// Position in the log (0-based).
    pub seq: usize,
    /// `scan`, `void`, `submit`, `cancel_checkout`, `reopen`, `cashier_void`, `cashier_scan`,
    /// `audit_confirm`, `at_till`, `paid`, `abandon`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Who did it (`None`: written before actors were recorded).
    pub actor: Option<Actor>,
    /// The request's idempotency key (scans and voids).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scan_id: Option<String>,
    /// The code as read (scans and customer voids).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub code: Option<String>,
    /// The product's name (scans).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Units scanned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quantity: Option<u32>,
    /// Weight scanned \[g\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub weight_g: Option<u32>,
    /// Price printed on a label [minor units].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub price_minor: Option<Minor>,
    /// The line a cashier void took from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<u32>,
    /// A cashier's reason.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// An audit confirmation: `age_check` or `partial`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub check: Option<&'static str>,
    /// An age check: the age limit checked \[years\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_age: Option<u8>,
    /// An age check: whether an ID was seen.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id_seen: Option<bool>,
    /// A count: items counted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub items_counted: Option<u32>,
    /// An audit confirmation's outcome: `ok`, `refused` (age), `mismatch` (count).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome: Option<&'static str>,
}

/// The log of a trolley's current bill.
#[derive(Debug, Clone, Serialize)]
pub struct BillLog {
    /// The trolley.
    pub trolley: i64,
    /// The bill (`None`: nothing scanned since the last payment).
    pub bill_id: Option<i64>,
    /// The entries in order.
    pub entries: Vec<LogEntry>,
}

impl LogEntry {
    fn new(seq: usize, e: &BillEvent, actor: Option<Actor>) -> Self {
        let mut entry = LogEntry {
            seq,
            kind: "",
            actor,
            check: None,
            min_age: None,
            id_seen: None,
            items_counted: None,
            outcome: None,
            scan_id: None,
            code: None,
            name: None,
            quantity: None,
            weight_g: None,
            price_minor: None,
            line: None,
            reason: None,
        };
        match e {
            BillEvent::Scan(s) | BillEvent::CashierScan(s) => {
                entry.kind = if matches!(e, BillEvent::Scan(_)) {
                    "scan"
                } else {
                    "cashier_scan"
                };
                entry.scan_id = Some(s.scan_id.to_string());
                entry.code = Some(s.code.to_string());
                entry.name = Some(s.product.name.clone());
                match s.amount {
                    Amount::Quantity(q) => entry.quantity = Some(q),
                    Amount::WeightG(g) => entry.weight_g = Some(g),
                    Amount::EmbeddedPrice(p) => entry.price_minor = Some(p),
                }
            }
            BillEvent::Void(v) => {
                entry.kind = "void";
                entry.scan_id = Some(v.scan_id.to_string());
                entry.code = Some(v.code.to_string());
            }
            BillEvent::Submit => entry.kind = "submit",
            BillEvent::CancelCheckout => entry.kind = "cancel_checkout",
            BillEvent::Abandon => entry.kind = "abandon",
            BillEvent::Reopen { reason } => {
                entry.kind = "reopen";
                entry.reason = Some(reason.clone());
            }
            BillEvent::CashierVoid {
                scan_id,
                line,
                reason,
            } => {
                entry.kind = "cashier_void";
                entry.scan_id = Some(scan_id.to_string());
                entry.line = Some(*line);
                entry.reason = Some(reason.clone());
            }
            BillEvent::AuditConfirm(c) => {
                entry.kind = "audit_confirm";
                match *c {
                    AuditCheck::AgeCheck {
                        min_age,
                        id_seen,
                        outcome,
                    } => {
                        entry.check = Some("age_check");
                        entry.min_age = Some(min_age);
                        entry.id_seen = Some(id_seen);
                        entry.outcome = Some(match outcome {
                            AgeOutcome::Ok => "ok",
                            AgeOutcome::Refused => "refused",
                        });
                    }
                    AuditCheck::Partial {
                        items_counted,
                        outcome,
                    } => {
                        entry.check = Some("partial");
                        entry.items_counted = Some(items_counted);
                        entry.outcome = Some(match outcome {
                            crate::domain::audit::CountOutcome::Ok => "ok",
                            crate::domain::audit::CountOutcome::Mismatch => "mismatch",
                        });
                    }
                }
            }
            BillEvent::AtTill => entry.kind = "at_till",
            BillEvent::Paid { .. } => entry.kind = "paid",
        }
        if entry.actor.is_none()
            && let BillEvent::Paid { actor, .. } = e
        {
            // Payments kept their actor in the event before the column existed.
            entry.actor = actor.clone();
        }
        entry
    }
}

impl Audits {
    /// Starts following the event hub (a paid bill clears its trolley's unknown scans).
    pub fn start(
        rules: AuditRules,
        events: &EventHub,
        shutdown: CancellationToken,
        tasks: &TaskTracker,
    ) -> Self {
        let audits = Self {
            rules: Arc::new(rules),
            unknown: Arc::default(),
        };
        let mut rx = events.subscribe();
        let follower = audits.clone();
        tasks.spawn(async move {
            loop {
                let ev = tokio::select! {
                    () = shutdown.cancelled() => return,
                    ev = rx.recv() => ev,
                };
                match ev {
                    Ok(Event::Bill {
                        trolley,
                        state: BillState::Paid | BillState::Abandoned,
                        ..
                    }) => follower.clear(trolley),
                    Ok(_) => {}
                    // Missed events: a stale count only makes an audit stricter; keep going.
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
                }
            }
        });
        audits
    }

    /// The rules in force.
    pub fn rules(&self) -> &AuditRules {
        &self.rules
    }

    /// Counts a scan refused for an unknown code on `trolley`'s bill.
    pub fn unknown_scan(&self, trolley: i64) {
        let mut map = self.unknown.lock().unwrap_or_else(|p| p.into_inner());
        *map.entry(trolley).or_default() += 1;
    }

    fn unknown_scans(&self, trolley: i64) -> u32 {
        let map = self.unknown.lock().unwrap_or_else(|p| p.into_inner());
        map.get(&trolley).copied().unwrap_or(0)
    }

    fn clear(&self, trolley: i64) {
        let mut map = self.unknown.lock().unwrap_or_else(|p| p.into_inner());
        map.remove(&trolley);
    }

    /// The log of `trolley`'s current (unpaid) bill.
    pub async fn log(&self, db: &Db, trolley: i64) -> Result<BillLog, AuditError> {
        let Some((row, events)) = db::bills::current_log(db, trolley).await? else {
            return Ok(BillLog {
                trolley,
                bill_id: None,
                entries: Vec::new(),
            });
        };
        read_log(row, &events)
    }

    /// The log of bill `id`, also a paid or abandoned one (`None`: no such bill).
    pub async fn bill_log(&self, db: &Db, id: i64) -> Result<Option<BillLog>, AuditError> {
        match db::bills::log_by_id(db, id).await? {
            Some((row, events)) => read_log(row, &events).map(Some),
            None => Ok(None),
        }
    }

    /// The audit of `trolley`'s current bill.
    pub async fn audit(
        &self,
        db: &Db,
        bills: &Bills,
        trolley: i64,
    ) -> Result<AuditAnswer, AuditError> {
        let bill = bills.get(trolley).await?;
        let log = self.log(db, trolley).await?;
        let customer_voids = log.entries.iter().filter(|e| e.kind == "void").count();
        let facts = AuditFacts {
            customer_voids: u32::try_from(customer_voids).unwrap_or(u32::MAX),
            unknown_scans: self.unknown_scans(trolley),
        };
        Ok(AuditAnswer {
            trolley,
            bill_id: bill.id,
            audit: decide(&self.rules, &bill.view.lines, facts),
            customer_voids: facts.customer_voids,
            unknown_scans: facts.unknown_scans,
            age_check: bill.view.age_check,
            count_check: bill.view.count_check,
            payable: !self.rules.age_check || bill.view.age_gate().is_ok(),
        })
    }
}

/// The log of bill `row` from its rows (event JSON, actor JSON), in order.
fn read_log(
    row: db::bills::BillRow,
    events: &[(String, Option<String>)],
) -> Result<BillLog, AuditError> {
    let mut entries = Vec::with_capacity(events.len());
    for (seq, (text, actor)) in events.iter().enumerate() {
        let unreadable = |source| AuditError::UnreadableEntry {
            bill: row.id,
            source,
        };
        let e: BillEvent = serde_json::from_str(text).map_err(unreadable)?;
        let actor = actor
            .as_deref()
            .map(serde_json::from_str::<Actor>)
            .transpose()
            .map_err(unreadable)?;
        entries.push(LogEntry::new(seq, &e, actor));
    }
    Ok(BillLog {
        trolley: row.trolley,
        bill_id: Some(row.id),
        entries,
    })
}
