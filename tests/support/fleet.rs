//! The live fleet of the server under test: its handle, more trolleys with device tokens,
//! free aisle points to put devices down at, and a one-line-per-trolley dump for failure
//! messages.

use std::collections::BTreeMap;

use serde_json::json;
use tillway::runtime::fleet::Fleet;

use super::TestApp;

/// The server's fleet (the demo store has a map).
pub fn fleet(app: &TestApp) -> Fleet {
    app.state
        .live
        .get()
        .expect("the demo store has a map")
        .clone()
}

/// Gives the store trolleys `from..=to` with a trolley device token each (the demo has 20).
pub async fn more_trolleys(app: &TestApp, from: i64, to: i64) -> BTreeMap<i64, String> {
    let admin = app.admin();
    let mut tokens = BTreeMap::new();
    for n in from..=to {
        if n > 20 {
            let r = app
                .post("/api/v1/trolleys", &admin, json!({"number": n}))
                .await;
            assert_eq!(r.status, 201, "{}", r.text);
        }
        let token = if n <= 20 {
            app.trolley(n)
        } else {
            let r = app
                .post(
                    "/api/v1/devices",
                    &admin,
                    json!({"role": "trolley", "trolley": n}),
                )
                .await;
            assert_eq!(r.status, 201, "{}", r.text);
            r.body["token"].as_str().unwrap().to_owned()
        };
        tokens.insert(n, token);
    }
    tokens
}

/// Up to `n` aisle points at least 2 m apart, farthest from the tills first.
pub fn aisle_points(fleet: &Fleet, n: usize) -> Vec<[f64; 2]> {
    let map = fleet.map();
    // Clear of every trolley standing anywhere now (a device reporting its first pose puts its
    // trolley there at once).
    let parked: Vec<[f64; 2]> = fleet
        .positions()
        .iter()
        .map(|(_, p)| [f64::from(p[0]), f64::from(p[1])])
        .collect();
    let dist = |a: &[f64; 2], b: &[f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let mut out: Vec<[f64; 2]> = Vec::new();
    for p in &map.aisles {
        let p = [f64::from(p.x), f64::from(p.y)];
        if out.iter().all(|q| dist(q, &p) >= 2.0) && parked.iter().all(|q| dist(q, &p) >= 1.0) {
            out.push(p);
        }
        if out.len() == n {
            break;
        }
    }
    out
}

/// Aisle points at least 2 m apart, farthest from the tills first: `n` of them.
pub fn aisle_starts(fleet: &Fleet, n: usize) -> Vec<[f64; 2]> {
    let out = aisle_points(fleet, n);
    assert_eq!(out.len(), n, "not enough aisle points");
    out
}

/// The whole fleet, one line per trolley and till (to tell a jam from a slow machine when a
/// stress run fails: it goes into the failure message, which CI shows first).
pub async fn fleet_dump(fleet: &Fleet) -> String {
    use std::fmt::Write;
    let snap = fleet.snapshot().await.unwrap();
    let mut out = String::new();
    for t in &snap.trolleys {
        let ahead: Vec<_> = t.path.iter().take(3).collect();
        let _ = writeln!(
            out,
            "trolley {:2} {:?} till {:?} pos {:?} slot {:?} at ({:.2}, {:.2}) device {} \
             stopped {} path ahead {ahead:?}",
            t.number,
            t.phase.phase,
            t.phase.till,
            t.phase.queue_position,
            t.phase.slot,
            t.pose.x,
            t.pose.y,
            t.device,
            t.stopped
        );
    }
    for t in &snap.tills {
        let _ = writeln!(
            out,
            "till {} serving {:?} queue {:?}",
            t.id, t.serving, t.queue
        );
    }
    out
}
