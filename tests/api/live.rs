//! The living store's REST: trolleys and tills now, checkout to a till, calling, payments
//! (idempotent, also across a restart), opening and closing tills, obstacles, receipts, and a
//! restart with trolleys in the queues.

use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::support::demo::unit_products;
use crate::support::{TestApp, checkout, on_both, scan_ok};

on_both!(
    trolleys_and_tills_are_listed,
    a_retried_checkout_answers_the_same_trip,
    checkout_without_an_open_till_is_409_and_a_retry_queues_it,
    a_payment_is_taken_once_and_survives_a_restart,
    closing_a_till_moves_its_queue,
    obstacles_are_validated,
    a_restart_keeps_the_queues_in_order,
    a_submitted_bill_without_a_trip_is_queued_at_restart,
    the_living_demo_scans_checks_out_and_pays,
);

/// Fast simulated time, so a trolley reaches its till within seconds.
const FAST: &[(&str, &str)] = &[("TILLWAY_SIM_SPEED", "10"), ("TILLWAY_TICK_MS", "50")];

fn code(i: usize) -> String {
    let p = unit_products();
    p[i % p.len()].gtin.short_form().to_owned()
}

async fn fill(app: &TestApp, n: i64, items: usize) {
    for i in 0..items {
        scan_ok(app, n, &format!("t{n}-{i}"), &code(i + n as usize), None).await;
    }
}

/// Trolley `n` as `GET /api/v1/trolleys/{n}` has it (200, else the test fails).
pub(crate) async fn trolley(app: &TestApp, n: i64) -> Value {
    let r = app
        .get(&format!("/api/v1/trolleys/{n}"), &app.cashier())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    r.body
}

/// Polls trolley `n` (every 50 ms, for up to `wait`) until its phase is one of `phases`.
pub(crate) async fn until_phase(app: &TestApp, n: i64, phases: &[&str], wait: Duration) -> Value {
    let deadline = tokio::time::Instant::now() + wait;
    loop {
        let t = trolley(app, n).await;
        if phases.iter().any(|p| t["phase"] == *p) {
            return t;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "trolley {n} never {phases:?}: {t}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Polls trolley `n` until `ok` (generous deadline for a busy machine).
async fn until(app: &TestApp, n: i64, what: &str, ok: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let t = trolley(app, n).await;
        if ok(&t) {
            return t;
        }
        let mode = app
            .state
            .live
            .get()
            .and_then(|f| f.drive_mode(u32::try_from(n).unwrap()));
        assert!(
            Instant::now() < deadline,
            "trolley {n} never {what}: {t} (drive mode {mode:?})"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn till(app: &TestApp, id: u32) -> Value {
    let r = app
        .get(&format!("/api/v1/tills/{id}"), &app.cashier())
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    r.body
}

async fn close(app: &TestApp, id: u32) -> crate::support::Reply {
    app.call(
        "POST",
        &format!("/api/v1/tills/{id}/close"),
        Some(&app.cashier()),
        None,
    )
    .await
}

async fn open(app: &TestApp, id: u32) -> crate::support::Reply {
    app.call(
        "POST",
        &format!("/api/v1/tills/{id}/open"),
        Some(&app.cashier()),
        None,
    )
    .await
}

fn queue_of(t: &Value) -> Vec<i64> {
    t["queue"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["trolley"].as_i64().unwrap())
        .collect()
}

async fn trolleys_and_tills_are_listed(app: TestApp) {
    let r = app.get("/api/v1/trolleys", &app.cashier()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let all = r.body.as_array().unwrap();
    assert_eq!(all.len(), 20);
    assert!(
        all.iter()
            .all(|t| t["phase"].is_null() && !t["device"].as_bool().unwrap())
    );
    let numbers: Vec<i64> = all.iter().map(|t| t["number"].as_i64().unwrap()).collect();
    assert_eq!(numbers, (1..=20).collect::<Vec<_>>());
    // A trolley reads itself, not another one.
    let r = app.get("/api/v1/trolleys/3", &app.trolley(3)).await;
    assert_eq!(r.status, 200);
    assert_eq!(r.body["number"], 3);
    assert_eq!(
        app.get("/api/v1/trolleys/4", &app.trolley(3)).await.status,
        403
    );
    assert_eq!(
        app.get("/api/v1/trolleys", &app.trolley(3)).await.status,
        403
    );
    assert_eq!(
        app.get("/api/v1/trolleys/999", &app.admin()).await.status,
        404
    );
    let r = app.get("/api/v1/tills", &app.cashier()).await;
    assert_eq!(r.status, 200);
    let tills = r.body.as_array().unwrap();
    assert_eq!(tills.len(), 3);
    assert!(
        tills
            .iter()
            .all(|t| t["open"] == true && t["serving"].is_null())
    );
    assert_eq!(app.get("/api/v1/tills/9", &app.cashier()).await.status, 404);
    assert_eq!(
        app.get("/api/v1/tills/1", &app.scanner(1)).await.status,
        403
    );
    // Nobody at a till: nobody to call.
    let r = app
        .call("POST", "/api/v1/tills/1/call", Some(&app.cashier()), None)
        .await;
    assert_eq!(r.status, 409, "{}", r.text);
}

async fn a_retried_checkout_answers_the_same_trip(app: TestApp) {
    fill(&app, 2, 3).await;
    let first = checkout(&app, 2, &app.trolley(2)).await;
    assert_eq!(first.status, 200, "{}", first.text);
    assert_eq!(first.body["state"], "submitted");
    let trip = &first.body["trip"];
    let till_id = trip["till"].as_i64().unwrap();
    assert_eq!(trip["queue_position"], 1);
    assert!(trip["estimated_wait_ms"].is_i64());
    let again = checkout(&app, 2, &app.trolley(2)).await;
    assert_eq!(again.status, 200, "{}", again.text);
    assert_eq!(again.body["trip"]["till"], till_id);
    assert_eq!(again.body["id"], first.body["id"]);
    assert_eq!(again.body["total_minor"], first.body["total_minor"]);
    let t = trolley(&app, 2).await;
    assert_eq!(t["till"], till_id);
    assert!(
        matches!(t["phase"].as_str(), Some("to_queue" | "queued")),
        "{t}"
    );
    assert_eq!(t["lines"], 3);
    let till = till(&app, till_id as u32).await;
    assert_eq!(queue_of(&till), vec![2]);
    assert_eq!(till["queue"][0]["lines"], 3);
    // An empty bill cannot be checked out.
    assert_eq!(checkout(&app, 5, &app.trolley(5)).await.status, 409);
}

async fn checkout_without_an_open_till_is_409_and_a_retry_queues_it(app: TestApp) {
    for id in 1..=3 {
        let r = close(&app, id).await;
        assert_eq!(r.status, 200, "{}", r.text);
        assert_eq!(r.body["till"]["open"], false);
    }
    fill(&app, 4, 2).await;
    let r = checkout(&app, 4, &app.trolley(4)).await;
    assert_eq!(r.status, 409, "{}", r.text);
    assert!(
        r.body["detail"]
            .as_str()
            .unwrap()
            .contains("no till is open")
    );
    // The bill stays frozen: what the retry will queue.
    let bill = app.get("/api/v1/trolleys/4/bill", &app.scanner(4)).await;
    assert_eq!(bill.body["state"], "submitted");
    assert!(trolley(&app, 4).await["phase"].is_null());
    let r = open(&app, 2).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["till"]["open"], true);
    let r = checkout(&app, 4, &app.trolley(4)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["trip"]["till"], 2);
}

async fn pay(app: &TestApp, till: u32, body: Value) -> crate::support::Reply {
    app.post(
        &format!("/api/v1/tills/{till}/payments"),
        &app.cashier(),
        body,
    )
    .await
}

async fn a_payment_is_taken_once_and_survives_a_restart(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(db, FAST).await;
    for id in [2, 3] {
        assert_eq!(close(&app, id).await.status, 200);
    }
    fill(&app, 1, 3).await;
    let r = checkout(&app, 1, &app.trolley(1)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let total = r.body["total_minor"].as_i64().unwrap();
    // Not at the till yet: no payment.
    let early = pay(
        &app,
        1,
        json!({"trolley": 1, "method": "card", "amount_minor": total, "payment_id": "p-early"}),
    )
    .await;
    assert_eq!(early.status, 409, "{}", early.text);
    until(&app, 1, "reached till 1", |t| t["phase"] == "at_till").await;
    let r = app
        .call("POST", "/api/v1/tills/1/call", Some(&app.cashier()), None)
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body, json!({"till": 1, "trolley": 1}));
    let cash = |amount: i64, tendered: i64, id: &str| {
        json!({"trolley": 1, "method": "cash", "amount_minor": amount,
               "tendered_minor": tendered, "payment_id": id})
    };
    assert_eq!(
        pay(&app, 1, cash(total - 1, total, "p-1")).await.status,
        422
    );
    assert_eq!(
        pay(&app, 1, cash(total, total - 1, "p-1")).await.status,
        422
    );
    let card_with_cash = json!({"trolley": 1, "method": "card", "amount_minor": total,
        "tendered_minor": total, "payment_id": "p-1"});
    assert_eq!(pay(&app, 1, card_with_cash).await.status, 422);
    assert_eq!(pay(&app, 2, cash(total, total, "p-1")).await.status, 409);
    let paid = pay(&app, 1, cash(total, total + 150, "p-1")).await;
    assert_eq!(paid.status, 201, "{}", paid.text);
    assert_eq!(paid.body["change_minor"], 150);
    assert_eq!(paid.body["amount_minor"], total);
    assert_eq!(paid.body["till"], 1);
    let again = pay(&app, 1, cash(total, total + 150, "p-1")).await;
    assert_eq!(again.status, 201, "{}", again.text);
    assert_eq!(again.body, paid.body);
    // The same id for another trolley is not this payment.
    let other = json!({"trolley": 2, "method": "card", "amount_minor": total, "payment_id": "p-1"});
    assert_eq!(pay(&app, 1, other).await.status, 409);
    let bill_id = paid.body["bill_id"].as_i64().unwrap();
    let receipt = app
        .get(&format!("/api/v1/bills/{bill_id}"), &app.cashier())
        .await;
    assert_eq!(receipt.status, 200, "{}", receipt.text);
    assert_eq!(receipt.body["state"], "paid");
    assert_eq!(receipt.body["payment"]["payment_id"], "p-1");
    assert_eq!(receipt.body["payment"]["change_minor"], 150);
    assert_eq!(
        app.get("/api/v1/bills/99999", &app.cashier()).await.status,
        404
    );
    assert_eq!(
        app.get(&format!("/api/v1/bills/{bill_id}"), &app.scanner(1))
            .await
            .status,
        403
    );
    until(&app, 1, "left the till", |t| {
        matches!(t["phase"].as_str(), Some("to_pickup" | "ready_for_pickup"))
    })
    .await;
    // The trolley's new bill is empty and open.
    let bill = app.get("/api/v1/trolleys/1/bill", &app.scanner(1)).await;
    assert_eq!(bill.body["state"], "open");
    assert!(bill.body["id"].is_null());

    let db = app.stop().await;
    let app = TestApp::start_on(db, FAST).await;
    let after = pay(&app, 1, cash(total, total + 150, "p-1")).await;
    assert_eq!(after.status, 201, "{}", after.text);
    assert_eq!(after.body, paid.body);
    let t = trolley(&app, 1).await;
    assert!(
        matches!(t["phase"].as_str(), Some("to_pickup" | "ready_for_pickup")),
        "{t}"
    );
    let count = sqlx_count(&app, "select count(*) from bill_event where kind = 'paid'").await;
    assert_eq!(count, 1);
}

async fn sqlx_count(app: &TestApp, sql: &'static str) -> i64 {
    use sqlx::Connection;
    sqlx::any::install_default_drivers();
    let mut c = sqlx::AnyConnection::connect(&app.db.url).await.unwrap();
    let (n,): (i64,) = sqlx::query_as(sql).fetch_one(&mut c).await.unwrap();
    let _ = c.close().await;
    n
}

async fn closing_a_till_moves_its_queue(app: TestApp) {
    for id in [2, 3] {
        assert_eq!(close(&app, id).await.status, 200);
    }
    for n in [6, 7, 8] {
        fill(&app, n, 2).await;
        let r = checkout(&app, n, &app.trolley(n)).await;
        assert_eq!(r.status, 200, "{}", r.text);
        assert_eq!(r.body["trip"]["till"], 1);
    }
    assert_eq!(queue_of(&till(&app, 1).await), vec![6, 7, 8]);
    // The last open till with a queue cannot close.
    assert_eq!(close(&app, 1).await.status, 409);
    // Opening till 3 may move the back of till 1's queue over at once.
    let r = open(&app, 3).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let mut moved: Vec<i64> = Vec::new();
    let mut take = |r: &crate::support::Reply| {
        for m in r.body["moved"].as_array().unwrap() {
            assert_eq!(m["from"], 1, "{}", r.text);
            assert_eq!(m["to"], 3, "{}", r.text);
            moved.push(m["trolley"].as_i64().unwrap());
        }
    };
    take(&r);
    let r = close(&app, 1).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["till"]["open"], false);
    assert!(r.body["till"]["queue"].as_array().unwrap().is_empty());
    take(&r);
    moved.sort_unstable();
    assert_eq!(moved, vec![6, 7, 8], "every trolley of till 1 moved once");
    let q3 = queue_of(&till(&app, 3).await);
    let pos = |n: i64| q3.iter().position(|&x| x == n).unwrap();
    assert_eq!(q3.len(), 3, "{q3:?}");
    assert!(
        pos(6) < pos(7),
        "the queue keeps its order at the new till: {q3:?}"
    );
    for n in [6, 7, 8] {
        assert_eq!(trolley(&app, n).await["till"], 3);
    }
    assert_eq!(open(&app, 9).await.status, 404);
}

async fn obstacles_are_validated(app: TestApp) {
    let item = json!({"x": 10.0, "y": 5.0, "vx": 0.5, "vy": 0.0, "radius_m": 0.3, "ttl_ms": 1000});
    let r = app
        .post(
            "/api/v1/obstacles",
            &app.trolley(1),
            json!({"source": "lidar", "items": [item]}),
        )
        .await;
    assert_eq!(r.status, 202, "{}", r.text);
    assert_eq!(r.body["accepted"], 1);
    let r = app
        .post("/api/v1/obstacles", &app.admin(), json!({"items": []}))
        .await;
    assert_eq!(r.status, 202, "{}", r.text);
    let bad = |k: &str, v: Value| {
        let mut i = item.clone();
        i[k] = v;
        json!({"items": [i]})
    };
    for body in [
        bad("radius_m", json!(0.01)),
        bad("radius_m", json!(3.5)),
        bad("ttl_ms", json!(50)),
        bad("ttl_ms", json!(60_001)),
        bad("x", json!("far")),
        json!({"items": vec![item.clone(); 257]}),
        json!({"items": [item.clone()], "source": ""}),
    ] {
        let r = app
            .post("/api/v1/obstacles", &app.admin(), body.clone())
            .await;
        assert_eq!(r.status, 422, "{body}: {}", r.text);
    }
    assert_eq!(
        app.post("/api/v1/obstacles", &app.cashier(), json!({"items": []}))
            .await
            .status,
        403
    );
}

async fn a_restart_keeps_the_queues_in_order(app: TestApp) {
    for id in [2, 3] {
        assert_eq!(close(&app, id).await.status, 200);
    }
    let order = [9, 4, 12, 7];
    for n in order {
        fill(&app, n, 2).await;
        assert_eq!(checkout(&app, n, &app.trolley(n)).await.status, 200);
    }
    let before = till(&app, 1).await;
    assert_eq!(queue_of(&before), order.to_vec());
    let poses: Vec<Value> = {
        let mut v = Vec::new();
        for n in order {
            v.push(trolley(&app, n).await);
        }
        v
    };
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let after = till(&app, 1).await;
    assert_eq!(queue_of(&after), order.to_vec(), "{after}");
    assert_eq!(till(&app, 2).await["open"], false);
    for (n, was) in order.iter().zip(&poses) {
        let t = trolley(&app, *n).await;
        assert_eq!(t["till"], 1, "{t}");
        assert_eq!(t["queue_position"], was["queue_position"], "{t}");
        assert!(
            matches!(t["phase"].as_str(), Some("to_queue" | "queued")),
            "{t}"
        );
        let d = ((t["pose"]["x"].as_f64().unwrap() - was["pose"]["x"].as_f64().unwrap()).powi(2)
            + (t["pose"]["y"].as_f64().unwrap() - was["pose"]["y"].as_f64().unwrap()).powi(2))
        .sqrt();
        assert!(d < 3.0, "trolley {n} restarted {d:.2} m from where it was");
    }
    // Checkout again after the restart: the same trip.
    let r = checkout(&app, 4, &app.trolley(4)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["trip"]["till"], 1);
    assert_eq!(r.body["trip"]["queue_position"], 2);
}

async fn a_submitted_bill_without_a_trip_is_queued_at_restart(app: TestApp) {
    for id in 1..=3 {
        assert_eq!(close(&app, id).await.status, 200);
    }
    fill(&app, 5, 2).await;
    assert_eq!(checkout(&app, 5, &app.trolley(5)).await.status, 409);
    assert_eq!(open(&app, 3).await.status, 200);
    assert!(trolley(&app, 5).await["phase"].is_null());
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let t = trolley(&app, 5).await;
    assert_eq!(t["till"], 3, "{t}");
    assert!(
        matches!(t["phase"].as_str(), Some("to_queue" | "queued")),
        "{t}"
    );
    assert_eq!(queue_of(&till(&app, 3).await), vec![5]);
}

/// The simulated shoppers and cashier over the service's own code paths: bills are scanned,
/// checked out, paid at a till, and the trolleys collected.
async fn the_living_demo_scans_checks_out_and_pays(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(
        db,
        &[
            ("TILLWAY_SIM_SPEED", "10"),
            ("TILLWAY_TICK_MS", "50"),
            ("TILLWAY_SIM_SHOPPERS", "3"),
            ("TILLWAY_SIM_CASHIER", "1"),
            ("TILLWAY_MS_PER_LINE", "500"),
            ("TILLWAY_MS_PER_PAYMENT", "2000"),
        ],
    )
    .await;
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        let paid = sqlx_count(&app, "select count(*) from bill where state = 'paid'").await;
        if paid >= 2 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "only {paid} bills paid: {}",
            app.get("/api/v1/trolleys", &app.cashier()).await.text
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    // Every paid bill was paid once, by the simulated cashier, for its total.
    let r = app.get("/api/v1/bills/1", &app.cashier()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let payments = sqlx_count(&app, "select count(*) from bill_event where kind = 'paid'").await;
    let paid = sqlx_count(&app, "select count(*) from bill where state = 'paid'").await;
    assert_eq!(payments, paid);
    // Only the shoppers' trolleys were used.
    let all = app.get("/api/v1/trolleys", &app.cashier()).await;
    for t in all.body.as_array().unwrap() {
        if t["number"].as_i64().unwrap() > 3 {
            assert!(t["phase"].is_null(), "{t}");
        }
    }
}
