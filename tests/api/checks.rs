//! At the till (issue 13): items the customer brings to the till (cashier scans, idempotent
//! across a restart), the age check confirmed before payment (refused, voided, accepted), and
//! who did what: the bill log's actors, till open and close, map versions.

use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::support::demo::{adult, code, plain};
use crate::support::{Reply, TestApp, on_both, scan_ok};

on_both!(
    issue_13_a_cashier_scan_is_added_once_also_across_a_restart,
    issue_13_payment_waits_for_an_ok_age_check_raised_by_a_cashier_scan,
    issue_13_a_refused_age_check_needs_the_lines_voided_and_voiding_clears_it,
    issue_13_till_open_and_close_and_map_versions_record_who_did_them,
);

/// Fast simulated time, so a trolley reaches its till within seconds.
const FAST: &[(&str, &str)] = &[("TILLWAY_SIM_SPEED", "10"), ("TILLWAY_TICK_MS", "50")];

async fn cashier_scan(app: &TestApp, n: i64, token: &str, body: Value) -> Reply {
    app.post(
        &format!("/api/v1/trolleys/{n}/bill/cashier-scans"),
        token,
        body,
    )
    .await
}

async fn confirm(app: &TestApp, n: i64, token: &str, body: Value) -> Reply {
    app.post(&format!("/api/v1/trolleys/{n}/audit/confirm"), token, body)
        .await
}

async fn log(app: &TestApp, n: i64) -> Vec<Value> {
    let r = app
        .get(&format!("/api/v1/trolleys/{n}/bill/log"), &app.cashier())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    r.body["entries"].as_array().unwrap().clone()
}

async fn bill(app: &TestApp, n: i64) -> Value {
    let r = app
        .get(&format!("/api/v1/trolleys/{n}/bill"), &app.cashier())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    r.body
}

async fn post_empty(app: &TestApp, path: &str, token: &str) -> Reply {
    app.call("POST", path, Some(token), None).await
}

/// Restarts `app` with fast simulated time and only till 1 open.
async fn fast_one_till(app: TestApp) -> TestApp {
    let db = app.stop().await;
    let app = TestApp::start_on(db, FAST).await;
    for id in [2, 3] {
        let r = post_empty(&app, &format!("/api/v1/tills/{id}/close"), &app.cashier()).await;
        assert_eq!(r.status, 200, "{}", r.text);
    }
    app
}

/// Checks trolley `n` out (its button) and waits until it is at till 1.
async fn to_the_till(app: &TestApp, n: i64) {
    let r = post_empty(
        app,
        &format!("/api/v1/trolleys/{n}/checkout"),
        &app.trolley(n),
    )
    .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let t = app
            .get(&format!("/api/v1/trolleys/{n}"), &app.cashier())
            .await;
        if t.body["phase"] == "at_till" {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "trolley {n} never at its till: {}",
            t.text
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn pay(app: &TestApp, n: i64, id: &str) -> Reply {
    pay_as(app, n, id, &app.cashier()).await
}

async fn pay_as(app: &TestApp, n: i64, id: &str, token: &str) -> Reply {
    let total = bill(app, n).await["total_minor"].as_i64().unwrap();
    app.post(
        "/api/v1/tills/1/payments",
        token,
        json!({"trolley": n, "method": "card", "amount_minor": total, "payment_id": id}),
    )
    .await
}

async fn issue_13_a_cashier_scan_is_added_once_also_across_a_restart(app: TestApp) {
    let cashier = app.cashier();
    let p = plain();
    scan_ok(&app, 1, "s1", &code(&p), None).await;
    let body = json!({"scan_id": "cs-1", "code": code(&p), "quantity": 2});
    // Not at the till yet: the customer scans this herself.
    let r = cashier_scan(&app, 1, &cashier, body.clone()).await;
    assert_eq!(r.status, 409, "{}", r.text);
    assert!(
        r.body["detail"].as_str().unwrap().contains("open"),
        "{}",
        r.text
    );
    let r = post_empty(&app, "/api/v1/trolleys/1/checkout", &cashier).await;
    assert_eq!(r.status, 200, "{}", r.text);
    // The scanner cannot add at the till.
    let r = cashier_scan(&app, 1, &app.scanner(1), body.clone()).await;
    assert_eq!(r.status, 403, "{}", r.text);
    let first = cashier_scan(&app, 1, &cashier, body.clone()).await;
    assert_eq!(first.status, 201, "{}", first.text);
    assert_eq!(first.body["item_count"], 3);
    assert_eq!(first.body["state"], "submitted");
    let again = cashier_scan(&app, 1, &cashier, body.clone()).await;
    assert_eq!(again.status, 201, "{}", again.text);
    assert_eq!(again.body, first.body);

    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let cashier = app.cashier();
    let after = cashier_scan(&app, 1, &cashier, body.clone()).await;
    assert_eq!(after.status, 201, "{}", after.text);
    assert_eq!(after.body, first.body);
    assert_eq!(bill(&app, 1).await["item_count"], 3);
    // The same id for something else is not this scan.
    let other = json!({"scan_id": "cs-1", "code": code(&p), "quantity": 1});
    assert_eq!(cashier_scan(&app, 1, &cashier, other).await.status, 409);
    let reused = json!({"scan_id": "s1", "code": code(&p)});
    assert_eq!(cashier_scan(&app, 1, &cashier, reused).await.status, 409);
    let entries = log(&app, 1).await;
    let at_till: Vec<_> = entries
        .iter()
        .filter(|e| e["type"] == "cashier_scan")
        .collect();
    assert_eq!(at_till.len(), 1, "{entries:?}");
    assert_eq!(at_till[0]["scan_id"], "cs-1");
    assert_eq!(at_till[0]["quantity"], 2);
    assert_eq!(at_till[0]["actor"]["kind"], "device");
    assert_eq!(at_till[0]["actor"]["role"], "cashier");
}

async fn issue_13_payment_waits_for_an_ok_age_check_raised_by_a_cashier_scan(app: TestApp) {
    let app = fast_one_till(app).await;
    let session = crate::sessions::login(&app).await;
    let (username, _) = crate::sessions::demo_login(&app);
    scan_ok(&app, 1, "s1", &code(&plain()), None).await;
    // Nothing age-limited yet: nothing to check.
    let age_ok = json!({"check": "age_check", "id_seen": true, "outcome": "ok"});
    to_the_till(&app, 1).await;
    let r = confirm(&app, 1, &session, age_ok.clone()).await;
    assert_eq!(r.status, 409, "{}", r.text);
    // The customer brings a bottle to the till.
    let r = cashier_scan(
        &app,
        1,
        &session,
        json!({"scan_id": "cs-wine", "code": code(&adult())}),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text);
    let audit = app.get("/api/v1/trolleys/1/audit", &app.cashier()).await;
    assert_eq!(audit.body["decision"], "age_check", "{}", audit.text);
    assert_eq!(audit.body["payable"], false, "{}", audit.text);

    let refused = pay(&app, 1, "p-1").await;
    assert_eq!(refused.status, 409, "{}", refused.text);
    let detail = refused.body["detail"].as_str().unwrap();
    assert!(
        detail.contains("18") && detail.contains("audit/confirm"),
        "{detail}"
    );
    let no_id = json!({"check": "age_check", "id_seen": false, "outcome": "ok"});
    assert_eq!(confirm(&app, 1, &session, no_id).await.status, 422);
    // Nothing about the document itself is taken, so nothing of it can be kept.
    let with_year = json!({"check": "age_check", "id_seen": true, "outcome": "ok",
                           "birth_year": 1990, "document": "passport"});
    assert_eq!(confirm(&app, 1, &session, with_year).await.status, 422);
    // A scanner cannot confirm.
    let r = confirm(&app, 1, &app.scanner(1), age_ok.clone()).await;
    assert_eq!(r.status, 403);
    let ok = confirm(&app, 1, &session, age_ok.clone()).await;
    assert_eq!(ok.status, 200, "{}", ok.text);
    assert_eq!(
        ok.body["check"],
        json!({"check": "age_check", "min_age": 18, "id_seen": true, "outcome": "ok"})
    );
    assert_eq!(ok.body["payable"], true);
    assert_eq!(ok.body["already_confirmed"], false);
    let repeat = confirm(&app, 1, &session, age_ok).await;
    assert_eq!(repeat.status, 200, "{}", repeat.text);
    assert_eq!(repeat.body["already_confirmed"], true);
    assert_eq!(bill(&app, 1).await["age_check"]["outcome"], "ok");
    let audit = app.get("/api/v1/trolleys/1/audit", &app.cashier()).await;
    assert_eq!(audit.body["payable"], true, "{}", audit.text);
    assert_eq!(audit.body["age_check"]["outcome"], "ok", "{}", audit.text);
    // Kept across a restart: the confirmation is in the bill's log, replayed at start.
    let db = app.stop().await;
    let app = TestApp::start_on(db, FAST).await;
    assert_eq!(bill(&app, 1).await["age_check"]["outcome"], "ok");

    // The log names who did each entry: the scanner's device, the system at the till, the
    // cashier by username.
    let entries = log(&app, 1).await;
    let kinds: Vec<&str> = entries
        .iter()
        .map(|e| e["type"].as_str().unwrap())
        .collect();
    assert_eq!(
        kinds,
        ["scan", "submit", "at_till", "cashier_scan", "audit_confirm"],
        "{entries:?}"
    );
    let scanned = &entries[0]["actor"];
    assert_eq!(scanned["kind"], "device", "{scanned}");
    assert_eq!(scanned["role"], "scanner");
    assert!(scanned["device_id"].is_i64(), "{scanned}");
    assert_eq!(entries[1]["actor"]["role"], "trolley");
    assert_eq!(entries[2]["actor"], json!({"kind": "system"}));
    let by_name = json!({"kind": "cashier", "username": username});
    assert_eq!(entries[3]["actor"], by_name);
    assert_eq!(entries[4]["actor"], by_name);
    assert_eq!(entries[4]["check"], "age_check");
    assert_eq!(entries[4]["id_seen"], true);
    assert_eq!(entries[4]["outcome"], "ok");

    let paid = pay(&app, 1, "p-1").await;
    assert_eq!(paid.status, 201, "{}", paid.text);
    let id = paid.body["bill_id"].as_i64().unwrap();
    let stored = app.get(&format!("/api/v1/bills/{id}"), &app.admin()).await;
    assert_eq!(stored.body["payment"]["actor"]["role"], "cashier");
    assert_eq!(stored.body["age_check"]["min_age"], 18);
    // The paid bill's whole log, with who took the payment.
    let r = app
        .get(&format!("/api/v1/bills/{id}/log"), &app.cashier())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let paid_entry = r.body["entries"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .clone();
    assert_eq!(paid_entry["type"], "paid");
    assert_eq!(paid_entry["actor"]["kind"], "device");
    assert_eq!(paid_entry["actor"]["role"], "cashier");
    assert_eq!(r.body["entries"][0]["actor"], entries[0]["actor"]);
    let r = app.get("/api/v1/bills/99999/log", &app.cashier()).await;
    assert_eq!(r.status, 404);
    let r = app
        .get(&format!("/api/v1/bills/{id}/log"), &app.scanner(1))
        .await;
    assert_eq!(r.status, 403);
}

async fn issue_13_a_refused_age_check_needs_the_lines_voided_and_voiding_clears_it(app: TestApp) {
    let app = fast_one_till(app).await;
    let cashier = app.cashier();
    scan_ok(&app, 2, "s1", &code(&plain()), None).await;
    scan_ok(&app, 2, "s2", &code(&adult()), None).await;
    to_the_till(&app, 2).await;
    assert_eq!(pay(&app, 2, "p-2").await.status, 409);
    let refuse = json!({"check": "age_check", "id_seen": false, "outcome": "refused"});
    let r = confirm(&app, 2, &cashier, refuse).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["payable"], false);
    let wine_line = bill(&app, 2).await["lines"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["min_age"] == 18)
        .expect("the wine's line")["line"]
        .as_i64()
        .unwrap();
    let refused = pay(&app, 2, "p-2").await;
    assert_eq!(refused.status, 409, "{}", refused.text);
    let detail = refused.body["detail"].as_str().unwrap();
    assert!(
        detail.contains("refused") && detail.contains(&wine_line.to_string()),
        "{detail}"
    );
    // A refusal is final for the bill.
    let ok = json!({"check": "age_check", "id_seen": true, "outcome": "ok"});
    assert_eq!(confirm(&app, 2, &cashier, ok).await.status, 409);
    let r = app
        .post(
            "/api/v1/trolleys/2/bill/cashier-voids",
            &cashier,
            json!({"scan_id": "cv-1", "line": wine_line, "reason": "customer under 18"}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert!(bill(&app, 2).await.get("min_age").is_none());
    let session = crate::sessions::login(&app).await;
    let (username, _) = crate::sessions::demo_login(&app);
    let paid = pay_as(&app, 2, "p-2", &session).await;
    assert_eq!(paid.status, 201, "{}", paid.text);

    // The day's report still groups by who took the payment: the cashier by username, with the
    // cashier void counted.
    let day = jiff::Timestamp::now()
        .to_zoned_datetime(app.state.config.store.time_zone.clone())
        .date()
        .to_string();
    let r = app
        .get(&format!("/api/v1/reports/day?date={day}"), &app.admin())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let rows = r.body["cashiers"].as_array().unwrap();
    let mine = rows
        .iter()
        .find(|c| c["cashier"] == username.as_str())
        .unwrap_or_else(|| panic!("no row for {username}: {}", r.text));
    assert_eq!(mine["bills"], 1, "{}", r.text);
    assert_eq!(r.body["cashier_voids"], 1, "{}", r.text);
}

async fn till_change(app: &TestApp, id: u32) -> Value {
    let r = app
        .get(&format!("/api/v1/tills/{id}"), &app.cashier())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    r.body["last_change"].clone()
}

async fn issue_13_till_open_and_close_and_map_versions_record_who_did_them(app: TestApp) {
    assert!(till_change(&app, 3).await.is_null());
    let r = post_empty(&app, "/api/v1/tills/3/close", &app.cashier()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["till"]["last_change"]["action"], "close");
    let closed = till_change(&app, 3).await;
    assert_eq!(closed["action"], "close");
    assert_eq!(closed["actor"]["kind"], "device");
    assert_eq!(closed["actor"]["role"], "cashier");
    let session = crate::sessions::login(&app).await;
    let (username, _) = crate::sessions::demo_login(&app);
    let r = post_empty(&app, "/api/v1/tills/2/close", &session).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let r = post_empty(&app, "/api/v1/tills/2/open", &session).await;
    assert_eq!(r.status, 200, "{}", r.text);

    let map = app.get("/api/v1/map", &app.admin()).await;
    assert_eq!(map.body["version"], 1);
    assert_eq!(map.body["actor"], json!({"kind": "system"}));
    let r = app
        .call(
            "PUT",
            "/api/v1/map",
            Some(&app.admin()),
            Some(map.body["map"].clone()),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["version"], 2);
    assert_eq!(r.body["actor"]["role"], "admin");

    // Kept in the database: the same after a restart.
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    assert_eq!(till_change(&app, 3).await, closed);
    let opened = till_change(&app, 2).await;
    assert_eq!(opened["action"], "open");
    assert_eq!(
        opened["actor"],
        json!({"kind": "cashier", "username": username})
    );
    let all = app.get("/api/v1/tills", &app.cashier()).await;
    assert_eq!(all.status, 200, "{}", all.text);
    assert!(all.body[0]["last_change"].is_null(), "{}", all.text);
    let map = app.get("/api/v1/map", &app.admin()).await;
    assert_eq!(map.body["version"], 2);
    assert_eq!(map.body["actor"]["kind"], "device");
    assert_eq!(map.body["actor"]["role"], "admin");
}
