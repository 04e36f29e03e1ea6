//! Thirty physical trolleys (`tillway::device`: 1.5 m/s², 150 ms pose lag, 2 cm pose noise, 5 %
//! of poses dropped) check out among the simulated shoppers, in real time, and every one is paid
//! and reaches the pickup bay. Safety is measured where it happens: on each device's TRUE
//! position, every 20 ms, against the shelves, the other trolleys (true positions of the
//! devices, the board's for the shoppers' trolleys) and the people on the floor.
//!
//! SQLite only: the database is not what this test is about. Each run takes five to six
//! minutes of real time; this binary of its own (cargo runs test binaries one after another)
//! and a lock between its two tests keep anything else from running beside them and slowing the
//! trolleys' ticks, which is not what a store's server does either. Every breach of a margin is
//! printed as it happens (`--nocapture` shows them live), and all of them again when it fails.
//!
//! The server runs in this binary, so it runs as optimised as the binary is built, and it must
//! be built as a store runs it: in a debug build one planning tick of one trolley takes 50 ms
//! to 1 s (nalgebra's generic maths unoptimised; rustc shares the dependencies' unoptimised
//! generic code at `opt-level` 0 and 1), thirty of them fall seconds behind the clock on two
//! workers, the devices run on past their last waypoints, and what breaks is the build, not the
//! planner. So both tests are ignored in a debug build (`cargo test`, which lists them as
//! ignored) and run in the release build, as CI runs them after the suite:
//!
//! `cargo test --release --test physical -- --nocapture`

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use nalgebra::Point2;
use serde_json::json;
use tillway::device::{DeviceConfig, DeviceHandle, Protocol, TrueSample};
use tokio::sync::watch;
use tokio::time::{Instant, sleep};

mod support;

use support::demo::bananas;
use support::fleet::{aisle_points, fleet, fleet_dump, more_trolleys};
use support::{Engine, TestApp};

/// Held by each test for its whole run: the two never run side by side.
static ALONE: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// What the trolleys must keep on their true positions [m] (issue 11).
const SHELF_M: f64 = 0.10;
const TROLLEY_M: f64 = 0.10;
const PERSON_M: f64 = 0.20;

/// Devices (trolleys 11–40) and the simulated shoppers' trolleys (1–4).
const FIRST: i64 = 11;
const COUNT: i64 = 30;
const SHOPPERS: &str = "4";

/// The closest each kind of thing came, and when and how [m].
#[derive(Debug, Clone)]
struct Closest {
    metres: f64,
    what: String,
}

impl Default for Closest {
    fn default() -> Self {
        Self {
            metres: f64::INFINITY,
            what: String::new(),
        }
    }
}

impl Closest {
    fn see(&mut self, d: f64, what: impl FnOnce() -> String) {
        if d < self.metres {
            *self = Self {
                metres: d,
                what: what(),
            };
        }
    }
}

#[derive(Debug, Default, Clone)]
struct Watch {
    shelf: Closest,
    trolley: Closest,
    person: Closest,
    samples: u64,
    /// Every time a trolley came closer than a margin: one line per trolley and second, to tell
    /// how it happened (printed when the test fails).
    breaches: Vec<String>,
    /// When each trolley (with what) last breached [ms], so one encounter is one line.
    last_breach: BTreeMap<(u32, &'static str), u64>,
}

impl Watch {
    /// Notes (and prints) a breach of `what` by trolley `n` at `t_ms`, at most one line per
    /// second each.
    fn breach(&mut self, n: u32, what: &'static str, t_ms: u64, line: impl FnOnce() -> String) {
        let last = self.last_breach.entry((n, what)).or_insert(0);
        if *last == 0 || t_ms >= *last + 1_000 {
            *last = t_ms;
            let line = line();
            // As it happens, too: the run takes minutes, and one watching it sees each
            // encounter when it comes.
            eprintln!("breach: {line}");
            if self.breaches.len() < 200 {
                self.breaches.push(line);
            }
        }
    }
}

/// What the watcher saw over the last [`HISTORY_FRAMES`] frames, one every
/// [`HISTORY_EVERY`] samples: a breach with a person prints how the two came to meet.
#[derive(Default)]
struct History {
    samples: u64,
    frames: std::collections::VecDeque<Frame>,
}

/// One frame of [`History`]: every trolley's true position and velocity (the devices'; the
/// board's for the others), the board, and the people [m, m/s].
struct Frame {
    t_ms: u64,
    at: Vec<(u32, [f64; 2], [f64; 2])>,
    board: Vec<tillway::runtime::fleet::BoardEntry>,
    people: Vec<([f32; 2], [f32; 2], f32)>,
}

/// A history frame every this many samples (the watcher samples every 20 ms) [–].
const HISTORY_EVERY: u64 = 5;
/// Frames kept: 3 s [–].
const HISTORY_FRAMES: usize = 30;
/// People this near a trolley are in its trace [m, centre to centre].
const TRACE_NEAR_M: f64 = 2.5;

impl History {
    fn see(
        &mut self,
        t_ms: u64,
        at: &[(u32, [f64; 2], [f64; 2])],
        board: &[tillway::runtime::fleet::BoardEntry],
        people: &[([f32; 2], [f32; 2], f32)],
    ) {
        self.samples += 1;
        if self.samples % HISTORY_EVERY != 1 {
            return;
        }
        if self.frames.len() == HISTORY_FRAMES {
            self.frames.pop_front();
        }
        self.frames.push_back(Frame {
            t_ms,
            at: at.to_vec(),
            board: board.to_vec(),
            people: people.to_vec(),
        });
    }

    /// Trolley `n` over the kept frames, one line each: its true position and velocity, the
    /// board's position, velocity and trail for it, and every person within
    /// [`TRACE_NEAR_M`] (position, velocity).
    fn trace(&self, n: u32) -> String {
        let mut out = Vec::new();
        for f in &self.frames {
            let Some(&(_, p, u)) = f.at.iter().find(|e| e.0 == n) else {
                continue;
            };
            let told = f.board.iter().find(|e| e.trolley == n).map(|e| {
                let trail = e.trail.map(|t| [t.x, t.y]);
                ([e.pos.x, e.pos.y], [e.vel.x, e.vel.y], trail)
            });
            let near: Vec<String> = f
                .people
                .iter()
                .filter(|(c, _, _)| {
                    (p[0] - f64::from(c[0])).hypot(p[1] - f64::from(c[1])) < TRACE_NEAR_M
                })
                .map(|(c, v, _)| format!("{c:.2?} {v:.2?}"))
                .collect();
            out.push(format!(
                "    {} ms: true {p:.2?} {u:.2?}; board {told:.2?}; people {}",
                f.t_ms,
                near.join(", ")
            ));
        }
        out.join("\n")
    }
}

/// How a person at `c` walking `v` meets a trolley at `p` driving `u`: the closing speed
/// [m/s] (positive: coming closer), and the person's heading against the trolley's, in degrees
/// (0 walking with it, 180 straight at it; none when either stands).
fn encounter(p: [f64; 2], u: [f64; 2], c: [f64; 2], v: [f64; 2]) -> String {
    let (dx, dy) = (c[0] - p[0], c[1] - p[1]);
    let d = dx.hypot(dy).max(1e-9);
    let closing = ((u[0] - v[0]) * dx + (u[1] - v[1]) * dy) / d;
    let (su, sv) = (u[0].hypot(u[1]), v[0].hypot(v[1]));
    let angle = if su > 0.05 && sv > 0.05 {
        let cos = (u[0] * v[0] + u[1] * v[1]) / (su * sv);
        format!("{:.0}°", cos.clamp(-1.0, 1.0).acos().to_degrees())
    } else {
        "-".into()
    };
    format!(
        "trolley speed {su:.2}, other speed {sv:.2}, closing {closing:.2} m/s, heading apart {angle}"
    )
}

/// Issue 11's acceptance test, with the demo map's footprint (radius 0.25 m).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(
    debug_assertions,
    ignore = "real time: runs in the release build, `cargo test --release --test physical`"
)]
async fn thirty_physical_trolleys_among_shoppers_keep_their_margins_and_all_get_paid() {
    thirty_devices(None).await;
}

/// The same with a real trolley's footprint: radius 0.40 m (the demo store's aisles and lanes
/// leave room for it).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(
    debug_assertions,
    ignore = "real time: runs in the release build, `cargo test --release --test physical`"
)]
async fn thirty_physical_trolleys_of_a_real_size_keep_their_margins_and_all_get_paid() {
    thirty_devices(Some("0.40")).await;
}

/// Runs the thirty devices, their footprint radius `radius_m` [m] when given (else the map's).
async fn thirty_devices(radius_m: Option<&str>) {
    let _alone = ALONE.lock().await;
    let mut settings = vec![
        ("TILLWAY_SIM_SHOPPERS", SHOPPERS),
        ("TILLWAY_SIM_CASHIER", "1"),
        ("TILLWAY_SIM_SPEED", "1"),
        ("TILLWAY_MS_PER_LINE", "500"),
        ("TILLWAY_MS_PER_PAYMENT", "3000"),
    ];
    if let Some(r) = radius_m {
        settings.push(("TILLWAY_TROLLEY_RADIUS_M", r));
    }
    let Some(app) = TestApp::spawn_with(Engine::Sqlite, &settings).await else {
        return;
    };
    let fleet = fleet(&app);
    let radius = f64::from(fleet.map().world.radius_m());
    if let Some(r) = radius_m {
        let r: f64 = r.parse().expect("a radius");
        assert!(
            (radius - r).abs() < 1e-6,
            "the map's radius is {radius} m, not {r} m"
        );
    }
    let tokens = more_trolleys(&app, FIRST, FIRST + COUNT - 1).await;
    // Where the customers left them: aisle points clear of the shoppers already walking and
    // of the trolleys already on the floor (a trolley is never put down on a person, nor
    // against another trolley: a device put down 0.08 m from a shopper's passing trolley was
    // this test's closest pair of trolleys, 9 s in, in two runs). The shoppers walk on: when
    // too many stand near the aisle points, look again a moment later.
    let points = aisle_points(&fleet, usize::MAX);
    let deadline = Instant::now() + Duration::from_secs(30);
    let starts: Vec<[f64; 2]> = loop {
        let people = fleet.people();
        let snap = fleet.snapshot().await.expect("a snapshot");
        let others: Vec<[f64; 2]> = snap
            .trolleys
            .iter()
            .filter(|t| !(FIRST..FIRST + COUNT).contains(&i64::from(t.number)))
            .map(|t| [f64::from(t.pose.x), f64::from(t.pose.y)])
            .collect();
        let clear: Vec<[f64; 2]> = points
            .iter()
            .copied()
            .filter(|p| {
                people.iter().all(|(c, _, r)| {
                    (p[0] - f64::from(c[0])).hypot(p[1] - f64::from(c[1]))
                        > radius + f64::from(*r) + 1.5
                }) && others
                    .iter()
                    .all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) > 2.0 * radius + 1.5)
            })
            .take(COUNT as usize)
            .collect();
        if clear.len() == COUNT as usize {
            break clear;
        }
        assert!(
            Instant::now() < deadline,
            "{} aisle points clear of people, not {COUNT}",
            clear.len()
        );
        sleep(Duration::from_millis(200)).await;
    };
    let epoch = Instant::now();
    let mut devices: BTreeMap<u32, DeviceHandle> = BTreeMap::new();
    // The true poses of the devices still driving themselves: at the pickup bay the customer
    // takes the trolley (the device stops), and from there on it is not the planner's to keep
    // safe.
    type Truths = BTreeMap<u32, watch::Receiver<TrueSample>>;
    let active: Arc<Mutex<Truths>> = Default::default();
    for (k, (&n, token)) in tokens.iter().enumerate() {
        let mut cfg = DeviceConfig::new(app.url(""), n as u32, token.clone());
        cfg.driver.protocol = Protocol::V1;
        cfg.driver.body.limits.accel_mps2 = 1.5;
        cfg.driver.link.lag_ms = 150;
        cfg.driver.link.noise_m = 0.02;
        cfg.driver.link.drop_p = 0.05;
        cfg.driver.seed = n as u64;
        cfg.start = Some(starts[k]);
        cfg.epoch = Some(epoch);
        cfg.history_len = 100;
        let device = DeviceHandle::spawn(cfg).await.expect("a device starts");
        active.lock().unwrap().insert(n as u32, device.subscribe());
        devices.insert(n as u32, device);
    }
    // Every trolley on the board where its device stands before anyone checks out.
    let deadline = Instant::now() + Duration::from_secs(30);
    for &n in devices.keys() {
        loop {
            let t = fleet.trolley(n).await.expect("a trolley");
            if t.device {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "trolley {n}'s device never connected"
            );
            sleep(Duration::from_millis(50)).await;
        }
    }

    // The watcher, every 20 ms, on true positions.
    let watch = Arc::new(Mutex::new(Watch::default()));
    let done = tokio_util::sync::CancellationToken::new();
    let watcher = tokio::spawn({
        let (fleet, active, watch, done) =
            (fleet.clone(), active.clone(), watch.clone(), done.clone());
        async move {
            let world = &fleet.map().world;
            let mut history = History::default();
            while !done.is_cancelled() {
                let t_ms = epoch.elapsed().as_millis() as u64;
                let devices = active.lock().unwrap().clone();
                let mut at: Vec<(u32, [f64; 2], [f64; 2])> = devices
                    .iter()
                    .map(|(&n, d)| {
                        let s = *d.borrow();
                        (n, [s.x, s.y], [s.vx, s.vy])
                    })
                    .collect();
                // The other trolleys (the shoppers', the parked ones) where the board has them.
                let board = fleet.board();
                at.extend(
                    board
                        .iter()
                        .filter(|e| !devices.contains_key(&e.trolley))
                        .map(|e| {
                            let (p, v) = (e.pos.cast::<f64>(), e.vel.cast::<f64>());
                            (e.trolley, [p.x, p.y], [v.x, v.y])
                        }),
                );
                let people = fleet.people();
                history.see(t_ms, &at, &board, &people);
                let mut w = watch.lock().unwrap().clone();
                w.samples += 1;
                for (i, &(a, p, u)) in at.iter().enumerate() {
                    if !devices.contains_key(&a) {
                        continue;
                    }
                    let c = world.clearance_exact(Point2::new(p[0] as f32, p[1] as f32));
                    w.shelf.see(f64::from(c), || {
                        format!("trolley {a} at {p:.2?} driving {u:.2?}, t {t_ms} ms")
                    });
                    if f64::from(c) < SHELF_M {
                        w.breach(a, "shelf", t_ms, || {
                            let told = board
                                .iter()
                                .find(|e| e.trolley == a)
                                .map(|e| (e.pos, e.vel, world.clearance_exact(e.pos)));
                            format!(
                                "{t_ms} ms: trolley {a} {c:.3} m from a shelf at {p:.2?} driving \
                                 {u:.2?}; on the board (position, velocity, clearance): {told:.2?}"
                            )
                        });
                    }
                    for (j, &(b, q, v)) in at.iter().enumerate() {
                        if j == i || (devices.contains_key(&b) && j < i) {
                            continue;
                        }
                        let d = (p[0] - q[0]).hypot(p[1] - q[1]) - 2.0 * radius;
                        if d < TROLLEY_M {
                            w.breach(a.min(b), "trolley", t_ms, || {
                                let told = |n: u32| {
                                    board
                                        .iter()
                                        .find(|e| e.trolley == n)
                                        .map(|e| (e.pos, e.vel, e.trail))
                                };
                                format!(
                                    "{t_ms} ms: trolleys {a} at {p:.2?} and {b} at {q:.2?} {d:.3} m \
                                     apart: {}; on the board (position, velocity, trail): {a} \
                                     {:.2?}, {b} {:.2?}",
                                    encounter(p, u, q, v),
                                    told(a),
                                    told(b)
                                )
                            });
                        }
                        w.trolley.see(d, || {
                            format!(
                                "trolley {a} at {p:.2?} driving {u:.2?}, trolley {b} at \
                                 {q:.2?} driving {v:.2?}, t {t_ms} ms"
                            )
                        });
                    }
                    for (c, v, r) in &people {
                        let d = (p[0] - f64::from(c[0])).hypot(p[1] - f64::from(c[1]))
                            - radius
                            - f64::from(*r);
                        if d < PERSON_M {
                            let (c, v) = (
                                [f64::from(c[0]), f64::from(c[1])],
                                [f64::from(v[0]), f64::from(v[1])],
                            );
                            w.breach(a, "person", t_ms, || {
                                format!(
                                    "{t_ms} ms: trolley {a} at {p:.2?}, person at {c:.2?}, {d:.3} m: {}\n{}",
                                    encounter(p, u, c, v),
                                    history.trace(a)
                                )
                            });
                        }
                        w.person.see(d, || {
                            format!(
                                "trolley {a} at {p:.2?} driving {u:.2?}, person at {c:.2?} \
                                 walking {v:.2?}, t {t_ms} ms"
                            )
                        });
                    }
                }
                *watch.lock().unwrap() = w;
                sleep(Duration::from_millis(20)).await;
            }
        }
    });

    // Checkouts one every two seconds, as customers finish, over a minute.
    let (_, code) = bananas();
    let started = Instant::now();
    let mut seen: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    let mut counters = Vec::new();
    let numbers: Vec<u32> = devices.keys().copied().collect();
    for n in numbers {
        let r = app
            .post(
                &format!("/api/v1/trolleys/{n}/bill/scans"),
                &app.cashier(),
                json!({"scan_id": format!("d{n}"), "code": code}),
            )
            .await;
        assert_eq!(r.status, 201, "{}", r.text);
        let r = app
            .post(
                &format!("/api/v1/trolleys/{n}/checkout"),
                &app.cashier(),
                json!({}),
            )
            .await;
        assert_eq!(r.status, 200, "{}", r.text);
        for _ in 0..20 {
            observe(&mut devices, &active, &mut seen, &mut counters).await;
            sleep(Duration::from_millis(100)).await;
        }
    }

    // Every device hears its trolley paid and ready at the pickup bay.
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        observe(&mut devices, &active, &mut seen, &mut counters).await;
        let ready = seen
            .values()
            .filter(|p| p.iter().any(|s| s == "ready_for_pickup"))
            .count();
        if ready == COUNT as usize {
            break;
        }
        if Instant::now() > deadline {
            let w = watch.lock().unwrap().clone();
            panic!(
                "{ready} of {COUNT} trolleys at the pickup bay after {:.0} s; closest {w:?}\n{}",
                started.elapsed().as_secs_f64(),
                fleet_dump(&fleet).await
            );
        }
        sleep(Duration::from_millis(100)).await;
    }
    done.cancel();
    watcher.await.expect("the watcher ran");
    let w = watch.lock().unwrap().clone();
    eprintln!(
        "30 physical trolleys (radius {radius:.2} m) paid and at the pickup bay after {:.0} s ({} samples); closest on \
         true positions: shelves {:.3} m {:?}, trolleys {:.3} m {:?}, people {:.3} m {:?}",
        started.elapsed().as_secs_f64(),
        w.samples,
        w.shelf.metres,
        w.shelf.what,
        w.trolley.metres,
        w.trolley.what,
        w.person.metres,
        w.person.what,
    );
    // `paid` lasts one message: a device may hear `to_pickup` next in the same poll.
    for (n, p) in &seen {
        for phase in ["to_queue", "at_till", "to_pickup", "ready_for_pickup"] {
            assert!(
                p.iter().any(|s| s == phase),
                "trolley {n}: {phase} missing: {p:?}"
            );
        }
    }
    let dropped: u64 = counters.iter().map(|c| c.poses_dropped).sum();
    let sent: u64 = counters.iter().map(|c| c.poses_sent).sum();
    assert!(dropped > 0 && sent > 1_000, "drops {dropped}, sent {sent}");
    if !w.breaches.is_empty() {
        eprintln!(
            "{} breaches of the margins:\n{}",
            w.breaches.len(),
            w.breaches.join("\n")
        );
    }
    assert!(w.shelf.metres >= SHELF_M, "shelves {w:?}");
    assert!(w.trolley.metres >= TROLLEY_M, "trolleys {w:?}");
    assert!(w.person.metres >= PERSON_M, "people {w:?}");
}

/// Notes each device's phase as it changes; one at the pickup bay is the customer's now: its
/// device stops, and its counters are kept.
async fn observe(
    devices: &mut BTreeMap<u32, DeviceHandle>,
    active: &Mutex<BTreeMap<u32, watch::Receiver<TrueSample>>>,
    seen: &mut BTreeMap<u32, Vec<String>>,
    counters: &mut Vec<tillway::device::driver::Counters>,
) {
    let mut taken = Vec::new();
    for (&n, d) in devices.iter() {
        let phases = seen.entry(n).or_default();
        if let Some(p) = d.status().phase.and_then(|p| p.phase)
            && phases.last() != Some(&p)
        {
            if p == "ready_for_pickup" {
                taken.push(n);
            }
            phases.push(p);
        }
    }
    for n in taken {
        active.lock().unwrap().remove(&n);
        if let Some(d) = devices.remove(&n) {
            counters.push(d.counters());
            d.stop().await;
        }
    }
}
