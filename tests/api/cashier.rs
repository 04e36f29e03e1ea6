//! The cashier dashboard's routes: a trolley's audit, its bill's log, cashier voids.

use serde_json::json;

use crate::support::demo::{adult, code, plain_products};
use crate::support::{TestApp, checkout, on_both, scan};

on_both!(
    audit_and_log_follow_the_bill,
    age_limited_products_ask_for_an_id_check,
    cashier_voids_take_one_unit_with_a_reason,
    audit_rules_come_from_the_setting,
    people_reported_by_sensors_are_listed,
);

async fn audit_and_log_follow_the_bill(app: TestApp) {
    let cashier = app.cashier();
    let p = plain_products();
    let r = app.get("/api/v1/trolleys/3/audit", &cashier).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["decision"], "ready");
    assert_eq!(r.body["bill_id"], serde_json::Value::Null);
    let r = app.get("/api/v1/trolleys/3/bill/log", &cashier).await;
    assert_eq!(r.body["entries"], json!([]));

    assert_eq!(scan(&app, 3, "a1", &code(&p[0]), Some(2)).await.status, 201);
    assert_eq!(scan(&app, 3, "a2", &code(&p[1]), Some(5)).await.status, 201);
    let r = app.get("/api/v1/trolleys/3/audit", &cashier).await;
    assert_eq!(r.body["decision"], "ready", "{}", r.text);

    // A code the catalogue does not know, then a customer void: both ask for a sample of 3.
    assert_eq!(
        scan(&app, 3, "a3", "5901234123457", Some(1)).await.status,
        404
    );
    let r = app
        .post(
            "/api/v1/trolleys/3/bill/voids",
            &app.scanner(3),
            json!({"scan_id": "a4", "code": code(&p[1])}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(checkout(&app, 3, &app.scanner(3)).await.status, 200);
    let r = app.get("/api/v1/trolleys/3/audit", &cashier).await;
    assert_eq!(r.body["decision"], "partial", "{}", r.text);
    assert_eq!(r.body["items"], 3);
    assert_eq!(r.body["customer_voids"], 1);
    assert_eq!(r.body["unknown_scans"], 1);
    let rules: Vec<&str> = r.body["reasons"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["rule"].as_str().unwrap())
        .collect();
    assert_eq!(rules, ["voids", "unknown_scans"]);

    let r = app.get("/api/v1/trolleys/3/bill/log", &cashier).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let kinds: Vec<&str> = r.body["entries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["type"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["scan", "scan", "void", "submit"]);
    assert_eq!(r.body["entries"][0]["scan_id"], "a1");
    assert_eq!(r.body["entries"][0]["quantity"], 2);
    assert_eq!(r.body["entries"][0]["name"], p[0].name.as_str());
    assert!(r.body["bill_id"].is_i64());

    // A scanner may not read another cashier's view, not even of its own trolley.
    let r = app.get("/api/v1/trolleys/3/audit", &app.scanner(3)).await;
    assert_eq!(r.status, 403);
    let r = app.get("/api/v1/trolleys/99/audit", &cashier).await;
    assert_eq!(r.status, 404);
}

async fn age_limited_products_ask_for_an_id_check(app: TestApp) {
    let adult = adult();
    assert_eq!(
        scan(&app, 4, "b1", &code(&adult), Some(1)).await.status,
        201
    );
    let r = app.get("/api/v1/trolleys/4/audit", &app.cashier()).await;
    assert_eq!(r.body["decision"], "age_check", "{}", r.text);
    assert_eq!(r.body["min_age"], 18);
    assert_eq!(r.body["items"], 0);
    assert_eq!(r.body["reasons"][0]["rule"], "min_age");
    assert_eq!(r.body["reasons"][0]["line"], 1);
}

async fn cashier_voids_take_one_unit_with_a_reason(app: TestApp) {
    let cashier = app.cashier();
    let p = plain_products();
    let path = "/api/v1/trolleys/5/bill/cashier-voids";
    assert_eq!(scan(&app, 5, "c1", &code(&p[2]), Some(3)).await.status, 201);
    // Still open: the customer voids, not the cashier.
    let body = json!({"scan_id": "cv1", "line": 1, "reason": "damaged"});
    let r = app.post(path, &cashier, body.clone()).await;
    assert_eq!(r.status, 409, "{}", r.text);
    assert_eq!(checkout(&app, 5, &app.scanner(5)).await.status, 200);

    let r = app.post(path, &cashier, body.clone()).await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["line"]["quantity"], 2);
    assert_eq!(r.body["state"], "submitted");
    let unit = p[2].pricing.minor().0;
    assert_eq!(r.body["total_minor"], unit * 2);
    // The same request again takes nothing more.
    let again = app.post(path, &cashier, body).await;
    assert_eq!(again.status, 201);
    assert_eq!(again.body, r.body);

    for (bad, status) in [
        (json!({"scan_id": "cv2", "line": 1, "reason": "  "}), 422),
        (json!({"scan_id": "cv3", "line": 9, "reason": "gone"}), 409),
        (json!({"scan_id": "cv1", "line": 2, "reason": "reuse"}), 409),
        (json!({"scan_id": "cv4", "line": 1}), 422),
        (json!({"scan_id": "", "line": 1, "reason": "x"}), 422),
    ] {
        let r = app.post(path, &cashier, bad.clone()).await;
        assert_eq!(r.status, status, "{bad}: {}", r.text);
    }
    let r = app.post(path, &app.scanner(5), json!({})).await;
    assert_eq!(r.status, 403);

    let bill = app.get("/api/v1/trolleys/5/bill", &cashier).await;
    assert_eq!(bill.body["lines"][0]["quantity"], 2);
    assert_eq!(bill.body["notes"][0]["reason"], "damaged");
    assert_eq!(bill.body["notes"][0]["line"], 1);
    let log = app.get("/api/v1/trolleys/5/bill/log", &cashier).await;
    let last = &log.body["entries"][2];
    assert_eq!(last["type"], "cashier_void");
    assert_eq!(last["reason"], "damaged");
    assert_eq!(last["scan_id"], "cv1");
}

async fn audit_rules_come_from_the_setting(app: TestApp) {
    // Restart the same database with stricter rules: every line above 1.00 is checked.
    let db = app.stop().await;
    let app = TestApp::start_on(
        db,
        &[("TILLWAY_AUDIT_RULES", r#"{"line_above_minor":100}"#)],
    )
    .await;
    let p = plain_products()
        .into_iter()
        .find(|p| p.pricing.minor().0 > 100)
        .expect("a product above 1.00");
    assert_eq!(scan(&app, 6, "d1", &code(&p), Some(2)).await.status, 201);
    let r = app.get("/api/v1/trolleys/6/audit", &app.cashier()).await;
    assert_eq!(r.body["decision"], "partial", "{}", r.text);
    assert_eq!(r.body["items"], 2);
    assert_eq!(r.body["reasons"][0]["rule"], "high_value");
}

async fn people_reported_by_sensors_are_listed(app: TestApp) {
    let cashier = app.cashier();
    let r = app.get("/api/v1/people", &cashier).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body, json!([]));
    let r = app
        .post(
            "/api/v1/obstacles",
            &app.admin(),
            json!({"source": "camera-1", "items": [
                {"x": 20.0, "y": 20.0, "vx": 0.0, "vy": 0.0, "radius_m": 0.3, "ttl_ms": 60000},
                {"x": 33.0, "y": 18.0, "vx": 0.5, "vy": 0.0, "radius_m": 0.4, "ttl_ms": 60000},
            ]}),
        )
        .await;
    assert_eq!(r.status, 202, "{}", r.text);
    let r = app.get("/api/v1/people", &cashier).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let people = r.body.as_array().unwrap();
    assert_eq!(people.len(), 2, "{}", r.text);
    let still = people
        .iter()
        .find(|p| p["radius_m"].as_f64() == Some(0.3))
        .expect("the standing person");
    assert!((still["x"].as_f64().unwrap() - 20.0).abs() < 1e-6);
    assert_eq!(still["vx"], 0.0);
    let walking = people
        .iter()
        .find(|p| p["radius_m"].as_f64() == Some(0.4))
        .expect("the walking person");
    // Predicted along its velocity since the report (never backwards).
    assert!(walking["x"].as_f64().unwrap() >= 33.0);
    let r = app.get("/api/v1/people", &app.scanner(1)).await;
    assert_eq!(r.status, 403);
}
