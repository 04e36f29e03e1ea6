//! Security headers, the Origin check, CORS only where configured, and the overload answers:
//! per-caller 429, in-flight 503, JSON nesting 400 — each a problem+json with its reason.

use std::time::Duration;

use serde_json::json;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::sessions::login;
use crate::support::{TestApp, on_both};

on_both!(
    every_response_carries_the_security_headers,
    foreign_origins_may_not_write_with_the_cookie_or_open_websockets,
    cors_headers_only_for_configured_origins,
    a_caller_over_its_rate_gets_429,
    past_the_in_flight_limit_the_answer_is_503_at_once,
    json_nested_too_deep_is_400,
);

async fn every_response_carries_the_security_headers(app: TestApp) {
    for (path, token) in [
        ("/api/v1/health", None),
        ("/", None),
        ("/api/v1/trolleys/1/bill", None),
        ("/api/v1/trolleys/1/bill", Some(app.cashier())),
        ("/api/v1/nothing-here", None),
    ] {
        let mut req = app.http.get(app.url(path));
        if let Some(t) = &token {
            req = req.bearer_auth(t);
        }
        let res = req.send().await.unwrap();
        let h = res.headers();
        let csp = h["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("script-src 'self'"), "{path}: {csp}");
        assert!(!csp.contains("unsafe-inline"), "{path}: {csp}");
        assert!(csp.contains("frame-ancestors 'none'"), "{path}: {csp}");
        assert_eq!(h["x-frame-options"], "DENY", "{path}");
        assert_eq!(h["x-content-type-options"], "nosniff", "{path}");
        assert_eq!(h["referrer-policy"], "no-referrer", "{path}");
        assert!(h.get("access-control-allow-origin").is_none(), "{path}");
    }
}

async fn with_cookie_from(
    app: &TestApp,
    method: &str,
    path: &str,
    secret: &str,
    origin: &str,
) -> crate::support::Reply {
    let res = app
        .http
        .request(method.parse().unwrap(), app.url(path))
        .header("cookie", format!("tillway_session={secret}"))
        .header("origin", origin)
        .send()
        .await
        .unwrap();
    app.finish(method, path, res).await
}

async fn foreign_origins_may_not_write_with_the_cookie_or_open_websockets(app: TestApp) {
    let secret = login(&app).await;
    let current = "/api/v1/sessions/current";
    let r = with_cookie_from(&app, "DELETE", current, &secret, "http://evil.example").await;
    assert_eq!(r.status, 403, "{}", r.text);
    assert!(r.body["detail"].as_str().unwrap().contains("evil.example"));
    assert_eq!(
        app.get(current, &secret).await.status,
        200,
        "still logged in"
    );
    // Reading with the cookie from anywhere is not refused here (CORS keeps the answer
    // from a foreign page); a bearer token is not sent by browsers on their own.
    let r = with_cookie_from(&app, "GET", current, &secret, "http://evil.example").await;
    assert_eq!(r.status, 200);
    let res = app
        .http
        .post(app.url("/api/v1/trolleys/3/checkout"))
        .bearer_auth(&secret)
        .header("origin", "http://evil.example")
        .send()
        .await
        .unwrap();
    let r = app.finish("POST", "/api/v1/trolleys/3/checkout", res).await;
    assert!(r.status != 403 && r.status < 500, "{}", r.text);
    // A WebSocket upgrade from a foreign page is refused before the upgrade.
    let res = app
        .http
        .get(app.url("/api/v1/display/ws"))
        .header("connection", "upgrade")
        .header("upgrade", "websocket")
        .header("sec-websocket-version", "13")
        .header("sec-websocket-key", "dGhlIHNhbXBsZSBub25jZQ==")
        .header("origin", "http://evil.example")
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 403);
    assert_eq!(res.headers()["content-type"], "application/problem+json");
    // The server's own origin passes.
    let own = format!("http://{}", app.addr);
    let r = with_cookie_from(&app, "DELETE", current, &secret, &own).await;
    assert_eq!(r.status, 204, "{}", r.text);

    let db = app.stop().await;
    let app = TestApp::start_on(db, &[("TILLWAY_ALLOWED_ORIGINS", "https://ops.example")]).await;
    let secret = login(&app).await;
    let r = with_cookie_from(&app, "DELETE", current, &secret, "https://other.example").await;
    assert_eq!(r.status, 403);
    let r = with_cookie_from(&app, "DELETE", current, &secret, "https://ops.example").await;
    assert_eq!(r.status, 204, "an allowed origin passes: {}", r.text);
    // And so do its WebSockets.
    for (origin, status) in [("https://ops.example", 101), ("https://other.example", 403)] {
        let res = app
            .http
            .get(app.url("/api/v1/display/ws"))
            .header("connection", "upgrade")
            .header("upgrade", "websocket")
            .header("sec-websocket-version", "13")
            .header("sec-websocket-key", "dGhlIHNhbXBsZSBub25jZQ==")
            .header("origin", origin)
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), status, "a WebSocket from {origin}");
    }
}

async fn preflight(app: &TestApp, origin: &str) -> reqwest::Response {
    app.http
        .request(reqwest::Method::OPTIONS, app.url("/api/v1/trolleys/1/bill"))
        .header("origin", origin)
        .header("access-control-request-method", "GET")
        .header("access-control-request-headers", "authorization")
        .send()
        .await
        .unwrap()
}

async fn cors_headers_only_for_configured_origins(app: TestApp) {
    let res = preflight(&app, "http://pos.example").await;
    assert!(res.headers().get("access-control-allow-origin").is_none());
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[("TILLWAY_CORS_ORIGINS", "http://pos.example")]).await;
    let res = preflight(&app, "http://pos.example").await;
    assert!(res.status().is_success(), "{}", res.status());
    assert_eq!(
        res.headers()["access-control-allow-origin"],
        "http://pos.example"
    );
    let methods = res.headers()["access-control-allow-methods"]
        .to_str()
        .unwrap();
    assert!(methods.contains("POST"), "{methods}");
    let res = preflight(&app, "http://evil.example").await;
    assert!(res.headers().get("access-control-allow-origin").is_none());
    let res = app
        .http
        .get(app.url("/api/v1/trolleys/1/bill"))
        .bearer_auth(app.cashier())
        .header("origin", "http://pos.example")
        .send()
        .await
        .unwrap();
    assert_eq!(
        res.headers()["access-control-allow-origin"],
        "http://pos.example"
    );
    assert!(
        res.headers()
            .get("access-control-allow-credentials")
            .is_none(),
        "no cookies cross-origin"
    );
    let r = app.finish("GET", "/api/v1/trolleys/1/bill", res).await;
    assert_eq!(r.status, 200);
}

async fn a_caller_over_its_rate_gets_429(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[("TILLWAY_DEVICE_RATE_PER_S", "1")]).await;
    let scanner = app.scanner(1);
    let mut limited = None;
    for _ in 0..8 {
        let res = app
            .http
            .get(app.url("/api/v1/trolleys/1/bill"))
            .bearer_auth(&scanner)
            .send()
            .await
            .unwrap();
        let retry = res.headers().get("retry-after").cloned();
        let r = app.finish("GET", "/api/v1/trolleys/1/bill", res).await;
        if r.status == 429 {
            limited = Some((r, retry));
            break;
        }
        assert_eq!(r.status, 200, "{}", r.text);
    }
    let (r, retry) = limited.expect("a burst of 2 at 1/s: 8 quick requests hit the limit");
    let s: u64 = retry.unwrap().to_str().unwrap().parse().unwrap();
    assert!(s >= 1);
    assert!(
        r.body["detail"]
            .as_str()
            .unwrap()
            .contains("requests a second"),
        "{}",
        r.text
    );
    // The limit is per caller: another device is not held back.
    let r = app.get("/api/v1/trolleys/2/bill", &app.scanner(2)).await;
    assert_eq!(r.status, 200, "{}", r.text);
}

async fn past_the_in_flight_limit_the_answer_is_503_at_once(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[("TILLWAY_MAX_IN_FLIGHT", "1")]).await;
    // One request in flight: its handler waits for a body that comes slowly. It holds the one
    // slot only once the server answered it nothing within a moment: on a busy machine another
    // request (the pool's, a probe) may have held the slot as it arrived, and then it was the
    // one shed; so try again with a fresh connection until it is held.
    let head = format!(
        "POST /api/v1/trolleys HTTP/1.1\r\nHost: {}\r\nAuthorization: Bearer {}\r\n\
         Content-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"num",
        app.addr,
        app.admin()
    );
    let hold_deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    let slow = loop {
        let mut slow = tokio::net::TcpStream::connect(app.addr).await.unwrap();
        slow.write_all(head.as_bytes()).await.unwrap();
        let mut buf = [0u8; 256];
        match tokio::time::timeout(Duration::from_millis(300), slow.read(&mut buf)).await {
            Err(_) => break slow,
            Ok(answered) => assert!(
                tokio::time::Instant::now() < hold_deadline,
                "the slow request never held the slot: {answered:?} {}",
                String::from_utf8_lossy(&buf)
            ),
        }
    };
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    let shed = loop {
        let started = tokio::time::Instant::now();
        let res = app
            .http
            .get(app.url("/api/v1/health"))
            .send()
            .await
            .unwrap();
        let took = started.elapsed();
        let retry = res.headers().get("retry-after").cloned();
        let r = app.finish("GET", "/api/v1/health", res).await;
        if r.status == 503 {
            assert!(
                took < Duration::from_secs(5),
                "shed at once, not queued: {took:?}"
            );
            assert_eq!(retry.expect("Retry-After"), "1");
            break r;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "never shed: {}",
            r.text
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(shed.body.get("detail").is_none(), "5xx carry no detail");
    drop(slow);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    loop {
        let r = app.call("GET", "/api/v1/health", None, None).await;
        if r.status == 200 {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "the slot never came back"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn json_nested_too_deep_is_400(app: TestApp) {
    let admin = app.admin();
    let deep = format!(
        "{{\"number\": 30, \"x\": {}0{}}}",
        "[".repeat(40),
        "]".repeat(40)
    );
    let r = app
        .call_raw(
            "POST",
            "/api/v1/trolleys",
            Some(&admin),
            "application/json",
            deep.into_bytes(),
        )
        .await;
    assert_eq!(r.status, 400, "{}", r.text);
    assert!(
        r.body["detail"]
            .as_str()
            .unwrap()
            .contains("nested deeper than 32"),
        "{}",
        r.text
    );
    // Moderate nesting reaches the usual checks (here: an unknown field, 422).
    let r = app
        .post(
            "/api/v1/trolleys",
            &admin,
            json!({"number": 30, "x": [[[[1]]]]}),
        )
        .await;
    assert_eq!(r.status, 422, "{}", r.text);
}
