//! Refunds: money given back on lines of a paid bill.
//!
//! Owns: [`RefundRequest`] (what a cashier asks for), [`Prior`] (what earlier refunds of the
//! bill already took), [`plan`] (what this refund gives back, or why not), [`Refund`] (a
//! recorded refund as the API and its receipt show it) and the refund id's format. Pure: the
//! caller reads the bill and the earlier refunds inside the transaction that records the new
//! one (`db::refunds`), so two refunds racing for the same units see each other.
//!
//! # What may be refunded
//! Only a paid bill. A line is named by its `line` number (the bill's [`LineView::line`]). A
//! line of `q` units (its `quantity`; a weighed line counts 1, as in the bill's `item_count`)
//! gives back at most `q` units over all its refunds; asking for more than remains is
//! [`RefundError::OverRefund`], which names the line and what remains.
//!
//! # Amounts
//! Units `a+1 ..= a+k` of a line with total `T` and `q` units (after `a` refunded before) give
//! back `share(a+k) − share(a)` with `share(n) = ⌊T·n / q⌋`. So the refunds of a line add up to
//! exactly `T` once every unit is back, whatever the steps; for a line of identical units
//! (`T = unit × q`) every unit gives back exactly its unit price.
//!
//! # VAT
//! Per rate, like the bill's own breakdown, and cumulative over the bill's refunds: with `G₀`
//! the gross given back at a rate before and `G` this refund's gross at it,
//! `VAT = vat_in_gross(G₀ + G) − vat_in_gross(G₀)`, `net = G − VAT`. So per rate
//! `net + VAT = gross` on every refund, and once the whole bill is refunded the refunds' VAT
//! per rate adds up to exactly the sale's VAT at that rate (the tax office sees the sale
//! undone, not a rounding difference).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::domain::actor::Actor;
use crate::domain::bill::{
    BillState, BillView, LineView, MAX_LINES, MAX_REASON_CHARS, Method, VatGroup,
};
use crate::domain::money::{Minor, Overflow, VatRate, vat_in_gross};

/// Longest refund id \[bytes\] (printable ASCII, like a payment id).
pub const MAX_REFUND_ID_LEN: usize = 64;

/// One line of a refund request: `quantity` units of bill line `line`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LineRequest {
    /// The bill's line number ([`LineView::line`]).
    pub line: u32,
    /// Units to give back (1 for a weighed line).
    pub quantity: u32,
}

/// What a cashier asks to give back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RefundRequest {
    /// The lines, each at most once.
    pub lines: Vec<LineRequest>,
    /// Why (shown on the receipt); trimmed, 1 to [`MAX_REASON_CHARS`] characters.
    pub reason: String,
    /// How the money goes back.
    pub method: Method,
}

/// Units of one line given back by an earlier refund of the same bill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Prior {
    /// The bill's line number.
    pub line: u32,
    /// Units given back.
    pub quantity: u32,
    /// Money given back for them [minor units].
    pub amount_minor: Minor,
}

/// One line of a refund.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefundLine {
    /// The bill's line number.
    pub line: u32,
    /// The product's name as sold.
    pub name: String,
    /// Units given back (1 for a weighed line).
    pub quantity: u32,
    /// Weight of the weighed item given back \[g\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight_g: Option<u32>,
    /// Price of one unit as sold [minor units] (per-unit and price-label lines).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit_price_minor: Option<Minor>,
    /// Money given back for this line [minor units].
    pub amount_minor: Minor,
    /// The line's VAT rate [basis points].
    pub vat_rate_bp: VatRate,
}

/// What a refund gives back, before it is recorded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RefundPlan {
    /// The lines in the order asked.
    pub lines: Vec<RefundLine>,
    /// Sum of the lines [minor units].
    pub total_minor: Minor,
    /// VAT per rate of this refund (see the module doc), lowest rate first.
    pub vat: Vec<VatGroup>,
}

/// A recorded refund: what it gave back, how, why and by whom.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Refund {
    /// Its idempotency key.
    pub refund_id: String,
    /// The refunded (paid) bill.
    pub bill_id: i64,
    /// How the money went back.
    pub method: Method,
    /// Why.
    pub reason: String,
    /// The lines given back.
    pub lines: Vec<RefundLine>,
    /// Money given back [minor units].
    pub amount_minor: Minor,
    /// VAT per rate of this refund.
    pub vat: Vec<VatGroup>,
    /// The till it was given at, when the request said.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub till: Option<u32>,
    /// Who gave it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actor: Option<Actor>,
}

impl Refund {
    /// Whether `req` for `bill_id` at `till` is this refund asked again (a retry), rather than
    /// another refund under the same id. Lines compare as a set; the reason trimmed.
    pub fn answers(&self, bill_id: i64, req: &RefundRequest, till: Option<u32>) -> bool {
        let asked: BTreeSet<LineRequest> = req.lines.iter().copied().collect();
        let stored: BTreeSet<LineRequest> = self
            .lines
            .iter()
            .map(|l| LineRequest {
                line: l.line,
                quantity: l.quantity,
            })
            .collect();
        self.bill_id == bill_id
            && asked.len() == req.lines.len()
            && asked == stored
            && self.reason == req.reason.trim()
            && self.method == req.method
            && self.till == till
    }
}

/// Why a refund is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RefundError {
    /// A malformed refund id.
    #[error("refund_id must be 1 to 64 printable ASCII characters")]
    BadRefundId,
    /// No line asked for.
    #[error("a refund needs at least one line")]
    NoLines,
    /// More lines than a bill can have.
    #[error("a refund has at most {MAX_LINES} lines")]
    TooManyLines,
    /// A line asked for twice.
    #[error("line {0} is named twice: ask for each line once, with its whole quantity")]
    DuplicateLine(u32),
    /// A quantity of 0.
    #[error("line {0}: quantity must be at least 1")]
    ZeroQuantity(u32),
    /// No reason, or one too long.
    #[error("a reason is required (at most {MAX_REASON_CHARS} characters)")]
    Reason,
    /// The bill is not paid.
    #[error("bill is {0}: only a paid bill can be refunded")]
    NotPaid(BillState),
    /// A line number the bill does not have.
    #[error("line {0} is not on the bill")]
    UnknownLine(u32),
    /// More units than remain to give back.
    #[error("line {line} ({name}): {asked} asked, but only {remaining} of {sold} remain to refund")]
    OverRefund {
        /// The line.
        line: u32,
        /// Its product's name.
        name: String,
        /// Units asked.
        asked: u32,
        /// Units not yet refunded.
        remaining: u32,
        /// Units sold on the line.
        sold: u32,
    },
    /// A sum left `i64` (cannot happen within the bill's limits).
    #[error("amount out of range")]
    Overflow,
}

impl From<Overflow> for RefundError {
    fn from(_: Overflow) -> Self {
        RefundError::Overflow
    }
}

/// The two families of [`RefundError`], for the HTTP layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefundErrorKind {
    /// The bill's state, its lines or its earlier refunds stand in the way (HTTP 409).
    Conflict,
    /// The request can never succeed on this bill (HTTP 422).
    Invalid,
}

impl RefundError {
    /// Whether this is a conflict (409) or an invalid request (422).
    pub fn kind(&self) -> RefundErrorKind {
        use RefundError::*;
        match self {
            // A line the bill does not have conflicts with the bill, as a cashier void's
            // `BillError::NoSuchLine` does.
            NotPaid(_) | UnknownLine(_) | OverRefund { .. } => RefundErrorKind::Conflict,
            BadRefundId | NoLines | TooManyLines | DuplicateLine(_) | ZeroQuantity(_) | Reason
            | Overflow => RefundErrorKind::Invalid,
        }
    }
}

/// A valid refund id: 1 to [`MAX_REFUND_ID_LEN`] printable ASCII characters.
pub fn check_refund_id(id: &str) -> Result<(), RefundError> {
    if id.is_empty() || id.len() > MAX_REFUND_ID_LEN || !id.bytes().all(|b| b.is_ascii_graphic()) {
        Err(RefundError::BadRefundId)
    } else {
        Ok(())
    }
}

/// The request's own checks, before any bill is read: lines, quantities, the reason.
pub fn check_request(req: &RefundRequest) -> Result<(), RefundError> {
    if req.lines.is_empty() {
        return Err(RefundError::NoLines);
    }
    if req.lines.len() > MAX_LINES {
        return Err(RefundError::TooManyLines);
    }
    let mut seen = BTreeSet::new();
    for l in &req.lines {
        if !seen.insert(l.line) {
            return Err(RefundError::DuplicateLine(l.line));
        }
        if l.quantity == 0 {
            return Err(RefundError::ZeroQuantity(l.line));
        }
    }
    let reason = req.reason.trim();
    if reason.is_empty() || reason.chars().count() > MAX_REASON_CHARS {
        return Err(RefundError::Reason);
    }
    Ok(())
}

/// Units a line sold: its quantity, 1 for a weighed item.
pub fn units(line: &LineView) -> u32 {
    line.quantity.unwrap_or(1)
}

/// `⌊total × n / q⌋`: the part of a line's total that its first `n` of `q` units make up.
fn share(total: Minor, n: u32, q: u32) -> Result<Minor, Overflow> {
    if q == 0 {
        return Err(Overflow);
    }
    let v = i128::from(total.0) * i128::from(n) / i128::from(q);
    i64::try_from(v).map(Minor).map_err(|_| Overflow)
}

/// What refunding `req` on `bill` gives back after the refunds `prior` (see the module doc).
pub fn plan(
    bill: &BillView,
    prior: &[Prior],
    req: &RefundRequest,
) -> Result<RefundPlan, RefundError> {
    check_request(req)?;
    if bill.state != BillState::Paid {
        return Err(RefundError::NotPaid(bill.state));
    }
    let by_no: HashMap<u32, &LineView> = bill.lines.iter().map(|l| (l.line, l)).collect();
    let mut done_units: HashMap<u32, u32> = HashMap::new();
    let mut gross_before: BTreeMap<VatRate, Minor> = BTreeMap::new();
    for p in prior {
        let u = done_units.entry(p.line).or_default();
        *u = u.saturating_add(p.quantity);
        if let Some(l) = by_no.get(&p.line) {
            let g = gross_before.entry(l.vat_rate_bp).or_default();
            *g = g.checked_add(p.amount_minor)?;
        }
    }
    let mut lines = Vec::with_capacity(req.lines.len());
    for r in &req.lines {
        let l = by_no.get(&r.line).ok_or(RefundError::UnknownLine(r.line))?;
        let sold = units(l);
        let done = done_units.get(&r.line).copied().unwrap_or(0).min(sold);
        let remaining = sold - done;
        if r.quantity > remaining {
            return Err(RefundError::OverRefund {
                line: r.line,
                name: l.name.clone(),
                asked: r.quantity,
                remaining,
                sold,
            });
        }
        let amount = share(l.line_total_minor, done + r.quantity, sold)?.checked_sub(share(
            l.line_total_minor,
            done,
            sold,
        )?)?;
        lines.push(RefundLine {
            line: r.line,
            name: l.name.clone(),
            quantity: r.quantity,
            weight_g: l.weight_g,
            unit_price_minor: l.unit_price_minor,
            amount_minor: amount,
            vat_rate_bp: l.vat_rate_bp,
        });
    }
    let vat = vat_groups(&lines, &gross_before)?;
    Ok(RefundPlan {
        total_minor: Minor::checked_sum(lines.iter().map(|l| l.amount_minor))?,
        lines,
        vat,
    })
}

/// This refund's VAT per rate, cumulative over `gross_before` (see the module doc).
fn vat_groups(
    lines: &[RefundLine],
    gross_before: &BTreeMap<VatRate, Minor>,
) -> Result<Vec<VatGroup>, Overflow> {
    let mut groups: BTreeMap<VatRate, Minor> = BTreeMap::new();
    for l in lines {
        let g = groups.entry(l.vat_rate_bp).or_default();
        *g = g.checked_add(l.amount_minor)?;
    }
    groups
        .into_iter()
        .map(|(rate, gross)| {
            let before = gross_before.get(&rate).copied().unwrap_or_default();
            let vat = vat_in_gross(before.checked_add(gross)?, rate)
                .checked_sub(vat_in_gross(before, rate))?;
            Ok(VatGroup {
                vat_rate_bp: rate,
                gross_minor: gross,
                vat_minor: vat,
                net_minor: gross.checked_sub(vat)?,
            })
        })
        .collect()
}

impl fmt::Display for LineRequest {
    /// `3 × line 2`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} × line {}", self.quantity, self.line)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::bill::{Bill, BillEvent, Scan, ScanId};
    use crate::domain::gtin::{Gtin, LabelLayouts, label_code, resolve};
    use crate::domain::money::Currency;
    use crate::domain::product::{Pricing, Product};
    use proptest::prelude::*;

    fn product(i: u8, pricing: Pricing, bp: i64) -> Product {
        Product {
            gtin: Gtin::with_check_digit(&[4, 0, 0, 0, 0, 0, 0, 0, 0, 0, i / 10, i % 10]).unwrap(),
            name: format!("Product {i}"),
            pricing,
            vat_rate: VatRate::new(bp).unwrap(),
            min_age: None,
            active: true,
        }
    }

    /// A paid bill of `items`: (pricing, VAT bp, quantity; for per-kg: grams / 37).
    fn paid(items: &[(Pricing, i64, u32)]) -> BillView {
        let mut b = Bill::new(Currency::EUR);
        let layouts = LabelLayouts::default();
        for (i, (pricing, bp, qty)) in items.iter().enumerate() {
            let mut p = product(i as u8, *pricing, *bp);
            let (res, quantity) = match pricing {
                Pricing::Unit(_) => (resolve(p.gtin.as_str(), &layouts).unwrap(), Some(*qty)),
                Pricing::PerKg(_) => {
                    let code =
                        label_code(layouts.get("23").unwrap(), i as u32 + 1, qty * 37).unwrap();
                    let r = resolve(code.as_str(), &layouts).unwrap();
                    p.gtin = r.item.gtin();
                    (r, None)
                }
            };
            let id = ScanId::new(format!("s{i}")).unwrap();
            b.apply(&BillEvent::Scan(Scan::new(id, &res, &p, quantity).unwrap()))
                .unwrap();
        }
        b.apply(&BillEvent::Submit).unwrap();
        b.apply(&BillEvent::AtTill).unwrap();
        let total = b.total().unwrap();
        b.apply(&BillEvent::Paid {
            payment_id: "p".into(),
            amount_minor: total,
            method: "card".into(),
            till: Some(1),
            tendered_minor: None,
            actor: None,
        })
        .unwrap();
        b.view().unwrap()
    }

    fn req(lines: &[(u32, u32)]) -> RefundRequest {
        RefundRequest {
            lines: lines
                .iter()
                .map(|&(line, quantity)| LineRequest { line, quantity })
                .collect(),
            reason: "damaged".into(),
            method: Method::Cash,
        }
    }

    fn priors(plan: &RefundPlan) -> Vec<Prior> {
        plan.lines
            .iter()
            .map(|l| Prior {
                line: l.line,
                quantity: l.quantity,
                amount_minor: l.amount_minor,
            })
            .collect()
    }

    #[test]
    fn a_line_is_refunded_in_parts_and_never_beyond_what_was_sold() {
        // 3 × 1.29 at 7 %, 1 × 6.99 at 19 %.
        let bill = paid(&[
            (Pricing::Unit(Minor(129)), 700, 3),
            (Pricing::Unit(Minor(699)), 1900, 1),
        ]);
        let first = plan(&bill, &[], &req(&[(1, 2)])).unwrap();
        assert_eq!(first.total_minor, Minor(258));
        // 258 × 700 / 10700 = 16.88 → 17.
        assert_eq!(first.vat[0].vat_minor, Minor(17));
        assert_eq!(first.vat[0].net_minor, Minor(241));
        let done = priors(&first);
        let second = plan(&bill, &done, &req(&[(1, 1), (2, 1)])).unwrap();
        assert_eq!(second.total_minor, Minor(129 + 699));
        // Cumulative at 7 %: vat(387) − vat(258) = 25.3 → 25, − 17 = 8.
        assert_eq!(second.vat[0].vat_minor, Minor(8));
        // 699 × 1900 / 11900 = 111.6 → 112.
        assert_eq!(second.vat[1].vat_minor, Minor(112));
        let mut all = done.clone();
        all.extend(priors(&second));
        let third = plan(&bill, &all, &req(&[(1, 1)])).unwrap_err();
        assert_eq!(
            third,
            RefundError::OverRefund {
                line: 1,
                name: "Product 0".into(),
                asked: 1,
                remaining: 0,
                sold: 3
            }
        );
        assert_eq!(third.kind(), RefundErrorKind::Conflict);
        assert_eq!(
            third.to_string(),
            "line 1 (Product 0): 1 asked, but only 0 of 3 remain to refund"
        );
        let too_many = plan(&bill, &done, &req(&[(1, 2)])).unwrap_err();
        assert!(matches!(
            too_many,
            RefundError::OverRefund { remaining: 1, .. }
        ));
    }

    #[test]
    fn a_weighed_line_is_refunded_whole() {
        let bill = paid(&[(Pricing::PerKg(Minor(199)), 700, 20)]);
        let line = &bill.lines[0];
        assert_eq!(line.quantity, None);
        let p = plan(&bill, &[], &req(&[(line.line, 1)])).unwrap();
        assert_eq!(p.total_minor, line.line_total_minor);
        assert_eq!(p.lines[0].weight_g, line.weight_g);
        assert!(matches!(
            plan(&bill, &[], &req(&[(line.line, 2)])),
            Err(RefundError::OverRefund { sold: 1, .. })
        ));
    }

    #[test]
    fn bad_requests_and_lines_not_on_the_bill_are_refused() {
        let bill = paid(&[(Pricing::Unit(Minor(100)), 700, 2)]);
        assert_eq!(plan(&bill, &[], &req(&[])), Err(RefundError::NoLines));
        assert_eq!(
            plan(&bill, &[], &req(&[(1, 1), (1, 1)])),
            Err(RefundError::DuplicateLine(1))
        );
        assert_eq!(
            plan(&bill, &[], &req(&[(1, 0)])),
            Err(RefundError::ZeroQuantity(1))
        );
        assert_eq!(
            plan(&bill, &[], &req(&[(9, 1)])),
            Err(RefundError::UnknownLine(9))
        );
        assert_eq!(
            RefundError::UnknownLine(9).kind(),
            RefundErrorKind::Conflict
        );
        assert_eq!(
            RefundError::DuplicateLine(1).kind(),
            RefundErrorKind::Invalid
        );
        let mut blank = req(&[(1, 1)]);
        blank.reason = "   ".into();
        assert_eq!(plan(&bill, &[], &blank), Err(RefundError::Reason));
        blank.reason = "x".repeat(MAX_REASON_CHARS + 1);
        assert_eq!(plan(&bill, &[], &blank), Err(RefundError::Reason));
        let mut open = bill.clone();
        open.state = BillState::AtTill;
        assert_eq!(
            plan(&open, &[], &req(&[(1, 1)])),
            Err(RefundError::NotPaid(BillState::AtTill))
        );
        assert_eq!(check_refund_id(""), Err(RefundError::BadRefundId));
        assert_eq!(check_refund_id("a b"), Err(RefundError::BadRefundId));
        assert_eq!(
            check_refund_id(&"x".repeat(65)),
            Err(RefundError::BadRefundId)
        );
        assert_eq!(check_refund_id("rf-1"), Ok(()));
    }

    #[test]
    fn a_retry_is_told_from_another_refund() {
        let bill = paid(&[
            (Pricing::Unit(Minor(100)), 700, 2),
            (Pricing::Unit(Minor(250)), 1900, 1),
        ]);
        let asked = req(&[(2, 1), (1, 2)]);
        let p = plan(&bill, &[], &asked).unwrap();
        let refund = Refund {
            refund_id: "rf".into(),
            bill_id: 7,
            method: asked.method,
            reason: asked.reason.clone(),
            amount_minor: p.total_minor,
            lines: p.lines,
            vat: p.vat,
            till: Some(2),
            actor: None,
        };
        assert!(refund.answers(7, &asked, Some(2)));
        let mut reordered = req(&[(1, 2), (2, 1)]);
        reordered.reason = "  damaged ".into();
        assert!(
            refund.answers(7, &reordered, Some(2)),
            "order and spaces do not matter"
        );
        assert!(!refund.answers(8, &asked, Some(2)));
        assert!(!refund.answers(7, &asked, None));
        assert!(!refund.answers(7, &req(&[(1, 2)]), Some(2)));
        assert!(!refund.answers(7, &req(&[(2, 1), (1, 1)]), Some(2)));
        let mut card = asked.clone();
        card.method = Method::Card;
        assert!(!refund.answers(7, &card, Some(2)));
    }

    fn arb_item() -> impl Strategy<Value = (Pricing, i64, u32)> {
        (
            prop_oneof![
                3 => (1i64..=100_000).prop_map(|p| Pricing::Unit(Minor(p))),
                1 => (1i64..=100_000).prop_map(|p| Pricing::PerKg(Minor(p))),
            ],
            prop_oneof![Just(0i64), Just(700), Just(1900), 0i64..=10_000],
            1u32..=20,
        )
    }

    proptest! {
        /// Any bill refunded in any steps: no line goes beyond what it sold; each refund's VAT
        /// rows add up (net + VAT = gross, grosses = total); and once everything is back, the
        /// refunds add up to the bill's total and, per rate, to its gross and VAT exactly.
        #[test]
        fn refunds_in_any_steps_undo_the_sale_exactly(
            items in proptest::collection::vec(arb_item(), 1..8),
            steps in proptest::collection::vec((0usize..8, 1u32..=25), 0..40),
        ) {
            let bill = paid(&items);
            let mut prior: Vec<Prior> = Vec::new();
            let mut refunded: HashMap<u32, u32> = HashMap::new();
            let mut vat_back: BTreeMap<VatRate, (Minor, Minor)> = BTreeMap::new();
            let mut record = |p: &RefundPlan, prior: &mut Vec<Prior>, refunded: &mut HashMap<u32, u32>| {
                let mut gross = Minor::ZERO;
                for g in &p.vat {
                    assert_eq!(g.net_minor.0 + g.vat_minor.0, g.gross_minor.0);
                    assert!(g.vat_minor.0 >= 0 && g.vat_minor.0 <= g.gross_minor.0);
                    gross = gross.checked_add(g.gross_minor).unwrap();
                    let e = vat_back.entry(g.vat_rate_bp).or_default();
                    e.0 = e.0.checked_add(g.gross_minor).unwrap();
                    e.1 = e.1.checked_add(g.vat_minor).unwrap();
                }
                assert_eq!(gross, p.total_minor);
                for l in &p.lines {
                    *refunded.entry(l.line).or_default() += l.quantity;
                }
                prior.extend(priors(p));
            };
            for (i, q) in steps {
                let line = &bill.lines[i % bill.lines.len()];
                let left = units(line) - refunded.get(&line.line).copied().unwrap_or(0);
                match plan(&bill, &prior, &req(&[(line.line, q)])) {
                    Ok(p) => {
                        prop_assert!(q <= left);
                        record(&p, &mut prior, &mut refunded);
                    }
                    Err(RefundError::OverRefund { remaining, .. }) => {
                        prop_assert!(q > left);
                        prop_assert_eq!(remaining, left);
                    }
                    Err(e) => prop_assert!(false, "unexpected {e}"),
                }
            }
            // Whatever remains, in one refund.
            let rest: Vec<(u32, u32)> = bill
                .lines
                .iter()
                .map(|l| (l.line, units(l) - refunded.get(&l.line).copied().unwrap_or(0)))
                .filter(|(_, q)| *q > 0)
                .collect();
            if !rest.is_empty() {
                let p = plan(&bill, &prior, &req(&rest)).unwrap();
                record(&p, &mut prior, &mut refunded);
            }
            let total: i64 = prior.iter().map(|p| p.amount_minor.0).sum();
            prop_assert_eq!(total, bill.total_minor.0);
            for g in &bill.vat {
                let back = vat_back.get(&g.vat_rate_bp).copied().unwrap_or_default();
                prop_assert_eq!(back, (g.gross_minor, g.vat_minor));
            }
            for l in &bill.lines {
                let r = plan(&bill, &prior, &req(&[(l.line, 1)]));
                let over = matches!(r, Err(RefundError::OverRefund { remaining: 0, .. }));
                prop_assert!(over);
            }
        }
    }
}
