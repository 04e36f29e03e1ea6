//! One trolley's planning task: every tick it takes the world as it is (the map version of the
//! moment, the other trolleys from the board, the people), runs ONE planner step and publishes
//! the waypoint (its `watch`, the dashboard `broadcast`). It never waits for anyone: it reads
//! `watch` values, writes its board slot and sends on non-blocking channels only.
//!
//! Without a device the server moves the trolley along its own waypoints (simulated motion);
//! with a device the pose comes from the device, and a stale pose stops the trolley.

use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Point2, Vector2};
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio::time::{Instant, MissedTickBehavior, interval};
use tokio_util::sync::CancellationToken;

use super::config::FleetConfig;
use super::controller::Cmd;
use super::events::{AlertKind, DriveMode, FleetEvent, Pose, TrolleyEvent, Waypoint};
use super::stats::TickStats;
use super::world::{Board, MapState, Move, People};
use crate::geometry::Real;
use crate::geometry::shape::Obstacle;
use crate::planner::world::StaticWorld;
use crate::planner::{FieldKind, MovingObstacle, Planner, Step, WaitReason, WorldView};

/// Progress towards the goal smaller than this does not count [m].
const STUCK_PROGRESS_M: Real = 0.5;
/// Without progress for this long the route is planned afresh [s, simulated].
const STUCK_REPLAN_S: Real = 15.0;
/// Without progress for this long the trolley raises `stuck` [s, simulated].
pub const STUCK_ALERT_S: Real = 30.0;
/// A stuck trolley plans round the trolleys standing this close to it [m].
const DETOUR_RANGE_M: Real = 10.0;
/// Slower than this a trolley counts as standing [m/s].
const STANDING_MPS: Real = 0.05;
/// A detour is followed on its own floor (the map plus the standing trolleys) this long; then
/// the map's floor again, where the trolleys that stood may have gone [s, simulated].
const DETOUR_S: Real = 20.0;

/// The floor of a detour: the map's with the trolleys that stood in the way as discs.
struct Detour {
    world: Arc<StaticWorld>,
    left_s: Real,
}

/// A planned detour: its floor and its route; `None` when there is no way round.
type DetourAnswer = Option<(Arc<StaticWorld>, Vec<Point2<Real>>)>;

/// A detour being planned off the tick: for which order, and its answer.
type PendingDetour = (u64, oneshot::Receiver<DetourAnswer>);

/// What the controller wants a trolley to do. A new `seq` is a new order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// Increases with every order.
    pub seq: u64,
    /// Drive here, reached within the tolerance [m]; `None`: stay.
    pub target: Option<(Point2<Real>, Real)>,
    /// Put the trolley here first (restore) [m].
    pub place_at: Option<Point2<Real>>,
    /// Whether the way may lead through queue lanes (to a slot, a waiting spot or a till);
    /// otherwise it keeps out of them where it can (`MapState::through`).
    pub lanes: bool,
}

/// What the trolley's device last said.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Device {
    /// Whether a device is connected.
    pub connected: bool,
    /// When it connected (a pose is due from then on).
    pub since: Instant,
    /// Its last pose and when it came.
    pub pose: Option<(Pose, Instant)>,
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
    /// Runs until shutdown.
    pub async fn run(mut self) {
        let cfg = self.cfg.clone();
        let dt = cfg.dt_s();
        let mut tick = interval(Duration::from_millis(cfg.tick_ms.max(1)));
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        let mut map = self.map.borrow_and_update().clone();
        let mut planner = Planner::new(
            cfg.planner.clone(),
            FieldKind::Improved,
            self.start,
            cfg.max_speed_mps,
        );
        let mut goal = Goal {
            seq: 0,
            target: None,
            place_at: None,
            lanes: false,
        };
        // Whether this goal's way keeps out of the lanes (a trolley inside one may have to go
        // through it: then it plans on the open floor).
        let mut gated = false;
        let mut goal_ok = true;
        let mut reported = 0u64;
        let mut retry = 0u32;
        let mut seq = 0u64;
        let mut last_mode = DriveMode::Idle;
        let mut stopped = false;
        let mut device_on = false;
        let mut moving: Vec<MovingObstacle> = Vec::new();
        let mut best_m = Real::INFINITY;
        let mut stuck_s: Real = 0.0;
        // Since the last progress, across re-plans; and whether `stuck` is raised.
        let mut still_s: Real = 0.0;
        let mut stuck_raised = false;
        let mut detour: Option<Detour> = None;
        let mut pending: Option<PendingDetour> = None;
        let stale = Duration::from_millis(cfg.pose_stale_ms);
        loop {
            let scheduled = tokio::select! {
                _ = self.shutdown.cancelled() => break,
                t = tick.tick() => t,
            };
            let now = Instant::now();
            let mut replan = false;
            if self.map.has_changed().unwrap_or(false) {
                map = self.map.borrow_and_update().clone();
                replan = goal.target.is_some();
            }
            if self.goal.has_changed().unwrap_or(false) {
                goal = *self.goal.borrow_and_update();
                if let Some(p) = goal.place_at {
                    planner.set_pose(p);
                }
                replan = true;
                if goal.target.is_none() {
                    planner = Planner::new(
                        cfg.planner.clone(),
                        FieldKind::Improved,
                        planner.pos(),
                        cfg.max_speed_mps,
                    );
                }
            }
            // The device, if any: its pose is the truth.
            let dev = *self.device.borrow();
            if dev.connected != device_on {
                device_on = dev.connected;
                if !device_on && stopped {
                    stopped = false;
                    let _ = self.feed.send(TrolleyEvent::Resume);
                }
            }
            if dev.connected {
                let last = dev.pose.map_or(dev.since, |(_, t)| t);
                let is_stale = now.saturating_duration_since(last) > stale;
                if is_stale != stopped {
                    stopped = is_stale;
                    let (ev, kind) = if stopped {
                        (TrolleyEvent::Stop, AlertKind::StalePose)
                    } else {
                        (TrolleyEvent::Resume, AlertKind::PoseRecovered)
                    };
                    let _ = self.feed.send(ev);
                    let _ = self.events.send(FleetEvent::Alert {
                        trolley: self.number,
                        kind,
                    });
                }
                if let Some((p, _)) = dev.pose {
                    planner.set_pose(Point2::new(p.x, p.y));
                }
            }
            if replan {
                best_m = Real::INFINITY;
                stuck_s = 0.0;
                still_s = 0.0;
                self.set_stuck(&mut stuck_raised, false);
                detour = None;
                pending = None;
            }
            // A detour planned off the tick: follow it if it is still for this order.
            if let Some((for_seq, rx)) = pending.as_mut() {
                match rx.try_recv() {
                    Ok(answer) => {
                        if *for_seq == goal.seq
                            && let (Some((world, route)), Some((g, tol))) = (answer, goal.target)
                        {
                            planner.follow(g, tol, route);
                            self.publish_path(&planner);
                            detour = Some(Detour {
                                world,
                                left_s: DETOUR_S,
                            });
                        }
                        pending = None;
                    }
                    Err(oneshot::error::TryRecvError::Empty) => {}
                    Err(oneshot::error::TryRecvError::Closed) => pending = None,
                }
            }
            if let Some(d) = detour.as_mut() {
                d.left_s -= dt;
                if d.left_s <= 0.0 {
                    detour = None;
                }
            }
            if replan || (!goal_ok && retry == 0) {
                let was_ok = goal_ok || replan;
                let way = self.apply_goal(&mut planner, &map, &goal);
                (goal_ok, gated) = (way.is_some(), way == Some(true));
                if !goal_ok && was_ok {
                    // Once per order, not once per retry.
                    let _ = self.events.send(FleetEvent::Alert {
                        trolley: self.number,
                        kind: AlertKind::Unreachable,
                    });
                }
                retry = cfg.reroute_every_ticks.max(1);
            }
            retry = retry.saturating_sub(1);

            let here = planner.pos();
            let (step, vel) = if stopped {
                (None, Vector2::zeros())
            } else if goal.target.is_some() && goal_ok {
                moving.clear();
                let r = map.world.radius_m();
                self.board
                    .neighbours(self.idx, here, cfg.neighbour_range_m, r, dt, &mut moving);
                self.people.neighbours(
                    here,
                    cfg.neighbour_range_m,
                    now,
                    cfg.sim_speed,
                    dt,
                    &mut moving,
                );
                let floor = if gated { &map.through } else { &map.world };
                let view = WorldView {
                    statics: detour.as_ref().map_or(floor, |d| &*d.world),
                    moving: &moving,
                };
                // No progress for a while (an oscillation, a jam): plan the route afresh.
                if let Some((g, _)) = goal.target {
                    let d = (g - here).norm();
                    let progressed = d < best_m - STUCK_PROGRESS_M;
                    if progressed || planner.arrived() {
                        if progressed {
                            best_m = d;
                            stuck_s = 0.0;
                        }
                        still_s = 0.0;
                        self.set_stuck(&mut stuck_raised, false);
                    } else {
                        stuck_s += dt;
                        still_s += dt;
                        if still_s > STUCK_ALERT_S {
                            self.set_stuck(&mut stuck_raised, true);
                        }
                        if stuck_s > STUCK_REPLAN_S && pending.is_none() {
                            stuck_s = 0.0;
                            best_m = d;
                            // The route guide sees the map only: a way it keeps choosing may
                            // be blocked by trolleys standing in it. Plan round those.
                            let standing =
                                self.board
                                    .standing(self.idx, here, DETOUR_RANGE_M, STANDING_MPS);
                            if standing.is_empty() {
                                let way = self.apply_goal(&mut planner, &map, &goal);
                                (goal_ok, gated) = (way.is_some(), way == Some(true));
                            } else {
                                pending = Some((
                                    goal.seq,
                                    plan_detour(&map, gated, &cfg, here, g, standing),
                                ));
                            }
                        }
                    }
                }
                let mut s = planner.step(&view, dt);
                if let Step::Moved(to) = s {
                    let step = Move {
                        from: here,
                        to,
                        vel: planner.velocity(),
                        device: dev.connected,
                    };
                    // The step would touch a shelf, a person or a trolley: stay instead. The
                    // trolleys are checked again, and the step taken, in one go on the board.
                    if !guard(&view, here, to) || !self.board.try_move(self.idx, step, r) {
                        planner.set_pose(here);
                        s = Step::Waiting(WaitReason::Blocked);
                    }
                }
                let vel = match s {
                    Step::Moved(_) => planner.velocity(),
                    _ => Vector2::zeros(),
                };
                (Some(s), vel)
            } else {
                (None, Vector2::zeros())
            };
            let mode = match step {
                _ if stopped => DriveMode::Stopped,
                None => DriveMode::Idle,
                Some(Step::Moved(_)) => DriveMode::Moving,
                Some(Step::Waiting(WaitReason::NoGoal)) => DriveMode::Idle,
                Some(Step::Waiting(_)) => DriveMode::Blocked,
                Some(Step::Arrived) => DriveMode::Arrived,
            };
            let target = planner.pos();
            // Where the trolley is: the device's pose, or (simulated) where the step took it.
            let pose = match dev.pose.filter(|_| dev.connected) {
                Some((p, _)) => p,
                None => {
                    let speed = vel.norm();
                    let heading = if speed > 1e-6 {
                        vel.y.atan2(vel.x)
                    } else {
                        self.live.borrow().pose.heading_rad
                    };
                    Pose {
                        x: target.x,
                        y: target.y,
                        heading_rad: heading,
                        speed_mps: speed,
                    }
                }
            };
            // A device moving to its waypoint is on the board at the waypoint, as a simulated
            // trolley is at its step at once: its reported pose lags a round trip behind, and
            // neighbours planning against that lagging pose stepped into the gap (measured:
            // 7 cm overlaps with 30 device-driven trolleys in tests/api/ws.rs).
            // It is also on the board at that reported pose (its trail) until it arrives: a
            // neighbour behind it planned against the waypoint alone and stepped into the
            // device itself (measured: 6 cm overlaps under load in the same test).
            // `Board::try_move` put a step taken there; here the trolleys that stand.
            if mode != DriveMode::Moving {
                let (board_pos, board_vel) = if !dev.connected {
                    (Point2::new(pose.x, pose.y), vel)
                } else {
                    let h = pose.heading_rad;
                    let v = if stopped { 0.0 } else { pose.speed_mps };
                    (
                        Point2::new(pose.x, pose.y),
                        Vector2::new(h.cos(), h.sin()) * v,
                    )
                };
                self.board.set(self.idx, board_pos, board_vel);
            }
            let changed = mode != last_mode || matches!(mode, DriveMode::Moving);
            last_mode = mode;
            if changed {
                seq += 1;
                let wp = Waypoint {
                    seq,
                    t_ms: now.saturating_duration_since(self.epoch).as_millis() as u64,
                    t_us: unix_us(),
                    x: target.x,
                    y: target.y,
                    speed_mps: vel.norm(),
                    mode,
                };
                self.waypoint.send_replace(Some(wp));
                let _ = self.events.send(FleetEvent::Waypoint {
                    trolley: self.number,
                    waypoint: wp,
                    pose,
                });
                self.live.send_modify(|l| {
                    l.pose = pose;
                    l.mode = mode;
                    l.stopped = stopped;
                    l.device = dev.connected;
                });
            }
            let arrived = goal.target.is_some_and(|(g, tol)| {
                goal_ok && !stopped && (Point2::new(pose.x, pose.y) - g).norm() <= tol
            });
            if arrived && reported != goal.seq {
                reported = goal.seq;
                let _ = self.ctl.send(Cmd::Arrived {
                    trolley: self.number,
                    seq: goal.seq,
                });
            }
            self.stats.record(
                now.saturating_duration_since(scheduled),
                Instant::now().saturating_duration_since(now),
            );
        }
    }

    /// Publishes the planner's route as the path ahead.
    fn publish_path(&self, planner: &Planner) {
        let points: Vec<[Real; 2]> = planner.route().iter().map(|p| [p.x, p.y]).collect();
        self.live
            .send_modify(|l| l.path = Arc::from(points.clone()));
        let _ = self.events.send(FleetEvent::Path {
            trolley: self.number,
            points,
        });
    }

    /// Raises `stuck` or ends it (`unstuck`), once per change.
    fn set_stuck(&self, raised: &mut bool, stuck: bool) {
        if *raised == stuck {
            return;
        }
        *raised = stuck;
        let kind = if stuck {
            tracing::info!(trolley.id = self.number, "no progress towards the goal");
            AlertKind::Stuck
        } else {
            AlertKind::Unstuck
        };
        let _ = self.events.send(FleetEvent::Alert {
            trolley: self.number,
            kind,
        });
    }

    /// Sets the planner's goal on `map`; publishes the new path. `None` when unreachable, else
    /// whether the way keeps out of the queue lanes (on `map.through`): a goal that may not
    /// lead through them does unless it has to (the trolley is inside a lane's gate, say).
    fn apply_goal(&self, planner: &mut Planner, map: &MapState, goal: &Goal) -> Option<bool> {
        let Some((to, tol)) = goal.target else {
            self.live.send_modify(|l| l.path = Arc::from(Vec::new()));
            return Some(false);
        };
        let gated = !goal.lanes && planner.set_goal(&map.through, to, tol).is_ok();
        let set = if gated {
            Ok(())
        } else {
            planner.set_goal(&map.world, to, tol)
        };
        match set {
            Ok(()) => {
                self.publish_path(planner);
                Some(gated)
            }
            Err(e) => {
                tracing::debug!(trolley.id = self.number, error = %e, "no route to the goal");
                None
            }
        }
    }
}

/// Plans, on a blocking thread, a route from `from` to `to` on the map's floor (`through` when
/// `gated`) with a trolley-sized disc at every point of `standing`; answers the floor and the
/// route, or `None` when there is no way round. Standing trolleys on the goal itself are left
/// out: the goal is reached when they go. A rebuild of the route graph costs milliseconds (a
/// second in a debug build), so only a trolley that is stuck asks for one.
fn plan_detour(
    map: &Arc<MapState>,
    gated: bool,
    cfg: &FleetConfig,
    from: Point2<Real>,
    to: Point2<Real>,
    standing: Vec<Point2<Real>>,
) -> oneshot::Receiver<DetourAnswer> {
    let (tx, rx) = oneshot::channel();
    let map = map.clone();
    let planner_cfg = cfg.planner.clone();
    tokio::task::spawn_blocking(move || {
        let floor = if gated { &map.through } else { &map.world };
        let r = floor.radius_m();
        let mut obstacles = floor.obstacles().to_vec();
        obstacles.extend(
            standing
                .iter()
                .filter(|p| (*p - to).norm() > 2.0 * r)
                .filter_map(|p| Obstacle::circle([p.x, p.y], r).ok()),
        );
        let world = StaticWorld::new(floor.min(), floor.max(), obstacles, r, &planner_cfg);
        let answer = world
            .route()
            .route(&world, from, to)
            .map(|route| (Arc::new(world), route));
        let _ = tx.send(answer);
    });
    rx
}

/// The runtime's own last check of a step `here → to`: it may not end touching a shelf, a wall,
/// a person or another trolley (where they are now), unless it leaves more room than staying.
/// The planner's safety layer may trade static room for room from a moving obstacle when it
/// evades; here the static map and contact always win.
fn guard(view: &WorldView<'_>, here: Point2<Real>, to: Point2<Real>) -> bool {
    let w = view.statics;
    let r = w.radius_m();
    let mid = here + (to - here) * 0.5;
    let stat = |p: Point2<Real>| w.clearance_near(p);
    let (now, then) = (stat(here), stat(to).min(stat(mid)));
    if then < 0.0 && then < now {
        return false;
    }
    view.moving.iter().all(|m| {
        let d_now = m.surface_at(here, m.now).distance - r;
        let d_then =
            (m.surface_at(to, m.now).distance - r).min(m.surface_at(mid, m.now).distance - r);
        d_then >= 0.0 || d_then >= d_now
    })
}

/// Now [µs since the Unix epoch, system clock] (0 if the clock is before 1970).
fn unix_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}
