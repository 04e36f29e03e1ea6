//! Refunds (issue 13): lines of a paid bill given back in parts and never beyond what was sold,
//! also when refunds race; idempotent on `refund_id` across a restart; the refund's receipt in
//! both formats naming the sale; and who may give money back.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::Duration;

use serde_json::{Value, json};
use tillway::domain::actor::Actor;
use tillway::domain::bill::BillEvent;
use tillway::domain::money::Minor;
use tillway::domain::product::Product;

use crate::receipts::{eur, receipt_numbers};
use crate::support::demo::unit_products;
use crate::support::{Reply, TestApp, on_both};

on_both!(
    a_line_is_refunded_in_parts_and_never_beyond_what_was_sold,
    a_retry_answers_the_same_refund_across_a_restart_and_a_changed_body_is_refused,
    refunds_racing_for_the_last_units_never_refund_more_than_was_sold,
    the_refund_receipt_names_the_sale_in_both_formats,
    only_cashiers_and_admins_give_money_back,
);

/// The demo's per-unit products without an age limit.
fn products() -> Vec<Product> {
    unit_products()
        .into_iter()
        .filter(|p| p.min_age.is_none())
        .collect()
}

/// Pays a bill on trolley `n` of `items` (index into [`products`], quantity ≤ 99) through the
/// bill writer, as `receipts.rs` does (a refund does not care how the bill was paid); answers
/// the paid bill as `GET /api/v1/bills/{id}` shows it.
async fn paid_bill(app: &TestApp, n: i64, tag: &str, items: &[(usize, u32)]) -> Value {
    paid_bill_at(app, n, tag, items, "card", 1).await
}

/// [`paid_bill`], paid by `method` at `till`.
pub(crate) async fn paid_bill_at(
    app: &TestApp,
    n: i64,
    tag: &str,
    items: &[(usize, u32)],
    method: &str,
    till: u32,
) -> Value {
    let all = products();
    for (k, (i, q)) in items.iter().enumerate() {
        app.state
            .shop
            .scan(
                n,
                format!("{tag}-{k}"),
                all[*i].gtin.as_str(),
                Some(*q),
                Actor::System,
            )
            .await
            .expect("scan");
    }
    let bill = app.state.bills.checkout(n).await.expect("checkout");
    app.state
        .bills
        .event(n, BillEvent::AtTill)
        .await
        .expect("at till");
    app.state
        .bills
        .event(
            n,
            BillEvent::Paid {
                payment_id: format!("{tag}-pay"),
                amount_minor: Minor(bill.view.total_minor.0),
                method: method.into(),
                till: Some(till),
                tendered_minor: None,
                actor: Some(Actor::Simulated),
            },
        )
        .await
        .expect("paid");
    let id = bill.id.expect("bill id");
    let r = app.get(&format!("/api/v1/bills/{id}"), &app.admin()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["state"], "paid");
    r.body
}

fn refunds_path(bill: &Value) -> String {
    format!("/api/v1/bills/{}/refunds", bill["id"])
}

async fn refund(app: &TestApp, bill: &Value, token: &str, body: Value) -> Reply {
    app.post(&refunds_path(bill), token, body).await
}

/// `(line number, quantity, unit price)` of each line of `bill`.
fn lines(bill: &Value) -> Vec<(i64, i64, i64)> {
    bill["lines"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            (
                l["line"].as_i64().unwrap(),
                l["quantity"].as_i64().unwrap(),
                l["unit_price_minor"].as_i64().unwrap(),
            )
        })
        .collect()
}

async fn a_line_is_refunded_in_parts_and_never_beyond_what_was_sold(app: TestApp) {
    let cashier = app.cashier();
    let bill = paid_bill(&app, 1, "parts", &[(0, 3), (1, 1)]).await;
    let ls = lines(&bill);
    let ((l1, q1, p1), (l2, _, p2)) = (ls[0], ls[1]);
    assert_eq!(q1, 3);
    let first = refund(
        &app,
        &bill,
        &cashier,
        json!({"refund_id": "parts-1", "lines": [{"line": l1, "quantity": 2}],
               "reason": "two were broken", "method": "cash", "till": 2}),
    )
    .await;
    assert_eq!(first.status, 201, "{}", first.text);
    assert_eq!(first.body["amount_minor"], 2 * p1);
    assert_eq!(first.body["bill_id"], bill["id"]);
    assert_eq!(first.body["method"], "cash");
    assert_eq!(first.body["till"], 2);
    assert_eq!(first.body["reason"], "two were broken");
    assert_eq!(first.body["sale_receipt_number"], 1);
    assert_eq!(first.body["receipt_number"], 2, "the store's one sequence");
    assert_eq!(first.body["actor"]["kind"], "device");
    assert_eq!(first.body["actor"]["role"], "cashier");
    let vat_gross: i64 = first.body["vat"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["gross_minor"].as_i64().unwrap())
        .sum();
    assert_eq!(vat_gross, 2 * p1);

    // The rest of line 1 and all of line 2.
    let second = refund(
        &app,
        &bill,
        &app.admin(),
        json!({"refund_id": "parts-2",
               "lines": [{"line": l1, "quantity": 1}, {"line": l2, "quantity": 1}],
               "reason": "returned", "method": "card"}),
    )
    .await;
    assert_eq!(second.status, 201, "{}", second.text);
    assert_eq!(second.body["amount_minor"], p1 + p2);
    assert_eq!(second.body["receipt_number"], 3);
    assert!(second.body.get("till").is_none());

    // A third refund of line 1 finds nothing left.
    let third = refund(
        &app,
        &bill,
        &cashier,
        json!({"refund_id": "parts-3", "lines": [{"line": l1, "quantity": 1}],
               "reason": "again", "method": "cash"}),
    )
    .await;
    assert_eq!(third.status, 409, "{}", third.text);
    let detail = third.body["detail"].as_str().unwrap();
    assert!(
        detail.contains(&format!("line {l1} ")) && detail.contains("only 0 of 3 remain"),
        "{detail}"
    );
    let list = app.get(&refunds_path(&bill), &cashier).await;
    assert_eq!(list.status, 200, "{}", list.text);
    let ids: Vec<&str> = list
        .body
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["refund_id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["parts-1", "parts-2"]);
    assert_eq!(list.body[0], first.body);
    assert_eq!(
        receipt_numbers(&app).await,
        vec![1, 2, 3],
        "no number for a refusal"
    );

    // Refusals that can never succeed (422), or not on this bill (409, 404).
    let bad = |lines: Value, reason: &str, method: &str| json!({"refund_id": "parts-bad", "lines": lines, "reason": reason, "method": method});
    let fresh = paid_bill(&app, 2, "fresh", &[(2, 2)]).await;
    let (fl, _, _) = lines(&fresh)[0];
    for (body, want, says) in [
        (bad(json!([]), "x", "cash"), 422, "at least one line"),
        (
            bad(
                json!([{"line": fl, "quantity": 1}, {"line": fl, "quantity": 1}]),
                "x",
                "cash",
            ),
            422,
            "named twice",
        ),
        (
            bad(json!([{"line": fl, "quantity": 0}]), "x", "cash"),
            422,
            "at least 1",
        ),
        (
            bad(json!([{"line": 99, "quantity": 1}]), "x", "cash"),
            409,
            "line 99 is not on the bill",
        ),
        (
            bad(json!([{"line": fl, "quantity": 1}]), "   ", "cash"),
            422,
            "reason",
        ),
        (
            bad(json!([{"line": fl, "quantity": 3}]), "x", "cash"),
            409,
            "only 2 of 2 remain",
        ),
    ] {
        let r = refund(&app, &fresh, &cashier, body.clone()).await;
        assert_eq!(r.status, want, "{body}: {}", r.text);
        assert!(
            r.body["detail"].as_str().unwrap().contains(says),
            "{}",
            r.text
        );
    }
    let r = refund(
        &app,
        &fresh,
        &cashier,
        bad(json!([{"line": fl, "quantity": 1}]), "x", "cheque"),
    )
    .await;
    assert_eq!(r.status, 422, "{}", r.text);
    let mut with_till = bad(json!([{"line": fl, "quantity": 1}]), "x", "cash");
    with_till["till"] = json!(9);
    let r = refund(&app, &fresh, &cashier, with_till).await;
    assert_eq!(r.status, 404, "{}", r.text);
    assert!(r.body["detail"].as_str().unwrap().contains("till `9`"));
    let r = app
        .post(
            "/api/v1/bills/999999/refunds",
            &cashier,
            bad(json!([{"line": 1, "quantity": 1}]), "x", "cash"),
        )
        .await;
    assert_eq!(r.status, 404, "{}", r.text);
    // An unpaid bill cannot be refunded.
    app.state
        .shop
        .scan(
            3,
            "unpaid-1".into(),
            products()[0].gtin.as_str(),
            None,
            Actor::System,
        )
        .await
        .expect("scan");
    let open = app.state.bills.get(3).await.expect("bill");
    let open = json!({"id": open.id.expect("id")});
    let r = refund(
        &app,
        &open,
        &cashier,
        bad(json!([{"line": 1, "quantity": 1}]), "x", "cash"),
    )
    .await;
    assert_eq!(r.status, 409, "{}", r.text);
    assert!(
        r.body["detail"]
            .as_str()
            .unwrap()
            .contains("only a paid bill"),
        "{}",
        r.text
    );
    assert_eq!(
        app.get(&refunds_path(&open), &cashier).await.body,
        json!([])
    );
    assert_eq!(receipt_numbers(&app).await, vec![1, 2, 3, 4]);
}

async fn a_retry_answers_the_same_refund_across_a_restart_and_a_changed_body_is_refused(
    app: TestApp,
) {
    let cashier = app.cashier();
    let bill = paid_bill(&app, 4, "idem", &[(0, 2), (1, 2)]).await;
    let ls = lines(&bill);
    let (l1, l2) = (ls[0].0, ls[1].0);
    let body = json!({"refund_id": "idem-1",
        "lines": [{"line": l1, "quantity": 1}, {"line": l2, "quantity": 2}],
        "reason": "customer changed their mind", "method": "card", "till": 1});
    let first = refund(&app, &bill, &cashier, body.clone()).await;
    assert_eq!(first.status, 201, "{}", first.text);
    let again = refund(&app, &bill, &cashier, body.clone()).await;
    assert_eq!(again.status, 200, "{}", again.text);
    assert_eq!(
        again.body, first.body,
        "the stored refund, the same receipt number"
    );
    // The same request with its lines in another order and the reason padded is a retry too.
    let reordered = json!({"refund_id": "idem-1",
        "lines": [{"line": l2, "quantity": 2}, {"line": l1, "quantity": 1}],
        "reason": "  customer changed their mind ", "method": "card", "till": 1});
    let r = refund(&app, &bill, &app.admin(), reordered).await;
    assert_eq!((r.status, &r.body), (200, &first.body), "{}", r.text);
    // Anything else under the same id is refused, and refunds nothing.
    let other = paid_bill(&app, 5, "idem-other", &[(0, 2)]).await;
    let mut changes = Vec::new();
    for (key, value) in [
        ("lines", json!([{"line": l1, "quantity": 1}])),
        (
            "lines",
            json!([{"line": l1, "quantity": 2}, {"line": l2, "quantity": 2}]),
        ),
        ("method", json!("cash")),
        ("reason", json!("another reason")),
        ("till", json!(2)),
    ] {
        let mut b = body.clone();
        b[key] = value;
        changes.push((bill.clone(), b));
    }
    let mut no_till = body.clone();
    no_till.as_object_mut().unwrap().remove("till");
    changes.push((bill.clone(), no_till));
    changes.push((other.clone(), body.clone()));
    for (target, b) in changes {
        let r = refund(&app, &target, &cashier, b.clone()).await;
        assert_eq!(r.status, 409, "{b}: {}", r.text);
        assert!(
            r.body["detail"]
                .as_str()
                .unwrap()
                .contains("`idem-1` was already used"),
            "{}",
            r.text
        );
    }
    assert_eq!(
        receipt_numbers(&app).await,
        vec![1, 2, 3],
        "two sales, one refund"
    );

    // After a restart the retry still answers the stored refund (it is in the database).
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let r = refund(&app, &bill, &app.cashier(), body.clone()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body, first.body);
    let list = app.get(&refunds_path(&bill), &app.cashier()).await;
    assert_eq!(list.body, json!([first.body]));
    // What is left of line 1 can still be refunded, under a new id.
    let rest = refund(
        &app,
        &bill,
        &app.cashier(),
        json!({"refund_id": "idem-2", "lines": [{"line": l1, "quantity": 1}],
               "reason": "the other one", "method": "card"}),
    )
    .await;
    assert_eq!(rest.status, 201, "{}", rest.text);
    assert_eq!(rest.body["receipt_number"], 4);
    assert_eq!(receipt_numbers(&app).await, vec![1, 2, 3, 4]);
}

/// Round after round, several refunds race over HTTP for the last units of a line: exactly as
/// many win as there were units, the others are 409 naming what remains (none), and the
/// receipt numbers stay 1..=N with no gap.
async fn refunds_racing_for_the_last_units_never_refund_more_than_was_sold(app: TestApp) {
    const ROUNDS: usize = 12;
    let app = Arc::new(app);
    let mut expected_receipts = 0;
    for round in 0..ROUNDS {
        // Even rounds: 2 racers for 1 unit; odd rounds: 6 racers for 3 units.
        let (units, racers) = if round.is_multiple_of(2) {
            (1, 2)
        } else {
            (3, 6)
        };
        let n = (round % 20) as i64 + 1;
        let bill = paid_bill(&app, n, &format!("race-{round}"), &[(round % 5, units)]).await;
        expected_receipts += 1;
        let (line, _, price) = lines(&bill)[0];
        let tasks: Vec<_> = (0..racers)
            .map(|k: u32| {
                let app = app.clone();
                let bill = bill.clone();
                tokio::spawn(async move {
                    let body = json!({"refund_id": format!("race-{round}-{k}"),
                        "lines": [{"line": line, "quantity": 1}],
                        "reason": "race", "method": if k.is_multiple_of(2) { "cash" } else { "card" }});
                    let token = if k.is_multiple_of(2) {
                        app.cashier()
                    } else {
                        app.admin()
                    };
                    refund(&app, &bill, &token, body).await
                })
            })
            .collect();
        let mut won = 0;
        for t in tasks {
            let r = tokio::time::timeout(Duration::from_secs(60), t)
                .await
                .expect("in time")
                .expect("no panic");
            match r.status {
                201 => {
                    won += 1;
                    assert_eq!(r.body["amount_minor"], price);
                }
                409 => assert!(
                    r.body["detail"]
                        .as_str()
                        .unwrap()
                        .contains(&format!("only 0 of {units} remain")),
                    "{}",
                    r.text
                ),
                s => panic!("round {round}: {s}: {}", r.text),
            }
        }
        assert_eq!(won, units, "round {round}: {won} refunds of {units} units");
        expected_receipts += units as i64;
        let list = app.get(&refunds_path(&bill), &app.admin()).await;
        let back: i64 = list
            .body
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["lines"][0]["quantity"].as_i64().unwrap())
            .sum();
        assert_eq!(back, i64::from(units), "round {round}: {}", list.text);
    }
    assert_eq!(
        receipt_numbers(&app).await,
        (1..=expected_receipts).collect::<Vec<_>>()
    );
}

/// Fast simulated time and a store in UTC, as `receipts.rs`.
const STORE: &[(&str, &str)] = &[
    ("TILLWAY_STORE_NAME", "Eckladen Müller"),
    ("TILLWAY_STORE_ADDRESS", "Marktplatz 3; 04109 Leipzig"),
    ("TILLWAY_STORE_VAT_NUMBER", "DE987654321"),
    ("TILLWAY_STORE_TIME_ZONE", "UTC"),
];

async fn text_of(app: &TestApp, path: &str, token: &str, accept: &str) -> Reply {
    let res = tokio::time::timeout(
        Duration::from_secs(10),
        app.http
            .get(app.url(path))
            .bearer_auth(token)
            .header("accept", accept)
            .send(),
    )
    .await
    .expect("in time")
    .expect("request");
    app.finish("GET", path, res).await
}

async fn the_refund_receipt_names_the_sale_in_both_formats(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(db, STORE).await;
    let cashier = crate::sessions::login(&app).await;
    let (username, _) = crate::sessions::demo_login(&app);
    let bill = paid_bill(&app, 6, "rcpt", &[(0, 2), (1, 1)]).await;
    let ls = lines(&bill);
    let ((l1, _, p1), (l2, _, p2)) = (ls[0], ls[1]);
    let r = refund(
        &app,
        &bill,
        &cashier,
        json!({"refund_id": "rcpt-1",
               "lines": [{"line": l1, "quantity": 1}, {"line": l2, "quantity": 1}],
               "reason": "Milk <sour> & lid broken", "method": "cash", "till": 3}),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(
        r.body["actor"],
        json!({"kind": "cashier", "username": username})
    );
    let number = r.body["receipt_number"].as_i64().unwrap();
    assert_eq!(number, 2);
    let path = "/api/v1/refunds/rcpt-1/receipt";

    // The sale's receipt says when it was issued; the refund's names that sale and that date.
    let sale = text_of(
        &app,
        &format!("/api/v1/bills/{}/receipt", bill["id"]),
        &cashier,
        "text/plain",
    )
    .await;
    assert_eq!(sale.status, 200, "{}", sale.text);
    let sale_date = sale
        .text
        .lines()
        .find_map(|l| l.strip_prefix("Receipt 1 "))
        .map(|rest| rest.trim().to_owned())
        .unwrap_or_else(|| panic!("no date on the sale receipt:\n{}", sale.text));
    assert!(sale_date.ends_with(" UTC"), "{sale_date}");

    let text = text_of(&app, path, &cashier, "text/plain").await;
    assert_eq!(text.status, 200, "{}", text.text);
    assert_eq!(text.content_type, "text/plain; charset=utf-8");
    let t = &text.text;
    for line in t.lines() {
        assert!(
            line.chars().count() <= 42,
            "{line:?} is over 42 columns:\n{t}"
        );
    }
    let trimmed: Vec<&str> = t.lines().map(str::trim).collect();
    for want in [
        "Eckladen Müller",
        "Marktplatz 3",
        "04109 Leipzig",
        "VAT no. DE987654321",
        "REFUND",
    ] {
        assert!(trimmed.contains(&want), "no {want:?} in\n{t}");
    }
    assert!(
        t.lines()
            .any(|l| l.starts_with(&format!("Receipt {number} ")) && l.ends_with(" UTC")),
        "{t}"
    );
    let names_sale = t
        .lines()
        .find(|l| l.starts_with("Refund of receipt 1 "))
        .unwrap_or_else(|| panic!("the sale is not named:\n{t}"));
    assert!(
        names_sale.ends_with(&sale_date),
        "{names_sale:?} vs {sale_date:?}"
    );
    assert!(
        t.contains(&format!("Bill {}, trolley 6", bill["id"])),
        "{t}"
    );
    assert!(t.contains("Till 3"), "{t}");
    let all = products();
    assert!(
        trimmed.contains(&all[0].name.as_str()) && trimmed.contains(&all[1].name.as_str()),
        "{t}"
    );
    assert!(t.contains(&format!("  -1 x {}", eur(p1))), "{t}");
    let total = t.lines().find(|l| l.starts_with("REFUND EUR")).unwrap();
    assert!(total.ends_with(&format!(" {}", eur(-(p1 + p2)))), "{t}");
    for g in r.body["vat"].as_array().unwrap() {
        let bp = g["vat_rate_bp"].as_i64().unwrap();
        let rate = format!("{}.{:02}%", bp / 100, bp % 100);
        let row = t
            .lines()
            .find(|l| l.split_whitespace().nth(1) == Some(rate.as_str()))
            .unwrap_or_else(|| panic!("no VAT row for {rate}:\n{t}"));
        let cells: Vec<&str> = row.split_whitespace().skip(2).collect();
        let want: Vec<String> = ["net_minor", "vat_minor", "gross_minor"]
            .iter()
            .map(|k| eur(-g[k].as_i64().unwrap()))
            .collect();
        assert_eq!(cells, want, "{row:?}");
    }
    assert!(
        t.lines().any(
            |l| l.starts_with("Refunded in cash") && l.ends_with(&format!(" {}", eur(p1 + p2)))
        ),
        "{t}"
    );
    assert!(trimmed.contains(&"Reason: Milk <sour> & lid broken"), "{t}");
    assert!(
        trimmed.contains(&format!("Cashier: {username}").as_str()),
        "{t}"
    );

    // HTML: the same, self-contained under its own nonce.
    let browser = "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8";
    let res = app
        .http
        .get(app.url(path))
        .bearer_auth(&cashier)
        .header("accept", browser)
        .send()
        .await
        .unwrap();
    let csp = res.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .to_owned();
    assert_eq!(res.headers()["vary"], "accept");
    let html = app.finish("GET", path, res).await;
    assert_eq!(html.status, 200, "{}", html.text);
    assert_eq!(html.content_type, "text/html; charset=utf-8");
    let nonce = csp
        .split("'nonce-")
        .nth(1)
        .and_then(|s| s.split('\'').next())
        .unwrap_or_else(|| panic!("no nonce in {csp}"));
    let h = &html.text;
    assert!(h.contains(&format!("<style nonce=\"{nonce}\">")), "{h}");
    assert!(h.contains(&format!("<script nonce=\"{nonce}\">")), "{h}");
    assert!(h.contains("@page { size: 80mm auto;"), "{h}");
    assert!(
        h.contains(&format!("<dd class=\"number\">{number}</dd>")),
        "{h}"
    );
    assert!(h.contains("<span class=\"sale-number\">1</span>"), "{h}");
    assert!(
        h.contains(&format!("<span class=\"sale-issued\">{sale_date}</span>")),
        "{h}"
    );
    assert!(
        h.contains(&format!(
            "<td class=\"num\" id=\"total\">{}</td>",
            eur(-(p1 + p2))
        )),
        "{h}"
    );
    assert!(
        h.contains("<dd class=\"reason\">Milk &lt;sour&gt; &amp; lid broken</dd>"),
        "{h}"
    );
    assert!(
        h.contains(&format!("<dd class=\"cashier\">{username}</dd>")),
        "{h}"
    );

    // No Accept is text; JSON only is 406; an unknown refund is 404; a scanner may not.
    let none = app.get(path, &app.admin()).await;
    assert_eq!(none.text, text.text);
    let json_only = text_of(&app, path, &cashier, "application/json").await;
    assert_eq!(json_only.status, 406, "{}", json_only.text);
    let unknown = app.get("/api/v1/refunds/nope/receipt", &cashier).await;
    assert_eq!(unknown.status, 404, "{}", unknown.text);
    assert_eq!(app.get(path, &app.scanner(6)).await.status, 403);
}

async fn only_cashiers_and_admins_give_money_back(app: TestApp) {
    let bill = paid_bill(&app, 7, "auth", &[(0, 2)]).await;
    let (line, _, _) = lines(&bill)[0];
    let body = json!({"refund_id": "auth-1", "lines": [{"line": line, "quantity": 1}],
                      "reason": "not allowed", "method": "cash"});
    for (who, token, want) in [
        ("its scanner", Some(app.scanner(7)), 403),
        ("its trolley", Some(app.trolley(7)), 403),
        ("another scanner", Some(app.scanner(1)), 403),
        ("nobody", None, 401),
    ] {
        let path = refunds_path(&bill);
        let r = app
            .call("POST", &path, token.as_deref(), Some(body.clone()))
            .await;
        assert_eq!(r.status, want, "{who}: {}", r.text);
        let r = app.call("GET", &path, token.as_deref(), None).await;
        assert_eq!(r.status, want, "{who} listing: {}", r.text);
        let r = app
            .call(
                "GET",
                "/api/v1/refunds/auth-1/receipt",
                token.as_deref(),
                None,
            )
            .await;
        assert_eq!(r.status, want, "{who} reading a receipt: {}", r.text);
    }
    let list = app.get(&refunds_path(&bill), &app.cashier()).await;
    assert_eq!(list.body, json!([]), "nothing was refunded");
    let ok = refund(&app, &bill, &app.cashier(), body).await;
    assert_eq!(ok.status, 201, "{}", ok.text);
    let ids: BTreeSet<i64> = receipt_numbers(&app).await.into_iter().collect();
    assert_eq!(ids, BTreeSet::from([1, 2]));
}
