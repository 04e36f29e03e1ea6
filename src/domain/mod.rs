//! The domain: tillway's pure business core — money, codes, products, bills, and the trip and
//! till-queue state machines.
//!
//! PURE: plain data and functions. No IO, no clock, no tokio, sqlx or axum (`tests/purity.rs`
//! enforces it); the `db`, `runtime` and `http` layers call in and map the typed errors.
//!
//! * [`money`] — [`money::Minor`] (integer minor units), [`money::Currency`] (ISO 4217),
//!   [`money::VatRate`] (basis points), the VAT and weighed-price rounding rules.
//! * [`gtin`] — [`gtin::Gtin`] (GTIN-14), check digits, UPC-E, in-store label layouts, and
//!   [`gtin::resolve`] for what a scanner read.
//! * [`product`] — [`product::Product`], its exact JSON and validation.
//! * [`bill`] — [`bill::Bill`] folded from its [`bill::BillEvent`] log, the bill state machine,
//!   idempotent scans and voids, [`bill::BillView`] with totals and VAT per rate.
//! * [`demo`] — the demo catalogue ([`demo::catalogue`]), [`demo::synthetic`] products for
//!   load tests, and [`demo::code_to_scan`] (scale labels) for simulated shoppers.
//! * [`trip`] — the trip state machine of one trolley use ([`trip::Trip`], [`trip::TripEvent`]).
//! * [`abandoned`] — [`abandoned::OpenBills`]: the clock of open bills gone quiet (the
//!   `abandoned` alert).
//! * [`bay`] — [`bay::BayClaims`]: which trolley holds which spot of the trolley bay.
//! * [`fleet`] — the fleet's durable records: [`fleet::Pose`], [`fleet::TripRecord`],
//!   [`fleet::Durable`] (what the runtime saves and a restart reads back).
//! * [`till_queue`] — [`till_queue::TillQueues`]: FIFO per till, lane slots, the 2 m entry rule,
//!   open/close with redistribution, and the till choice by earliest estimated finish.
//! * [`audit`] — [`audit::decide`]: what the cashier checks (ready, partial, age check) by
//!   configurable [`audit::AuditRules`].
//! * [`import`] — [`import::parse_products`]: a product CSV, all rows or every bad row.
//! * [`actor`] — [`actor::Actor`]: who did it (a cashier, a device and its role, the simulation).
//! * [`receipt`] — [`receipt::Receipt`]: a paid bill's receipt, as 42-column text and as HTML
//!   for an 80 mm roll, with VAT per rate; [`receipt::RefundReceipt`] for a refund.
//! * [`refund`] — [`refund::plan`]: what a refund of a paid bill's lines gives back (never
//!   beyond what was sold), its amounts and VAT per rate; [`refund::Refund`] once recorded.
//!
//! # The scan path, as a handler uses it
//! 1. [`gtin::resolve`]`(code, &layouts)` → a [`gtin::Resolution`]; a [`gtin::CodeError`] is a 422.
//! 2. Look up `resolution.item.gtin()` in the catalogue (absent: 404).
//! 3. [`bill::Bill::outcome_of`]`(&scan_id)` answers a retry before anything else; otherwise
//!    [`bill::Scan::new`]`(scan_id, &resolution, &product, quantity)`.
//! 4. [`bill::Bill::apply`]`(&BillEvent::Scan(scan))`; unless `duplicate`, append the event (its
//!    JSON) to the bill's log and commit, then answer with the `outcome`. [`bill::BillError::kind`]
//!    says 409 or 422. `apply` changes the in-memory bill at once: if the log write can fail,
//!    apply to a clone and keep it only after the commit (or rebuild with `Bill::from_log`).

pub mod abandoned;
pub mod actor;
pub mod audit;
pub mod bay;
pub mod bill;
pub mod demo;
pub mod fleet;
pub mod gtin;
pub mod import;
pub mod money;
pub mod product;
pub mod receipt;
pub mod refund;
pub mod report;
pub mod till_queue;
pub mod trip;
