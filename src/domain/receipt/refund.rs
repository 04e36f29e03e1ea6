//! The receipt of a refund: the same header, columns, VAT table and page as a sale's (the
//! helpers of `domain::receipt`), with the amounts given back shown negative and the sale it
//! undoes named by its receipt number and date.

use std::fmt::Write as _;

use super::{
    COLUMNS, CSS, SCRIPT, StoreInfo, address_lines, centre, escape, letter, percent, store_header,
    two_col, wrap,
};
use crate::domain::money::{Currency, Minor, VatRate};
use crate::domain::refund::{Refund, RefundLine};

/// A refund receipt: a recorded refund with its own number (from the store's one sequence)
/// and the sale receipt it refers to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RefundReceipt {
    /// This receipt's number (per store, from 1, no gap: shared with sales).
    pub number: i64,
    /// When it was issued (the refund's commit), local date and time in the store's zone.
    pub issued: String,
    /// The sale receipt's number.
    pub sale_number: i64,
    /// When the sale receipt was issued, in the same form.
    pub sale_issued: String,
    /// The trolley the bill belonged to.
    pub trolley: i64,
    /// The bill's currency.
    pub currency: Currency,
    /// What was given back.
    pub refund: Refund,
}

impl RefundReceipt {
    fn money(&self, m: Minor) -> String {
        self.currency.format(m)
    }

    /// `m` given back: shown negative.
    fn back(&self, m: Minor) -> String {
        self.money(Minor(-m.0))
    }

    fn letter_of(&self, rate: VatRate) -> char {
        self.refund
            .vat
            .iter()
            .position(|g| g.vat_rate_bp == rate)
            .map_or('?', letter)
    }

    fn quantity_text(&self, l: &RefundLine) -> String {
        match (l.weight_g, l.unit_price_minor) {
            (Some(g), _) => format!("{}.{:03} kg", g / 1000, g % 1000),
            (None, Some(unit)) => format!("-{} x {}", l.quantity, self.money(unit)),
            (None, None) => format!("-{} x", l.quantity),
        }
    }

    fn method(&self) -> &'static str {
        match self.refund.method {
            crate::domain::bill::Method::Card => "Refunded to card",
            crate::domain::bill::Method::Cash => "Refunded in cash",
        }
    }

    fn cashier(&self) -> String {
        crate::domain::actor::Actor::name_of(self.refund.actor.as_ref())
    }

    fn till(&self) -> String {
        self.refund
            .till
            .map_or_else(|| "-".to_owned(), |t| t.to_string())
    }

    /// The receipt for a till printer: lines of at most [`COLUMNS`] characters, each ending in
    /// `\n`.
    pub fn text(&self, store: &StoreInfo) -> String {
        let mut out = store_header(store);
        let rule = "-".repeat(COLUMNS);
        out.push(rule.clone());
        out.push(centre("REFUND"));
        out.extend(two_col(&format!("Receipt {}", self.number), &self.issued));
        out.extend(two_col(
            &format!("Refund of receipt {}", self.sale_number),
            &self.sale_issued,
        ));
        out.extend(two_col(
            &format!("Bill {}, trolley {}", self.refund.bill_id, self.trolley),
            &format!("Till {}", self.till()),
        ));
        out.push(rule.clone());
        for l in &self.refund.lines {
            out.extend(wrap(&l.name, COLUMNS));
            let right = format!(
                "{} {}",
                self.back(l.amount_minor),
                self.letter_of(l.vat_rate_bp)
            );
            out.extend(two_col(&format!("  {}", self.quantity_text(l)), &right));
        }
        out.push(rule.clone());
        out.extend(two_col(
            &format!("REFUND {}", self.currency.code()),
            &self.back(self.refund.amount_minor),
        ));
        let items: u32 = self.refund.lines.iter().map(|l| l.quantity).sum();
        out.extend(two_col("Items", &items.to_string()));
        out.push(rule.clone());
        out.extend(self.vat_text());
        out.push(rule.clone());
        out.extend(two_col(
            self.method(),
            &self.money(self.refund.amount_minor),
        ));
        out.extend(wrap(&format!("Reason: {}", self.refund.reason), COLUMNS));
        out.push(rule);
        out.extend(wrap(&format!("Cashier: {}", self.cashier()), COLUMNS));
        let mut s = String::new();
        for l in out {
            s.push_str(l.trim_end());
            s.push('\n');
        }
        s
    }

    /// The VAT given back: a header and one row per rate, or blocks of lines when too wide.
    fn vat_text(&self) -> Vec<String> {
        const W: [usize; 4] = [9, 11, 10, 12];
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
        for (i, g) in self.refund.vat.iter().enumerate() {
            let rate = format!("{} {}", letter(i), percent(g.vat_rate_bp));
            let amounts = [
                self.back(g.net_minor),
                self.back(g.vat_minor),
                self.back(g.gross_minor),
            ];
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
        for (i, g) in self.refund.vat.iter().enumerate() {
            out.push(format!("{} {}", letter(i), percent(g.vat_rate_bp)));
            out.extend(two_col("  net", &self.back(g.net_minor)));
            out.extend(two_col("  VAT", &self.back(g.vat_minor)));
            out.extend(two_col("  gross", &self.back(g.gross_minor)));
        }
        out
    }

    /// The receipt as a self-contained HTML page for an 80 mm roll, like the sale's
    /// (`Receipt::html`): one `<style>` and one `<script>` carrying `nonce`.
    pub fn html(&self, store: &StoreInfo, nonce: &str) -> String {
        let e = escape;
        let mut h = String::new();
        let _ = write!(
            h,
            "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
             <title>Refund receipt {n} — {store}</title>\n<link rel=\"icon\" href=\"data:,\">\n\
             <style nonce=\"{nonce}\">{css}</style>\n</head>\n<body>\n\
             <main class=\"receipt refund\" id=\"receipt\" data-number=\"{n}\" data-bill=\"{bill}\" \
             data-sale-number=\"{sale}\">\n",
            n = self.number,
            store = e(&store.name),
            nonce = e(nonce),
            css = CSS,
            bill = self.refund.bill_id,
            sale = self.sale_number,
        );
        let _ = write!(h, "<header>\n<h1 class=\"store\">{}</h1>\n", e(&store.name));
        for part in address_lines(&store.address) {
            let _ = writeln!(h, "<p class=\"address\">{}</p>", e(part));
        }
        let _ = write!(
            h,
            "<p class=\"vat-number\">VAT no. {}</p>\n<h2 class=\"kind\">Refund</h2>\n</header>\n",
            e(&store.vat_number)
        );
        let _ = write!(
            h,
            "<dl class=\"meta\">\n<dt>Receipt</dt><dd class=\"number\">{}</dd>\n\
             <dt>Date</dt><dd class=\"issued\">{}</dd>\n\
             <dt>Refund of</dt><dd class=\"sale\">receipt <span class=\"sale-number\">{}</span> \
             of <span class=\"sale-issued\">{}</span></dd>\n<dt>Bill</dt><dd>{}</dd>\n\
             <dt>Trolley</dt><dd>{}</dd>\n<dt>Till</dt><dd>{}</dd>\n</dl>\n",
            self.number,
            e(&self.issued),
            self.sale_number,
            e(&self.sale_issued),
            self.refund.bill_id,
            self.trolley,
            e(&self.till()),
        );
        h.push_str(
            "<table class=\"lines\">\n<thead><tr><th>Item</th><th>Qty</th><th>Price</th>\
             <th>Total</th><th></th></tr></thead>\n<tbody>\n",
        );
        for l in &self.refund.lines {
            let (qty, price) = match (l.weight_g, l.unit_price_minor) {
                (Some(g), _) => (format!("{}.{:03} kg", g / 1000, g % 1000), String::new()),
                (None, unit) => (
                    format!("-{}", l.quantity),
                    unit.map_or_else(String::new, |p| self.money(p)),
                ),
            };
            let _ = writeln!(
                h,
                "<tr class=\"line\"><td class=\"name\">{}</td><td class=\"num\">{}</td>\
                 <td class=\"num\">{}</td><td class=\"num\">{}</td><td>{}</td></tr>",
                e(&l.name),
                e(&qty),
                e(&price),
                self.back(l.amount_minor),
                self.letter_of(l.vat_rate_bp),
            );
        }
        let _ = write!(
            h,
            "</tbody>\n<tfoot><tr class=\"total\"><th colspan=\"3\">Refund {}</th>\
             <td class=\"num\" id=\"total\">{}</td><td></td></tr></tfoot>\n</table>\n",
            e(self.currency.code()),
            self.back(self.refund.amount_minor),
        );
        h.push_str(
            "<table class=\"vat\">\n<thead><tr><th>VAT</th><th>Net</th><th>VAT</th>\
             <th>Gross</th></tr></thead>\n<tbody>\n",
        );
        for (i, g) in self.refund.vat.iter().enumerate() {
            let _ = writeln!(
                h,
                "<tr class=\"vat-rate\"><td>{} {}</td><td class=\"num\">{}</td>\
                 <td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
                letter(i),
                percent(g.vat_rate_bp),
                self.back(g.net_minor),
                self.back(g.vat_minor),
                self.back(g.gross_minor),
            );
        }
        h.push_str("</tbody>\n</table>\n<dl class=\"payment\">\n");
        let _ = writeln!(
            h,
            "<dt>{}</dt><dd class=\"num method\">{}</dd>",
            e(self.method()),
            self.money(self.refund.amount_minor)
        );
        let _ = write!(
            h,
            "<dt>Reason</dt><dd class=\"reason\">{}</dd>\n\
             <dt>Cashier</dt><dd class=\"cashier\">{}</dd>\n</dl>\n</main>\n\
             <p class=\"actions\"><button type=\"button\" id=\"print\">Print</button></p>\n\
             <script nonce=\"{}\">{}</script>\n</body>\n</html>\n",
            e(&self.refund.reason),
            e(&self.cashier()),
            e(nonce),
            SCRIPT,
        );
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::actor::Actor;
    use crate::domain::bill::{Method, VatGroup};

    fn store() -> StoreInfo {
        StoreInfo {
            name: "Tillway Demo Market".into(),
            address: "Hauptstraße 1; 10115 Berlin".into(),
            vat_number: "DE123456789".into(),
        }
    }

    /// 2 × oat milk 1.29 (7 %) and one Riesling 6.99 (19 %) given back in cash.
    fn receipt() -> RefundReceipt {
        let rate = |bp| VatRate::new(bp).unwrap();
        RefundReceipt {
            number: 43,
            issued: "2026-12-19 10:02 CET".into(),
            sale_number: 42,
            sale_issued: "2026-12-18 07:15 CET".into(),
            trolley: 5,
            currency: Currency::EUR,
            refund: Refund {
                refund_id: "rf-1".into(),
                bill_id: 7,
                method: Method::Cash,
                reason: "Milk <sour> & wine corked".into(),
                lines: vec![
                    RefundLine {
                        line: 1,
                        name: "Oat milk 1 l".into(),
                        quantity: 2,
                        weight_g: None,
                        unit_price_minor: Some(Minor(129)),
                        amount_minor: Minor(258),
                        vat_rate_bp: rate(700),
                    },
                    RefundLine {
                        line: 2,
                        name: "Riesling trocken 0.75 l".into(),
                        quantity: 1,
                        weight_g: None,
                        unit_price_minor: Some(Minor(699)),
                        amount_minor: Minor(699),
                        vat_rate_bp: rate(1900),
                    },
                ],
                amount_minor: Minor(957),
                vat: vec![
                    VatGroup {
                        vat_rate_bp: rate(700),
                        gross_minor: Minor(258),
                        vat_minor: Minor(17),
                        net_minor: Minor(241),
                    },
                    VatGroup {
                        vat_rate_bp: rate(1900),
                        gross_minor: Minor(699),
                        vat_minor: Minor(112),
                        net_minor: Minor(587),
                    },
                ],
                till: Some(2),
                actor: Some(Actor::Cashier {
                    username: "anna".into(),
                }),
            },
        }
    }

    #[test]
    fn the_text_refund_names_the_sale_and_fits_42_columns() {
        let t = receipt().text(&store());
        for l in t.lines() {
            assert!(l.chars().count() <= COLUMNS, "{l:?} is too wide");
        }
        let lines: Vec<&str> = t.lines().collect();
        for want in [
            "                  REFUND",
            "Receipt 43            2026-12-19 10:02 CET",
            "Refund of receipt 42  2026-12-18 07:15 CET",
            "Bill 7, trolley 5                   Till 2",
            "Oat milk 1 l",
            "  -2 x 1.29                        -2.58 A",
            "  -1 x 6.99                        -6.99 B",
            "REFUND EUR                           -9.57",
            "Items                                    3",
            "A 7.00%        -2.41     -0.17       -2.58",
            "B 19.00%       -5.87     -1.12       -6.99",
            "Refunded in cash                      9.57",
            "Reason: Milk <sour> & wine corked",
            "Cashier: anna",
        ] {
            assert!(lines.contains(&want), "missing {want:?} in\n{t}");
        }
    }

    #[test]
    fn the_html_refund_is_escaped_names_the_sale_and_carries_the_nonce() {
        let h = receipt().html(&store(), "n0nce");
        assert!(h.contains("<style nonce=\"n0nce\">"));
        assert!(h.contains("<script nonce=\"n0nce\">"));
        assert!(h.contains("@page { size: 80mm auto;"));
        assert!(h.contains("data-sale-number=\"42\""));
        assert!(h.contains("<span class=\"sale-number\">42</span>"));
        assert!(h.contains("<span class=\"sale-issued\">2026-12-18 07:15 CET</span>"));
        assert!(h.contains("<td class=\"num\" id=\"total\">-9.57</td>"));
        assert!(h.contains("<dd class=\"reason\">Milk &lt;sour&gt; &amp; wine corked</dd>"));
        assert!(h.contains("<dd class=\"cashier\">anna</dd>"));
        assert!(!h.contains("http://") && !h.contains("https://"));
    }

    #[test]
    fn a_weighed_line_and_a_card_refund_without_actor_render() {
        let mut r = receipt();
        r.refund.method = Method::Card;
        r.refund.actor = None;
        r.refund.till = None;
        r.refund.lines[0].weight_g = Some(532);
        r.refund.lines[0].unit_price_minor = None;
        r.refund.lines[0].quantity = 1;
        let t = r.text(&store());
        assert!(t.contains("  0.532 kg"), "{t}");
        assert!(t.contains("Refunded to card"), "{t}");
        assert!(t.contains("Cashier: not recorded"), "{t}");
        assert!(t.contains("Till -"), "{t}");
    }
}
