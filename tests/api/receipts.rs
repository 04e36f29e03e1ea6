//! Receipts (issue 13): a paid bill's receipt in both formats with everything it must show, who
//! took the payment, the `Accept` choice and its errors; and 300 payments at three tills at
//! once numbered 1..=300 with no gap and no repeat.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use serde_json::json;
use tillway::domain::actor::Actor;
use tillway::domain::bill::BillEvent;
use tillway::domain::money::Minor;

use crate::support::demo::unit_products;
use crate::support::{Reply, TestApp, on_both, scan_ok};

on_both!(
    a_paid_bill_has_its_receipt_in_both_formats,
    three_tills_take_300_payments_numbered_without_gap_or_repeat,
    concurrent_transactions_take_numbers_in_turn_and_rollbacks_give_them_back,
    bills_paid_before_migration_6_get_receipts_in_payment_order,
);

/// Fast simulated time (a trolley reaches its till within seconds), and a store that is not
/// the demo default, in UTC.
const STORE: &[(&str, &str)] = &[
    ("TILLWAY_SIM_SPEED", "10"),
    ("TILLWAY_TICK_MS", "50"),
    ("TILLWAY_STORE_NAME", "Eckladen Müller"),
    ("TILLWAY_STORE_ADDRESS", "Marktplatz 3; 04109 Leipzig"),
    ("TILLWAY_STORE_VAT_NUMBER", "DE987654321"),
    ("TILLWAY_STORE_TIME_ZONE", "UTC"),
];

/// `1234` → `12.34`, `-1234` → `-12.34` (EUR).
pub(crate) fn eur(minor: i64) -> String {
    let sign = if minor < 0 { "-" } else { "" };
    format!("{sign}{}.{:02}", minor.abs() / 100, minor.abs() % 100)
}

async fn receipt(app: &TestApp, bill: i64, token: &str, accept: Option<&str>) -> Reply {
    let path = format!("/api/v1/bills/{bill}/receipt");
    let mut req = app.http.get(app.url(&path)).bearer_auth(token);
    if let Some(a) = accept {
        req = req.header("accept", a);
    }
    let res = tokio::time::timeout(Duration::from_secs(10), req.send())
        .await
        .expect("in time")
        .expect("request");
    app.finish("GET", &path, res).await
}

async fn a_paid_bill_has_its_receipt_in_both_formats(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(db, STORE).await;
    for id in [2, 3] {
        let r = app
            .call(
                "POST",
                &format!("/api/v1/tills/{id}/close"),
                Some(&app.cashier()),
                None,
            )
            .await;
        assert_eq!(r.status, 200, "{}", r.text);
    }
    // Two VAT rates if the catalogue has them; one line voided away entirely.
    let products: Vec<_> = unit_products()
        .into_iter()
        .filter(|p| p.min_age.is_none())
        .collect();
    let first = products[0].clone();
    let second = products
        .iter()
        .find(|p| p.vat_rate != first.vat_rate)
        .unwrap_or(&products[1])
        .clone();
    let voided = products
        .iter()
        .find(|p| p.gtin != first.gtin && p.gtin != second.gtin && p.name != first.name)
        .unwrap()
        .clone();
    scan_ok(&app, 3, "r-1", first.gtin.as_str(), Some(2)).await;
    scan_ok(&app, 3, "r-2", second.gtin.as_str(), Some(1)).await;
    scan_ok(&app, 3, "r-3", voided.gtin.as_str(), Some(1)).await;
    let r = app
        .post(
            "/api/v1/trolleys/3/bill/voids",
            &app.scanner(3),
            json!({"scan_id": "r-4", "code": voided.gtin.as_str()}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    let r = app
        .call(
            "POST",
            "/api/v1/trolleys/3/checkout",
            Some(&app.trolley(3)),
            None,
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let bill_id = r.body["id"].as_i64().unwrap();
    let total = r.body["total_minor"].as_i64().unwrap();
    // Unknown and unpaid bills have no receipt.
    let cashier = crate::sessions::login(&app).await;
    let (username, _) = crate::sessions::demo_login(&app);
    assert_eq!(receipt(&app, 999_999, &cashier, None).await.status, 404);
    let unpaid = receipt(&app, bill_id, &cashier, None).await;
    assert_eq!(unpaid.status, 409, "{}", unpaid.text);
    assert!(unpaid.body["detail"].as_str().unwrap().contains("paid"));

    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let t = app.get("/api/v1/trolleys/3", &app.cashier()).await;
        if t.body["phase"] == "at_till" {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "trolley 3 never reached till 1: {}",
            t.text
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let tendered = (total / 1000 + 1) * 1000;
    let paid = app
        .post(
            "/api/v1/tills/1/payments",
            &cashier,
            json!({"trolley": 3, "method": "cash", "amount_minor": total,
                   "tendered_minor": tendered, "payment_id": "receipt-pay-1"}),
        )
        .await;
    assert_eq!(paid.status, 201, "{}", paid.text);
    assert_eq!(paid.body["receipt_number"], 1, "{}", paid.text);
    assert_eq!(paid.body["bill_id"], bill_id);
    let bill = app
        .get(&format!("/api/v1/bills/{bill_id}"), &app.admin())
        .await;
    assert_eq!(
        bill.body["payment"]["actor"],
        json!({"kind": "cashier", "username": username}),
        "{}",
        bill.text
    );

    // Text: 42 columns, and everything a receipt must show.
    let text = receipt(&app, bill_id, &cashier, Some("text/plain")).await;
    assert_eq!(text.status, 200, "{}", text.text);
    assert_eq!(text.content_type, "text/plain; charset=utf-8");
    let t = &text.text;
    for line in t.lines() {
        assert!(
            line.chars().count() <= 42,
            "{line:?} is over 42 columns:\n{t}"
        );
    }
    assert!(t.ends_with('\n'));
    let lines: Vec<&str> = t.lines().map(str::trim).collect();
    for want in [
        "Eckladen Müller",
        "Marktplatz 3",
        "04109 Leipzig",
        "VAT no. DE987654321",
    ] {
        assert!(lines.contains(&want), "no {want:?} in\n{t}");
    }
    assert!(
        t.lines()
            .any(|l| l.starts_with("Receipt 1 ") && l.ends_with(" UTC")),
        "receipt number and UTC time:\n{t}"
    );
    assert!(t.contains(&format!("Bill {bill_id}, trolley 3")), "{t}");
    assert!(t.contains("Till 1"), "{t}");
    assert!(lines.contains(&first.name.as_str()), "{t}");
    assert!(lines.contains(&second.name.as_str()), "{t}");
    assert!(
        !lines.contains(&voided.name.as_str()),
        "a voided line is not sold:\n{t}"
    );
    let unit = |p: &tillway::domain::product::Product| p.pricing.minor().0;
    assert!(
        t.contains(&format!("  2 x {}", eur(unit(&first)))),
        "quantity and unit price:\n{t}"
    );
    assert!(t.contains(&eur(2 * unit(&first))), "line total:\n{t}");
    let total_line = t.lines().find(|l| l.starts_with("TOTAL EUR")).unwrap();
    assert!(total_line.ends_with(&format!(" {}", eur(total))), "{t}");
    for g in bill.body["vat"].as_array().unwrap() {
        let amounts = [
            eur(g["net_minor"].as_i64().unwrap()),
            eur(g["vat_minor"].as_i64().unwrap()),
            eur(g["gross_minor"].as_i64().unwrap()),
        ];
        let bp = g["vat_rate_bp"].as_i64().unwrap();
        let rate = format!("{}.{:02}%", bp / 100, bp % 100);
        let row = t
            .lines()
            .find(|l| l.split_whitespace().nth(1) == Some(rate.as_str()))
            .unwrap_or_else(|| panic!("no VAT row for {rate}:\n{t}"));
        let cells: Vec<&str> = row.split_whitespace().skip(2).collect();
        assert_eq!(cells, amounts, "VAT row {row:?}");
    }
    assert!(
        t.lines()
            .any(|l| l.starts_with("Cash") && l.ends_with(&format!(" {}", eur(total)))),
        "{t}"
    );
    assert!(
        t.lines()
            .any(|l| l.starts_with("Tendered") && l.ends_with(&format!(" {}", eur(tendered)))),
        "{t}"
    );
    assert!(
        t.lines().any(
            |l| l.starts_with("Change") && l.ends_with(&format!(" {}", eur(tendered - total)))
        ),
        "{t}"
    );
    assert!(
        lines.contains(&format!("Cashier: {username}").as_str()),
        "{t}"
    );

    // HTML: the same receipt, self-contained under its own nonce.
    let browser = "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8";
    let path = format!("/api/v1/bills/{bill_id}/receipt");
    let res = app
        .http
        .get(app.url(&path))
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
    let html = app.finish("GET", &path, res).await;
    assert_eq!(html.status, 200, "{}", html.text);
    assert_eq!(html.content_type, "text/html; charset=utf-8");
    let nonce = csp
        .split("'nonce-")
        .nth(1)
        .and_then(|s| s.split('\'').next())
        .unwrap_or_else(|| panic!("no nonce in {csp}"));
    assert!(csp.starts_with("default-src 'none'"), "{csp}");
    let h = &html.text;
    assert!(h.contains(&format!("<style nonce=\"{nonce}\">")), "{h}");
    assert!(h.contains(&format!("<script nonce=\"{nonce}\">")), "{h}");
    assert!(h.contains("@page { size: 80mm auto;"), "{h}");
    assert!(h.contains("Eckladen Müller"), "{h}");
    assert!(h.contains("<dd class=\"number\">1</dd>"), "{h}");
    assert!(
        h.contains(&format!(
            "<td class=\"num\" id=\"total\">{}</td>",
            eur(total)
        )),
        "{h}"
    );
    assert!(
        h.contains(&format!("<dd class=\"cashier\">{username}</dd>")),
        "{h}"
    );
    assert!(
        !h.contains("src=\"http") && !h.contains("href=\"http"),
        "{h}"
    );
    // Another request, another nonce.
    let again = receipt(&app, bill_id, &cashier, Some("text/html")).await;
    assert_eq!(again.status, 200);
    assert!(!again.text.contains(&format!("nonce=\"{nonce}\"")));

    // `*/*` and no Accept give text; JSON only is 406; the admin may read it, a scanner not.
    let any = receipt(&app, bill_id, &app.admin(), Some("*/*")).await;
    assert_eq!(any.content_type, "text/plain; charset=utf-8");
    assert_eq!(any.text, text.text);
    let none = receipt(&app, bill_id, &app.admin(), None).await;
    assert_eq!(none.text, text.text);
    let json_only = receipt(&app, bill_id, &cashier, Some("application/json")).await;
    assert_eq!(json_only.status, 406, "{}", json_only.text);
    assert!(
        json_only.body["detail"]
            .as_str()
            .unwrap()
            .contains("text/html")
    );
    assert_eq!(
        receipt(&app, bill_id, &app.scanner(3), None).await.status,
        403
    );
}

/// 20 trolleys, each with its own task, pay 15 bills each at three tills (trolley `n` at till
/// `n % 3 + 1`), all at once, through the bill writer (the path `Shop::pay` writes through, as
/// tests/api/bills.rs pays): 300 payments, whose receipt numbers are exactly 1..=300 and each
/// payment's own.
async fn three_tills_take_300_payments_numbered_without_gap_or_repeat(app: TestApp) {
    const TROLLEYS: i64 = 20;
    const BILLS_EACH: usize = 15;
    let codes: Vec<String> = unit_products()
        .into_iter()
        .take(10)
        .map(|p| p.gtin.as_str().to_owned())
        .collect();
    let mut tasks = Vec::new();
    for n in 1..=TROLLEYS {
        let state = app.state.clone();
        let codes = codes.clone();
        tasks.push(tokio::spawn(async move {
            let till = u32::try_from(n % 3 + 1).unwrap();
            let mut paid = Vec::new();
            for k in 0..BILLS_EACH {
                let code = &codes[(n as usize + k) % codes.len()];
                state
                    .shop
                    .scan(
                        n,
                        format!("p300-{n}-{k}"),
                        code,
                        Some(1 + k as u32 % 3),
                        Actor::System,
                    )
                    .await
                    .expect("scan");
                let bill = state.bills.checkout(n).await.expect("checkout");
                state
                    .bills
                    .event(n, BillEvent::AtTill)
                    .await
                    .expect("at till");
                let payment_id = format!("p300-{n}-{k}");
                state
                    .bills
                    .event(
                        n,
                        BillEvent::Paid {
                            payment_id: payment_id.clone(),
                            amount_minor: Minor(bill.view.total_minor.0),
                            method: "card".into(),
                            till: Some(till),
                            tendered_minor: None,
                            actor: Some(Actor::Device {
                                device_id: i64::from(till),
                                role: "cashier".into(),
                            }),
                        },
                    )
                    .await
                    .expect("paid");
                paid.push((bill.id.expect("bill id"), payment_id));
            }
            paid
        }));
    }
    let mut payments = Vec::new();
    for t in tasks {
        let done = tokio::time::timeout(Duration::from_secs(120), t)
            .await
            .expect("payments in time")
            .expect("no panic");
        payments.extend(done);
    }
    assert_eq!(payments.len(), 300);

    // Every payment has its own receipt, read back over REST; together they are 1..=300.
    let mut numbers = BTreeSet::new();
    for (bill_id, _) in &payments {
        let r = receipt(&app, *bill_id, &app.cashier(), Some("text/plain")).await;
        assert_eq!(r.status, 200, "{}", r.text);
        let n: i64 = r
            .text
            .lines()
            .find_map(|l| l.strip_prefix("Receipt "))
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no receipt number in\n{}", r.text));
        assert!(numbers.insert(n), "receipt number {n} twice");
    }
    assert_eq!(numbers, (1..=300).collect::<BTreeSet<i64>>());
    let stored = receipt_numbers(&app).await;
    assert_eq!(stored, (1..=300).collect::<Vec<i64>>());
    // And the next payment takes 301 (the counter row agrees with the receipts).
    assert_eq!(counter(&app).await, 300);
}

/// Every stored receipt number, ascending.
pub(crate) async fn receipt_numbers(app: &TestApp) -> Vec<i64> {
    use sqlx::Connection;
    sqlx::any::install_default_drivers();
    let mut c = sqlx::AnyConnection::connect(&app.db.url).await.unwrap();
    let rows: Vec<(i64,)> = sqlx::query_as("select number from receipt order by number")
        .fetch_all(&mut c)
        .await
        .unwrap();
    let _ = c.close().await;
    rows.into_iter().map(|(n,)| n).collect()
}

/// The store's counter row.
async fn counter(app: &TestApp) -> i64 {
    use sqlx::Connection;
    sqlx::any::install_default_drivers();
    let mut c = sqlx::AnyConnection::connect(&app.db.url).await.unwrap();
    let (n,): (i64,) = sqlx::query_as("select last_number from receipt_counter where store = 1")
        .fetch_one(&mut c)
        .await
        .unwrap();
    let _ = c.close().await;
    n
}

/// The counter without the bill writer in front of it (which already takes payments one batch
/// at a time): 60 transactions on their own connections take a number at once through
/// `db::receipts::issue`, hold their row a moment, and every third rolls back. On PostgreSQL
/// they wait on the counter row's lock, on SQLite on the write lock; the committed receipts
/// must then be numbered 1..=40 with no gap and no repeat, and the counter must say 40.
/// (Refund receipts, which refunds will issue from their own transactions: one bill may have
/// many, so one bill serves all 60.)
async fn concurrent_transactions_take_numbers_in_turn_and_rollbacks_give_them_back(app: TestApp) {
    use sqlx::Executor;
    use tillway::db::receipts::{Kind, issue};
    // A bill for the receipts to name.
    app.state
        .shop
        .scan(
            1,
            "tx-1".into(),
            unit_products()[0].gtin.as_str(),
            None,
            Actor::System,
        )
        .await
        .expect("scan");
    let bill = app.state.bills.get(1).await.expect("bill").id.expect("id");
    sqlx::any::install_default_drivers();
    let sqlite = app.db.url.starts_with("sqlite:");
    let pool = sqlx::any::AnyPoolOptions::new()
        .max_connections(12)
        .after_connect(move |conn, _| {
            Box::pin(async move {
                if sqlite {
                    conn.execute("PRAGMA busy_timeout=20000").await?;
                }
                Ok(())
            })
        })
        .connect(&app.db.url)
        .await
        .expect("pool");
    let mut tasks = Vec::new();
    for i in 0..60 {
        let pool = pool.clone();
        tasks.push(tokio::spawn(async move {
            let mut tx = pool.begin().await.expect("begin");
            let n = issue(&mut tx, Kind::Refund, bill, Some(&format!("tx-{i}")), 1)
                .await
                .expect("issue");
            tokio::time::sleep(Duration::from_millis(3)).await;
            if i % 3 == 2 {
                tx.rollback().await.expect("rollback");
                None
            } else {
                tx.commit().await.expect("commit");
                Some(n)
            }
        }));
    }
    let mut committed = BTreeSet::new();
    for t in tasks {
        let got = tokio::time::timeout(Duration::from_secs(60), t)
            .await
            .expect("in time")
            .expect("no panic");
        if let Some(n) = got {
            assert!(committed.insert(n), "number {n} committed twice");
        }
    }
    pool.close().await;
    assert_eq!(committed, (1..=40).collect::<BTreeSet<i64>>());
    assert_eq!(receipt_numbers(&app).await, (1..=40).collect::<Vec<i64>>());
    assert_eq!(counter(&app).await, 40);
}

/// An upgrade: a database at migration 5 with two bills paid (bill 11 first, then bill 10) and
/// one open. Migration 6 gives the paid ones receipts 1 and 2 in the order they were paid, and
/// the next payment takes 3.
async fn bills_paid_before_migration_6_get_receipts_in_payment_order(app: TestApp) {
    use sqlx::Connection;
    use tillway::domain::gtin::{LabelLayouts, resolve};
    let engine = app.db.engine;
    drop(app.stop().await);
    let db = crate::support::TestDb::fresh(engine)
        .await
        .expect("database");
    sqlx::any::install_default_drivers();
    let mut conn = sqlx::AnyConnection::connect(&db.url)
        .await
        .expect("connect");
    let mut before_6 = sqlx::migrate!();
    before_6.migrations = before_6
        .migrations
        .iter()
        .filter(|m| m.version <= 5)
        .cloned()
        .collect::<Vec<_>>()
        .into();
    assert_eq!(before_6.migrations.len(), 5);
    before_6.run(&mut conn).await.expect("migrations 1 to 5");
    let product = unit_products()[0].clone();
    let price = product.pricing.minor();
    let scan = |id: &str| {
        let r = resolve(product.gtin.as_str(), &LabelLayouts::default()).unwrap();
        BillEvent::Scan(
            tillway::domain::bill::Scan::new(
                tillway::domain::bill::ScanId::new(id).unwrap(),
                &r,
                &product,
                Some(2),
            )
            .unwrap(),
        )
    };
    let paid = |id: &str| BillEvent::Paid {
        payment_id: id.into(),
        amount_minor: Minor(price.0 * 2),
        method: "card".into(),
        till: Some(1),
        tendered_minor: None,
        actor: None,
    };
    sqlx::query("insert into trolley (number, created_ms) values (1, 0)")
        .execute(&mut conn)
        .await
        .unwrap();
    // (bill, state, its log, when each entry was written [unix ms])
    let bills = [
        (
            10,
            "paid",
            vec![
                scan("a"),
                BillEvent::Submit,
                BillEvent::AtTill,
                paid("old-10"),
            ],
            900,
        ),
        (
            11,
            "paid",
            vec![
                scan("b"),
                BillEvent::Submit,
                BillEvent::AtTill,
                paid("old-11"),
            ],
            500,
        ),
        (12, "open", vec![scan("c")], 950),
    ];
    for (id, state, log, at) in &bills {
        sqlx::query(
            "insert into bill (id, trolley, state, currency, opened_ms, updated_ms) \
             values ($1, 1, $2, 'EUR', 0, $3)",
        )
        .bind(*id)
        .bind(*state)
        .bind(*at)
        .execute(&mut conn)
        .await
        .unwrap();
        for (seq, e) in log.iter().enumerate() {
            let (kind, payment) = match e {
                BillEvent::Paid { payment_id, .. } => ("paid", Some(payment_id.clone())),
                BillEvent::Scan(_) => ("scan", None),
                BillEvent::Submit => ("submit", None),
                _ => ("at_till", None),
            };
            sqlx::query(
                "insert into bill_event (bill_id, seq, kind, event, created_ms, payment_id) \
                 values ($1, $2, $3, $4, $5, $6)",
            )
            .bind(*id)
            .bind(seq as i64)
            .bind(kind)
            .bind(serde_json::to_string(e).unwrap())
            .bind(*at)
            .bind(payment)
            .execute(&mut conn)
            .await
            .unwrap();
        }
    }
    let _ = conn.close().await;

    // The server runs migration 6 at start.
    let app = TestApp::start_on(db, &[("TILLWAY_STORE_TIME_ZONE", "UTC")]).await;
    let store = &app.state.config.store;
    let first = tillway::runtime::receipts::sale(&app.state.db, store, 11)
        .await
        .expect("bill 11's receipt");
    let second = tillway::runtime::receipts::sale(&app.state.db, store, 10)
        .await
        .expect("bill 10's receipt");
    assert_eq!((first.number, second.number), (1, 2));
    assert_eq!(first.issued, "1970-01-01 00:00 UTC");
    assert!(first.text(&store.info).contains("Cashier: not recorded"));
    assert!(matches!(
        tillway::runtime::receipts::sale(&app.state.db, store, 12).await,
        Err(tillway::runtime::receipts::ReceiptsError::NotPaid(_))
    ));
    assert_eq!(counter(&app).await, 2);
    // The next payment continues the sequence.
    let bills = &app.state.bills;
    let bill = bills.checkout(1).await.expect("checkout of bill 12");
    assert_eq!(bill.id, Some(12));
    bills.event(1, BillEvent::AtTill).await.expect("at till");
    bills.event(1, paid("new-12")).await.expect("paid");
    let third = tillway::runtime::receipts::sale(&app.state.db, store, 12)
        .await
        .expect("bill 12's receipt");
    assert_eq!(third.number, 3);
    assert_eq!(receipt_numbers(&app).await, vec![1, 2, 3]);
}
