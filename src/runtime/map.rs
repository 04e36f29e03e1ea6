//! The current store map in memory, behind a [`StoreMapHandle`]: readers clone an `Arc`, and
//! anyone who must follow changes (the live-store planning tasks) holds a `watch::Receiver` and
//! picks up a new version at its next step, without a lock and without a backlog (only the
//! latest version matters).
//!
//! Writes go to the database first and then to the channel, one at a time (an async mutex
//! orders them), so the channel never holds a version the database does not, and versions
//! only go up. One server per database is assumed.
//!
//! A map is stored only if the fleet can plan on it: besides the map's own rules
//! ([`StoreMap::validate`]) it is prepared as the fleet prepares it
//! ([`MapState::prepare`], with the settings' overrides of the trolley profile), so a profile
//! that cannot work on this floor (a margin wider than an aisle leaves room for) is refused
//! before it is stored, not after, when the fleet would refuse it and plan on the old map
//! while the database and `GET /api/v1/map` show the new one. It costs a second preparation
//! when the fleet follows (milliseconds, once per accepted map). Rejected: handing the
//! prepared state to the fleet (its version is only known once stored, and the fleet's
//! handle takes a map, not a prepared state).

use std::sync::Arc;

use tokio::sync::{Mutex, watch};

use crate::db::maps::MapVersion;
use crate::db::{self, Db};
use crate::domain::actor::Actor;
use crate::geometry::store_map::{MapError, PreparedMap, StoreMap, TrolleyProfile};
use crate::runtime::fleet::{FleetConfig, FleetError, MapState};

/// A map version, validated and prepared for distance queries.
#[derive(Debug, Clone)]
pub struct CurrentMap {
    /// The stored version.
    pub stored: MapVersion,
    /// Its shapes, ready for the planner.
    pub prepared: PreparedMap,
    /// The trolley profile the fleet plans with: the map's, with the settings' overrides.
    pub profile: TrolleyProfile,
}

/// Why a map was not stored.
#[derive(Debug, thiserror::Error)]
pub enum MapUpdateError {
    /// The map breaks the geometry's rules (names the element and the reason).
    #[error(transparent)]
    Invalid(#[from] MapError),
    /// The database refused or failed.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
    /// The check was cut short (the server is shutting down).
    #[error("the map could not be checked: the server is shutting down")]
    Closed,
}

/// The current map (`None` until one is stored: a database without the demo starts empty).
/// Cheap to clone.
#[derive(Debug, Clone)]
pub struct StoreMapHandle {
    /// The latest version; `send_replace` only under `write`.
    tx: watch::Sender<Option<Arc<CurrentMap>>>,
    /// Orders writers: database insert then channel update, one at a time.
    write: Arc<Mutex<()>>,
    /// The fleet's settings, which every map is prepared with before it is stored.
    fleet: Arc<FleetConfig>,
}

impl StoreMapHandle {
    /// Loads the current version; with `seed_demo` and no map stored yet, stores
    /// [`crate::geometry::demo_store`] as version 1 first. A stored map the fleet cannot plan
    /// on with `fleet` (its overrides of the trolley profile) is an error naming the field.
    pub async fn load(db: &Db, seed_demo: bool, fleet: FleetConfig) -> anyhow::Result<Self> {
        let fleet = Arc::new(fleet);
        let mut stored = db::maps::latest(db).await?;
        if stored.is_none() && seed_demo {
            let demo = crate::geometry::demo_store();
            // Checked before it is stored: a restart with better settings seeds it then.
            check(&demo, &fleet)
                .await
                .map_err(|e| anyhow::anyhow!("the demo store map does not work: {e}"))?;
            stored =
                Some(db::maps::insert_next(db, &demo, db::now_ms(), Some(&Actor::System)).await?);
            tracing::info!(map.version = 1, "seeded the demo store map");
        }
        let current = match stored {
            Some(stored) => {
                let (prepared, profile) = check(&stored.map, &fleet).await.map_err(|e| {
                    anyhow::anyhow!("stored map version {} does not work: {e}", stored.version)
                })?;
                Some(Arc::new(CurrentMap {
                    stored,
                    prepared,
                    profile,
                }))
            }
            None => None,
        };
        let (tx, _) = watch::channel(current);
        Ok(Self {
            tx,
            write: Arc::new(Mutex::new(())),
            fleet,
        })
    }

    /// The current map, if any.
    pub fn current(&self) -> Option<Arc<CurrentMap>> {
        self.tx.borrow().clone()
    }

    /// Follows new versions (`changed()` wakes on each stored version).
    pub fn subscribe(&self) -> watch::Receiver<Option<Arc<CurrentMap>>> {
        self.tx.subscribe()
    }

    /// Validates `map`, checks that the fleet can plan on it, stores it as the next version
    /// (recording `actor` as who stored it) and makes it current. A refused map changes
    /// nothing.
    pub async fn replace(
        &self,
        db: &Db,
        map: StoreMap,
        actor: &Actor,
    ) -> Result<Arc<CurrentMap>, MapUpdateError> {
        let (prepared, profile) = check(&map, &self.fleet).await?;
        let _order = self.write.lock().await;
        let stored = db::maps::insert_next(db, &map, db::now_ms(), Some(actor)).await?;
        let current = Arc::new(CurrentMap {
            stored,
            prepared,
            profile,
        });
        self.tx.send_replace(Some(current.clone()));
        tracing::info!(
            map.version = current.stored.version,
            "stored a new store map"
        );
        Ok(current)
    }
}

/// Validates `map` as it is, then prepares it as the fleet will, with `fleet`'s overrides of
/// the trolley profile (off the async threads: it takes milliseconds). Returns its shapes and
/// the profile in effect. A profile field the settings override says so in the refusal: the
/// map's own value may be fine.
async fn check(
    map: &StoreMap,
    fleet: &Arc<FleetConfig>,
) -> Result<(PreparedMap, TrolleyProfile), MapUpdateError> {
    let prepared = map.validate()?;
    let (map, cfg) = (map.clone(), fleet.clone());
    let state = tokio::task::spawn_blocking(move || MapState::prepare(map, 0, &cfg))
        .await
        .map_err(|_| MapUpdateError::Closed)?;
    match state {
        Ok(state) => Ok((prepared, state.map.trolley)),
        Err(FleetError::Map(MapError::Profile { field, reason })) if fleet.trolley.sets(field) => {
            Err(MapError::Profile {
                field,
                reason: format!(
                    "{reason} (this server's settings set {field}, over the map's value)"
                ),
            }
            .into())
        }
        Err(FleetError::Map(e)) => Err(e.into()),
        // Preparing fails only on the map; anything else is the fleet going away.
        Err(_) => Err(MapUpdateError::Closed),
    }
}
