//! The day's report: what a store's tills took and gave back on one day, folded from that
//! day's receipts, so that it equals their sum by construction.
//!
//! Owns: [`DayReport`] (per till and method, per VAT rate, per cashier, counts, the first and
//! last receipt numbers), [`day`] (the fold) and [`DayReport::csv`]. Pure: the caller reads the
//! day's receipts (`runtime::reports`); nothing here knows the database or time zones.
//!
//! A sale counts with its bill's total and VAT; a refund with what it gave back, under the
//! till and method it was given at, never netted into the sale it refunds (a refund today of a
//! sale yesterday belongs to today). Rejected: summing payments and refund rows with SQL
//! aggregates (a second way of counting that could drift from the receipts, which are what an
//! auditor compares the report with).

use std::collections::BTreeMap;

use serde::Serialize;

use super::bill::VatGroup;
use super::money::{Minor, Overflow, VatRate};

/// One sale receipt of the day.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sale {
    /// The receipt number.
    pub number: i64,
    /// The till that took the payment (`None`: not recorded).
    pub till: Option<u32>,
    /// How it was paid (`card`, `cash`).
    pub method: String,
    /// Who took it, as its receipt names them.
    pub cashier: String,
    /// The bill's total [minor units].
    pub total_minor: Minor,
    /// The bill's VAT per rate.
    pub vat: Vec<VatGroup>,
    /// Items on the bill.
    pub items: u32,
    /// Lines the customer voided while shopping.
    pub voids: u32,
    /// Lines a cashier voided.
    pub cashier_voids: u32,
}

/// One refund receipt of the day.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refunded {
    /// The receipt number.
    pub number: i64,
    /// The till it was given at (`None`: not recorded).
    pub till: Option<u32>,
    /// How the money went back.
    pub method: String,
    /// Who gave it.
    pub cashier: String,
    /// Money given back [minor units, ≥ 0].
    pub amount_minor: Minor,
    /// Its VAT per rate.
    pub vat: Vec<VatGroup>,
}

/// Money taken, given back and kept [minor units].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Takings {
    /// Sales.
    pub sales_minor: Minor,
    /// Refunds (positive: money out).
    pub refunds_minor: Minor,
    /// `sales − refunds`.
    pub net_minor: Minor,
}

impl Takings {
    fn sale(&mut self, m: Minor) -> Result<(), Overflow> {
        self.sales_minor = self.sales_minor.checked_add(m)?;
        self.net_minor = self.net_minor.checked_add(m)?;
        Ok(())
    }

    fn refund(&mut self, m: Minor) -> Result<(), Overflow> {
        self.refunds_minor = self.refunds_minor.checked_add(m)?;
        self.net_minor = self.net_minor.checked_sub(m)?;
        Ok(())
    }
}

/// One till and method.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TillMethod {
    /// The till (`null`: not recorded).
    pub till: Option<u32>,
    /// `card`, `cash`.
    pub method: String,
    /// What it took and gave back.
    #[serde(flatten)]
    pub takings: Takings,
}

/// One VAT rate, sales less refunds [minor units].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct VatRow {
    /// The rate [basis points].
    pub vat_rate_bp: VatRate,
    /// VAT included.
    pub gross_minor: Minor,
    /// The VAT in it.
    pub vat_minor: Minor,
    /// `gross − vat`.
    pub net_minor: Minor,
}

/// One cashier.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CashierRow {
    /// As receipts name them.
    pub cashier: String,
    /// Bills they took payment for.
    pub bills: u32,
    /// Refunds they gave.
    pub refunds: u32,
    /// What they took and gave back.
    #[serde(flatten)]
    pub takings: Takings,
}

/// The day's report.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct DayReport {
    /// The day, `YYYY-MM-DD`, in `time_zone`.
    pub date: String,
    /// The store's time zone (an IANA name).
    pub time_zone: String,
    /// The whole day.
    pub totals: Takings,
    /// Per till and method, by till then method.
    pub tills: Vec<TillMethod>,
    /// Per VAT rate, ascending.
    pub vat: Vec<VatRow>,
    /// Per cashier, by name.
    pub cashiers: Vec<CashierRow>,
    /// Bills paid.
    pub bills: u32,
    /// Items sold.
    pub items: u32,
    /// Lines customers voided on the bills paid.
    pub voids: u32,
    /// Lines cashiers voided on the bills paid.
    pub cashier_voids: u32,
    /// Refunds given.
    pub refunds: u32,
    /// Bills closed as abandoned (never paid).
    pub abandoned: u32,
    /// The day's first receipt number, sale or refund (`null`: none).
    pub first_receipt: Option<i64>,
    /// Its last.
    pub last_receipt: Option<i64>,
}

fn add_vat(
    rows: &mut BTreeMap<VatRate, VatRow>,
    groups: &[VatGroup],
    sign: i64,
) -> Result<(), Overflow> {
    for g in groups {
        let row = rows.entry(g.vat_rate_bp).or_insert(VatRow {
            vat_rate_bp: g.vat_rate_bp,
            gross_minor: Minor::ZERO,
            vat_minor: Minor::ZERO,
            net_minor: Minor::ZERO,
        });
        row.gross_minor = row
            .gross_minor
            .checked_add(g.gross_minor.checked_mul(sign)?)?;
        row.vat_minor = row.vat_minor.checked_add(g.vat_minor.checked_mul(sign)?)?;
        row.net_minor = row.net_minor.checked_add(g.net_minor.checked_mul(sign)?)?;
    }
    Ok(())
}

fn count(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

/// The report of `date` (in `time_zone`) from that day's sale and refund receipts and the
/// number of bills closed as abandoned that day.
pub fn day(
    date: &str,
    time_zone: &str,
    sales: &[Sale],
    refunds: &[Refunded],
    abandoned: u32,
) -> Result<DayReport, Overflow> {
    let mut totals = Takings::default();
    let mut tills: BTreeMap<(Option<u32>, String), Takings> = BTreeMap::new();
    let mut cashiers: BTreeMap<String, (u32, u32, Takings)> = BTreeMap::new();
    let mut vat = BTreeMap::new();
    let (mut items, mut voids, mut cashier_voids) = (0u32, 0u32, 0u32);
    for s in sales {
        totals.sale(s.total_minor)?;
        tills
            .entry((s.till, s.method.clone()))
            .or_default()
            .sale(s.total_minor)?;
        let c = cashiers.entry(s.cashier.clone()).or_default();
        c.0 = c.0.saturating_add(1);
        c.2.sale(s.total_minor)?;
        add_vat(&mut vat, &s.vat, 1)?;
        items = items.saturating_add(s.items);
        voids = voids.saturating_add(s.voids);
        cashier_voids = cashier_voids.saturating_add(s.cashier_voids);
    }
    for r in refunds {
        totals.refund(r.amount_minor)?;
        tills
            .entry((r.till, r.method.clone()))
            .or_default()
            .refund(r.amount_minor)?;
        let c = cashiers.entry(r.cashier.clone()).or_default();
        c.1 = c.1.saturating_add(1);
        c.2.refund(r.amount_minor)?;
        add_vat(&mut vat, &r.vat, -1)?;
    }
    let numbers = sales
        .iter()
        .map(|s| s.number)
        .chain(refunds.iter().map(|r| r.number));
    Ok(DayReport {
        date: date.to_owned(),
        time_zone: time_zone.to_owned(),
        totals,
        tills: tills
            .into_iter()
            .map(|((till, method), takings)| TillMethod {
                till,
                method,
                takings,
            })
            .collect(),
        vat: vat.into_values().collect(),
        cashiers: cashiers
            .into_iter()
            .map(|(cashier, (bills, refunds, takings))| CashierRow {
                cashier,
                bills,
                refunds,
                takings,
            })
            .collect(),
        bills: count(sales.len()),
        items,
        voids,
        cashier_voids,
        refunds: count(refunds.len()),
        abandoned,
        first_receipt: numbers.clone().min(),
        last_receipt: numbers.max(),
    })
}

/// The header of [`DayReport::csv`].
pub const CSV_HEADER: &str =
    "section,till,method,cashier,vat_rate_bp,count,sales_minor,refunds_minor,net_minor,vat_minor";

impl DayReport {
    /// The report as CSV (RFC 4180, `\r\n`): one table, [`CSV_HEADER`], a row per figure, its
    /// kind in `section` (`total`, `till`, `vat`, `cashier`, `count`, `receipts`); amounts in
    /// minor units, blank where a column does not apply. Cashier names are quoted.
    pub fn csv(&self) -> String {
        let mut out = format!("{CSV_HEADER}\r\n");
        let mut row = |cells: [String; 10]| {
            out.push_str(&cells.join(","));
            out.push_str("\r\n");
        };
        let n = |m: Minor| m.get().to_string();
        let e = String::new;
        let t = &self.totals;
        row([
            "total".into(),
            e(),
            e(),
            e(),
            e(),
            self.bills.to_string(),
            n(t.sales_minor),
            n(t.refunds_minor),
            n(t.net_minor),
            e(),
        ]);
        for tm in &self.tills {
            row([
                "till".into(),
                tm.till.map_or_else(e, |t| t.to_string()),
                tm.method.clone(),
                e(),
                e(),
                e(),
                n(tm.takings.sales_minor),
                n(tm.takings.refunds_minor),
                n(tm.takings.net_minor),
                e(),
            ]);
        }
        for v in &self.vat {
            row([
                "vat".into(),
                e(),
                e(),
                e(),
                v.vat_rate_bp.bp().to_string(),
                e(),
                e(),
                e(),
                n(v.net_minor),
                n(v.vat_minor),
            ]);
        }
        for c in &self.cashiers {
            row([
                "cashier".into(),
                e(),
                e(),
                quote(&c.cashier),
                e(),
                c.bills.to_string(),
                n(c.takings.sales_minor),
                n(c.takings.refunds_minor),
                n(c.takings.net_minor),
                e(),
            ]);
        }
        for (what, k) in [
            ("items", self.items),
            ("voids", self.voids),
            ("cashier_voids", self.cashier_voids),
            ("refunds", self.refunds),
            ("abandoned", self.abandoned),
        ] {
            // The figure's name goes in `method`, the one text column a count leaves free.
            row([
                "count".into(),
                e(),
                what.into(),
                e(),
                e(),
                k.to_string(),
                e(),
                e(),
                e(),
                e(),
            ]);
        }
        for (what, number) in [("first", self.first_receipt), ("last", self.last_receipt)] {
            row([
                "receipts".into(),
                e(),
                what.into(),
                e(),
                e(),
                number.map_or_else(e, |k| k.to_string()),
                e(),
                e(),
                e(),
                e(),
            ]);
        }
        out
    }
}

/// A CSV field, quoted (and its quotes doubled) when it needs to be; a leading `=`, `+`, `-`
/// or `@` is prefixed with `'` so that a spreadsheet does not run it as a formula.
fn quote(s: &str) -> String {
    let s = if s.starts_with(['=', '+', '-', '@']) {
        format!("'{s}")
    } else {
        s.to_owned()
    };
    if s.contains([',', '"', '\r', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::domain::money::div_round_half_even;

    fn group(bp: i64, gross: i64) -> VatGroup {
        let vat = i64::try_from(div_round_half_even(
            i128::from(gross) * i128::from(bp),
            10_000 + i128::from(bp),
        ))
        .unwrap();
        VatGroup {
            vat_rate_bp: VatRate::new(bp).unwrap(),
            gross_minor: Minor(gross),
            vat_minor: Minor(vat),
            net_minor: Minor(gross - vat),
        }
    }

    fn sale(number: i64, till: u32, method: &str, cashier: &str, groups: &[(i64, i64)]) -> Sale {
        let vat: Vec<VatGroup> = groups.iter().map(|&(bp, g)| group(bp, g)).collect();
        Sale {
            number,
            till: Some(till),
            method: method.into(),
            cashier: cashier.into(),
            total_minor: Minor(vat.iter().map(|g| g.gross_minor.get()).sum()),
            vat,
            items: 3,
            voids: 1,
            cashier_voids: 0,
        }
    }

    #[test]
    fn a_day_of_two_sales_and_a_refund() {
        let sales = [
            sale(1, 1, "card", "anna", &[(700, 1070), (1900, 1190)]),
            sale(2, 2, "cash", "ben", &[(700, 535)]),
        ];
        let refunds = [Refunded {
            number: 3,
            till: Some(1),
            method: "card".into(),
            cashier: "anna".into(),
            amount_minor: Minor(535),
            vat: vec![group(700, 535)],
        }];
        let r = day("2026-12-18", "Europe/Berlin", &sales, &refunds, 2).unwrap();
        assert_eq!(
            r.totals,
            Takings {
                sales_minor: Minor(2795),
                refunds_minor: Minor(535),
                net_minor: Minor(2260)
            }
        );
        assert_eq!(r.tills.len(), 2);
        assert_eq!(r.tills[0].till, Some(1));
        assert_eq!(r.tills[0].takings.net_minor, Minor(2260 - 535));
        // 7 %: 1070 + 535 − 535 gross, VAT 70 + 35 − 35.
        assert_eq!(r.vat[0].gross_minor, Minor(1070));
        assert_eq!(r.vat[0].vat_minor, Minor(70));
        assert_eq!(r.vat[1].vat_minor, Minor(190));
        assert_eq!(
            (r.bills, r.items, r.voids, r.refunds, r.abandoned),
            (2, 6, 2, 1, 2)
        );
        assert_eq!((r.first_receipt, r.last_receipt), (Some(1), Some(3)));
        assert_eq!(r.cashiers[0].cashier, "anna");
        assert_eq!((r.cashiers[0].bills, r.cashiers[0].refunds), (1, 1));
        let csv = r.csv();
        assert!(csv.starts_with(&format!("{CSV_HEADER}\r\n")), "{csv}");
        assert!(csv.contains("\r\ntotal,,,,,2,2795,535,2260,\r\n"), "{csv}");
        assert!(
            csv.contains("\r\ntill,1,card,,,,2260,535,1725,\r\n"),
            "{csv}"
        );
        assert!(csv.contains("\r\nvat,,,,700,,,,1000,70\r\n"), "{csv}");
        assert!(csv.contains("\r\ncount,,abandoned,,,2,,,,\r\n"), "{csv}");
        assert!(csv.ends_with("receipts,,last,,,3,,,,\r\n"), "{csv}");
    }

    #[test]
    fn an_empty_day_has_no_receipts() {
        let r = day("2026-12-18", "UTC", &[], &[], 0).unwrap();
        assert_eq!(r.totals, Takings::default());
        assert!(r.tills.is_empty() && r.vat.is_empty() && r.cashiers.is_empty());
        assert_eq!((r.first_receipt, r.last_receipt), (None, None));
        assert!(r.csv().contains("receipts,,first,,,,,,,\r\n"));
    }

    #[test]
    fn cashier_names_cannot_break_the_csv_or_run_as_formulas() {
        assert_eq!(quote("anna"), "anna");
        assert_eq!(quote("a,b"), "\"a,b\"");
        assert_eq!(quote("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(quote("=SUM(A1)"), "'=SUM(A1)");
    }

    fn sales_and_refunds() -> impl Strategy<Value = (Vec<Sale>, Vec<Refunded>)> {
        let rates = prop::sample::select(vec![0i64, 700, 1900, 2000]);
        let groups = prop::collection::btree_map(rates.clone(), 1i64..50_000, 1..4);
        let who = prop::sample::select(vec!["anna", "ben", "simulated cashier", "admin device 3"]);
        let method = prop::sample::select(vec!["card", "cash"]);
        let one_sale = (
            groups,
            1u32..4,
            method.clone(),
            who.clone(),
            0u32..40,
            0u32..4,
            0u32..3,
        );
        let one_refund = (rates, 0i64..20_000, 1u32..4, method, who);
        (
            prop::collection::vec(one_sale, 0..30),
            prop::collection::vec(one_refund, 0..10),
        )
            .prop_map(|(sales, refunds)| {
                let mut number = 0;
                let sales = sales
                    .into_iter()
                    .map(|(groups, till, method, who, items, voids, cv)| {
                        number += 1;
                        let g: Vec<(i64, i64)> = groups.into_iter().collect();
                        let mut s = sale(number, till, method, who, &g);
                        (s.items, s.voids, s.cashier_voids) = (items, voids, cv);
                        s
                    })
                    .collect();
                let refunds = refunds
                    .into_iter()
                    .map(|(bp, gross, till, method, who)| {
                        number += 1;
                        Refunded {
                            number,
                            till: Some(till),
                            method: method.into(),
                            cashier: who.into(),
                            amount_minor: Minor(gross),
                            vat: vec![group(bp, gross)],
                        }
                    })
                    .collect();
                (sales, refunds)
            })
    }

    proptest! {
        /// The report equals the sum of the day's receipts, however it is cut: in total, per
        /// till and method, per VAT rate and per cashier; and its counts are the receipts'.
        #[test]
        fn the_report_is_the_sum_of_the_days_receipts((sales, refunds) in sales_and_refunds()) {
            let r = day("2026-12-18", "Europe/Berlin", &sales, &refunds, 0).unwrap();
            let sold: i64 = sales.iter().map(|s| s.total_minor.get()).sum();
            let back: i64 = refunds.iter().map(|x| x.amount_minor.get()).sum();
            prop_assert_eq!(r.totals.sales_minor.get(), sold);
            prop_assert_eq!(r.totals.refunds_minor.get(), back);
            prop_assert_eq!(r.totals.net_minor.get(), sold - back);
            for cut in [
                r.tills.iter().map(|t| t.takings).collect::<Vec<_>>(),
                r.cashiers.iter().map(|c| c.takings).collect(),
            ] {
                prop_assert_eq!(cut.iter().map(|t| t.sales_minor.get()).sum::<i64>(), sold);
                prop_assert_eq!(cut.iter().map(|t| t.refunds_minor.get()).sum::<i64>(), back);
                prop_assert!(cut.iter().all(|t| t.net_minor.get() == t.sales_minor.get() - t.refunds_minor.get()));
            }
            for t in &r.tills {
                let mine: i64 = sales.iter().filter(|s| s.till == t.till && s.method == t.method).map(|s| s.total_minor.get()).sum();
                prop_assert_eq!(t.takings.sales_minor.get(), mine);
            }
            // Per VAT rate: the receipts' groups, sales less refunds; gross = net + VAT.
            let gross: i64 = r.vat.iter().map(|v| v.gross_minor.get()).sum();
            prop_assert_eq!(gross, sold - back);
            for v in &r.vat {
                prop_assert_eq!(v.gross_minor.get(), v.net_minor.get() + v.vat_minor.get());
                let of_rate = |gs: &[VatGroup]| -> i64 {
                    gs.iter().filter(|g| g.vat_rate_bp == v.vat_rate_bp).map(|g| g.vat_minor.get()).sum()
                };
                let want = sales.iter().map(|s| of_rate(&s.vat)).sum::<i64>()
                    - refunds.iter().map(|x| of_rate(&x.vat)).sum::<i64>();
                prop_assert_eq!(v.vat_minor.get(), want);
            }
            prop_assert_eq!(r.bills as usize, sales.len());
            prop_assert_eq!(r.refunds as usize, refunds.len());
            prop_assert_eq!(r.items, sales.iter().map(|s| s.items).sum::<u32>());
            prop_assert_eq!(r.voids, sales.iter().map(|s| s.voids).sum::<u32>());
            prop_assert_eq!(r.cashier_voids, sales.iter().map(|s| s.cashier_voids).sum::<u32>());
            let n = sales.len() + refunds.len();
            prop_assert_eq!(r.first_receipt, (n > 0).then_some(1));
            prop_assert_eq!(r.last_receipt, (n > 0).then(|| i64::try_from(n).unwrap()));
            // The CSV carries the same: a row per till and method, per rate, per cashier.
            let csv = r.csv();
            prop_assert_eq!(csv.matches("\r\ntill,").count(), r.tills.len());
            prop_assert_eq!(csv.matches("\r\nvat,").count(), r.vat.len());
            prop_assert_eq!(csv.matches("\r\ncashier,").count(), r.cashiers.len());
        }
    }
}
