//! What one trolley does each tick, decided without IO: [`Drive::tick`] takes what the tick
//! brings ([`Inputs`]: a new order, a new map, the device's state, a detour planned off the
//! tick) and the trolley's surroundings ([`Around`]: the other trolleys and the people), and
//! answers what to do ([`Effect`]s: a waypoint, events, alerts, a detour to plan, an arrival).
//! The task in `trolley.rs` only gathers the inputs and carries the effects out.
//!
//! # The rules, in the order a tick applies them
//! 1. A new map version or a new order re-plans the route (and resets the progress watch).
//! 2. A connected device's pose is the truth; a pose older than `pose_stale_ms` (wall clock)
//!    stops the trolley (`stop`, alert `stale_pose`) until poses come again (`resume`,
//!    `pose_recovered`).
//! 3. A goal no route reaches raises `unreachable` once per order and is retried every
//!    `reroute_every_ticks`.
//! 4. Progress watch: without `STUCK_PROGRESS_M` of progress towards the goal, the route is
//!    planned afresh after `STUCK_REPLAN_S` — round the trolleys standing within
//!    `DETOUR_RANGE_M` when there are any (a detour, planned off the tick and followed for
//!    `DETOUR_S`) — and `stuck` is raised after `STUCK_ALERT_S` (`unstuck` when it moves on).
//! 5. One planner step in the world as it is; a step that would touch a shelf, a person or a
//!    trolley is not taken (the board checks the trolleys again and takes the step in one
//!    critical section).
//! 6. The waypoint is published when the trolley moves or its mode changes, with the plan
//!    ahead of it for a device that takes plans (see [`PLAN_AHEAD_MS`]); the controller hears
//!    of an arrival once per order.
//!
//! All times are milliseconds since the fleet started (wall clock) or simulated seconds of
//! `FleetConfig::dt_s`, as named.

use std::sync::Arc;

use nalgebra::{Point2, Vector2};

use super::config::FleetConfig;
use super::events::{AlertKind, DriveMode, PlanPoint, Pose, TrolleyEvent, Waypoint};
use super::goal::Goal;
use super::world::{MapState, Move};
use crate::geometry::Real;
use crate::planner::world::StaticWorld;
use crate::planner::{FieldKind, MovingObstacle, Planner, Step, WaitReason, WorldView};

/// Progress towards the goal smaller than this does not count [m].
const STUCK_PROGRESS_M: Real = 0.5;
/// Without progress for this long the route is planned afresh [s, simulated].
const STUCK_REPLAN_S: Real = 15.0;
/// Without progress for this long the trolley raises `stuck` [s, simulated].
pub const STUCK_ALERT_S: Real = 30.0;
/// A stuck trolley plans round the trolleys standing this close to it [m].
pub const DETOUR_RANGE_M: Real = 10.0;
/// Slower than this a trolley counts as standing [m/s].
pub const STANDING_MPS: Real = 0.05;
/// The plan tolerates this much disagreement with a device's pose at least, whatever the
/// margins [m].
const MIN_TRACK_M: Real = 0.05;
/// A device off its plan is slowed to this fraction of the top speed [–].
const SLOWED_FRACTION: Real = 0.5;
/// A detour is followed on its own floor (the map plus the standing trolleys) this long; then
/// the map's floor again, where the trolleys that stood may have gone [s, simulated].
const DETOUR_S: Real = 20.0;

/// How far ahead the plan sent with a waypoint reaches [ms, wall clock]: a device rides
/// through a gap in messages this long on it, and tracks the curve ahead rather than the next
/// point only.
pub const PLAN_AHEAD_MS: u64 = 1_500;
/// Most points of one plan ahead (a very short tick gives a shorter plan, not a longer
/// message or a longer tick) [–].
pub const MAX_PLAN_POINTS: usize = 32;

/// A planned detour: its floor and its route; `None` when there is no way round.
pub type DetourAnswer = Option<(Arc<StaticWorld>, Vec<Point2<Real>>)>;

/// What the trolley's device last said, as the tick sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceState {
    /// Whether a device is connected.
    pub connected: bool,
    /// When it connected (a pose is due from then on) [ms since the fleet started].
    pub since_ms: u64,
    /// Its last pose.
    pub pose: Option<DevicePose>,
    /// Whether it takes the plan ahead with each waypoint (trolley-socket protocol 2).
    pub plans: bool,
}

/// A pose a device reported.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DevicePose {
    /// The pose.
    pub pose: Pose,
    /// When it came [ms since the fleet started].
    pub received_ms: u64,
    /// When the device measured it, on the server's clock, if the device stamped it and its
    /// clock is known [ms since the fleet started]; else it counts as measured when it came.
    pub measured_ms: Option<u64>,
}

/// How the device's pose and the plan agree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Agreement {
    /// Within the tracking tolerance: the plan goes on from where it has the trolley.
    OnPlan,
    /// Off by more than the margins allow: slowed, planned from where the device is, alert
    /// `off_plan` raised.
    Slowed,
    /// Off by twice that: stopped until it is back within the margins.
    Stopped,
}

/// The device's position as the server estimates it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Estimate {
    /// The last report taken in [ms since the fleet started].
    received_ms: u64,
    /// Where it was at `at_ms` [m], and its velocity [m/s].
    p: Point2<Real>,
    v: Vector2<Real>,
    at_ms: u64,
    /// Whether the device stamps its poses: only then is it known when they were measured,
    /// and only then are they moved on to now (an unstamped pose may be the plan's point the
    /// device was told to be at, or one a latency old: moving it on would guess).
    stamped: bool,
}

impl Estimate {
    /// Where the device is at `t_ms`, at most `MAX_EXTRAPOLATE_S` on [m].
    fn at(&self, t_ms: u64, sim_speed: Real) -> Point2<Real> {
        if !self.stamped {
            return self.p;
        }
        let s =
            (t_ms.saturating_sub(self.at_ms) as Real / 1_000.0 * sim_speed).min(MAX_EXTRAPOLATE_S);
        self.p + self.v * s
    }
}

/// Weight of a new pose against the estimate's prediction (α of an α-β filter; the velocity
/// is the device's own, from its odometry): damps the pose noise, follows within a few
/// reports.
const POSE_ALPHA: Real = 0.5;
/// A report is extrapolated at most this far [s, simulated]: beyond, the stale-pose rule acts.
const MAX_EXTRAPOLATE_S: Real = 1.0;

/// What a tick brings.
#[derive(Debug, Clone)]
pub struct Inputs {
    /// Now [ms since the fleet started, wall clock].
    pub now_ms: u64,
    /// A new map version, if one came.
    pub map: Option<Arc<MapState>>,
    /// A new order, if one came.
    pub goal: Option<Goal>,
    /// The device.
    pub device: DeviceState,
    /// A detour planned off the tick, for the order `seq`, if it is done.
    pub detour: Option<(u64, DetourAnswer)>,
}

/// The trolley's surroundings, asked during a tick (short synchronous sections only).
pub trait Around {
    /// Pushes the other trolleys and the people within `range_m` of `here` onto `out`,
    /// predicted one step of `dt_s` ahead.
    fn neighbours(
        &self,
        here: Point2<Real>,
        range_m: Real,
        dt_s: Real,
        out: &mut Vec<MovingObstacle>,
    );
    /// Takes `step` on the board if the other trolleys leave room for it (see
    /// `Board::try_move`); false when it is refused (the trolley stays).
    fn try_move(&self, step: Move) -> bool;
    /// Puts the trolley on the board as `step` has it, whatever the others' room (a trolley
    /// braking after a refused step: see `Board::place`).
    fn place(&self, step: Move);
    /// Where the other trolleys within `range_m` of `here` stand (slower than
    /// `STANDING_MPS`) [m].
    fn standing(&self, here: Point2<Real>, range_m: Real) -> Vec<Point2<Real>>;
}

/// What to do, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Send the trolley this event on its own feed.
    Feed(TrolleyEvent),
    /// Raise this alert on every dashboard.
    Alert(AlertKind),
    /// The path ahead changed: publish these points [m].
    Path(Vec<[Real; 2]>),
    /// Plan a detour for order `seq` from `from` to `to` round the trolleys standing at
    /// `standing` (on `through` when `gated`), off the tick; its answer comes back in
    /// [`Inputs::detour`].
    PlanDetour {
        /// The order it is for.
        seq: u64,
        /// Where the trolley is [m].
        from: Point2<Real>,
        /// Its goal [m].
        to: Point2<Real>,
        /// Whether the way keeps out of the queue lanes.
        gated: bool,
        /// Where the trolleys in the way stand [m].
        standing: Vec<Point2<Real>>,
    },
    /// The trolley stands (or is placed) here: set its board slot.
    Board {
        /// Position [m].
        pos: Point2<Real>,
        /// Velocity [m/s].
        vel: Vector2<Real>,
    },
    /// Publish this waypoint, with where the trolley is now and how it drives.
    Waypoint {
        /// The waypoint.
        waypoint: Waypoint,
        /// The plan ahead of it, for a device that takes plans.
        plan: Option<Arc<[PlanPoint]>>,
        /// Where it is.
        pose: Pose,
        /// Whether it is stopped for a stale pose.
        stopped: bool,
        /// Whether a device drives it.
        device: bool,
    },
    /// Tell the controller that order `seq` is reached.
    Arrived {
        /// The order.
        seq: u64,
    },
}

/// The progress watch of the current order.
#[derive(Debug, Clone, Copy)]
struct Progress {
    /// Closest to the goal so far [m].
    best_m: Real,
    /// Since the last progress, reset by a re-plan [s, simulated].
    stuck_s: Real,
    /// Since the last progress, across re-plans [s, simulated].
    still_s: Real,
    /// Whether `stuck` is raised.
    raised: bool,
}

impl Progress {
    fn fresh(raised: bool) -> Self {
        Self {
            best_m: Real::INFINITY,
            stuck_s: 0.0,
            still_s: 0.0,
            raised,
        }
    }
}

/// The floor of a detour and how long it is followed.
#[derive(Debug)]
struct Detour {
    world: Arc<StaticWorld>,
    left_s: Real,
}

/// One trolley's drive: its planner and every rule of the tick (see the module doc).
#[derive(Debug)]
pub struct Drive {
    number: u32,
    cfg: Arc<FleetConfig>,
    map: Arc<MapState>,
    planner: Planner,
    goal: Goal,
    /// Whether this order's way keeps out of the lanes (on `map.through`).
    gated: bool,
    /// Whether the route guide reached the goal.
    goal_ok: bool,
    /// Ticks until an unreachable goal is tried again.
    retry: u32,
    /// The last order whose arrival the controller heard of.
    reported: u64,
    /// Waypoint sequence number.
    seq: u64,
    last_mode: DriveMode,
    /// Stopped for a stale pose.
    stopped: bool,
    device_on: bool,
    progress: Progress,
    detour: Option<Detour>,
    /// The order a detour is being planned for.
    pending: Option<u64>,
    /// Heading of the last pose [rad].
    heading_rad: Real,
    /// The device's estimated position, while one is connected.
    estimate: Option<Estimate>,
    /// How its pose and the plan agree.
    agreement: Agreement,
    /// Other trolleys and people of this tick (a buffer kept between ticks).
    moving: Vec<MovingObstacle>,
    /// The same moved on through the plan ahead (a buffer kept between ticks).
    ahead: Vec<MovingObstacle>,
}

impl Drive {
    /// Trolley `number` standing at `start` on `map`, with no order.
    pub fn new(
        number: u32,
        cfg: Arc<FleetConfig>,
        map: Arc<MapState>,
        start: Point2<Real>,
    ) -> Self {
        let planner = new_planner(&cfg, &map, start);
        Self {
            number,
            cfg,
            map,
            planner,
            goal: Goal {
                seq: 0,
                target: None,
                place_at: None,
                lanes: false,
            },
            gated: false,
            goal_ok: true,
            retry: 0,
            reported: 0,
            seq: 0,
            last_mode: DriveMode::Idle,
            stopped: false,
            device_on: false,
            progress: Progress::fresh(false),
            detour: None,
            pending: None,
            heading_rad: 0.0,
            estimate: None,
            agreement: Agreement::OnPlan,
            moving: Vec::new(),
            ahead: Vec::new(),
        }
    }

    /// Where the planner has the trolley [m].
    pub fn position(&self) -> Point2<Real> {
        self.planner.pos()
    }

    /// The map version it plans on.
    pub fn map(&self) -> &Arc<MapState> {
        &self.map
    }

    /// One tick: `inputs` applied, one step in `around`, the effects in the order to carry
    /// them out.
    pub fn tick(&mut self, inputs: Inputs, around: &impl Around) -> Vec<Effect> {
        let mut out = Vec::new();
        let cfg = self.cfg.clone();
        let dt = cfg.dt_s();
        let replan = self.take_orders(&inputs);
        let dev = inputs.device;
        self.watch_device(&dev, inputs.now_ms, &mut out);
        if replan {
            self.progress = Progress::fresh(self.progress.raised);
            self.set_stuck(false, &mut out);
            self.detour = None;
            self.pending = None;
        }
        self.take_detour(inputs.detour, &mut out);
        if let Some(d) = self.detour.as_mut() {
            d.left_s -= dt;
            if d.left_s <= 0.0 {
                self.detour = None;
            }
        }
        if replan || (!self.goal_ok && self.retry == 0) {
            let was_ok = self.goal_ok || replan;
            let way = self.apply_goal(&mut out);
            (self.goal_ok, self.gated) = (way.is_some(), way == Some(true));
            if !self.goal_ok && was_ok {
                // Once per order, not once per retry.
                out.push(Effect::Alert(AlertKind::Unreachable));
            }
            self.retry = cfg.reroute_every_ticks.max(1);
        }
        self.retry = self.retry.saturating_sub(1);

        let here = self.planner.pos();
        let steps = !(self.stopped || self.goal.target.is_none() || !self.goal_ok);
        let (step, vel) = if !steps {
            (None, Vector2::zeros())
        } else {
            // A device is somewhere between its estimate and its plan: on the board at both.
            let trail = dev
                .connected
                .then(|| self.whereabouts(&dev, inputs.now_ms).0);
            self.step(here, trail, around, &mut out)
        };
        let mode = match step {
            _ if self.stopped => DriveMode::Stopped,
            None => DriveMode::Idle,
            Some(Step::Moved(_)) => DriveMode::Moving,
            Some(Step::Waiting(WaitReason::NoGoal)) => DriveMode::Idle,
            Some(Step::Waiting(_)) => DriveMode::Blocked,
            Some(Step::Arrived) => DriveMode::Arrived,
        };
        self.publish(mode, vel, &dev, inputs.now_ms, &mut out);
        if dev.connected && dev.plans {
            let rolls = steps && mode == DriveMode::Moving;
            for e in &mut out {
                if let Effect::Waypoint { plan, .. } = e {
                    *plan = Some(self.plan_ahead(inputs.now_ms, rolls));
                }
            }
        }
        out
    }

    /// The plan ahead of the waypoint just published: where the trolley will be at each of the
    /// next ticks up to [`PLAN_AHEAD_MS`], the waypoint first (`now_ms` + one tick). When it
    /// `rolls`, a copy of the planner takes the steps the next ticks would take, in the world
    /// as it is with the people and trolleys moved on at their velocities, and nothing is
    /// committed; a step that would touch something is not taken (as in [`Drive::tick`], where
    /// the board may refuse more). Else the trolley stands: every point is the waypoint.
    ///
    /// Cost: one planner step per point, microseconds each, and only for devices that take
    /// plans. Rejected: the route ahead at the top speed (what the dashboard's path shows); it
    /// knows nothing of the speed profile, of the people, or of the field's curve round a
    /// corner, so a device tracking it would be where the server does not expect it.
    fn plan_ahead(&mut self, now_ms: u64, rolls: bool) -> Arc<[PlanPoint]> {
        let tick_ms = self.cfg.tick_ms.max(1);
        let n = ((PLAN_AHEAD_MS / tick_ms) as usize).clamp(2, MAX_PLAN_POINTS);
        let dt = self.cfg.dt_s();
        let mut p = rolls.then(|| self.planner.clone());
        let mut ahead = std::mem::take(&mut self.ahead);
        ahead.clear();
        if rolls {
            ahead.extend(self.moving.iter().cloned());
        }
        let map = self.map.clone();
        let floor = if self.gated { &map.through } else { &map.world };
        let statics = self.detour.as_ref().map_or(floor, |d| &*d.world);
        let mut at = self.planner.pos();
        let mut plan = Vec::with_capacity(n);
        for k in 1..=n as u64 {
            if k > 1
                && let Some(p) = p.as_mut()
            {
                for m in &mut ahead {
                    let shift = m.velocity * dt;
                    m.now += shift;
                    m.next += shift;
                }
                let view = WorldView {
                    statics,
                    moving: &ahead,
                };
                match p.step(&view, dt) {
                    Step::Moved(to) if guard(&view, at, to) => at = to,
                    Step::Moved(_) => p.set_pose(at),
                    _ => {}
                }
            }
            plan.push(PlanPoint {
                t_ms: now_ms + k * tick_ms,
                x: at.x,
                y: at.y,
            });
        }
        self.ahead = ahead;
        Arc::from(plan)
    }

    /// Takes a new map version and a new order; true when the route must be planned again.
    fn take_orders(&mut self, inputs: &Inputs) -> bool {
        let mut replan = false;
        if let Some(map) = &inputs.map {
            self.map = map.clone();
            self.planner.set_profile(map.profile);
            replan = self.goal.target.is_some();
        }
        if let Some(goal) = inputs.goal {
            self.goal = goal;
            if let Some(p) = goal.place_at {
                self.planner.set_pose(p);
            }
            replan = true;
            if goal.target.is_none() {
                self.planner = new_planner(&self.cfg, &self.map, self.planner.pos());
            }
        }
        replan
    }

    /// The device, if any: its pose is the truth, and a stale one stops the trolley.
    fn watch_device(&mut self, dev: &DeviceState, now_ms: u64, out: &mut Vec<Effect>) {
        if dev.connected != self.device_on {
            self.device_on = dev.connected;
            if !self.device_on && self.stopped {
                // The server moves the trolley again: its device's stale pose stops nothing,
                // and the alert that said so ends.
                self.stopped = false;
                out.push(Effect::Feed(TrolleyEvent::Resume));
                out.push(Effect::Alert(AlertKind::PoseRecovered));
            }
        }
        if !dev.connected {
            self.estimate = None;
            if self.agreement != Agreement::OnPlan {
                // Likewise: with no device, the trolley is where its plan has it.
                self.agreement = Agreement::OnPlan;
                self.planner.set_speed_cap(None);
                out.push(Effect::Alert(AlertKind::OnPlan));
            }
            return;
        }
        let last = dev.pose.map_or(dev.since_ms, |p| p.received_ms);
        let is_stale = now_ms.saturating_sub(last) > self.cfg.pose_stale_ms;
        if is_stale != self.stopped {
            self.stopped = is_stale;
            let (ev, kind) = if self.stopped {
                (TrolleyEvent::Stop, AlertKind::StalePose)
            } else {
                (TrolleyEvent::Resume, AlertKind::PoseRecovered)
            };
            out.push(Effect::Feed(ev));
            out.push(Effect::Alert(kind));
        }
        if let Some(report) = dev.pose {
            self.track(&report, now_ms, out);
        }
    }

    /// Takes the device's pose in: estimates where the trolley is now (the report filtered
    /// and moved on at its velocity for the time since it was measured), compares that with
    /// where the plan has it, and acts on the difference (see [`Agreement`]).
    ///
    /// The plan goes on from where it has the trolley while the two agree: re-planning from
    /// every noisy, late pose would make a drivable plan jerk, and a trolley told at every tick
    /// that it stands would crawl.
    fn track(&mut self, report: &DevicePose, now_ms: u64, out: &mut Vec<Effect>) {
        let sim = self.cfg.sim_speed as Real;
        let p = report.pose;
        let z = Point2::new(p.x, p.y);
        let v = Vector2::new(p.heading_rad.cos(), p.heading_rad.sin()) * p.speed_mps;
        let fresh = Estimate {
            received_ms: report.received_ms,
            p: z,
            v,
            at_ms: report.measured_ms.unwrap_or(report.received_ms),
            stamped: report.measured_ms.is_some(),
        };
        let est = match self.estimate {
            None => {
                // A device's first pose (after it connects) places the trolley: it is where
                // its device says, whatever the plan had.
                self.estimate = Some(fresh);
                self.planner.set_state(fresh.at(now_ms, sim), v);
                return;
            }
            Some(e) if e.received_ms == report.received_ms => e,
            Some(e) => {
                let predicted = e.at(fresh.at_ms, sim);
                Estimate {
                    p: predicted + (z - predicted) * POSE_ALPHA,
                    ..fresh
                }
            }
        };
        self.estimate = Some(est);
        let now = est.at(now_ms, sim);
        let profile = *self.planner.profile();
        // An unstamped pose's time is unknown: it may be as far off along the way as the
        // trolley goes in a tick and the latency.
        let timing_m = if est.stamped {
            0.0
        } else {
            est.v.norm() * (self.cfg.dt_s() + profile.reaction_s * sim)
        };
        let allowed = profile.static_margin_m + profile.uncertainty_m() + timing_m;
        let track = (0.5 * allowed).max(MIN_TRACK_M + timing_m);
        let off = (now - self.planner.pos()).norm();
        let agreement = if off > 2.0 * allowed {
            Agreement::Stopped
        } else if off > allowed || (self.agreement != Agreement::OnPlan && off > track) {
            Agreement::Slowed
        } else {
            Agreement::OnPlan
        };
        if off > track {
            // Plan from where the device is.
            let v = if agreement == Agreement::Stopped {
                Vector2::zeros()
            } else {
                est.v
            };
            self.planner.set_state(now, v);
        }
        if agreement != self.agreement {
            match (self.agreement, agreement) {
                (Agreement::OnPlan, _) => out.push(Effect::Alert(AlertKind::OffPlan)),
                (_, Agreement::OnPlan) => out.push(Effect::Alert(AlertKind::OnPlan)),
                _ => {}
            }
            match agreement {
                Agreement::Stopped => out.push(Effect::Feed(TrolleyEvent::Stop)),
                _ if self.agreement == Agreement::Stopped => {
                    out.push(Effect::Feed(TrolleyEvent::Resume));
                }
                _ => {}
            }
            tracing::info!(
                trolley.id = self.number,
                off_m = off,
                "device {agreement:?}"
            );
            self.agreement = agreement;
        }
        self.planner.set_speed_cap(match agreement {
            Agreement::OnPlan => None,
            Agreement::Slowed => Some(SLOWED_FRACTION * profile.max_speed_mps),
            Agreement::Stopped => Some(0.0),
        });
    }

    /// Where the trolley is now: the device's estimate while one drives it, else the plan's.
    fn whereabouts(&self, dev: &DeviceState, now_ms: u64) -> (Point2<Real>, Vector2<Real>) {
        match self.estimate.filter(|_| dev.connected) {
            Some(e) => (e.at(now_ms, self.cfg.sim_speed as Real), e.v),
            None => (self.planner.pos(), self.planner.velocity()),
        }
    }

    /// Follows a detour planned off the tick if it is still for this order.
    fn take_detour(&mut self, answer: Option<(u64, DetourAnswer)>, out: &mut Vec<Effect>) {
        let Some((for_seq, answer)) = answer else {
            return;
        };
        if self.pending != Some(for_seq) {
            return;
        }
        self.pending = None;
        if for_seq == self.goal.seq
            && let (Some((world, route)), Some((g, tol))) = (answer, self.goal.target)
        {
            self.planner.follow(g, tol, route);
            out.push(Effect::Path(self.path()));
            self.detour = Some(Detour {
                world,
                left_s: DETOUR_S,
            });
        }
    }

    /// One planner step towards the goal in the world as it is.
    fn step(
        &mut self,
        here: Point2<Real>,
        trail: Option<Point2<Real>>,
        around: &impl Around,
        out: &mut Vec<Effect>,
    ) -> (Option<Step>, Vector2<Real>) {
        let cfg = self.cfg.clone();
        let dt = cfg.dt_s();
        let mut moving = std::mem::take(&mut self.moving);
        moving.clear();
        around.neighbours(here, cfg.neighbour_range_m, dt, &mut moving);
        self.watch_progress(here, dt, around, out);
        let map = self.map.clone();
        let floor = if self.gated { &map.through } else { &map.world };
        let view = WorldView {
            statics: self.detour.as_ref().map_or(floor, |d| &*d.world),
            moving: &moving,
        };
        let v0 = self.planner.velocity();
        let squeezes = self.planner.squeezes();
        let mut s = self.planner.step(&view, dt);
        if self.planner.squeezes() > squeezes {
            tracing::debug!(
                trolley.id = self.number,
                x = here.x,
                y = here.y,
                "no step keeps every margin: the least bad taken"
            );
        }
        if let Step::Moved(to) = s {
            let step = Move {
                from: trail.unwrap_or(here),
                to,
                vel: self.planner.velocity(),
                device: trail.is_some(),
            };
            // The step would touch a shelf, a person or a trolley: stay instead. The
            // trolleys are checked again, and the step taken, in one go on the board.
            if !guard(&view, here, to) || !around.try_move(step) {
                s = self.refused(here, v0, dt, step, around);
            }
        }
        let vel = match s {
            Step::Moved(_) => self.planner.velocity(),
            _ => Vector2::zeros(),
        };
        self.moving = moving;
        (Some(s), vel)
    }

    /// A refused step: the trolley brakes hardest, straight on from `here` at `v0` [m/s].
    /// An ideal trolley stands at once (`Waiting`); one with mass cannot, so the plan and the
    /// board carry where its braking takes it this tick ([`MotionProfile::braked`]), and the
    /// others keep clear of where it really is rather than of where it was told to stand.
    /// Taken whatever the others' room: it is what the trolley does anyway.
    fn refused(
        &mut self,
        here: Point2<Real>,
        v0: Vector2<Real>,
        dt: Real,
        step: Move,
        around: &impl Around,
    ) -> Step {
        let v = self.planner.profile().braked(v0, dt);
        if v == Vector2::zeros() {
            self.planner.set_pose(here);
            around.place(Move {
                to: step.from,
                vel: Vector2::zeros(),
                device: false,
                ..step
            });
            return Step::Waiting(WaitReason::Blocked);
        }
        let to = here + v * dt;
        self.planner.set_state(to, v);
        around.place(Move { to, vel: v, ..step });
        Step::Moved(to)
    }

    /// No progress for a while (an oscillation, a jam): plan the route afresh, round the
    /// trolleys standing in the way when there are any; raise `stuck` after longer.
    fn watch_progress(
        &mut self,
        here: Point2<Real>,
        dt: Real,
        around: &impl Around,
        out: &mut Vec<Effect>,
    ) {
        let Some((g, _)) = self.goal.target else {
            return;
        };
        let d = (g - here).norm();
        let progressed = d < self.progress.best_m - STUCK_PROGRESS_M;
        if progressed || self.planner.arrived() {
            if progressed {
                self.progress.best_m = d;
                self.progress.stuck_s = 0.0;
            }
            self.progress.still_s = 0.0;
            self.set_stuck(false, out);
            return;
        }
        self.progress.stuck_s += dt;
        self.progress.still_s += dt;
        if self.progress.still_s > STUCK_ALERT_S {
            self.set_stuck(true, out);
        }
        if self.progress.stuck_s > STUCK_REPLAN_S && self.pending.is_none() {
            self.progress.stuck_s = 0.0;
            self.progress.best_m = d;
            // The route guide sees the map only: a way it keeps choosing may be blocked by
            // trolleys standing in it. Plan round those, off the tick.
            let standing = around.standing(here, DETOUR_RANGE_M);
            if standing.is_empty() {
                let way = self.apply_goal(out);
                (self.goal_ok, self.gated) = (way.is_some(), way == Some(true));
            } else {
                self.pending = Some(self.goal.seq);
                out.push(Effect::PlanDetour {
                    seq: self.goal.seq,
                    from: here,
                    to: g,
                    gated: self.gated,
                    standing,
                });
            }
        }
    }

    /// Publishes the step: the board slot of a trolley that stands, the waypoint when it moves
    /// or its mode changes, and the arrival once per order.
    fn publish(
        &mut self,
        mode: DriveMode,
        vel: Vector2<Real>,
        dev: &DeviceState,
        now_ms: u64,
        out: &mut Vec<Effect>,
    ) {
        let target = self.planner.pos();
        // Where the trolley is: where its device is estimated to be, or (simulated) where the
        // step took it.
        let pose = match dev.pose.filter(|_| dev.connected) {
            Some(report) => {
                let (p, _) = self.whereabouts(dev, now_ms);
                Pose {
                    x: p.x,
                    y: p.y,
                    ..report.pose
                }
            }
            None => {
                let speed = vel.norm();
                if speed > 1e-6 {
                    self.heading_rad = vel.y.atan2(vel.x);
                }
                Pose {
                    x: target.x,
                    y: target.y,
                    heading_rad: self.heading_rad,
                    speed_mps: speed,
                }
            }
        };
        // A device moving to its waypoint is on the board at the waypoint, as a simulated
        // trolley is at its step at once, and at its reported pose (its trail) until it
        // arrives: `Board::try_move` put a step taken there. Here the trolleys that stand.
        if mode != DriveMode::Moving {
            let (board_pos, board_vel) = if !dev.connected {
                (Point2::new(pose.x, pose.y), vel)
            } else {
                let h = pose.heading_rad;
                let v = if self.stopped { 0.0 } else { pose.speed_mps };
                (
                    Point2::new(pose.x, pose.y),
                    Vector2::new(h.cos(), h.sin()) * v,
                )
            };
            out.push(Effect::Board {
                pos: board_pos,
                vel: board_vel,
            });
        }
        let changed = mode != self.last_mode || matches!(mode, DriveMode::Moving);
        self.last_mode = mode;
        if changed {
            self.seq += 1;
            out.push(Effect::Waypoint {
                plan: None,
                waypoint: Waypoint {
                    seq: self.seq,
                    t_ms: now_ms,
                    t_us: 0,
                    x: target.x,
                    y: target.y,
                    speed_mps: vel.norm(),
                    mode,
                },
                pose,
                stopped: self.stopped,
                device: dev.connected,
            });
        }
        let arrived = self.goal.target.is_some_and(|(g, tol)| {
            self.goal_ok && !self.stopped && (Point2::new(pose.x, pose.y) - g).norm() <= tol
        });
        if arrived && self.reported != self.goal.seq {
            self.reported = self.goal.seq;
            out.push(Effect::Arrived { seq: self.goal.seq });
        }
    }

    /// The planner's route as the path ahead.
    fn path(&self) -> Vec<[Real; 2]> {
        self.planner.route().iter().map(|p| [p.x, p.y]).collect()
    }

    /// Raises `stuck` or ends it (`unstuck`), once per change.
    fn set_stuck(&mut self, stuck: bool, out: &mut Vec<Effect>) {
        if self.progress.raised == stuck {
            return;
        }
        self.progress.raised = stuck;
        let kind = if stuck {
            tracing::info!(trolley.id = self.number, "no progress towards the goal");
            AlertKind::Stuck
        } else {
            AlertKind::Unstuck
        };
        out.push(Effect::Alert(kind));
    }

    /// Sets the planner's goal on the map; publishes the new path. `None` when unreachable,
    /// else whether the way keeps out of the queue lanes (on `map.through`): a goal that may
    /// not lead through them does unless it has to (the trolley is inside a lane's gate, say).
    fn apply_goal(&mut self, out: &mut Vec<Effect>) -> Option<bool> {
        let Some((to, tol)) = self.goal.target else {
            out.push(Effect::Path(Vec::new()));
            return Some(false);
        };
        let map = self.map.clone();
        let gated = !self.goal.lanes && self.planner.set_goal(&map.through, to, tol).is_ok();
        let set = if gated {
            Ok(())
        } else {
            self.planner.set_goal(&map.world, to, tol)
        };
        match set {
            Ok(()) => {
                out.push(Effect::Path(self.path()));
                Some(gated)
            }
            Err(e) => {
                tracing::debug!(trolley.id = self.number, error = %e, "no route to the goal");
                None
            }
        }
    }
}

/// A planner for the fleet's trolleys on `map`, at rest at `at`.
fn new_planner(cfg: &FleetConfig, map: &MapState, at: Point2<Real>) -> Planner {
    Planner::new(cfg.planner.clone(), FieldKind::Improved, at, map.profile)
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

#[cfg(test)]
mod tests {
    use std::cell::RefCell;

    use super::*;
    use crate::geometry::demo_store;

    /// Surroundings without anybody: every step is taken, unless `refuse`; `standing` is
    /// where standing trolleys are said to be.
    #[derive(Default)]
    struct Empty {
        refuse: bool,
        standing: Vec<Point2<Real>>,
        moves: RefCell<u32>,
    }

    impl Around for Empty {
        fn neighbours(&self, _: Point2<Real>, _: Real, _: Real, _: &mut Vec<MovingObstacle>) {}
        fn try_move(&self, _: Move) -> bool {
            *self.moves.borrow_mut() += 1;
            !self.refuse
        }
        fn standing(&self, _: Point2<Real>, _: Real) -> Vec<Point2<Real>> {
            self.standing.clone()
        }
        fn place(&self, _: Move) {}
    }

    fn drive() -> (Drive, Arc<MapState>) {
        let cfg = Arc::new(FleetConfig::default());
        let map = Arc::new(MapState::prepare(demo_store(), 1, &cfg).unwrap());
        let start = map.bay[0];
        (Drive::new(7, cfg, map.clone(), start), map)
    }

    fn inputs(now_ms: u64) -> Inputs {
        Inputs {
            now_ms,
            map: None,
            goal: None,
            device: DeviceState {
                connected: false,
                since_ms: 0,
                pose: None,
                plans: false,
            },
            detour: None,
        }
    }

    fn order(seq: u64, to: Point2<Real>) -> Goal {
        Goal {
            seq,
            target: Some((to, 0.3)),
            place_at: None,
            lanes: true,
        }
    }

    #[test]
    fn an_order_is_driven_to_and_its_arrival_told_once() {
        let (mut d, map) = drive();
        let to = map.aisles[0];
        let around = Empty::default();
        let mut i = inputs(0);
        i.goal = Some(order(1, to));
        let mut effects = d.tick(i, &around);
        assert!(
            matches!(effects[0], Effect::Path(ref p) if !p.is_empty()),
            "{effects:?}"
        );
        let (mut arrivals, mut last_seq) = (0, 0);
        for k in 1..3_000 {
            for e in effects.drain(..) {
                match e {
                    Effect::Arrived { seq } => {
                        assert_eq!(seq, 1);
                        arrivals += 1;
                    }
                    Effect::Waypoint { waypoint, .. } => {
                        assert_eq!(waypoint.seq, last_seq + 1, "waypoints in order");
                        last_seq = waypoint.seq;
                    }
                    _ => {}
                }
            }
            effects = d.tick(inputs(k * 100), &around);
        }
        assert_eq!(arrivals, 1);
        assert!((d.position() - to).norm() <= 0.3);
    }

    #[test]
    fn a_stale_device_stops_the_trolley_until_its_poses_come_again() {
        let (mut d, map) = drive();
        let around = Empty::default();
        let mut i = inputs(0);
        i.goal = Some(order(1, map.aisles[0]));
        d.tick(i, &around);
        let pose = |t| {
            let p = map.bay[0];
            Some(DevicePose {
                pose: Pose {
                    x: p.x,
                    y: p.y,
                    ..Pose::default()
                },
                received_ms: t,
                measured_ms: None,
            })
        };
        let device = |_now: u64, pose| DeviceState {
            connected: true,
            since_ms: 0,
            pose,
            plans: false,
        };
        let mut i = inputs(1_000);
        i.device = device(1_000, pose(900));
        assert!(
            !d.tick(i, &around)
                .contains(&Effect::Feed(TrolleyEvent::Stop))
        );
        // 2 s (`pose_stale_ms`) and more without a pose: stop, once.
        let mut i = inputs(3_000);
        i.device = device(3_000, pose(900));
        let e = d.tick(i, &around);
        assert!(e.contains(&Effect::Feed(TrolleyEvent::Stop)));
        assert!(e.contains(&Effect::Alert(AlertKind::StalePose)));
        let mut i = inputs(3_100);
        i.device = device(3_100, pose(900));
        let e = d.tick(i, &around);
        assert!(!e.contains(&Effect::Feed(TrolleyEvent::Stop)), "once");
        assert!(
            e.iter()
                .any(|e| matches!(e, Effect::Waypoint { stopped: true, .. })
                    || matches!(e, Effect::Board { .. }))
        );
        // A fresh pose: resume.
        let mut i = inputs(3_200);
        i.device = device(3_200, pose(3_150));
        let e = d.tick(i, &around);
        assert!(e.contains(&Effect::Feed(TrolleyEvent::Resume)));
        assert!(e.contains(&Effect::Alert(AlertKind::PoseRecovered)));
        // Stale again, then the device goes away: the server drives on, and the alert ends.
        let mut i = inputs(6_000);
        i.device = device(6_000, pose(3_150));
        assert!(
            d.tick(i, &around)
                .contains(&Effect::Alert(AlertKind::StalePose))
        );
        let mut i = inputs(6_100);
        i.device = DeviceState {
            connected: false,
            since_ms: 0,
            pose: None,
            plans: false,
        };
        let e = d.tick(i, &around);
        assert!(e.contains(&Effect::Feed(TrolleyEvent::Resume)));
        assert!(
            e.contains(&Effect::Alert(AlertKind::PoseRecovered)),
            "{e:?}"
        );
    }

    #[test]
    fn a_device_off_its_plan_that_goes_away_ends_the_alert() {
        let (mut d, map) = drive();
        let around = Empty::default();
        let mut i = inputs(0);
        i.goal = Some(order(1, map.aisles[0]));
        d.tick(i, &around);
        let p = map.bay[0];
        // Connected, reporting the trolley `dx` east of the bay at `t` ms; or gone.
        let at = |dx: Real, t: u64| DeviceState {
            connected: true,
            since_ms: 0,
            pose: Some(DevicePose {
                pose: Pose {
                    x: p.x + dx,
                    y: p.y,
                    ..Pose::default()
                },
                received_ms: t,
                measured_ms: None,
            }),
            plans: false,
        };
        let gone = DeviceState {
            connected: false,
            since_ms: 0,
            pose: None,
            plans: false,
        };
        let mut i = inputs(100);
        i.device = at(1.5, 90);
        d.tick(i, &around); // the first pose places the trolley
        // Then the device says it stands 3 m from there: off its plan.
        let mut i = inputs(200);
        i.device = at(-1.5, 190);
        let e = d.tick(i, &around);
        assert!(e.contains(&Effect::Alert(AlertKind::OffPlan)), "{e:?}");
        let mut i = inputs(300);
        i.device = gone;
        let e = d.tick(i, &around);
        assert!(e.contains(&Effect::Alert(AlertKind::OnPlan)), "{e:?}");
    }

    #[test]
    fn an_unreachable_goal_is_raised_once_and_retried() {
        let (mut d, _) = drive();
        let around = Empty::default();
        let mut i = inputs(0);
        // Inside a gondola of the demo store: no route reaches it.
        i.goal = Some(order(1, Point2::new(-5.0, -5.0)));
        let mut raised = d
            .tick(i, &around)
            .iter()
            .filter(|e| **e == Effect::Alert(AlertKind::Unreachable))
            .count();
        for k in 1..100 {
            raised += d
                .tick(inputs(k * 100), &around)
                .iter()
                .filter(|e| **e == Effect::Alert(AlertKind::Unreachable))
                .count();
        }
        assert_eq!(raised, 1);
        assert_eq!(
            *around.moves.borrow(),
            0,
            "no step towards an unreachable goal"
        );
    }

    #[test]
    fn a_refused_trolley_with_mass_brakes_on_instead_of_standing_at_once() {
        let (mut d, map) = drive();
        let profile = *d.planner.profile();
        assert!(profile.is_physical(), "the demo store's trolleys have mass");
        let around = Empty {
            refuse: true,
            ..Empty::default()
        };
        let mut i = inputs(0);
        i.goal = Some(order(1, map.aisles[0]));
        d.tick(i, &around);
        let dt = FleetConfig::default().dt_s();
        let start = d.planner.pos();
        d.planner.set_state(start, Vector2::new(1.0, 0.0));
        d.tick(inputs(100), &around);
        // One tick of hardest braking, straight on: slower by a·dt, further by v·dt.
        let v1 = d.planner.velocity();
        let slower = 1.0 - profile.brake_mps2 * dt;
        assert!((v1 - Vector2::new(slower, 0.0)).norm() < 1e-4, "{v1:?}");
        assert!(((d.planner.pos() - start) - v1 * dt).norm() < 1e-4);
        // On until it stands, never further than its stopping distance; then it stays.
        for k in 2..40 {
            d.tick(inputs(k * 100), &around);
        }
        assert_eq!(d.planner.velocity(), Vector2::zeros());
        let went = (d.planner.pos() - start).norm();
        assert!(
            went > 0.0 && went <= profile.stop_distance_m(1.0) + 1e-3,
            "{went} m"
        );
        let stood = d.planner.pos();
        d.tick(inputs(4_000), &around);
        assert_eq!(d.planner.pos(), stood);
    }

    #[test]
    fn a_blocked_trolley_asks_for_a_detour_then_raises_stuck() {
        let (mut d, map) = drive();
        let around = Empty {
            refuse: true,
            standing: vec![map.aisles[1]],
            moves: RefCell::default(),
        };
        let mut i = inputs(0);
        i.goal = Some(order(1, map.aisles[0]));
        d.tick(i, &around);
        let dt = FleetConfig::default().dt_s();
        let (mut detour_at, mut stuck_at) = (None, None);
        for k in 1..((STUCK_ALERT_S / dt) as u64 + 20) {
            for e in d.tick(inputs(k * 100), &around) {
                match e {
                    Effect::PlanDetour { seq, standing, .. } => {
                        assert_eq!((seq, standing.len()), (1, 1));
                        detour_at.get_or_insert(k as Real * dt);
                    }
                    Effect::Alert(AlertKind::Stuck) => {
                        stuck_at.get_or_insert(k as Real * dt);
                    }
                    _ => {}
                }
            }
        }
        let detour_at = detour_at.expect("a detour asked for");
        // (Times summed tick by tick in f32: within a tick of the limit.)
        assert!((detour_at - STUCK_REPLAN_S).abs() <= dt, "{detour_at}");
        let stuck_at = stuck_at.expect("stuck raised");
        assert!((stuck_at - STUCK_ALERT_S).abs() <= dt, "{stuck_at}");
        // A detour that finds no way round: the trolley stays on its order, and a new order
        // ends `stuck`.
        let mut i = inputs(100_000);
        i.detour = Some((1, None));
        d.tick(i, &around);
        let mut i = inputs(100_100);
        i.goal = Some(order(2, map.aisles[2]));
        assert!(
            d.tick(i, &around)
                .contains(&Effect::Alert(AlertKind::Unstuck))
        );
    }

    /// A connected device's state with `pose` (and plans if `plans`).
    fn connected(pose: Option<DevicePose>, plans: bool) -> DeviceState {
        DeviceState {
            connected: true,
            since_ms: 0,
            pose,
            plans,
        }
    }

    #[test]
    fn a_stamped_late_pose_is_moved_on_to_now_and_an_unstamped_one_is_not() {
        let cfg = FleetConfig::default();
        let pose_at = |p: Point2<Real>, measured_ms| DevicePose {
            // East at 1 m/s.
            pose: Pose {
                x: p.x,
                y: p.y,
                heading_rad: 0.0,
                speed_mps: 1.0,
            },
            received_ms: 950,
            measured_ms,
        };
        let board_x = |effects: &[Effect]| {
            effects
                .iter()
                .find_map(|e| match e {
                    Effect::Board { pos, .. } => Some(pos.x),
                    _ => None,
                })
                .expect("a standing trolley is put on the board")
        };
        for stamped in [true, false] {
            let (mut d, map) = drive();
            let around = Empty::default();
            let p0 = map.bay[0];
            // Measured at 700 ms, here at 950, the tick at 1000: 0.3 s late.
            let report = pose_at(p0, stamped.then_some(700));
            let mut i = inputs(1_000);
            i.device = connected(Some(report), false);
            let e = d.tick(i, &around);
            let late = if stamped { 0.3 } else { 0.0 };
            assert!(
                (board_x(&e) - (p0.x + late)).abs() < 1e-4,
                "{stamped}: {e:?}"
            );
            assert!((d.position().x - (p0.x + late)).abs() < 1e-4, "{stamped}");
            // No newer pose: 0.5 s on at 1.2 s; at most a second on (the stale rule's turn).
            for (now, on) in [(1_200, 0.5), (1_900, 1.0)] {
                let mut i = inputs(now);
                i.device = connected(Some(report), false);
                let e = d.tick(i, &around);
                let on = if stamped { on } else { 0.0 };
                assert!(
                    (board_x(&e) - (p0.x + on)).abs() < 1e-4,
                    "{stamped} {now}: {e:?}"
                );
            }
            assert_eq!(cfg.sim_speed, 1.0, "the offsets above are at sim speed 1");
        }
    }

    #[test]
    fn a_device_that_takes_plans_gets_the_next_ticks_ahead() {
        let cfg = FleetConfig::default();
        let tick = cfg.tick_ms;
        let points = (PLAN_AHEAD_MS / tick) as usize;
        let (mut d, map) = drive();
        let around = Empty::default();
        // Its device reports, stamped, exactly what the plan had: the plan goes on undisturbed.
        let report = |d: &Drive, now: u64| {
            let (p, v) = (d.planner.pos(), d.planner.velocity());
            DevicePose {
                pose: Pose {
                    x: p.x,
                    y: p.y,
                    heading_rad: v.y.atan2(v.x),
                    speed_mps: v.norm(),
                },
                received_ms: now,
                measured_ms: Some(now),
            }
        };
        let mut i = inputs(0);
        i.goal = Some(order(1, map.aisles[0]));
        i.device = connected(Some(report(&d, 0)), true);
        d.tick(i, &around);
        let (mut previous, mut moving, mut arrived): (Option<Arc<[PlanPoint]>>, u32, bool) =
            (None, 0, false);
        for k in 1..3_000u64 {
            let now = k * tick;
            let mut i = inputs(now);
            i.device = connected(Some(report(&d, now)), true);
            for e in d.tick(i, &around) {
                let Effect::Waypoint { waypoint, plan, .. } = e else {
                    continue;
                };
                let plan = plan.expect("a device that takes plans gets one with each waypoint");
                assert_eq!(plan.len(), points);
                // The waypoint first, one tick after it was planned; then one point a tick.
                assert_eq!(
                    (plan[0].t_ms, plan[0].x, plan[0].y),
                    (now + tick, waypoint.x, waypoint.y)
                );
                for w in plan.windows(2) {
                    assert_eq!(w[1].t_ms, w[0].t_ms + tick);
                    let step = ((w[1].x - w[0].x).powi(2) + (w[1].y - w[0].y).powi(2)).sqrt();
                    let most = map.profile.max_speed_mps * cfg.dt_s();
                    assert!(step <= most * 1.001, "{step} m in a tick: {plan:?}");
                }
                assert!(plan[points - 1].t_ms - plan[0].t_ms >= 1_000);
                match waypoint.mode {
                    DriveMode::Moving => {
                        moving += 1;
                        // What the last plan said this tick would do is what it did.
                        if let Some(prev) = &previous {
                            let (dx, dy) = (prev[1].x - waypoint.x, prev[1].y - waypoint.y);
                            assert!(dx.hypot(dy) < 1e-4, "{k}: {prev:?} vs {waypoint:?}");
                            assert_eq!(prev[1].t_ms, now + tick);
                        }
                    }
                    DriveMode::Arrived => {
                        // It stands: every point is the waypoint.
                        assert!(plan.iter().all(|q| (q.x, q.y) == (waypoint.x, waypoint.y)));
                        arrived = true;
                    }
                    // Waiting (the hold rule, say): no claim about the step it did not take.
                    _ => {}
                }
                previous = (waypoint.mode == DriveMode::Moving).then_some(plan);
            }
            if arrived {
                break;
            }
        }
        assert!(
            arrived && moving > 20,
            "{moving} moving waypoints, arrived {arrived}"
        );
        // Mid-way the plan runs ahead of the waypoint (it is not the point repeated).
        let (mut d, map) = drive();
        let mut i = inputs(0);
        i.goal = Some(order(1, map.aisles[0]));
        d.tick(i, &around);
        for k in 1..20u64 {
            let mut i = inputs(k * tick);
            i.device = connected(Some(report(&d, k * tick)), k > 10);
            for e in d.tick(i, &around) {
                if let Effect::Waypoint { plan, .. } = e {
                    assert_eq!(plan.is_some(), k > 10, "plans only when taken");
                    if let Some(plan) = plan {
                        let (a, b) = (plan[0], plan[points - 1]);
                        assert!((b.x - a.x).hypot(b.y - a.y) > 0.5, "{plan:?}");
                    }
                }
            }
        }
    }
}
