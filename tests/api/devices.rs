//! Devices, tokens and roles: 401 without or with an unknown token, 403 across trolleys.

use serde_json::json;

use crate::support::{TestApp, on_both};

on_both!(
    no_or_unknown_token_is_401,
    admin_makes_trolleys_and_devices,
    revoked_token_stops_at_once,
    scanner_is_bound_to_its_trolley,
    non_admin_cannot_administer,
    bad_device_requests_are_4xx,
);

async fn no_or_unknown_token_is_401(app: TestApp) {
    let r = app
        .call("GET", "/api/v1/products/4006381333931", None, None)
        .await;
    assert_eq!(r.status, 401);
    let r = app
        .call(
            "GET",
            "/api/v1/products/4006381333931",
            Some("tw_nope"),
            None,
        )
        .await;
    assert_eq!(r.status, 401);
    let r = app
        .call(
            "POST",
            "/api/v1/trolleys",
            Some(""),
            Some(json!({"number": 99})),
        )
        .await;
    assert_eq!(r.status, 401);
}

async fn admin_makes_trolleys_and_devices(app: TestApp) {
    let admin = app.admin();
    let r = app
        .post("/api/v1/trolleys", &admin, json!({"number": 21}))
        .await;
    assert_eq!(r.status, 201);
    assert_eq!(r.body["number"], 21);
    let r = app
        .post("/api/v1/trolleys", &admin, json!({"number": 21}))
        .await;
    assert_eq!(r.status, 409);
    // Beyond 32 bits the live store cannot count it: refused before anything is written.
    let r = app
        .post(
            "/api/v1/trolleys",
            &admin,
            json!({"number": 4_294_967_296_i64}),
        )
        .await;
    assert_eq!(r.status, 422, "{}", r.text);
    let r = app
        .post(
            "/api/v1/trolleys",
            &admin,
            json!({"number": 4_294_967_296_i64}),
        )
        .await;
    assert_eq!(r.status, 422, "nothing half-written (else 409): {}", r.text);
    let r = app
        .post(
            "/api/v1/devices",
            &admin,
            json!({"role": "scanner", "trolley": 21}),
        )
        .await;
    assert_eq!(r.status, 201);
    assert_eq!(r.body["role"], "scanner");
    assert_eq!(r.body["trolley"], 21);
    let token = r.body["token"].as_str().unwrap().to_owned();
    let r = app.get("/api/v1/trolleys/21/bill", &token).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let r = app
        .post("/api/v1/devices", &admin, json!({"role": "cashier"}))
        .await;
    assert_eq!(r.status, 201);
    assert!(r.body["trolley"].is_null());
}

async fn revoked_token_stops_at_once(app: TestApp) {
    let admin = app.admin();
    let r = app
        .post(
            "/api/v1/devices",
            &admin,
            json!({"role": "scanner", "trolley": 3}),
        )
        .await;
    let id = r.body["id"].as_i64().unwrap();
    let token = r.body["token"].as_str().unwrap().to_owned();
    assert_eq!(app.get("/api/v1/trolleys/3/bill", &token).await.status, 200);
    let r = app
        .call(
            "DELETE",
            &format!("/api/v1/devices/{id}"),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 204);
    assert_eq!(app.get("/api/v1/trolleys/3/bill", &token).await.status, 401);
    let r = app
        .call(
            "DELETE",
            &format!("/api/v1/devices/{id}"),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 404);
}

async fn scanner_is_bound_to_its_trolley(app: TestApp) {
    let s1 = app.scanner(1);
    assert_eq!(app.get("/api/v1/trolleys/1/bill", &s1).await.status, 200);
    let r = app.get("/api/v1/trolleys/2/bill", &s1).await;
    assert_eq!(r.status, 403);
    assert!(r.body["detail"].as_str().unwrap().contains("trolley 1"));
    let r = app
        .post(
            "/api/v1/trolleys/2/bill/scans",
            &s1,
            json!({"scan_id": "x1", "code": "4006381333931"}),
        )
        .await;
    assert_eq!(r.status, 403);
    let r = app
        .post("/api/v1/trolleys/2/checkout", &s1, json!({}))
        .await;
    assert_eq!(r.status, 403);
    let t1 = app.trolley(1);
    assert_eq!(app.get("/api/v1/trolleys/2/bill", &t1).await.status, 403);
    let cashier = app.cashier();
    assert_eq!(
        app.get("/api/v1/trolleys/2/bill", &cashier).await.status,
        200
    );
}

async fn non_admin_cannot_administer(app: TestApp) {
    for token in [app.cashier(), app.scanner(1), app.trolley(1)] {
        let r = app
            .post("/api/v1/trolleys", &token, json!({"number": 50}))
            .await;
        assert_eq!(r.status, 403);
        let r = app
            .post("/api/v1/devices", &token, json!({"role": "admin"}))
            .await;
        assert_eq!(r.status, 403);
        let r = app
            .call("DELETE", "/api/v1/devices/1", Some(&token), None)
            .await;
        assert_eq!(r.status, 403);
    }
}

async fn bad_device_requests_are_4xx(app: TestApp) {
    let admin = app.admin();
    let cases = [
        (json!({"role": "scanner"}), 422),
        (json!({"role": "admin", "trolley": 1}), 422),
        (json!({"role": "scanner", "trolley": 999}), 404),
        (json!({"role": "root"}), 422),
        (json!({"role": 5}), 400),
        (json!({}), 422),
        (json!({"role": "cashier", "extra": true}), 422),
    ];
    for (body, want) in cases {
        let r = app.post("/api/v1/devices", &admin, body.clone()).await;
        assert_eq!(r.status, want, "{body} → {}", r.text);
    }
    let r = app
        .call_raw(
            "POST",
            "/api/v1/devices",
            Some(&admin),
            "application/json",
            b"{\"role\":".to_vec(),
        )
        .await;
    assert_eq!(r.status, 400);
    let r = app
        .call_raw(
            "POST",
            "/api/v1/trolleys",
            Some(&admin),
            "text/plain",
            b"{}".to_vec(),
        )
        .await;
    assert_eq!(r.status, 415);
    let big = format!("{{\"number\": 1, \"pad\": \"{}\"}}", "x".repeat(100 * 1024));
    let r = app
        .call_raw(
            "POST",
            "/api/v1/trolleys",
            Some(&admin),
            "application/json",
            big.into_bytes(),
        )
        .await;
    assert_eq!(r.status, 413);
    let r = app
        .post("/api/v1/trolleys", &admin, json!({"number": -4}))
        .await;
    assert_eq!(r.status, 422);
    let r = app
        .call("DELETE", "/api/v1/devices/abc", Some(&admin), None)
        .await;
    assert_eq!(r.status, 400);
}
