//! Running bills: scans, retries, voids, checkout, bad input, restarts, concurrency.

use serde_json::{Value, json};

use crate::support::demo::{bananas, unit_products};
use crate::support::{TestApp, on_both, scan};

on_both!(
    scans_add_lines_and_totals,
    a_retried_scan_adds_nothing,
    voids_take_one_off,
    checkout_freezes_the_bill,
    bad_scans_are_4xx_and_write_nothing,
    a_restart_loses_nothing,
    concurrent_scanners_lose_nothing,
    issue_6_whole_number_floats_are_integers,
);

fn sum_lines(bill: &Value) -> i64 {
    bill["lines"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["line_total_minor"].as_i64().unwrap())
        .sum()
}

async fn scans_add_lines_and_totals(app: TestApp) {
    let units = unit_products();
    let (a, b) = (&units[0], &units[1]);
    let r = scan(&app, 1, "s1", a.gtin.short_form(), Some(2)).await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["line"]["quantity"], 2);
    let a_price = a.pricing.minor().get();
    assert_eq!(r.body["total_minor"], 2 * a_price);
    let r = scan(&app, 1, "s2", a.gtin.as_str(), None).await;
    assert_eq!(r.status, 201);
    assert_eq!(
        r.body["line"]["quantity"], 3,
        "same product merges into one line"
    );
    let r = scan(&app, 1, "s3", b.gtin.short_form(), None).await;
    assert_eq!(r.status, 201);
    let (banana, label) = bananas();
    let r = scan(&app, 1, "s4", &label, None).await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["line"]["weight_g"], 1180);
    let per_kg = banana.pricing.minor().get();
    let want = (1180 * per_kg + 500) / 1000;
    assert_eq!(r.body["line"]["line_total_minor"], want);
    let r = app.get("/api/v1/trolleys/1/bill", &app.scanner(1)).await;
    assert_eq!(r.status, 200);
    let bill = &r.body;
    assert_eq!(bill["state"], "open");
    assert_eq!(bill["currency"], "EUR");
    assert_eq!(bill["trolley"], 1);
    assert_eq!(bill["lines"].as_array().unwrap().len(), 3);
    assert_eq!(bill["total_minor"].as_i64().unwrap(), sum_lines(bill));
    let vat_gross: i64 = bill["vat"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["gross_minor"].as_i64().unwrap())
        .sum();
    assert_eq!(vat_gross, sum_lines(bill));
    assert_eq!(bill["item_count"], 5);
    // Another trolley's bill is untouched.
    let r = app.get("/api/v1/trolleys/2/bill", &app.scanner(2)).await;
    assert_eq!(r.body["lines"].as_array().unwrap().len(), 0);
    assert!(r.body["id"].is_null());
}

async fn a_retried_scan_adds_nothing(app: TestApp) {
    let units = unit_products();
    let code = units[3].gtin.short_form().to_owned();
    let mut events = app.state.events.subscribe();
    let first = scan(&app, 5, "retry-1", &code, None).await;
    assert_eq!(first.status, 201);
    let ev = tokio::time::timeout(std::time::Duration::from_secs(5), events.recv())
        .await
        .expect("an event")
        .unwrap();
    let tillway::runtime::events::Event::Bill {
        trolley,
        item_count,
        ..
    } = ev;
    assert_eq!(
        (trolley, item_count),
        (5, 1),
        "the committed change was published"
    );
    let _ = scan(&app, 5, "retry-2", &code, None).await;
    let again = scan(&app, 5, "retry-1", &code, None).await;
    assert_eq!(again.status, 201);
    assert_eq!(again.body, first.body, "the same answer as the first time");
    let bill = app.get("/api/v1/trolleys/5/bill", &app.scanner(5)).await;
    assert_eq!(bill.body["item_count"], 2);
    let other = scan(&app, 5, "retry-1", units[4].gtin.short_form(), None).await;
    assert_eq!(other.status, 409, "{}", other.text);
}

async fn voids_take_one_off(app: TestApp) {
    let units = unit_products();
    let code = units[5].gtin.short_form().to_owned();
    let path = "/api/v1/trolleys/6/bill/voids";
    let s = app.scanner(6);
    let r = app
        .post(path, &s, json!({"scan_id": "v0", "code": code}))
        .await;
    assert_eq!(r.status, 409, "nothing to void: {}", r.text);
    assert_eq!(scan(&app, 6, "a", &code, Some(2)).await.status, 201);
    let r = app
        .post(path, &s, json!({"scan_id": "v1", "code": code}))
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["line"]["quantity"], 1);
    let again = app
        .post(path, &s, json!({"scan_id": "v1", "code": code}))
        .await;
    assert_eq!(again.body, r.body);
    let r = app
        .post(path, &s, json!({"scan_id": "v2", "code": code}))
        .await;
    assert_eq!(r.status, 201);
    assert!(r.body["line"].is_null());
    assert_eq!(r.body["total_minor"], 0);
    let r = app
        .post(path, &s, json!({"scan_id": "v3", "code": code}))
        .await;
    assert_eq!(r.status, 409);
}

async fn checkout_freezes_the_bill(app: TestApp) {
    let units = unit_products();
    let code = units[6].gtin.short_form().to_owned();
    let t = app.trolley(7);
    let r = app.post("/api/v1/trolleys/7/checkout", &t, json!({})).await;
    assert_eq!(r.status, 409, "an empty bill: {}", r.text);
    assert_eq!(scan(&app, 7, "c1", &code, None).await.status, 201);
    let r = app.post("/api/v1/trolleys/7/checkout", &t, json!({})).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["state"], "submitted");
    let till = r.body["trip"]["till"]
        .as_u64()
        .expect("checkout names a till");
    assert!(
        (1..=3).contains(&till),
        "one of the demo's three tills: {}",
        r.text
    );
    assert!(r.body["trip"]["estimated_wait_ms"].is_u64(), "{}", r.text);
    let r = scan(&app, 7, "c2", &code, None).await;
    assert_eq!(r.status, 409);
    let r = app
        .post(
            "/api/v1/trolleys/7/bill/voids",
            &app.scanner(7),
            json!({"scan_id": "c3", "code": code}),
        )
        .await;
    assert_eq!(r.status, 409);
    let r = app
        .post("/api/v1/trolleys/7/checkout", &app.scanner(7), json!({}))
        .await;
    assert_eq!(r.status, 200, "pressing again answers the same bill");
    assert_eq!(r.body["state"], "submitted");
    assert_eq!(
        r.body["trip"]["till"], till,
        "and the same till: {}",
        r.text
    );
    // The retry of an accepted scan still gets its answer.
    let r = scan(&app, 7, "c1", &code, None).await;
    assert_eq!(r.status, 201);
}

async fn bad_scans_are_4xx_and_write_nothing(app: TestApp) {
    let path = "/api/v1/trolleys/8/bill/scans";
    let s = app.scanner(8);
    let long = "9".repeat(100);
    let good = unit_products()[0].gtin.short_form().to_owned();
    let cases: Vec<(Value, u16)> = vec![
        (json!({"scan_id": "b1", "code": "5901234123457"}), 404),
        (json!({"scan_id": "b2", "code": "4006381333932"}), 422),
        (json!({"scan_id": "b3", "code": "abc"}), 422),
        (json!({"scan_id": "b4", "code": long}), 422),
        (json!({"scan_id": "", "code": "4006381333931"}), 422),
        (json!({"scan_id": "b5"}), 422),
        (json!({"scan_id": "b6", "code": 4006381333931u64}), 422),
        (json!({"scan_id": "b7", "code": good, "extra": 1}), 422),
        (json!({"scan_id": "b8", "code": good, "quantity": -1}), 422),
        (json!({"scan_id": "b9", "code": good, "quantity": 0}), 422),
        (
            json!({"scan_id": "b10", "code": good, "quantity": 100}),
            422,
        ),
        (
            json!({"scan_id": "b11", "code": good, "quantity": 1.5}),
            422,
        ),
        (json!("just a string"), 422),
    ];
    for (body, want) in cases {
        let r = app.post(path, &s, body.clone()).await;
        assert_eq!(r.status, want, "{body} → {}", r.text);
        assert!(r.body["detail"].as_str().is_some_and(|d| !d.is_empty()));
    }
    let r = app
        .call_raw(
            "POST",
            path,
            Some(&s),
            "application/json",
            b"{\"scan_id\": \"x\", ".to_vec(),
        )
        .await;
    assert_eq!(r.status, 400);
    let r = app
        .call_raw(
            "POST",
            path,
            Some(&s),
            "application/json",
            vec![b'['; 70 * 1024],
        )
        .await;
    assert_eq!(r.status, 413);
    let r = app
        .call_raw(
            "POST",
            path,
            Some(&s),
            "application/json",
            vec![b'['; 20 * 1024],
        )
        .await;
    assert!(
        r.status == 400 || r.status == 422,
        "deep nesting: {}",
        r.text
    );
    let admin = app.admin();
    let r = app
        .post(
            "/api/v1/trolleys/999/bill/scans",
            &admin,
            json!({"scan_id": "z", "code": "4006381333931"}),
        )
        .await;
    assert_eq!(r.status, 404);
    let r = app.get("/api/v1/trolleys/abc/bill", &admin).await;
    assert_eq!(r.status, 400);
    let r = app.get("/api/v1/trolleys/8/bill", &s).await;
    assert_eq!(r.body["item_count"], 0, "nothing was half-written");
    assert!(r.body["id"].is_null());
}

async fn a_restart_loses_nothing(app: TestApp) {
    let units = unit_products();
    for (i, p) in units.iter().take(5).enumerate() {
        let r = scan(
            &app,
            9,
            &format!("r{i}"),
            p.gtin.short_form(),
            Some(1 + i as u32),
        )
        .await;
        assert_eq!(r.status, 201);
    }
    let first = scan(&app, 9, "r0", units[0].gtin.short_form(), Some(1)).await;
    let before = app
        .get("/api/v1/trolleys/9/bill", &app.scanner(9))
        .await
        .body;
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let after = app
        .get("/api/v1/trolleys/9/bill", &app.scanner(9))
        .await
        .body;
    assert_eq!(after, before);
    let again = scan(&app, 9, "r0", units[0].gtin.short_form(), Some(1)).await;
    assert_eq!(
        again.body, first.body,
        "a retry after the restart gets its first answer"
    );
    let r = scan(&app, 9, "r9", units[9].gtin.short_form(), None).await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["item_count"], 16);
    let r = app
        .post("/api/v1/trolleys/9/checkout", &app.trolley(9), json!({}))
        .await;
    assert_eq!(r.status, 200);
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let r = app.get("/api/v1/trolleys/9/bill", &app.scanner(9)).await;
    assert_eq!(
        r.body["state"], "submitted",
        "the checkout survived the restart"
    );
    assert_eq!(r.body["item_count"], 16);
    let r = scan(&app, 9, "r10", units[9].gtin.short_form(), None).await;
    assert_eq!(r.status, 409);
}

async fn concurrent_scanners_lose_nothing(app: TestApp) {
    let units = unit_products();
    let app = std::sync::Arc::new(app);
    let mut tasks = Vec::new();
    for worker in 0..64u32 {
        let app = app.clone();
        let units = units.clone();
        tasks.push(tokio::spawn(async move {
            let n = i64::from(worker % 20 + 1);
            for k in 0..10u32 {
                let code = units[(worker * 10 + k) as usize % units.len()]
                    .gtin
                    .short_form()
                    .to_owned();
                let id = format!("w{worker}-{k}");
                let r = scan(&app, n, &id, &code, None).await;
                assert_eq!(r.status, 201, "{}", r.text);
                if k % 3 == 0 {
                    let again = scan(&app, n, &id, &code, None).await;
                    assert_eq!(again.body, r.body);
                }
            }
        }));
    }
    for t in tasks {
        t.await.unwrap();
    }
    let mut items = 0;
    for n in 1..=20 {
        let r = app
            .get(&format!("/api/v1/trolleys/{n}/bill"), &app.scanner(n))
            .await;
        assert_eq!(r.body["total_minor"].as_i64().unwrap(), sum_lines(&r.body));
        items += r.body["item_count"].as_i64().unwrap();
    }
    assert_eq!(items, 640, "every acknowledged scan exactly once");
    let m = app.call("GET", "/metrics", None, None).await.text;
    assert!(m.contains("tillway_scans_total 640"), "{m}");
}

/// A commit that fails answers 503, leaves the bill as the database has it, and a retry of the
/// same `scan_id` later succeeds exactly once. (SQLite: a trigger makes the insert fail.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_commit_is_503_and_changes_nothing() {
    use sqlx::{Connection, Executor};
    let app = TestApp::spawn(crate::support::Engine::Sqlite)
        .await
        .unwrap();
    let units = unit_products();
    let code = units[0].gtin.short_form().to_owned();
    assert_eq!(scan(&app, 3, "ok-1", &code, None).await.status, 201);
    let mut conn = sqlx::AnyConnection::connect(&app.db.url).await.unwrap();
    conn.execute(
        "create trigger fail_boom before insert on bill_event when new.scan_id = 'boom' \
         begin select raise(abort, 'injected failure'); end",
    )
    .await
    .unwrap();
    let r = scan(&app, 3, "boom", &code, None).await;
    assert_eq!(r.status, 503, "{}", r.text);
    let bill = app.get("/api/v1/trolleys/3/bill", &app.scanner(3)).await;
    assert_eq!(
        bill.body["item_count"], 1,
        "memory did not run ahead of the log"
    );
    conn.execute("drop trigger fail_boom").await.unwrap();
    let _ = conn.close().await;
    let r = scan(&app, 3, "boom", &code, None).await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["item_count"], 2);
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let bill = app.get("/api/v1/trolleys/3/bill", &app.scanner(3)).await;
    assert_eq!(bill.body["item_count"], 2);
    let m = app.call("GET", "/metrics", None, None).await.text;
    assert!(
        m.contains("tillway_bill_commit_failures_total 0"),
        "a fresh process"
    );
}

/// Scans in flight while the server shuts down: every acknowledged one is in its bill after
/// the restart.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acknowledged_scans_survive_a_shutdown_mid_run() {
    let app = std::sync::Arc::new(
        TestApp::spawn(crate::support::Engine::Sqlite)
            .await
            .unwrap(),
    );
    let units = unit_products();
    let stop = app.stop_handle();
    let mut tasks = Vec::new();
    for worker in 0..16u32 {
        let app = app.clone();
        let code = units[worker as usize].gtin.short_form().to_owned();
        tasks.push(tokio::spawn(async move {
            let n = i64::from(worker % 20 + 1);
            let mut acked = 0u32;
            for k in 0..200u32 {
                let body = json!({"scan_id": format!("w{worker}-{k}"), "code": code});
                let sent = app
                    .http
                    .post(app.url(&format!("/api/v1/trolleys/{n}/bill/scans")))
                    .bearer_auth(app.scanner(n))
                    .json(&body)
                    .send()
                    .await;
                match sent {
                    Ok(res) if res.status() == 201 => acked += 1,
                    _ => break,
                }
            }
            (n, acked)
        }));
    }
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    stop.cancel();
    let mut acked_per_trolley = std::collections::HashMap::new();
    for t in tasks {
        let (n, acked) = t.await.unwrap();
        *acked_per_trolley.entry(n).or_insert(0i64) += i64::from(acked);
    }
    let app = std::sync::Arc::try_unwrap(app)
        .ok()
        .expect("all tasks done");
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    for (n, acked) in acked_per_trolley {
        let bill = app
            .get(&format!("/api/v1/trolleys/{n}/bill"), &app.scanner(n))
            .await;
        let items = bill.body["item_count"].as_i64().unwrap();
        assert!(
            items >= acked,
            "trolley {n}: {acked} acknowledged, {items} on the bill"
        );
    }
}

on_both!(a_paid_bill_makes_way_for_a_new_one);

/// The writer's generic events (for the till routes to come): at-till, a wrong amount, the
/// payment; the trolley's next scan opens a new bill, also after a restart.
async fn a_paid_bill_makes_way_for_a_new_one(app: TestApp) {
    use tillway::domain::bill::BillEvent;
    use tillway::domain::money::Minor;
    let units = unit_products();
    let code = units[2].gtin.short_form().to_owned();
    assert_eq!(scan(&app, 11, "p1", &code, Some(3)).await.status, 201);
    let r = app
        .post("/api/v1/trolleys/11/checkout", &app.trolley(11), json!({}))
        .await;
    let old_id = r.body["id"].as_i64().unwrap();
    let total = r.body["total_minor"].as_i64().unwrap();
    let bills = &app.state.bills;
    let mut events = app.state.events.subscribe();
    bills.event(11, BillEvent::AtTill).await.unwrap();
    let wrong = bills
        .event(
            11,
            BillEvent::Paid {
                payment_id: "pay-1".into(),
                amount_minor: Minor(total - 1),
                method: "card".into(),
                till: None,
                tendered_minor: None,
                actor: None,
            },
        )
        .await
        .map_err(tillway::http::error::ApiError::from);
    assert!(
        matches!(wrong, Err(tillway::http::error::ApiError::Conflict(_))),
        "{wrong:?}"
    );
    let (outcome, bill) = bills
        .event(
            11,
            BillEvent::Paid {
                payment_id: "pay-1".into(),
                amount_minor: Minor(total),
                method: "card".into(),
                till: None,
                tendered_minor: None,
                actor: None,
            },
        )
        .await
        .unwrap();
    assert_eq!(outcome.state.to_string(), "paid");
    assert_eq!(bill.id, Some(old_id));
    let mut states = Vec::new();
    while let Ok(Ok(ev)) =
        tokio::time::timeout(std::time::Duration::from_secs(5), events.recv()).await
    {
        let tillway::runtime::events::Event::Bill { state, .. } = ev;
        states.push(state.to_string());
        if states.last().map(String::as_str) == Some("paid") {
            break;
        }
    }
    assert_eq!(states, ["at_till", "paid"], "both changes were announced");
    let r = app.get("/api/v1/trolleys/11/bill", &app.scanner(11)).await;
    assert!(r.body["id"].is_null(), "a fresh bill: {}", r.text);
    assert_eq!(r.body["state"], "open");
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let r = app.get("/api/v1/trolleys/11/bill", &app.scanner(11)).await;
    assert!(
        r.body["id"].is_null(),
        "the paid bill is not reloaded: {}",
        r.text
    );
    let r = scan(&app, 11, "p1", &code, None).await;
    assert_eq!(
        r.status, 201,
        "a scan_id of the paid bill is new on the next one"
    );
    assert_eq!(r.body["item_count"], 1);
    let r = app.get("/api/v1/trolleys/11/bill", &app.scanner(11)).await;
    assert!(r.body["id"].as_i64().unwrap() > old_id);
}

/// Found by schemathesis: JSON Schema counts `2.0` as an integer, so api.yaml promises it.
async fn issue_6_whole_number_floats_are_integers(app: TestApp) {
    let units = unit_products();
    let body = json!({"scan_id": "f1", "code": units[0].gtin.short_form(), "quantity": 2.0});
    let r = app
        .post("/api/v1/trolleys/1/bill/scans", &app.scanner(1), body)
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["line"]["quantity"], 2);
    let body = json!({"scan_id": "f2", "code": units[0].gtin.short_form(), "quantity": 2.5});
    let r = app
        .post("/api/v1/trolleys/1/bill/scans", &app.scanner(1), body)
        .await;
    assert_eq!(r.status, 422, "a fraction is still no quantity: {}", r.text);
}
