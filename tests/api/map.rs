//! The store map: the demo as version 1, replacing it, refusals naming the element, the figure;
//! the trolley profile (issue 11): validated, defaults for old maps, the settings' overrides,
//! and the fleet driving with it.

use std::time::Duration;

use serde_json::{Value, json};
use tillway::runtime::fleet::{Fleet, FleetEvent, MapState};

use crate::support::{TestApp, on_both};

on_both!(
    the_demo_map_is_version_1,
    a_valid_put_is_version_2_and_survives_a_restart,
    an_invalid_map_is_422_naming_the_element,
    the_map_is_drawn_as_svg,
    only_the_admin_may_replace_the_map,
    issue_11_a_braking_limit_of_zero_is_422_naming_it_and_the_map_stays,
    issue_11_a_profile_the_floor_has_no_room_for_is_422_naming_the_field,
    issue_11_a_valid_profile_round_trips_and_the_fleet_plans_with_it,
    issue_11_an_old_map_without_a_profile_loads_with_the_defaults,
    issue_11_the_settings_override_the_maps_profile,
    issue_11_a_new_maps_profile_reaches_a_driving_trolley,
);

async fn the_demo_map_is_version_1(app: TestApp) {
    let r = app.get("/api/v1/map", &app.scanner(1)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["version"], 1);
    let map = &r.body["map"];
    assert_eq!(map["tills"].as_array().unwrap().len(), 3);
    assert!(map["fixtures"].as_array().unwrap().len() >= 12);
    assert_eq!(map["bounds"], json!([[0.0, 0.0], [60.0, 40.0]]));
    assert_eq!(app.state.map.current().unwrap().stored.version, 1);
}

async fn a_valid_put_is_version_2_and_survives_a_restart(app: TestApp) {
    let admin = app.admin();
    let mut map = app.get("/api/v1/map", &admin).await.body["map"].clone();
    map["name"] = json!("the store, rearranged");
    map["fixtures"].as_array_mut().unwrap().pop();
    let n_fixtures = map["fixtures"].as_array().unwrap().len();
    let mut changes = app.state.map.subscribe();
    let r = app
        .call("PUT", "/api/v1/map", Some(&admin), Some(map.clone()))
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["version"], 2);
    assert_eq!(r.body["map"], map);
    // Subscribers (the planning tasks) see the new version without asking again.
    assert!(changes.has_changed().unwrap());
    assert_eq!(
        changes.borrow_and_update().as_ref().unwrap().stored.version,
        2
    );
    let r = app.get("/api/v1/map", &app.cashier()).await;
    assert_eq!(r.body["version"], 2);
    assert_eq!(r.body["map"]["name"], "the store, rearranged");
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    let r = app.get("/api/v1/map", &app.admin()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(
        r.body["version"], 2,
        "the restart re-seeded or lost the map"
    );
    assert_eq!(
        r.body["map"]["fixtures"].as_array().unwrap().len(),
        n_fixtures
    );
}

async fn an_invalid_map_is_422_naming_the_element(app: TestApp) {
    let admin = app.admin();
    let good = app.get("/api/v1/map", &admin).await.body["map"].clone();
    let id = good["fixtures"][0]["id"].as_str().unwrap().to_owned();
    let mut bowtie = good.clone();
    bowtie["fixtures"][0] =
        json!({"id": id, "kind": "gondola", "polygon": [[4, 4], [6, 6], [6, 4], [4, 6]]});
    let r = app
        .call("PUT", "/api/v1/map", Some(&admin), Some(bowtie))
        .await;
    assert_eq!(r.status, 422, "{}", r.text);
    let detail = r.body["detail"].as_str().unwrap();
    assert!(detail.contains(&format!("fixture `{id}`")), "{detail}");
    let mut stray = good.clone();
    stray["places"][0]["center"] = json!([500.0, 500.0]);
    let place = good["places"][0]["id"].as_str().unwrap();
    let r = app
        .call("PUT", "/api/v1/map", Some(&admin), Some(stray))
        .await;
    assert_eq!(r.status, 422, "{}", r.text);
    let detail = r.body["detail"].as_str().unwrap();
    assert!(detail.contains(&format!("place `{place}`")), "{detail}");
    let r = app.get("/api/v1/map", &admin).await;
    assert_eq!(r.body["version"], 1, "a refused map was stored");
}

async fn the_map_is_drawn_as_svg(app: TestApp) {
    let r = app.get("/api/v1/map.svg", &app.trolley(1)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.content_type, "image/svg+xml");
    let svg = r.text.trim();
    assert!(
        svg.starts_with("<svg") || svg.starts_with("<?xml"),
        "{svg:.80}"
    );
    assert!(svg.ends_with("</svg>"));
    assert!(
        svg.contains("Till 1") && svg.contains("Till 3"),
        "till labels missing"
    );
    assert!(svg.contains("class=\"overlay\""));
}

async fn only_the_admin_may_replace_the_map(app: TestApp) {
    let map = app.get("/api/v1/map", &app.admin()).await.body["map"].clone();
    let r = app
        .call(
            "PUT",
            "/api/v1/map",
            Some(&app.cashier()),
            Some(map.clone()),
        )
        .await;
    assert_eq!(r.status, 403, "{}", r.text);
    let r = app.call("PUT", "/api/v1/map", None, Some(map)).await;
    assert_eq!(r.status, 401, "{}", r.text);
    let r = app.call("GET", "/api/v1/map.svg", None, None).await;
    assert_eq!(r.status, 401, "{}", r.text);
    assert_eq!(
        app.get("/api/v1/map", &app.admin()).await.body["version"],
        1
    );
}

/// The current map version and map, as an admin reads them.
async fn current(app: &TestApp) -> (i64, Value) {
    let r = app.get("/api/v1/map", &app.admin()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    (r.body["version"].as_i64().unwrap(), r.body["map"].clone())
}

/// PUTs `map`, expects 422 and returns its detail; the current map must not change.
async fn refused(app: &TestApp, map: Value) -> String {
    let before = current(app).await;
    let r = app
        .call("PUT", "/api/v1/map", Some(&app.admin()), Some(map))
        .await;
    assert_eq!(r.status, 422, "{}", r.text);
    assert_eq!(r.content_type, "application/problem+json");
    assert_eq!(current(app).await, before, "a refused map changed the map");
    r.body["detail"].as_str().unwrap().to_owned()
}

async fn issue_11_a_braking_limit_of_zero_is_422_naming_it_and_the_map_stays(app: TestApp) {
    let (version, good) = current(&app).await;
    assert_eq!(version, 1);
    let mut map = good.clone();
    map["trolley"]["brake_mps2"] = json!(0.0);
    let detail = refused(&app, map).await;
    assert!(detail.starts_with("trolley.brake_mps2: "), "{detail}");
    assert!(detail.contains("not a positive number"), "{detail}");
    // Sent alone, without the rest of the profile, too.
    let mut map = good.clone();
    map["trolley"] = json!({"brake_mps2": 0});
    let detail = refused(&app, map).await;
    assert!(detail.starts_with("trolley.brake_mps2: "), "{detail}");
    assert_eq!(current(&app).await, (1, good));
    let fleet = app.state.live.fleet().unwrap();
    assert_eq!(fleet.map().version, 1, "the fleet took a refused map");
}

async fn issue_11_a_profile_the_floor_has_no_room_for_is_422_naming_the_field(app: TestApp) {
    let (_, good) = current(&app).await;
    // Within the field's bounds (0–2 m), but the demo's till stops stand 0.7 m from their
    // counters: a trolley keeping 0.25 + 0.9 + 2·0.02 from them never gets within 0.3 m.
    let mut map = good.clone();
    map["trolley"]["shelf_margin_m"] = json!(0.9);
    let detail = refused(&app, map).await;
    assert!(detail.starts_with("trolley.shelf_margin_m: "), "{detail}");
    assert!(detail.contains("Till 1's stop"), "{detail}");
    // Queue slots 1.5 m apart leave no room for two trolleys keeping 1.2 m from each other.
    let mut map = good.clone();
    map["trolley"]["trolley_margin_m"] = json!(1.2);
    let detail = refused(&app, map).await;
    assert!(detail.starts_with("trolley.trolley_margin_m: "), "{detail}");
    assert!(detail.contains("queue slot 2 of Till 1"), "{detail}");
    // Outside the field's bounds, an unknown field, and two radii that disagree.
    for (field, value) in [
        ("person_margin_m", json!(2.5)),
        ("pose_latency_ms", json!(2001)),
        ("radius_m", json!(-0.25)),
    ] {
        let mut map = good.clone();
        map["trolley"][field] = value;
        let detail = refused(&app, map).await;
        assert!(
            detail.starts_with(&format!("trolley.{field}: ")),
            "{detail}"
        );
    }
    let mut map = good.clone();
    map["trolley"]["brake"] = json!(1.0);
    let detail = refused(&app, map).await;
    assert!(detail.contains("brake"), "{detail}");
    let mut map = good.clone();
    map["trolley_radius_m"] = json!(0.3);
    let detail = refused(&app, map).await;
    assert!(
        detail.contains("trolley_radius_m") && detail.contains("trolley.radius_m"),
        "{detail}"
    );
}

async fn issue_11_a_valid_profile_round_trips_and_the_fleet_plans_with_it(app: TestApp) {
    let (_, mut map) = current(&app).await;
    let profile = json!({
        "radius_m": 0.3,
        "max_speed_mps": 0.8,
        "accel_mps2": 0.5,
        "brake_mps2": 2.0,
        "pose_latency_ms": 250,
        "pose_sigma_m": 0.05,
        "shelf_margin_m": 0.2,
        "trolley_margin_m": 0.25,
        "person_margin_m": 0.5
    });
    map["trolley"] = profile.clone();
    let r = app
        .call("PUT", "/api/v1/map", Some(&app.admin()), Some(map.clone()))
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["version"], 2);
    assert_eq!(r.body["map"], map);
    assert_eq!(
        r.body["trolley_in_effect"], profile,
        "no settings override it"
    );
    let r = app.get("/api/v1/map", &app.trolley(1)).await;
    assert_eq!(r.body["map"]["trolley"], profile);
    assert_eq!(r.body["version"], 2);
    // The fleet follows and plans with the new trolleys.
    let fleet = app.state.live.fleet().unwrap().clone();
    let state = wait_for_version(&fleet, 2).await;
    assert_eq!(state.map.trolley.radius_m, 0.3);
    assert_eq!(state.world.radius_m(), 0.3);
    assert_eq!(state.profile.max_speed_mps, 0.8);
    assert_eq!(state.profile.brake_mps2, 2.0);
    assert_eq!(state.profile.static_margin_m, 0.2);
    assert_eq!(state.profile.trolley_margin_m, 0.25);
    assert_eq!(state.profile.person_margin_m, 0.5);
    // Stored as sent.
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    assert_eq!(current(&app).await, (2, map));
}

/// The fleet's map state once it plans on `version` (within 10 s).
async fn wait_for_version(fleet: &Fleet, version: u64) -> std::sync::Arc<MapState> {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        let state = fleet.map();
        if state.version == version {
            return state;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "the fleet still plans on version {}",
            state.version
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// `map` as a client from before the profile sends it: the radius at the top, no `trolley`.
fn without_profile(map: &Value, radius_m: f64) -> Value {
    let mut old = map.clone();
    let o = old.as_object_mut().unwrap();
    o.remove("trolley");
    o.insert("trolley_radius_m".into(), json!(radius_m));
    old
}

async fn issue_11_an_old_map_without_a_profile_loads_with_the_defaults(app: TestApp) {
    let (_, map) = current(&app).await;
    let defaults = json!({
        "radius_m": 0.3,
        "max_speed_mps": 1.0,
        "accel_mps2": 1.0,
        "brake_mps2": 1.2,
        "pose_latency_ms": 150,
        "pose_sigma_m": 0.02,
        "shelf_margin_m": 0.1,
        "trolley_margin_m": 0.1,
        "person_margin_m": 0.3
    });
    // An old client PUTs one: read with the defaults, written in today's form.
    let r = app
        .call(
            "PUT",
            "/api/v1/map",
            Some(&app.admin()),
            Some(without_profile(&map, 0.3)),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["map"]["trolley"], defaults);
    assert!(
        r.body["map"].get("trolley_radius_m").is_none(),
        "{}",
        r.body
    );
    // An old database holds one, stored as JSON before the profile: it loads at start.
    let db = app.stop().await;
    {
        use sqlx::Connection;
        sqlx::any::install_default_drivers();
        let mut c = sqlx::AnyConnection::connect(&db.url).await.unwrap();
        let old = without_profile(&map, 0.3).to_string();
        sqlx::query("insert into store_map (version, map, created_ms) values (3, $1, 0)")
            .bind(old)
            .execute(&mut c)
            .await
            .unwrap();
        let _ = c.close().await;
    }
    let app = TestApp::start_on(db, &[]).await;
    let (version, loaded) = current(&app).await;
    assert_eq!(version, 3);
    assert_eq!(loaded["trolley"], defaults);
    let fleet = app.state.live.fleet().unwrap();
    assert_eq!(fleet.map().version, 3);
    assert_eq!(fleet.map().world.radius_m(), 0.3);
}

/// The waypoint speeds of trolley `n` for `wall`, or up to the first that `done` takes [m/s].
async fn speeds(
    events: &mut tokio::sync::broadcast::Receiver<FleetEvent>,
    n: u32,
    wall: Duration,
    mut done: impl FnMut(f64) -> bool,
) -> Vec<f64> {
    let mut out = Vec::new();
    let deadline = tokio::time::Instant::now() + wall;
    while let Ok(ev) = tokio::time::timeout_at(deadline, events.recv()).await {
        match ev {
            Ok(FleetEvent::Waypoint {
                trolley, waypoint, ..
            }) if trolley == n => {
                let v = f64::from(waypoint.speed_mps);
                out.push(v);
                if done(v) {
                    break;
                }
            }
            Ok(_) => {}
            Err(e) => panic!("fleet events: {e}"),
        }
    }
    out
}

async fn issue_11_the_settings_override_the_maps_profile(app: TestApp) {
    let db = app.stop().await;
    let settings = [
        ("TILLWAY_TROLLEY_MAX_SPEED_MPS", "0.4"),
        ("TILLWAY_TROLLEY_SHELF_MARGIN_M", "0.6"),
        ("TILLWAY_SIM_SPEED", "10"),
        ("TILLWAY_TICK_MS", "50"),
    ];
    let app = TestApp::start_on(db, &settings).await;
    let r = app.get("/api/v1/map", &app.cashier()).await;
    assert_eq!(r.status, 200, "{}", r.text);
    // The map keeps its own values; the trolleys drive with the settings'.
    assert_eq!(r.body["map"]["trolley"]["max_speed_mps"], 1.0);
    assert_eq!(r.body["map"]["trolley"]["shelf_margin_m"], 0.1);
    let effect = &r.body["trolley_in_effect"];
    assert_eq!(effect["max_speed_mps"], 0.4);
    assert_eq!(effect["shelf_margin_m"], 0.6);
    assert_eq!(effect["brake_mps2"], r.body["map"]["trolley"]["brake_mps2"]);
    let fleet = app.state.live.fleet().unwrap().clone();
    assert_eq!(fleet.map().profile.max_speed_mps, 0.4);
    assert_eq!(fleet.map().profile.static_margin_m, 0.6);
    // The planner keeps to the overridden top speed (the map's is 1.0).
    let mut events = fleet.subscribe();
    fleet.drive_to(1, [20.0, 20.0]).await.unwrap();
    let seen = speeds(&mut events, 1, Duration::from_secs(3), |_| false).await;
    let top = seen.iter().copied().fold(0.0, f64::max);
    assert!(seen.len() > 10, "trolley 1 hardly moved: {seen:?}");
    assert!(top <= 0.4 + 1e-3, "faster than the setting: {top}");
    assert!(top >= 0.3, "never near the top speed: {seen:?}");
    // A new map is checked with the settings: a pose deviation the map alone could take
    // leaves no room with the overridden margin (0.25 + 0.6 + 2·0.15 > 0.7 + 0.3).
    let mut map = r.body["map"].clone();
    map["trolley"]["pose_sigma_m"] = json!(0.15);
    let detail = refused(&app, map).await;
    assert!(detail.starts_with("trolley.shelf_margin_m: "), "{detail}");
    assert!(detail.contains("this server's settings set"), "{detail}");
    // A setting the floor has no room for stops the start, naming it; without it, the server
    // starts on the same database.
    let db = app.stop().await;
    let env = crate::support::app::settings(&db, &[("TILLWAY_TROLLEY_SHELF_MARGIN_M", "0.9")]);
    let cfg = tillway::config::Config::from_lookup(|k| env.get(k).cloned()).unwrap();
    let e = match tillway::app::Application::build(cfg).await {
        Ok(_) => panic!("started with a margin the floor has no room for"),
        Err(e) => format!("{e:#}"),
    };
    assert!(e.contains("TILLWAY_TROLLEY_SHELF_MARGIN_M=0.9"), "{e}");
    assert!(e.contains("trolley.shelf_margin_m"), "{e}");
    let app = TestApp::start_on(db, &[]).await;
    assert_eq!(current(&app).await.0, 1);
}

async fn issue_11_a_new_maps_profile_reaches_a_driving_trolley(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(
        db,
        &[("TILLWAY_SIM_SPEED", "10"), ("TILLWAY_TICK_MS", "50")],
    )
    .await;
    let fleet = app.state.live.fleet().unwrap().clone();
    let mut events = fleet.subscribe();
    // Across the store: long enough to change the map on the way.
    fleet.drive_to(1, [53.0, 37.0]).await.unwrap();
    let before = speeds(&mut events, 1, Duration::from_secs(5), |v| v > 0.8).await;
    assert!(
        before.last().is_some_and(|&v| v > 0.8),
        "never up to speed: {before:?}"
    );
    let (_, mut map) = current(&app).await;
    map["trolley"]["max_speed_mps"] = json!(0.3);
    let r = app
        .call("PUT", "/api/v1/map", Some(&app.admin()), Some(map))
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    // Once it plans on version 2, within a few steps of braking, it keeps the new top speed.
    let mut on_new = false;
    let mut after = Vec::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while after.len() < 25 {
        let ev = tokio::time::timeout_at(deadline, events.recv())
            .await
            .unwrap_or_else(|_| panic!("{after:?}"));
        match ev {
            Ok(FleetEvent::Map { version: 2 }) => on_new = true,
            Ok(FleetEvent::Waypoint {
                trolley: 1,
                waypoint,
                ..
            }) if on_new => after.push(f64::from(waypoint.speed_mps)),
            Ok(_) => {}
            Err(e) => panic!("fleet events: {e}"),
        }
    }
    assert!(
        after[5..].iter().all(|&v| v <= 0.3 + 1e-3),
        "still faster than the new map's top speed: {after:?}"
    );
    assert!(after[5..].iter().any(|&v| v > 0.2), "it stopped: {after:?}");
}
