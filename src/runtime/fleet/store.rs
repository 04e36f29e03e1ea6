//! The persistence seam. The runtime never touches the database: every phase and queue change
//! becomes a [`Durable`] record, sent in order to a persister task that hands it to the
//! service's [`TripStore`] (one `save` at a time, so the store sees them in order). What comes
//! back after a restart goes into `Fleet::restore`.
//!
//! Rejected: saving from the controller itself (a slow database would stall every queue) and the
//! dashboard `broadcast` (it drops events when a receiver lags; durability may not).

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::mpsc;

use super::events::{Durable, TripRecord};
use crate::domain::till_queue::TillQueues;

/// Why a record could not be saved (the persister retries, then logs and goes on).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("could not save fleet state: {0}")]
pub struct StoreError(pub String);

/// Where the fleet's durable state goes: the service implements it over its database.
pub trait TripStore: Send + Sync + 'static {
    /// Makes one record durable: a [`Durable::Trip`] replaces that trolley's previous record, a
    /// [`Durable::Queues`] replaces the whole queue state.
    fn save(&self, record: &Durable) -> impl Future<Output = Result<(), StoreError>> + Send;
}

/// A store that forgets everything (no persistence).
impl TripStore for () {
    async fn save(&self, _record: &Durable) -> Result<(), StoreError> {
        Ok(())
    }
}

/// An in-memory store: the latest record per trolley and the latest queues. For tests and as the
/// reference of what the database store must keep.
#[derive(Debug, Clone, Default)]
pub struct MemoryStore {
    /// Short critical sections only, never held across an `.await`.
    inner: Arc<Mutex<MemoryState>>,
}

#[derive(Debug, Default)]
struct MemoryState {
    trips: BTreeMap<u32, TripRecord>,
    queues: Option<TillQueues>,
    saved: u64,
}

impl MemoryStore {
    /// What a restart would read back: the latest record per trolley and the queues.
    pub fn load(&self) -> (Vec<TripRecord>, Option<TillQueues>) {
        let s = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        (s.trips.values().cloned().collect(), s.queues.clone())
    }

    /// How many records were saved.
    pub fn saved(&self) -> u64 {
        self.inner.lock().unwrap_or_else(|p| p.into_inner()).saved
    }
}

impl TripStore for MemoryStore {
    async fn save(&self, record: &Durable) -> Result<(), StoreError> {
        let mut s = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        s.saved += 1;
        match record {
            Durable::Trip(r) => {
                s.trips.insert(r.trolley, r.clone());
            }
            Durable::Queues(q) => s.queues = Some(q.clone()),
        }
        Ok(())
    }
}

/// Saves every record in order; ends when the controller is gone and the channel is drained.
/// After each record (saved, or given up on and logged) `handled` counts one more, so a caller
/// can wait until the records sent before its answer are durable (`Fleet::taken`).
pub async fn persist<S: TripStore>(
    store: S,
    mut rx: mpsc::UnboundedReceiver<Durable>,
    handled: tokio::sync::watch::Sender<u64>,
) {
    while let Some(rec) = rx.recv().await {
        let mut wait = Duration::from_millis(50);
        for attempt in 1..=3 {
            match store.save(&rec).await {
                Ok(()) => break,
                Err(e) if attempt < 3 => {
                    tracing::warn!(attempt, error = %e, "saving fleet state failed; retrying");
                    tokio::time::sleep(wait).await;
                    wait *= 4;
                }
                Err(e) => tracing::error!(error = %e, "saving fleet state failed; record dropped"),
            }
        }
        handled.send_modify(|n| *n += 1);
    }
}
