//! The WebSockets with real clients (tokio-tungstenite) against the real server: upgrades and
//! their refusals, every message checked against its schema in api.yaml, limits, keepalive and
//! shutdown, and issue 4's must-shows — a trolley that follows its waypoints from an aisle to the
//! till, 30 trolleys checking out at once, closing a till with a queue, a stale trolley, a
//! dashboard that never reads.

use std::collections::BTreeMap;
use std::time::Duration;

use futures::{SinkExt as _, StreamExt as _};
use serde_json::{Value, json};
use tillway::domain::demo;
use tillway::domain::trip::TripPhase;
use tillway::runtime::fleet::world::SEPARATION_M;
use tillway::runtime::fleet::{AlertKind, Fleet, FleetEvent};
use tokio::time::{Instant, timeout};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

use crate::socket::{End, WAIT, Ws, check_server_message, documented};
use crate::support::contract::pointer_escape;
use crate::support::fleet::{aisle_starts, fleet, fleet_dump, more_trolleys};
use crate::support::{TestApp, contract, fill, fill_and_check_out, on_both};

#[test]
fn every_websocket_message_example_matches_its_schema() {
    let mut n = 0;
    for route in [
        "/api/v1/trolleys/{n}/ws",
        "/api/v1/dashboard/ws",
        "/api/v1/display/ws",
    ] {
        let mut seen = std::collections::BTreeSet::new();
        for (i, dir, kind, example) in documented(route) {
            assert!(
                seen.insert((dir.clone(), kind.clone())),
                "{route}: two {dir} messages of type {kind}"
            );
            let pointer = format!(
                "#/paths/{}/get/x-websocket-messages/{i}/schema",
                pointer_escape(route)
            );
            let errors = contract().errors_at(&pointer, &example);
            assert!(errors.is_empty(), "{route} {kind}: {errors:?}");
            n += 1;
        }
    }
    assert!(n >= 20, "only {n} documented messages");
    // The further examples of the messages' schemas (protocol 2's waypoint and pose) too.
    let schemas = contract().doc["components"]["schemas"]
        .as_object()
        .unwrap()
        .clone();
    let mut more = 0;
    for (name, schema) in schemas.iter().filter(|(k, _)| k.starts_with("Ws")) {
        for example in schema["examples"].as_array().into_iter().flatten() {
            let pointer = format!("#/components/schemas/{name}");
            let errors = contract().errors_at(&pointer, example);
            assert!(errors.is_empty(), "{name}: {errors:?}: {example}");
            more += 1;
        }
    }
    assert!(more >= 5, "only {more} schema examples");
    // A schema that takes anything would make this test useless: it must refuse a stranger.
    let pointer = format!(
        "#/paths/{}/get/x-websocket-messages/0/schema",
        pointer_escape("/api/v1/trolleys/{n}/ws")
    );
    assert!(
        !contract()
            .errors_at(&pointer, &json!({"type": "phase", "surprise": 1}))
            .is_empty()
    );
}

// --- upgrades -----------------------------------------------------------------------------

on_both!(upgrades_are_refused_as_documented);

async fn upgrades_are_refused_as_documented(app: TestApp) {
    let t1 = app.trolley(1);
    // Without a token, with another trolley's, a scanner's, an admin's: refused before the upgrade.
    assert_eq!(
        Ws::connect(&app, "/api/v1/trolleys/1/ws", None).await.err(),
        Some(401)
    );
    for token in [app.trolley(2), app.scanner(1), app.admin(), app.cashier()] {
        assert_eq!(
            Ws::connect(&app, "/api/v1/trolleys/1/ws", Some(&token))
                .await
                .err(),
            Some(403)
        );
    }
    assert_eq!(
        Ws::connect(&app, "/api/v1/dashboard/ws", None).await.err(),
        Some(401)
    );
    assert_eq!(
        Ws::connect(&app, "/api/v1/dashboard/ws", Some(&t1))
            .await
            .err(),
        Some(403)
    );
    // A plain GET is not a handshake: 426 problem+json, as documented.
    for (path, token) in [
        ("/api/v1/trolleys/1/ws", Some(t1.as_str())),
        ("/api/v1/dashboard/ws", Some(app.cashier().as_str())),
        ("/api/v1/display/ws", None),
    ] {
        let r = app.call("GET", path, token, None).await;
        assert_eq!(r.status, 426, "{path}: {}", r.text);
    }
    // Everyone allowed gets in.
    assert!(
        Ws::connect(&app, "/api/v1/trolleys/1/ws", Some(&t1))
            .await
            .is_ok()
    );
    for token in [app.cashier(), app.admin()] {
        assert!(
            Ws::connect(&app, "/api/v1/dashboard/ws", Some(&token))
                .await
                .is_ok()
        );
    }
    assert!(Ws::connect(&app, "/api/v1/display/ws", None).await.is_ok());
}

on_both!(an_admin_made_trolley_without_a_fleet_entry_is_404);

async fn an_admin_made_trolley_without_a_fleet_entry_is_404(app: TestApp) {
    // A trolley device for a number the store does not have: the path check says 404.
    let r = app
        .post(
            "/api/v1/devices",
            &app.admin(),
            json!({"role": "trolley", "trolley": 77}),
        )
        .await;
    if r.status == 201 {
        let token = r.body["token"].as_str().unwrap().to_owned();
        assert_eq!(
            Ws::connect(&app, "/api/v1/trolleys/77/ws", Some(&token))
                .await
                .err(),
            Some(404)
        );
    } else {
        // The registry refuses devices of unknown trolleys: also a documented refusal.
        assert!([404, 409, 422].contains(&r.status), "{}", r.text);
    }
}

on_both!(the_first_phase_is_the_trolleys_real_state);

/// The first `phase` on a trolley socket is its trip as it is: every field `null` for a free
/// trolley (api.yaml's WsPhase example of it, exactly), its till and place once checked out.
async fn the_first_phase_is_the_trolleys_real_state(app: TestApp) {
    let free = contract().doc["components"]["schemas"]["WsPhase"]["examples"][0].clone();
    assert!(free["phase"].is_null(), "{free}");
    let mut ws = Ws::connect(&app, "/api/v1/trolleys/4/ws", Some(&app.trolley(4)))
        .await
        .unwrap();
    assert_eq!(ws.next().await, free);
    fill_and_check_out(&app, 4).await;
    // A reconnect (a newer socket takes over) starts from the trip, not from `null`.
    let mut again = Ws::connect(&app, "/api/v1/trolleys/4/ws", Some(&app.trolley(4)))
        .await
        .unwrap();
    let first = again.next().await;
    assert_eq!(first["type"], "phase");
    assert!(
        matches!(
            first["phase"].as_str(),
            Some("to_queue" | "queued" | "to_till" | "at_till")
        ),
        "{first}"
    );
    assert!(first["till"].as_u64().is_some(), "{first}");
    drop(ws);
}

// --- messages, limits, keepalive, shutdown ---------------------------------------------------

on_both!(trolley_messages_are_taken_or_answered_with_an_error);

async fn trolley_messages_are_taken_or_answered_with_an_error(app: TestApp) {
    let mut ws = Ws::connect(&app, "/api/v1/trolleys/3/ws", Some(&app.trolley(3)))
        .await
        .unwrap();
    let first = ws.next().await;
    assert_eq!(first["type"], "phase");
    // Every documented client example is taken without an error (checkout aside: the bill is
    // empty, so it is refused with a reason; and a clock answer must echo a real `clock` of
    // this socket, which the protocol-2 test does).
    for (_, dir, kind, example) in documented("/api/v1/trolleys/{n}/ws") {
        if dir != "client" || kind == "button" || kind == "clock" {
            continue;
        }
        ws.send(example).await;
    }
    ws.send(json!({"type": "button", "button": "help"})).await;
    let mut dash = Ws::connect(&app, "/api/v1/dashboard/ws", Some(&app.cashier()))
        .await
        .unwrap();
    assert_eq!(dash.next().await["type"], "snapshot");
    ws.send(json!({"type": "button", "button": "help"})).await;
    let alert = dash.next_of("alert").await;
    assert_eq!(
        alert,
        json!({"type": "alert", "trolley": 3, "kind": "help"})
    );
    // The obstacles reached the planners' world, under trolley 3's own source.
    let people = fleet(&app).people();
    assert!(
        people
            .iter()
            .any(|(c, _, r)| (c[0] - 12.0).abs() < 1.0 && *r == 0.3),
        "{people:?}"
    );
    // Bad messages: an error each, the socket stays open.
    for bad in [
        json!({"type": "teleport"}),
        json!({"type": "pose", "x": "east", "y": 1, "heading_rad": 0}),
        json!({"type": "obstacles", "items": [{"x": 1, "y": 1, "radius_m": -1}]}),
        json!({"type": "obstacles", "items": vec![json!({"x": 1, "y": 1, "radius_m": 0.3}); 65]}),
        json!({"type": "button", "button": "checkout"}),
    ] {
        ws.send(bad.clone()).await;
        let e = ws.next_of("error").await;
        assert!(!e["detail"].as_str().unwrap().is_empty(), "{bad}: {e}");
    }
    ws.inner
        .send(Message::Binary(vec![1, 2, 3].into()))
        .await
        .unwrap();
    assert!(
        ws.next_of("error").await["detail"]
            .as_str()
            .unwrap()
            .contains("binary")
    );
    // Checkout pressed with something on the bill: the trolley is sent to a till.
    fill(&app, 3).await;
    ws.send(json!({"type": "button", "button": "checkout"}))
        .await;
    loop {
        let m = ws.next_of("phase").await;
        if m["phase"] == "to_queue" {
            assert!(m["till"].as_u64().is_some());
            break;
        }
    }
}

on_both!(oversized_and_flooding_clients_are_closed);

async fn oversized_and_flooding_clients_are_closed(app: TestApp) {
    let mut ws = Ws::connect(&app, "/api/v1/display/ws", None).await.unwrap();
    assert_eq!(ws.next().await["type"], "board");
    let big = "x".repeat(app.state.config.ws.max_message_bytes + 1);
    ws.inner.send(Message::Text(big.into())).await.unwrap();
    assert_eq!(ws.closed().await, End::Closed(Some(1009)));

    let mut ws = Ws::connect(&app, "/api/v1/trolleys/2/ws", Some(&app.trolley(2)))
        .await
        .unwrap();
    let burst = app.state.config.ws.messages_per_s as usize * 2;
    for _ in 0..burst * 3 {
        let pose = json!({"type": "pose", "x": 5.0, "y": 5.0, "heading_rad": 0.0});
        if ws
            .inner
            .send(Message::Text(pose.to_string().into()))
            .await
            .is_err()
        {
            break;
        }
    }
    assert_eq!(ws.closed().await, End::Closed(Some(1008)));
}

on_both!(a_newer_trolley_socket_takes_over);

async fn a_newer_trolley_socket_takes_over(app: TestApp) {
    let token = app.trolley(4);
    let mut old = Ws::connect(&app, "/api/v1/trolleys/4/ws", Some(&token))
        .await
        .unwrap();
    assert_eq!(old.next().await["type"], "phase");
    let mut new = Ws::connect(&app, "/api/v1/trolleys/4/ws", Some(&token))
        .await
        .unwrap();
    assert_eq!(new.next().await["type"], "phase");
    assert_eq!(old.closed().await, End::Closed(Some(4409)));
    // The older socket closing did not disconnect the device of the newer one.
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(fleet(&app).trolley(4).await.unwrap().device);
    drop(new);
    let deadline = Instant::now() + WAIT;
    while fleet(&app).trolley(4).await.unwrap().device {
        assert!(Instant::now() < deadline, "closing did not disconnect");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

on_both!(shutdown_closes_every_socket_with_1001);

async fn shutdown_closes_every_socket_with_1001(app: TestApp) {
    let mut display = Ws::connect(&app, "/api/v1/display/ws", None).await.unwrap();
    let mut dash = Ws::connect(&app, "/api/v1/dashboard/ws", Some(&app.cashier()))
        .await
        .unwrap();
    let mut trolley = Ws::connect(&app, "/api/v1/trolleys/5/ws", Some(&app.trolley(5)))
        .await
        .unwrap();
    assert_eq!(display.next().await["type"], "board");
    assert_eq!(dash.next().await["type"], "snapshot");
    assert_eq!(trolley.next().await["type"], "phase");
    let stopping = tokio::spawn(app.stop());
    for ws in [&mut display, &mut dash, &mut trolley] {
        assert_eq!(ws.closed().await, End::Closed(Some(1001)), "{}", ws.route);
    }
    timeout(WAIT * 2, stopping).await.unwrap().unwrap();
}

on_both!(a_silent_client_is_dropped_after_two_pings);

async fn a_silent_client_is_dropped_after_two_pings(app: TestApp) {
    // Without reading, the client never answers pings (tungstenite answers while reading).
    let app = restart_with(app, &[("TILLWAY_WS_PING_MS", "200")]).await;
    let mut ws = Ws::connect(&app, "/api/v1/display/ws", None).await.unwrap();
    tokio::time::sleep(Duration::from_millis(1_500)).await;
    let end = ws.closed().await;
    assert!(
        matches!(end, End::Closed(Some(1001)) | End::Gone),
        "{end:?}"
    );
    // A client that reads (and so answers pings) stays.
    let mut ws = Ws::connect(&app, "/api/v1/display/ws", None).await.unwrap();
    let until = Instant::now() + Duration::from_millis(1_500);
    while Instant::now() < until {
        if let Ok(Some(m)) = timeout(Duration::from_millis(100), ws.inner.next()).await {
            assert!(
                !matches!(m, Ok(Message::Close(_)) | Err(_)),
                "dropped: {m:?}"
            );
        }
    }
}

/// The same database with other settings.
async fn restart_with(app: TestApp, extra: &[(&str, &str)]) -> TestApp {
    let db = app.stop().await;
    TestApp::start_on(db, extra).await
}

// --- the must-shows ------------------------------------------------------------------------

/// Drives trolley `n` as its onboard computer would: every waypoint becomes its next pose
/// (heading and speed from the step), a pose at least every 200 ms so it never goes stale.
/// Returns the phases seen, consecutive duplicates dropped, until `stop_at` (or a deadline).
async fn drive(
    mut ws: Ws,
    n: u32,
    start: Option<[f64; 2]>,
    until: impl Fn(&str) -> bool,
    deadline: Duration,
    mut on_phase: impl FnMut(&str, Option<u64>) -> Option<tokio::task::JoinHandle<()>>,
    reported: Option<Reported>,
) -> (Vec<String>, Option<u64>) {
    let mut phases: Vec<String> = Vec::new();
    let mut till = None;
    let mut at: Option<[f64; 2]> = start;
    let mut heading = 0.0f64;
    let mut speed = 0.0f64;
    if let Some(p) = start {
        let pose = json!({"type": "pose", "x": p[0], "y": p[1], "heading_rad": 0.0});
        ws.send(pose).await;
    }
    let end = Instant::now() + deadline;
    let mut tick = tokio::time::interval(Duration::from_millis(200));
    let mut pending = Vec::new();
    loop {
        assert!(
            Instant::now() < end,
            "trolley {n} not done within {deadline:?}: phases {phases:?}, at {at:?}"
        );
        tokio::select! {
            _ = tick.tick() => {}
            m = ws.inner.next() => {
                let Some(Ok(Message::Text(t))) = m else {
                    assert!(matches!(m, Some(Ok(_))), "trolley {n} socket ended: {m:?}");
                    continue;
                };
                let v: Value = serde_json::from_str(&t).unwrap();
                check_server_message(ws.route, &v);
                match v["type"].as_str().unwrap() {
                    "waypoint" => {
                        let (x, y) = (v["x"].as_f64().unwrap(), v["y"].as_f64().unwrap());
                        if let Some([px, py]) = at
                            && ((x - px).powi(2) + (y - py).powi(2)).sqrt() > 1e-6
                        {
                            heading = (y - py).atan2(x - px);
                        }
                        speed = v["speed_mps"].as_f64().unwrap();
                        at = Some([x, y]);
                    }
                    "phase" => {
                        let p = v["phase"].as_str().unwrap_or("free").to_owned();
                        till = v["till"].as_u64().or(till);
                        if phases.last() != Some(&p) {
                            phases.push(p.clone());
                            pending.extend(on_phase(&p, till));
                            if until(&p) {
                                for h in pending {
                                    let _ = h.await;
                                }
                                return (phases, till);
                            }
                        }
                    }
                    "stop" => panic!("trolley {n} was stopped: its poses went stale"),
                    _ => {}
                }
            }
        }
        if let Some([x, y]) = at {
            if let Some(r) = &reported {
                r.lock().unwrap().insert(n, [x, y]);
            }
            ws.send(
                json!({"type": "pose", "x": x, "y": y, "heading_rad": heading, "speed_mps": speed}),
            )
            .await;
        }
    }
}

/// Where each device-driven trolley last said it is (its real position).
type Reported = std::sync::Arc<std::sync::Mutex<BTreeMap<u32, [f64; 2]>>>;

/// Whether `seen` follows the trip's order (each phase after the one before it).
fn in_trip_order(seen: &[String]) -> bool {
    const ORDER: [&str; 11] = [
        "shopping",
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
    let idx: Vec<usize> = seen
        .iter()
        .filter_map(|p| ORDER.iter().position(|o| o == p))
        .collect();
    idx.windows(2).all(|w| w[0] < w[1])
}

on_both!(a_trolley_follows_its_waypoints_from_an_aisle_to_the_till);

async fn a_trolley_follows_its_waypoints_from_an_aisle_to_the_till(app: TestApp) {
    let app = restart_with(
        app,
        &[("TILLWAY_SIM_SPEED", "4"), ("TILLWAY_TICK_MS", "50")],
    )
    .await;
    let fleet = fleet(&app);
    // An aisle far from the tills.
    let map = fleet.map();
    let till_x = map.tills.iter().map(|t| t.stop.x).sum::<f32>() / map.tills.len() as f32;
    let aisle = map
        .aisles
        .iter()
        .max_by(|a, b| (a.x - till_x).abs().total_cmp(&(b.x - till_x).abs()))
        .copied()
        .unwrap();
    let mut ws = Ws::connect(&app, "/api/v1/trolleys/6/ws", Some(&app.trolley(6)))
        .await
        .unwrap();
    assert_eq!(ws.next().await["type"], "phase");
    ws.send(json!({"type": "pose", "x": aisle.x, "y": aisle.y, "heading_rad": 0.0}))
        .await;
    fill(&app, 6).await;
    ws.send(json!({"type": "button", "button": "checkout"}))
        .await;
    let (phases, _) = drive(
        ws,
        6,
        Some([f64::from(aisle.x), f64::from(aisle.y)]),
        |p| p == "at_till",
        Duration::from_secs(120),
        |_, _| None,
        None,
    )
    .await;
    assert!(in_trip_order(&phases), "{phases:?}");
    for p in ["to_queue", "to_till", "at_till"] {
        assert!(phases.iter().any(|s| s == p), "{p} missing from {phases:?}");
    }
    // It is at its till's stop.
    let view = fleet.trolley(6).await.unwrap();
    let till = map.till(view.phase.till.unwrap()).unwrap();
    let d = ((view.pose.x - till.stop.x).powi(2) + (view.pose.y - till.stop.y).powi(2)).sqrt();
    assert!(d <= 0.5, "{d} m from the till stop");
}

/// Trolley footprint of the demo store [m].
const R: f64 = 0.25;

/// A cashier taking card payments over `POST /api/v1/tills/{id}/payments`, from inside tasks.
#[derive(Clone)]
struct Payer {
    http: reqwest::Client,
    base: String,
    cashier: String,
}

impl Payer {
    fn of(app: &TestApp) -> Self {
        Self {
            http: app.http.clone(),
            base: app.url(""),
            cashier: app.cashier(),
        }
    }

    /// Pays trolley `n`'s bill in full by card at `till`.
    async fn card(&self, n: i64, till: u64) {
        let bill: Value = self
            .http
            .get(format!("{}/api/v1/trolleys/{n}/bill", self.base))
            .bearer_auth(&self.cashier)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let body = json!({
            "trolley": n,
            "method": "card",
            "amount_minor": bill["total_minor"],
            "payment_id": format!("pay-{n}"),
        });
        let r = self
            .http
            .post(format!("{}/api/v1/tills/{till}/payments", self.base))
            .bearer_auth(&self.cashier)
            .json(&body)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        assert_eq!(status, 201, "{}", r.text().await.unwrap());
    }
}
/// Positions are sampled while the trolleys move asynchronously: this much slack [m].
const EPS: f64 = 0.02;

on_both!(thirty_trolleys_checking_out_together_all_reach_a_till_and_are_paid);

async fn thirty_trolleys_checking_out_together_all_reach_a_till_and_are_paid(app: TestApp) {
    let app = restart_with(
        app,
        &[("TILLWAY_SIM_SPEED", "4"), ("TILLWAY_TICK_MS", "50")],
    )
    .await;
    let fleet = fleet(&app);
    let tokens = more_trolleys(&app, 1, 30).await;
    let starts = aisle_starts(&fleet, 32);
    // Two people stand in the aisles for the whole run (the last two aisle points).
    let people = [starts[30], starts[31]];
    let report_people = {
        let fleet = fleet.clone();
        move || {
            let items: Vec<_> = people
                .iter()
                .map(|p| tillway::runtime::fleet::PersonReport {
                    x: p[0] as _,
                    y: p[1] as _,
                    vx: 0.0,
                    vy: 0.0,
                    radius_m: 0.3,
                    ttl_ms: 1_000,
                })
                .collect();
            fleet.report_people(99, &items, true);
        }
    };
    report_people();
    // The watcher: no overlap, no shelf, no person, sampled every 20 ms until all are paid,
    // both where the planners see the trolleys (the board) and where the trolleys really are
    // (a device-driven one where its device last said, the others on the board).
    let reported: Reported = Default::default();
    let done = tokio_util::sync::CancellationToken::new();
    let watcher = tokio::spawn({
        let fleet = fleet.clone();
        let done = done.clone();
        let reported = reported.clone();
        async move {
            let world = &fleet.map().world;
            let (mut pair, mut shelf, mut person) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
            let mut since_people = Instant::now();
            while !done.is_cancelled() {
                if since_people.elapsed() > Duration::from_millis(300) {
                    report_people();
                    since_people = Instant::now();
                }
                let board = fleet.positions();
                let real: Vec<(u32, [f32; 2])> = {
                    let r = reported.lock().unwrap();
                    board
                        .iter()
                        .map(|&(n, p)| (n, r.get(&n).map_or(p, |q| [q[0] as f32, q[1] as f32])))
                        .collect()
                };
                for (i, (a, p)) in board.iter().chain(&real).enumerate() {
                    let pos = if i < board.len() { &board } else { &real };
                    let i = i % board.len();
                    let (px, py) = (f64::from(p[0]), f64::from(p[1]));
                    let c = f64::from(world.clearance_exact(nalgebra::Point2::new(p[0], p[1])));
                    assert!(c > -EPS, "trolley {a} touches a shelf at {p:?}: {c:.3} m");
                    shelf = shelf.min(c);
                    for (b, q) in &pos[i + 1..] {
                        let d = ((px - f64::from(q[0])).powi(2) + (py - f64::from(q[1])).powi(2))
                            .sqrt()
                            - 2.0 * R;
                        // Trolleys keep SEPARATION_M between them (`Board::try_move`).
                        if d <= f64::from(SEPARATION_M) - EPS {
                            let snap = fleet.snapshot().await.unwrap();
                            let of = |n: u32| snap.trolleys.iter().find(|t| t.number == n).cloned();
                            panic!(
                                "trolleys {a} and {b} overlap by {:.3} m at {p:?}/{q:?}: {:?} {:?}",
                                -d,
                                of(*a).map(|t| (t.phase, t.device)),
                                of(*b).map(|t| (t.phase, t.device))
                            );
                        }
                        pair = pair.min(d);
                    }
                    for h in &people {
                        let d = ((px - h[0]).powi(2) + (py - h[1]).powi(2)).sqrt() - R - 0.3;
                        assert!(d > -EPS, "trolley {a} touches a person by {:.3} m", -d);
                        person = person.min(d);
                    }
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            (pair, shelf, person)
        }
    });
    // Jams that clear again: a trolley without progress for 30 s raises `stuck`. The first few
    // print the fleet (a passing run still shows where trolleys wait on each other).
    let stucks = tokio::spawn({
        let mut events = fleet.subscribe();
        let fleet = fleet.clone();
        let done = done.clone();
        async move {
            let mut seen = Vec::new();
            loop {
                let ev = tokio::select! {
                    _ = done.cancelled() => return seen,
                    ev = events.recv() => ev,
                };
                match ev {
                    Ok(FleetEvent::Alert {
                        trolley,
                        kind: AlertKind::Stuck,
                    }) => {
                        seen.push(trolley);
                        if seen.len() <= 2 {
                            eprintln!("trolley {trolley} stuck:\n{}", fleet_dump(&fleet).await);
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return seen,
                    _ => {}
                }
            }
        }
    });
    let started = Instant::now();
    let mut runs = tokio::task::JoinSet::new();
    for (k, (&n, token)) in tokens.iter().enumerate() {
        let mut ws = Ws::connect(&app, &format!("/api/v1/trolleys/{n}/ws"), Some(token))
            .await
            .unwrap();
        assert_eq!(ws.next().await["type"], "phase");
        let start = starts[k];
        ws.send(json!({"type": "pose", "x": start[0], "y": start[1], "heading_rad": 0.0}))
            .await;
        let http = app.http.clone();
        let url = app.url(&format!("/api/v1/trolleys/{n}/bill/scans"));
        let cashier = app.cashier();
        let pay = Payer::of(&app);
        let reported = reported.clone();
        runs.spawn(async move {
            // Checkouts spread over one simulated minute (15 s at 4× speed).
            let wait = Duration::from_millis(500 * k as u64);
            let ((phases, till), _) = tokio::join!(
                drive(
                    ws,
                    n as u32,
                    Some(start),
                    |p| p == "paid",
                    Duration::from_secs(300),
                    |p, till| {
                        (p == "at_till").then(|| {
                            let pay = pay.clone();
                            tokio::spawn(async move { pay.card(n, till.expect("at a till")).await })
                        })
                    },
                    Some(reported.clone()),
                ),
                async {
                    tokio::time::sleep(wait).await;
                    let p = demo::catalogue()
                        .into_iter()
                        .find(|p| p.name == "Bananas")
                        .unwrap();
                    let code = demo::code_to_scan(&p, &demo::label_layouts(), 1180).unwrap();
                    let r = http
                        .post(&url)
                        .bearer_auth(&cashier)
                        .json(&json!({"scan_id": format!("t{n}"), "code": code.short_form()}))
                        .send()
                        .await
                        .unwrap();
                    assert_eq!(r.status(), 201);
                    let r = http
                        .post(url.replace("/bill/scans", "/checkout"))
                        .bearer_auth(&cashier)
                        .send()
                        .await
                        .unwrap();
                    assert_eq!(r.status(), 200);
                }
            );
            // The socket is closed: the server moves the trolley again.
            reported.lock().unwrap().remove(&(n as u32));
            (n, phases, till)
        });
    }
    let mut tills = std::collections::BTreeSet::new();
    while let Some(r) = runs.join_next().await {
        let Ok((n, phases, till)) = r else {
            panic!("a trolley run failed: {r:?}\n{}", fleet_dump(&fleet).await);
        };
        assert!(in_trip_order(&phases), "trolley {n}: {phases:?}");
        for p in ["to_queue", "at_till", "paid"] {
            assert!(phases.iter().any(|s| s == p), "trolley {n}: {phases:?}");
        }
        tills.insert(till.expect("a till"));
    }
    let paid = started.elapsed();
    // Paid, their sockets closed: the server drives them all on to the pickup bay, out of the
    // lanes and past the queues, still watched.
    let numbers: Vec<u32> = tokens.keys().map(|&n| n as u32).collect();
    let end = Instant::now() + Duration::from_secs(300);
    loop {
        let snap = fleet.snapshot().await.unwrap();
        let parked = numbers.iter().all(|n| {
            snap.trolleys
                .iter()
                .any(|t| t.number == *n && t.phase.phase == Some(TripPhase::ReadyForPickup))
        });
        if parked {
            break;
        }
        if Instant::now() > end || watcher.is_finished() {
            panic!(
                "not every trolley reached the pickup bay within 300 s of being paid\n{}",
                fleet_dump(&fleet).await
            );
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    done.cancel();
    assert!(
        tills.len() >= 2,
        "30 trolleys all sent to one till: {tills:?}"
    );
    let (pair, shelf, person) = watcher.await.expect("no trolley touched anything");
    let stuck = stucks.await.unwrap();
    eprintln!(
        "30 trolleys paid after {:.0} s, at the pickup bay after {:.0} s; closest: trolleys \
         {pair:.3} m, shelves {shelf:.3} m, people {person:.3} m; tills used {tills:?}; \
         stuck alerts {stuck:?}",
        paid.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
}

on_both!(closing_a_till_with_a_queue_sends_it_to_the_others);

async fn closing_a_till_with_a_queue_sends_it_to_the_others(app: TestApp) {
    let mut dash = Ws::connect(&app, "/api/v1/dashboard/ws", Some(&app.cashier()))
        .await
        .unwrap();
    let mut board = Ws::connect(&app, "/api/v1/display/ws", None).await.unwrap();
    assert_eq!(dash.next().await["type"], "snapshot");
    assert_eq!(board.next().await["type"], "board");
    // Nine trolleys check out: each till gets a queue.
    let mut till_of = BTreeMap::new();
    for n in 1..=9 {
        till_of.insert(
            n,
            fill_and_check_out(&app, n).await["trip"]["till"]
                .as_u64()
                .unwrap(),
        );
    }
    let closing = *till_of.values().next().unwrap();
    let queued: Vec<i64> = till_of
        .iter()
        .filter(|(_, t)| **t == closing)
        .map(|(n, _)| *n)
        .collect();
    assert!(queued.len() >= 2, "{till_of:?}");
    let r = app
        .post(
            &format!("/api/v1/tills/{closing}/close"),
            &app.cashier(),
            json!({}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    // (trolley, to): where each queued trolley went.
    let moved: Vec<(u64, u64)> = r.body["moved"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| (m["trolley"].as_u64().unwrap(), m["to"].as_u64().unwrap()))
        .collect();
    assert!(!moved.is_empty(), "closing till {closing} moved nobody");
    // The board shows it closed, with nobody waiting, and the moved trolleys elsewhere.
    let deadline = Instant::now() + WAIT;
    loop {
        assert!(
            Instant::now() < deadline,
            "the board never showed the closed till"
        );
        let b = board.next_of("board").await;
        let tills = b["tills"].as_array().unwrap();
        let closed = tills.iter().find(|t| t["id"] == closing).unwrap();
        let elsewhere = moved.iter().all(|&(n, t)| {
            t != closing
                && tills.iter().any(|x| {
                    x["id"] == t
                        && (x["serving"] == json!(n)
                            || x["queue"].as_array().unwrap().contains(&json!(n)))
                })
        });
        if closed["open"] == false && closed["queue"].as_array().unwrap().is_empty() && elsewhere {
            break;
        }
    }
    // A new dashboard's snapshot has the nine submitted bills.
    let bills = snapshot_bills(&app).await;
    assert_eq!(bills.len(), 9, "{bills:?}");
    assert!(
        bills
            .iter()
            .all(|b| b["state"] == "submitted" && b["item_count"] == 1)
    );
    // The dashboard heard of each move as a phase with its new till.
    let mut told: BTreeMap<u64, u64> = BTreeMap::new();
    let deadline = Instant::now() + WAIT;
    while moved.iter().any(|(n, t)| told.get(n) != Some(t)) {
        assert!(
            Instant::now() < deadline,
            "moves not told: {told:?} {moved:?}"
        );
        let p = dash.next_of("phase").await;
        if let Some(t) = p["till"].as_u64() {
            told.insert(p["trolley"].as_u64().unwrap(), t);
        }
    }
}

/// A dashboard that connects now sees every bill with something on it in its snapshot.
async fn snapshot_bills(app: &TestApp) -> Vec<Value> {
    let mut dash = Ws::connect(app, "/api/v1/dashboard/ws", Some(&app.cashier()))
        .await
        .unwrap();
    let snap = dash.next().await;
    assert_eq!(snap["type"], "snapshot");
    snap["bills"].as_array().unwrap().clone()
}

on_both!(a_trolley_whose_pose_goes_stale_is_stopped_and_raised);

async fn a_trolley_whose_pose_goes_stale_is_stopped_and_raised(app: TestApp) {
    let app = restart_with(app, &[("TILLWAY_POSE_STALE_MS", "400")]).await;
    let mut dash = Ws::connect(&app, "/api/v1/dashboard/ws", Some(&app.cashier()))
        .await
        .unwrap();
    assert_eq!(dash.next().await["type"], "snapshot");
    let mut ws = Ws::connect(&app, "/api/v1/trolleys/8/ws", Some(&app.trolley(8)))
        .await
        .unwrap();
    let start = fleet(&app).trolley(8).await.unwrap().pose;
    ws.send(json!({"type": "pose", "x": start.x, "y": start.y, "heading_rad": 0.0}))
        .await;
    // Silent from now on: told to stop, and the dashboard raises it.
    assert_eq!(ws.next_of("stop").await, json!({"type": "stop"}));
    let alert = dash.next_of("alert").await;
    assert_eq!(
        alert,
        json!({"type": "alert", "trolley": 8, "kind": "stale_pose"})
    );
    assert!(fleet(&app).trolley(8).await.unwrap().stopped);
    // A fresh pose: moving again.
    ws.send(json!({"type": "pose", "x": start.x, "y": start.y, "heading_rad": 0.0}))
        .await;
    assert_eq!(ws.next_of("resume").await, json!({"type": "resume"}));
    let alert = dash.next_of("alert").await;
    assert_eq!(
        alert,
        json!({"type": "alert", "trolley": 8, "kind": "pose_recovered"})
    );
}

// --- trolley-socket protocols 1 and 2 ------------------------------------------------------

/// Reads trolley socket `ws` as its device, answering every `clock` with the fleet's clock +
/// `offset_ms` when `offset_ms` is given (protocol 2; else never: protocol 1) and every
/// waypoint with a pose there (stamped `t_ms` on the device's clock in protocol 2), until
/// `want` waypoints came; those waypoints (each with `_received_ms`, the fleet's clock when it
/// was read), and the `clock` messages seen. An `error` or a `stop` fails the test.
async fn as_device(
    ws: &mut Ws,
    fleet: &Fleet,
    offset_ms: Option<i64>,
    want: usize,
) -> (Vec<Value>, usize) {
    let (mut waypoints, mut clocks) = (Vec::new(), 0);
    let deadline = Instant::now() + Duration::from_secs(30);
    while waypoints.len() < want {
        assert!(
            Instant::now() < deadline,
            "{} waypoints, {clocks} clocks",
            waypoints.len()
        );
        let m = ws.next().await;
        match m["type"].as_str().unwrap() {
            "clock" => {
                clocks += 1;
                if let Some(o) = offset_ms {
                    let device_ms = fleet.now_ms() as i64 + o;
                    ws.send(json!({"type": "clock", "server_ms": m["server_ms"], "device_ms": device_ms}))
                        .await;
                }
            }
            "waypoint" => {
                let mut pose = json!({"type": "pose", "x": m["x"], "y": m["y"],
                    "heading_rad": 0.0, "speed_mps": m["speed_mps"]});
                if let Some(o) = offset_ms {
                    pose["t_ms"] = json!(fleet.now_ms() as i64 + o);
                }
                ws.send(pose).await;
                let mut m = m;
                m["_received_ms"] = json!(fleet.now_ms());
                waypoints.push(m);
            }
            "error" | "stop" => panic!("{m}"),
            _ => {}
        }
    }
    (waypoints, clocks)
}

on_both!(a_protocol_1_device_is_served_as_before);

/// A device that never answers a `clock`: its poses are taken (a `t_ms` too, ignored without a
/// clock to read it by), its waypoints carry neither a plan nor an offset.
async fn a_protocol_1_device_is_served_as_before(app: TestApp) {
    let fleet = fleet(&app);
    let mut ws = Ws::connect(&app, "/api/v1/trolleys/5/ws", Some(&app.trolley(5)))
        .await
        .unwrap();
    assert_eq!(ws.next().await["type"], "phase");
    let start = fleet.trolley(5).await.unwrap().pose;
    ws.send(json!({"type": "pose", "x": start.x + 0.5, "y": start.y, "heading_rad": 0.0}))
        .await;
    ws.send(
        json!({"type": "pose", "x": start.x + 0.5, "y": start.y, "heading_rad": 0.0, "t_ms": 12}),
    )
    .await;
    fill_and_check_out(&app, 5).await;
    let (waypoints, clocks) = as_device(&mut ws, &fleet, None, 30).await;
    assert!(clocks >= 1, "a clock follows the first phase and waypoint");
    for wp in &waypoints {
        assert!(
            wp.get("plan").is_none() && wp.get("clock_offset_ms").is_none(),
            "{wp}"
        );
    }
    // The poses drove it: the device's, not the server's simulation.
    let view = fleet.trolley(5).await.unwrap();
    assert!(view.device && !view.stopped, "{view:?}");
    let last = waypoints.last().unwrap();
    let (dx, dy) = (
        f64::from(view.pose.x) - last["x"].as_f64().unwrap(),
        f64::from(view.pose.y) - last["y"].as_f64().unwrap(),
    );
    assert!(dx.hypot(dy) < 1.0, "{view:?} vs {last}");
}

on_both!(a_protocol_2_device_gets_plans_and_its_clock_offset);

/// A device that answers the `clock` and stamps its poses: its waypoints carry the server's
/// estimate of its clock offset and the plan ahead; an answer to no `clock` is refused.
async fn a_protocol_2_device_gets_plans_and_its_clock_offset(app: TestApp) {
    const OFFSET_MS: i64 = -3_600_000;
    let fleet = fleet(&app);
    let tick = fleet.config().tick_ms as f64;
    let mut ws = Ws::connect(&app, "/api/v1/trolleys/5/ws", Some(&app.trolley(5)))
        .await
        .unwrap();
    assert_eq!(ws.next().await["type"], "phase");
    // The first clock follows the phase (and a waypoint, if it has one): answered at once.
    let clock = ws.next_of("clock").await;
    let now = fleet.now_ms();
    let device_ms = now as i64 + OFFSET_MS;
    // The way here took this long (reading, and checking the messages against api.yaml).
    let there_ms = (now - clock["server_ms"].as_u64().unwrap()) as i64;
    ws.send(json!({"type": "clock", "server_ms": clock["server_ms"], "device_ms": device_ms}))
        .await;
    // An answer to no clock of this socket, and one answered twice, are refused.
    ws.send(json!({"type": "clock", "server_ms": 1, "device_ms": 2}))
        .await;
    ws.send(json!({"type": "clock", "server_ms": clock["server_ms"], "device_ms": device_ms}))
        .await;
    let e = ws.next_of("error").await;
    assert!(
        e["detail"].as_str().unwrap().contains("server_ms 1 "),
        "{e}"
    );
    let e = ws.next_of("error").await;
    let echoed = format!("server_ms {} ", clock["server_ms"]);
    assert!(e["detail"].as_str().unwrap().contains(&echoed), "{e}");
    let start = fleet.trolley(5).await.unwrap().pose;
    ws.send(json!({"type": "pose", "x": start.x, "y": start.y, "heading_rad": 0.0}))
        .await;
    fill_and_check_out(&app, 5).await;
    let (waypoints, _) = as_device(&mut ws, &fleet, Some(OFFSET_MS), 40).await;
    // A stamp far off the clock is no error (the pose counts as unstamped).
    ws.send(json!({"type": "pose", "x": start.x, "y": start.y, "heading_rad": 0.0, "t_ms": 0}))
        .await;
    let first = waypoints
        .iter()
        .position(|w| w.get("plan").is_some())
        .expect("a waypoint with a plan");
    assert!(
        first < 3,
        "plans from the first ticks after the answer, not {first}"
    );
    // The way back took at most until the first waypoint with an offset was read. The estimate
    // is `(there − back)/2` off the truth, whatever the two (NTP's bound); 1 ms more for
    // whole milliseconds on both ends.
    let back_ms = waypoints
        .iter()
        .find(|w| w.get("clock_offset_ms").is_some())
        .map(|w| w["_received_ms"].as_u64().unwrap() - now)
        .expect("an offset") as i64;
    for wp in &waypoints[first..] {
        let offset = wp["clock_offset_ms"]
            .as_i64()
            .expect("an offset with each plan");
        let error = offset - OFFSET_MS;
        assert!(
            (-back_ms / 2 - 1..=there_ms / 2 + 1).contains(&error),
            "{offset}: {there_ms} ms there, at most {back_ms} ms back"
        );
        let plan = wp["plan"]
            .as_array()
            .expect("a plan with every later waypoint");
        let t = |i: usize| plan[i]["t_ms"].as_f64().unwrap();
        assert_eq!(t(0), wp["t_ms"].as_f64().unwrap() + tick, "{wp}");
        assert_eq!((&plan[0]["x"], &plan[0]["y"]), (&wp["x"], &wp["y"]), "{wp}");
        assert!((1..plan.len()).all(|i| t(i) > t(i - 1)), "{wp}");
        assert!(t(plan.len() - 1) - t(0) >= 1_000.0, "{wp}");
    }
    assert!(!fleet.trolley(5).await.unwrap().stopped);
}

on_both!(a_dashboard_that_never_reads_does_not_delay_a_trolleys_waypoints);

async fn a_dashboard_that_never_reads_does_not_delay_a_trolleys_waypoints(app: TestApp) {
    let app = restart_with(
        app,
        &[("TILLWAY_SIM_SPEED", "2"), ("TILLWAY_TICK_MS", "50")],
    )
    .await;
    // A dashboard with a tiny receive window that never reads: the server's writes to it block.
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.set_recv_buffer_size(1024).unwrap();
    let stream = sock.connect(app.addr).await.unwrap();
    let mut req = format!("ws://{}/api/v1/dashboard/ws", app.addr)
        .into_client_request()
        .unwrap();
    req.headers_mut().insert(
        "authorization",
        format!("Bearer {}", app.cashier()).parse().unwrap(),
    );
    let (stuck, _) = tokio_tungstenite::client_async(req, stream).await.unwrap();
    // A working dashboard too: it keeps up.
    let mut dash = Ws::connect(&app, "/api/v1/dashboard/ws", Some(&app.cashier()))
        .await
        .unwrap();
    assert_eq!(dash.next().await["type"], "snapshot");
    // Ten server-driven trolleys fill the event stream, trolley 11 follows its waypoints.
    for n in 1..=10 {
        fill_and_check_out(&app, n).await;
    }
    let mut ws = Ws::connect(&app, "/api/v1/trolleys/11/ws", Some(&app.trolley(11)))
        .await
        .unwrap();
    let start = fleet(&app).trolley(11).await.unwrap().pose;
    ws.send(json!({"type": "pose", "x": start.x, "y": start.y, "heading_rad": 0.0}))
        .await;
    fill_and_check_out(&app, 11).await;
    let mut arrivals = Vec::new();
    let mut at = [f64::from(start.x), f64::from(start.y)];
    let until = Instant::now() + Duration::from_secs(8);
    while Instant::now() < until {
        let m = ws.next().await;
        if m["type"] == "waypoint" {
            arrivals.push(Instant::now());
            at = [m["x"].as_f64().unwrap(), m["y"].as_f64().unwrap()];
        }
        ws.send(json!({"type": "pose", "x": at[0], "y": at[1], "heading_rad": 0.0}))
            .await;
        // Keep the good dashboard read (its messages are checked on the way).
        while let Ok(Ok(_)) = timeout(Duration::from_millis(1), dash.recv()).await {}
    }
    let gaps: Vec<Duration> = arrivals.windows(2).map(|w| w[1] - w[0]).collect();
    let worst = gaps.iter().max().copied().unwrap_or_default();
    // 8 s at 20 Hz is 160 ticks; a generous floor for a busy machine.
    assert!(
        arrivals.len() >= 40,
        "only {} waypoints in 8 s",
        arrivals.len()
    );
    assert!(
        worst < Duration::from_secs(2),
        "a waypoint gap of {worst:?}"
    );
    drop(stuck);
}

/// Each till's line as the board shows it: the trolley served, then the queue, head first.
async fn lines_on_the_board(app: &TestApp) -> BTreeMap<u64, Vec<u64>> {
    let mut board = Ws::connect(app, "/api/v1/display/ws", None).await.unwrap();
    let b = board.next_of("board").await;
    b["tills"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            let line = t["serving"]
                .as_u64()
                .into_iter()
                .chain(
                    t["queue"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|q| q.as_u64().unwrap()),
                )
                .collect();
            (t["id"].as_u64().unwrap(), line)
        })
        .collect()
}

on_both!(a_restart_with_trolleys_in_the_queue_keeps_them_there);

async fn a_restart_with_trolleys_in_the_queue_keeps_them_there(app: TestApp) {
    let settings = [("TILLWAY_SIM_SPEED", "4"), ("TILLWAY_TICK_MS", "50")];
    let app = restart_with(app, &settings).await;
    for n in 1..=7 {
        fill_and_check_out(&app, n).await;
    }
    // Until every one of them has reached its queue (or, at its head, its till).
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let snap = fleet(&app).snapshot().await.unwrap();
        let waiting = snap
            .trolleys
            .iter()
            .filter(|t| {
                use tillway::domain::trip::TripPhase::*;
                matches!(t.phase.phase, Some(Queued | ToTill | AtTill))
            })
            .count();
        if waiting == 7 {
            break;
        }
        assert!(Instant::now() < deadline, "only {waiting} of 7 queued");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let before = lines_on_the_board(&app).await;
    assert!(
        before.values().filter(|l| l.len() >= 2).count() >= 1,
        "{before:?}"
    );
    let mut phases = BTreeMap::new();
    for n in 1..=7u32 {
        let info = fleet(&app).trolley(n).await.unwrap().phase;
        phases.insert(n, (info.till, info.queue_position));
    }
    let db = app.stop().await;
    let app = TestApp::start_on(db, &settings).await;
    assert_eq!(lines_on_the_board(&app).await, before);
    // Each trolley's own socket opens with its trip as it was: same till, same place.
    for n in 1..=7i64 {
        let mut ws = Ws::connect(
            &app,
            &format!("/api/v1/trolleys/{n}/ws"),
            Some(&app.trolley(n)),
        )
        .await
        .unwrap();
        let first = ws.next().await;
        assert_eq!(first["type"], "phase");
        let (till, place) = phases[&(n as u32)];
        assert_eq!(
            first["till"].as_u64(),
            till.map(u64::from),
            "trolley {n}: {first}"
        );
        let got = first["queue_position"].as_u64();
        assert!(
            got <= place.map(u64::from),
            "trolley {n} lost its place: {first}, was {place:?}"
        );
    }
}

on_both!(the_board_tells_each_queued_trolley_its_wait);

/// Under each till the board lists the queued trolleys with their estimated waits: in queue
/// order, never shorter for a trolley further back, and those of `GET /api/v1/tills` in whole
/// minutes, rounded up (at most a minute less: the board counts down the time the trolley at
/// the till has been there since it saw it arrive). Numbers and minutes only.
async fn the_board_tells_each_queued_trolley_its_wait(app: TestApp) {
    let mut board = Ws::connect(&app, "/api/v1/display/ws", None).await.unwrap();
    assert_eq!(board.next().await["type"], "board");
    for n in 1..=9 {
        fill_and_check_out(&app, n).await;
    }
    let deadline = Instant::now() + WAIT;
    loop {
        assert!(
            Instant::now() < deadline,
            "the board never showed the queues with their waits"
        );
        let b = board.next_of("board").await;
        let rest = app.get("/api/v1/tills", &app.cashier()).await;
        assert_eq!(rest.status, 200, "{}", rest.text);
        let tills = b["tills"].as_array().unwrap();
        let same = tills.iter().all(|t| {
            let r = rest
                .body
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["id"] == t["id"]);
            r.is_some_and(|r| {
                let queued: Vec<&Value> = r["queue"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|q| &q["trolley"])
                    .collect();
                r["serving"] == t["serving"]
                    && queued == t["queue"].as_array().unwrap().iter().collect::<Vec<_>>()
            })
        });
        let longest = tills
            .iter()
            .map(|t| t["queue"].as_array().unwrap().len())
            .max()
            .unwrap_or(0);
        if !same || longest < 2 {
            continue;
        }
        for t in tills {
            let r = rest
                .body
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["id"] == t["id"])
                .unwrap();
            let queue = t["queue"].as_array().unwrap();
            let waits = t["waits"].as_array().unwrap();
            assert_eq!(waits.len(), queue.len(), "{t}");
            let mut before = 0;
            for ((w, q), r) in waits.iter().zip(queue).zip(r["queue"].as_array().unwrap()) {
                assert_eq!(&w["trolley"], q, "{t}");
                let minutes = w["minutes"].as_u64().unwrap();
                let rest_minutes = r["estimated_wait_ms"].as_u64().unwrap().div_ceil(60_000);
                assert!(
                    minutes <= rest_minutes && minutes + 1 >= rest_minutes,
                    "board {minutes} min, GET /api/v1/tills {rest_minutes} min: {t}"
                );
                assert!(minutes >= before, "a trolley further back waits less: {t}");
                before = minutes;
            }
        }
        // Someone waits behind a bill: a wait of a minute or more shows.
        assert!(
            tills
                .iter()
                .flat_map(|t| t["waits"].as_array().unwrap())
                .any(|w| w["minutes"].as_u64().unwrap() >= 1),
            "{b}"
        );
        break;
    }
}
