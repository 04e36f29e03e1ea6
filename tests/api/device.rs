//! The physical trolley simulator (`tillway::device`) against the real server, in protocol 1
//! and in protocol 2: a device drives a trolley from the open floor to its till, its TRUE
//! position gets there, and its true trajectory keeps the limits all the way. In protocol 2
//! the server also learns the device's clock, sends timed plans, and knows where the trolley
//! is now from late, stamped poses.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tillway::device::body::Limits;
use tillway::device::protocol::WaypointMsg;
use tillway::device::{Counters, DeviceConfig, DeviceHandle, Protocol, TrueSample};
use tillway::runtime::fleet::{Fleet, FleetEvent, Pose};
use tokio::sync::broadcast::error::RecvError;
use tokio::time::{Instant, sleep};
use tokio_util::task::AbortOnDropHandle;

use crate::support::fleet::fleet;
use crate::support::{TestApp, fill_and_check_out, on_both};

/// The limits hold between consecutive true samples `dt_s` apart; the worst breach, if any.
fn breaches(truth: &[TrueSample], l: &Limits, dt_s: f64) -> Vec<String> {
    let mut out = Vec::new();
    for w in truth.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (s0, s1) = (a.speed_mps(), b.speed_mps());
        let dv = (b.vx - a.vx).hypot(b.vy - a.vy);
        let lim = if s1 < s0 { l.brake_mps2 } else { l.accel_mps2 };
        if s1 > l.max_speed_mps + 1e-9 || dv > lim * dt_s + 1e-9 || b.t_ms != a.t_ms + 10 {
            out.push(format!("{a:?} → {b:?}"));
        }
    }
    out
}

fn dist(s: &TrueSample, p: [f32; 2]) -> f64 {
    (s.x - f64::from(p[0])).hypot(s.y - f64::from(p[1]))
}

on_both!(a_physical_trolley_drives_to_its_till_within_its_limits);

async fn a_physical_trolley_drives_to_its_till_within_its_limits(app: TestApp) {
    let fleet = fleet(&app);
    let n = 7u32;
    let mut cfg = DeviceConfig::new(app.url(""), n, app.trolley(i64::from(n)));
    cfg.driver.protocol = Protocol::V1;
    // Protocol 1 never sends its clock, but the waypoints' times still go through it.
    cfg.driver.clock_offset_ms = 987_654;
    let run = to_the_till(&app, &fleet, cfg).await;
    run.check(&fleet);
    // Protocol 1: no clock answers, so no plans and no offsets, waypoints exactly as before.
    assert_eq!(run.counters.clock_answers, 0, "{:?}", run.counters);
    for wp in run.waypoints.values() {
        assert_eq!((&wp.plan, wp.clock_offset_ms), (&None, None), "{wp:?}");
    }
}

on_both!(a_protocol_2_trolley_gets_timed_plans_and_the_server_knows_its_clock);

async fn a_protocol_2_trolley_gets_timed_plans_and_the_server_knows_its_clock(app: TestApp) {
    let fleet = fleet(&app);
    let n = 7u32;
    const OFFSET_MS: i64 = 987_654;
    let mut cfg = DeviceConfig::new(app.url(""), n, app.trolley(i64::from(n)));
    cfg.driver.protocol = Protocol::V2;
    // The device's true clock is the fleet's; its own runs 987654 ms ahead of both.
    cfg.epoch = Some(fleet.epoch());
    cfg.driver.clock_offset_ms = OFFSET_MS;
    // Each pose leaves 200 ms after it was measured: the server must move it on to now.
    cfg.driver.link.lag_ms = 200;
    // Where the server thinks the trolley is at each tick (the dashboard's waypoint poses).
    let seen: Arc<Mutex<Vec<(u64, Pose)>>> = Arc::default();
    let mut events = fleet.subscribe();
    let listener = AbortOnDropHandle::new(tokio::spawn({
        let seen = seen.clone();
        async move {
            loop {
                match events.recv().await {
                    Ok(FleetEvent::Waypoint {
                        trolley,
                        waypoint,
                        pose,
                    }) if trolley == n => seen.lock().unwrap().push((waypoint.t_ms, pose)),
                    Ok(_) | Err(RecvError::Lagged(_)) => {}
                    Err(RecvError::Closed) => return,
                }
            }
        }
    }));
    let run = to_the_till(&app, &fleet, cfg).await;
    drop(listener);
    run.check(&fleet);
    let c = run.counters;
    assert!(c.clock_answers >= 1, "{c:?}");

    // Waypoints carry the server's estimate of the offset, close to the truth: within half the
    // quickest round trip of a clock answer, a few ms here; 50 ms leaves room for a busy machine.
    let offsets: Vec<f64> = run
        .waypoints
        .values()
        .filter_map(|w| w.clock_offset_ms)
        .collect();
    assert!(
        offsets.len() > 50,
        "{} waypoints with an offset",
        offsets.len()
    );
    for o in &offsets {
        assert!((o - OFFSET_MS as f64).abs() <= 50.0, "offset estimate {o}");
    }
    // From the first waypoint with a plan on, every one has one: the next 1–2 s, one point
    // per 100 ms tick from the waypoint itself on, times increasing.
    let first = run
        .waypoints
        .iter()
        .find(|(_, w)| w.plan.is_some())
        .map(|(seq, _)| *seq)
        .expect("waypoints with a plan");
    let planned: Vec<&WaypointMsg> = run.waypoints.range(first..).map(|(_, w)| w).collect();
    assert!(
        planned.len() > 50,
        "only {} planned waypoints seen",
        planned.len()
    );
    let mut moving_ahead = 0;
    for wp in &planned {
        let plan = wp
            .plan
            .as_deref()
            .unwrap_or_else(|| panic!("no plan: {wp:?}"));
        assert_eq!(
            (plan[0].t_ms, plan[0].x, plan[0].y),
            (wp.t_ms + 100.0, wp.x, wp.y),
            "{wp:?}"
        );
        assert!(plan.windows(2).all(|w| w[1].t_ms > w[0].t_ms), "{plan:?}");
        let span = plan[plan.len() - 1].t_ms - plan[0].t_ms;
        assert!((1_000.0..=2_000.0).contains(&span), "{span} ms: {plan:?}");
        let last = plan[plan.len() - 1];
        if (last.x - plan[0].x).hypot(last.y - plan[0].y) > 0.3 {
            moving_ahead += 1;
        }
    }
    assert!(moving_ahead > 20, "{moving_ahead} plans lead anywhere");
    // The server took every stamped pose and every clock answer.
    assert_eq!((c.errors, c.unreadable), (0, 0), "{c:?}");

    // Poses 200–300 ms late, moved on to the tick: the server's idea of where the trolley is
    // at each tick is where it truly was then (an unstamped pose, taken as it comes, would
    // be 0.2–0.3 m behind at 1 m/s).
    let server = seen.lock().unwrap().clone();
    let mut errors: Vec<f64> = server
        .iter()
        .filter_map(|(t, pose)| {
            let (x, y, speed) = truth_at(&run.truth, *t)?;
            (speed > 0.5).then(|| (x - f64::from(pose.x)).hypot(y - f64::from(pose.y)))
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    assert!(
        errors.len() > 50,
        "only {} moving ticks compared",
        errors.len()
    );
    let median = errors[errors.len() / 2];
    let p90 = errors[errors.len() * 9 / 10];
    assert!(
        median < 0.05 && p90 < 0.12,
        "median {median} m, 90th percentile {p90} m off"
    );
}

/// The true position [m] and speed [m/s] at `t_ms`, between the two samples around it.
fn truth_at(truth: &[TrueSample], t_ms: u64) -> Option<(f64, f64, f64)> {
    let i = truth.partition_point(|s| s.t_ms < t_ms);
    let (a, b) = (truth.get(i.checked_sub(1)?)?, truth.get(i)?);
    let f = (t_ms - a.t_ms) as f64 / (b.t_ms - a.t_ms) as f64;
    Some((
        a.x + (b.x - a.x) * f,
        a.y + (b.y - a.y) * f,
        a.speed_mps() + (b.speed_mps() - a.speed_mps()) * f,
    ))
}

/// A device's run from the open floor to its till.
struct Run {
    truth: Vec<TrueSample>,
    counters: Counters,
    limits: Limits,
    dt_s: f64,
    phases: Vec<String>,
    till: u64,
    /// Its waypoints as it last saw them, by `seq` (sampled every 20 ms: most of them).
    waypoints: BTreeMap<u64, WaypointMsg>,
}

/// Trolley `cfg.trolley` driven by a device from the open floor north of the east gondolas, a
/// few metres from the lanes' mouths, through checkout to its till, and at rest there.
async fn to_the_till(app: &TestApp, fleet: &Fleet, mut cfg: DeviceConfig) -> Run {
    let n = cfg.trolley;
    let start = [44.0, 16.0];
    cfg.start = Some(start);
    cfg.history_len = 30_000;
    let limits = cfg.driver.body.limits;
    let dt_s = cfg.driver.body.dt_s();
    let device = DeviceHandle::spawn(cfg).await.expect("the device starts");

    // Connected, and the server has the trolley where the device stands.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        assert!(Instant::now() < deadline, "{:?}", device.status());
        let view = fleet.trolley(n).await.expect("trolley 7");
        let here = [view.pose.x as f64, view.pose.y as f64];
        if view.device && (here[0] - start[0]).hypot(here[1] - start[1]) < 0.01 {
            break;
        }
        sleep(Duration::from_millis(50)).await;
    }
    let r = app
        .get(&format!("/api/v1/trolleys/{n}"), &app.trolley(i64::from(n)))
        .await;
    assert_eq!(r.body["device"], true, "{}", r.text);

    fill_and_check_out(app, i64::from(n)).await;
    // The trip, as the device hears it, until the trolley is at its till.
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut phases: Vec<String> = Vec::new();
    let mut waypoints = BTreeMap::new();
    let till = loop {
        let st = device.status();
        assert!(
            Instant::now() < deadline,
            "not at a till in time: phases {phases:?}, at {:?}, {:?}, {:?}",
            device.latest(),
            st,
            device.counters()
        );
        if let Some(wp) = st.waypoint.clone()
            && let Some(seq) = wp.seq
        {
            waypoints.insert(seq, wp);
        }
        if let Some(p) = st.phase.as_ref().and_then(|p| p.phase.clone())
            && phases.last() != Some(&p)
        {
            phases.push(p);
        }
        if phases.last().is_some_and(|p| p == "at_till") {
            break st.phase.and_then(|p| p.till).expect("a till at the till");
        }
        sleep(Duration::from_millis(20)).await;
    };
    // Let it come to rest where it was told to be.
    let deadline = Instant::now() + Duration::from_secs(10);
    while device.latest().speed_mps() > 1e-3 {
        assert!(
            Instant::now() < deadline,
            "still moving: {:?}",
            device.latest()
        );
        sleep(Duration::from_millis(50)).await;
    }
    let run = Run {
        truth: device.truth(),
        counters: device.counters(),
        limits,
        dt_s,
        phases,
        till,
        waypoints,
    };
    device.stop().await;
    run
}

impl Run {
    /// It got to its till through the queue, within its limits, and every message was taken.
    fn check(&self, fleet: &Fleet) {
        let (truth, counters, phases) = (&self.truth, &self.counters, &self.phases);
        for p in ["to_queue", "at_till"] {
            assert!(phases.iter().any(|s| s == p), "{p} missing from {phases:?}");
        }
        let map = fleet.map();
        let geom = map
            .tills
            .iter()
            .find(|t| u64::from(t.id) == self.till)
            .expect("its till");
        let (stop, head) = (
            [geom.stop.x, geom.stop.y],
            [geom.slots[0].x, geom.slots[0].y],
        );
        // Its TRUE position went through the head of the queue and stands at the till's stop.
        let through_queue = truth.iter().map(|s| dist(s, head)).fold(f64::MAX, f64::min);
        assert!(
            through_queue < 0.3,
            "{through_queue} m from the queue's head at best"
        );
        let end = truth.last().expect("a trajectory");
        let off = dist(end, stop);
        // Said on failure: whether plans ran out (`plan_gaps`) or were taken as stale, and the
        // last plans heard, for the brake tail that once carried a trolley 0.5 m past its stop.
        let last: Vec<_> = self.waypoints.values().rev().take(3).collect();
        assert!(
            off < 0.5,
            "stands {off} m from the till stop: {end:?}\n{counters:?}\nlast waypoints {last:?}"
        );
        // All the way, within its limits: no speed over 1.2 m/s, no change of velocity over
        // 1.5 m/s² in any 10 ms step.
        assert!(truth.len() > 1_000, "only {} samples", truth.len());
        let bad = breaches(truth, &self.limits, self.dt_s);
        assert!(
            bad.is_empty(),
            "{} breaches, first {:?}",
            bad.len(),
            bad.first()
        );
        let top = truth.iter().map(TrueSample::speed_mps).fold(0.0, f64::max);
        assert!(top > 0.25, "it hardly moved: {top} m/s at most");
        // The server took every message, and the device read every one.
        assert_eq!(
            (counters.errors, counters.unreadable),
            (0, 0),
            "{counters:?}"
        );
        assert!(
            counters.poses_sent > 100 && counters.waypoints > 50,
            "{counters:?}"
        );
    }
}
