//! The living store as the service sees it: starts the [`Fleet`] once a store map exists, keeps
//! its trolleys in step with the device registry, and follows new map versions.
//!
//! A database without the demo starts with no map, so the fleet may not exist yet: routes ask
//! [`Live::fleet`], which answers 409 with what to do until an admin stores a map. A follower
//! task watches [`StoreMapHandle`]: the first map starts the fleet, later versions go to
//! [`Fleet::set_map`] (running trips switch at their next step).
//!
//! Rejected: starting the fleet inside `PUT /api/v1/map` (the handler would own a lifetime that
//! outlives the request) and a fleet with an empty placeholder map (every trip would fail).

use std::sync::Arc;

use tokio::sync::OnceCell;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

use crate::error::ApiError;
use crate::runtime::devices::Devices;
use crate::runtime::fleet::{Fleet, FleetConfig, FleetError, TripStore};
use crate::runtime::map::{CurrentMap, StoreMapHandle};

/// The handle. Cheap to clone.
#[derive(Clone)]
pub struct Live {
    fleet: Arc<OnceCell<Fleet>>,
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
    /// map's new versions until `shutdown`. Trolleys are those `devices` knows.
    pub async fn start<S: TripStore + Clone>(
        cfg: FleetConfig,
        map: StoreMapHandle,
        devices: Devices,
        store: S,
        shutdown: CancellationToken,
        tasks: TaskTracker,
    ) -> anyhow::Result<Self> {
        let live = Live {
            fleet: Arc::new(OnceCell::new()),
        };
        let mut versions = map.subscribe();
        let starter = Starter {
            cfg,
            devices,
            store,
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

    async fn follow<S: TripStore + Clone>(&self, starter: &Starter<S>, current: &CurrentMap) {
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

    /// The running fleet, or 409 while the store has no map.
    pub fn fleet(&self) -> Result<&Fleet, ApiError> {
        self.fleet.get().ok_or_else(|| {
            ApiError::Conflict(
                "the store has no map yet, so no trolley can drive: an admin must PUT /api/v1/map first"
                    .into(),
            )
        })
    }

    /// The running fleet, if any (for code that can simply skip it).
    pub fn get(&self) -> Option<&Fleet> {
        self.fleet.get()
    }

    /// A trolley added to the registry joins the fleet (if it is running).
    pub async fn add_trolley(&self, n: i64) -> Result<(), ApiError> {
        let Some(fleet) = self.fleet.get() else {
            return Ok(());
        };
        let n = u32::try_from(n)
            .map_err(|_| ApiError::Invalid("trolley number out of range".into()))?;
        match fleet.add_trolley(n, None).await {
            Ok(()) | Err(FleetError::DuplicateTrolley(_)) => Ok(()),
            Err(e) => Err(fleet_error(e)),
        }
    }
}

struct Starter<S> {
    cfg: FleetConfig,
    devices: Devices,
    store: S,
    shutdown: CancellationToken,
    tasks: TaskTracker,
}

impl<S: TripStore + Clone> Starter<S> {
    async fn start(&self, current: &CurrentMap) -> anyhow::Result<Fleet> {
        let version = u64::try_from(current.stored.version).unwrap_or(0);
        let fleet = Fleet::start(
            self.cfg.clone(),
            current.stored.map.clone(),
            version,
            self.store.clone(),
            self.shutdown.clone(),
            self.tasks.clone(),
        )
        .await
        .map_err(|e| anyhow::anyhow!("starting the fleet on map version {version}: {e}"))?;
        for n in self.devices.trolley_numbers() {
            let Ok(n) = u32::try_from(n) else { continue };
            fleet
                .add_trolley(n, None)
                .await
                .map_err(|e| anyhow::anyhow!("adding trolley {n}: {e}"))?;
        }
        tracing::info!(
            map.version = version,
            trolleys = fleet.trolleys().len(),
            "the fleet is running"
        );
        Ok(fleet)
    }
}

/// The HTTP meaning of a fleet refusal: unknown ids 404, illegal steps 409, bad maps 422.
pub fn fleet_error(e: FleetError) -> ApiError {
    use crate::domain::till_queue::QueueError;
    match e {
        FleetError::UnknownTrolley(n) => ApiError::not_found("trolley", n),
        FleetError::Queue(QueueError::UnknownTill(t)) => ApiError::not_found("till", t),
        FleetError::Map(m) => ApiError::Invalid(m.to_string()),
        FleetError::TillsChanged(s) => {
            ApiError::Invalid(format!("the new map changes the tills: {s}"))
        }
        FleetError::BadPosition => ApiError::Invalid("position is not a finite point".into()),
        FleetError::Closed => ApiError::Unavailable("the store is shutting down".into()),
        e @ (FleetError::DuplicateTrolley(_)
        | FleetError::Trip(_)
        | FleetError::Queue(_)
        | FleetError::NobodyAtTill(_)) => ApiError::Conflict(e.to_string()),
    }
}
