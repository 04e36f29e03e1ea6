//! Issue 13, trips that end: a trolley collected at the pickup bay (its `collected` button or
//! `POST /api/v1/trolleys/{n}/collect`) drives itself back to a spot of the trolley bay
//! (`returning`) and parks there (`parked`), free for the next customer; the collect's roles,
//! its repeat and its 409; a returning trolley across a restart; and the `pickup_long` alert.

use std::collections::BTreeMap;
use std::time::Duration;

use serde_json::{Value, json};
use tillway::device::{Button, DeviceConfig, DeviceHandle, Protocol};
use tillway::runtime::fleet::{Fleet, FleetEvent};
use tokio::sync::broadcast::error::RecvError;
use tokio::time::{Instant, sleep};

use crate::live::{trolley, until_phase};
use crate::socket::dashboard;
use crate::support::fleet::fleet;
use crate::support::{Engine, TestApp, checkout_ok, fill, on_both};

/// Fast simulated time for server-driven trolleys: a trip across the store takes seconds.
const FAST: &[(&str, &str)] = &[("TILLWAY_SIM_SPEED", "10"), ("TILLWAY_TICK_MS", "50")];
/// A trolley crossing the store on a busy 2-core machine: generous, never a timing assert.
const WAIT: Duration = Duration::from_secs(120);

async fn collect(app: &TestApp, n: i64, token: &str) -> crate::support::Reply {
    app.call(
        "POST",
        &format!("/api/v1/trolleys/{n}/collect"),
        Some(token),
        None,
    )
    .await
}

/// Waits until trolley `n` is at its till and pays its bill there by card.
async fn pay_at_till(app: &TestApp, n: i64, wait: Duration) {
    let t = until_phase(app, n, &["at_till"], wait).await;
    let till = t["till"].as_i64().expect("a till");
    let bill = app
        .get(&format!("/api/v1/trolleys/{n}/bill"), &app.cashier())
        .await;
    let total = bill.body["total_minor"].as_i64().unwrap();
    let r = app
        .post(
            &format!("/api/v1/tills/{till}/payments"),
            &app.cashier(),
            json!({"trolley": n, "method": "card", "amount_minor": total,
                "payment_id": format!("trips-{n}-{till}")}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
}

/// Pays each of `ns` whenever it is at its till (in whatever order they get there: a trolley
/// that arrives first serves first) until every one waits at the pickup bay.
async fn serve_until_ready(app: &TestApp, ns: &[i64]) {
    let deadline = Instant::now() + WAIT;
    loop {
        let mut ready = 0;
        for &n in ns {
            match trolley(app, n).await["phase"].as_str() {
                Some("at_till") => pay_at_till(app, n, WAIT).await,
                Some("ready_for_pickup") => ready += 1,
                _ => {}
            }
        }
        if ready == ns.len() {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "not all of {ns:?} at the pickup bay"
        );
        sleep(Duration::from_millis(100)).await;
    }
}

/// Every phase event of trolley `n` on the fleet's stream, in order, from now on.
fn record_phases(
    fleet: &Fleet,
    n: u32,
) -> (
    tokio::task::JoinHandle<()>,
    tokio::sync::watch::Receiver<Vec<String>>,
) {
    let mut events = fleet.subscribe();
    let (tx, rx) = tokio::sync::watch::channel(Vec::new());
    let task = tokio::spawn(async move {
        loop {
            match events.recv().await {
                Ok(FleetEvent::Phase { trolley, info }) if trolley == n => {
                    let p = info.phase.map_or("free".to_owned(), |p| p.to_string());
                    tx.send_modify(|v| {
                        if v.last() != Some(&p) {
                            v.push(p);
                        }
                    });
                }
                Ok(_) | Err(RecvError::Lagged(_)) => {}
                Err(RecvError::Closed) => return,
            }
        }
    });
    (task, rx)
}

/// The bay spot nearest `p`, and how far it is [m].
fn nearest_spot(fleet: &Fleet, p: [f64; 2]) -> (usize, f64) {
    fleet
        .map()
        .bay
        .iter()
        .enumerate()
        .map(|(i, s)| (i, (f64::from(s.x) - p[0]).hypot(f64::from(s.y) - p[1])))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("the demo bay has spots")
}

/// Every two parked trolleys stand on different spots, far enough apart not to touch.
async fn parked_apart(app: &TestApp, fleet: &Fleet) {
    let all = app.get("/api/v1/trolleys", &app.cashier()).await.body;
    let mut on: BTreeMap<usize, i64> = BTreeMap::new();
    for t in all.as_array().unwrap() {
        let p = [
            t["pose"]["x"].as_f64().unwrap(),
            t["pose"]["y"].as_f64().unwrap(),
        ];
        let (spot, off) = nearest_spot(fleet, p);
        if t["phase"] == "parked" {
            assert!(
                off <= 0.5,
                "trolley {} parked {off} m from a spot: {t}",
                t["number"]
            );
            let n = t["number"].as_i64().unwrap();
            if let Some(other) = on.insert(spot, n) {
                panic!("trolleys {other} and {n} are parked on spot {spot}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------

on_both!(a_device_driven_trolley_is_collected_by_its_button_and_parks_in_the_bay);

/// The acceptance test of issue 13's first part, a physical trolley (`tillway::device`) in real
/// time: checkout by its button, paid at the till, `collected` by its button at the pickup
/// bay, back to the bay on its own wheels, parked on a spot no other trolley holds, and free
/// for the next customer.
async fn a_device_driven_trolley_is_collected_by_its_button_and_parks_in_the_bay(app: TestApp) {
    let fleet = fleet(&app);
    let n = 7u32;
    let ni = i64::from(n);
    let (recorder, phases) = record_phases(&fleet, n);
    let mut cfg = DeviceConfig::new(app.url(""), n, app.trolley(ni));
    cfg.driver.protocol = Protocol::V2;
    // From the open floor north of the east gondolas: near the tills, far from the bay.
    cfg.start = Some([44.0, 16.0]);
    let device = DeviceHandle::spawn(cfg).await.expect("the device starts");
    let deadline = Instant::now() + Duration::from_secs(20);
    while !fleet.trolley(n).await.unwrap().device {
        assert!(Instant::now() < deadline, "{:?}", device.status());
        sleep(Duration::from_millis(50)).await;
    }
    fill(&app, ni).await;
    device.press(Button::Checkout);
    pay_at_till(&app, ni, Duration::from_secs(180)).await;
    until_phase(&app, ni, &["ready_for_pickup"], Duration::from_secs(180)).await;
    // The server's phase goes out on the trolley's socket after it is stored; on a busy
    // machine the device hears it a moment after the REST view shows it.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let heard = device.status().phase.and_then(|p| p.phase);
        if heard.as_deref() == Some("ready_for_pickup") {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the device never heard ready_for_pickup: it has {heard:?}"
        );
        sleep(Duration::from_millis(50)).await;
    }

    // The customer takes it: the button, as the trolley socket's `button` message.
    device.press(Button::Collected);
    let t = until_phase(&app, ni, &["parked"], Duration::from_secs(240)).await;
    assert_eq!(t["device"], true, "{t}");
    // The device heard it too, and stands on its spot.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let st = device.status();
        let here = device.latest();
        let (_, off) = nearest_spot(&fleet, [here.x, here.y]);
        if st.phase.as_ref().and_then(|p| p.phase.as_deref()) == Some("parked")
            && here.speed_mps() < 0.05
        {
            assert!(
                off <= 0.5,
                "the device stands {off} m from its bay spot: {here:?}"
            );
            break;
        }
        assert!(Instant::now() < deadline, "{st:?} {here:?}");
        sleep(Duration::from_millis(50)).await;
    }
    let c = device.counters();
    assert_eq!(
        (c.errors, c.unreadable),
        (0, 0),
        "the server took every press: {c:?}"
    );
    assert!(c.buttons_sent >= 2, "{c:?}");
    parked_apart(&app, &fleet).await;
    // Every phase in order, the end of the trip included.
    let seen = phases.borrow().clone();
    let want = [
        "to_queue",
        "queued",
        "to_till",
        "at_till",
        "paid",
        "to_pickup",
        "ready_for_pickup",
        "released",
        "returning",
        "parked",
    ];
    let mut it = seen.iter();
    for w in want {
        assert!(it.any(|p| p == w), "{w} missing (in order) from {seen:?}");
    }
    recorder.abort();

    // A repeat press changes nothing: it is parked, already collected.
    let again = collect(&app, ni, &app.trolley(ni)).await;
    assert_eq!(again.status, 200, "{}", again.text);
    assert_eq!(
        again.body,
        json!({"trolley": n, "phase": "parked", "already_collected": true})
    );
    // Free for the next customer: a new trip from the bay.
    let r = app
        .post(
            &format!("/api/v1/trolleys/{ni}/bill/scans"),
            &app.scanner(ni),
            json!({"scan_id": "second-trip", "code": crate::support::demo::bananas().1}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    let trip = checkout_ok(&app, ni, &app.scanner(ni)).await.body;
    assert!(trip["trip"]["till"].as_i64().is_some(), "{trip}");
    let t = trolley(&app, ni).await;
    assert!(
        matches!(t["phase"].as_str(), Some("to_queue" | "queued")),
        "{t}"
    );
    device.stop().await;
}

// ---------------------------------------------------------------------------------------------

/// Issue 13: the collect's roles (its scanner, a cashier, an admin; not another trolley's
/// scanner), its repeat and its refusal in every other phase, on server-driven trolleys.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_collect_roles_repeats_and_wrong_phases_sqlite() {
    let app = TestApp::spawn_with(Engine::Sqlite, FAST).await;
    collect_roles_repeats_and_wrong_phases(app.expect("sqlite always runs")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_collect_roles_repeats_and_wrong_phases_postgres() {
    if let Some(app) = TestApp::spawn_with(Engine::Postgres, FAST).await {
        collect_roles_repeats_and_wrong_phases(app).await;
    }
}

async fn collect_roles_repeats_and_wrong_phases(app: TestApp) {
    let fleet = fleet(&app);
    // A free trolley has no trip to collect.
    let free = collect(&app, 5, &app.cashier()).await;
    assert_eq!(free.status, 409, "{}", free.text);
    assert_eq!(free.content_type, "application/problem+json");
    assert!(
        free.body["detail"]
            .as_str()
            .unwrap()
            .contains("free (no trip)"),
        "{}",
        free.text
    );
    // Three trips at once; each is refused while still on its way.
    for n in [1, 2, 3] {
        fill(&app, n).await;
        checkout_ok(&app, n, &app.scanner(n)).await;
        let r = collect(&app, n, &app.scanner(n)).await;
        assert_eq!(r.status, 409, "{}", r.text);
        let detail = r.body["detail"].as_str().unwrap();
        assert!(
            detail.contains(&format!("trolley {n} is "))
                && detail.contains("only a trolley waiting at the pickup bay (ready_for_pickup)"),
            "{detail}"
        );
    }
    serve_until_ready(&app, &[1, 2, 3]).await;
    // Another trolley's scanner and trolley may not; a cashier's token for a trolley that does
    // not exist is 404.
    for token in [app.scanner(4), app.trolley(4)] {
        let r = collect(&app, 1, &token).await;
        assert_eq!(r.status, 403, "{}", r.text);
    }
    assert_eq!(collect(&app, 99, &app.cashier()).await.status, 404);
    assert_eq!(trolley(&app, 1).await["phase"], "ready_for_pickup");
    // Its own scanner, a cashier, an admin: each collects one.
    let callers = [(1, app.scanner(1)), (2, app.cashier()), (3, app.admin())];
    for (n, token) in &callers {
        let r = collect(&app, *n, token).await;
        assert_eq!(r.status, 200, "{}", r.text);
        assert_eq!(r.body["trolley"], *n);
        assert_eq!(r.body["already_collected"], false, "{}", r.text);
        assert!(
            matches!(r.body["phase"].as_str(), Some("returning" | "released")),
            "{}",
            r.text
        );
    }
    // A second collect, by anyone allowed, answers where the trolley is and changes nothing.
    for (n, token) in [(1, app.cashier()), (2, app.trolley(2)), (3, app.scanner(3))] {
        let r = collect(&app, n, &token).await;
        assert_eq!(r.status, 200, "{}", r.text);
        assert_eq!(r.body["already_collected"], true, "{}", r.text);
    }
    for n in [1, 2, 3] {
        until_phase(&app, n, &["parked"], WAIT).await;
        let r = collect(&app, n, &app.admin()).await;
        assert_eq!(
            r.body,
            json!({"trolley": n, "phase": "parked", "already_collected": true})
        );
    }
    parked_apart(&app, &fleet).await;
    // Free again: the next checkout starts a new trip, and collecting it now is refused.
    let (_, code) = crate::support::demo::bananas();
    let r = app
        .post(
            "/api/v1/trolleys/2/bill/scans",
            &app.scanner(2),
            json!({"scan_id": "again-2", "code": code}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    checkout_ok(&app, 2, &app.scanner(2)).await;
    let r = collect(&app, 2, &app.cashier()).await;
    assert_eq!(r.status, 409, "{}", r.text);
}

// ---------------------------------------------------------------------------------------------

/// Issue 13: a trolley returning to the bay when the server stops is returning (or parked)
/// after the restart, drives on and parks; nothing is lost, no spot is given twice.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_a_returning_trolley_survives_a_restart_sqlite() {
    let app = TestApp::spawn_with(Engine::Sqlite, FAST).await;
    a_returning_trolley_survives_a_restart(app.expect("sqlite always runs")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_a_returning_trolley_survives_a_restart_postgres() {
    if let Some(app) = TestApp::spawn_with(Engine::Postgres, FAST).await {
        a_returning_trolley_survives_a_restart(app).await;
    }
}

async fn a_returning_trolley_survives_a_restart(app: TestApp) {
    // Two trolleys: one parks before the restart, one is on its way when the server stops.
    for n in [4, 6] {
        fill(&app, n).await;
        checkout_ok(&app, n, &app.scanner(n)).await;
    }
    serve_until_ready(&app, &[4, 6]).await;
    assert_eq!(collect(&app, 4, &app.cashier()).await.status, 200);
    until_phase(&app, 4, &["parked"], WAIT).await;
    let r = collect(&app, 6, &app.cashier()).await;
    assert_eq!(r.body["phase"], "returning", "{}", r.text);
    // Where it stands once it has come to rest (it counts as parked within its spot's
    // tolerance and settles onto the spot after that): the restart must put it there, which
    // takes the pose saved at shutdown. Read before it settled, the test passed while that
    // save was lost, and failed only when a busy machine made the read late.
    let parked_at = settled(&app, 4).await;
    let db = app.stop().await;

    let app = TestApp::start_on(db, FAST).await;
    let fleet = fleet(&app);
    let t = trolley(&app, 6).await;
    assert!(
        matches!(t["phase"].as_str(), Some("returning" | "parked")),
        "trolley 6 after the restart: {t}"
    );
    let t4 = trolley(&app, 4).await;
    assert_eq!(t4["phase"], "parked", "{t4}");
    let moved = (t4["pose"]["x"].as_f64().unwrap() - parked_at["x"].as_f64().unwrap())
        .hypot(t4["pose"]["y"].as_f64().unwrap() - parked_at["y"].as_f64().unwrap());
    assert!(
        moved < 0.2,
        "the parked trolley moved {moved} m over the restart: from {parked_at} to {}",
        t4["pose"]
    );
    until_phase(&app, 6, &["parked"], WAIT).await;
    parked_apart(&app, &fleet).await;
    // Still collected: a repeat after the restart changes nothing.
    let r = collect(&app, 6, &app.scanner(6)).await;
    assert_eq!(
        r.body,
        json!({"trolley": 6, "phase": "parked", "already_collected": true})
    );
}

/// Trolley `n`'s pose once it stands still: at rest, and where it was a moment before.
async fn settled(app: &TestApp, n: i64) -> Value {
    let end = Instant::now() + WAIT;
    let mut last = trolley(app, n).await["pose"].clone();
    loop {
        sleep(Duration::from_millis(200)).await;
        let pose = trolley(app, n).await["pose"].clone();
        let moved = (pose["x"].as_f64().unwrap() - last["x"].as_f64().unwrap())
            .hypot(pose["y"].as_f64().unwrap() - last["y"].as_f64().unwrap());
        if moved < 0.005 && pose["speed_mps"].as_f64().unwrap_or(0.0) == 0.0 {
            return pose;
        }
        assert!(
            Instant::now() < end,
            "trolley {n} never came to rest: {pose}"
        );
        last = pose;
    }
}

// ---------------------------------------------------------------------------------------------

const PICKUP_LONG_MS: u64 = 1_500;
const PICKUP_SETTINGS: &[(&str, &str)] = &[
    ("TILLWAY_SIM_SPEED", "10"),
    ("TILLWAY_TICK_MS", "50"),
    ("TILLWAY_PICKUP_LONG_MS", "1500"),
];

/// Issue 13: a trolley left at the pickup bay longer than `TILLWAY_PICKUP_LONG_MS` raises one
/// `pickup_long` alert on the dashboards (every message checked against api.yaml), listed in a
/// later snapshot; collecting it ends the alert.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_pickup_long_is_raised_once_and_ends_when_collected_sqlite() {
    let app = TestApp::spawn_with(Engine::Sqlite, PICKUP_SETTINGS).await;
    pickup_long_is_raised_once_and_ends_when_collected(app.expect("sqlite always runs")).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_pickup_long_is_raised_once_and_ends_when_collected_postgres() {
    if let Some(app) = TestApp::spawn_with(Engine::Postgres, PICKUP_SETTINGS).await {
        pickup_long_is_raised_once_and_ends_when_collected(app).await;
    }
}

fn pickup_long_of(alerts: &Value, n: i64) -> Option<&Value> {
    alerts
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["trolley"] == n && a["kind"] == "pickup_long")
}

async fn pickup_long_is_raised_once_and_ends_when_collected(app: TestApp) {
    let n: i64 = 3;
    let (mut ws, snap) = dashboard(&app).await;
    assert_eq!(snap["alerts"], json!([]));
    fill(&app, n).await;
    checkout_ok(&app, n, &app.scanner(n)).await;
    pay_at_till(&app, n, WAIT).await;
    ws.until("trolley 3 at the pickup bay", WAIT, |m| {
        assert!(
            !(m["type"] == "alert" && m["kind"] == "pickup_long"),
            "pickup_long before the pickup bay: {m}"
        );
        m["type"] == "phase" && m["trolley"] == n && m["phase"] == "ready_for_pickup"
    })
    .await;
    let arrived = Instant::now();
    let alert = ws
        .until("a pickup_long alert", WAIT, |m| m["type"] == "alert")
        .await;
    assert_eq!(
        alert,
        json!({"type": "alert", "trolley": n, "kind": "pickup_long"})
    );
    let waited = arrived.elapsed();
    assert!(
        waited >= Duration::from_millis(PICKUP_LONG_MS - 500),
        "pickup_long after {waited:?}, the limit is {PICKUP_LONG_MS} ms"
    );
    let (_b, later) = dashboard(&app).await;
    assert!(
        pickup_long_of(&later["alerts"], n).is_some(),
        "not in a later snapshot: {}",
        later["alerts"]
    );
    // Once per stay: no repeat while it still waits, for twice the limit.
    let quiet = Instant::now() + Duration::from_millis(2 * PICKUP_LONG_MS);
    while Instant::now() < quiet {
        let left = quiet.saturating_duration_since(Instant::now());
        if let Ok(m) = tokio::time::timeout(left, ws.next()).await {
            assert!(
                !(m["type"] == "alert" && m["trolley"] == n),
                "a repeated alert: {m}"
            );
        }
    }
    assert_eq!(collect(&app, n, &app.scanner(n)).await.status, 200);
    let deadline = Instant::now() + WAIT;
    loop {
        let (_c, snap) = dashboard(&app).await;
        if pickup_long_of(&snap["alerts"], n).is_none() {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "pickup_long still active after collecting: {}",
            snap["alerts"]
        );
        sleep(Duration::from_millis(100)).await;
    }
}

on_both!(a_pose_taken_before_a_record_never_overwrites_it);

/// The pose saver's snapshot may be older than a trip record written meanwhile (a trolley
/// parking between the two): its pose then stays the record's, and only a pose taken after the
/// record replaces it.
async fn a_pose_taken_before_a_record_never_overwrites_it(app: TestApp) {
    use tillway::db::trips::{load, save_poses, save_trip};
    use tillway::domain::fleet::{Pose, TripRecord};
    let db = &app.state.db;
    let at = |x: f32| Pose {
        x,
        y: 2.0,
        ..Pose::default()
    };
    let before = tillway::db::now_ms() - 1_000;
    let record = TripRecord {
        trolley: 9,
        trip: None,
        lines: 0,
        pose: at(5.0),
        seq: u64::MAX / 2,
        checkout_at: None,
    };
    save_trip(db, &record).await.unwrap();
    let pose_of_9 = || async {
        let (records, _) = load(db).await.unwrap();
        records.into_iter().find(|r| r.trolley == 9).unwrap().pose.x
    };
    // Taken a second before the record: not written.
    save_poses(db, &[(9, at(4.7))], before).await.unwrap();
    assert_eq!(pose_of_9().await, 5.0);
    // Taken after it: written.
    save_poses(db, &[(9, at(5.5))], tillway::db::now_ms() + 1_000)
        .await
        .unwrap();
    assert_eq!(pose_of_9().await, 5.5);
}
