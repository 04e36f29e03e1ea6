//! `POST /api/v1/simulations`: the planner behind the API, its figure, its refusals.

use serde_json::{Value, json};

use crate::support::{TestApp, on_both};

on_both!(
    a_public_scenario_is_solved,
    the_figure_is_svg,
    a_self_intersecting_polygon_is_422,
    an_absurd_step_count_is_422,
    only_staff_may_simulate
);

/// `tests/scenarios/paper-4.1.1-single-obstacle.json`, inlined so the test never skips.
fn single_obstacle() -> Value {
    json!({
        "name": "paper-4.1.1-single-obstacle",
        "bounds": [[0, 0], [10, 10]],
        "dt": 0.25,
        "max_time_s": 60,
        "trolley": {"start": [1, 1], "radius": 0.25, "max_speed": 1.2},
        "goals": [{"at": [8, 9], "tolerance": 0.2}],
        "static_obstacles": [{"circle": {"center": [5, 6], "radius": 0.5}}],
        "dynamic_obstacles": []
    })
}

async fn a_public_scenario_is_solved(app: TestApp) {
    for (query, token) in [("", app.admin()), ("?planner=classic", app.cashier())] {
        let r = app
            .post(
                &format!("/api/v1/simulations{query}"),
                &token,
                single_obstacle(),
            )
            .await;
        assert_eq!(r.status, 200, "{query}: {}", r.text);
        assert_eq!(r.body["scenario"], "paper-4.1.1-single-obstacle");
        assert_eq!(r.body["reached"], true, "{query}: {}", r.text);
        assert!(r.body["min_clearance_m"].as_f64().unwrap() > 0.0);
        let path = r.body["path"].as_array().unwrap();
        assert_eq!(path[0], json!([0.0, 1.0, 1.0]));
        let last = path.last().unwrap();
        let (x, y) = (last[1].as_f64().unwrap(), last[2].as_f64().unwrap());
        assert!(
            (x - 8.0).hypot(y - 9.0) <= 0.2 + 1e-4,
            "{query} ends at ({x}, {y})"
        );
    }
    let r = app
        .post(
            "/api/v1/simulations?planner=sideways",
            &app.admin(),
            single_obstacle(),
        )
        .await;
    assert_eq!(r.status, 400, "{}", r.text);
}

async fn the_figure_is_svg(app: TestApp) {
    let res = app
        .http
        .post(app.url("/api/v1/simulations"))
        .bearer_auth(app.admin())
        .header("accept", "image/svg+xml")
        .json(&single_obstacle())
        .send()
        .await
        .expect("request");
    let r = app.finish("POST", "/api/v1/simulations", res).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.content_type, "image/svg+xml");
    let svg = r.text.trim();
    assert!(
        svg.starts_with("<svg") || svg.starts_with("<?xml"),
        "{svg:.80}"
    );
    assert!(svg.contains("<svg"));
    assert!(
        svg.ends_with("</svg>"),
        "…{}",
        &svg[svg.len().saturating_sub(80)..]
    );
    assert!(
        svg.contains("<path") || svg.contains("<polyline"),
        "no path drawn"
    );
}

async fn a_self_intersecting_polygon_is_422(app: TestApp) {
    let mut sc = single_obstacle();
    sc["static_obstacles"] = json!([{"polygon": [[4, 4], [6, 6], [6, 4], [4, 6]]}]);
    let r = app.post("/api/v1/simulations", &app.admin(), sc).await;
    assert_eq!(r.status, 422, "{}", r.text);
    let detail = r.body["detail"].as_str().unwrap();
    assert!(detail.contains("static_obstacles[0]"), "{detail}");
    let r = app
        .call_raw(
            "POST",
            "/api/v1/simulations",
            Some(&app.admin()),
            "application/json",
            b"{\"name\": ".to_vec(),
        )
        .await;
    assert_eq!(r.status, 422, "{}", r.text);
    assert!(
        r.body["detail"]
            .as_str()
            .unwrap()
            .contains("not valid JSON")
    );
}

async fn an_absurd_step_count_is_422(app: TestApp) {
    let mut sc = single_obstacle();
    sc["dt"] = json!(0.0001);
    sc["max_time_s"] = json!(100000);
    let r = app.post("/api/v1/simulations", &app.admin(), sc).await;
    assert_eq!(r.status, 422, "{}", r.text);
    assert!(
        r.body["detail"].as_str().unwrap().contains("steps"),
        "{}",
        r.text
    );
}

async fn only_staff_may_simulate(app: TestApp) {
    let r = app
        .call("POST", "/api/v1/simulations", None, Some(single_obstacle()))
        .await;
    assert_eq!(r.status, 401, "{}", r.text);
    let r = app
        .post("/api/v1/simulations", &app.scanner(1), single_obstacle())
        .await;
    assert_eq!(r.status, 403, "{}", r.text);
}
