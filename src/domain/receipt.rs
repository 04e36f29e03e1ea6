//! The printed receipt of a paid bill: a 42-column text for a till printer and an HTML page for
//! an 80 mm roll, both laid out from one [`Receipt`].
//!
//! Owns: [`StoreInfo`] (what the receipt header says about the store), [`Receipt`] (a paid bill
//! with its number and time), [`Receipt::text`] and [`Receipt::html`]; and [`RefundReceipt`],
//! a refund's receipt laid out with the same helpers (`receipt/refund.rs`). Pure: the caller reads
//! the bill, the receipt row and the settings; nothing here touches a clock or the database.
//!
//! # What it shows
//! The store's name, address and VAT number; the receipt number, the bill, the trolley and the
//! till; the date and time in the store's time zone; every line as sold (voided units and lines
//! are already gone from the bill's lines, see `domain::bill`) with quantity or weight, unit
//! price and line total; the total; VAT per rate (net, VAT, gross); the payment method,
//! tendered and change; and who took the payment.
//!
//! # VAT
//! Exactly the bill's own breakdown ([`BillView::vat`]): prices are VAT-inclusive (gross), the
//! lines are summed per rate and `money::vat_in_gross` (half-even) is applied once per rate, so
//! per rate `net + VAT = gross` and the grosses add up to the total. Each rate gets a letter
//! (`A` for the lowest rate on the bill, then `B`, …) that marks the lines it applies to.
//!
//! # Columns
//! Every text line has at most [`COLUMNS`] characters (Unicode scalar values: the printer's
//! font is monospaced and the demo's names are Latin). Names, the address and amounts too wide
//! for one line wrap onto the next; a word longer than a line is cut.

use std::fmt::Write as _;

use crate::domain::actor::Actor;
use crate::domain::bill::{BillState, BillView, LineView, Payment};
use crate::domain::money::{Minor, VatRate};

mod refund;
pub use refund::RefundReceipt;

/// Characters per line of the text receipt (an 80 mm roll in the printer's standard font).
pub const COLUMNS: usize = 42;

/// The store as the receipt header names it (`TILLWAY_STORE_*`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoreInfo {
    /// The store's name.
    pub name: String,
    /// Its address; each `;` or newline starts a new line on the receipt.
    pub address: String,
    /// Its VAT registration number.
    pub vat_number: String,
}

/// Why a bill has no receipt.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReceiptError {
    /// The bill is not paid: no receipt yet.
    #[error("bill {bill} is {state}: a receipt exists only for a paid bill")]
    NotPaid {
        /// The bill.
        bill: i64,
        /// Its state.
        state: BillState,
    },
}

/// A sale receipt: a paid bill with its number and the moment it was issued.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Receipt {
    /// The receipt number (per store, from 1, no gap).
    pub number: i64,
    /// The bill's id.
    pub bill_id: i64,
    /// The trolley the bill belongs to.
    pub trolley: i64,
    /// When it was issued (the payment's commit), as local date and time in the store's time
    /// zone, e.g. `2026-12-18 07:15 CET` (the caller converts; see `http::receipts`).
    pub issued: String,
    /// The bill as it was paid.
    pub bill: BillView,
    payment: Payment,
}

impl Receipt {
    /// The receipt of `bill` (which must be paid).
    pub fn new(
        number: i64,
        bill_id: i64,
        trolley: i64,
        issued: String,
        bill: BillView,
    ) -> Result<Receipt, ReceiptError> {
        let payment = match (&bill.state, &bill.payment) {
            (BillState::Paid, Some(p)) => p.clone(),
            (state, _) => {
                return Err(ReceiptError::NotPaid {
                    bill: bill_id,
                    state: *state,
                });
            }
        };
        Ok(Receipt {
            number,
            bill_id,
            trolley,
            issued,
            bill,
            payment,
        })
    }

    /// The payment it records.
    pub fn payment(&self) -> &Payment {
        &self.payment
    }

    fn money(&self, m: Minor) -> String {
        self.bill.currency.format(m)
    }

    /// The letter of each VAT rate on the bill, lowest rate `A`.
    fn letters(&self) -> Vec<(VatRate, char)> {
        self.bill
            .vat
            .iter()
            .enumerate()
            .map(|(i, g)| (g.vat_rate_bp, letter(i)))
            .collect()
    }

    fn letter_of(&self, rate: VatRate) -> char {
        self.letters()
            .into_iter()
            .find(|(r, _)| *r == rate)
            .map_or('?', |(_, c)| c)
    }

    /// `2 x 1.29`, `0.532 kg x 1.99/kg`.
    fn quantity_text(&self, l: &LineView) -> String {
        match (
            l.quantity,
            l.weight_g,
            l.unit_price_minor,
            l.price_per_kg_minor,
        ) {
            (_, Some(g), _, Some(per_kg)) => {
                format!("{} kg x {}/kg", kilograms(g), self.money(per_kg))
            }
            (Some(q), _, Some(unit), _) => format!("{q} x {}", self.money(unit)),
            (Some(q), _, _, _) => format!("{q} x"),
            _ => String::new(),
        }
    }

    fn method(&self) -> String {
        let m = &self.payment.method;
        let mut c = m.chars();
        match c.next() {
            Some(first) => first.to_uppercase().chain(c).collect(),
            None => String::new(),
        }
    }

    fn cashier(&self) -> String {
        Actor::name_of(self.payment.actor.as_ref())
    }

    fn till(&self) -> String {
        self.payment
            .till
            .map_or_else(|| "-".to_owned(), |t| t.to_string())
    }

    /// The receipt for a till printer: lines of at most [`COLUMNS`] characters, each ending in
    /// `\n`.
    pub fn text(&self, store: &StoreInfo) -> String {
        let mut out = store_header(store);
        let rule = "-".repeat(COLUMNS);
        out.push(rule.clone());
        out.extend(two_col(&format!("Receipt {}", self.number), &self.issued));
        out.extend(two_col(
            &format!("Bill {}, trolley {}", self.bill_id, self.trolley),
            &format!("Till {}", self.till()),
        ));
        out.push(rule.clone());
        for l in &self.bill.lines {
            out.extend(wrap(&l.name, COLUMNS));
            let right = format!(
                "{} {}",
                self.money(l.line_total_minor),
                self.letter_of(l.vat_rate_bp)
            );
            out.extend(two_col(&format!("  {}", self.quantity_text(l)), &right));
        }
        out.push(rule.clone());
        out.extend(two_col(
            &format!("TOTAL {}", self.bill.currency.code()),
            &self.money(self.bill.total_minor),
        ));
        out.extend(two_col("Items", &self.bill.item_count.to_string()));
        out.push(rule.clone());
        out.extend(self.vat_text());
        out.push(rule.clone());
        out.extend(two_col(
            &self.method(),
            &self.money(self.payment.amount_minor),
        ));
        if let Some(t) = self.payment.tendered_minor {
            out.extend(two_col("Tendered", &self.money(t)));
        }
        if let Some(c) = self.payment.change_minor {
            out.extend(two_col("Change", &self.money(c)));
        }
        out.push(rule);
        out.extend(wrap(&format!("Cashier: {}", self.cashier()), COLUMNS));
        out.push(centre("Thank you for shopping with us"));
        let mut s = String::new();
        for l in out {
            s.push_str(l.trim_end());
            s.push('\n');
        }
        s
    }

    /// The VAT table: a header and one row per rate, or, when a row's amounts are too wide for
    /// the columns, one block of three lines per rate.
    fn vat_text(&self) -> Vec<String> {
        const W: [usize; 4] = [9, 11, 10, 12]; // rate, net, VAT, gross: 42 together
        let cells = |a: &str, b: &str, c: &str, d: &str| {
            format!(
                "{a:<w0$}{b:>w1$}{c:>w2$}{d:>w3$}",
                w0 = W[0],
                w1 = W[1],
                w2 = W[2],
                w3 = W[3]
            )
        };
        let mut rows = vec![cells("VAT", "net", "VAT", "gross")];
        let mut fits = true;
        for (g, (_, letter)) in self.bill.vat.iter().zip(self.letters()) {
            let rate = format!("{letter} {}", percent(g.vat_rate_bp));
            let amounts = [
                self.money(g.net_minor),
                self.money(g.vat_minor),
                self.money(g.gross_minor),
            ];
            // Each amount needs a space before it inside its column.
            fits &= rate.chars().count() <= W[0]
                && amounts
                    .iter()
                    .zip(&W[1..])
                    .all(|(a, w)| a.chars().count() < *w);
            rows.push(cells(&rate, &amounts[0], &amounts[1], &amounts[2]));
        }
        if fits {
            return rows;
        }
        let mut out = vec!["VAT".to_owned()];
        for (g, (_, letter)) in self.bill.vat.iter().zip(self.letters()) {
            out.push(format!("{letter} {}", percent(g.vat_rate_bp)));
            out.extend(two_col("  net", &self.money(g.net_minor)));
            out.extend(two_col("  VAT", &self.money(g.vat_minor)));
            out.extend(two_col("  gross", &self.money(g.gross_minor)));
        }
        out
    }

    /// The receipt as a self-contained HTML page for an 80 mm roll (`@page { size: 80mm
    /// auto }`, a monospaced font, no external assets). Its one `<style>` and one `<script>`
    /// (the Print button) carry `nonce`, which the response's Content-Security-Policy must
    /// allow (`style-src 'nonce-…'; script-src 'nonce-…'`). `nonce` must be base64 or hex.
    pub fn html(&self, store: &StoreInfo, nonce: &str) -> String {
        let e = escape;
        let mut h = String::new();
        let _ = write!(
            h,
            "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
             <title>Receipt {n} — {store}</title>\n<link rel=\"icon\" href=\"data:,\">\n<style nonce=\"{nonce}\">{css}</style>\n\
             </head>\n<body>\n<main class=\"receipt\" id=\"receipt\" data-number=\"{n}\" \
             data-bill=\"{bill}\">\n",
            n = self.number,
            store = e(&store.name),
            nonce = e(nonce),
            css = CSS,
            bill = self.bill_id,
        );
        let _ = write!(h, "<header>\n<h1 class=\"store\">{}</h1>\n", e(&store.name));
        for part in address_lines(&store.address) {
            let _ = writeln!(h, "<p class=\"address\">{}</p>", e(part));
        }
        let _ = write!(
            h,
            "<p class=\"vat-number\">VAT no. {}</p>\n</header>\n",
            e(&store.vat_number)
        );
        let _ = write!(
            h,
            "<dl class=\"meta\">\n<dt>Receipt</dt><dd class=\"number\">{}</dd>\n\
             <dt>Date</dt><dd class=\"issued\">{}</dd>\n<dt>Bill</dt><dd>{}</dd>\n\
             <dt>Trolley</dt><dd>{}</dd>\n<dt>Till</dt><dd>{}</dd>\n</dl>\n",
            self.number,
            e(&self.issued),
            self.bill_id,
            self.trolley,
            e(&self.till()),
        );
        h.push_str(
            "<table class=\"lines\">\n<thead><tr><th>Item</th><th>Qty</th><th>Price</th>\
             <th>Total</th><th></th></tr></thead>\n<tbody>\n",
        );
        for l in &self.bill.lines {
            let (qty, price) = match (l.weight_g, l.price_per_kg_minor) {
                (Some(g), Some(per_kg)) => (
                    format!("{} kg", kilograms(g)),
                    format!("{}/kg", self.money(per_kg)),
                ),
                _ => (
                    l.quantity.map_or_else(String::new, |q| q.to_string()),
                    l.unit_price_minor
                        .map_or_else(String::new, |p| self.money(p)),
                ),
            };
            let _ = writeln!(
                h,
                "<tr class=\"line\"><td class=\"name\">{}</td><td class=\"num\">{}</td>\
                 <td class=\"num\">{}</td><td class=\"num\">{}</td><td>{}</td></tr>",
                e(&l.name),
                e(&qty),
                e(&price),
                self.money(l.line_total_minor),
                self.letter_of(l.vat_rate_bp),
            );
        }
        let _ = write!(
            h,
            "</tbody>\n<tfoot><tr class=\"total\"><th colspan=\"3\">Total {}</th>\
             <td class=\"num\" id=\"total\">{}</td><td></td></tr></tfoot>\n</table>\n",
            e(self.bill.currency.code()),
            self.money(self.bill.total_minor),
        );
        h.push_str(
            "<table class=\"vat\">\n<thead><tr><th>VAT</th><th>Net</th><th>VAT</th>\
             <th>Gross</th></tr></thead>\n<tbody>\n",
        );
        for (g, (_, letter)) in self.bill.vat.iter().zip(self.letters()) {
            let _ = writeln!(
                h,
                "<tr class=\"vat-rate\"><td>{letter} {}</td><td class=\"num\">{}</td>\
                 <td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
                percent(g.vat_rate_bp),
                self.money(g.net_minor),
                self.money(g.vat_minor),
                self.money(g.gross_minor),
            );
        }
        h.push_str("</tbody>\n</table>\n<dl class=\"payment\">\n");
        let _ = writeln!(
            h,
            "<dt>{}</dt><dd class=\"num\">{}</dd>",
            e(&self.method()),
            self.money(self.payment.amount_minor)
        );
        if let Some(t) = self.payment.tendered_minor {
            let _ = writeln!(
                h,
                "<dt>Tendered</dt><dd class=\"num tendered\">{}</dd>",
                self.money(t)
            );
        }
        if let Some(c) = self.payment.change_minor {
            let _ = writeln!(
                h,
                "<dt>Change</dt><dd class=\"num change\">{}</dd>",
                self.money(c)
            );
        }
        let _ = write!(
            h,
            "<dt>Cashier</dt><dd class=\"cashier\">{}</dd>\n</dl>\n\
             <p class=\"thanks\">Thank you for shopping with us</p>\n</main>\n\
             <p class=\"actions\"><button type=\"button\" id=\"print\">Print</button></p>\n\
             <script nonce=\"{}\">{}</script>\n</body>\n</html>\n",
            e(&self.cashier()),
            e(nonce),
            SCRIPT,
        );
        h
    }
}

/// The page's style: an 80 mm roll, monospaced, black on white; the Print button not printed.
const CSS: &str = "\n@page { size: 80mm auto; margin: 3mm; }\n\
html { background: #eee; }\n\
body { margin: 0; font: 12px/1.35 \"DejaVu Sans Mono\", \"Liberation Mono\", Menlo, Consolas, monospace; color: #000; }\n\
.receipt { width: 74mm; margin: 8px auto; padding: 3mm; background: #fff; box-sizing: border-box; }\n\
header { text-align: center; }\n\
h1 { font-size: 15px; margin: 0 0 2px; }\n\
p { margin: 0; }\n\
dl { display: grid; grid-template-columns: auto 1fr; gap: 0 1ch; margin: 6px 0; padding: 4px 0; border-top: 1px dashed #000; }\n\
dd { margin: 0; text-align: right; }\n\
table { width: 100%; border-collapse: collapse; margin: 4px 0; border-top: 1px dashed #000; }\n\
th, td { padding: 1px 0 1px 1ch; text-align: left; vertical-align: top; }\n\
th:first-child, td:first-child { padding-left: 0; }\n\
.num { text-align: right; white-space: nowrap; }\n\
.name { overflow-wrap: anywhere; }\n\
.total th, .total td { font-weight: bold; border-top: 1px solid #000; }\n\
.thanks { text-align: center; margin-top: 6px; }\n\
.actions { text-align: center; margin: 8px; }\n\
@media print { html { background: #fff; } .receipt { width: auto; margin: 0; padding: 0; } .actions { display: none; } }\n";

/// The Print button (inline scripts run only with the response's nonce).
const SCRIPT: &str =
    "document.getElementById('print').addEventListener('click', () => window.print());";

/// The letter of the `i`-th VAT rate on a bill: `A`, `B`, … `Z`; `*` from the 27th on (a bill
/// has a few rates, so the letters never run out in practice).
fn letter(i: usize) -> char {
    u8::try_from(i)
        .ok()
        .filter(|i| *i < 26)
        .map_or('*', |i| char::from(b'A' + i))
}

/// `700` bp → `7.00%`.
fn percent(rate: VatRate) -> String {
    let bp = rate.bp();
    format!("{}.{:02}%", bp / 100, bp % 100)
}

/// `532` g → `0.532`.
fn kilograms(g: u32) -> String {
    format!("{}.{:03}", g / 1000, g % 1000)
}

/// The store's name, address and VAT number, each wrapped and centred: the top of every text
/// receipt, a sale's or a refund's.
fn store_header(store: &StoreInfo) -> Vec<String> {
    let mut out = Vec::new();
    for l in wrap(&store.name, COLUMNS) {
        out.push(centre(&l));
    }
    for part in address_lines(&store.address) {
        for l in wrap(part, COLUMNS) {
            out.push(centre(&l));
        }
    }
    for l in wrap(&format!("VAT no. {}", store.vat_number), COLUMNS) {
        out.push(centre(&l));
    }
    out
}

/// The address split at `;` and newlines, trimmed, empty parts dropped.
fn address_lines(address: &str) -> impl Iterator<Item = &str> {
    address
        .split([';', '\n'])
        .map(str::trim)
        .filter(|s| !s.is_empty())
}

/// `s` centred in [`COLUMNS`] (at most `COLUMNS` wide: callers wrap first).
fn centre(s: &str) -> String {
    let n = s.chars().count();
    let pad = COLUMNS.saturating_sub(n) / 2;
    format!("{}{s}", " ".repeat(pad))
}

/// `left` and `right` on one line, `right` flush right; when both do not fit with a space
/// between them, `left` (wrapped) and then `right` flush right on lines of their own.
fn two_col(left: &str, right: &str) -> Vec<String> {
    let (l, r) = (left.chars().count(), right.chars().count());
    if l + 1 + r <= COLUMNS {
        return vec![format!("{left}{}{right}", " ".repeat(COLUMNS - l - r))];
    }
    let mut out = wrap(left, COLUMNS);
    for part in wrap(right, COLUMNS) {
        let n = part.chars().count();
        out.push(format!("{}{part}", " ".repeat(COLUMNS - n)));
    }
    out
}

/// `s` broken into lines of at most `width` characters, at spaces where possible; a word
/// longer than `width` is cut. Keeps leading spaces of the first line (indentation).
fn wrap(s: &str, width: usize) -> Vec<String> {
    let indent: String = s.chars().take_while(|c| *c == ' ').collect();
    let indent = if indent.len() >= width {
        String::new()
    } else {
        indent
    };
    let mut lines = Vec::new();
    let mut cur = indent.clone();
    let mut cur_len = indent.len();
    let base = indent.len();
    for word in s.split_whitespace() {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            let room = if cur_len == base {
                width - cur_len
            } else {
                width.saturating_sub(cur_len + 1)
            };
            if word.len() <= room {
                if cur_len > base {
                    cur.push(' ');
                    cur_len += 1;
                }
                cur.extend(word.iter());
                cur_len += word.len();
                break;
            }
            if cur_len > base {
                lines.push(std::mem::replace(&mut cur, indent.clone()));
                cur_len = base;
                continue;
            }
            // A word longer than the whole line: cut it.
            let rest = word.split_off(room);
            cur.extend(word.iter());
            lines.push(std::mem::replace(&mut cur, indent.clone()));
            cur_len = base;
            word = rest;
        }
    }
    if cur_len > base || lines.is_empty() {
        lines.push(cur);
    }
    lines
}

/// `s` with `& < > " '` escaped for HTML text and attribute values.
fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::actor::Actor;
    use crate::domain::bill::{Bill, BillEvent, Scan, ScanId, Void};
    use crate::domain::gtin::{Gtin, LabelLayouts, Resolution, label_code, resolve};
    use crate::domain::money::Currency;
    use crate::domain::product::{Pricing, Product};
    use proptest::prelude::*;

    fn store() -> StoreInfo {
        StoreInfo {
            name: "Tillway Demo Market".into(),
            address: "Hauptstraße 1; 10115 Berlin".into(),
            vat_number: "DE123456789".into(),
        }
    }

    fn product(i: u8, name: &str, pricing: Pricing, bp: i64) -> Product {
        Product {
            gtin: Gtin::with_check_digit(&[4, 0, 0, 0, 0, 0, 0, 0, 0, 0, i / 10, i % 10]).unwrap(),
            name: name.into(),
            pricing,
            vat_rate: VatRate::new(bp).unwrap(),
            min_age: None,
            active: true,
        }
    }

    fn res(p: &Product) -> Resolution {
        resolve(p.gtin.as_str(), &LabelLayouts::default()).unwrap()
    }

    /// A prefix-23 weight label for item `item` and its base product's GTIN.
    fn weight_label(item: u32, grams: u32) -> Resolution {
        let layouts = LabelLayouts::default();
        let code = label_code(layouts.get("23").unwrap(), item, grams).unwrap();
        resolve(code.as_str(), &layouts).unwrap()
    }

    /// A paid bill: 2 × milk 1.29 (7 %), 1 × wine 6.99 (19 %, one more voided), 532 g bananas
    /// at 1.99/kg (7 %), cash 20.00.
    fn paid_bill() -> BillView {
        let milk = product(1, "Oat milk 1 l", Pricing::Unit(Minor(129)), 700);
        let wine = product(
            2,
            "Riesling trocken 0.75 l",
            Pricing::Unit(Minor(699)),
            1900,
        );
        let mut b = Bill::new(Currency::EUR);
        let id = |s: &str| ScanId::new(s).unwrap();
        b.apply(&BillEvent::Scan(
            Scan::new(id("s1"), &res(&milk), &milk, Some(2)).unwrap(),
        ))
        .unwrap();
        b.apply(&BillEvent::Scan(
            Scan::new(id("s2"), &res(&wine), &wine, Some(2)).unwrap(),
        ))
        .unwrap();
        b.apply(&BillEvent::Void(Void::new(id("v1"), &res(&wine))))
            .unwrap();
        b.apply(&BillEvent::Submit).unwrap();
        b.apply(&BillEvent::AtTill).unwrap();
        let total = b.total().unwrap();
        b.apply(&BillEvent::Paid {
            payment_id: "pay-1".into(),
            amount_minor: total,
            method: "cash".into(),
            till: Some(2),
            tendered_minor: Some(Minor(2000)),
            actor: Some(Actor::Cashier {
                username: "anna".into(),
            }),
        })
        .unwrap();
        b.view().unwrap()
    }

    fn receipt(bill: BillView) -> Receipt {
        Receipt::new(42, 7, 5, "2026-12-18 07:15 CET".into(), bill).unwrap()
    }

    #[test]
    fn the_text_receipt_shows_everything_in_42_columns() {
        let r = receipt(paid_bill());
        let t = r.text(&store());
        for l in t.lines() {
            assert!(l.chars().count() <= COLUMNS, "{l:?} is too wide");
        }
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0].trim(), "Tillway Demo Market");
        assert_eq!(lines[1].trim(), "Hauptstraße 1");
        assert_eq!(lines[2].trim(), "10115 Berlin");
        assert_eq!(lines[3].trim(), "VAT no. DE123456789");
        // Worked by hand: milk 2 × 1.29 = 2.58 (A, 7 %), wine 1 × 6.99 (B, 19 %): 9.57.
        // VAT A: 258 × 700 / 10700 = 16.88 → 17, net 241; B: 699 × 1900 / 11900 = 111.6 → 112,
        // net 587. Change 20.00 − 9.57 = 10.43.
        for want in [
            "Receipt 42            2026-12-18 07:15 CET",
            "Bill 7, trolley 5                   Till 2",
            "Oat milk 1 l",
            "  2 x 1.29                          2.58 A",
            "Riesling trocken 0.75 l",
            "  1 x 6.99                          6.99 B",
            "TOTAL EUR                             9.57",
            "A 7.00%         2.41      0.17        2.58",
            "B 19.00%        5.87      1.12        6.99",
            "Cash                                  9.57",
            "Tendered                             20.00",
            "Change                               10.43",
            "Cashier: anna",
        ] {
            assert!(lines.contains(&want), "missing {want:?} in\n{t}");
        }
        assert!(!t.contains("2 x 6.99"), "the voided unit is not sold:\n{t}");
    }

    #[test]
    fn the_html_receipt_is_escaped_and_carries_the_nonce() {
        let mut s = store();
        s.name = "Bob's <Market> & Co".into();
        let h = receipt(paid_bill()).html(&s, "abc123");
        assert!(h.contains("<h1 class=\"store\">Bob&#39;s &lt;Market&gt; &amp; Co</h1>"));
        assert!(h.contains("<style nonce=\"abc123\">"));
        assert!(h.contains("<script nonce=\"abc123\">"));
        assert!(h.contains("@page { size: 80mm auto;"));
        assert!(h.contains("<dd class=\"number\">42</dd>"));
        assert!(h.contains("<td class=\"num\" id=\"total\">9.57</td>"));
        assert!(h.contains("<dd class=\"cashier\">anna</dd>"));
        assert!(h.contains("<dd class=\"num change\">10.43</dd>"));
        assert!(
            !h.contains("http://") && !h.contains("https://"),
            "no external assets"
        );
    }

    #[test]
    fn an_unpaid_bill_has_no_receipt() {
        let mut v = paid_bill();
        v.state = BillState::AtTill;
        assert_eq!(
            Receipt::new(1, 7, 5, String::new(), v),
            Err(ReceiptError::NotPaid {
                bill: 7,
                state: BillState::AtTill
            })
        );
    }

    #[test]
    fn wrap_breaks_at_spaces_and_cuts_long_words() {
        assert_eq!(wrap("ab cd ef", 5), vec!["ab cd", "ef"]);
        assert_eq!(wrap("abcdefgh", 3), vec!["abc", "def", "gh"]);
        assert_eq!(wrap("  x y", 4), vec!["  x", "  y"]);
        assert_eq!(wrap("", 4), vec![""]);
        assert_eq!(two_col("a", "b"), vec![format!("a{}b", " ".repeat(40))]);
    }

    #[test]
    fn the_sale_without_actor_or_till_still_renders() {
        let mut v = paid_bill();
        if let Some(p) = v.payment.as_mut() {
            p.actor = None;
            p.till = None;
        }
        let t = receipt(v).text(&store());
        assert!(t.contains("Cashier: not recorded"), "{t}");
        assert!(t.contains("Till -"), "{t}");
    }

    fn arb_line() -> impl Strategy<Value = (String, Pricing, i64, u32)> {
        (
            "[A-Za-zäöü0-9][A-Za-zäöü0-9 ]{0,89}",
            prop_oneof![
                (1i64..=100_000_000).prop_map(|p| Pricing::Unit(Minor(p))),
                (1i64..=100_000_000).prop_map(|p| Pricing::PerKg(Minor(p))),
            ],
            prop_oneof![Just(0i64), Just(700), Just(1900), 0i64..=10_000],
            1u32..=99,
        )
    }

    proptest! {
        /// For any paid bill: every text line fits 42 columns, per rate net + VAT = gross, the
        /// grosses add up to the total, and every line's total is printed.
        #[test]
        fn any_receipt_fits_and_adds_up(
            lines in proptest::collection::vec(arb_line(), 1..12),
            name in "[A-Za-z &]{1,120}",
            cash in proptest::bool::ANY,
        ) {
            let mut b = Bill::new(Currency::EUR);
            for (i, (pname, pricing, bp, qty)) in lines.iter().enumerate() {
                let mut p = product(i as u8, pname.trim(), *pricing, *bp);
                let (resolution, quantity) = match pricing {
                    Pricing::Unit(_) => (res(&p), Some(*qty)),
                    Pricing::PerKg(_) => {
                        let r = weight_label(i as u32 + 1, qty * 37);
                        p.gtin = r.item.gtin();
                        (r, None)
                    }
                };
                let id = ScanId::new(format!("s{i}")).unwrap();
                b.apply(&BillEvent::Scan(Scan::new(id, &resolution, &p, quantity).unwrap())).unwrap();
            }
            b.apply(&BillEvent::Submit).unwrap();
            b.apply(&BillEvent::AtTill).unwrap();
            let total = b.total().unwrap();
            b.apply(&BillEvent::Paid {
                payment_id: "p".into(),
                amount_minor: total,
                method: if cash { "cash".into() } else { "card".into() },
                till: Some(1),
                tendered_minor: cash.then_some(Minor(total.0 + 1234)),
                actor: Some(Actor::Device { device_id: 1, role: "admin".into() }),
            }).unwrap();
            let view = b.view().unwrap();
            let mut s = store();
            s.name = name;
            let r = Receipt::new(i64::MAX, i64::MAX, 20, "2026-12-18 07:15 CET".into(), view.clone()).unwrap();
            let t = r.text(&s);
            for l in t.lines() {
                prop_assert!(l.chars().count() <= COLUMNS, "{:?} is too wide", l);
            }
            let mut gross = 0i64;
            for g in &view.vat {
                prop_assert_eq!(g.net_minor.0 + g.vat_minor.0, g.gross_minor.0);
                gross += g.gross_minor.0;
            }
            prop_assert_eq!(gross, view.total_minor.0);
            for l in &view.lines {
                prop_assert!(t.contains(&Currency::EUR.format(l.line_total_minor)));
            }
            prop_assert!(t.contains("TOTAL EUR"));
        }
    }
}
