//! The running bill of one trip, rebuilt from its append-only event log.
//!
//! Owns: [`BillEvent`] (what goes into the log), [`Bill`] (the state folded from it),
//! [`Bill::apply`] (one event; atomic: on error nothing changes), [`Bill::from_log`] (replay),
//! [`BillView`] (the JSON the scanner and the dashboard see) and the bill state machine.
//!
//! # State machine
//! ```text
//! open ──Submit──▶ submitted ──AtTill──▶ at_till ──Paid──▶ paid
//!   ▲ │               │  ▲                  │
//!   │ │ ◀─Reopen──────┤  └──CashierVoid─────┘ (CashierVoid, CashierScan, AuditConfirm:
//!   │ │ ◀─CancelCheckout┘                      submitted and at_till, state unchanged)
//!   │ └──Abandon──▶ abandoned
//! ```
//! Scans and customer voids only while `open`; what the cashier adds at the till
//! (`CashierScan`: an item the customer brings to the till) and what the cashier checked
//! (`AuditConfirm`) only while `submitted` or `at_till`, as a cashier void. Anything else is a [`BillError`] whose
//! [`BillError::kind`] is [`BillErrorKind::Conflict`] (HTTP 409). `Submit` on a submitted bill,
//! `AtTill` on a bill at the till, `CancelCheckout` on an open bill and `Abandon` on an abandoned
//! one are harmless repeats (reported as duplicates).
//!
//! `CancelCheckout` is the customer's own undo of checkout (no reason: the trolley's button);
//! `Reopen` is a cashier's, with a reason. `Abandon` closes an open bill nobody will pay (the
//! trolley was left in the store and sent back to the bay): final like `paid`, kept in the log,
//! never paid and never a sale (no payment, no receipt).
//!
//! # Age check
//! A bill with an age-limited line is payable only once an `AuditConfirm` age check says `ok`
//! for an age limit at least the bill's highest ([`Bill::age_gate`], which the payment path
//! asks when the audit rules check ages). A `refused` check is final for the bill: the
//! age-limited lines must be voided (then the gate is open, having nothing to guard), and a
//! later `ok` is refused. An `ok` needs an ID seen. A later confirmation replaces an earlier
//! one of the same kind (an `ok` may become `refused`, not the other way); the same one again
//! is a harmless repeat.
//!
//! # Idempotency
//! Every scan and void (customer or cashier) carries a scanner-made `scan_id`. The same `scan_id` with the same
//! request (same code, same quantity) is a duplicate: [`Bill::apply`] returns the outcome it
//! gave the first time with `duplicate: true` and changes nothing — so a handler must not append
//! a duplicate to the log. The same `scan_id` with a different request is
//! [`BillError::ScanIdReused`]. [`Bill::outcome_of`] answers a retry before any catalogue lookup.
//!
//! # Lines and money
//! Prices are locked at scan time: each [`Scan`] carries its product snapshot. Scans of the same
//! per-unit product at the same snapshot merge into one line (quantity adds up); each weighed or
//! price-embedded item is its own line. A void takes one unit off the most recent line of that
//! product, or removes the most recent weighed / price-embedded item (the one with the same
//! label if there is one). `line total = unit price × quantity`, `weighed_price(g, per-kg price)`
//! (half-up, see `money`), or the embedded price; `total = Σ line totals`; the VAT breakdown
//! groups line totals by rate and applies `money::vat_in_gross` once per group.
//!
//! # Limits (keep every sum far inside `i64`)
//! quantity per scan 1..=[`MAX_QUANTITY_PER_SCAN`], per line ≤ [`MAX_LINE_QUANTITY`],
//! ≤ [`MAX_LINES`] lines, weight 1..=[`MAX_WEIGHT_G`] g, prices ≤ `product::MAX_PRICE_MINOR`,
//! ≤ [`MAX_EVENTS`] scans and voids per bill. Worst total: 500 × 999 × 10⁸ ≈ 5·10¹³ ≪ 9.2·10¹⁸.

use crate::domain::actor::Actor;
use crate::domain::gtin::{Gtin, Item, Resolution};
use crate::domain::money::{Currency, Minor, Overflow, VatRate, vat_in_gross, weighed_price};
use crate::domain::product::{MAX_PRICE_MINOR, Pricing, Product};
use serde::{Deserialize, Serialize};
use std::borrow::Borrow;
use std::collections::{BTreeMap, HashMap};
use std::fmt;

/// Most units one scan may add.
pub const MAX_QUANTITY_PER_SCAN: u32 = 99;
/// Most units on one line.
pub const MAX_LINE_QUANTITY: u32 = 999;
/// Most lines on one bill.
pub const MAX_LINES: usize = 500;
/// Heaviest weighed item \[g\] (100 kg).
pub const MAX_WEIGHT_G: u32 = 100_000;
/// Most scans and voids (customer and cashier) in one bill's log.
pub const MAX_EVENTS: usize = 5_000;
/// Longest scan id \[bytes\].
pub const MAX_SCAN_ID_LEN: usize = 64;
/// Longest cashier reason \[characters\].
pub const MAX_REASON_CHARS: usize = 500;

/// The bill's phase (see the module docs). Serialises as `open`, `submitted`, `at_till`, `paid`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BillState {
    /// The customer is scanning.
    Open,
    /// Checkout pressed: frozen for the customer.
    Submitted,
    /// The trolley is at the till.
    AtTill,
    /// Paid; final.
    Paid,
    /// Closed unpaid: the trolley was left in the store and returned to the bay; final, never a
    /// sale.
    Abandoned,
}

impl fmt::Display for BillState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BillState::Open => "open",
            BillState::Submitted => "submitted",
            BillState::AtTill => "at_till",
            BillState::Paid => "paid",
            BillState::Abandoned => "abandoned",
        })
    }
}

/// A scanner-made idempotency key: 1–64 printable ASCII characters.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct ScanId(String);

impl ScanId {
    /// Validates a scan id.
    pub fn new(s: impl Into<String>) -> Result<ScanId, BillError> {
        let s = s.into();
        let ok =
            !s.is_empty() && s.len() <= MAX_SCAN_ID_LEN && s.bytes().all(|b| b.is_ascii_graphic());
        if ok {
            Ok(ScanId(s))
        } else {
            Err(BillError::BadScanId)
        }
    }

    /// The id as given.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl TryFrom<String> for ScanId {
    type Error = BillError;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        ScanId::new(s)
    }
}

impl From<ScanId> for String {
    fn from(s: ScanId) -> String {
        s.0
    }
}

impl fmt::Display for ScanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Why a bill event is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BillError {
    /// The event is not allowed in the bill's state.
    #[error("the bill is {state}: cannot {action}")]
    Transition {
        /// The bill's state.
        state: BillState,
        /// What was tried (`scan`, `void`, `check out`, …).
        action: &'static str,
    },
    /// A void for something that is not on the bill.
    #[error("that item is not on the bill")]
    NotOnBill,
    /// A cashier void for a line number that does not exist.
    #[error("line {0} is not on the bill")]
    NoSuchLine(u32),
    /// A `scan_id` reused for a different request.
    #[error("scan id `{0}` was already used for another request")]
    ScanIdReused(ScanId),
    /// Checkout of an empty bill.
    #[error("nothing scanned yet")]
    Empty,
    /// A payment whose amount is not the bill's total.
    #[error("amount {given} does not match the total {expected}")]
    WrongAmount {
        /// The bill's total [minor units].
        expected: Minor,
        /// The amount offered [minor units].
        given: Minor,
    },
    /// Quantity outside 1..=99.
    #[error("quantity must be 1 to 99, not {0}")]
    Quantity(u32),
    /// More than 999 units on one line.
    #[error("at most 999 of one item")]
    LineQuantity,
    /// More than 500 lines.
    #[error("the bill is full (500 lines)")]
    TooManyLines,
    /// More than 5000 scans and voids.
    #[error("too many scans on this bill")]
    TooManyEvents,
    /// A product sold by weight scanned without a scale label.
    #[error("weigh this item and scan the scale label")]
    NeedsWeight,
    /// A weight label for a product priced per unit.
    #[error("this label does not match how the product is sold")]
    LabelMismatch,
    /// A price-label product scanned by its bare code (price 0), not by its label.
    #[error("scan the price label printed for this item")]
    NeedsLabel,
    /// A quantity other than 1 with a labelled (weighed or priced) item.
    #[error("scan each labelled item on its own")]
    LabelQuantity,
    /// Weight outside 1..=100000 g.
    #[error("weight must be 1 to 100000 g, not {0}")]
    Weight(u32),
    /// A price over the catalogue limit (a corrupt label or log).
    #[error("price out of range")]
    Price,
    /// An inactive product.
    #[error("this product is not on sale")]
    Inactive,
    /// A cashier action without a reason, or one too long.
    #[error("a reason is required (at most 500 characters)")]
    Reason,
    /// A malformed scan id.
    #[error("scan_id must be 1 to 64 printable ASCII characters")]
    BadScanId,
    /// A malformed payment id or method.
    #[error("payment_id and method must be 1 to 64 printable ASCII characters")]
    BadPayment,
    /// Cash handed over is less than the amount.
    #[error("tendered_minor is less than amount_minor")]
    ShortTender,
    /// A sum left `i64` (cannot happen within the limits; kept so it is never a panic).
    #[error("amount out of range")]
    Overflow,
    /// Payment of a bill with an age-limited line before an `ok` age check.
    #[error(
        "the bill has items sold from {min_age}: the cashier must check the customer's ID and confirm it (POST /api/v1/trolleys/{{n}}/audit/confirm with check age_check, outcome ok) before payment"
    )]
    AgeCheckNeeded {
        /// The bill's highest age limit \[years\].
        min_age: u8,
    },
    /// Payment of a bill whose age check was refused while age-limited lines remain.
    #[error(
        "the age check was refused: void the age-limited line(s) {} (cashier voids) before payment",
        join(lines)
    )]
    AgeCheckRefused {
        /// The age-limited lines still on the bill.
        lines: Vec<u32>,
    },
    /// An age check confirmed on a bill with no age-limited line.
    #[error("no item on the bill has an age limit: there is no age to check")]
    NoAgeLimit,
    /// An age check confirmed for another age limit than the bill's highest (it changed).
    #[error("the bill's highest age limit is {now}, not {checked}: check again")]
    AgeLimitChanged {
        /// The limit the confirmation was for \[years\].
        checked: u8,
        /// The bill's highest now \[years\].
        now: u8,
    },
    /// An `ok` age check without an ID seen.
    #[error("an age check can be ok only when an ID was seen (id_seen: true)")]
    IdNotSeen,
    /// An `ok` age check after a refused one.
    #[error("the age check was already refused for this bill: void the age-limited lines instead")]
    AgeCheckFinal,
    /// More items counted than the bill has, or none.
    #[error("items_counted must be 1 to the bill's {items} items, not {counted}")]
    ItemsCounted {
        /// Items counted.
        counted: u32,
        /// Items on the bill.
        items: u32,
    },
}

fn join(lines: &[u32]) -> String {
    lines
        .iter()
        .map(u32::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

impl From<Overflow> for BillError {
    fn from(_: Overflow) -> Self {
        BillError::Overflow
    }
}

/// The two families of [`BillError`], for the HTTP layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BillErrorKind {
    /// The request conflicts with the bill's state or content (HTTP 409).
    Conflict,
    /// The request itself is invalid (HTTP 422).
    Invalid,
}

impl BillError {
    /// Whether this is a conflict with the bill (409) or an invalid request (422).
    pub fn kind(&self) -> BillErrorKind {
        use BillError::*;
        match self {
            Transition { .. }
            | NotOnBill
            | NoSuchLine(_)
            | ScanIdReused(_)
            | Empty
            | WrongAmount { .. }
            | LineQuantity
            | TooManyLines
            | TooManyEvents
            | AgeCheckNeeded { .. }
            | AgeCheckRefused { .. }
            | NoAgeLimit
            | AgeLimitChanged { .. }
            | AgeCheckFinal => BillErrorKind::Conflict,
            Quantity(_)
            | NeedsWeight
            | LabelMismatch
            | NeedsLabel
            | LabelQuantity
            | Weight(_)
            | Price
            | Inactive
            | Reason
            | BadScanId
            | BadPayment
            | ShortTender
            | Overflow
            | IdNotSeen
            | ItemsCounted { .. } => BillErrorKind::Invalid,
        }
    }
}

/// The product as it was when scanned (prices locked). JSON like a product without `active`:
/// `{"gtin","name","unit_price_minor"|"price_per_kg_minor","vat_rate_bp","min_age"?}`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "SnapshotJson", into = "SnapshotJson")]
pub struct ProductSnapshot {
    /// The product's GTIN-14 (for a label: the base product).
    pub gtin: Gtin,
    /// Name at scan time.
    pub name: String,
    /// Price at scan time.
    pub pricing: Pricing,
    /// VAT rate at scan time.
    pub vat_rate: VatRate,
    /// Age limit at scan time \[years\].
    pub min_age: Option<u8>,
}

impl From<&Product> for ProductSnapshot {
    fn from(p: &Product) -> Self {
        ProductSnapshot {
            gtin: p.gtin,
            name: p.name.clone(),
            pricing: p.pricing,
            vat_rate: p.vat_rate,
            min_age: p.min_age,
        }
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SnapshotJson {
    gtin: Gtin,
    name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    unit_price_minor: Option<Minor>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    price_per_kg_minor: Option<Minor>,
    vat_rate_bp: VatRate,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    min_age: Option<u8>,
}

impl TryFrom<SnapshotJson> for ProductSnapshot {
    type Error = &'static str;
    fn try_from(j: SnapshotJson) -> Result<Self, Self::Error> {
        let pricing = match (j.unit_price_minor, j.price_per_kg_minor) {
            (Some(u), None) => Pricing::Unit(u),
            (None, Some(k)) => Pricing::PerKg(k),
            _ => return Err("exactly one of unit_price_minor and price_per_kg_minor"),
        };
        Ok(ProductSnapshot {
            gtin: j.gtin,
            name: j.name,
            pricing,
            vat_rate: j.vat_rate_bp,
            min_age: j.min_age,
        })
    }
}

impl From<ProductSnapshot> for SnapshotJson {
    fn from(p: ProductSnapshot) -> Self {
        let (unit_price_minor, price_per_kg_minor) = match p.pricing {
            Pricing::Unit(m) => (Some(m), None),
            Pricing::PerKg(m) => (None, Some(m)),
        };
        SnapshotJson {
            gtin: p.gtin,
            name: p.name,
            unit_price_minor,
            price_per_kg_minor,
            vat_rate_bp: p.vat_rate,
            min_age: p.min_age,
        }
    }
}

/// How much of the product one scan adds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Amount {
    /// Units of a per-unit product (1..=99).
    Quantity(u32),
    /// The weight of a per-kg product, from a scale label \[g\].
    WeightG(u32),
    /// The price printed on an in-store label [minor units].
    EmbeddedPrice(Minor),
}

/// A scan: add something to the bill. Build it with [`Scan::new`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Scan {
    /// The scanner's idempotency key.
    pub scan_id: ScanId,
    /// The code as read, GTIN-14 (for a label: the whole label).
    pub code: Gtin,
    /// The product as it was at scan time.
    pub product: ProductSnapshot,
    /// How much.
    pub amount: Amount,
}

impl Scan {
    /// A scan of `product`, found by looking up `resolution.item.gtin()`. `quantity` (default 1)
    /// is only for per-unit products scanned by their own code.
    ///
    /// Errors: [`BillError::Inactive`], [`BillError::NeedsWeight`] (a per-kg product without a
    /// scale label), [`BillError::NeedsLabel`] (a price-label product by its bare code),
    /// [`BillError::LabelMismatch`], [`BillError::LabelQuantity`] (quantity ≠ 1 on a label),
    /// [`BillError::Quantity`], [`BillError::Weight`].
    pub fn new(
        scan_id: ScanId,
        resolution: &Resolution,
        product: &Product,
        quantity: Option<u32>,
    ) -> Result<Scan, BillError> {
        if !product.active {
            return Err(BillError::Inactive);
        }
        let is_label = !matches!(resolution.item, Item::Product { .. });
        if is_label && quantity.is_some_and(|q| q != 1) {
            return Err(BillError::LabelQuantity);
        }
        let amount = match (resolution.item, product.pricing) {
            (Item::Product { .. }, Pricing::Unit(_)) => Amount::Quantity(quantity.unwrap_or(1)),
            (Item::Product { .. }, Pricing::PerKg(_)) => return Err(BillError::NeedsWeight),
            // The bare base code of a scale-label product reads as weight 0 or price 0: it is
            // the shelf or catalogue code, not a label (and must never add a free item).
            (Item::WeightEmbedded { weight_g: 0, .. }, Pricing::PerKg(_)) => {
                return Err(BillError::NeedsWeight);
            }
            (Item::PriceEmbedded { price_minor, .. }, _) if price_minor.get() == 0 => {
                return Err(BillError::NeedsLabel);
            }
            (Item::WeightEmbedded { weight_g, .. }, Pricing::PerKg(_)) => Amount::WeightG(weight_g),
            (Item::PriceEmbedded { price_minor, .. }, _) => Amount::EmbeddedPrice(price_minor),
            (Item::WeightEmbedded { .. }, Pricing::Unit(_)) => {
                return Err(BillError::LabelMismatch);
            }
        };
        let scan = Scan {
            scan_id,
            code: resolution.code,
            product: ProductSnapshot::from(product),
            amount,
        };
        scan.check()?;
        Ok(scan)
    }

    /// What this scan adds to the bill [minor units]: unit price × quantity, the weighed price,
    /// or the embedded price — what the scanner screen shows for the item.
    pub fn price(&self) -> Result<Minor, Overflow> {
        match self.amount {
            Amount::Quantity(q) => self.product.pricing.minor().checked_mul(i64::from(q)),
            Amount::WeightG(g) => weighed_price(g, self.product.pricing.minor()),
            Amount::EmbeddedPrice(p) => Ok(p),
        }
    }

    /// The limits of a single scan (also checked on replay, so a corrupt log cannot overflow).
    fn check(&self) -> Result<(), BillError> {
        if self.product.pricing.minor().0 < 0 || self.product.pricing.minor().0 > MAX_PRICE_MINOR {
            return Err(BillError::Price);
        }
        match (self.amount, self.product.pricing) {
            (Amount::Quantity(q), Pricing::Unit(_)) => {
                if !(1..=MAX_QUANTITY_PER_SCAN).contains(&q) {
                    return Err(BillError::Quantity(q));
                }
            }
            (Amount::WeightG(g), Pricing::PerKg(_)) => {
                if !(1..=MAX_WEIGHT_G).contains(&g) {
                    return Err(BillError::Weight(g));
                }
            }
            (Amount::EmbeddedPrice(p), _) => {
                if !(0..=MAX_PRICE_MINOR).contains(&p.0) {
                    return Err(BillError::Price);
                }
            }
            (Amount::Quantity(_), Pricing::PerKg(_)) => return Err(BillError::NeedsWeight),
            (Amount::WeightG(_), Pricing::Unit(_)) => return Err(BillError::LabelMismatch),
        }
        Ok(())
    }
}

/// A customer void: take one unit (or the last weighed / price-embedded item) off.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Void {
    /// The scanner's idempotency key.
    pub scan_id: ScanId,
    /// The code as read (for a label: the whole label, used to prefer that exact item).
    pub code: Gtin,
    /// The product to take off (for a label: the base product).
    pub gtin: Gtin,
}

impl Void {
    /// A void of what `resolution` identifies.
    pub fn new(scan_id: ScanId, resolution: &Resolution) -> Void {
        Void {
            scan_id,
            code: resolution.code,
            gtin: resolution.item.gtin(),
        }
    }
}

/// How an age check ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgeOutcome {
    /// Old enough: the age-limited items may be sold.
    Ok,
    /// Not old enough, or no ID: the age-limited items must be voided before payment.
    Refused,
}

/// How an item count ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CountOutcome {
    /// The items counted match the bill.
    Ok,
    /// They did not: the cashier corrected the bill (cashier scans and voids).
    Mismatch,
}

/// What the cashier checked at the till (`POST /api/v1/trolleys/{n}/audit/confirm`), as the
/// bill's log keeps it. JSON tagged by `check`:
/// `{"check":"age_check","min_age":18,"id_seen":true,"outcome":"ok"}`,
/// `{"check":"partial","items_counted":3,"outcome":"ok"}`.
///
/// An `age_check` decision that asks for items besides is confirmed twice: the age check, and
/// a `partial` for the count. Deliberately absent: the kind of document and the birth date (data protection: the till
/// needs to know that an ID was seen and what the cashier decided, not whose it was).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "check", rename_all = "snake_case")]
pub enum AuditCheck {
    /// The customer's age, for the bill's highest age limit.
    AgeCheck {
        /// The age limit checked (the bill's highest when confirmed) \[years\].
        min_age: u8,
        /// Whether the cashier saw an ID (an `ok` needs one).
        id_seen: bool,
        /// What the cashier decided.
        outcome: AgeOutcome,
    },
    /// A count of items against the bill.
    Partial {
        /// Items counted [–].
        items_counted: u32,
        /// Whether they matched.
        outcome: CountOutcome,
    },
}

/// One entry of a bill's append-only log. JSON: internally tagged by `type`
/// (`scan`, `void`, `submit`, `cancel_checkout`, `reopen`, `cashier_void`, `cashier_scan`,
/// `audit_confirm`, `at_till`, `paid`, `abandon`). Who did it is kept beside the entry
/// (`bill_event.actor`), not in it (a payment's `actor` is the exception, from before).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum BillEvent {
    /// The customer scanned something (`open` only).
    Scan(Scan),
    /// The customer took something off (`open` only).
    Void(Void),
    /// Checkout pressed: `open` → `submitted` (not on an empty bill).
    Submit,
    /// The customer cancelled the checkout before the trolley reached its till: `submitted` →
    /// `open` (scans accepted again). On an open bill a harmless repeat.
    CancelCheckout,
    /// Closed unpaid, the trolley returned to the bay: `open` → `abandoned` (final). On an
    /// abandoned bill a harmless repeat.
    Abandon,
    /// A cashier reopened the bill: `submitted` → `open`.
    Reopen {
        /// Why (1–500 characters).
        reason: String,
    },
    /// A cashier took one unit (or the whole weighed / price-embedded item) off line `line`
    /// (`submitted` or `at_till`).
    CashierVoid {
        /// Idempotency key of the request.
        scan_id: ScanId,
        /// The line number from [`LineView::line`].
        line: u32,
        /// Why (1–500 characters).
        reason: String,
    },
    /// A cashier added an item the customer brought to the till (`submitted` or `at_till`;
    /// the state stays). Merges into lines like a scan.
    CashierScan(Scan),
    /// What the cashier checked before payment (`submitted` or `at_till`; the state stays).
    AuditConfirm(AuditCheck),
    /// The trolley entered the till: `submitted` → `at_till`.
    AtTill,
    /// Paid in full: `at_till` → `paid`.
    Paid {
        /// The till's idempotency key (1–64 printable ASCII).
        payment_id: String,
        /// Must equal the bill's total [minor units].
        amount_minor: Minor,
        /// Payment method, e.g. `card`, `cash` (1–64 printable ASCII).
        method: String,
        /// The till that took it (absent in logs written before tills took payments).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        till: Option<u32>,
        /// Cash handed over, at least `amount_minor` [minor units].
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tendered_minor: Option<Minor>,
        /// Who took it (absent in logs written before payments recorded it).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        actor: Option<Actor>,
    },
}

/// One bill line as the scanner and dashboard see it. Exactly one of `quantity` / `weight_g`,
/// and of `unit_price_minor` / `price_per_kg_minor`, is present.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LineView {
    /// Line number, stable for the bill's life (what a cashier void names).
    pub line: u32,
    /// The product's GTIN-14.
    pub gtin: Gtin,
    /// For an in-store label: the whole label code.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<Gtin>,
    /// Product name at scan time.
    pub name: String,
    /// Units (per-unit products and price-embedded items, which count 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quantity: Option<u32>,
    /// Weight \[g\] (weighed items).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight_g: Option<u32>,
    /// Price of one unit [minor units] (for a price-embedded item: its label price).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit_price_minor: Option<Minor>,
    /// Price per kg [minor units per 1000 g] (weighed items).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub price_per_kg_minor: Option<Minor>,
    /// Line total [minor units].
    pub line_total_minor: Minor,
    /// VAT rate [basis points].
    pub vat_rate_bp: VatRate,
    /// Age limit \[years\], if the cashier must check it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_age: Option<u8>,
}

/// VAT of one rate group on the whole bill.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct VatGroup {
    /// The rate [basis points].
    pub vat_rate_bp: VatRate,
    /// Sum of the group's line totals, VAT included [minor units].
    pub gross_minor: Minor,
    /// VAT contained: `round_half_even(gross × bp / (10000 + bp))` [minor units].
    pub vat_minor: Minor,
    /// `gross − vat` [minor units].
    pub net_minor: Minor,
}

/// A cashier action with its reason (the audit trail of the bill).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BillNote {
    /// `reopen` or `cashier_void`.
    pub action: String,
    /// The line a cashier void took from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line: Option<u32>,
    /// The cashier's reason.
    pub reason: String,
}

/// The latest age check confirmed on a bill.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AgeCheckView {
    /// The age limit it was for \[years\].
    pub min_age: u8,
    /// Whether an ID was seen.
    pub id_seen: bool,
    /// What the cashier decided.
    pub outcome: AgeOutcome,
}

/// The latest item count confirmed on a bill.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CountCheckView {
    /// Items counted [–].
    pub items_counted: u32,
    /// Whether they matched the bill.
    pub outcome: CountOutcome,
}

/// The bill as JSON: `{"state","currency","lines","total_minor","vat","item_count","min_age"?,
/// "notes","payment"?,"age_check"?,"count_check"?}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BillView {
    /// The bill's phase.
    pub state: BillState,
    /// The store currency (ISO 4217 code).
    pub currency: Currency,
    /// Lines in order of first scan.
    pub lines: Vec<LineView>,
    /// Sum of the line totals [minor units].
    pub total_minor: Minor,
    /// VAT per rate, ascending by rate; the groups' gross amounts add up to `total_minor`.
    pub vat: Vec<VatGroup>,
    /// Units plus weighed / price-embedded items.
    pub item_count: u32,
    /// The highest age limit on the bill \[years\], if any: the cashier checks ID.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_age: Option<u8>,
    /// Cashier reopen and void reasons, in order.
    pub notes: Vec<BillNote>,
    /// The payment, once paid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payment: Option<Payment>,
    /// The latest age check the cashier confirmed, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub age_check: Option<AgeCheckView>,
    /// The latest item count the cashier confirmed, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count_check: Option<CountCheckView>,
}

/// A payment taken at the till.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Payment {
    /// The till's idempotency key.
    pub payment_id: String,
    /// Amount paid [minor units].
    pub amount_minor: Minor,
    /// Payment method.
    pub method: String,
    /// The till that took it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub till: Option<u32>,
    /// Cash handed over [minor units].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tendered_minor: Option<Minor>,
    /// Change given back: `tendered − amount` [minor units].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub change_minor: Option<Minor>,
    /// Who took it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actor: Option<Actor>,
}

/// How a customer pays, or is paid back (a refund).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// By card.
    Card,
    /// In cash (`tendered_minor` may say how much was handed over).
    Cash,
}

impl Method {
    /// The name stored and shown: `card`, `cash`.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Card => "card",
            Method::Cash => "cash",
        }
    }

    /// The method named `s` (`card`, `cash`).
    pub fn parse(s: &str) -> Option<Method> {
        match s {
            "card" => Some(Method::Card),
            "cash" => Some(Method::Cash),
            _ => None,
        }
    }
}

/// What an accepted event did: the line it touched (as it is now; `None` when the line is gone
/// or the event touches no line) and the totals after it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Outcome {
    /// The affected line after the event, if it still exists.
    pub line: Option<LineView>,
    /// The bill's state after the event.
    pub state: BillState,
    /// The bill's total after the event [minor units].
    pub total_minor: Minor,
    /// Item count after the event.
    pub item_count: u32,
}

/// The result of [`Bill::apply`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Applied {
    /// The outcome (for a duplicate: the outcome of the first time).
    pub outcome: Outcome,
    /// `true` if the event repeated an earlier one and changed nothing: do not log it.
    pub duplicate: bool,
}

/// A log event that could not be replayed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bill log entry {index}: {error}")]
pub struct LogError {
    /// 0-based position in the log.
    pub index: usize,
    /// Why it was refused.
    pub error: BillError,
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum LineKind {
    Units { unit_price: Minor, quantity: u32 },
    Weighed { price_per_kg: Minor, weight_g: u32 },
    Embedded { price: Minor },
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct Line {
    no: u32,
    code: Gtin,
    product: ProductSnapshot,
    kind: LineKind,
}

impl Line {
    fn total(&self) -> Result<Minor, Overflow> {
        match self.kind {
            LineKind::Units {
                unit_price,
                quantity,
            } => unit_price.checked_mul(i64::from(quantity)),
            LineKind::Weighed {
                price_per_kg,
                weight_g,
            } => weighed_price(weight_g, price_per_kg),
            LineKind::Embedded { price } => Ok(price),
        }
    }

    fn items(&self) -> u32 {
        match self.kind {
            LineKind::Units { quantity, .. } => quantity,
            _ => 1,
        }
    }

    fn view(&self) -> Result<LineView, Overflow> {
        let (quantity, weight_g, unit_price_minor, price_per_kg_minor) = match self.kind {
            LineKind::Units {
                unit_price,
                quantity,
            } => (Some(quantity), None, Some(unit_price), None),
            LineKind::Weighed {
                price_per_kg,
                weight_g,
            } => (None, Some(weight_g), None, Some(price_per_kg)),
            LineKind::Embedded { price } => (Some(1), None, Some(price), None),
        };
        Ok(LineView {
            line: self.no,
            gtin: self.product.gtin,
            label: (self.code != self.product.gtin).then_some(self.code),
            name: self.product.name.clone(),
            quantity,
            weight_g,
            unit_price_minor,
            price_per_kg_minor,
            line_total_minor: self.total()?,
            vat_rate_bp: self.product.vat_rate,
            min_age: self.product.min_age,
        })
    }
}

/// What a `scan_id` was first used for (so a retry can be told from a reuse).
#[derive(Debug, Clone, PartialEq, Eq)]
enum Request {
    Scan { code: Gtin, quantity: Option<u32> },
    Void { code: Gtin },
    CashierVoid { line: u32 },
    CashierScan { code: Gtin, quantity: Option<u32> },
}

/// A bill: the fold of its log. Build with [`Bill::new`] and [`Bill::apply`], or
/// [`Bill::from_log`]; read with [`Bill::view`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Bill {
    currency: Currency,
    state: BillState,
    lines: Vec<Line>,
    next_line: u32,
    seen: HashMap<ScanId, (Request, Outcome)>,
    events: usize,
    notes: Vec<BillNote>,
    payment: Option<Payment>,
    age_check: Option<AgeCheckView>,
    count_check: Option<CountCheckView>,
}

fn quantity_of(s: &Scan) -> Option<u32> {
    match s.amount {
        Amount::Quantity(q) => Some(q),
        _ => None,
    }
}

impl Bill {
    /// An empty, open bill in `currency`.
    pub fn new(currency: Currency) -> Bill {
        Bill {
            currency,
            state: BillState::Open,
            lines: Vec::new(),
            next_line: 1,
            seen: HashMap::new(),
            events: 0,
            notes: Vec::new(),
            payment: None,
            age_check: None,
            count_check: None,
        }
    }

    /// The bill's highest age limit now \[years\], if any line has one.
    pub fn min_age(&self) -> Option<u8> {
        self.lines.iter().filter_map(|l| l.product.min_age).max()
    }

    /// Whether the bill may be paid as far as ages go (see the module docs): `Ok` without an
    /// age-limited line or after an `ok` check for the bill's highest limit;
    /// [`BillError::AgeCheckRefused`] (naming the lines to void) after a refused one;
    /// [`BillError::AgeCheckNeeded`] otherwise.
    pub fn age_gate(&self) -> Result<(), BillError> {
        let lines: Vec<(u32, Option<u8>)> = self
            .lines
            .iter()
            .map(|l| (l.no, l.product.min_age))
            .collect();
        age_gate(&lines, self.age_check)
    }

    /// Replays a log. Every entry must apply (duplicates are skipped, as [`Bill::apply`] would).
    pub fn from_log<I>(currency: Currency, log: I) -> Result<Bill, LogError>
    where
        I: IntoIterator,
        I::Item: Borrow<BillEvent>,
    {
        let mut bill = Bill::new(currency);
        for (index, event) in log.into_iter().enumerate() {
            bill.apply(event.borrow())
                .map_err(|error| LogError { index, error })?;
        }
        Ok(bill)
    }

    /// The bill's state.
    pub fn state(&self) -> BillState {
        self.state
    }

    /// The bill's currency.
    pub fn currency(&self) -> Currency {
        self.currency
    }

    /// Number of lines.
    pub fn line_count(&self) -> usize {
        self.lines.len()
    }

    /// Units plus weighed / price-embedded items.
    pub fn item_count(&self) -> u32 {
        self.lines.iter().map(Line::items).sum()
    }

    /// The total [minor units].
    pub fn total(&self) -> Result<Minor, Overflow> {
        self.lines
            .iter()
            .try_fold(Minor::ZERO, |acc, l| acc.checked_add(l.total()?))
    }

    /// What a `scan_id` was answered with, if it was seen: lets a handler answer a retry before
    /// looking anything up. (It is still a [`BillError::ScanIdReused`] if the retry differs;
    /// [`Bill::apply`] checks that.)
    pub fn outcome_of(&self, scan_id: &ScanId) -> Option<&Outcome> {
        self.seen.get(scan_id).map(|(_, o)| o)
    }

    /// Applies one event. On `Err` the bill is unchanged. On a duplicate (see the module docs)
    /// the bill is unchanged and `duplicate` is `true`: the caller must not log it.
    pub fn apply(&mut self, event: &BillEvent) -> Result<Applied, BillError> {
        // Repeats of an earlier request by scan_id.
        let keyed = match event {
            BillEvent::Scan(s) => Some((
                &s.scan_id,
                Request::Scan {
                    code: s.code,
                    quantity: quantity_of(s),
                },
            )),
            BillEvent::CashierScan(s) => Some((
                &s.scan_id,
                Request::CashierScan {
                    code: s.code,
                    quantity: quantity_of(s),
                },
            )),
            BillEvent::Void(v) => Some((&v.scan_id, Request::Void { code: v.code })),
            BillEvent::CashierVoid { scan_id, line, .. } => {
                Some((scan_id, Request::CashierVoid { line: *line }))
            }
            _ => None,
        };
        if let Some((id, req)) = &keyed
            && let Some((first, outcome)) = self.seen.get(*id)
        {
            return if first == req {
                Ok(Applied {
                    outcome: outcome.clone(),
                    duplicate: true,
                })
            } else {
                Err(BillError::ScanIdReused((*id).clone()))
            };
        }
        if keyed.is_some() && self.events >= MAX_EVENTS {
            return Err(BillError::TooManyEvents);
        }

        // Every refusal in `transition` happens before it mutates anything, so a refused
        // event leaves the bill as it was (the property test checks this). The sums below
        // cannot overflow within the limits (see the module docs).
        let (touched, duplicate) = self.transition(event)?;
        let line = match touched.and_then(|no| self.lines.iter().find(|l| l.no == no)) {
            Some(l) => Some(l.view()?),
            None => None,
        };
        let outcome = Outcome {
            line,
            state: self.state,
            total_minor: self.total()?,
            item_count: self.item_count(),
        };
        if let Some((id, req)) = keyed
            && !duplicate
        {
            self.seen.insert(id.clone(), (req, outcome.clone()));
            self.events += 1;
        }
        Ok(Applied { outcome, duplicate })
    }

    /// The state change of one event: the line it touched and whether it was a harmless repeat.
    fn transition(&mut self, event: &BillEvent) -> Result<(Option<u32>, bool), BillError> {
        use BillState::*;
        let refuse = |state, action| Err(BillError::Transition { state, action });
        match (event, self.state) {
            (BillEvent::Scan(s), Open) => self.scan(s).map(|no| (Some(no), false)),
            (BillEvent::Scan(_), st) => refuse(st, "scan"),
            (BillEvent::Void(v), Open) => self.void(v).map(|no| (Some(no), false)),
            (BillEvent::Void(_), st) => refuse(st, "void"),
            (BillEvent::Submit, Open) => {
                if self.lines.is_empty() {
                    return Err(BillError::Empty);
                }
                self.state = Submitted;
                Ok((None, false))
            }
            (BillEvent::Submit, Submitted) => Ok((None, true)),
            (BillEvent::Submit, st) => refuse(st, "check out"),
            (BillEvent::CancelCheckout, Submitted) => {
                self.state = Open;
                Ok((None, false))
            }
            (BillEvent::CancelCheckout, Open) => Ok((None, true)),
            (BillEvent::CancelCheckout, st) => refuse(st, "cancel the checkout"),
            (BillEvent::Abandon, Open) => {
                self.state = Abandoned;
                Ok((None, false))
            }
            (BillEvent::Abandon, Abandoned) => Ok((None, true)),
            (BillEvent::Abandon, st) => refuse(st, "close as abandoned"),
            (BillEvent::Reopen { reason }, Submitted) => {
                check_reason(reason)?;
                self.notes.push(BillNote {
                    action: "reopen".into(),
                    line: None,
                    reason: reason.trim().to_owned(),
                });
                self.state = Open;
                Ok((None, false))
            }
            (BillEvent::Reopen { .. }, st) => refuse(st, "reopen"),
            (BillEvent::CashierVoid { line, reason, .. }, Submitted | AtTill) => {
                check_reason(reason)?;
                let idx = self
                    .lines
                    .iter()
                    .position(|l| l.no == *line)
                    .ok_or(BillError::NoSuchLine(*line))?;
                self.take_one(idx);
                self.notes.push(BillNote {
                    action: "cashier_void".into(),
                    line: Some(*line),
                    reason: reason.trim().to_owned(),
                });
                Ok((Some(*line), false))
            }
            (BillEvent::CashierVoid { .. }, st) => refuse(st, "void a line"),
            (BillEvent::CashierScan(s), Submitted | AtTill) => {
                self.scan(s).map(|no| (Some(no), false))
            }
            (BillEvent::CashierScan(_), st) => refuse(st, "add an item at the till"),
            (BillEvent::AuditConfirm(c), Submitted | AtTill) => self.confirm(c),
            (BillEvent::AuditConfirm(_), st) => refuse(st, "confirm an audit"),
            (BillEvent::AtTill, Submitted) => {
                self.state = AtTill;
                Ok((None, false))
            }
            (BillEvent::AtTill, AtTill) => Ok((None, true)),
            (BillEvent::AtTill, st) => refuse(st, "arrive at the till"),
            (
                BillEvent::Paid {
                    payment_id,
                    amount_minor,
                    method,
                    till,
                    tendered_minor,
                    actor,
                },
                AtTill,
            ) => {
                for s in [payment_id, method] {
                    let ok =
                        !s.is_empty() && s.len() <= 64 && s.bytes().all(|b| b.is_ascii_graphic());
                    if !ok {
                        return Err(BillError::BadPayment);
                    }
                }
                let expected = self.total()?;
                if *amount_minor != expected {
                    return Err(BillError::WrongAmount {
                        expected,
                        given: *amount_minor,
                    });
                }
                let change_minor = match tendered_minor {
                    Some(t) if t.0 < amount_minor.0 => return Err(BillError::ShortTender),
                    Some(t) => Some(Minor(t.0 - amount_minor.0)),
                    None => None,
                };
                self.payment = Some(Payment {
                    payment_id: payment_id.clone(),
                    amount_minor: *amount_minor,
                    method: method.clone(),
                    till: *till,
                    tendered_minor: *tendered_minor,
                    change_minor,
                    actor: actor.clone(),
                });
                self.state = Paid;
                Ok((None, false))
            }
            (BillEvent::Paid { payment_id, .. }, Paid)
                if self
                    .payment
                    .as_ref()
                    .is_some_and(|p| &p.payment_id == payment_id) =>
            {
                Ok((None, true))
            }
            (BillEvent::Paid { .. }, st) => refuse(st, "take payment"),
        }
    }

    /// Records a confirmation (the state stays); `Ok((None, true))` for the same one again.
    fn confirm(&mut self, c: &AuditCheck) -> Result<(Option<u32>, bool), BillError> {
        match *c {
            AuditCheck::AgeCheck {
                min_age,
                id_seen,
                outcome,
            } => {
                let now = self.min_age().ok_or(BillError::NoAgeLimit)?;
                if min_age != now {
                    return Err(BillError::AgeLimitChanged {
                        checked: min_age,
                        now,
                    });
                }
                if outcome == AgeOutcome::Ok && !id_seen {
                    return Err(BillError::IdNotSeen);
                }
                let view = AgeCheckView {
                    min_age,
                    id_seen,
                    outcome,
                };
                match self.age_check {
                    Some(prev) if prev == view => return Ok((None, true)),
                    Some(prev)
                        if prev.outcome == AgeOutcome::Refused && outcome == AgeOutcome::Ok =>
                    {
                        return Err(BillError::AgeCheckFinal);
                    }
                    _ => {}
                }
                self.age_check = Some(view);
                Ok((None, false))
            }
            AuditCheck::Partial {
                items_counted,
                outcome,
            } => {
                self.check_count(items_counted)?;
                let view = CountCheckView {
                    items_counted,
                    outcome,
                };
                if self.count_check == Some(view) {
                    return Ok((None, true));
                }
                self.count_check = Some(view);
                Ok((None, false))
            }
        }
    }

    fn check_count(&self, counted: u32) -> Result<(), BillError> {
        let items = self.item_count();
        if counted == 0 || counted > items {
            return Err(BillError::ItemsCounted { counted, items });
        }
        Ok(())
    }

    fn scan(&mut self, s: &Scan) -> Result<u32, BillError> {
        s.check()?;
        if let Amount::Quantity(q) = s.amount {
            let unit_price = s.product.pricing.minor();
            // Merge with the most recent line of the same product at the same snapshot.
            let existing = self.lines.iter_mut().rev().find(|l| {
                l.code == s.code
                    && l.product == s.product
                    && matches!(l.kind, LineKind::Units { .. })
            });
            if let Some(line) = existing {
                if let LineKind::Units { quantity, .. } = &mut line.kind {
                    let new = *quantity + q;
                    if new > MAX_LINE_QUANTITY {
                        return Err(BillError::LineQuantity);
                    }
                    *quantity = new;
                }
                return Ok(line.no);
            }
            return self.push_line(
                s,
                LineKind::Units {
                    unit_price,
                    quantity: q,
                },
            );
        }
        let kind = match s.amount {
            Amount::WeightG(weight_g) => LineKind::Weighed {
                price_per_kg: s.product.pricing.minor(),
                weight_g,
            },
            Amount::EmbeddedPrice(price) => LineKind::Embedded { price },
            Amount::Quantity(_) => return Err(BillError::LabelMismatch), // handled above
        };
        self.push_line(s, kind)
    }

    fn push_line(&mut self, s: &Scan, kind: LineKind) -> Result<u32, BillError> {
        if self.lines.len() >= MAX_LINES {
            return Err(BillError::TooManyLines);
        }
        let no = self.next_line;
        self.next_line += 1;
        self.lines.push(Line {
            no,
            code: s.code,
            product: s.product.clone(),
            kind,
        });
        Ok(no)
    }

    fn void(&mut self, v: &Void) -> Result<u32, BillError> {
        let by_label = (v.code != v.gtin)
            .then(|| self.lines.iter().rposition(|l| l.code == v.code))
            .flatten();
        let idx = by_label
            .or_else(|| self.lines.iter().rposition(|l| l.product.gtin == v.gtin))
            .ok_or(BillError::NotOnBill)?;
        let no = self.lines[idx].no;
        self.take_one(idx);
        Ok(no)
    }

    /// Takes one unit off line `idx`, removing it when nothing is left.
    fn take_one(&mut self, idx: usize) {
        if let LineKind::Units { quantity, .. } = &mut self.lines[idx].kind
            && *quantity > 1
        {
            *quantity -= 1;
            return;
        }
        self.lines.remove(idx);
    }

    /// The bill as the scanner and dashboard see it.
    pub fn view(&self) -> Result<BillView, Overflow> {
        let lines = self
            .lines
            .iter()
            .map(Line::view)
            .collect::<Result<Vec<_>, _>>()?;
        let mut groups: BTreeMap<VatRate, Minor> = BTreeMap::new();
        for l in &lines {
            let g = groups.entry(l.vat_rate_bp).or_default();
            *g = g.checked_add(l.line_total_minor)?;
        }
        let vat = groups
            .into_iter()
            .map(|(rate, gross)| {
                let v = vat_in_gross(gross, rate);
                Ok(VatGroup {
                    vat_rate_bp: rate,
                    gross_minor: gross,
                    vat_minor: v,
                    net_minor: gross.checked_sub(v)?,
                })
            })
            .collect::<Result<Vec<_>, Overflow>>()?;
        Ok(BillView {
            state: self.state,
            currency: self.currency,
            total_minor: Minor::checked_sum(lines.iter().map(|l| l.line_total_minor))?,
            item_count: self.item_count(),
            min_age: lines.iter().filter_map(|l| l.min_age).max(),
            lines,
            vat,
            notes: self.notes.clone(),
            payment: self.payment.clone(),
            age_check: self.age_check,
            count_check: self.count_check,
        })
    }
}

impl BillView {
    /// [`Bill::age_gate`] of the bill this view shows.
    pub fn age_gate(&self) -> Result<(), BillError> {
        let lines: Vec<(u32, Option<u8>)> =
            self.lines.iter().map(|l| (l.line, l.min_age)).collect();
        age_gate(&lines, self.age_check)
    }
}

/// The age gate over `(line number, age limit)` of each line and the latest age check.
fn age_gate(lines: &[(u32, Option<u8>)], check: Option<AgeCheckView>) -> Result<(), BillError> {
    let Some(min_age) = lines.iter().filter_map(|l| l.1).max() else {
        return Ok(());
    };
    match check {
        Some(c) if c.outcome == AgeOutcome::Refused => Err(BillError::AgeCheckRefused {
            lines: lines
                .iter()
                .filter(|l| l.1.is_some())
                .map(|l| l.0)
                .collect(),
        }),
        Some(c) if c.min_age >= min_age => Ok(()),
        _ => Err(BillError::AgeCheckNeeded { min_age }),
    }
}

fn check_reason(reason: &str) -> Result<(), BillError> {
    let r = reason.trim();
    if r.is_empty() || r.chars().count() > MAX_REASON_CHARS {
        Err(BillError::Reason)
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::gtin::{LabelLayouts, label_code, resolve};
    use proptest::prelude::*;

    fn product(gtin_body: &[u8], pricing: Pricing, bp: i64, min_age: Option<u8>) -> Product {
        Product {
            gtin: Gtin::with_check_digit(gtin_body).unwrap(),
            name: format!("item {:?}", gtin_body.last()),
            pricing,
            vat_rate: VatRate::new(bp).unwrap(),
            min_age,
            active: true,
        }
    }

    fn water() -> Product {
        product(
            &[4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1],
            Pricing::Unit(Minor(49)),
            700,
            None,
        )
    }
    fn wine() -> Product {
        product(
            &[4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2],
            Pricing::Unit(Minor(899)),
            2000,
            Some(18),
        )
    }
    fn cheese() -> Product {
        // Base of a prefix-23 weight label, item 00001.
        product(
            &[2, 3, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0],
            Pricing::PerKg(Minor(1990)),
            700,
            None,
        )
    }

    fn id(s: &str) -> ScanId {
        ScanId::new(s).unwrap()
    }

    fn scan_of(sid: &str, p: &Product, q: Option<u32>) -> BillEvent {
        let r = resolve(p.gtin.as_str(), &LabelLayouts::default()).unwrap();
        BillEvent::Scan(Scan::new(id(sid), &r, p, q).unwrap())
    }

    fn weigh(sid: &str, grams: u32) -> BillEvent {
        let layouts = LabelLayouts::default();
        let code = label_code(layouts.get("23").unwrap(), 1, grams).unwrap();
        let r = resolve(code.as_str(), &layouts).unwrap();
        assert_eq!(r.item.gtin(), cheese().gtin);
        BillEvent::Scan(Scan::new(id(sid), &r, &cheese(), None).unwrap())
    }

    fn void_of(sid: &str, p: &Product) -> BillEvent {
        let r = resolve(p.gtin.as_str(), &LabelLayouts::default()).unwrap();
        BillEvent::Void(Void::new(id(sid), &r))
    }

    #[test]
    fn scans_merge_and_totals_add_up() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("a", &water(), Some(3))).unwrap();
        b.apply(&scan_of("b", &water(), None)).unwrap();
        let out = b.apply(&scan_of("c", &wine(), None)).unwrap().outcome;
        assert_eq!(out.total_minor, Minor(4 * 49 + 899));
        let w = b.apply(&weigh("d", 1234)).unwrap().outcome;
        // 1234 g × 19.90/kg = 24.5566 → 24.56 (half-up).
        assert_eq!(w.line.unwrap().line_total_minor, Minor(2456));
        let v = b.view().unwrap();
        assert_eq!(v.lines.len(), 3);
        assert_eq!(v.lines[0].quantity, Some(4));
        assert_eq!(v.total_minor, Minor(196 + 899 + 2456));
        assert_eq!(v.item_count, 6);
        assert_eq!(v.min_age, Some(18));
        // VAT per group: 7 % on 196 + 2456 = 2652 → 2652·700/10700 = 173.49 → 173;
        // 20 % on 899 → 899·2000/12000 = 149.83 → 150.
        assert_eq!(v.vat.len(), 2);
        assert_eq!(v.vat[0].vat_rate_bp.bp(), 700);
        assert_eq!(v.vat[0].gross_minor, Minor(2652));
        assert_eq!(v.vat[0].vat_minor, Minor(173));
        assert_eq!(v.vat[0].net_minor, Minor(2479));
        assert_eq!(v.vat[1].vat_minor, Minor(150));
    }

    #[test]
    fn retries_are_duplicates_and_reuse_is_refused() {
        let mut b = Bill::new(Currency::EUR);
        let first = b.apply(&scan_of("s1", &water(), Some(2))).unwrap();
        assert!(!first.duplicate);
        let again = b.apply(&scan_of("s1", &water(), Some(2))).unwrap();
        assert!(again.duplicate);
        assert_eq!(again.outcome, first.outcome);
        assert_eq!(b.item_count(), 2);
        assert_eq!(
            b.apply(&scan_of("s1", &water(), Some(3))),
            Err(BillError::ScanIdReused(id("s1")))
        );
        assert_eq!(
            b.apply(&void_of("s1", &water())),
            Err(BillError::ScanIdReused(id("s1")))
        );
        assert_eq!(b.outcome_of(&id("s1")), Some(&first.outcome));
        // A retry with a changed price (catalogue edited in between) is still the same scan.
        let mut dear = water();
        dear.pricing = Pricing::Unit(Minor(59));
        assert!(b.apply(&scan_of("s1", &dear, Some(2))).unwrap().duplicate);
    }

    #[test]
    fn voids_take_one_unit_or_the_last_item() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("a", &water(), Some(2))).unwrap();
        b.apply(&weigh("w1", 500)).unwrap();
        b.apply(&weigh("w2", 800)).unwrap();
        let o = b.apply(&void_of("v1", &water())).unwrap().outcome;
        assert_eq!(o.line.unwrap().quantity, Some(1));
        let o = b.apply(&void_of("v2", &water())).unwrap().outcome;
        assert_eq!(o.line, None);
        assert_eq!(b.apply(&void_of("v3", &water())), Err(BillError::NotOnBill));
        // Voiding the cheese by its base code takes the last weighed item (800 g).
        b.apply(&void_of("v4", &cheese())).unwrap();
        let v = b.view().unwrap();
        assert_eq!(v.lines.len(), 1);
        assert_eq!(v.lines[0].weight_g, Some(500));
    }

    #[test]
    fn void_by_label_prefers_that_exact_item() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&weigh("w1", 500)).unwrap();
        b.apply(&weigh("w2", 800)).unwrap();
        let layouts = LabelLayouts::default();
        let code = label_code(layouts.get("23").unwrap(), 1, 500).unwrap();
        let r = resolve(code.as_str(), &layouts).unwrap();
        b.apply(&BillEvent::Void(Void::new(id("v"), &r))).unwrap();
        let v = b.view().unwrap();
        assert_eq!(v.lines.len(), 1);
        assert_eq!(v.lines[0].weight_g, Some(800));
        assert_eq!(
            v.lines[0].label,
            Some(label_code(layouts.get("23").unwrap(), 1, 800).unwrap())
        );
    }

    #[test]
    fn scan_construction_checks_the_product() {
        let layouts = LabelLayouts::default();
        let r = resolve(cheese().gtin.as_str(), &layouts).unwrap();
        assert_eq!(
            Scan::new(id("x"), &r, &cheese(), None),
            Err(BillError::NeedsWeight)
        );
        let r = resolve(water().gtin.as_str(), &layouts).unwrap();
        assert_eq!(
            Scan::new(id("x"), &r, &water(), Some(0)),
            Err(BillError::Quantity(0))
        );
        assert_eq!(
            Scan::new(id("x"), &r, &water(), Some(100)),
            Err(BillError::Quantity(100))
        );
        let mut off = water();
        off.active = false;
        assert_eq!(Scan::new(id("x"), &r, &off, None), Err(BillError::Inactive));
        // A weight label for a per-unit product.
        let code = label_code(layouts.get("23").unwrap(), 1, 500).unwrap();
        let r = resolve(code.as_str(), &layouts).unwrap();
        let mut unit = cheese();
        unit.pricing = Pricing::Unit(Minor(100));
        assert_eq!(
            Scan::new(id("x"), &r, &unit, None),
            Err(BillError::LabelMismatch)
        );
        assert_eq!(
            Scan::new(id("x"), &r, &cheese(), Some(2)),
            Err(BillError::LabelQuantity)
        );
        let s = Scan::new(id("x"), &r, &cheese(), Some(1)).unwrap();
        // 500 g × 19.90/kg = 9.95.
        assert_eq!(s.price(), Ok(Minor(995)));
        // A price label: the embedded price wins over the catalogue price.
        let code = label_code(layouts.get("20").unwrap(), 7, 349).unwrap();
        let r = resolve(code.as_str(), &layouts).unwrap();
        let mut deli = cheese();
        deli.gtin = r.item.gtin();
        let s = Scan::new(id("x"), &r, &deli, None).unwrap();
        assert_eq!(s.amount, Amount::EmbeddedPrice(Minor(349)));
        assert_eq!(s.price(), Ok(Minor(349)));
        // Its bare catalogue code reads as price 0: never a free item.
        let bare = resolve(deli.gtin.as_str(), &layouts).unwrap();
        assert_eq!(
            Scan::new(id("x"), &bare, &deli, None),
            Err(BillError::NeedsLabel)
        );
        let r = resolve(water().gtin.as_str(), &layouts).unwrap();
        let s = Scan::new(id("x"), &r, &water(), Some(3)).unwrap();
        assert_eq!(s.price(), Ok(Minor(147)));
        assert!(ScanId::new("").is_err());
        assert!(ScanId::new("a b").is_err());
        assert!(ScanId::new("x".repeat(65)).is_err());
    }

    #[test]
    fn state_machine_refuses_illegal_transitions() {
        let mut b = Bill::new(Currency::EUR);
        assert_eq!(b.apply(&BillEvent::Submit), Err(BillError::Empty));
        assert!(matches!(
            b.apply(&BillEvent::AtTill),
            Err(BillError::Transition {
                state: BillState::Open,
                ..
            })
        ));
        b.apply(&scan_of("a", &wine(), None)).unwrap();
        b.apply(&BillEvent::Submit).unwrap();
        assert!(b.apply(&BillEvent::Submit).unwrap().duplicate);
        let e = b.apply(&scan_of("b", &water(), None)).unwrap_err();
        assert_eq!(e.kind(), BillErrorKind::Conflict);
        assert_eq!(e.to_string(), "the bill is submitted: cannot scan");
        assert!(b.apply(&void_of("c", &wine())).is_err());
        assert_eq!(
            b.apply(&BillEvent::Reopen { reason: " ".into() }),
            Err(BillError::Reason)
        );
        b.apply(&BillEvent::Reopen {
            reason: "customer forgot milk".into(),
        })
        .unwrap();
        assert_eq!(b.state(), BillState::Open);
        b.apply(&scan_of("b", &water(), Some(2))).unwrap();
        b.apply(&BillEvent::Submit).unwrap();
        b.apply(&BillEvent::AtTill).unwrap();
        assert!(matches!(
            b.apply(&BillEvent::Reopen { reason: "x".into() }),
            Err(BillError::Transition { .. })
        ));
        let line_no = b.view().unwrap().lines[1].line;
        let cv = BillEvent::CashierVoid {
            scan_id: id("cv"),
            line: line_no,
            reason: "damaged".into(),
        };
        b.apply(&cv).unwrap();
        assert!(b.apply(&cv).unwrap().duplicate);
        assert_eq!(
            b.apply(&BillEvent::CashierVoid {
                scan_id: id("cv2"),
                line: 99,
                reason: "x".into()
            }),
            Err(BillError::NoSuchLine(99))
        );
        let total = b.total().unwrap();
        assert_eq!(total, Minor(899 + 49));
        let pay = |amount| BillEvent::Paid {
            payment_id: "p1".into(),
            amount_minor: amount,
            method: "card".into(),
            till: None,
            tendered_minor: None,
            actor: None,
        };
        assert_eq!(
            b.apply(&pay(Minor(1))),
            Err(BillError::WrongAmount {
                expected: total,
                given: Minor(1)
            })
        );
        b.apply(&pay(total)).unwrap();
        assert!(b.apply(&pay(total)).unwrap().duplicate);
        assert!(
            b.apply(&BillEvent::Paid {
                payment_id: "p2".into(),
                amount_minor: total,
                method: "card".into(),
                till: None,
                tendered_minor: None,
                actor: None,
            })
            .is_err()
        );
        let v = b.view().unwrap();
        assert_eq!(v.state, BillState::Paid);
        assert_eq!(v.notes.len(), 2);
        assert_eq!(v.payment.unwrap().amount_minor, total);
    }

    #[test]
    fn issue_13_a_cancelled_checkout_opens_the_bill_again() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("a", &wine(), None)).unwrap();
        // Nothing to cancel on an open bill: a repeat, nothing changes.
        assert!(b.apply(&BillEvent::CancelCheckout).unwrap().duplicate);
        b.apply(&BillEvent::Submit).unwrap();
        assert!(b.apply(&scan_of("b", &water(), None)).is_err());
        let a = b.apply(&BillEvent::CancelCheckout).unwrap();
        assert!(!a.duplicate);
        assert_eq!(
            (a.outcome.state, b.state()),
            (BillState::Open, BillState::Open)
        );
        // Scans are accepted again, and the lines so far are kept.
        b.apply(&scan_of("b", &water(), None)).unwrap();
        assert_eq!(b.line_count(), 2);
        assert!(b.apply(&BillEvent::CancelCheckout).unwrap().duplicate);
        b.apply(&BillEvent::Submit).unwrap();
        b.apply(&BillEvent::AtTill).unwrap();
        assert_eq!(
            b.apply(&BillEvent::CancelCheckout).unwrap_err().to_string(),
            "the bill is at_till: cannot cancel the checkout"
        );
        // No reason is asked (the customer's button), so no note either.
        assert!(b.view().unwrap().notes.is_empty());
    }

    #[test]
    fn issue_13_an_abandoned_bill_is_final_and_never_paid() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("a", &wine(), None)).unwrap();
        b.apply(&BillEvent::Submit).unwrap();
        assert_eq!(
            b.apply(&BillEvent::Abandon).unwrap_err().to_string(),
            "the bill is submitted: cannot close as abandoned"
        );
        b.apply(&BillEvent::CancelCheckout).unwrap();
        b.apply(&BillEvent::Abandon).unwrap();
        assert_eq!(b.state(), BillState::Abandoned);
        assert!(b.apply(&BillEvent::Abandon).unwrap().duplicate);
        let total = b.total().unwrap();
        for e in [
            scan_of("c", &water(), None),
            BillEvent::Submit,
            BillEvent::CancelCheckout,
            BillEvent::AtTill,
            BillEvent::Paid {
                payment_id: "p".into(),
                amount_minor: total,
                method: "card".into(),
                till: None,
                tendered_minor: None,
                actor: None,
            },
        ] {
            assert!(b.apply(&e).is_err(), "{e:?}");
        }
        let v = b.view().unwrap();
        assert_eq!((v.state, v.payment), (BillState::Abandoned, None));
        let json = serde_json::to_string(&[BillEvent::CancelCheckout, BillEvent::Abandon]).unwrap();
        assert_eq!(json, r#"[{"type":"cancel_checkout"},{"type":"abandon"}]"#);
    }

    fn age_check(min_age: u8, id_seen: bool, outcome: AgeOutcome) -> BillEvent {
        BillEvent::AuditConfirm(AuditCheck::AgeCheck {
            min_age,
            id_seen,
            outcome,
        })
    }

    fn cashier_scan_of(sid: &str, p: &Product, q: Option<u32>) -> BillEvent {
        let BillEvent::Scan(s) = scan_of(sid, p, q) else {
            unreachable!("scan_of makes scans")
        };
        BillEvent::CashierScan(s)
    }

    #[test]
    fn issue_13_a_cashier_scan_adds_at_the_till_only_and_is_idempotent() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("a", &water(), None)).unwrap();
        assert_eq!(
            b.apply(&cashier_scan_of("c1", &water(), Some(2)))
                .unwrap_err()
                .to_string(),
            "the bill is open: cannot add an item at the till"
        );
        b.apply(&BillEvent::Submit).unwrap();
        let first = b.apply(&cashier_scan_of("c1", &water(), Some(2))).unwrap();
        assert!(!first.duplicate);
        assert_eq!(first.outcome.state, BillState::Submitted);
        // Merged into the customer's line of the same product.
        assert_eq!(first.outcome.line.as_ref().unwrap().quantity, Some(3));
        let again = b.apply(&cashier_scan_of("c1", &water(), Some(2))).unwrap();
        assert!(again.duplicate);
        assert_eq!(again.outcome, first.outcome);
        // The same id as a customer scan, or for another quantity, is a reuse.
        assert_eq!(
            b.apply(&cashier_scan_of("a", &water(), None)),
            Err(BillError::ScanIdReused(id("a")))
        );
        assert_eq!(
            b.apply(&cashier_scan_of("c1", &water(), Some(1))),
            Err(BillError::ScanIdReused(id("c1")))
        );
        b.apply(&BillEvent::AtTill).unwrap();
        b.apply(&cashier_scan_of("c2", &wine(), None)).unwrap();
        assert_eq!(b.min_age(), Some(18));
        assert_eq!(b.total().unwrap(), Minor(3 * 49 + 899));
        let json = serde_json::to_value(cashier_scan_of("c3", &water(), None)).unwrap();
        assert_eq!(json["type"], "cashier_scan");
    }

    #[test]
    fn issue_13_an_age_limited_bill_is_payable_only_after_an_ok_age_check() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("a", &water(), None)).unwrap();
        assert_eq!(b.age_gate(), Ok(()));
        b.apply(&scan_of("w", &wine(), None)).unwrap();
        assert_eq!(
            b.apply(&age_check(18, true, AgeOutcome::Ok)).unwrap_err(),
            BillError::Transition {
                state: BillState::Open,
                action: "confirm an audit"
            }
        );
        b.apply(&BillEvent::Submit).unwrap();
        assert_eq!(b.age_gate(), Err(BillError::AgeCheckNeeded { min_age: 18 }));
        assert_eq!(
            b.apply(&age_check(18, false, AgeOutcome::Ok)),
            Err(BillError::IdNotSeen)
        );
        assert_eq!(
            b.apply(&age_check(16, true, AgeOutcome::Ok)),
            Err(BillError::AgeLimitChanged {
                checked: 16,
                now: 18
            })
        );
        assert!(
            !b.apply(&age_check(18, true, AgeOutcome::Ok))
                .unwrap()
                .duplicate
        );
        assert!(
            b.apply(&age_check(18, true, AgeOutcome::Ok))
                .unwrap()
                .duplicate
        );
        assert_eq!(b.age_gate(), Ok(()));
        assert_eq!(b.state(), BillState::Submitted);
        let v = b.view().unwrap();
        assert_eq!(
            v.age_check,
            Some(AgeCheckView {
                min_age: 18,
                id_seen: true,
                outcome: AgeOutcome::Ok
            })
        );
        b.apply(&BillEvent::AtTill).unwrap();
        let total = b.total().unwrap();
        b.apply(&BillEvent::Paid {
            payment_id: "p".into(),
            amount_minor: total,
            method: "card".into(),
            till: None,
            tendered_minor: None,
            actor: None,
        })
        .unwrap();
    }

    #[test]
    fn issue_13_a_refused_age_check_needs_the_lines_voided_and_stays_refused() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("w", &wine(), Some(2))).unwrap();
        b.apply(&scan_of("a", &water(), None)).unwrap();
        b.apply(&BillEvent::Submit).unwrap();
        b.apply(&age_check(18, false, AgeOutcome::Refused)).unwrap();
        let wine_line = b.view().unwrap().lines[0].line;
        let refused = b.age_gate().unwrap_err();
        assert_eq!(
            refused,
            BillError::AgeCheckRefused {
                lines: vec![wine_line]
            }
        );
        assert_eq!(
            refused.to_string(),
            "the age check was refused: void the age-limited line(s) 1 (cashier voids) before payment"
        );
        assert_eq!(
            b.apply(&age_check(18, true, AgeOutcome::Ok)),
            Err(BillError::AgeCheckFinal)
        );
        let void = |sid: &str| BillEvent::CashierVoid {
            scan_id: id(sid),
            line: wine_line,
            reason: "customer under 18".into(),
        };
        b.apply(&void("v1")).unwrap();
        assert!(b.age_gate().is_err(), "one bottle is still on the bill");
        b.apply(&void("v2")).unwrap();
        assert_eq!(b.min_age(), None);
        assert_eq!(b.age_gate(), Ok(()));
        // Nothing left to check: a confirmation now is refused.
        assert_eq!(
            b.apply(&age_check(18, true, AgeOutcome::Ok)),
            Err(BillError::NoAgeLimit)
        );
    }

    #[test]
    fn issue_13_voiding_the_age_limited_lines_clears_the_gate_and_a_higher_limit_needs_a_new_check()
    {
        let mut b = Bill::new(Currency::EUR);
        let mut beer = wine();
        beer.gtin = Gtin::with_check_digit(&[4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 3]).unwrap();
        beer.min_age = Some(16);
        b.apply(&scan_of("b", &beer, None)).unwrap();
        b.apply(&BillEvent::Submit).unwrap();
        assert_eq!(b.age_gate(), Err(BillError::AgeCheckNeeded { min_age: 16 }));
        b.apply(&BillEvent::CashierVoid {
            scan_id: id("v"),
            line: 1,
            reason: "no ID".into(),
        })
        .unwrap();
        assert_eq!(b.age_gate(), Ok(()));
        b.apply(&cashier_scan_of("c", &beer, None)).unwrap();
        b.apply(&age_check(16, true, AgeOutcome::Ok)).unwrap();
        assert_eq!(b.age_gate(), Ok(()));
        // The customer brings wine to the till: 18 now, checked for 16.
        b.apply(&cashier_scan_of("c2", &wine(), None)).unwrap();
        assert_eq!(b.age_gate(), Err(BillError::AgeCheckNeeded { min_age: 18 }));
        b.apply(&age_check(18, true, AgeOutcome::Ok)).unwrap();
        assert_eq!(b.age_gate(), Ok(()));
    }

    #[test]
    fn issue_13_an_item_count_is_recorded_within_the_bill() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("a", &water(), Some(3))).unwrap();
        b.apply(&BillEvent::Submit).unwrap();
        let count = |n, outcome| {
            BillEvent::AuditConfirm(AuditCheck::Partial {
                items_counted: n,
                outcome,
            })
        };
        assert_eq!(
            b.apply(&count(4, CountOutcome::Ok)),
            Err(BillError::ItemsCounted {
                counted: 4,
                items: 3
            })
        );
        assert_eq!(
            b.apply(&count(0, CountOutcome::Ok)).unwrap_err().kind(),
            BillErrorKind::Invalid
        );
        b.apply(&count(3, CountOutcome::Mismatch)).unwrap();
        assert!(
            b.apply(&count(3, CountOutcome::Mismatch))
                .unwrap()
                .duplicate
        );
        b.apply(&count(2, CountOutcome::Ok)).unwrap();
        assert_eq!(
            b.view().unwrap().count_check,
            Some(CountCheckView {
                items_counted: 2,
                outcome: CountOutcome::Ok
            })
        );
        assert_eq!(
            serde_json::to_value(count(2, CountOutcome::Ok)).unwrap(),
            serde_json::json!({"type": "audit_confirm", "check": "partial", "items_counted": 2, "outcome": "ok"})
        );
        let back: BillEvent = serde_json::from_value(
            serde_json::to_value(age_check(18, true, AgeOutcome::Refused)).unwrap(),
        )
        .unwrap();
        assert_eq!(back, age_check(18, true, AgeOutcome::Refused));
    }

    #[test]
    fn log_events_serialise_and_replay() {
        let log = vec![
            scan_of("a", &water(), Some(2)),
            weigh("b", 1000),
            void_of("c", &water()),
            BillEvent::Submit,
        ];
        let json = serde_json::to_string(&log).unwrap();
        assert!(json.contains(r#""type":"scan""#), "{json}");
        let back: Vec<BillEvent> = serde_json::from_str(&json).unwrap();
        assert_eq!(back, log);
        let b = Bill::from_log(Currency::EUR, &back).unwrap();
        assert_eq!(b.state(), BillState::Submitted);
        assert_eq!(b.total().unwrap(), Minor(49 + 1990));
        // A log that cannot be replayed names the entry.
        let mut bad = back.clone();
        bad.push(scan_of("z", &water(), None));
        assert_eq!(Bill::from_log(Currency::EUR, &bad).unwrap_err().index, 4);
    }

    #[test]
    fn view_json_shape() {
        let mut b = Bill::new(Currency::EUR);
        b.apply(&scan_of("a", &water(), Some(2))).unwrap();
        b.apply(&weigh("b", 250)).unwrap();
        let v = serde_json::to_value(b.view().unwrap()).unwrap();
        assert_eq!(v["state"], "open");
        assert_eq!(v["currency"], "EUR");
        assert_eq!(v["total_minor"], 98 + 498);
        assert_eq!(v["lines"][0]["quantity"], 2);
        assert_eq!(v["lines"][0]["unit_price_minor"], 49);
        assert!(v["lines"][0].get("weight_g").is_none());
        assert_eq!(v["lines"][1]["weight_g"], 250);
        assert_eq!(v["lines"][1]["price_per_kg_minor"], 1990);
        assert_eq!(v["vat"][0]["vat_rate_bp"], 700);
    }

    #[test]
    fn limits_hold() {
        let mut b = Bill::new(Currency::EUR);
        for i in 0..10 {
            b.apply(&scan_of(&format!("q{i}"), &water(), Some(99)))
                .unwrap();
        }
        assert_eq!(
            b.apply(&scan_of("q10", &water(), Some(99))),
            Err(BillError::LineQuantity)
        );
        let mut b = Bill::new(Currency::EUR);
        for i in 0..MAX_LINES {
            b.apply(&weigh(&format!("w{i}"), 100)).unwrap();
        }
        assert_eq!(
            b.apply(&weigh("one-more", 100)),
            Err(BillError::TooManyLines)
        );
    }

    /// An arbitrary event over a small catalogue, so voids and merges actually meet.
    fn event_strategy() -> impl Strategy<Value = BillEvent> {
        let sid = "[a-f]{1,2}";
        // `Abandon` is final: rare, so most runs get far before (or without) it.
        prop_oneof![
            12 => (sid, 0usize..2, 1u32..=99).prop_map(|(s, which, q)| {
                scan_of(&s, &if which == 0 { water() } else { wine() }, Some(q))
            }),
            // A prefix-23 label holds five weight digits: 99 999 g is the most it can say.
            6 => (sid, 1u32..=MAX_WEIGHT_G.min(99_999)).prop_map(|(s, g)| weigh(&s, g)),
            6 => (sid, 0usize..3).prop_map(|(s, which)| {
                void_of(&s, [&water(), &wine(), &cheese()][which])
            }),
            2 => Just(BillEvent::Submit),
            2 => Just(BillEvent::Reopen { reason: "again".into() }),
            2 => Just(BillEvent::CancelCheckout),
            2 => Just(BillEvent::AtTill),
            2 => (sid, 1u32..6).prop_map(|(s, line)| BillEvent::CashierVoid {
                scan_id: ScanId::new(s).unwrap(), line, reason: "r".into() }),
            2 => (sid, 0usize..2, 1u32..=9).prop_map(|(s, which, q)| {
                let BillEvent::Scan(s) = scan_of(&s, &if which == 0 { water() } else { wine() }, Some(q)) else {
                    unreachable!("scan_of makes scans")
                };
                BillEvent::CashierScan(s)
            }),
            2 => (any::<bool>(), any::<bool>()).prop_map(|(seen, ok)| BillEvent::AuditConfirm(
                AuditCheck::AgeCheck {
                    min_age: 18,
                    id_seen: seen,
                    outcome: if ok { AgeOutcome::Ok } else { AgeOutcome::Refused },
                })),
            1 => Just(BillEvent::Abandon),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        /// Applying events one by one and replaying the accepted ones agree; refused events
        /// change nothing; lines always add up to the total and VAT groups to the total.
        #[test]
        fn apply_and_replay_agree(events in proptest::collection::vec(event_strategy(), 0..80)) {
            let mut bill = Bill::new(Currency::EUR);
            let mut log = Vec::new();
            for e in &events {
                let before = bill.clone();
                match bill.apply(e) {
                    Ok(a) if a.duplicate => prop_assert_eq!(&bill, &before),
                    Ok(a) => {
                        log.push(e.clone());
                        prop_assert_eq!(a.outcome.total_minor, bill.total().unwrap());
                    }
                    Err(_) => prop_assert_eq!(&bill, &before),
                }
                let v = bill.view().unwrap();
                let sum = Minor::checked_sum(v.lines.iter().map(|l| l.line_total_minor)).unwrap();
                prop_assert_eq!(sum, v.total_minor);
                let gross = Minor::checked_sum(v.vat.iter().map(|g| g.gross_minor)).unwrap();
                prop_assert_eq!(gross, v.total_minor);
                for g in &v.vat {
                    prop_assert_eq!(g.net_minor.0 + g.vat_minor.0, g.gross_minor.0);
                    prop_assert!(g.vat_minor.0 >= 0 && g.vat_minor <= g.gross_minor);
                }
                prop_assert!(v.lines.iter().all(|l| l.line_total_minor.0 >= 0));
                // The age gate opens only without an age-limited line or after an ok check
                // for the highest limit, and a refusal is never followed by an ok.
                if bill.age_gate().is_ok()
                    && let Some(age) = v.min_age
                {
                    let ok = matches!(v.age_check, Some(c) if c.outcome == AgeOutcome::Ok && c.min_age >= age && c.id_seen);
                    prop_assert!(ok, "{:?}", v);
                }
                if before.view().unwrap().age_check.is_some_and(|c| c.outcome == AgeOutcome::Refused) {
                    prop_assert_eq!(v.age_check.map(|c| c.outcome), Some(AgeOutcome::Refused));
                }
            }
            let replayed = Bill::from_log(Currency::EUR, &log).unwrap();
            prop_assert_eq!(&replayed, &bill);
            // Replaying with every event duplicated (retries that reached the log) changes nothing.
            let doubled: Vec<_> = log.iter().flat_map(|e| [e.clone(), e.clone()]).collect();
            if let Ok(twice) = Bill::from_log(Currency::EUR, &doubled) {
                prop_assert_eq!(twice.view().unwrap(), bill.view().unwrap());
            }
            // And the log survives JSON.
            let json = serde_json::to_string(&log).unwrap();
            let back: Vec<BillEvent> = serde_json::from_str(&json).unwrap();
            prop_assert_eq!(back, log);
        }
    }
}
