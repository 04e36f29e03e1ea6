//! The fleet's persistence seam over the database: [`DbTripStore`] implements the fleet's
//! [`TripStore`] with the plain writes of `db::trips`, so the database layer never needs to know
//! the runtime's trait.

use crate::db::{self, Db};
use crate::domain::fleet::Durable;
use crate::runtime::fleet::{StoreError, TripStore};

/// The fleet's [`TripStore`] over the database. Cheap to clone.
#[derive(Debug, Clone)]
pub struct DbTripStore {
    db: Db,
}

impl DbTripStore {
    /// Over `db`.
    pub fn new(db: Db) -> Self {
        Self { db }
    }
}

fn store_error(e: impl std::fmt::Display) -> StoreError {
    StoreError(e.to_string())
}

impl TripStore for DbTripStore {
    async fn save(&self, record: &Durable) -> Result<(), StoreError> {
        match record {
            Durable::Trip(r) => db::trips::save_trip(&self.db, r).await.map_err(store_error),
            Durable::Queues(q) => db::trips::save_queues(&self.db, q)
                .await
                .map_err(store_error),
        }
    }
}
