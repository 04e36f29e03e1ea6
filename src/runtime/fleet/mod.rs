//! The living store's runtime core: one planning task per trolley, the trip controller that owns
//! trips and till queues, the event streams, the persistence seam and the simulated shoppers.
//! Tokio only: no HTTP, no database (the service wires [`Fleet`] to routes, sockets and storage).
//!
//! * [`Fleet`]: the cheap-to-clone handle: commands, feeds, snapshots, device and sensor input.
//! * [`config`]: [`FleetConfig`], [`SimConfig`] (plain structs, units in names).
//! * [`events`]: everything the fleet publishes ([`FleetEvent`], [`TrolleyEvent`], [`Waypoint`]).
//! * [`world`]: the prepared map, the board of poses, the people.
//! * [`trolley`]: the planning task, whose decisions are [`drive`]'s; [`controller`]: the trip
//!   controller; [`goal`]: its orders.
//! * [`clock`]: a device's clock against the fleet's (pure), for stamped poses.
//! * [`error`]: [`FleetError`], why the fleet refuses.
//! * [`store`]: the persistence seam ([`TripStore`]); [`sim`]: shoppers and cashier;
//!   [`walkers`]: how shoppers walk round standing trolleys (pure).
//!
//! Concurrency: tasks talk over `watch` (latest wins: goals, waypoints, device poses, map
//! versions), `broadcast` (events: a slow receiver lags, it never slows the sender) and unbounded
//! `mpsc` (arrivals and commands to the controller, records to the persister). The only locks
//! are inside [`world::Board`], [`world::People`] and the handle's registry: short, synchronous.

pub mod clock;
pub mod config;
pub mod controller;
pub mod drive;
pub mod error;
pub mod events;
pub mod goal;
pub mod sim;
pub mod stats;
pub mod store;
pub mod trolley;
pub mod walkers;
pub mod world;

use std::collections::BTreeMap;
use std::sync::{Arc, RwLock};

use nalgebra::{Point2, Vector2};
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

pub use config::{FleetConfig, SimConfig};
use controller::{Cmd, Controller, CtlHandle};
pub use error::FleetError;
pub use events::{
    AlertKind, DriveMode, Durable, FleetEvent, FleetSnapshot, PhaseInfo, PlanPoint, Planned, Pose,
    TillView, TripRecord, TrolleyEvent, TrolleyView, Waypoint,
};
use goal::Goal;
pub use stats::{TickReport, TickStats};
pub use store::{MemoryStore, StoreError, TripStore};
use trolley::{Device, Live, Reported, TrolleyTask};
use world::{Board, People};
pub use world::{BoardEntry, MapState, PersonReport};

use crate::domain::till_queue::{Assignment, Reassignment, TillId, TillQueues};
use crate::geometry::Real;
use crate::geometry::store_map::StoreMap;

/// What a trolley's socket listens to.
#[derive(Debug)]
pub struct TrolleyFeed {
    /// Its latest waypoint (latest wins, no backlog).
    pub waypoints: watch::Receiver<Option<Waypoint>>,
    /// The same with the plan ahead of it, for a device that takes plans (see
    /// [`Fleet::device_takes_plans`]); published just before `waypoints`.
    pub planned: watch::Receiver<Option<Planned>>,
    /// Its phases, calls and stops, in order (on lag: resync from `status`).
    pub events: broadcast::Receiver<TrolleyEvent>,
    /// Its current phase.
    pub status: watch::Receiver<PhaseInfo>,
}

struct Entry {
    device: watch::Sender<Device>,
    waypoint: watch::Receiver<Option<Waypoint>>,
    planned: watch::Receiver<Option<Planned>>,
    feed: broadcast::Sender<TrolleyEvent>,
    status: watch::Receiver<PhaseInfo>,
    live: watch::Receiver<Live>,
    idx: usize,
}

struct Inner {
    cfg: Arc<FleetConfig>,
    ctl: mpsc::UnboundedSender<Cmd>,
    events: broadcast::Sender<FleetEvent>,
    map: watch::Receiver<Arc<MapState>>,
    /// Trolley channels by number; short read/write sections only.
    registry: RwLock<BTreeMap<u32, Entry>>,
    board: Arc<Board>,
    people: Arc<People>,
    epoch: Instant,
    shutdown: CancellationToken,
    tasks: TaskTracker,
    stats: Arc<TickStats>,
    /// How many records the persister has handled (see `store::persist`).
    handled: watch::Receiver<u64>,
}

/// The handle to the living store. Cheap to clone; every method is non-blocking or awaits only
/// the controller's answer.
#[derive(Clone)]
pub struct Fleet {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Fleet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fleet").finish_non_exhaustive()
    }
}

/// How far outside the store's walls a device may say it is [m].
pub const POSE_SLACK_M: Real = 5.0;

fn finite(p: [Real; 2]) -> Result<Point2<Real>, FleetError> {
    if p.iter().all(|v| v.is_finite()) {
        Ok(Point2::new(p[0], p[1]))
    } else {
        Err(FleetError::BadPosition)
    }
}

impl Fleet {
    /// Prepares `map` (version `map_version`) and starts the controller and the persister on
    /// `tasks`; everything stops when `shutdown` is cancelled (the persister drains first).
    pub async fn start<S: TripStore>(
        cfg: FleetConfig,
        map: StoreMap,
        map_version: u64,
        store: S,
        shutdown: CancellationToken,
        tasks: TaskTracker,
    ) -> Result<Fleet, FleetError> {
        let cfg = Arc::new(cfg);
        let state = prepare(map, map_version, cfg.clone()).await?;
        let (map_tx, map_rx) = watch::channel(Arc::new(state));
        let (events, _) = broadcast::channel(cfg.event_capacity.max(1));
        let (ctl_tx, ctl_rx) = mpsc::unbounded_channel();
        let (persist_tx, persist_rx) = mpsc::unbounded_channel();
        let (handled_tx, handled) = watch::channel(0u64);
        let board = Arc::new(Board::default());
        let people = Arc::new(People::default());
        let controller = Controller::new(
            cfg.clone(),
            map_tx,
            board.clone(),
            people.clone(),
            events.clone(),
            persist_tx,
        )?;
        tasks.spawn(tracing::Instrument::instrument(
            controller.run(ctl_rx, shutdown.clone()),
            tracing::info_span!("fleet.controller"),
        ));
        tasks.spawn(store::persist(store, persist_rx, handled_tx));
        Ok(Fleet {
            inner: Arc::new(Inner {
                cfg,
                ctl: ctl_tx,
                events,
                map: map_rx,
                registry: RwLock::new(BTreeMap::new()),
                board,
                people,
                epoch: Instant::now(),
                shutdown,
                tasks,
                stats: Arc::default(),
                handled,
            }),
        })
    }

    /// The settings.
    pub fn config(&self) -> &FleetConfig {
        &self.inner.cfg
    }

    /// When the fleet started: time zero of its clock, which waypoints, plans and `clock`
    /// messages are on.
    pub fn epoch(&self) -> Instant {
        self.inner.epoch
    }

    /// The fleet's clock now [ms since [`Fleet::epoch`], wall clock].
    pub fn now_ms(&self) -> u64 {
        Instant::now()
            .saturating_duration_since(self.inner.epoch)
            .as_millis() as u64
    }

    /// The map version planned on now.
    pub fn map(&self) -> Arc<MapState> {
        self.inner.map.borrow().clone()
    }

    /// Switches to a new map version (validated; its tills and slot counts must stay). Running
    /// trips go on on the new map from their next step.
    pub async fn set_map(&self, map: StoreMap, version: u64) -> Result<(), FleetError> {
        let state = prepare(map, version, self.inner.cfg.clone()).await?;
        self.ask(|r| Cmd::Map(Arc::new(state), r)).await
    }

    /// Starts trolley `n`'s planning task at `at` (or, `None`, at a free spot of the trolley bay).
    pub async fn add_trolley(&self, n: u32, at: Option<[Real; 2]>) -> Result<(), FleetError> {
        let map = self.map();
        let start = match at {
            Some(p) => finite(p)?,
            None => {
                let used = self.inner.board.all();
                map.bay
                    .iter()
                    .copied()
                    .find(|s| used.iter().all(|e| (e.pos - s).norm() > 0.5))
                    .or_else(|| map.bay.first().copied())
                    .unwrap_or(map.world.min() + Vector2::new(1.0, 1.0))
            }
        };
        let inner = &self.inner;
        let cfg = inner.cfg.clone();
        let (goal_tx, goal_rx) = watch::channel(Goal {
            seq: 0,
            target: None,
            place_at: None,
            lanes: false,
        });
        let (device_tx, device_rx) = watch::channel(Device {
            connected: false,
            since: Instant::now(),
            pose: None,
            plans: false,
        });
        let (wp_tx, wp_rx) = watch::channel(None);
        let (planned_tx, planned_rx) = watch::channel(None);
        let (feed_tx, _) = broadcast::channel(cfg.trolley_feed_capacity.max(1));
        let (status_tx, status_rx) = watch::channel(PhaseInfo {
            phase: None,
            till: None,
            queue_position: None,
            slot: None,
        });
        let pose = Pose {
            x: start.x,
            y: start.y,
            ..Pose::default()
        };
        let (live_tx, live_rx) = watch::channel(Live {
            pose,
            mode: DriveMode::Idle,
            path: Arc::from(Vec::new()),
            device: false,
            stopped: false,
        });
        let idx = {
            let mut reg = inner.registry.write().unwrap_or_else(|p| p.into_inner());
            if reg.contains_key(&n) {
                return Err(FleetError::DuplicateTrolley(n));
            }
            let idx = inner.board.insert(BoardEntry {
                trolley: n,
                pos: start,
                vel: Vector2::zeros(),
                trail: None,
            });
            reg.insert(
                n,
                Entry {
                    device: device_tx,
                    waypoint: wp_rx,
                    planned: planned_rx,
                    feed: feed_tx.clone(),
                    status: status_rx,
                    live: live_rx,
                    idx,
                },
            );
            idx
        };
        inner
            .ctl
            .send(Cmd::Register {
                trolley: n,
                handle: CtlHandle {
                    goal: goal_tx,
                    feed: feed_tx.clone(),
                    status: status_tx,
                    idx,
                },
            })
            .map_err(|_| FleetError::Closed)?;
        let task = TrolleyTask {
            number: n,
            idx,
            start,
            cfg,
            map: inner.map.clone(),
            goal: goal_rx,
            device: device_rx,
            waypoint: wp_tx,
            planned: planned_tx,
            feed: feed_tx,
            live: live_tx,
            events: inner.events.clone(),
            ctl: inner.ctl.clone(),
            board: inner.board.clone(),
            people: inner.people.clone(),
            epoch: inner.epoch,
            shutdown: inner.shutdown.clone(),
            stats: inner.stats.clone(),
        };
        inner.tasks.spawn(tracing::Instrument::instrument(
            task.run(),
            tracing::info_span!("trolley", trolley.id = n),
        ));
        Ok(())
    }

    /// The trolley numbers.
    pub fn trolleys(&self) -> Vec<u32> {
        self.registry().keys().copied().collect()
    }

    fn registry(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<u32, Entry>> {
        self.inner
            .registry
            .read()
            .unwrap_or_else(|p| p.into_inner())
    }

    /// What trolley `n`'s socket listens to.
    pub fn feed(&self, n: u32) -> Result<TrolleyFeed, FleetError> {
        let reg = self.registry();
        let e = reg.get(&n).ok_or(FleetError::UnknownTrolley(n))?;
        Ok(TrolleyFeed {
            waypoints: e.waypoint.clone(),
            planned: e.planned.clone(),
            events: e.feed.subscribe(),
            status: e.status.clone(),
        })
    }

    /// How trolley `n`'s last step went (cheap: no controller round trip).
    pub fn drive_mode(&self, n: u32) -> Option<DriveMode> {
        self.registry().get(&n).map(|e| e.live.borrow().mode)
    }

    /// The dashboard stream. Subscribe before taking the [`Fleet::snapshot`].
    pub fn subscribe(&self) -> broadcast::Receiver<FleetEvent> {
        self.inner.events.subscribe()
    }

    async fn ask<T>(&self, cmd: impl FnOnce(controller::Reply<T>) -> Cmd) -> Result<T, FleetError> {
        let (tx, rx) = oneshot::channel();
        self.inner
            .ctl
            .send(cmd(tx))
            .map_err(|_| FleetError::Closed)?;
        rx.await.map_err(|_| FleetError::Closed)?
    }

    /// Every trolley and till now.
    pub async fn snapshot(&self) -> Result<FleetSnapshot, FleetError> {
        let (tx, rx) = oneshot::channel();
        self.inner
            .ctl
            .send(Cmd::Snapshot(tx))
            .map_err(|_| FleetError::Closed)?;
        let (trips, tills, map_version) = rx.await.map_err(|_| FleetError::Closed)?;
        let reg = self.registry();
        let trolleys = trips
            .into_iter()
            .filter_map(|t| {
                let e = reg.get(&t.trolley)?;
                let live = e.live.borrow().clone();
                let pose = self.inner.board.get(e.idx).map_or(live.pose, |b| Pose {
                    x: b.pos.x,
                    y: b.pos.y,
                    ..live.pose
                });
                Some(TrolleyView {
                    number: t.trolley,
                    phase: t.info,
                    pose,
                    lines: t.lines,
                    device: e.device.borrow().connected,
                    stopped: live.stopped,
                    path: live.path.to_vec(),
                })
            })
            .collect();
        Ok(FleetSnapshot {
            map_version,
            trolleys,
            tills,
        })
    }

    /// One trolley now.
    pub async fn trolley(&self, n: u32) -> Result<TrolleyView, FleetError> {
        self.snapshot()
            .await?
            .trolleys
            .into_iter()
            .find(|t| t.number == n)
            .ok_or(FleetError::UnknownTrolley(n))
    }

    /// A customer takes trolley `n`: its trip starts, `shopping`.
    pub async fn start_shopping(&self, n: u32) -> Result<(), FleetError> {
        self.ask(|r| Cmd::StartShopping(n, r)).await
    }

    /// Checkout pressed with a bill of `lines`: picks the till, queues the trolley and drives it
    /// to the queue. Answers with the till, the queue position and the estimated wait.
    pub async fn checkout(&self, n: u32, lines: u32) -> Result<Assignment, FleetError> {
        self.ask(|r| Cmd::Checkout(n, lines, r)).await
    }

    /// The bill of trolley `n` (at its till) is paid: it leaves for the pickup bay.
    pub async fn paid(&self, n: u32) -> Result<(), FleetError> {
        self.ask(|r| Cmd::Paid(n, r)).await
    }

    /// A restart found trolley `n`'s bill paid: it leaves its till for the pickup bay, also if
    /// its restored trip is still on its way there (a crash lost the records after the payment).
    pub async fn settled(&self, n: u32) -> Result<(), FleetError> {
        self.ask(|r| Cmd::Settled(n, r)).await
    }

    /// The customer took trolley `n` at the pickup bay: `released`, then back to a free spot of
    /// the trolley bay (`returning`, `parked`). The service's `Shop::collect` (the trolley's
    /// button, `POST /api/v1/trolleys/{n}/collect`) and the simulated customers call it.
    ///
    /// Answers once the release is durable (the records it made are saved), so an answered
    /// collect survives a crash right after it.
    pub async fn taken(&self, n: u32) -> Result<(), FleetError> {
        let sent = self.ask(|r| Cmd::Taken(n, r)).await?;
        self.durable(sent).await
    }

    /// The customer cancelled trolley `n`'s checkout (its bill is open again): while it drives
    /// to its queue or waits in it (`to_queue`, `queued`; else [`FleetError::Trip`]) it leaves
    /// the queue, the trolleys behind it move up, and it drives back to where checkout was
    /// pressed, `shopping`. The service's `Shop::cancel_checkout` calls it.
    ///
    /// Answers once the change is durable (the records it made are saved), like
    /// [`Fleet::taken`].
    pub async fn cancel_checkout(&self, n: u32) -> Result<(), FleetError> {
        let sent = self.ask(|r| Cmd::CancelCheckout(n, r)).await?;
        self.durable(sent).await
    }

    /// A cashier returns trolley `n`, left in the store (its bill closed as abandoned): a
    /// shopping or free trolley's trip ends (`released`) and it drives back to a free spot of the
    /// trolley bay (`returning`, `parked`), as after a collect. A trolley returning or parked
    /// already is left alone unless `used` (its bill was just closed: a customer took it from
    /// the bay with a scanner alone, so it may stand anywhere), then it is sent home afresh; one
    /// whose trip is under way (checked out, at its till, paid) is refused
    /// ([`FleetError::Trip`]). The service's `Shop::return_trolley` calls it.
    ///
    /// Answers once the change is durable, like [`Fleet::taken`].
    pub async fn send_back(&self, n: u32, used: bool) -> Result<(), FleetError> {
        let sent = self.ask(|r| Cmd::SendBack(n, used, r)).await?;
        self.durable(sent).await
    }

    /// Waits until the persister has handled `sent` records.
    async fn durable(&self, sent: u64) -> Result<(), FleetError> {
        let mut handled = self.inner.handled.clone();
        handled
            .wait_for(|&h| h >= sent)
            .await
            .map(|_| ())
            .map_err(|_| FleetError::Closed)
    }

    /// A cashier reopened trolley `n`'s bill: out of the queue, back to `shopping`.
    pub async fn reopen(&self, n: u32) -> Result<(), FleetError> {
        self.ask(|r| Cmd::Reopen(n, r)).await
    }

    /// Drives a free or shopping trolley to `to` (demo motion, or back to the bay).
    pub async fn drive_to(&self, n: u32, to: [Real; 2]) -> Result<(), FleetError> {
        let p = finite(to)?;
        self.ask(|r| Cmd::DriveTo(n, p, r)).await
    }

    /// Opens a till; answers with the trolleys moved over from longer queues.
    pub async fn open_till(&self, t: TillId) -> Result<Vec<Reassignment>, FleetError> {
        self.ask(|r| Cmd::Open(t, r)).await
    }

    /// Closes a till; its queue goes to the others (answered). The trolley at it finishes.
    pub async fn close_till(&self, t: TillId) -> Result<Vec<Reassignment>, FleetError> {
        self.ask(|r| Cmd::Close(t, r)).await
    }

    /// Calls the customer of the trolley at till `t` (board and trolley light); answers with it.
    pub async fn call(&self, t: TillId) -> Result<u32, FleetError> {
        self.ask(|r| Cmd::Call(t, r)).await
    }

    /// Restarts trips and queues from persisted state: every record's trolley must be added
    /// first; it is put back where its record says and goes on with its trip.
    pub async fn restore(
        &self,
        records: Vec<TripRecord>,
        queues: Option<TillQueues>,
    ) -> Result<(), FleetError> {
        self.ask(|r| Cmd::Restore(records, queues, r)).await
    }

    fn device(&self, n: u32, f: impl FnOnce(&mut Device)) -> Result<(), FleetError> {
        let reg = self.registry();
        let e = reg.get(&n).ok_or(FleetError::UnknownTrolley(n))?;
        e.device.send_modify(f);
        Ok(())
    }

    /// Trolley `n`'s device connected: from now on its pose comes from [`Fleet::report_pose`]
    /// and goes stale after `pose_stale_ms`.
    /// It takes no plans until [`Fleet::device_takes_plans`] says so.
    pub fn connect_device(&self, n: u32) -> Result<(), FleetError> {
        self.device(n, |d| {
            d.connected = true;
            d.since = Instant::now();
            d.plans = false;
        })
    }

    /// Trolley `n`'s device went away: the server moves it again (simulated motion).
    pub fn disconnect_device(&self, n: u32) -> Result<(), FleetError> {
        self.device(n, |d| {
            d.connected = false;
            d.pose = None;
            d.plans = false;
        })
    }

    /// Trolley `n`'s connected device takes the plan ahead with each waypoint (it speaks
    /// trolley-socket protocol 2): from the next tick its [`TrolleyFeed::planned`] carries
    /// one. Until it disconnects or another device connects.
    pub fn device_takes_plans(&self, n: u32) -> Result<(), FleetError> {
        self.device(n, |d| d.plans = d.connected)
    }

    /// Trolley `n`'s device reports its pose: finite, and inside the store's walls or at most
    /// [`POSE_SLACK_M`] outside them (else [`FleetError::BadPosition`]; a device that far off
    /// is lost, and the planner must never start from there).
    pub fn report_pose(&self, n: u32, pose: Pose) -> Result<(), FleetError> {
        self.report_pose_at(n, pose, None)
    }

    /// [`Fleet::report_pose`] of a pose the device measured at `measured_ms` (the fleet's
    /// clock, [`Fleet::now_ms`]; `None`: unknown, it counts as measured when it came). A
    /// stamped pose is moved on to the present at its velocity when the trolley's task takes it
    /// in; a stamp later than now is taken as now.
    pub fn report_pose_at(
        &self,
        n: u32,
        pose: Pose,
        measured_ms: Option<u64>,
    ) -> Result<(), FleetError> {
        let ok = [pose.x, pose.y, pose.heading_rad, pose.speed_mps]
            .iter()
            .all(|v| v.is_finite());
        let map = self.map();
        let (lo, hi) = (map.world.min(), map.world.max());
        let inside = (lo.x - POSE_SLACK_M..=hi.x + POSE_SLACK_M).contains(&pose.x)
            && (lo.y - POSE_SLACK_M..=hi.y + POSE_SLACK_M).contains(&pose.y);
        if !ok || !inside {
            return Err(FleetError::BadPosition);
        }
        let received = Instant::now();
        let now_ms = received
            .saturating_duration_since(self.inner.epoch)
            .as_millis() as u64;
        let report = Reported {
            pose,
            received,
            measured_ms: measured_ms.map(|m| m.min(now_ms)),
        };
        self.device(n, |d| d.pose = Some(report))
    }

    /// People or things on the floor seen by `source` (a sensor, a trolley, a shopper):
    /// `replace` drops what it reported before. Each item expires after its TTL.
    pub fn report_people(&self, source: u64, items: &[PersonReport], replace: bool) {
        self.inner
            .people
            .report(source, items, replace, Instant::now());
    }

    /// Raises an alert about trolley `n` on every dashboard (e.g. its help button).
    pub fn alert(&self, n: u32, kind: AlertKind) -> Result<(), FleetError> {
        if !self.registry().contains_key(&n) {
            return Err(FleetError::UnknownTrolley(n));
        }
        let _ = self
            .inner
            .events
            .send(FleetEvent::Alert { trolley: n, kind });
        Ok(())
    }

    /// Every live person now: centre, velocity, radius [m, m/s, m].
    pub fn people(&self) -> Vec<([Real; 2], [Real; 2], Real)> {
        self.inner
            .people
            .all(Instant::now(), self.inner.cfg.sim_speed)
            .into_iter()
            .map(|(c, v, r)| ([c.x, c.y], [v.x, v.y], r))
            .collect()
    }

    /// Where every trolley is now (from the board, no controller round trip) [m].
    pub fn positions(&self) -> Vec<(u32, [Real; 2])> {
        self.inner
            .board
            .all()
            .into_iter()
            .map(|e| (e.trolley, [e.pos.x, e.pos.y]))
            .collect()
    }

    /// Every trolley on the board now: position, velocity and, for a device-driven one on its
    /// way, the trail of its last reported pose (no controller round trip).
    pub fn board(&self) -> Vec<BoardEntry> {
        self.inner.board.all()
    }

    /// Tick punctuality of every planning task of this fleet.
    pub fn tick_stats(&self) -> &TickStats {
        &self.inner.stats
    }

    /// The fleet's shutdown token (cancelled: every task stops).
    pub fn shutdown_token(&self) -> &CancellationToken {
        &self.inner.shutdown
    }
}

async fn prepare(
    map: StoreMap,
    version: u64,
    cfg: Arc<FleetConfig>,
) -> Result<MapState, FleetError> {
    tokio::task::spawn_blocking(move || MapState::prepare(map, version, &cfg))
        .await
        .map_err(|_| FleetError::Closed)?
}
