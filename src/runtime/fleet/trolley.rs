//! One trolley's planning task: every tick it takes the world as it is (the map version of the
//! moment, the other trolleys from the board, the people), lets its [`Drive`] decide (ONE
//! planner step and every rule around it, see `drive.rs`) and publishes what it decided (its
//! `watch`, the dashboard `broadcast`). It never waits for anyone: it reads `watch` values,
//! writes its board slot and sends on non-blocking channels only.
//!
//! Without a device the server moves the trolley along its own waypoints (simulated motion);
//! with a device the pose comes from the device, and a stale pose stops the trolley.

use std::sync::Arc;
use std::time::Duration;

use nalgebra::Point2;
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio::time::{Instant, MissedTickBehavior, interval};
use tokio_util::sync::CancellationToken;

use super::config::FleetConfig;
use super::controller::Cmd;
use super::drive::{
    Around, DetourAnswer, DevicePose, DeviceState, Drive, Effect, Inputs, STANDING_MPS,
};
use super::events::{DriveMode, FleetEvent, Planned, Pose, TrolleyEvent, Waypoint};
use super::goal::Goal;
use super::stats::TickStats;
use super::world::{Board, MapState, Move, People};
use crate::geometry::Real;
use crate::planner::MovingObstacle;

/// A detour being planned off the tick: for which order, and its answer.
type PendingDetour = (u64, oneshot::Receiver<DetourAnswer>);

/// What the trolley's device last said.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Device {
    /// Whether a device is connected.
    pub connected: bool,
    /// When it connected (a pose is due from then on).
    pub since: Instant,
    /// Its last pose.
    pub pose: Option<Reported>,
    /// Whether it takes the plan ahead with each waypoint (trolley-socket protocol 2).
    pub plans: bool,
}

/// A pose as a device reported it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reported {
    /// The pose.
    pub pose: Pose,
    /// When it came.
    pub received: Instant,
    /// When the device measured it, on the fleet's clock, if it stamped it and its clock is
    /// known [ms since the fleet started].
    pub measured_ms: Option<u64>,
}

/// The trolley as it is now (for snapshots).
#[derive(Debug, Clone, PartialEq)]
pub struct Live {
    /// Pose.
    pub pose: Pose,
    /// Last step.
    pub mode: DriveMode,
    /// Planned path ahead [m].
    pub path: Arc<[[Real; 2]]>,
    /// Whether a device drives it.
    pub device: bool,
    /// Whether it is stopped for a stale pose.
    pub stopped: bool,
}

/// Everything a trolley task needs, moved into it.
pub struct TrolleyTask {
    /// Its number.
    pub number: u32,
    /// Its board slot.
    pub idx: usize,
    /// Where it starts.
    pub start: Point2<Real>,
    /// Settings.
    pub cfg: Arc<FleetConfig>,
    /// Map versions.
    pub map: watch::Receiver<Arc<MapState>>,
    /// Orders.
    pub goal: watch::Receiver<Goal>,
    /// Device state.
    pub device: watch::Receiver<Device>,
    /// Latest waypoint out.
    pub waypoint: watch::Sender<Option<Waypoint>>,
    /// The same with the plan ahead of it, for the trolley's own socket.
    pub planned: watch::Sender<Option<Planned>>,
    /// Its own feed (stop, resume).
    pub feed: broadcast::Sender<TrolleyEvent>,
    /// Live state out.
    pub live: watch::Sender<Live>,
    /// Dashboard stream.
    pub events: broadcast::Sender<FleetEvent>,
    /// To the controller (arrivals).
    pub ctl: mpsc::UnboundedSender<Cmd>,
    /// The board.
    pub board: Arc<Board>,
    /// The people.
    pub people: Arc<People>,
    /// When the fleet started (waypoint times).
    pub epoch: Instant,
    /// Stops the task.
    pub shutdown: CancellationToken,
    /// Tick punctuality.
    pub stats: Arc<TickStats>,
}

impl TrolleyTask {
    /// Runs until shutdown: each tick gathers the inputs, lets [`Drive::tick`] decide and
    /// carries out what it decided.
    pub async fn run(mut self) {
        let cfg = self.cfg.clone();
        let mut tick = interval(Duration::from_millis(cfg.tick_ms.max(1)));
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let map = self.map.borrow_and_update().clone();
        let mut drive = Drive::new(self.number, cfg.clone(), map, self.start);
        let mut pending: Option<PendingDetour> = None;
        loop {
            let scheduled = tokio::select! {
                _ = self.shutdown.cancelled() => break,
                t = tick.tick() => t,
            };
            let now = Instant::now();
            let map = self
                .map
                .has_changed()
                .unwrap_or(false)
                .then(|| self.map.borrow_and_update().clone());
            let goal = self
                .goal
                .has_changed()
                .unwrap_or(false)
                .then(|| *self.goal.borrow_and_update());
            let inputs = Inputs {
                now_ms: self.ms_since_epoch(now),
                map,
                goal,
                device: self.device_state(),
                detour: poll_detour(&mut pending),
            };
            let around = Surroundings {
                task: &self,
                radius_m: inputs.map.as_ref().unwrap_or(drive.map()).world.radius_m(),
                now,
            };
            let effects = drive.tick(inputs, &around);
            for effect in effects {
                self.carry_out(effect, drive.map(), &mut pending);
            }
            self.stats.record(
                now.saturating_duration_since(scheduled),
                Instant::now().saturating_duration_since(now),
            );
        }
    }

    /// Milliseconds from the fleet's start to `t`.
    fn ms_since_epoch(&self, t: Instant) -> u64 {
        t.saturating_duration_since(self.epoch).as_millis() as u64
    }

    /// The device as the tick sees it.
    fn device_state(&self) -> DeviceState {
        let d = *self.device.borrow();
        DeviceState {
            connected: d.connected,
            since_ms: self.ms_since_epoch(d.since),
            pose: d.pose.map(|r| DevicePose {
                pose: r.pose,
                received_ms: self.ms_since_epoch(r.received),
                measured_ms: r.measured_ms,
            }),
            plans: d.plans,
        }
    }

    /// Carries out one decision of the tick.
    fn carry_out(&self, effect: Effect, map: &Arc<MapState>, pending: &mut Option<PendingDetour>) {
        match effect {
            Effect::Feed(ev) => {
                let _ = self.feed.send(ev);
            }
            Effect::Alert(kind) => {
                let _ = self.events.send(FleetEvent::Alert {
                    trolley: self.number,
                    kind,
                });
            }
            Effect::Path(points) => {
                let empty = points.is_empty();
                self.live
                    .send_modify(|l| l.path = Arc::from(points.clone()));
                if !empty {
                    let _ = self.events.send(FleetEvent::Path {
                        trolley: self.number,
                        points,
                    });
                }
            }
            Effect::PlanDetour {
                seq,
                from,
                to,
                gated,
                standing,
            } => *pending = Some((seq, plan_detour(map, gated, &self.cfg, from, to, standing))),
            Effect::Board { pos, vel } => self.board.set(self.idx, pos, vel),
            Effect::Waypoint {
                mut waypoint,
                plan,
                pose,
                stopped,
                device,
            } => {
                waypoint.t_us = unix_us();
                // The socket's first: whoever sees the new waypoint finds its plan there.
                self.planned.send_replace(Some(Planned { waypoint, plan }));
                self.waypoint.send_replace(Some(waypoint));
                let _ = self.events.send(FleetEvent::Waypoint {
                    trolley: self.number,
                    waypoint,
                    pose,
                });
                self.live.send_modify(|l| {
                    l.pose = pose;
                    l.mode = waypoint.mode;
                    l.stopped = stopped;
                    l.device = device;
                });
            }
            Effect::Arrived { seq } => {
                let _ = self.ctl.send(Cmd::Arrived {
                    trolley: self.number,
                    seq,
                });
            }
        }
    }
}

/// What a tick asks of the trolley's surroundings: the board and the people.
struct Surroundings<'a> {
    task: &'a TrolleyTask,
    radius_m: Real,
    now: Instant,
}

impl Around for Surroundings<'_> {
    fn neighbours(
        &self,
        here: Point2<Real>,
        range_m: Real,
        dt_s: Real,
        out: &mut Vec<MovingObstacle>,
    ) {
        let t = self.task;
        t.board
            .neighbours(t.idx, here, range_m, self.radius_m, dt_s, out);
        t.people
            .neighbours(here, range_m, self.now, t.cfg.sim_speed, dt_s, out);
    }

    fn try_move(&self, step: Move) -> bool {
        self.task.board.try_move(self.task.idx, step, self.radius_m)
    }

    fn place(&self, step: Move) {
        self.task.board.place(self.task.idx, step);
    }

    fn standing(&self, here: Point2<Real>, range_m: Real) -> Vec<Point2<Real>> {
        self.task
            .board
            .standing(self.task.idx, here, range_m, STANDING_MPS)
    }
}

/// The answer of a detour planned off the tick, once it is there.
fn poll_detour(pending: &mut Option<PendingDetour>) -> Option<(u64, DetourAnswer)> {
    let (seq, rx) = pending.as_mut()?;
    match rx.try_recv() {
        Ok(answer) => {
            let seq = *seq;
            *pending = None;
            Some((seq, answer))
        }
        Err(oneshot::error::TryRecvError::Empty) => None,
        Err(oneshot::error::TryRecvError::Closed) => {
            *pending = None;
            None
        }
    }
}

/// Plans, on a blocking thread, a route from `from` to `to` on the map's floor with the
/// trolleys standing at `standing` ([`MapState::detour_floor`]); answers the floor and the
/// route, or `None` when there is no way round. A rebuild of the route graph costs
/// milliseconds (a second in a debug build), so only a trolley that is stuck asks for one.
fn plan_detour(
    map: &Arc<MapState>,
    gated: bool,
    cfg: &FleetConfig,
    from: Point2<Real>,
    to: Point2<Real>,
    standing: Vec<Point2<Real>>,
) -> oneshot::Receiver<DetourAnswer> {
    let (tx, rx) = oneshot::channel();
    let (map, cfg) = (map.clone(), cfg.clone());
    tokio::task::spawn_blocking(move || {
        let world = map.detour_floor(gated, &cfg, to, &standing);
        let answer = world
            .route()
            .route(&world, from, to)
            .map(|route| (Arc::new(world), route));
        let _ = tx.send(answer);
    });
    rx
}

/// Now [µs since the Unix epoch, system clock] (0 if the clock is before 1970).
fn unix_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}
