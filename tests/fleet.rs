//! The living store's runtime, end to end on the demo store, in paused tokio time: one trolley's
//! trip, 30 trolleys at once (checked at every tick), closing a till, a stale device and a
//! restore from persisted records.

mod support;

use std::collections::BTreeMap;
use std::time::Duration;

use tillway::domain::till_queue::{QueueConfig, TillQueues};
use tillway::domain::trip::TripPhase;
use tillway::geometry::{Real, demo_store};
use tillway::runtime::fleet::sim::{self, DirectCashier, DirectShop};
use tillway::runtime::fleet::{
    AlertKind, DriveMode, Fleet, FleetConfig, FleetError, FleetEvent, MemoryStore, PersonReport,
    Pose, SimConfig, TripRecord, TrolleyEvent, TrolleyFeed,
};
use tokio::sync::broadcast::error::TryRecvError;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// Trolley footprint of the demo store [m].
const R: Real = 0.25;
/// Checks allow this much numerical slack [m].
const EPS: Real = 1e-3;

fn cfg() -> FleetConfig {
    FleetConfig {
        // Quick cashiers keep the simulated minutes (and the test's run time) short.
        queue: QueueConfig {
            ms_per_line: 1_000,
            ms_per_payment: 10_000,
            clearance_m: 2.0,
        },
        ..FleetConfig::default()
    }
}

struct Running {
    fleet: Fleet,
    token: CancellationToken,
    tasks: TaskTracker,
    store: MemoryStore,
}

async fn start(cfg: FleetConfig) -> Running {
    let token = CancellationToken::new();
    let tasks = TaskTracker::new();
    let store = MemoryStore::default();
    let fleet = Fleet::start(
        cfg,
        demo_store(),
        1,
        store.clone(),
        token.clone(),
        tasks.clone(),
    )
    .await
    .unwrap();
    Running {
        fleet,
        token,
        tasks,
        store,
    }
}

/// A new process: the trolleys of `records` where they were saved, their trips restored.
async fn restart(records: Vec<TripRecord>, queues: Option<TillQueues>) -> Running {
    let run = start(cfg()).await;
    for r in &records {
        run.fleet
            .add_trolley(r.trolley, Some([r.pose.x, r.pose.y]))
            .await
            .unwrap();
    }
    run.fleet.restore(records, queues).await.unwrap();
    run
}

impl Running {
    async fn stop(self) {
        self.token.cancel();
        self.tasks.close();
        self.tasks.wait().await;
    }
}

/// Aisle points of the demo store at least 2 m apart (start places for trolleys):
/// [`support::fleet::aisle_starts`] in the fleet's own [`Real`]s (which those `f64`s were made
/// from, so back they come unchanged).
fn aisle_starts(fleet: &Fleet, n: usize) -> Vec<[Real; 2]> {
    support::fleet::aisle_starts(fleet, n)
        .into_iter()
        .map(|[x, y]| [x as Real, y as Real])
        .collect()
}

fn tick(fleet: &Fleet) -> Duration {
    Duration::from_millis(fleet.config().tick_ms)
}

/// Phases seen on a trolley's feed, consecutive duplicates dropped (`None` = free).
fn drain(feed: &mut TrolleyFeed, into: &mut Vec<Option<TripPhase>>) {
    loop {
        match feed.events.try_recv() {
            Ok(TrolleyEvent::Phase(info)) => {
                if into.last() != Some(&info.phase) {
                    into.push(info.phase);
                }
            }
            Ok(_) => {}
            Err(TryRecvError::Lagged(n)) => panic!("trolley feed lagged {n}"),
            Err(_) => return,
        }
    }
}

fn full_trip() -> Vec<Option<TripPhase>> {
    use TripPhase::*;
    [
        Shopping,
        ToQueue,
        Queued,
        ToTill,
        AtTill,
        Paid,
        ToPickup,
        ReadyForPickup,
        Released,
        Returning,
        Parked,
    ]
    .into_iter()
    .map(Some)
    .collect()
}

/// The phases of a whole trip up to its end: collected (`released`) and, if the run went on
/// that long, back to the bay (`returning`) and parked there.
fn assert_trip_to_its_end(phases: &[Option<TripPhase>], n: u32) {
    let full = full_trip();
    let released = full.len() - 2;
    assert!(
        phases.len() >= released && phases.len() <= full.len() && phases == &full[..phases.len()],
        "trolley {n}: {phases:?}"
    );
}

/// Whether a trip is over (or there is none): released, returning to the bay, parked.
fn over(phase: Option<TripPhase>) -> bool {
    phase.is_none_or(TripPhase::is_over)
}

#[tokio::test(start_paused = true)]
async fn one_trolley_drives_from_an_aisle_to_a_till_in_phase_order() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    fleet.add_trolley(7, Some([8.0, 10.0])).await.unwrap();
    let mut feed = fleet.feed(7).unwrap();
    let mut dash = fleet.subscribe();
    fleet.start_shopping(7).await.unwrap();
    let a = fleet.checkout(7, 5).await.unwrap();
    assert_eq!((a.queue_position, a.slot), (1, Some(0)));
    let mut phases = Vec::new();
    let mut waypoints = 0;
    for _ in 0..20_000 {
        tokio::time::sleep(tick(fleet)).await;
        drain(&mut feed, &mut phases);
        while let Ok(ev) = dash.try_recv() {
            if matches!(ev, FleetEvent::Waypoint { trolley: 7, .. }) {
                waypoints += 1;
            }
        }
        match phases.last() {
            Some(Some(TripPhase::AtTill)) => fleet.paid(7).await.unwrap(),
            Some(Some(TripPhase::ReadyForPickup)) => fleet.taken(7).await.unwrap(),
            Some(Some(TripPhase::Parked)) => break,
            _ => {}
        }
    }
    assert_eq!(phases, full_trip());
    assert!(waypoints > 100, "only {waypoints} waypoints published");
    assert!(feed.waypoints.borrow().is_some());
    // It was at the till it was sent to, within the stop tolerance, before leaving.
    let (records, _) = run.store.load();
    let last = records.iter().find(|r| r.trolley == 7).unwrap();
    assert_eq!(last.trip.unwrap().phase, TripPhase::Parked);
    // Parked on a spot of the trolley bay.
    let at = fleet.trolley(7).await.unwrap().pose;
    let spot = fleet.map().bay[last.trip.unwrap().spot.unwrap() as usize];
    assert!(
        (spot - nalgebra::Point2::new(at.x, at.y)).norm() <= fleet.config().spot_tolerance_m,
        "parked at {at:?}, its spot is {spot:?}"
    );
    run.stop().await;
}

#[tokio::test(start_paused = true)]
async fn thirty_trolleys_all_reach_a_till_and_get_paid_without_touching() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    // Four shoppers (trolleys 1–4) walk the aisles as people; trolleys 10–39 check out.
    let starts = aisle_starts(fleet, 34);
    for (k, p) in starts.iter().enumerate() {
        let n = if k < 4 { k as u32 + 1 } else { k as u32 + 6 };
        fleet.add_trolley(n, Some(*p)).await.unwrap();
    }
    let sim_cfg = SimConfig {
        shoppers: 4,
        items: (2, 4),
        stops: 2,
        pickup_delay_ms: 5_000,
        ..SimConfig::default()
    };
    sim::spawn(
        fleet,
        sim_cfg,
        DirectShop::new(fleet.clone()),
        DirectCashier(fleet.clone()),
    );
    let ours: Vec<u32> = (10..40).collect();
    let mut feeds: BTreeMap<u32, TrolleyFeed> =
        ours.iter().map(|&n| (n, fleet.feed(n).unwrap())).collect();
    let mut phases: BTreeMap<u32, Vec<Option<TripPhase>>> = BTreeMap::new();
    // Checkouts spread over one simulated minute: one every two seconds.
    let world = &fleet.map().world;
    let mut next = 0usize;
    let mut worst_pair = Real::INFINITY;
    let mut worst_static = Real::INFINITY;
    let mut worst_person = Real::INFINITY;
    let mut ticks = 0u64;
    let done = |phases: &BTreeMap<u32, Vec<Option<TripPhase>>>| {
        ours.iter().all(|n| {
            phases
                .get(n)
                .is_some_and(|p| p.last().is_some_and(|l| over(*l)) && p.len() > 2)
        })
    };
    while !done(&phases) {
        if ticks >= 9_000 {
            let snap = fleet.snapshot().await.unwrap();
            for t in &snap.trolleys {
                if t.phase.phase.is_some() || fleet.drive_mode(t.number) != Some(DriveMode::Arrived)
                {
                    eprintln!(
                        "{} {:?} at ({:.2}, {:.2}) {:?} path {:?}",
                        t.number,
                        t.phase,
                        t.pose.x,
                        t.pose.y,
                        fleet.drive_mode(t.number),
                        t.path
                    );
                }
            }
            eprintln!("tills {:?}", snap.tills);
            panic!("deadlock: not done after 15 simulated minutes");
        }
        if next < ours.len() && ticks.is_multiple_of(20) {
            let n = ours[next];
            fleet.start_shopping(n).await.unwrap();
            fleet.checkout(n, 3 + (n % 5)).await.unwrap();
            next += 1;
        }
        tokio::time::sleep(tick(fleet)).await;
        ticks += 1;
        if ticks.is_multiple_of(1_200) {
            let snap = fleet.snapshot().await.unwrap();
            let mut count: BTreeMap<String, u32> = BTreeMap::new();
            for t in snap.trolleys.iter().filter(|t| t.number >= 10) {
                let mode = fleet.drive_mode(t.number);
                *count
                    .entry(format!("{:?}/{mode:?}", t.phase.phase))
                    .or_default() += 1;
            }
            eprintln!("t = {} s: {count:?}", ticks / 10);
        }
        for (&n, f) in feeds.iter_mut() {
            drain(f, phases.entry(n).or_default());
        }
        let pos = fleet.positions();
        for (i, (a, p)) in pos.iter().enumerate() {
            let pa = nalgebra::Point2::new(p[0], p[1]);
            worst_static = worst_static.min(world.clearance_exact(pa));
            for (b, q) in &pos[i + 1..] {
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() - 2.0 * R;
                assert!(
                    d > -EPS,
                    "trolleys {a} and {b} overlap by {:.3} m at tick {ticks}",
                    -d
                );
                worst_pair = worst_pair.min(d);
            }
            for (c, _, r) in fleet.people() {
                let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() - R - r;
                assert!(
                    d > -EPS,
                    "trolley {a} touches a person by {:.3} m at tick {ticks}",
                    -d
                );
                worst_person = worst_person.min(d);
            }
            assert!(
                world.clearance_exact(pa) > -EPS,
                "trolley {a} touches a shelf at tick {ticks}: {p:?} clearance {:.3}, people {:?}",
                world.clearance_exact(pa),
                fleet.people()
            );
        }
    }
    for n in &ours {
        assert_trip_to_its_end(&phases[n], *n);
    }
    eprintln!(
        "30 trolleys done after {:.0} s simulated; closest: trolleys {worst_pair:.3} m, \
         shelves {worst_static:.3} m, people {worst_person:.3} m",
        ticks as f64 * 0.1
    );
    run.stop().await;
}

/// Waits until `cond` holds on a snapshot (at most `limit` ticks).
async fn until(
    fleet: &Fleet,
    limit: u32,
    cond: impl Fn(&tillway::runtime::fleet::FleetSnapshot) -> bool,
) {
    for _ in 0..limit {
        if cond(&fleet.snapshot().await.unwrap()) {
            return;
        }
        tokio::time::sleep(tick(fleet)).await;
    }
    panic!(
        "condition not reached: {:?}",
        fleet.snapshot().await.unwrap().tills
    );
}

fn phase_of(s: &tillway::runtime::fleet::FleetSnapshot, n: u32) -> Option<TripPhase> {
    s.trolleys
        .iter()
        .find(|t| t.number == n)
        .and_then(|t| t.phase.phase)
}

#[tokio::test(start_paused = true)]
async fn closing_a_till_sends_its_queue_to_the_others() {
    let run = start(FleetConfig {
        rebalance_min_gain_ms: u64::MAX,
        ..cfg()
    })
    .await;
    let fleet = &run.fleet;
    for (k, p) in aisle_starts(fleet, 5).into_iter().enumerate() {
        fleet.add_trolley(k as u32 + 1, Some(p)).await.unwrap();
    }
    fleet.close_till(2).await.unwrap();
    fleet.close_till(3).await.unwrap();
    for n in 1..=5 {
        let a = fleet.checkout(n, 4).await.unwrap();
        assert_eq!(a.till, 1);
    }
    // Everyone in till 1's lane, the head at the till.
    until(fleet, 6_000, |s| {
        (1..=5).all(|n| matches!(phase_of(s, n), Some(TripPhase::Queued | TripPhase::AtTill)))
    })
    .await;
    fleet.open_till(2).await.unwrap();
    fleet.open_till(3).await.unwrap();
    let moved = fleet.close_till(1).await.unwrap();
    assert_eq!(moved.len(), 4, "{moved:?}");
    assert!(moved.iter().all(|r| r.from == 1 && r.to.till != 1));
    let snap = fleet.snapshot().await.unwrap();
    let t1 = snap.tills.iter().find(|t| t.id == 1).unwrap();
    assert!(!t1.open && t1.queue.is_empty() && t1.serving.is_some());
    for r in &moved {
        let t = snap
            .trolleys
            .iter()
            .find(|t| t.number == r.trolley)
            .unwrap();
        assert_eq!(t.phase.phase, Some(TripPhase::ToQueue));
        assert_eq!(t.phase.till, Some(r.to.till));
    }
    // The cashiers serve everyone; nobody is lost on the way.
    sim::spawn(
        fleet,
        SimConfig {
            pickup_delay_ms: 1_000,
            ..SimConfig::default()
        },
        DirectShop::new(fleet.clone()),
        DirectCashier(fleet.clone()),
    );
    until(fleet, 30_000, |s| (1..=5).all(|n| over(phase_of(s, n)))).await;
    run.stop().await;
}

#[tokio::test(start_paused = true)]
async fn a_stale_device_stops_its_trolley_and_raises_an_alert() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    fleet.add_trolley(3, Some([8.0, 10.0])).await.unwrap();
    let mut feed = fleet.feed(3).unwrap();
    let mut dash = fleet.subscribe();
    fleet.connect_device(3).unwrap();
    let pose = Pose {
        x: 8.0,
        y: 10.0,
        heading_rad: 0.0,
        speed_mps: 0.0,
    };
    fleet.checkout(3, 2).await.unwrap();
    // Fresh poses for a while: it is told where to go, not stopped.
    for _ in 0..10 {
        fleet.report_pose(3, pose).unwrap();
        tokio::time::sleep(tick(fleet)).await;
    }
    let wp = feed.waypoints.borrow().unwrap();
    assert!(wp.x > 8.0, "waypoint leads towards the tills: {wp:?}");
    // Silence: after the stale timeout it is stopped and the dashboard alerted.
    tokio::time::sleep(Duration::from_millis(fleet.config().pose_stale_ms + 500)).await;
    let mut got_stop = false;
    while let Ok(ev) = feed.events.try_recv() {
        got_stop |= ev == TrolleyEvent::Stop;
    }
    assert!(got_stop);
    let mut alert = false;
    while let Ok(ev) = dash.try_recv() {
        alert |= ev
            == FleetEvent::Alert {
                trolley: 3,
                kind: AlertKind::StalePose,
            };
    }
    assert!(alert);
    assert!(fleet.trolley(3).await.unwrap().stopped);
    // A pose again: it resumes.
    fleet.report_pose(3, pose).unwrap();
    tokio::time::sleep(tick(fleet) * 2).await;
    let mut resumed = false;
    while let Ok(ev) = feed.events.try_recv() {
        resumed |= ev == TrolleyEvent::Resume;
    }
    assert!(resumed);
    assert!(!fleet.trolley(3).await.unwrap().stopped);
    // A pose far outside the store (a lost or lying device) is refused, and changes nothing.
    for (x, y) in [(1e30, 10.0), (8.0, -1e6), (-6.0, 10.0), (f32::NAN, 10.0)] {
        let far = Pose { x, y, ..pose };
        assert_eq!(
            fleet.report_pose(3, far),
            Err(FleetError::BadPosition),
            "{x}, {y}"
        );
    }
    tokio::time::sleep(tick(fleet) * 2).await;
    let wp = feed.waypoints.borrow().unwrap();
    assert!(
        (wp.x - 8.0).abs() < 1.0 && (wp.y - 10.0).abs() < 1.0,
        "{wp:?}"
    );
    run.stop().await;
}

#[tokio::test(start_paused = true)]
async fn restore_puts_queued_trolleys_back_in_their_queue() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    for (k, p) in aisle_starts(fleet, 5).into_iter().enumerate() {
        fleet.add_trolley(k as u32 + 1, Some(p)).await.unwrap();
    }
    fleet.close_till(2).await.unwrap();
    fleet.close_till(3).await.unwrap();
    for n in 1..=5 {
        fleet.checkout(n, 4).await.unwrap();
    }
    until(fleet, 6_000, |s| {
        (1..=5).all(|n| matches!(phase_of(s, n), Some(TripPhase::Queued | TripPhase::AtTill)))
            && (1..=5).all(|n| fleet.drive_mode(n) == Some(DriveMode::Arrived))
    })
    .await;
    let before = fleet.snapshot().await.unwrap();
    let store = run.store.clone();
    run.stop().await;

    // A new process: same trolleys, the persisted records.
    let (records, queues) = store.load();
    assert!(queues.is_some());
    let run = restart(records, queues).await;
    let fleet = &run.fleet;
    let after = fleet.snapshot().await.unwrap();
    assert_eq!(before.tills, after.tills);
    for t in &before.trolleys {
        let a = after
            .trolleys
            .iter()
            .find(|x| x.number == t.number)
            .unwrap();
        assert_eq!(a.phase, t.phase, "trolley {}", t.number);
        let moved = ((a.pose.x - t.pose.x).powi(2) + (a.pose.y - t.pose.y).powi(2)).sqrt();
        assert!(
            moved < 0.5,
            "trolley {} restored {moved:.2} m away",
            t.number
        );
    }
    // And they go on: every one is served.
    sim::spawn(
        fleet,
        SimConfig {
            pickup_delay_ms: 1_000,
            ..SimConfig::default()
        },
        DirectShop::new(fleet.clone()),
        DirectCashier(fleet.clone()),
    );
    until(fleet, 30_000, |s| (1..=5).all(|n| over(phase_of(s, n)))).await;
    run.stop().await;
}

#[tokio::test(start_paused = true)]
async fn a_trolley_restored_short_of_its_till_whose_bill_was_paid_leaves_for_pickup() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    let starts = aisle_starts(fleet, 4);
    for (k, p) in starts.iter().take(3).enumerate() {
        fleet.add_trolley(k as u32 + 1, Some(*p)).await.unwrap();
    }
    fleet.close_till(2).await.unwrap();
    fleet.close_till(3).await.unwrap();
    for n in 1..=3 {
        fleet.checkout(n, 4).await.unwrap();
    }
    // Whoever gets there first is served; the next stands in the queue.
    let first = |s: &tillway::runtime::fleet::FleetSnapshot, p| {
        (1..=3).find(|&n| phase_of(s, n) == Some(p))
    };
    until(fleet, 6_000, |s| {
        first(s, TripPhase::AtTill).is_some() && first(s, TripPhase::Queued).is_some()
    })
    .await;
    let s = fleet.snapshot().await.unwrap();
    let (a, b) = (
        first(&s, TripPhase::AtTill).unwrap(),
        first(&s, TripPhase::Queued).unwrap(),
    );
    let c = 6 - a - b;
    let store = run.store.clone();
    run.stop().await;

    // The crash lost a's arrival at the till: its latest record is `to_till`, while the bill
    // (written first, in the database) was paid at the till.
    let (mut records, queues) = store.load();
    for r in records.iter_mut().filter(|r| r.trolley == a) {
        let t = r.trip.as_mut().unwrap();
        assert_eq!(t.phase, TripPhase::AtTill);
        t.phase = TripPhase::ToTill;
        // Far from the till (its pose record is older too): it stays `to_till` for a while.
        r.pose.x = starts[3][0];
        r.pose.y = starts[3][1];
    }
    let run = restart(records, queues).await;
    let fleet = &run.fleet;
    let s = fleet.snapshot().await.unwrap();
    assert_eq!(phase_of(&s, a), Some(TripPhase::ToTill));
    assert_eq!(phase_of(&s, b), Some(TripPhase::Queued));
    fleet.settled(a).await.unwrap();
    // b queued with a paid bill (two records lost) leaves the queue for pickup too.
    fleet.settled(b).await.unwrap();
    let s = fleet.snapshot().await.unwrap();
    assert_eq!(phase_of(&s, a), Some(TripPhase::ToPickup));
    assert_eq!(phase_of(&s, b), Some(TripPhase::ToPickup));
    let till = &s.tills[0];
    assert_eq!(till.serving, None, "{s:?}");
    assert!(
        !till.queue.contains(&a) && !till.queue.contains(&b),
        "{s:?}"
    );
    // Settling again changes nothing; a trolley without a trip cannot be settled.
    fleet.settled(a).await.unwrap();
    fleet.add_trolley(9, None).await.unwrap();
    assert!(fleet.settled(9).await.is_err());
    // The till is free again: c is served.
    until(fleet, 6_000, |s| phase_of(s, c) == Some(TripPhase::AtTill)).await;
    run.stop().await;
}

#[tokio::test(start_paused = true)]
async fn a_trolley_that_cannot_progress_raises_stuck_until_it_moves_on() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    fleet.add_trolley(3, Some([8.0, 10.0])).await.unwrap();
    let mut dash = fleet.subscribe();
    // A ring of people round it, 0.1 m apart: no way out.
    let ring: Vec<PersonReport> = (0..8)
        .map(|k| {
            let a = k as Real * std::f32::consts::TAU / 8.0;
            PersonReport {
                x: 8.0 + 0.9 * a.cos(),
                y: 10.0 + 0.9 * a.sin(),
                vx: 0.0,
                vy: 0.0,
                radius_m: 0.3,
                ttl_ms: 600_000,
            }
        })
        .collect();
    fleet.report_people(7, &ring, true);
    fleet.checkout(3, 2).await.unwrap();
    let mut seen = Vec::new();
    let mut collect = |dash: &mut tokio::sync::broadcast::Receiver<FleetEvent>| {
        while let Ok(ev) = dash.try_recv() {
            if let FleetEvent::Alert { trolley: 3, kind } = ev {
                seen.push(kind);
            }
        }
        seen.clone()
    };
    // Not yet after 25 s (simulated: SIM_SPEED 1); raised once after 30 s.
    tokio::time::sleep(Duration::from_secs(25)).await;
    assert!(!collect(&mut dash).contains(&AlertKind::Stuck));
    tokio::time::sleep(Duration::from_secs(10)).await;
    assert_eq!(collect(&mut dash), vec![AlertKind::Stuck]);
    tokio::time::sleep(Duration::from_secs(20)).await;
    assert_eq!(collect(&mut dash), vec![AlertKind::Stuck], "raised once");
    // The people step aside: it drives on, and the alert ends.
    fleet.report_people(7, &[], true);
    tokio::time::sleep(Duration::from_secs(5)).await;
    assert_eq!(
        collect(&mut dash),
        vec![AlertKind::Stuck, AlertKind::Unstuck]
    );
    let s = fleet.snapshot().await.unwrap();
    let t = s.trolleys.iter().find(|t| t.number == 3).unwrap();
    assert!(t.pose.x > 8.5, "it moved on: {:?}", t.pose);
    run.stop().await;
}

#[tokio::test(start_paused = true)]
async fn a_trolley_without_a_slot_waits_in_its_aisle_and_elsewhere_at_a_waiting_spot() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    let starts = aisle_starts(fleet, 6);
    for (k, p) in starts.iter().enumerate() {
        fleet.add_trolley(k as u32 + 1, Some(*p)).await.unwrap();
    }
    // Trolley 7 checks out in the open floor in front of the tills.
    let open_floor = [43.0, 20.0];
    fleet.add_trolley(7, Some(open_floor)).await.unwrap();
    fleet.close_till(2).await.unwrap();
    fleet.close_till(3).await.unwrap();
    let slots = fleet.map().till(1).unwrap().slots.len() as u32;
    assert_eq!(slots, 5);
    for n in 1..=7 {
        let a = fleet.checkout(n, 2).await.unwrap();
        assert_eq!(a.till, 1);
        assert_eq!(a.slot.is_some(), n <= slots, "trolley {n}: {a:?}");
    }
    let at = |s: &tillway::runtime::fleet::FleetSnapshot, n: u32| {
        let t = s.trolleys.iter().find(|t| t.number == n).unwrap();
        [t.pose.x, t.pose.y]
    };
    let dist = |a: [Real; 2], b: [Real; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    tokio::time::sleep(Duration::from_secs(5)).await;
    let s = fleet.snapshot().await.unwrap();
    // The five with slots are on their way; 6 stays where it shopped; 7 leaves the open floor.
    for n in 1..=slots {
        assert!(dist(at(&s, n), starts[n as usize - 1]) > 1.0, "trolley {n}");
    }
    assert!(dist(at(&s, 6), starts[5]) < 1e-3, "{:?}", at(&s, 6));
    assert_eq!(phase_of(&s, 6), Some(TripPhase::ToQueue));
    let waiting = fleet.map().till(1).unwrap().waiting.clone();
    let spot = |p: [Real; 2]| {
        waiting
            .iter()
            .map(|w| dist(p, [w.x, w.y]))
            .fold(Real::INFINITY, Real::min)
    };
    assert!(
        spot(at(&s, 7)) < spot(open_floor) - 1.0,
        "trolley 7 heads for a waiting spot: {:?}",
        at(&s, 7)
    );
    // Slots free up as the head is served: both get one and reach the till in turn.
    let cashier = tokio::spawn({
        let fleet = fleet.clone();
        async move {
            loop {
                let s = fleet.snapshot().await.unwrap();
                for t in s
                    .trolleys
                    .iter()
                    .filter(|t| t.phase.phase == Some(TripPhase::AtTill))
                {
                    let _ = fleet.paid(t.number).await;
                }
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        }
    });
    until(fleet, 20_000, |s| {
        [6, 7].iter().all(|&n| {
            matches!(
                phase_of(s, n),
                Some(TripPhase::ToPickup | TripPhase::ReadyForPickup)
            )
        })
    })
    .await;
    cashier.abort();
    run.stop().await;
}

#[tokio::test(start_paused = true)]
async fn a_trolley_walled_in_by_standing_trolleys_plans_round_them() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    // Trolley 1 shops in the aisle between gondolas 1 and 3 (x 6–10, y 5–15); its way to the
    // tills leads north out of the aisle, and seven parked trolleys stand across it, 5 cm apart.
    fleet.add_trolley(1, Some([8.0, 12.0])).await.unwrap();
    let wall: Vec<[Real; 2]> = (0..7).map(|k| [6.3 + 0.55 * k as Real, 13.5]).collect();
    for (k, p) in wall.iter().enumerate() {
        fleet.add_trolley(10 + k as u32, Some(*p)).await.unwrap();
    }
    let a = fleet.checkout(1, 3).await.unwrap();
    let path = fleet.trolley(1).await.unwrap().path;
    assert!(
        path.first().is_some_and(|p| p[1] > 13.5),
        "the map's route leads north through the wall: {path:?}"
    );
    // Stuck behind the wall, it plans round the standing trolleys: out of the aisle's south
    // end and round the gondola, to its queue.
    until(fleet, 3_000, |s| {
        matches!(
            phase_of(s, 1),
            Some(TripPhase::Queued | TripPhase::ToTill | TripPhase::AtTill)
        )
    })
    .await;
    let s = fleet.snapshot().await.unwrap();
    assert_eq!(
        s.trolleys
            .iter()
            .find(|t| t.number == 1)
            .unwrap()
            .phase
            .till,
        Some(a.till)
    );
    for (k, p) in wall.iter().enumerate() {
        let t = s
            .trolleys
            .iter()
            .find(|t| t.number == 10 + k as u32)
            .unwrap();
        assert_eq!([t.pose.x, t.pose.y], *p, "the wall stood still");
    }
    run.stop().await;
}

/// Walks a simulated shopper (`source`) from `from` to `to` in its own task.
fn spawn_walker(
    fleet: &Fleet,
    sim_cfg: &SimConfig,
    source: u64,
    speed_mps: Real,
    from: [Real; 2],
    to: [Real; 2],
) -> tokio::task::JoinHandle<nalgebra::Point2<Real>> {
    let (fleet, sim_cfg) = (fleet.clone(), sim_cfg.clone());
    tokio::spawn(async move {
        let (from, to) = (
            nalgebra::Point2::new(from[0], from[1]),
            nalgebra::Point2::new(to[0], to[1]),
        );
        sim::walk(&fleet, &sim_cfg, source, speed_mps, from, to).await
    })
}

fn dist(a: [Real; 2], b: [Real; 2]) -> Real {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[tokio::test(start_paused = true)]
async fn issue_11_a_walker_goes_round_a_parked_trolley_keeping_the_comfort_distance() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    // Trolley 5 parked in the middle of the aisle between gondolas 1 and 3 (x 6–10, y 5–15);
    // a shopper walks up the aisle through where it stands.
    let parked = [8.0, 10.0];
    fleet.add_trolley(5, Some(parked)).await.unwrap();
    let sim_cfg = SimConfig {
        walk_round_trolleys: true,
        ..SimConfig::default()
    };
    let (from, to) = ([8.0, 6.0], [8.0, 14.0]);
    let walker = spawn_walker(fleet, &sim_cfg, 77, 1.5, from, to);
    let (mut closest, mut ticks) = (Real::INFINITY, 0u32);
    let mut aside: Real = 0.0;
    while !walker.is_finished() {
        tokio::time::sleep(tick(fleet)).await;
        ticks += 1;
        assert!(ticks < 300, "the walk never ends");
        let people = fleet.people();
        let Some(&(at, _, r)) = people.first() else {
            continue;
        };
        assert_eq!(people.len(), 1);
        // Footprint to footprint, every tick.
        let gap = dist(at, parked) - R - r;
        assert!(
            gap >= sim_cfg.comfort_m - EPS,
            "the walker came {gap:.3} m from the parked trolley at {at:?} (tick {ticks})"
        );
        closest = closest.min(gap);
        aside = aside.max((at[0] - parked[0]).abs());
    }
    let end = walker.await.unwrap();
    assert!(dist([end.x, end.y], to) < EPS, "it got there: {end:?}");
    assert!(aside > 0.9, "it went round, {aside:.2} m aside");
    // Straight on it is 8 m (5.3 s at 1.5 m/s): the detour costs little, and it never waited.
    assert!(ticks <= 60, "{ticks} ticks");
    let board = fleet.board();
    assert_eq!(
        [board[0].pos.x, board[0].pos.y],
        parked,
        "the trolley stood"
    );
    eprintln!(
        "walked round the parked trolley in {:.1} s; closest footprint gap {closest:.3} m",
        f64::from(ticks) * 0.1
    );
    run.stop().await;
}

#[tokio::test(start_paused = true)]
async fn issue_11_a_walker_crossing_a_moving_trolleys_way_never_stops() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    // Trolley 1 drives east along the cross aisle (y 15–25, open floor) from x 12 to x 26; a
    // shopper crosses its way northwards at x 19, at 1.5 m/s, timed to meet it.
    fleet.add_trolley(1, Some([12.0, 20.0])).await.unwrap();
    fleet.drive_to(1, [26.0, 20.0]).await.unwrap();
    let sim_cfg = SimConfig {
        walk_round_trolleys: true,
        ..SimConfig::default()
    };
    let speed: Real = 1.5;
    let (from, to) = ([19.0, 16.0], [19.0, 24.0]);
    tokio::time::sleep(Duration::from_secs(5)).await;
    let trolley = |fleet: &Fleet| {
        let e = fleet.board()[0];
        ([e.pos.x, e.pos.y], e.vel.norm())
    };
    assert!(trolley(fleet).1 > 0.5, "the trolley is on its way");
    let walker = spawn_walker(fleet, &sim_cfg, 78, speed, from, to);
    let (mut ticks, mut moving_ticks, mut closest) = (0u32, 0u32, Real::INFINITY);
    let (mut crossed_in_front, mut pace, mut full) = (false, 0.0, false);
    while !walker.is_finished() {
        tokio::time::sleep(tick(fleet)).await;
        ticks += 1;
        assert!(ticks < 200, "the walk never ends");
        let Some(&(at, v, r)) = fleet.people().first() else {
            continue;
        };
        if dist(at, to) < EPS {
            continue; // arrived: it stands
        }
        let (p, trolley_speed) = trolley(fleet);
        closest = closest.min(dist(at, p) - R - r);
        if trolley_speed >= 0.05 {
            moving_ticks += 1;
            // Getting up to its speed from a stand (`walkers::START_MPS2`), never slower.
            let walked = (v[0].powi(2) + v[1].powi(2)).sqrt();
            assert!(
                walked >= pace - 1e-3 && walked <= speed + 1e-3,
                "tick {ticks}: the walker at {at:?} goes {walked:.3} m/s after {pace:.3} while \
                 the trolley at {p:?} moves at {trolley_speed:.2} m/s"
            );
            pace = walked;
            full |= (walked - speed).abs() < 1e-3;
            // Crossing the trolley's way (y 20) ahead of it, within 3 m.
            crossed_in_front |= (at[1] - 20.0).abs() < 0.6 && (0.0..3.0).contains(&(at[0] - p[0]));
        }
    }
    let end = walker.await.unwrap();
    assert!(dist([end.x, end.y], to) < EPS, "it got there: {end:?}");
    assert!(
        moving_ticks > 10,
        "the trolley moved while it walked: {moving_ticks} ticks"
    );
    assert!(full, "the walker never got up to {speed} m/s");
    assert!(
        crossed_in_front,
        "the walker crossed the moving trolley's way ahead of it"
    );
    // 8 m at 1.5 m/s, half a second of it lost getting up to speed: 5.8 s; and up to half a
    // second more for going round the trolley once it slows to a creep for the walker
    // (`walkers::CREEPING_MPS`). Measured: 6.2 s, keeping 0.349 m from it; walking straight
    // on in front of it, as before creeping meant under 0.5 m/s, 6.0 s and 0.285 m. A wait
    // for the trolley takes seconds.
    assert!(ticks <= 66, "{ticks} ticks");
    eprintln!(
        "crossed in {:.1} s, {moving_ticks} ticks beside a moving trolley at walking speed; \
         closest footprint gap {closest:.3} m",
        f64::from(ticks) * 0.1
    );
    run.stop().await;
}

/// Issue 13: trolleys collected at the pickup bay each drive back to a bay spot of their own —
/// none given to two, none where a free trolley stands — and park there; a restart puts every
/// one back on its spot, parked.
#[tokio::test(start_paused = true)]
async fn issue_13_collected_trolleys_park_on_spots_of_their_own_and_keep_them_over_a_restart() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    // Three free trolleys stand on the bay's first spots (and hold them).
    for n in 1..=3 {
        fleet.add_trolley(n, None).await.unwrap();
    }
    let ours: Vec<u32> = (10..15).collect();
    for (n, p) in ours.iter().zip(aisle_starts(fleet, ours.len())) {
        fleet.add_trolley(*n, Some(p)).await.unwrap();
        fleet.start_shopping(*n).await.unwrap();
        fleet.checkout(*n, 2).await.unwrap();
    }
    let mut done = false;
    for _ in 0..30_000 {
        tokio::time::sleep(tick(fleet)).await;
        let snap = fleet.snapshot().await.unwrap();
        let mut parked = 0;
        for t in snap.trolleys.iter().filter(|t| ours.contains(&t.number)) {
            match t.phase.phase {
                Some(TripPhase::AtTill) => fleet.paid(t.number).await.unwrap(),
                Some(TripPhase::ReadyForPickup) => fleet.taken(t.number).await.unwrap(),
                Some(TripPhase::Parked) => parked += 1,
                _ => {}
            }
        }
        if parked == ours.len() {
            done = true;
            break;
        }
    }
    assert!(
        done,
        "not all parked: {:?}",
        fleet.snapshot().await.unwrap().trolleys
    );
    let map = fleet.map();
    let tolerance = fleet.config().spot_tolerance_m;
    let snap = fleet.snapshot().await.unwrap();
    let at = |n: u32| {
        let p = snap.trolleys.iter().find(|t| t.number == n).unwrap().pose;
        nalgebra::Point2::new(p.x, p.y)
    };
    let (records, queues) = run.store.load();
    let mut spots = BTreeMap::new();
    for n in &ours {
        let trip = records
            .iter()
            .find(|r| r.trolley == *n)
            .unwrap()
            .trip
            .unwrap();
        assert_eq!(trip.phase, TripPhase::Parked, "trolley {n}");
        let spot = trip.spot.expect("a parked trip names its spot");
        if let Some(other) = spots.insert(spot, *n) {
            panic!("spot {spot} given to trolleys {other} and {n}");
        }
        let off = (map.bay[spot as usize] - at(*n)).norm();
        assert!(
            off <= tolerance,
            "trolley {n} parked {off} m from its spot {spot}"
        );
    }
    // The free trolleys kept their spots: nobody was sent onto them.
    for free in 1..=3 {
        for (spot, n) in &spots {
            let d = (map.bay[*spot as usize] - at(free)).norm();
            assert!(
                d > 2.0 * R,
                "trolley {n}'s spot {spot} is where trolley {free} stands"
            );
        }
    }
    let all: Vec<u32> = snap.trolleys.iter().map(|t| t.number).collect();
    for (i, a) in all.iter().enumerate() {
        for b in &all[i + 1..] {
            let d = (at(*a) - at(*b)).norm();
            assert!(d >= 2.0 * R, "trolleys {a} and {b} overlap: {d} m apart");
        }
    }
    let before: Vec<(u32, u32)> = spots.iter().map(|(&spot, &n)| (n, spot)).collect();
    run.stop().await;

    // A new process (without a pose saver: each at the pose of its last record, where it
    // arrived): every one parked on its spot, and it stays there.
    let run = restart(records, queues).await;
    let fleet = &run.fleet;
    for _ in 0..50 {
        tokio::time::sleep(tick(fleet)).await;
    }
    let snap = fleet.snapshot().await.unwrap();
    for (n, spot) in before {
        let t = snap.trolleys.iter().find(|t| t.number == n).unwrap();
        assert_eq!(t.phase.phase, Some(TripPhase::Parked), "trolley {n}");
        let off = (map.bay[spot as usize] - nalgebra::Point2::new(t.pose.x, t.pose.y)).norm();
        assert!(
            off <= tolerance,
            "trolley {n} is {off} m from its spot {spot} after the restart"
        );
    }
    run.stop().await;
}

/// Issue 13: a cancelled checkout in a queue of three. The trolley leaves its queue, the one
/// behind it moves up into its slot, the trolley drives back to where checkout was pressed,
/// `shopping`, and a restart keeps all that. Its cancel again, and one at the till, are refused.
#[tokio::test(start_paused = true)]
async fn issue_13_a_cancelled_checkout_leaves_its_queue_and_the_trolleys_behind_move_up() {
    let run = start(FleetConfig {
        rebalance_min_gain_ms: u64::MAX,
        ..cfg()
    })
    .await;
    let fleet = &run.fleet;
    let starts = aisle_starts(fleet, 4);
    for (k, p) in starts.iter().enumerate() {
        fleet.add_trolley(k as u32 + 1, Some(*p)).await.unwrap();
    }
    fleet.close_till(2).await.unwrap();
    fleet.close_till(3).await.unwrap();
    for n in 1..=4 {
        fleet.start_shopping(n).await.unwrap();
        assert_eq!(fleet.checkout(n, 3).await.unwrap().till, 1);
    }
    // Nobody pays: one trolley at the till, three queued in slots 0, 1, 2.
    until(fleet, 6_000, |s| {
        let t1 = s.tills.iter().find(|t| t.id == 1).unwrap();
        t1.serving.is_some()
            && t1.queue.len() == 3
            && t1.queue.iter().enumerate().all(|(k, &n)| {
                let t = s.trolleys.iter().find(|t| t.number == n).unwrap();
                t.phase.phase == Some(TripPhase::Queued) && t.phase.slot == Some(k as u32)
            })
            && t1
                .queue
                .iter()
                .all(|&n| fleet.drive_mode(n) == Some(DriveMode::Arrived))
    })
    .await;
    let snap = fleet.snapshot().await.unwrap();
    let t1 = snap.tills.iter().find(|t| t.id == 1).unwrap();
    let at_till = t1.serving.unwrap();
    let [head, middle, back] = <[u32; 3]>::try_from(t1.queue.clone()).unwrap();

    fleet.cancel_checkout(middle).await.unwrap();
    // Durable at once: its record says shopping, and the queue of its next save lacks it.
    let (records, _) = run.store.load();
    let rec = records.iter().find(|r| r.trolley == middle).unwrap();
    assert_eq!(rec.trip.unwrap().phase, TripPhase::Shopping);
    let pressed = starts[middle as usize - 1];
    assert_eq!(rec.checkout_at, Some(pressed));
    let v = fleet.trolley(middle).await.unwrap();
    assert_eq!(
        (v.phase.phase, v.phase.till, v.phase.queue_position),
        (Some(TripPhase::Shopping), None, None)
    );
    let snap = fleet.snapshot().await.unwrap();
    let q = &snap.tills.iter().find(|t| t.id == 1).unwrap().queue;
    assert_eq!(q, &vec![head, back], "the cancelled trolley left the queue");
    let back_view = snap.trolleys.iter().find(|t| t.number == back).unwrap();
    assert_eq!(back_view.phase.queue_position, Some(2), "one place nearer");
    // Cancelling again, or the trolley at the till, is refused by its trip.
    for n in [middle, at_till] {
        assert!(
            matches!(fleet.cancel_checkout(n).await, Err(FleetError::Trip(_))),
            "trolley {n}"
        );
    }
    // The trolley behind moves up into the freed slot; the cancelled one drives back to where
    // checkout was pressed; the head stays.
    until(fleet, 6_000, |s| {
        let of = |n: u32| s.trolleys.iter().find(|t| t.number == n).unwrap();
        let m = of(middle);
        let home = dist([m.pose.x, m.pose.y], pressed) <= fleet.config().spot_tolerance_m + EPS;
        of(back).phase.slot == Some(1)
            && fleet.drive_mode(back) == Some(DriveMode::Arrived)
            && of(head).phase.slot == Some(0)
            && m.phase.phase == Some(TripPhase::Shopping)
            && home
    })
    .await;
    // Home, its way back is over, durably: the record forgets where checkout was pressed.
    let mut rest = 0;
    while run
        .store
        .load()
        .0
        .iter()
        .any(|r| r.trolley == middle && r.checkout_at.is_some())
    {
        rest += 1;
        assert!(rest < 100, "the way back never ended in the record");
        tokio::time::sleep(tick(fleet)).await;
    }
    let (records, queues) = run.store.load();
    run.stop().await;

    // A new process: the cancelled trolley is shopping and in no queue; the others kept theirs.
    let run = restart(records, queues).await;
    let fleet = &run.fleet;
    let snap = fleet.snapshot().await.unwrap();
    let t1 = snap.tills.iter().find(|t| t.id == 1).unwrap();
    assert_eq!(
        (t1.serving, t1.queue.clone()),
        (Some(at_till), vec![head, back])
    );
    assert_eq!(phase_of(&snap, middle), Some(TripPhase::Shopping));
    // Its way back was over: it has no goal, so it stays where its customer has it.
    tokio::time::sleep(tick(fleet) * 5).await;
    assert_eq!(fleet.drive_mode(middle), Some(DriveMode::Idle));
    // It checks out again from where it stands, and is queued behind the others.
    let a = fleet.checkout(middle, 3).await.unwrap();
    assert_eq!((a.till, a.queue_position), (1, 3));
    run.stop().await;
}

/// Issue 13: a trolley left in the store is sent back: its shopping trip ends and it parks on a
/// spot of the bay, kept over a restart; a repeat changes nothing, a checked-out one is refused.
#[tokio::test(start_paused = true)]
async fn issue_13_a_returned_trolley_ends_its_trip_and_parks_in_the_bay() {
    let run = start(cfg()).await;
    let fleet = &run.fleet;
    let [a, b] = <[[Real; 2]; 2]>::try_from(aisle_starts(fleet, 2)).unwrap();
    fleet.add_trolley(1, Some(a)).await.unwrap();
    fleet.add_trolley(2, Some(b)).await.unwrap();
    fleet.start_shopping(1).await.unwrap();
    fleet.start_shopping(2).await.unwrap();
    fleet.checkout(2, 3).await.unwrap();
    assert!(matches!(
        fleet.send_back(2, false).await,
        Err(FleetError::Trip(_))
    ));
    assert_eq!(
        fleet.trolley(2).await.unwrap().phase.phase,
        Some(TripPhase::ToQueue)
    );
    fleet.send_back(1, false).await.unwrap();
    // Durable at once: the record says returning, to a spot.
    let (records, _) = run.store.load();
    let trip = records
        .iter()
        .find(|r| r.trolley == 1)
        .unwrap()
        .trip
        .unwrap();
    assert_eq!(trip.phase, TripPhase::Returning);
    let spot = trip.spot.unwrap() as usize;
    until(fleet, 6_000, |s| phase_of(s, 1) == Some(TripPhase::Parked)).await;
    let p = fleet.trolley(1).await.unwrap().pose;
    let off = (fleet.map().bay[spot] - nalgebra::Point2::new(p.x, p.y)).norm();
    assert!(
        off <= fleet.config().spot_tolerance_m,
        "{off} m from its spot"
    );
    fleet.send_back(1, false).await.unwrap();
    assert_eq!(
        fleet.trolley(1).await.unwrap().phase.phase,
        Some(TripPhase::Parked)
    );
    // Used since it parked (a bill closed for it): released and sent home afresh.
    let mut feed = fleet.feed(1).unwrap();
    fleet.send_back(1, true).await.unwrap();
    until(fleet, 6_000, |s| phase_of(s, 1) == Some(TripPhase::Parked)).await;
    let mut phases = Vec::new();
    drain(&mut feed, &mut phases);
    assert_eq!(
        phases,
        [
            Some(TripPhase::Released),
            Some(TripPhase::Returning),
            Some(TripPhase::Parked)
        ]
    );
    let (records, queues) = run.store.load();
    run.stop().await;
    let run = restart(records, queues).await;
    let snap = run.fleet.snapshot().await.unwrap();
    assert_eq!(phase_of(&snap, 1), Some(TripPhase::Parked));
    run.stop().await;
}
