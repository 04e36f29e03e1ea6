//! What issue 5's dashboard socket decides and pushes, with a real client: "a bill left open for
//! long", decided by the server (a trolley standing at its till longer than
//! `TILLWAY_BILL_LONG_MS` raises a `bill_long` alert on every open dashboard, a dashboard opened
//! later finds it in its snapshot, it ends when the trolley is paid), and the people on the
//! floor pushed as `people` messages. Every dashboard message is checked against its schema in
//! api.yaml.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde_json::{Value, json};
use tokio::time::Instant;

use crate::socket::dashboard;
use crate::support::{Engine, TestApp, fill_and_check_out};

/// A trolley crossing the store and a busy 2-core machine: generous, never a timing assert.
const WAIT: Duration = Duration::from_secs(60);
/// The limit under test [ms]: short, so the test is quick; long enough to tell "at once" from
/// "after the limit".
const BILL_LONG_MS: u64 = 1_500;
const SETTINGS: &[(&str, &str)] = &[
    ("TILLWAY_SIM_SPEED", "10"),
    ("TILLWAY_TICK_MS", "50"),
    ("TILLWAY_BILL_LONG_MS", "1500"),
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_5_bill_long_is_raised_by_the_server_sqlite() {
    let app = TestApp::spawn_with(Engine::Sqlite, SETTINGS).await;
    bill_long_is_raised_by_the_server(app.expect("sqlite always runs")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_5_bill_long_is_raised_by_the_server_postgres() {
    if let Some(app) = TestApp::spawn_with(Engine::Postgres, SETTINGS).await {
        bill_long_is_raised_by_the_server(app).await;
    }
}

fn bill_long_of(alerts: &Value, n: i64) -> Option<&Value> {
    alerts
        .as_array()
        .expect("an alerts array")
        .iter()
        .find(|a| a["trolley"] == n && a["kind"] == "bill_long")
}

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_millis() as u64
}

async fn bill_long_is_raised_by_the_server(app: TestApp) {
    let n: i64 = 3;
    let started_ms = now_ms();
    let (mut a, snap) = dashboard(&app).await;
    assert_eq!(snap["alerts"], json!([]), "no alert at the start");

    let trip = fill_and_check_out(&app, n).await;
    let till = trip["trip"]["till"].as_u64().unwrap();
    let total = trip["total_minor"].as_i64().unwrap();

    // Nothing is raised while the trolley drives to its till.
    let arrived = a
        .until("trolley 3 at its till", WAIT, |m| {
            assert!(
                !(m["type"] == "alert" && m["kind"] == "bill_long"),
                "bill_long before the trolley reached its till: {m}"
            );
            m["type"] == "phase" && m["trolley"] == n && m["phase"] == "at_till"
        })
        .await;
    let at_till = Instant::now();
    assert_eq!(arrived["till"], till);

    // The alert comes after the limit, not at once, and only for this trolley.
    let alert = a
        .until("a bill_long alert", WAIT, |m| m["type"] == "alert")
        .await;
    assert_eq!(
        alert,
        json!({"type": "alert", "trolley": n, "kind": "bill_long"})
    );
    // The server's clock started before our copy of the phase event arrived: allow that much.
    let waited = at_till.elapsed();
    assert!(
        waited >= Duration::from_millis(BILL_LONG_MS - 500),
        "bill_long after {waited:?}, the limit is {BILL_LONG_MS} ms"
    );

    // A dashboard opened now finds it in its snapshot, since the trolley's arrival.
    let (mut b, snap) = dashboard(&app).await;
    let found = bill_long_of(&snap["alerts"], n)
        .unwrap_or_else(|| panic!("no bill_long in a later snapshot: {}", snap["alerts"]));
    let since = found["since_ms"].as_u64().unwrap();
    assert!(
        (started_ms..=now_ms() - BILL_LONG_MS + 500).contains(&since),
        "since_ms {since}: after the test started ({started_ms}), the limit before now"
    );
    assert_eq!(snap["alerts"].as_array().unwrap().len(), 1, "{snap}");

    // Raised once per stay: a second dashboard gets no repeat while the trolley still waits.
    tokio::time::sleep(Duration::from_millis(2 * BILL_LONG_MS)).await;

    // Paid: the trolley leaves its till and the alert is over, for dashboards opened later too.
    let r = app
        .post(
            &format!("/api/v1/tills/{till}/payments"),
            &app.cashier(),
            json!({"trolley": n, "method": "card", "amount_minor": total, "payment_id": "alerts-pay"}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    b.until("trolley 3 leaving its till", WAIT, |m| {
        assert!(
            !(m["type"] == "alert" && m["trolley"] == n),
            "a repeated alert for trolley {n}: {m}"
        );
        m["type"] == "phase" && m["trolley"] == n && m["phase"] != "at_till"
    })
    .await;
    let deadline = Instant::now() + WAIT;
    loop {
        let (_c, snap) = dashboard(&app).await;
        if bill_long_of(&snap["alerts"], n).is_none() {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "bill_long still active after payment: {}",
            snap["alerts"]
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_5_people_are_pushed_to_the_dashboard_sqlite() {
    let app = TestApp::spawn(Engine::Sqlite).await;
    people_are_pushed_to_the_dashboard(app.expect("sqlite always runs")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_5_people_are_pushed_to_the_dashboard_postgres() {
    if let Some(app) = TestApp::spawn(Engine::Postgres).await {
        people_are_pushed_to_the_dashboard(app).await;
    }
}

async fn people_are_pushed_to_the_dashboard(app: TestApp) {
    let (mut d, _) = dashboard(&app).await;
    let r = app
        .post(
            "/api/v1/obstacles",
            &app.admin(),
            json!({"source": "dashboard-test", "items": [
                {"x": 18.0, "y": 20.0, "vx": 0.0, "vy": 0.0, "radius_m": 0.3, "ttl_ms": 2000},
                {"x": 8.0, "y": 30.0, "vx": 0.0, "vy": 0.0, "radius_m": 0.4, "ttl_ms": 2000},
            ]}),
        )
        .await;
    assert_eq!(r.status, 202, "{}", r.text);
    // Nobody on the floor sends nothing: the first `people` is the camera's two.
    let m = d
        .until("a people message", WAIT, |m| m["type"] == "people")
        .await;
    let mut seen: Vec<(f64, f64, f64)> = m["people"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["x"].as_f64().unwrap(),
                p["y"].as_f64().unwrap(),
                p["radius_m"].as_f64().unwrap(),
            )
        })
        .collect();
    seen.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(seen, vec![(8.0, 30.0, 0.4), (18.0, 20.0, 0.3)], "{m}");
    // Standing still, they are not sent again; when their reports expire, an empty list is.
    let m = d
        .until("the next people message", WAIT, |m| m["type"] == "people")
        .await;
    assert_eq!(m["people"], json!([]), "{m}");
}
