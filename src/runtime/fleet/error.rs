//! Why the fleet refuses a command: one error type for the handle, the controller and the
//! prepared map.

use crate::domain::till_queue::{QueueError, TillId};
use crate::domain::trip::TripError;
use crate::geometry::store_map::MapError;

/// Why the fleet refused (HTTP: unknown ids 404, illegal steps 409, bad maps 422).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FleetError {
    /// No trolley with this number.
    #[error("trolley {0} does not exist")]
    UnknownTrolley(u32),
    /// A trolley with this number is already running.
    #[error("trolley {0} already exists")]
    DuplicateTrolley(u32),
    /// The trip refuses the step.
    #[error(transparent)]
    Trip(#[from] TripError),
    /// The queues refuse the step.
    #[error(transparent)]
    Queue(#[from] QueueError),
    /// The map is not valid.
    #[error(transparent)]
    Map(#[from] MapError),
    /// A new map version must keep the tills and their slots.
    #[error("the new map changes the tills: {0}")]
    TillsChanged(String),
    /// Nobody is at the till.
    #[error("nobody is at till {0}")]
    NobodyAtTill(TillId),
    /// A position that is not a finite point (or, for a device's pose, is far outside the store).
    #[error("position is not a finite point inside the store")]
    BadPosition,
    /// The fleet has shut down.
    #[error("the fleet has shut down")]
    Closed,
}
