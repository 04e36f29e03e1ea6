//! The fleet's durable records: where a trolley is ([`Pose`]), the latest state of its trip
//! ([`TripRecord`]) and what the persistence seam is asked to keep ([`Durable`]).
//!
//! Plain serde data. The runtime makes them (`runtime::fleet`), the database keeps them
//! (`db::trips`); neither needs the other to read them.

use serde::{Deserialize, Serialize};

use crate::domain::till_queue::TillQueues;
use crate::domain::trip::Trip;
use crate::geometry::Real;

/// Where a trolley is: store frame (x east, y north), metres, heading from +x counter-clockwise.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// East [m].
    pub x: Real,
    /// North [m].
    pub y: Real,
    /// Heading [rad].
    pub heading_rad: Real,
    /// Speed [m/s].
    pub speed_mps: Real,
}

/// The durable state of one trolley, saved at every phase or queue change. The service keeps the
/// latest per trolley; `runtime::fleet::Fleet::restore` takes them back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TripRecord {
    /// The trolley's number.
    pub trolley: u32,
    /// Its trip; `None` when the trolley is free.
    pub trip: Option<Trip>,
    /// Lines on its bill.
    pub lines: u32,
    /// Where it was when the record was made.
    pub pose: Pose,
    /// Where its customer pressed checkout, while the trip is under way: a cancelled checkout
    /// drives it back there (store frame [m]; absent in records saved before issue 13's cancel).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkout_at: Option<[Real; 2]>,
    /// Monotonic change counter of the fleet (order of records) [–].
    pub seq: u64,
}

/// What the persistence seam is asked to make durable, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Durable {
    /// The latest state of one trolley (replace the previous one).
    Trip(TripRecord),
    /// The whole till-queue state (replace the previous one).
    Queues(TillQueues),
}
