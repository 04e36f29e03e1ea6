//! The till audit: what the cashier should check on a trolley before taking payment, decided
//! from its bill while the trolley drives, by configurable [`AuditRules`].
//!
//! PURE: a function of the bill's lines and two counts the runtime keeps (customer voids from
//! the bill's log, unknown-code scans the scanner was refused). The decision is one of
//! * `ready` — take payment;
//! * `partial` `{items}` — check that many items against the bill;
//! * `age_check` `{min_age, items}` — check the customer's ID (and `items`, possibly 0).
//!
//! Every decision carries its [`Reason`]s, so the cashier sees why. Rules, their JSON (the
//! `TILLWAY_AUDIT_RULES` setting) and defaults:
//!
//! | field | default | meaning |
//! | --- | --- | --- |
//! | `voids_from` | 1 | this many customer voids on the bill ask for a sample (0: never) |
//! | `unknown_scans_from` | 1 | this many unknown-code scans ask for a sample (0: never) |
//! | `sample_items` | 3 | items a sample checks |
//! | `line_above_minor` | 5000 | a line whose total is above this is checked in full (`null`: off) |
//! | `risk_gtins` | `[]` | GTINs (any form) whose lines are always checked in full |
//! | `risk_prefixes` | `[]` | digit prefixes of the GTIN-14 form, e.g. `"0400638"` |
//! | `age_check` | `true` | a product with `min_age` asks for an ID check |
//!
//! Rejected: a random sample chosen here (this module has no randomness, and the cashier picks
//! which items better than a number generator does; the count is what must be decided).

use serde::{Deserialize, Serialize};

use super::bill::LineView;
/// What the cashier checked: defined with the bill whose log keeps it (`domain::bill`), named
/// here too, where the audit that asks for it lives.
pub use super::bill::{AgeOutcome, AuditCheck, CountOutcome};
use super::gtin::Gtin;
use super::money::Minor;

/// The configurable audit rules (see the module docs for the JSON and the defaults).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AuditRules {
    /// Customer voids from which a sample is checked (0: never) [–].
    pub voids_from: u32,
    /// Unknown-code scans from which a sample is checked (0: never) [–].
    pub unknown_scans_from: u32,
    /// Items a sample checks [–].
    pub sample_items: u32,
    /// Lines above this total are checked in full [minor units]; `None`: no value rule.
    pub line_above_minor: Option<Minor>,
    /// Products whose lines are always checked in full.
    pub risk_gtins: Vec<Gtin>,
    /// Digit prefixes of the GTIN-14 form whose lines are always checked in full.
    pub risk_prefixes: Vec<String>,
    /// Whether a product with an age limit asks for an ID check.
    pub age_check: bool,
}

impl Default for AuditRules {
    fn default() -> Self {
        Self {
            voids_from: 1,
            unknown_scans_from: 1,
            sample_items: 3,
            line_above_minor: Some(Minor(5_000)),
            risk_gtins: Vec::new(),
            risk_prefixes: Vec::new(),
            age_check: true,
        }
    }
}

/// Why [`AuditRules`] from JSON are refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RulesError {
    /// Not the documented JSON.
    #[error("not audit rules JSON: {0}")]
    Json(String),
    /// A risk prefix is empty, too long or not digits.
    #[error("risk prefix `{0}` must be 1 to 14 digits")]
    Prefix(String),
    /// A negative value threshold.
    #[error("line_above_minor must not be negative")]
    Negative,
}

impl AuditRules {
    /// Parses and checks the rules' JSON (missing fields take their defaults).
    pub fn from_json(text: &str) -> Result<Self, RulesError> {
        let rules: AuditRules =
            serde_json::from_str(text).map_err(|e| RulesError::Json(e.to_string()))?;
        rules.check()?;
        Ok(rules)
    }

    fn check(&self) -> Result<(), RulesError> {
        for p in &self.risk_prefixes {
            if p.is_empty() || p.len() > 14 || !p.bytes().all(|b| b.is_ascii_digit()) {
                return Err(RulesError::Prefix(p.clone()));
            }
        }
        if self.line_above_minor.is_some_and(|m| m.0 < 0) {
            return Err(RulesError::Negative);
        }
        Ok(())
    }
}

/// What the runtime knows about a bill beyond its lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AuditFacts {
    /// Customer voids in the bill's log [–].
    pub customer_voids: u32,
    /// Scans refused because the code was unknown, on this bill [–].
    pub unknown_scans: u32,
}

/// The rule behind a reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// Customer voids.
    Voids,
    /// Unknown-code scans.
    UnknownScans,
    /// A line above the value threshold.
    HighValue,
    /// A risk product.
    RiskItem,
    /// A product with an age limit.
    MinAge,
}

/// One reason for checking.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Reason {
    /// The rule.
    pub rule: Rule,
    /// The bill line it is about, if one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line: Option<u32>,
    /// For the cashier, e.g. "2 voids on the bill".
    pub detail: String,
}

/// The decision. JSON: `{"decision":"ready"}`, `{"decision":"partial","items":3}`,
/// `{"decision":"age_check","min_age":18,"items":0}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "decision", rename_all = "snake_case")]
pub enum Decision {
    /// Nothing to check.
    Ready,
    /// Check this many items.
    Partial {
        /// Items to check [–].
        items: u32,
    },
    /// Check the customer's age (and `items`).
    AgeCheck {
        /// The highest age limit on the bill \[years\].
        min_age: u8,
        /// Items to check besides [–].
        items: u32,
    },
}

/// The decision with its reasons.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Audit {
    /// What to check.
    #[serde(flatten)]
    pub decision: Decision,
    /// Why, in rule order; empty exactly when `ready`.
    pub reasons: Vec<Reason>,
}

fn items_of(l: &LineView) -> u32 {
    l.quantity.unwrap_or(1)
}

/// Decides the audit of a bill with `lines` and `facts` under `rules`.
///
/// `items` is the items of every line a full-check rule flags (each line once), plus
/// `sample_items` when voids or unknown scans reach their threshold, never more than the
/// bill's item count.
pub fn decide(rules: &AuditRules, lines: &[LineView], facts: AuditFacts) -> Audit {
    let mut reasons = Vec::new();
    let total_items: u32 = lines.iter().map(items_of).fold(0, u32::saturating_add);
    let mut sample = false;
    if rules.voids_from > 0 && facts.customer_voids >= rules.voids_from {
        sample = true;
        reasons.push(Reason {
            rule: Rule::Voids,
            line: None,
            detail: plural(facts.customer_voids, "void", "on the bill"),
        });
    }
    if rules.unknown_scans_from > 0 && facts.unknown_scans >= rules.unknown_scans_from {
        sample = true;
        reasons.push(Reason {
            rule: Rule::UnknownScans,
            line: None,
            detail: plural(facts.unknown_scans, "unknown-code scan", "refused"),
        });
    }
    let mut flagged: u32 = 0;
    for l in lines {
        let mut hit = false;
        if let Some(limit) = rules.line_above_minor
            && l.line_total_minor > limit
        {
            hit = true;
            reasons.push(Reason {
                rule: Rule::HighValue,
                line: Some(l.line),
                detail: format!("{} is a high-value line", l.name),
            });
        }
        let risky = rules.risk_gtins.contains(&l.gtin)
            || rules
                .risk_prefixes
                .iter()
                .any(|p| l.gtin.as_str().starts_with(p.as_str()));
        if risky {
            hit = true;
            reasons.push(Reason {
                rule: Rule::RiskItem,
                line: Some(l.line),
                detail: format!("{} is a risk item", l.name),
            });
        }
        if hit {
            flagged = flagged.saturating_add(items_of(l));
        }
    }
    let items = flagged
        .saturating_add(if sample { rules.sample_items } else { 0 })
        .min(total_items);
    let min_age = if rules.age_check {
        lines.iter().filter_map(|l| l.min_age).max()
    } else {
        None
    };
    if let Some(age) = min_age {
        for l in lines.iter().filter(|l| l.min_age == Some(age)) {
            reasons.push(Reason {
                rule: Rule::MinAge,
                line: Some(l.line),
                detail: format!("{} is sold from {age}", l.name),
            });
        }
    }
    let decision = match (min_age, items) {
        (Some(min_age), items) => Decision::AgeCheck { min_age, items },
        (None, 0) => Decision::Ready,
        (None, items) => Decision::Partial { items },
    };
    // A triggered rule on a bill with no items checks nothing: then there is no reason either.
    if decision == Decision::Ready {
        reasons.clear();
    }
    Audit { decision, reasons }
}

fn plural(n: u32, what: &str, tail: &str) -> String {
    if n == 1 {
        format!("1 {what} {tail}")
    } else {
        format!("{n} {what}s {tail}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::money::VatRate;
    use proptest::prelude::*;

    fn gtin(n: u64) -> Gtin {
        let digits: Vec<u8> = format!("{:012}", n % 1_000_000_000_000)
            .bytes()
            .map(|b| b - b'0')
            .collect();
        Gtin::with_check_digit(&digits).expect("12 digits")
    }

    fn line(no: u32, g: u64, quantity: u32, unit: i64, min_age: Option<u8>) -> LineView {
        LineView {
            line: no,
            gtin: gtin(g),
            label: None,
            name: format!("product {g}"),
            quantity: Some(quantity),
            weight_g: None,
            unit_price_minor: Some(Minor(unit)),
            price_per_kg_minor: None,
            line_total_minor: Minor(unit * i64::from(quantity)),
            vat_rate_bp: VatRate::new(700).expect("rate"),
            min_age,
        }
    }

    #[test]
    fn a_plain_bill_is_ready() {
        let lines = [line(1, 1, 2, 199, None), line(2, 2, 1, 450, None)];
        let a = decide(&AuditRules::default(), &lines, AuditFacts::default());
        assert_eq!(a.decision, Decision::Ready);
        assert!(a.reasons.is_empty());
    }

    #[test]
    fn a_void_asks_for_a_sample_of_three() {
        let lines = [line(1, 1, 5, 199, None)];
        let facts = AuditFacts {
            customer_voids: 1,
            unknown_scans: 0,
        };
        let a = decide(&AuditRules::default(), &lines, facts);
        assert_eq!(a.decision, Decision::Partial { items: 3 });
        assert_eq!(a.reasons[0].rule, Rule::Voids);
        assert_eq!(a.reasons[0].detail, "1 void on the bill");
    }

    #[test]
    fn a_high_value_line_is_checked_in_full_and_a_sample_never_exceeds_the_bill() {
        // 2 × 30.00 = 60.00 > 50.00: both units; the unknown-scan sample adds 3, capped at 3.
        let lines = [line(1, 1, 2, 3_000, None), line(2, 2, 1, 100, None)];
        let a = decide(&AuditRules::default(), &lines, AuditFacts::default());
        assert_eq!(a.decision, Decision::Partial { items: 2 });
        assert_eq!(a.reasons[0].line, Some(1));
        let facts = AuditFacts {
            customer_voids: 0,
            unknown_scans: 2,
        };
        let a = decide(&AuditRules::default(), &lines, facts);
        assert_eq!(a.decision, Decision::Partial { items: 3 });
    }

    #[test]
    fn age_limits_ask_for_the_highest_one() {
        let lines = [
            line(1, 1, 1, 500, Some(16)),
            line(2, 2, 1, 900, Some(18)),
            line(3, 3, 1, 100, None),
        ];
        let a = decide(&AuditRules::default(), &lines, AuditFacts::default());
        assert_eq!(
            a.decision,
            Decision::AgeCheck {
                min_age: 18,
                items: 0
            }
        );
        assert_eq!(a.reasons.len(), 1);
        let off = AuditRules {
            age_check: false,
            ..AuditRules::default()
        };
        assert_eq!(
            decide(&off, &lines, AuditFacts::default()).decision,
            Decision::Ready
        );
    }

    #[test]
    fn risk_gtins_and_prefixes_flag_their_lines() {
        let lines = [line(1, 1, 4, 100, None), line(2, 2, 1, 100, None)];
        let by_gtin = AuditRules {
            risk_gtins: vec![gtin(1)],
            ..AuditRules::default()
        };
        let a = decide(&by_gtin, &lines, AuditFacts::default());
        assert_eq!(a.decision, Decision::Partial { items: 4 });
        let prefix = gtin(2).as_str()[..13].to_owned();
        let by_prefix = AuditRules {
            risk_prefixes: vec![prefix],
            ..AuditRules::default()
        };
        let a = decide(&by_prefix, &lines, AuditFacts::default());
        assert_eq!(a.decision, Decision::Partial { items: 1 });
        assert_eq!(a.reasons[0].rule, Rule::RiskItem);
    }

    #[test]
    fn rules_json_takes_defaults_and_refuses_nonsense() {
        let r = AuditRules::from_json(r#"{"sample_items":5,"line_above_minor":null}"#).unwrap();
        assert_eq!(r.sample_items, 5);
        assert_eq!(r.line_above_minor, None);
        assert_eq!(r.voids_from, 1);
        assert!(matches!(
            AuditRules::from_json(r#"{"risk_prefixes":["04x"]}"#),
            Err(RulesError::Prefix(_))
        ));
        assert!(matches!(
            AuditRules::from_json(r#"{"line_above_minor":-1}"#),
            Err(RulesError::Negative)
        ));
        assert!(matches!(
            AuditRules::from_json(r#"{"void_from":1}"#),
            Err(RulesError::Json(_))
        ));
        assert_eq!(
            serde_json::to_value(Decision::Partial { items: 2 }).unwrap(),
            serde_json::json!({"decision":"partial","items":2})
        );
    }

    fn arb_lines() -> impl Strategy<Value = Vec<LineView>> {
        prop::collection::vec(
            (0u64..20, 1u32..6, 0i64..8_000, prop::option::of(16u8..=18)),
            0..8,
        )
        .prop_map(|v| {
            v.into_iter()
                .enumerate()
                .map(|(i, (g, q, p, a))| line(i as u32 + 1, g, q, p, a.filter(|_| g % 3 == 0)))
                .collect()
        })
    }

    fn arb_rules() -> impl Strategy<Value = AuditRules> {
        (
            0u32..3,
            0u32..3,
            0u32..6,
            prop::option::of(0i64..10_000),
            prop::collection::vec(0u64..20, 0..3),
            any::<bool>(),
        )
            .prop_map(|(v, u, s, above, risk, age)| AuditRules {
                voids_from: v,
                unknown_scans_from: u,
                sample_items: s,
                line_above_minor: above.map(Minor),
                risk_gtins: risk.into_iter().map(gtin).collect(),
                risk_prefixes: Vec::new(),
                age_check: age,
            })
    }

    fn arb_facts() -> impl Strategy<Value = AuditFacts> {
        (0u32..4, 0u32..4).prop_map(|(v, u)| AuditFacts {
            customer_voids: v,
            unknown_scans: u,
        })
    }

    fn items(d: Decision) -> u32 {
        match d {
            Decision::Ready => 0,
            Decision::Partial { items } | Decision::AgeCheck { items, .. } => items,
        }
    }

    proptest! {
        #[test]
        fn never_more_items_than_the_bill_has(r in arb_rules(), l in arb_lines(), f in arb_facts()) {
            let total: u32 = l.iter().map(items_of).sum();
            prop_assert!(items(decide(&r, &l, f).decision) <= total);
        }

        #[test]
        fn ready_exactly_when_there_is_no_reason(r in arb_rules(), l in arb_lines(), f in arb_facts()) {
            let a = decide(&r, &l, f);
            prop_assert_eq!(a.decision == Decision::Ready, a.reasons.is_empty());
            if let Decision::Partial { items } = a.decision {
                prop_assert!(items > 0);
            }
        }

        #[test]
        fn an_age_limit_always_means_an_id_check(r in arb_rules(), l in arb_lines(), f in arb_facts()) {
            let highest = l.iter().filter_map(|l| l.min_age).max();
            let d = decide(&r, &l, f).decision;
            match (r.age_check, highest) {
                (true, Some(age)) => {
                    let ok = matches!(d, Decision::AgeCheck { min_age, .. } if min_age == age);
                    prop_assert!(ok, "{:?}", d);
                }
                _ => {
                    let id_check = matches!(d, Decision::AgeCheck { .. });
                    prop_assert!(!id_check, "{:?}", d);
                }
            }
        }

        #[test]
        fn a_stricter_rule_never_checks_less(r in arb_rules(), l in arb_lines(), f in arb_facts(), g in 0u64..20) {
            let before = items(decide(&r, &l, f).decision);
            let mut stricter = r.clone();
            stricter.risk_gtins.push(gtin(g));
            prop_assert!(items(decide(&stricter, &l, f).decision) >= before);
            let more = AuditFacts { customer_voids: f.customer_voids + 1, ..f };
            prop_assert!(items(decide(&r, &l, more).decision) >= before);
        }

        #[test]
        fn the_decision_does_not_depend_on_line_order(r in arb_rules(), l in arb_lines(), f in arb_facts()) {
            let mut rev = l.clone();
            rev.reverse();
            prop_assert_eq!(decide(&r, &l, f).decision, decide(&r, &rev, f).decision);
        }
    }
}
