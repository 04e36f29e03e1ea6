//! The day's report (issue 13): on a day of sales at two tills, a refund and an abandoned
//! trolley, it equals the sum of that day's receipts and counts the abandoned bill, in JSON and in CSV; another day is empty; and a bad day, a missing
//! one and an Accept it cannot serve are refused.

use serde_json::{Value, json};

use crate::refunds::paid_bill_at;
use crate::support::{Reply, TestApp, fill, on_both};

on_both!(the_day_report_is_the_sum_of_the_days_receipts);

fn today(app: &TestApp) -> String {
    jiff::Timestamp::now()
        .to_zoned_datetime(app.state.config.store.time_zone.clone())
        .date()
        .to_string()
}

/// `GET path` with `Accept: accept`, checked against `api.yaml`.
async fn get_as(app: &TestApp, path: &str, accept: &str) -> Reply {
    let res = app
        .http
        .get(app.url(path))
        .bearer_auth(app.admin())
        .header("accept", accept)
        .send()
        .await
        .expect("request");
    app.finish("GET", path, res).await
}

fn sum(v: &Value, key: &str) -> i64 {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x[key].as_i64().unwrap())
        .sum()
}

async fn the_day_report_is_the_sum_of_the_days_receipts(app: TestApp) {
    let day = today(&app);
    let a = paid_bill_at(&app, 1, "day-a", &[(0, 3), (1, 1)], "card", 1).await;
    let b = paid_bill_at(&app, 2, "day-b", &[(2, 2)], "cash", 2).await;
    let c = paid_bill_at(&app, 3, "day-c", &[(1, 4), (3, 1)], "card", 2).await;
    let line = &a["lines"][0];
    let refund = app
        .post(
            &format!("/api/v1/bills/{}/refunds", a["id"]),
            &app.cashier(),
            json!({"refund_id": "day-r", "lines": [{"line": line["line"], "quantity": 1}],
                   "reason": "broken", "method": "cash", "till": 1}),
        )
        .await;
    assert_eq!(refund.status, 201, "{}", refund.text);
    // A trolley left with items on it, returned by a cashier: its bill is abandoned.
    fill(&app, 5).await;
    let r = app
        .post("/api/v1/trolleys/5/return", &app.cashier(), json!({}))
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    if today(&app) != day {
        return; // midnight passed mid-test: the receipts span two days
    }

    let r = app
        .get(&format!("/api/v1/reports/day?date={day}"), &app.cashier())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let rep = &r.body;
    assert_eq!(rep["date"], day.as_str());
    // The receipts: three sales and a refund, numbered 1..=4.
    let bills = [&a, &b, &c];
    let sold: i64 = bills
        .iter()
        .map(|b| b["total_minor"].as_i64().unwrap())
        .sum();
    let back = refund.body["amount_minor"].as_i64().unwrap();
    assert_eq!(rep["totals"]["sales_minor"], sold, "{rep}");
    assert_eq!(rep["totals"]["refunds_minor"], back, "{rep}");
    assert_eq!(rep["totals"]["net_minor"], sold - back, "{rep}");
    assert_eq!(
        (rep["bills"].as_i64(), rep["refunds"].as_i64()),
        (Some(3), Some(1))
    );
    assert_eq!(
        (rep["first_receipt"].as_i64(), rep["last_receipt"].as_i64()),
        (Some(1), Some(4))
    );
    let items: i64 = bills
        .iter()
        .map(|b| b["item_count"].as_i64().unwrap())
        .sum();
    assert_eq!(rep["items"], items);
    assert_eq!(rep["abandoned"], 1, "the returned trolley's bill: {rep}");
    // Per till and method: till 1 card took a, gave back the refund in cash; till 2 the rest.
    let row = |till: i64, method: &str| {
        rep["tills"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["till"] == till && t["method"] == method)
            .cloned()
            .unwrap_or_else(|| panic!("no row for till {till} {method}: {rep}"))
    };
    assert_eq!(row(1, "card")["sales_minor"], a["total_minor"]);
    assert_eq!(row(1, "cash")["refunds_minor"], back);
    assert_eq!(row(1, "cash")["net_minor"], -back);
    assert_eq!(row(2, "cash")["sales_minor"], b["total_minor"]);
    assert_eq!(row(2, "card")["sales_minor"], c["total_minor"]);
    assert_eq!(sum(&rep["tills"], "net_minor"), sold - back);
    // Per VAT rate: the bills' groups less the refund's.
    for g in rep["vat"].as_array().unwrap() {
        let rate = &g["vat_rate_bp"];
        let of = |groups: &Value| -> i64 {
            groups
                .as_array()
                .unwrap()
                .iter()
                .filter(|x| &x["vat_rate_bp"] == rate)
                .map(|x| x["vat_minor"].as_i64().unwrap())
                .sum()
        };
        let want: i64 = bills.iter().map(|b| of(&b["vat"])).sum::<i64>() - of(&refund.body["vat"]);
        assert_eq!(g["vat_minor"], want, "rate {rate}: {rep}");
    }
    assert_eq!(sum(&rep["vat"], "gross_minor"), sold - back);
    // Per cashier: the simulated cashier took the payments, the cashier device gave the refund.
    assert_eq!(sum(&rep["cashiers"], "bills"), 3);
    assert_eq!(sum(&rep["cashiers"], "net_minor"), sold - back);

    // The same as CSV.
    let csv = get_as(&app, &format!("/api/v1/reports/day?date={day}"), "text/csv").await;
    assert_eq!(csv.status, 200, "{}", csv.text);
    assert!(
        csv.content_type.starts_with("text/csv"),
        "{}",
        csv.content_type
    );
    let mut rows = csv.text.split("\r\n");
    assert_eq!(
        rows.next(),
        Some(
            "section,till,method,cashier,vat_rate_bp,count,sales_minor,refunds_minor,net_minor,vat_minor"
        )
    );
    assert!(
        csv.text.contains(&format!(
            "\r\ntotal,,,,,3,{sold},{back},{},\r\n",
            sold - back
        )),
        "{}",
        csv.text
    );
    assert!(
        csv.text.contains("\r\nreceipts,,first,,,1,,,,\r\n"),
        "{}",
        csv.text
    );

    // Another day: nothing.
    let r = app
        .get("/api/v1/reports/day?date=2001-02-03", &app.admin())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["bills"], 0);
    assert_eq!(r.body["first_receipt"], Value::Null);
    assert!(r.body["tills"].as_array().unwrap().is_empty());

    // Refused: no such day, no day at all, an Accept it cannot serve.
    for bad in ["2026-13-01", "2026-02-30", "18.12.2026", "2026-1-1"] {
        let r = app
            .get(&format!("/api/v1/reports/day?date={bad}"), &app.admin())
            .await;
        assert_eq!(r.status, 422, "{bad}: {}", r.text);
        assert!(
            r.body["detail"].as_str().unwrap().contains("YYYY-MM-DD"),
            "{}",
            r.text
        );
    }
    let r = app.get("/api/v1/reports/day", &app.admin()).await;
    assert_eq!(r.status, 400, "{}", r.text);
    let r = get_as(
        &app,
        &format!("/api/v1/reports/day?date={day}"),
        "text/html",
    )
    .await;
    assert_eq!(r.status, 406, "{}", r.text);
}
