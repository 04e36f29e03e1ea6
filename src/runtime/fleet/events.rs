//! What the fleet tells the world: the dashboard event stream ([`FleetEvent`], one `broadcast`
//! for everybody), each trolley's own stream ([`TrolleyEvent`]: phases, calls, stops), its latest
//! waypoint and status (`watch`: latest wins), and the snapshot a lagging client resyncs from.
//!
//! Every type here is plain serde data with `type` tags in snake case: the service sends them over
//! WebSockets as they are (or maps them). The records it persists ([`TripRecord`], [`Durable`])
//! are plain domain data (`domain::fleet`).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

pub use crate::domain::fleet::{Durable, Pose, TripRecord};
use crate::domain::till_queue::TillId;
use crate::domain::trip::TripPhase;
use crate::geometry::Real;

/// How the trolley's last step went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriveMode {
    /// Moving towards its goal.
    Moving,
    /// Waiting: something is in the way.
    Blocked,
    /// At its goal.
    Arrived,
    /// No goal.
    Idle,
    /// Stopped: its device's pose is stale.
    Stopped,
}

/// The next point a trolley should drive to. JSON:
/// `{"seq":12,"t_ms":1200,"t_us":1765629000123456,"x":10.5,"y":3.2,"speed_mps":1.0,"mode":"moving"}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    /// Increases by one per published waypoint of this trolley.
    pub seq: u64,
    /// When it was planned [ms since the fleet started, wall clock].
    pub t_ms: u64,
    /// When the planning task published it [µs since the Unix epoch, the server's system clock]:
    /// a client on the same machine measures its latency against its own clock.
    pub t_us: u64,
    /// East [m].
    pub x: Real,
    /// North [m].
    pub y: Real,
    /// Speed to get there within one tick [m/s, simulated].
    pub speed_mps: Real,
    /// How the step went.
    pub mode: DriveMode,
}

/// One point of the plan ahead of a waypoint: where the trolley should be, and when. JSON:
/// `{"t_ms":1300,"x":10.6,"y":3.2}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanPoint {
    /// When [ms since the fleet started, wall clock].
    pub t_ms: u64,
    /// East [m].
    pub x: Real,
    /// North [m].
    pub y: Real,
}

/// A waypoint and, for a device that takes them (trolley-socket protocol 2), the plan ahead
/// of it: what the trolley's own socket sends.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    /// The waypoint.
    pub waypoint: Waypoint,
    /// The next one to two seconds of the plan, the waypoint first (at `t_ms` + one tick),
    /// then one point per tick; `None` for a device that does not take plans, or none at all.
    pub plan: Option<Arc<[PlanPoint]>>,
}

/// A trolley's trip as customers and devices see it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PhaseInfo {
    /// The phase; `None` while the trolley is free (no trip).
    pub phase: Option<TripPhase>,
    /// Its till, while it has one.
    pub till: Option<TillId>,
    /// Place in the till's FIFO (1 = next), `0` at the till.
    pub queue_position: Option<u32>,
    /// Its queue slot while queued (0 = head).
    pub slot: Option<u32>,
}

/// Why an alert was raised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlertKind {
    /// The device's pose is stale; the trolley was told to stop.
    StalePose,
    /// The device reports poses again.
    PoseRecovered,
    /// No route on the map reaches the trolley's goal.
    Unreachable,
    /// The trolley has made no progress towards its goal for `STUCK_ALERT_S` (30 s, simulated
    /// time): a jam, or something standing where it must go.
    Stuck,
    /// It makes progress again, reached its goal or got a new one (ends `stuck`).
    Unstuck,
    /// The device's pose disagrees with the plan by more than the margins allow: the trolley
    /// is slowed (or, twice as far off, stopped) and planned from where its device is.
    OffPlan,
    /// The device's pose agrees with the plan again (ends `off_plan`).
    OnPlan,
    /// The customer pressed the trolley's help button.
    Help,
    /// The trolley has stood at its till longer than `TILLWAY_BILL_LONG_MS` (raised by
    /// `runtime::alerts`, not by the trolley's task).
    BillLong,
    /// The trolley has waited at the pickup bay longer than `TILLWAY_PICKUP_LONG_MS` without
    /// being collected (raised by `runtime::alerts`; ends when it is collected).
    PickupLong,
    /// The trolley's open bill has had no scan for `TILLWAY_ABANDONED_MS`: its customer may
    /// have left it (raised by `runtime::alerts`; ends with the bill's next change, a return
    /// among them).
    Abandoned,
}

/// An event of one trolley, sent to it alone (its feed). JSON tagged by `type`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum TrolleyEvent {
    /// Its trip changed.
    Phase(PhaseInfo),
    /// The cashier calls its customer (light and sound).
    Call {
        /// The calling till.
        till: TillId,
    },
    /// Stop now (its pose is stale).
    Stop,
    /// Moving again (its pose is fresh again).
    Resume,
}

/// A till as the dashboard shows it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TillView {
    /// Its number.
    pub id: TillId,
    /// Its name on the map.
    pub name: String,
    /// Whether it takes new trolleys.
    pub open: bool,
    /// The trolley at (or entering) the till.
    pub serving: Option<u32>,
    /// Queued trolleys, head first.
    pub queue: Vec<u32>,
}

/// One trolley in a snapshot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrolleyView {
    /// Its number.
    pub number: u32,
    /// Phase, till, queue position.
    #[serde(flatten)]
    pub phase: PhaseInfo,
    /// Where it is.
    pub pose: Pose,
    /// Lines on its bill (known from checkout).
    pub lines: u32,
    /// Whether a device drives it (else the server moves it).
    pub device: bool,
    /// Whether it is stopped for a stale pose.
    pub stopped: bool,
    /// The planned path ahead [m].
    pub path: Vec<[Real; 2]>,
}

/// The whole fleet at one moment: what a dashboard starts from (and resyncs with on lag).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetSnapshot {
    /// The map version the fleet plans on.
    pub map_version: u64,
    /// Every trolley, by number.
    pub trolleys: Vec<TrolleyView>,
    /// Every till, by id.
    pub tills: Vec<TillView>,
}

/// An event for dashboards. JSON tagged by `type`, e.g.
/// `{"type":"phase","trolley":4,"phase":"queued","till":2,"queue_position":3,"slot":2}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum FleetEvent {
    /// A trolley's new waypoint and pose.
    Waypoint {
        /// The trolley.
        trolley: u32,
        /// The waypoint.
        #[serde(flatten)]
        waypoint: Waypoint,
        /// Where it is now.
        pose: Pose,
    },
    /// A new planned path (on every new goal) [m].
    Path {
        /// The trolley.
        trolley: u32,
        /// Waypoints of the route guide, the last is the goal.
        points: Vec<[Real; 2]>,
    },
    /// A trolley's trip changed.
    Phase {
        /// The trolley.
        trolley: u32,
        /// Where the trip is.
        #[serde(flatten)]
        info: PhaseInfo,
    },
    /// A till's queue or state changed.
    Queue(TillView),
    /// Something needs a person.
    Alert {
        /// The trolley.
        trolley: u32,
        /// What.
        kind: AlertKind,
    },
    /// The cashier calls the customer of a trolley.
    Call {
        /// The till.
        till: TillId,
        /// The trolley.
        trolley: u32,
    },
    /// The fleet switched to a new map version.
    Map {
        /// The version.
        version: u64,
    },
}
