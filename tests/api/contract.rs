//! The contract: every path and method in `api.yaml` is routed, and the document is valid.

use serde_json::json;

use crate::support::{TestApp, contract, on_both};

on_both!(every_documented_operation_is_routed);

fn concrete(template: &str) -> String {
    template
        .replace("{n}", "1")
        .replace("{gtin}", "04006381333931")
        .replace("{code}", "4006381333931")
        .replace("{id}", "1")
        .replace("{username}", "nobody")
        .replace("{refund_id}", "nothing")
}

async fn every_documented_operation_is_routed(app: TestApp) {
    let admin = app.admin();
    let doc = &contract().doc;
    let mut checked = 0;
    for (template, item) in doc["paths"].as_object().unwrap() {
        for method in ["get", "put", "post", "delete", "patch"] {
            if item.get(method).is_none() {
                continue;
            }
            let path = concrete(template);
            let body = matches!(method, "put" | "post").then(|| json!({}));
            let r = app
                .call(&method.to_uppercase(), &path, Some(&admin), body)
                .await;
            assert_ne!(r.status, 405, "{method} {template} is not routed");
            if r.status == 404 {
                assert_ne!(
                    r.body["detail"], "no such resource",
                    "{method} {template} fell through to the fallback"
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 15, "only {checked} operations in api.yaml");
}

#[test]
fn api_yaml_is_openapi_3_1_with_documented_errors() {
    let doc = &contract().doc;
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    for (template, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            if method == "parameters" {
                continue;
            }
            let responses = op["responses"].as_object().unwrap();
            assert!(
                !responses.is_empty(),
                "{method} {template} has no responses"
            );
            let secured = op
                .get("security")
                .is_none_or(|s| !s.as_array().unwrap().is_empty());
            if secured {
                assert!(
                    responses.contains_key("401"),
                    "{method} {template} needs a token but documents no 401"
                );
            }
        }
    }
}

on_both!(authorization_matrix_follows_api_yaml);

/// (label, token, role, trolley the device is bound to).
type Caller<'a> = (&'a str, Option<String>, Option<&'a str>, Option<i64>);

/// Every operation × every kind of caller answers as `x-roles` / `x-trolley-bound` /
/// `x-session-only` say: 401 without a token or with a revoked or rotated one, an expired or
/// logged-out session; 403 for other roles and other trolleys' devices; a live cashier
/// session (bearer or cookie) as a cashier. An operation that needs a token but has no
/// `x-roles` fails the test.
async fn authorization_matrix_follows_api_yaml(app: TestApp) {
    // Short sessions, so one can expire before the matrix starts.
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[("TILLWAY_SESSION_TTL_MS", "2000")]).await;
    let admin = app.admin();
    let expired = crate::sessions::login(&app).await;
    let logged_out = crate::sessions::login(&app).await;
    let r = app
        .call(
            "DELETE",
            "/api/v1/sessions/current",
            Some(&logged_out),
            None,
        )
        .await;
    assert_eq!(r.status, 204);
    let r = app
        .post("/api/v1/devices", &admin, json!({"role": "cashier"}))
        .await;
    let rotated = r.body["token"].as_str().unwrap().to_owned();
    let rotated_id = r.body["id"].as_i64().unwrap();
    let r = app
        .call(
            "POST",
            &format!("/api/v1/devices/{rotated_id}/rotate"),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 200);
    let r = app
        .post(
            "/api/v1/devices",
            &admin,
            json!({"role": "scanner", "trolley": 1}),
        )
        .await;
    let revoked = r.body["token"].as_str().unwrap().to_owned();
    let id = r.body["id"].as_i64().unwrap();
    let r = app
        .call(
            "DELETE",
            &format!("/api/v1/devices/{id}"),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 204);
    let callers: Vec<Caller> = vec![
        ("no token", None, None, None),
        ("revoked", Some(revoked), None, None),
        ("admin", Some(admin.clone()), Some("admin"), None),
        ("cashier", Some(app.cashier()), Some("cashier"), None),
        (
            "own scanner",
            Some(app.scanner(1)),
            Some("scanner"),
            Some(1),
        ),
        (
            "own trolley",
            Some(app.trolley(1)),
            Some("trolley"),
            Some(1),
        ),
        (
            "other scanner",
            Some(app.scanner(2)),
            Some("scanner"),
            Some(2),
        ),
        (
            "other trolley",
            Some(app.trolley(2)),
            Some("trolley"),
            Some(2),
        ),
        ("rotated", Some(rotated), None, None),
        ("logged-out session", Some(logged_out), None, None),
    ];
    tokio::time::sleep(std::time::Duration::from_millis(2100)).await;
    let expired_cookie =
        crate::sessions::with_cookie(&app, "GET", "/api/v1/trolleys/1/bill", &expired, None).await;
    assert_eq!(expired_cookie.status, 401, "an expired session by cookie");
    let mut callers = callers;
    callers.push(("expired session", Some(expired), None, None));
    let doc = &contract().doc;
    for (template, item) in doc["paths"].as_object().unwrap() {
        for method in ["get", "put", "post", "delete"] {
            let Some(op) = item.get(method) else { continue };
            let public = op
                .get("security")
                .is_some_and(|s| s.as_array().unwrap().is_empty());
            if public {
                continue;
            }
            let roles: Vec<&str> = op["x-roles"]
                .as_array()
                .unwrap_or_else(|| panic!("{method} {template} has no x-roles"))
                .iter()
                .map(|r| r.as_str().unwrap())
                .collect();
            let bound = op["x-trolley-bound"].as_bool().unwrap_or(false);
            let session_only = op["x-session-only"].as_bool().unwrap_or(false);
            let path = concrete(template);
            // A live session, fresh for each operation (logout ends one), by bearer and by
            // cookie.
            let by_bearer = crate::sessions::login(&app).await;
            let by_cookie = crate::sessions::login(&app).await;
            for (label, token, role, trolley) in callers
                .iter()
                .cloned()
                .chain([("session", Some(by_bearer), Some("cashier"), None)])
                .chain([("session cookie", None, Some("cashier"), None)])
            {
                let body = matches!(method, "put" | "post").then(|| json!({}));
                let r = if label == "session cookie" {
                    crate::sessions::with_cookie(
                        &app,
                        &method.to_uppercase(),
                        &path,
                        &by_cookie,
                        body,
                    )
                    .await
                } else {
                    app.call(&method.to_uppercase(), &path, token.as_deref(), body)
                        .await
                };
                let is_session = label.starts_with("session");
                let want = match role {
                    None => Some(401),
                    Some(_) if session_only && !is_session => Some(401),
                    Some(role) if !roles.contains(&role) => Some(403),
                    Some(_) if bound && trolley.is_some_and(|t| t != 1) => Some(403),
                    Some(_) => None,
                };
                match want {
                    Some(w) => {
                        assert_eq!(r.status, w, "{label} on {method} {template}: {}", r.text)
                    }
                    None => assert!(
                        r.status != 401 && r.status != 403,
                        "{label} on {method} {template} was refused: {}",
                        r.text
                    ),
                }
            }
        }
    }
}

/// Found by schemathesis (ST108, response violates schema): api.yaml declared GET /api.yaml's
/// body `type: string`, but a client (schemathesis among them) parses an `application/yaml`
/// body before checking it. The route now declares the document it serves: this one.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_yaml_serves_the_document_it_declares() {
    let app = TestApp::spawn(crate::support::Engine::Sqlite)
        .await
        .expect("sqlite always runs");
    let res = app.http.get(app.url("/api.yaml")).send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "application/yaml");
    let text = res.text().await.unwrap();
    let served: serde_json::Value = serde_yaml::from_str(&text).expect("YAML");
    let errors = contract().errors_at(
        "#/paths/~1api.yaml/get/responses/200/content/application~1yaml/schema",
        &served,
    );
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(
        served,
        contract().doc,
        "the binary serves the tree's api.yaml"
    );
    assert!(
        !contract()
            .errors_at(
                "#/paths/~1api.yaml/get/responses/200/content/application~1yaml/schema",
                &json!(text),
            )
            .is_empty(),
        "the schema describes the parsed document, not its text"
    );
}
