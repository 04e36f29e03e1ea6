//! The WebSockets with real clients (tokio-tungstenite) against the real server: upgrades and
//! their refusals, every message checked against its schema in api.yaml, limits, keepalive and
//! shutdown, and issue 4's must-shows — a trolley that follows its waypoints from an aisle to the
//! till, 30 trolleys checking out at once, closing a till with a queue, a stale trolley, a
//! dashboard that never reads.

use std::time::Duration;

use futures::{SinkExt as _, StreamExt as _};
use serde_json::{Value, json};
use tillway::domain::demo;
use tillway::runtime::fleet::Fleet;
use tokio::net::TcpStream;
use tokio::time::{Instant, timeout};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

use crate::helpers::{TestApp, contract, on_both};

/// A network wait longer than this fails the test.
const WAIT: Duration = Duration::from_secs(15);

/// The templated route of a socket path.
fn route_of(path: &str) -> &'static str {
    if path.starts_with("/api/v1/trolleys/") {
        "/api/v1/trolleys/{n}/ws"
    } else if path.starts_with("/api/v1/dashboard") {
        "/api/v1/dashboard/ws"
    } else {
        "/api/v1/display/ws"
    }
}

fn escape(s: &str) -> String {
    s.replace('~', "~0")
        .replace('/', "~1")
        .replace('{', "%7B")
        .replace('}', "%7D")
}

/// The documented messages of a route: (index, direction, type, example).
fn documented(route: &str) -> Vec<(usize, String, String, Value)> {
    contract().doc["paths"][route]["get"]["x-websocket-messages"]
        .as_array()
        .unwrap_or_else(|| panic!("{route} has no x-websocket-messages"))
        .iter()
        .enumerate()
        .map(|(i, m)| {
            (
                i,
                m["direction"].as_str().unwrap().to_owned(),
                m["example"]["type"].as_str().unwrap().to_owned(),
                m["example"].clone(),
            )
        })
        .collect()
}

/// Panics unless `msg` is a documented server message of `route` and matches its schema.
fn check_server_message(route: &str, msg: &Value) {
    let kind = msg["type"]
        .as_str()
        .unwrap_or_else(|| panic!("no type: {msg}"));
    let (i, ..) = documented(route)
        .into_iter()
        .find(|(_, dir, t, _)| dir == "server" && t == kind)
        .unwrap_or_else(|| panic!("{route} sent an undocumented message: {msg}"));
    let pointer = format!(
        "#/paths/{}/get/x-websocket-messages/{i}/schema",
        escape(route)
    );
    let errors = contract().errors_at(&pointer, msg);
    assert!(
        errors.is_empty(),
        "{route}: a real message breaks its schema:\n{}\n{msg}",
        errors.join("\n")
    );
}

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
                escape(route)
            );
            let errors = contract().errors_at(&pointer, &example);
            assert!(errors.is_empty(), "{route} {kind}: {errors:?}");
            n += 1;
        }
    }
    assert!(n >= 20, "only {n} documented messages");
    // A schema that takes anything would make this test useless: it must refuse a stranger.
    let pointer = format!(
        "#/paths/{}/get/x-websocket-messages/0/schema",
        escape("/api/v1/trolleys/{n}/ws")
    );
    assert!(
        !contract()
            .errors_at(&pointer, &json!({"type": "phase", "surprise": 1}))
            .is_empty()
    );
}

/// A WebSocket client whose every server message is checked against api.yaml.
struct Ws {
    route: &'static str,
    inner: WebSocketStream<MaybeTlsStream<TcpStream>>,
}

/// What the server said when it ended the conversation.
#[derive(Debug, PartialEq)]
enum End {
    Closed(Option<u16>),
    Gone,
}

impl Ws {
    async fn connect(app: &TestApp, path: &str, token: Option<&str>) -> Result<Ws, u16> {
        let mut req = format!("ws://{}{}", app.addr, path)
            .into_client_request()
            .unwrap();
        if let Some(t) = token {
            req.headers_mut()
                .insert("authorization", format!("Bearer {t}").parse().unwrap());
        }
        match timeout(WAIT, tokio_tungstenite::connect_async(req))
            .await
            .expect("handshake within the wait")
        {
            Ok((inner, res)) => {
                assert_eq!(res.status(), 101);
                Ok(Ws {
                    route: route_of(path),
                    inner,
                })
            }
            Err(tokio_tungstenite::tungstenite::Error::Http(res)) => {
                let ct = res
                    .headers()
                    .get("content-type")
                    .map(|v| v.to_str().unwrap().to_owned());
                assert_eq!(ct.as_deref(), Some("application/problem+json"));
                Err(res.status().as_u16())
            }
            Err(e) => panic!("handshake failed: {e}"),
        }
    }

    /// The next JSON message (skipping pings), or how the conversation ended.
    async fn recv(&mut self) -> Result<Value, End> {
        loop {
            let m = timeout(WAIT, self.inner.next())
                .await
                .unwrap_or_else(|_| panic!("{}: nothing within {WAIT:?}", self.route));
            match m {
                Some(Ok(Message::Text(t))) => {
                    let v: Value = serde_json::from_str(&t).expect("JSON text");
                    check_server_message(self.route, &v);
                    return Ok(v);
                }
                Some(Ok(Message::Close(f))) => {
                    return Err(End::Closed(f.map(|f| u16::from(f.code))));
                }
                Some(Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_))) => {}
                Some(Ok(Message::Binary(_))) => panic!("binary frame from the server"),
                Some(Err(_)) | None => return Err(End::Gone),
            }
        }
    }

    async fn next(&mut self) -> Value {
        self.recv().await.expect("a message")
    }

    /// The next message of type `kind` (others skipped).
    async fn next_of(&mut self, kind: &str) -> Value {
        let deadline = Instant::now() + WAIT;
        loop {
            assert!(
                Instant::now() < deadline,
                "no {kind} message within {WAIT:?}"
            );
            let m = self.next().await;
            if m["type"] == kind {
                return m;
            }
        }
    }

    async fn send(&mut self, v: Value) {
        timeout(WAIT, self.inner.send(Message::Text(v.to_string().into())))
            .await
            .expect("send within the wait")
            .expect("send");
    }

    /// Reads until the server closes; its close code.
    async fn closed(&mut self) -> End {
        loop {
            match self.recv().await {
                Ok(_) => {}
                Err(end) => return end,
            }
        }
    }
}

fn fleet(app: &TestApp) -> Fleet {
    app.state
        .live
        .get()
        .expect("the demo store has a map")
        .clone()
}

/// Scans one product onto trolley `n`'s bill (checkout needs something to pay for).
async fn fill(app: &TestApp, n: i64) {
    let p = demo::catalogue()
        .into_iter()
        .find(|p| p.name == "Bananas")
        .expect("demo bananas");
    let code = demo::code_to_scan(&p, &demo::label_layouts(), 1180).unwrap();
    let r = app
        .post(
            &format!("/api/v1/trolleys/{n}/bill/scans"),
            &app.scanner(n),
            json!({"scan_id": format!("fill-{n}"), "code": code.short_form()}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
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

// --- messages, limits, keepalive, shutdown ---------------------------------------------------

on_both!(trolley_messages_are_taken_or_answered_with_an_error);

async fn trolley_messages_are_taken_or_answered_with_an_error(app: TestApp) {
    let mut ws = Ws::connect(&app, "/api/v1/trolleys/3/ws", Some(&app.trolley(3)))
        .await
        .unwrap();
    let first = ws.next().await;
    assert_eq!(first["type"], "phase");
    // Every documented client example is taken without an error (checkout aside: the bill is
    // empty, so it is refused with a reason).
    for (_, dir, kind, example) in documented("/api/v1/trolleys/{n}/ws") {
        if dir != "client" || kind == "button" {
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
    mut on_phase: impl FnMut(&str) -> Option<tokio::task::JoinHandle<()>>,
) -> Vec<String> {
    let mut phases: Vec<String> = Vec::new();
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
                        if phases.last() != Some(&p) {
                            phases.push(p.clone());
                            pending.extend(on_phase(&p));
                            if until(&p) {
                                for h in pending {
                                    let _ = h.await;
                                }
                                return phases;
                            }
                        }
                    }
                    "stop" => panic!("trolley {n} was stopped: its poses went stale"),
                    _ => {}
                }
            }
        }
        if let Some([x, y]) = at {
            ws.send(
                json!({"type": "pose", "x": x, "y": y, "heading_rad": heading, "speed_mps": speed}),
            )
            .await;
        }
    }
}

/// Whether `seen` follows the trip's order (each phase after the one before it).
fn in_trip_order(seen: &[String]) -> bool {
    const ORDER: [&str; 9] = [
        "shopping",
        "to_queue",
        "queued",
        "to_till",
        "at_till",
        "paid",
        "to_pickup",
        "ready_for_pickup",
        "released",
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
    let phases = drive(
        ws,
        6,
        Some([f64::from(aisle.x), f64::from(aisle.y)]),
        |p| p == "at_till",
        Duration::from_secs(120),
        |_| None,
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
