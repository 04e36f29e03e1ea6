//! Issue 13, changing one's mind and leaving: `POST /api/v1/trolleys/{n}/checkout/cancel` (the
//! bill opens again, the trolley leaves its queue and drives back to where checkout was
//! pressed) with its roles, repeats and refusals.

use std::time::Duration;

use serde_json::{Value, json};
use tokio::time::{Instant, sleep};

use crate::live::trolley;
use crate::support::{Engine, Reply, TestApp, fill};

/// Fast simulated time for server-driven trolleys: a trip across the store takes seconds.
const FAST: &[(&str, &str)] = &[("TILLWAY_SIM_SPEED", "10"), ("TILLWAY_TICK_MS", "50")];
/// A trolley crossing the store on a busy 2-core machine: generous, never a timing assert.
const WAIT: Duration = Duration::from_secs(120);

async fn until_phase(app: &TestApp, n: i64, phases: &[&str], wait: Duration) -> Value {
    let deadline = Instant::now() + wait;
    loop {
        let t = trolley(app, n).await;
        if phases.iter().any(|p| t["phase"] == *p) {
            return t;
        }
        assert!(
            Instant::now() < deadline,
            "trolley {n} never {phases:?}: {t}"
        );
        sleep(Duration::from_millis(50)).await;
    }
}

async fn cancel(app: &TestApp, n: i64, token: &str) -> Reply {
    app.call(
        "POST",
        &format!("/api/v1/trolleys/{n}/checkout/cancel"),
        Some(token),
        None,
    )
    .await
}

async fn check_out(app: &TestApp, n: i64) -> Reply {
    app.call(
        "POST",
        &format!("/api/v1/trolleys/{n}/checkout"),
        Some(&app.scanner(n)),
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
    // One till: trolley 1 goes to it, 2 and 3 queue behind.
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
    for n in [1, 2, 3] {
        fill(&app, n).await;
        let r = check_out(&app, n).await;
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
    // Trolley 2 checks out again from where it is and queues.
    let r = check_out(&app, 2).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["state"], "submitted");
    until_phase(&app, 2, &["to_queue", "queued"], WAIT).await;
}
