//! Issue 13, changing one's mind and leaving: `POST /api/v1/trolleys/{n}/checkout/cancel` (the
//! bill opens again, the trolley leaves its queue and drives back to where checkout was
//! pressed) with its roles, repeats and refusals; the `abandoned` alert and `POST
//! /api/v1/trolleys/{n}/return`, on both databases.

use std::time::Duration;

use serde_json::{Value, json};
use tokio::time::Instant;

use crate::live::{trolley, until_phase};
use crate::socket::dashboard;
use crate::support::demo::bananas;
use crate::support::{Engine, Reply, TestApp, checkout, fill, scan_ok};

/// Fast simulated time for server-driven trolleys: a trip across the store takes seconds.
const FAST: &[(&str, &str)] = &[("TILLWAY_SIM_SPEED", "10"), ("TILLWAY_TICK_MS", "50")];
/// A trolley crossing the store on a busy 2-core machine: generous, never a timing assert.
const WAIT: Duration = Duration::from_secs(120);

async fn cancel(app: &TestApp, n: i64, token: &str) -> Reply {
    app.call(
        "POST",
        &format!("/api/v1/trolleys/{n}/checkout/cancel"),
        Some(token),
        None,
    )
    .await
}

fn detail(r: &Reply) -> &str {
    r.body["detail"].as_str().unwrap_or_default()
}

/// Issue 13: the cancel's roles (its scanner or trolley, a cashier, an admin; not another
/// trolley's devices), what it does to the bill, its repeat and its refusals.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_checkout_cancel_roles_repeats_and_refusals_sqlite() {
    let app = TestApp::spawn_with(Engine::Sqlite, FAST).await;
    checkout_cancel_roles_repeats_and_refusals(app.expect("sqlite always runs")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_checkout_cancel_roles_repeats_and_refusals_postgres() {
    if let Some(app) = TestApp::spawn_with(Engine::Postgres, FAST).await {
        checkout_cancel_roles_repeats_and_refusals(app).await;
    }
}

async fn checkout_cancel_roles_repeats_and_refusals(app: TestApp) {
    // A free trolley with nothing checked out has nothing to cancel.
    let r = cancel(&app, 5, &app.cashier()).await;
    assert_eq!(r.status, 409, "{}", r.text);
    assert_eq!(r.content_type, "application/problem+json");
    assert!(detail(&r).contains("nothing to cancel"), "{}", r.text);
    // Every till closed: a checkout is refused and its bill stays submitted; cancelling opens it.
    for t in [1, 2, 3] {
        let r = app
            .call(
                "POST",
                &format!("/api/v1/tills/{t}/close"),
                Some(&app.cashier()),
                None,
            )
            .await;
        assert_eq!(r.status, 200, "{}", r.text);
    }
    fill(&app, 6).await;
    assert_eq!(checkout(&app, 6, &app.scanner(6)).await.status, 409);
    let r = cancel(&app, 6, &app.scanner(6)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(
        (
            r.body["already_cancelled"].clone(),
            r.body["bill"]["state"].clone()
        ),
        (json!(false), json!("open")),
        "{}",
        r.text
    );
    // One till: trolley 1 goes to it, 2 and 3 queue behind.
    let r = app
        .call("POST", "/api/v1/tills/1/open", Some(&app.cashier()), None)
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    for n in [1, 2, 3] {
        fill(&app, n).await;
        let r = checkout(&app, n, &app.scanner(n)).await;
        assert_eq!(r.status, 200, "{}", r.text);
    }
    // Another trolley's scanner or trolley may not; an unknown trolley is 404.
    for token in [app.scanner(4), app.trolley(4)] {
        let r = cancel(&app, 2, &token).await;
        assert_eq!(r.status, 403, "{}", r.text);
    }
    assert_eq!(cancel(&app, 99, &app.cashier()).await.status, 404);
    let before = trolley(&app, 2).await;
    assert!(
        matches!(before["phase"].as_str(), Some("to_queue" | "queued")),
        "{before}"
    );
    // Its own scanner cancels: the bill is open again and the trolley shopping, out of the
    // queue.
    let r = cancel(&app, 2, &app.scanner(2)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["trolley"], 2);
    assert_eq!(r.body["phase"], "shopping", "{}", r.text);
    assert_eq!(r.body["already_cancelled"], false);
    assert_eq!(r.body["bill"]["state"], "open");
    let t = trolley(&app, 2).await;
    assert_eq!(
        (t["phase"].clone(), t["till"].clone()),
        (json!("shopping"), Value::Null),
        "{t}"
    );
    let till = app.get("/api/v1/tills/1", &app.cashier()).await;
    assert!(
        !till.body["queue"].as_array().unwrap().contains(&json!(2)),
        "{}",
        till.text
    );
    // Scans are accepted again; the log shows the cancel between the checkout and the scan.
    let (_, code) = crate::support::demo::bananas();
    let r = app
        .post(
            "/api/v1/trolleys/2/bill/scans",
            &app.scanner(2),
            json!({"scan_id": "after-cancel", "code": code}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    let log = app.get("/api/v1/trolleys/2/bill/log", &app.cashier()).await;
    let kinds: Vec<&str> = log.body["entries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["type"].as_str().unwrap())
        .collect();
    assert_eq!(
        kinds,
        ["scan", "submit", "cancel_checkout", "scan"],
        "{}",
        log.text
    );
    // A repeat, by its trolley's own token or a cashier, changes nothing.
    for token in [app.trolley(2), app.cashier()] {
        let r = cancel(&app, 2, &token).await;
        assert_eq!(r.status, 200, "{}", r.text);
        assert_eq!(r.body["already_cancelled"], true, "{}", r.text);
        assert_eq!(r.body["bill"]["item_count"], 2);
    }
    // An admin cancels trolley 3 (on its way or queued behind 1).
    let r = cancel(&app, 3, &app.admin()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["already_cancelled"], false);
    // Trolley 1 at its till: too late.
    until_phase(&app, 1, &["at_till"], WAIT).await;
    let r = cancel(&app, 1, &app.cashier()).await;
    assert_eq!(r.status, 409, "{}", r.text);
    assert!(
        detail(&r).contains("trolley 1 is at_till")
            && detail(&r)
                .contains("only while the trolley drives to its till queue or waits in it"),
        "{}",
        r.text
    );
    let bill = app.get("/api/v1/trolleys/1/bill", &app.cashier()).await;
    assert!(
        matches!(bill.body["state"].as_str(), Some("submitted" | "at_till")),
        "a refused cancel opens nothing: {}",
        bill.text
    );
    // Trolley 2 checks out again from where it is and queues; its own `cancel` button (the
    // trolley socket) cancels that as the route does, and a press too late is an `error`.
    let r = checkout(&app, 2, &app.scanner(2)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["state"], "submitted");
    until_phase(&app, 2, &["to_queue", "queued"], WAIT).await;
    let mut ws = crate::socket::Ws::connect(&app, "/api/v1/trolleys/2/ws", Some(&app.trolley(2)))
        .await
        .expect("the trolley socket");
    ws.send(json!({"type": "button", "button": "cancel"})).await;
    ws.until("phase shopping", WAIT, |m| {
        m["type"] == "phase" && m["phase"] == "shopping"
    })
    .await;
    let bill = app.get("/api/v1/trolleys/2/bill", &app.cashier()).await;
    assert_eq!(bill.body["state"], "open", "{}", bill.text);
    let mut one = crate::socket::Ws::connect(&app, "/api/v1/trolleys/1/ws", Some(&app.trolley(1)))
        .await
        .expect("the trolley socket");
    one.send(json!({"type": "button", "button": "cancel"}))
        .await;
    let e = one.until("an error", WAIT, |m| m["type"] == "error").await;
    assert!(
        e["detail"]
            .as_str()
            .unwrap()
            .contains("trolley 1 is at_till"),
        "{e}"
    );
}

// ---------------------------------------------------------------------------------------------

const ABANDONED_MS: u64 = 1_500;
const ABANDONED_SETTINGS: &[(&str, &str)] = &[
    ("TILLWAY_SIM_SPEED", "10"),
    ("TILLWAY_TICK_MS", "50"),
    ("TILLWAY_ABANDONED_MS", "1500"),
];

async fn return_trolley(app: &TestApp, n: i64, token: &str) -> Reply {
    app.call(
        "POST",
        &format!("/api/v1/trolleys/{n}/return"),
        Some(token),
        None,
    )
    .await
}

fn abandoned_of(snap: &Value, n: i64) -> Option<&Value> {
    snap["alerts"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["trolley"] == n && a["kind"] == "abandoned")
}

/// Issue 13: a trolley whose open bill has had no scan for `TILLWAY_ABANDONED_MS` raises one
/// `abandoned` alert (a scan ends it and starts the clock again); a cashier returns it: its bill
/// is closed as abandoned (kept, never paid, no receipt), it drives back to the bay and parks,
/// the alert ends; a repeat changes nothing, a trolley mid-checkout is 409, and a restart keeps
/// it all.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_an_abandoned_trolley_is_returned_to_the_bay_sqlite() {
    let app = TestApp::spawn_with(Engine::Sqlite, ABANDONED_SETTINGS).await;
    an_abandoned_trolley_is_returned_to_the_bay(app.expect("sqlite always runs")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_an_abandoned_trolley_is_returned_to_the_bay_postgres() {
    if let Some(app) = TestApp::spawn_with(Engine::Postgres, ABANDONED_SETTINGS).await {
        an_abandoned_trolley_is_returned_to_the_bay(app).await;
    }
}

async fn an_abandoned_trolley_is_returned_to_the_bay(app: TestApp) {
    let n: i64 = 4;
    let (mut ws, snap) = dashboard(&app).await;
    assert_eq!(snap["alerts"], json!([]));
    scan_ok(&app, n, "a-1", &bananas().1, None).await;
    let scanned = Instant::now();
    let alert = ws
        .until("an abandoned alert", WAIT, |m| m["type"] == "alert")
        .await;
    assert_eq!(
        alert,
        json!({"type": "alert", "trolley": n, "kind": "abandoned"})
    );
    let quiet = scanned.elapsed();
    assert!(
        quiet >= Duration::from_millis(ABANDONED_MS - 200),
        "abandoned after {quiet:?}, the limit is {ABANDONED_MS} ms"
    );
    let (_b, later) = dashboard(&app).await;
    assert!(abandoned_of(&later, n).is_some(), "{}", later["alerts"]);
    // A scan ends it; the quiet that follows raises it again.
    scan_ok(&app, n, "a-2", &bananas().1, None).await;
    let (_c, after_scan) = dashboard(&app).await;
    assert!(
        abandoned_of(&after_scan, n).is_none(),
        "{}",
        after_scan["alerts"]
    );
    ws.until("abandoned again", WAIT, |m| {
        m["type"] == "alert" && m["trolley"] == n && m["kind"] == "abandoned"
    })
    .await;
    // Staff only; a trolley mid-checkout cannot be returned.
    assert_eq!(return_trolley(&app, n, &app.scanner(n)).await.status, 403);
    fill(&app, 5).await;
    assert_eq!(checkout(&app, 5, &app.scanner(5)).await.status, 200);
    let r = return_trolley(&app, 5, &app.cashier()).await;
    assert_eq!(r.status, 409, "{}", r.text);
    assert!(
        detail(&r).contains("trolley 5 is to_queue")
            && detail(&r).contains("must be cancelled or paid first"),
        "{}",
        r.text
    );
    // The cashier returns trolley 4.
    let bill_id = app
        .get(&format!("/api/v1/trolleys/{n}/bill"), &app.cashier())
        .await
        .body["id"]
        .as_i64()
        .expect("a bill");
    let r = return_trolley(&app, n, &app.cashier()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["abandoned_bill"], bill_id);
    assert_eq!(r.body["already_returned"], false);
    // (A free trolley stands in the bay: it may be back on a spot by the time of the answer.)
    assert!(
        matches!(
            r.body["phase"].as_str(),
            Some("returning" | "released" | "parked")
        ),
        "{}",
        r.text
    );
    // The bill is kept, abandoned, never paid; the trolley's next bill is a new, empty one.
    let closed = app
        .get(&format!("/api/v1/bills/{bill_id}"), &app.cashier())
        .await;
    assert_eq!(closed.status, 200, "{}", closed.text);
    assert_eq!(closed.body["state"], "abandoned");
    assert_eq!(closed.body["item_count"], 2);
    assert!(closed.body.get("payment").is_none(), "{}", closed.text);
    let receipt = app
        .get(&format!("/api/v1/bills/{bill_id}/receipt"), &app.cashier())
        .await;
    assert_eq!(receipt.status, 409, "{}", receipt.text);
    let current = app
        .get(&format!("/api/v1/trolleys/{n}/bill"), &app.cashier())
        .await;
    assert_eq!(
        (current.body["id"].clone(), current.body["state"].clone()),
        (Value::Null, json!("open"))
    );
    ws.until("the abandoned bill's event", WAIT, |m| {
        m["type"] == "bill" && m["trolley"] == n && m["state"] == "abandoned"
    })
    .await;
    let (_d, snap) = dashboard(&app).await;
    assert!(abandoned_of(&snap, n).is_none(), "{}", snap["alerts"]);
    // Back to the bay, as after a collect; a repeat changes nothing.
    until_phase(&app, n, &["parked"], WAIT).await;
    let r = return_trolley(&app, n, &app.admin()).await;
    assert_eq!(
        r.body,
        json!({"trolley": n, "phase": "parked", "abandoned_bill": null, "already_returned": true})
    );
    // No clock for a trolley without an open bill: no alert after twice the limit.
    let (mut quiet_ws, _) = dashboard(&app).await;
    let end = Instant::now() + Duration::from_millis(2 * ABANDONED_MS);
    while Instant::now() < end {
        let left = end.saturating_duration_since(Instant::now());
        if let Ok(m) = tokio::time::timeout(left, quiet_ws.next()).await {
            assert!(
                !(m["type"] == "alert" && m["trolley"] == n),
                "an alert for a returned trolley: {m}"
            );
        }
    }
    drop((ws, quiet_ws));
    let db = app.stop().await;

    // A restart: still parked, the bill still abandoned and not anyone's current bill.
    let app = TestApp::start_on(db, ABANDONED_SETTINGS).await;
    assert_eq!(trolley(&app, n).await["phase"], "parked");
    let closed = app
        .get(&format!("/api/v1/bills/{bill_id}"), &app.cashier())
        .await;
    assert_eq!(closed.body["state"], "abandoned");
    let current = app
        .get(&format!("/api/v1/trolleys/{n}/bill"), &app.cashier())
        .await;
    assert_eq!(current.body["id"], Value::Null, "{}", current.text);
    let r = return_trolley(&app, n, &app.cashier()).await;
    assert_eq!(r.body["already_returned"], true, "{}", r.text);
}

// ---------------------------------------------------------------------------------------------

/// Appends `event` to trolley `n`'s current bill and sets its state, as a bill writer that
/// committed it just before the server died would have left the database.
async fn append_bill_event(url: &str, n: i64, kind: &str, event: &str, state: &str) {
    use sqlx::Connection;
    sqlx::any::install_default_drivers();
    let mut c = sqlx::AnyConnection::connect(url).await.unwrap();
    let (id, seq): (i64, i64) = sqlx::query_as(
        "select b.id, (select count(*) from bill_event e where e.bill_id = b.id) from bill b \
         where b.trolley = $1 and b.state not in ('paid', 'abandoned') order by b.id desc limit 1",
    )
    .bind(n)
    .fetch_one(&mut c)
    .await
    .unwrap();
    sqlx::query(
        "insert into bill_event (bill_id, seq, kind, scan_id, payment_id, event, created_ms) \
         values ($1, $2, $3, null, null, $4, $5)",
    )
    .bind(id)
    .bind(seq)
    .bind(kind.to_owned())
    .bind(event.to_owned())
    .bind(1_i64)
    .execute(&mut c)
    .await
    .unwrap();
    sqlx::query("update bill set state = $2 where id = $1")
        .bind(id)
        .bind(state.to_owned())
        .execute(&mut c)
        .await
        .unwrap();
    let _ = c.close().await;
}

/// Issue 13: a cancel or a return cut off by a crash after its bill was written, before its
/// trip was: the restart finishes it (the queued trolley with an open bill leaves its queue,
/// the trolley with an abandoned bill goes back to the bay).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_a_restart_finishes_a_cut_off_cancel_and_return_sqlite() {
    let app = TestApp::spawn_with(Engine::Sqlite, FAST).await;
    a_restart_finishes_a_cut_off_cancel_and_return(app.expect("sqlite always runs")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_a_restart_finishes_a_cut_off_cancel_and_return_postgres() {
    if let Some(app) = TestApp::spawn_with(Engine::Postgres, FAST).await {
        a_restart_finishes_a_cut_off_cancel_and_return(app).await;
    }
}

async fn a_restart_finishes_a_cut_off_cancel_and_return(app: TestApp) {
    for t in [2, 3] {
        let r = app
            .call(
                "POST",
                &format!("/api/v1/tills/{t}/close"),
                Some(&app.cashier()),
                None,
            )
            .await;
        assert_eq!(r.status, 200, "{}", r.text);
    }
    for n in [1, 2] {
        fill(&app, n).await;
        assert_eq!(checkout(&app, n, &app.scanner(n)).await.status, 200);
    }
    fill(&app, 5).await;
    until_phase(&app, 2, &["queued"], WAIT).await;
    let db = app.stop().await;
    append_bill_event(
        &db.url,
        2,
        "cancel_checkout",
        r#"{"type":"cancel_checkout"}"#,
        "open",
    )
    .await;
    append_bill_event(&db.url, 5, "abandon", r#"{"type":"abandon"}"#, "abandoned").await;

    let app = TestApp::start_on(db, FAST).await;
    let t = trolley(&app, 2).await;
    assert_eq!(t["phase"], "shopping", "{t}");
    let till = app.get("/api/v1/tills/1", &app.cashier()).await;
    assert!(
        !till.body["queue"].as_array().unwrap().contains(&json!(2)),
        "{}",
        till.text
    );
    let bill = app.get("/api/v1/trolleys/2/bill", &app.scanner(2)).await;
    assert_eq!(bill.body["state"], "open", "{}", bill.text);
    let t = until_phase(&app, 5, &["returning", "parked"], WAIT).await;
    assert!(t["phase"].is_string(), "{t}");
    let bill = app.get("/api/v1/trolleys/5/bill", &app.scanner(5)).await;
    assert_eq!(bill.body["id"], Value::Null, "{}", bill.text);
    // And the cut-off cancel, pressed again, is the repeat it now is.
    let r = cancel(&app, 2, &app.scanner(2)).await;
    assert_eq!(r.body["already_cancelled"], true, "{}", r.text);
}
