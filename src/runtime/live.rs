//! The living store as the service sees it: starts the [`Fleet`] once a store map exists, keeps
//! its trolleys in step with the device registry, and follows new map versions.
//!
//! A database without the demo starts with no map, so the fleet may not exist yet: routes ask
//! [`Live::fleet`], which answers [`LiveError::NoMap`] until an admin stores a map. A follower
//! task watches [`StoreMapHandle`]: the first map starts the fleet, later versions go to
//! [`Fleet::set_map`] (running trips switch at their next step).
//!
//! Rejected: starting the fleet inside `PUT /api/v1/map` (the handler would own a lifetime that
//! outlives the request) and a fleet with an empty placeholder map (every trip would fail).
//!
//! # Persistence and restart
//! The fleet saves through [`DbTripStore`] (every phase and queue change, in order). At start,
//! after adding the trolleys, the saved records and queues go to [`Fleet::restore`], then the
//! trips are reconciled with the bills, which are written first and may be ahead after a crash
//! between the two writes: a submitted (or at-till) bill whose trolley has no trip is queued
//! again; a trolley restored at its till, or still on its way there, whose latest bill is paid
//! leaves for the pickup bay (a payment is taken only at the till: it had arrived); a trolley
//! restored on its way to its queue or in it whose bill is open again (a cancelled checkout,
//! `runtime::shop`) leaves the queue; a shopping (or tripless) trolley whose latest bill is
//! abandoned (a return cut off) goes back to the bay.
//!
//! Poses: a record carries the pose at its phase or queue change, which can be a whole aisle
//! ago. A pose saver writes every moved trolley's pose each `TILLWAY_POSE_SAVE_MS` (default
//! 1 s; one transaction for all, only trolleys that moved ≥ 5 cm) and once more at shutdown, so
//! a restart puts a trolley back within about a second of driving (≤ 1 m at 1 m/s) of where
//! it was. Rejected: saving a record on every waypoint (10 writes per second per trolley, the
//! fsync rate of SQLite for 20 trolleys, for nothing a second-old pose would not give).
//!
//! Bills follow the trips: a trolley entering its till puts its bill `at_till` (for the
//! dashboard); a payment writes it again (a harmless repeat) in case this follower lagged.

use std::sync::Arc;

use tokio::sync::OnceCell;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

use std::time::Duration;

use crate::db::Db;
use crate::domain::bill::BillEvent;
use crate::domain::trip::TripPhase;
use crate::runtime::alerts::{self, Alerts};
use crate::runtime::bills::Bills;
use crate::runtime::devices::Devices;
use crate::runtime::events::EventHub;
use crate::runtime::fleet::{Fleet, FleetConfig, FleetError, FleetEvent, Pose};
use crate::runtime::map::{CurrentMap, StoreMapHandle};
use crate::runtime::trips::DbTripStore;

/// Why the living store refused.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// No store map has been stored yet, so there is no fleet.
    #[error("the store has no map yet, so no trolley can drive")]
    NoMap,
    /// A trolley number the fleet cannot hold (it numbers trolleys with `u32`).
    #[error("trolley number out of range")]
    TrolleyOutOfRange(i64),
    /// The fleet refused.
    #[error(transparent)]
    Fleet(#[from] FleetError),
}

/// The handle. Cheap to clone.
#[derive(Clone)]
pub struct Live {
    fleet: Arc<OnceCell<Fleet>>,
    /// The active alerts, watched from the fleet's events once it runs.
    alerts: Alerts,
}

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live")
            .field("started", &self.fleet.initialized())
            .finish()
    }
}

impl Live {
    /// Starts the fleet now if a map exists, else as soon as one is stored; then follows the
    /// map's new versions until `shutdown`. Trolleys are those `devices` knows; trips and
    /// queues are saved to and restored from `db`, and reconciled with `bills`. A trolley at
    /// its till longer than `limits.bill_long` raises a `bill_long` alert, one at the pickup bay
    /// longer than `limits.pickup_long` a `pickup_long` alert, one whose open bill (as `events`
    /// tell) has had no scan for `limits.abandoned` an `abandoned` alert (see `runtime::alerts`).
    #[allow(clippy::too_many_arguments)]
    pub async fn start(
        cfg: FleetConfig,
        map: StoreMapHandle,
        devices: Devices,
        db: Db,
        bills: Bills,
        events: EventHub,
        pose_save: Duration,
        limits: alerts::StayLimits,
        shutdown: CancellationToken,
        tasks: TaskTracker,
    ) -> anyhow::Result<Self> {
        let live = Live {
            fleet: Arc::new(OnceCell::new()),
            alerts: Alerts::default(),
        };
        let mut versions = map.subscribe();
        let starter = Starter {
            cfg,
            devices,
            db,
            bills,
            pose_save,
            events,
            limits,
            alerts: live.alerts.clone(),
            shutdown: shutdown.clone(),
            tasks: tasks.clone(),
        };
        if let Some(current) = map.current() {
            let fleet = starter.start(&current).await?;
            let _ = live.fleet.set(fleet);
        }
        versions.mark_unchanged();
        let follower = live.clone();
        tasks.spawn(async move {
            loop {
                tokio::select! {
                    () = shutdown.cancelled() => return,
                    changed = versions.changed() => if changed.is_err() { return },
                }
                let Some(current) = versions.borrow_and_update().clone() else {
                    continue;
                };
                follower.follow(&starter, &current).await;
            }
        });
        Ok(live)
    }

    async fn follow(&self, starter: &Starter, current: &CurrentMap) {
        let version = current.stored.version;
        match self.fleet.get() {
            Some(fleet) => {
                let to = u64::try_from(version).unwrap_or(0);
                if let Err(e) = fleet.set_map(current.stored.map.clone(), to).await {
                    tracing::error!(map.version = version, error = %e, "the fleet refused the new map; it plans on the previous one");
                }
            }
            None => match starter.start(current).await {
                Ok(fleet) => {
                    let _ = self.fleet.set(fleet);
                }
                Err(e) => {
                    tracing::error!(map.version = version, error = %e, "could not start the fleet on the new map");
                }
            },
        }
    }

    /// The running fleet, or [`LiveError::NoMap`] while the store has no map.
    pub fn fleet(&self) -> Result<&Fleet, LiveError> {
        self.fleet.get().ok_or(LiveError::NoMap)
    }

    /// The alerts active now (none before the fleet runs).
    pub fn alerts(&self) -> &Alerts {
        &self.alerts
    }

    /// The running fleet, if any (for code that can simply skip it).
    pub fn get(&self) -> Option<&Fleet> {
        self.fleet.get()
    }

    /// A trolley added to the registry joins the fleet (if it is running).
    pub async fn add_trolley(&self, n: i64) -> Result<(), LiveError> {
        let Some(fleet) = self.fleet.get() else {
            return Ok(());
        };
        let n = u32::try_from(n).map_err(|_| LiveError::TrolleyOutOfRange(n))?;
        match fleet.add_trolley(n, None).await {
            Ok(()) | Err(FleetError::DuplicateTrolley(_)) => Ok(()),
            Err(e) => Err(e.into()),
        }
    }
}

struct Starter {
    cfg: FleetConfig,
    devices: Devices,
    db: Db,
    bills: Bills,
    events: EventHub,
    pose_save: Duration,
    limits: alerts::StayLimits,
    alerts: Alerts,
    shutdown: CancellationToken,
    tasks: TaskTracker,
}

impl Starter {
    async fn start(&self, current: &CurrentMap) -> anyhow::Result<Fleet> {
        let version = u64::try_from(current.stored.version).unwrap_or(0);
        // Read before the fleet starts: its first records overwrite what is saved.
        let (records, queues) = crate::db::trips::load(&self.db)
            .await
            .map_err(|e| anyhow::anyhow!("loading the saved trips: {e}"))?;
        let fleet = Fleet::start(
            self.cfg.clone(),
            current.stored.map.clone(),
            version,
            DbTripStore::new(self.db.clone()),
            self.shutdown.clone(),
            self.tasks.clone(),
        )
        .await
        .map_err(|e| anyhow::anyhow!("starting the fleet on map version {version}: {e}"))?;
        let mut known = std::collections::BTreeMap::new();
        for r in &records {
            known.insert(r.trolley, [r.pose.x, r.pose.y]);
        }
        // Trolleys with a saved pose first: one parked on a bay spot stands there before a
        // trolley without a record is put on the first free spot of the bay.
        let mut numbers: Vec<u32> = self
            .devices
            .trolley_numbers()
            .into_iter()
            .filter_map(|n| u32::try_from(n).ok())
            .collect();
        numbers.sort_by_key(|n| (!known.contains_key(n), *n));
        for n in numbers {
            fleet
                .add_trolley(n, known.get(&n).copied())
                .await
                .map_err(|e| anyhow::anyhow!("adding trolley {n}: {e}"))?;
        }
        let numbers = fleet.trolleys();
        let records: Vec<_> = records
            .into_iter()
            .filter(|r| numbers.contains(&r.trolley))
            .collect();
        let restored = records.len();
        if restored > 0 || queues.is_some() {
            fleet
                .restore(records, queues)
                .await
                .map_err(|e| anyhow::anyhow!("restoring the trips: {e}"))?;
        }
        reconcile(&fleet, &self.db, &self.bills).await?;
        self.tasks.spawn(save_poses(
            fleet.clone(),
            self.db.clone(),
            self.pose_save,
            self.shutdown.clone(),
        ));
        self.tasks.spawn(alerts::watch(
            fleet.clone(),
            self.alerts.clone(),
            self.limits,
            self.shutdown.clone(),
        ));
        self.tasks.spawn(alerts::watch_bills(
            fleet.clone(),
            self.alerts.clone(),
            self.events.clone(),
            self.db.clone(),
            self.limits.abandoned,
            self.shutdown.clone(),
        ));
        self.tasks.spawn(bills_follow(
            fleet.clone(),
            self.bills.clone(),
            self.shutdown.clone(),
        ));
        tracing::info!(
            map.version = version,
            trolleys = fleet.trolleys().len(),
            restored,
            "the fleet is running"
        );
        Ok(fleet)
    }
}

/// Brings the restored trips in line with the bills (see the module doc).
async fn reconcile(fleet: &Fleet, db: &Db, bills: &Bills) -> anyhow::Result<()> {
    let states = crate::db::bills::latest_states(db).await?;
    let snap = fleet
        .snapshot()
        .await
        .map_err(|e| anyhow::anyhow!("reconciling: {e}"))?;
    for (trolley, bill, state) in states {
        let Ok(n) = u32::try_from(trolley) else {
            continue;
        };
        let Some(v) = snap.trolleys.iter().find(|t| t.number == n) else {
            continue;
        };
        let free = v
            .phase
            .phase
            .is_none_or(|p| p == TripPhase::Shopping || p.is_over());
        match state.as_str() {
            "submitted" | "at_till" if free => {
                let lines = bills.get(trolley).await.map_or(0, |b| b.view.lines.len());
                let lines = u32::try_from(lines).unwrap_or(u32::MAX);
                match fleet.checkout(n, lines).await {
                    Ok(a) => tracing::info!(
                        trolley.id = n,
                        bill.id = bill,
                        till = a.till,
                        "queued a submitted bill that had no trip"
                    ),
                    Err(e) => {
                        tracing::warn!(trolley.id = n, bill.id = bill, error = %e, "a submitted bill has no trip and cannot be queued now; checkout again queues it")
                    }
                }
            }
            // A cancel whose bill was reopened but whose trip was not (a crash in between).
            "open" if matches!(v.phase.phase, Some(TripPhase::ToQueue | TripPhase::Queued)) => {
                match fleet.cancel_checkout(n).await {
                    Ok(()) => tracing::info!(
                        trolley.id = n,
                        bill.id = bill,
                        "a queued trolley whose bill is open again left its queue"
                    ),
                    Err(e) => {
                        tracing::warn!(trolley.id = n, error = %e, "a queued trolley with an open bill could not leave its queue")
                    }
                }
            }
            // A return whose bill was closed but whose trip was not (a crash in between).
            // (A trolley used with a scanner alone has no trip while its customer shops.)
            "abandoned" if v.phase.phase.is_none_or(|p| p == TripPhase::Shopping) => {
                match fleet.send_back(n, true).await {
                    Ok(()) => tracing::info!(
                        trolley.id = n,
                        bill.id = bill,
                        "a trolley whose bill was abandoned went back to the bay"
                    ),
                    Err(e) => {
                        tracing::warn!(trolley.id = n, error = %e, "an abandoned trolley could not go back to the bay")
                    }
                }
            }
            "paid"
                if matches!(
                    v.phase.phase,
                    Some(
                        TripPhase::ToQueue
                            | TripPhase::Queued
                            | TripPhase::ToTill
                            | TripPhase::AtTill
                    )
                ) =>
            {
                match fleet.settled(n).await {
                    Ok(()) => tracing::info!(
                        trolley.id = n,
                        bill.id = bill,
                        "a paid trolley left its till after the restart"
                    ),
                    Err(e) => {
                        tracing::warn!(trolley.id = n, error = %e, "a paid trolley could not leave its till")
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// Saves every moved trolley's pose each `every`, and once more at shutdown.
async fn save_poses(fleet: Fleet, db: Db, every: Duration, shutdown: CancellationToken) {
    // Where they are now is where restore put them (or the bay): nothing to write yet. A
    // write burst at start would also race the first requests for SQLite's write lock.
    let mut last: std::collections::HashMap<u32, Pose> = match fleet.snapshot().await {
        Ok(s) => s.trolleys.iter().map(|t| (t.number, t.pose)).collect(),
        Err(_) => return,
    };
    let mut tick = tokio::time::interval(every.max(Duration::from_millis(10)));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let stop = tokio::select! {
            () = shutdown.cancelled() => true,
            _ = tick.tick() => false,
        };
        // Taken before the snapshot: a record written after it is newer than these poses.
        let taken_ms = crate::db::now_ms();
        let poses: Vec<(u32, Pose)> = match fleet.snapshot().await {
            Ok(snap) => snap.trolleys.iter().map(|t| (t.number, t.pose)).collect(),
            // At shutdown the fleet's controller may stop before this task takes its last
            // snapshot; the board still holds where every trolley stands. Without this, the
            // last save was lost: a trolley that settled onto its bay spot after its last
            // record came back where that record had it, 0.3 m off.
            Err(_) if stop => fleet
                .board()
                .iter()
                .map(|e| (e.trolley, board_pose(e, last.get(&e.trolley))))
                .collect(),
            Err(_) => return,
        };
        let moved: Vec<(u32, Pose)> = poses
            .into_iter()
            .filter(|(n, pose)| {
                last.get(n).is_none_or(|p| {
                    (p.x - pose.x).hypot(p.y - pose.y) >= 0.05
                        || (p.heading_rad - pose.heading_rad).abs() >= 0.1
                })
            })
            .collect();
        match crate::db::trips::save_poses(&db, &moved, taken_ms).await {
            Ok(()) => last.extend(moved),
            Err(e) => tracing::warn!(error = %e, "saving trolley poses failed; retrying next tick"),
        }
        if stop {
            return;
        }
    }
}

/// A trolley's pose from its board entry: heading along its velocity while it moves, else the
/// one it was last saved with.
fn board_pose(e: &crate::runtime::fleet::BoardEntry, last: Option<&Pose>) -> Pose {
    let speed = e.vel.norm();
    let heading_rad = if speed > 1e-3 {
        e.vel.y.atan2(e.vel.x)
    } else {
        last.map_or(0.0, |p| p.heading_rad)
    };
    Pose {
        x: e.pos.x,
        y: e.pos.y,
        heading_rad,
        speed_mps: speed,
    }
}

/// Puts a trolley's bill `at_till` when the trolley enters its till.
async fn bills_follow(fleet: Fleet, bills: Bills, shutdown: CancellationToken) {
    let mut events = fleet.subscribe();
    loop {
        let ev = tokio::select! {
            () = shutdown.cancelled() => return,
            ev = events.recv() => ev,
        };
        match ev {
            Ok(FleetEvent::Phase { trolley, info }) if info.phase == Some(TripPhase::AtTill) => {
                if let Err(e) = bills.event(i64::from(trolley), BillEvent::AtTill).await {
                    tracing::debug!(trolley.id = trolley, error = %e, "bill not put at the till");
                }
            }
            Ok(_) => {}
            Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
            Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
        }
    }
}
