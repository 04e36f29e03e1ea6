//! One planner step: the per-trolley state the live store keeps between ticks, the route
//! guide's waypoint following, the regular-hexagon-guided (RHG) local-minimum escape, and the
//! safety layer that never commands a step into a predicted collision.
//!
//! `Planner::step` is pure and allocation-free on the common path (microseconds): the store
//! calls it once per tick per trolley with the world as it is now.

use nalgebra::{Point2, Rotation2, Vector2};

use super::config::PlannerConfig;
use super::error::PlanError;
use super::field::{FieldKind, evaluate};
use super::give_way::{Look, find_refuge, refuge_holds, threatened};
use super::motion::{AT_REST_MPS, MotionProfile};
use super::scenario::ObstacleKind;
use super::world::{MovingObstacle, StaticWorld, WorldView};
use crate::geometry::Real;

/// Static clearance is checked at least this often along a step [m] (at its end and middle
/// anyway): thinner than any shelf or barrier a step could otherwise jump.
const SAFETY_SAMPLE_M: Real = 0.1;
/// At most this many samples per step (a step longer than 10 m is a configuration error).
const MAX_SAFETY_SAMPLES: usize = 100;

/// A waypoint this close counts as reached [m].
const WAYPOINT_HIT_M: Real = 1e-3;

/// A physical trolley's stop is checked against the moving obstacles in this many pieces of
/// the braking horizon (exactly, piece by piece, for discs).
const HORIZON_SAMPLES: usize = 4;

/// What a physical trolley driving closer to a moving obstacle keeps beyond the margin, for
/// the tick-to-tick jitter of the obstacle's pose (see `Planner::slack`) [m].
const APPROACH_SLACK_M: Real = 0.03;

/// Rounding a step out of a squeeze may eat into a margin without counting as deeper in [m].
const NO_WORSE_SLACK_M: Real = 1e-3;

/// Of two evasive steps' scores — (whether it goes deeper into no margin, then
/// [`Planner::evade`]'s key) — whether `a` is the better.
fn better(a: (bool, (Real, Real)), b: (bool, (Real, Real))) -> bool {
    match (a.0, b.0) {
        (true, false) => true,
        (false, true) => false,
        _ => a.1.0 > b.1.0 || (a.1.0 == b.1.0 && a.1.1 > b.1.1),
    }
}

/// While giving way, whether the way is clear again is asked every this many steps (a route
/// guide query each time).
const GIVE_WAY_RECHECK_STEPS: u32 = 3;
/// A trolley giving way leaves its refuge only once it is this slow [m/s].
const LEAVE_REFUGE_MPS: Real = 0.1;

/// At most this many distance queries trace the free distance ahead.
const TRACE_STEPS: usize = 16;

/// Longest look-back of the stall detector [steps].
const HISTORY: usize = 64;

/// What a step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// The trolley moved to this point [m].
    Moved(Point2<Real>),
    /// The trolley stayed where it was.
    Waiting(WaitReason),
    /// The trolley is within the goal's tolerance; it stays.
    Arrived,
}

/// Why the trolley stayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitReason {
    /// No goal has been set.
    NoGoal,
    /// Every step would have come too close to an obstacle: stop and wait.
    Blocked,
    /// The hold rule: the next leg may not start yet.
    Hold,
    /// Standing aside for someone walking down the trolley's way (see `give_way`).
    GivingWay,
}

/// The current leg: a goal and the route guide's waypoints to it.
#[derive(Debug, Clone)]
struct Leg {
    goal: Point2<Real>,
    tolerance_m: Real,
    route: Vec<Point2<Real>>,
    /// Remaining route length after each waypoint [m].
    suffix: Vec<Real>,
    idx: usize,
    /// Whether the trolley comes to rest on the goal (a stop), or passes through it.
    stop: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Field,
    /// RHG: moving along the sides of a virtual regular hexagon.
    Escape {
        heading: Vector2<Real>,
        /// +1: turning counter-clockwise around the obstacle, −1 clockwise.
        sense: Real,
        /// The escape ends once the trolley is nearer the goal than this (the obstacle's
        /// distance to the goal) [m].
        obstacle_goal_m: Real,
        steps: u32,
    },
}

/// One trolley's planner state.
#[derive(Debug, Clone)]
pub struct Planner {
    cfg: PlannerConfig,
    kind: FieldKind,
    profile: MotionProfile,
    pos: Point2<Real>,
    vel: Vector2<Real>,
    leg: Option<Leg>,
    /// While the trolley gives way to a person: the leg it left for its refuge (the current
    /// leg leads to the refuge), and steps since.
    giving_way: Option<(Leg, u32)>,
    /// A speed limit from outside (a device off its plan is slowed) [m/s].
    speed_cap: Option<Real>,
    mode: Mode,
    hist: [Real; HISTORY],
    hist_len: usize,
    steps: u64,
    escapes: u32,
    /// Steps that kept no margin: the least bad where nothing else was left.
    squeezes: u64,
    /// Preferred side for sideways candidates (+1 left, −1 right): keeps the choice steady.
    side: Real,
    /// Where the last RHG escape started and which way it turned.
    last_escape: Option<(Point2<Real>, Real)>,
}

fn rotate(v: Vector2<Real>, angle: Real) -> Vector2<Real> {
    Rotation2::new(angle) * v
}

impl Planner {
    /// A planner for a trolley at rest at `start` with the body and margins of `profile`.
    pub fn new(
        cfg: PlannerConfig,
        kind: FieldKind,
        start: Point2<Real>,
        profile: MotionProfile,
    ) -> Self {
        Self {
            cfg,
            kind,
            profile,
            pos: start,
            vel: Vector2::zeros(),
            leg: None,
            mode: Mode::Field,
            hist: [0.0; HISTORY],
            hist_len: 0,
            steps: 0,
            escapes: 0,
            squeezes: 0,
            side: -1.0,
            last_escape: None,
            giving_way: None,
            speed_cap: None,
        }
    }

    /// Where the trolley is [m].
    pub fn pos(&self) -> Point2<Real> {
        self.pos
    }

    /// Its velocity over the last step [m/s].
    pub fn velocity(&self) -> Vector2<Real> {
        self.vel
    }

    /// The body and margins it plans for.
    pub fn profile(&self) -> &MotionProfile {
        &self.profile
    }

    /// Limits the speed from the next step on (`None`: the profile's top speed only) [m/s].
    pub fn set_speed_cap(&mut self, cap: Option<Real>) {
        self.speed_cap = cap;
    }

    /// Plans for another body from the next step on (a new map version's trolleys).
    pub fn set_profile(&mut self, profile: MotionProfile) {
        self.profile = profile;
    }

    /// Tells the planner where the trolley really is (from odometry); drops the velocity.
    pub fn set_pose(&mut self, p: Point2<Real>) {
        self.set_state(p, Vector2::zeros());
    }

    /// Tells the planner where the trolley really is and how fast it goes: the next step
    /// starts from this state (and keeps the limits from it).
    pub fn set_state(&mut self, p: Point2<Real>, v: Vector2<Real>) {
        self.pos = p;
        self.vel = v;
        self.hist_len = 0;
    }

    /// The current leg's goal is passed through, not stopped at (a scenario's intermediate
    /// goal with no hold after it).
    pub fn pass_through(&mut self) {
        let leg = match self.giving_way.as_mut() {
            Some((leg, _)) => Some(leg),
            None => self.leg.as_mut(),
        };
        if let Some(leg) = leg {
            leg.stop = false;
        }
    }

    /// How often the RHG escape was entered.
    pub fn escapes(&self) -> u32 {
        self.escapes
    }

    /// How many steps kept no margin (the least bad step where every one broke one).
    pub fn squeezes(&self) -> u64 {
        self.squeezes
    }

    /// Whether the RHG local-minimum escape is driving the trolley now.
    pub fn escaping(&self) -> bool {
        matches!(self.mode, Mode::Escape { .. })
    }

    /// The route guide's waypoints of the current leg (the last is the goal) [m].
    pub fn route(&self) -> &[Point2<Real>] {
        self.leg.as_ref().map_or(&[], |l| &l.route)
    }

    /// The field's goal now: the route's current waypoint [m].
    pub fn local_goal(&self) -> Option<Point2<Real>> {
        self.leg.as_ref().map(|l| l.route[l.idx])
    }

    /// Whether the trolley is within the current goal's tolerance (its goal's, not a
    /// refuge's, while it gives way).
    pub fn arrived(&self) -> bool {
        self.giving_way
            .as_ref()
            .map(|(l, _)| l)
            .or(self.leg.as_ref())
            .is_some_and(|l| reached(self.pos, l.goal, l.tolerance_m))
    }

    /// Whether the trolley is giving way to a person (driving to, or standing at, a refuge).
    pub fn giving_way(&self) -> bool {
        self.giving_way.is_some()
    }

    /// Starts a leg to `goal` (reached within `tolerance_m`); the improved planner asks the route
    /// guide for a route on the static map first.
    pub fn set_goal(
        &mut self,
        world: &StaticWorld,
        goal: Point2<Real>,
        tolerance_m: Real,
    ) -> Result<(), PlanError> {
        let route = match self.kind {
            FieldKind::Improved if self.cfg.use_route_guide => world
                .route()
                .route(world, self.pos, goal)
                .ok_or(PlanError::Unreachable {
                    index: 0,
                    at: [goal.x, goal.y],
                    from: [self.pos.x, self.pos.y],
                })?,
            _ => vec![goal],
        };
        self.follow(goal, tolerance_m, route);
        Ok(())
    }

    /// Starts a leg to `goal` along a route computed elsewhere (waypoints after the trolley's
    /// position, ending with `goal`), e.g. off the tick in the live store.
    pub fn follow(&mut self, goal: Point2<Real>, tolerance_m: Real, mut route: Vec<Point2<Real>>) {
        if route.last() != Some(&goal) {
            route.push(goal);
        }
        self.leg = Some(Leg::new(goal, tolerance_m, route));
        self.giving_way = None;
        self.mode = Mode::Field;
        self.hist_len = 0;
    }

    /// One hold step: stay put (coming to rest first) unless something is about to run into
    /// the trolley.
    pub fn hold(&mut self, view: &WorldView<'_>, dt_s: Real) -> Step {
        self.hist_len = 0;
        let here = self.pos;
        let len = self.profile.max_speed_mps * dt_s * self.cfg.step_fraction;
        if self.vel.norm() > AT_REST_MPS {
            return self.evade(view, here, len, dt_s);
        }
        if self.slack(view, here, here, Vector2::zeros(), dt_s, 0.0) >= 0.0 {
            self.vel = Vector2::zeros();
            return Step::Waiting(WaitReason::Hold);
        }
        self.evade(view, here, len, dt_s)
    }

    /// One planner step of `dt_s` seconds in the world as it is now.
    pub fn step(&mut self, view: &WorldView<'_>, dt_s: Real) -> Step {
        if self.leg.is_none() {
            if self.vel.norm() > AT_REST_MPS {
                // Told to stop while moving: brake, the safest way.
                let len = self.profile.max_speed_mps * dt_s * self.cfg.step_fraction;
                return self.evade(view, self.pos, len, dt_s);
            }
            self.vel = Vector2::zeros();
            return Step::Waiting(WaitReason::NoGoal);
        }
        if self.profile.is_physical()
            && self.kind == FieldKind::Improved
            && self.cfg.use_route_guide
        {
            self.give_way(view);
        }
        let leg = self.leg.as_ref().expect("give_way keeps a leg");
        // A stop is reached once the trolley is within the tolerance and can stand there:
        // slow enough to shed its speed in this one step. At a refuge, that is waiting.
        let can_stand = !leg.stop || self.vel.norm() <= self.profile.brake_mps2 * dt_s * 1.001;
        if reached(self.pos, leg.goal, leg.tolerance_m) && can_stand {
            self.vel = Vector2::zeros();
            return if self.giving_way.is_some() {
                Step::Waiting(WaitReason::GivingWay)
            } else {
                Step::Arrived
            };
        }
        self.steps += 1;
        if self.kind == FieldKind::Improved && self.cfg.use_route_guide {
            self.follow_route(view.statics);
        }
        let leg = self.leg.as_ref().expect("leg checked above");
        let local = leg.route[leg.idx];
        let here = self.pos;
        let r = view.statics.radius_m();

        let mut speed = self.profile.max_speed_mps;
        let near_person = view.moving.iter().any(|m| {
            m.kind == ObstacleKind::Person
                && m.lower_bound(here, m.now) - r < self.cfg.near_person_m
                && m.surface_at(here, m.now).distance - r < self.cfg.near_person_m
        });
        if near_person {
            speed = speed.min(self.cfg.near_person_speed_mps);
        }
        speed = speed.min(self.approach_speed_mps(leg, here, dt_s));
        if let Some(cap) = self.speed_cap {
            speed = speed.min(cap.max(0.0));
        }
        // Never step past the waypoint: land on it (then the next one is in sight).
        let to_local = (local - here).norm();
        let len = (speed * dt_s * self.cfg.step_fraction).min(to_local);

        // Stall or oscillation → RHG (improved field only).
        let remaining = to_local + leg.suffix[leg.idx];
        if self.kind == FieldKind::Improved {
            self.watch_progress(remaining, speed, dt_s, view, local);
        }

        let step = match self.mode {
            Mode::Escape { .. } => self.escape_step(view, here, local, len, dt_s),
            Mode::Field => None,
        };
        let to = match step {
            Some(p) => Some(p),
            None => {
                let f = evaluate(self.kind, &self.cfg, view, here, local, self.vel).force;
                match f.try_normalize(1e-9) {
                    Some(dir) => {
                        let towards = (local - here).try_normalize(1e-9).unwrap_or(dir);
                        self.choose(view, here, dir, towards, len, dt_s)
                    }
                    None => None,
                }
            }
        };
        match to {
            Some(p) => {
                let p = self.off_band(here, p, speed * dt_s, dt_s);
                self.commit(p, dt_s)
            }
            None => self.evade(view, here, len, dt_s),
        }
    }

    /// Gives way to people walking down the trolley's way (`give_way`): takes a refuge when
    /// one comes against it, and back on the way to its goal, on a fresh route, once nobody
    /// does any more.
    fn give_way(&mut self, view: &WorldView<'_>) {
        let w = view.statics;
        let r = w.radius_m();
        let here = self.pos;
        let vel = self.vel;
        let profile = self.profile;
        let (person, trolley) = (
            self.moving_margin_m(ObstacleKind::Person),
            self.moving_margin_m(ObstacleKind::Trolley),
        );
        let margin = move |k| match k {
            ObstacleKind::Person => person,
            ObstacleKind::Trolley => trolley,
        };
        match self.giving_way.take() {
            None => {
                let Some(leg) = self.leg.as_ref() else { return };
                let mut way = Vec::with_capacity(leg.route.len() + 1 - leg.idx);
                way.push(here);
                way.extend_from_slice(&leg.route[leg.idx..]);
                if !threatened(&profile, view.moving, r, margin, &way, vel, Look::Ahead) {
                    return;
                }
                let static_margin = self.static_margin_m();
                let refuge = find_refuge(
                    &profile,
                    w,
                    view.moving,
                    margin,
                    static_margin,
                    here,
                    &way,
                    vel,
                    leg.goal,
                );
                if let Some(refuge) = refuge {
                    let to_refuge = Leg::new(refuge.at, refuge.tolerance_m, refuge.route);
                    let left = self.leg.replace(to_refuge);
                    self.giving_way = left.map(|l| (l, 0));
                    self.mode = Mode::Field;
                    self.hist_len = 0;
                }
            }
            Some((left, steps)) => {
                let steps = steps + 1;
                if !steps.is_multiple_of(GIVE_WAY_RECHECK_STEPS) {
                    self.giving_way = Some((left, steps));
                    return;
                }
                let fresh = w.route().route(w, here, left.goal);
                // Only a trolley that has come to rest leaves: one still rushing into its
                // refuge (or overshooting it) would drift on into the path it gave way from.
                let settled = vel.norm() <= LEAVE_REFUGE_MPS;
                let clear = settled
                    && fresh.as_ref().is_some_and(|route| {
                        let mut way = Vec::with_capacity(route.len() + 1);
                        way.push(here);
                        way.extend_from_slice(route);
                        !threatened(&profile, view.moving, r, margin, &way, vel, Look::Leaving)
                    });
                match fresh {
                    Some(route) if clear => {
                        let mut back = Leg::new(left.goal, left.tolerance_m, route);
                        back.stop = left.stop;
                        self.leg = Some(back);
                        self.mode = Mode::Field;
                        self.hist_len = 0;
                    }
                    _ => {
                        // Still someone coming: stay at (or on the way to) the refuge while it
                        // stays out of their path; else find another from here.
                        // Where it stands, once there: anywhere within the refuge's tolerance.
                        let (at, tolerance) = self
                            .leg
                            .as_ref()
                            .map_or((here, 0.0), |l| (l.goal, l.tolerance_m));
                        let there = reached(here, at, tolerance);
                        if !refuge_holds(view.moving, at, r, margin)
                            || (there && !refuge_holds(view.moving, here, r, margin))
                        {
                            let static_margin = self.static_margin_m();
                            let way = [here, left.goal];
                            if let Some(refuge) = find_refuge(
                                &profile,
                                w,
                                view.moving,
                                margin,
                                static_margin,
                                here,
                                &way,
                                vel,
                                left.goal,
                            ) {
                                self.leg =
                                    Some(Leg::new(refuge.at, refuge.tolerance_m, refuge.route));
                            }
                        }
                        self.giving_way = Some((left, steps));
                    }
                }
            }
        }
    }

    /// Moves a step's end off the goal's tolerance circle by `goal_band_m` (outwards), unless
    /// that would make the step longer than `max_len`.
    fn off_band(
        &self,
        from: Point2<Real>,
        p: Point2<Real>,
        max_len: Real,
        dt_s: Real,
    ) -> Point2<Real> {
        let Some(leg) = self.leg.as_ref() else {
            return p;
        };
        let band = self.cfg.goal_band_m;
        let v = p - leg.goal;
        let d = v.norm();
        if (d - leg.tolerance_m).abs() >= band || d < 1e-6 {
            return p;
        }
        let q = leg.goal + v * ((leg.tolerance_m + 2.0 * band) / d);
        if (q - from).norm() < max_len * self.cfg.step_fraction
            && self.profile.drivable(self.vel, (q - from) / dt_s, dt_s)
        {
            q
        } else {
            p
        }
    }

    fn commit(&mut self, p: Point2<Real>, dt_s: Real) -> Step {
        self.vel = (p - self.pos) / dt_s;
        self.pos = p;
        Step::Moved(p)
    }

    /// The step a trolley takes when it heads along `dir` (a unit vector) for `len` metres,
    /// as its body allows: the speed held to what it can stop from before the free distance
    /// ahead runs out ([`MotionProfile::safe_speed_mps`]), then the velocity moved to the
    /// nearest drivable one ([`MotionProfile::reachable`]). The ideal trolley steps exactly
    /// `dir·len`.
    fn candidate(
        &self,
        view: &WorldView<'_>,
        here: Point2<Real>,
        dir: Vector2<Real>,
        len: Real,
        dt_s: Real,
    ) -> (Point2<Real>, Vector2<Real>) {
        if !self.profile.is_physical() {
            return (here + dir * len, dir * (len / dt_s));
        }
        let mut speed = len / dt_s;
        if self.profile.brake_mps2.is_finite() || self.profile.reaction_s > 0.0 {
            let reach = self.profile.stop_distance_m(speed) + speed * dt_s;
            let free = free_distance(view.statics, here, dir, self.static_margin_m(), reach);
            // The free distance counts from here; this step uses `speed·dt` of it.
            speed = speed.min(self.profile.safe_speed_mps((free - speed * dt_s).max(0.0)));
        }
        let v = self.profile.reachable(self.vel, dir * speed, dt_s);
        (here + v * dt_s, v)
    }

    /// Room to keep from shelves and walls [m] ([`PlannerConfig::static_keep_m`]).
    fn static_margin_m(&self) -> Real {
        self.cfg.static_keep_m(&self.profile)
    }

    /// Room to keep from a moving obstacle of `kind` [m] ([`PlannerConfig::moving_keep_m`]).
    fn moving_margin_m(&self, kind: ObstacleKind) -> Real {
        self.cfg.moving_keep_m(&self.profile, kind)
    }

    /// The speed limit of the way ahead [m/s]: on a stop leg, what still lets the trolley come
    /// to rest on the goal ([`MotionProfile::stop_speed_mps`] of the route left); before a
    /// corner of the route, what lets it take the corner
    /// ([`MotionProfile::corner_speed_mps`]) after braking over the distance to it. No limit
    /// for the ideal trolley.
    fn approach_speed_mps(&self, leg: &Leg, here: Point2<Real>, dt_s: Real) -> Real {
        if !self.profile.is_physical() {
            return Real::INFINITY;
        }
        let local = leg.route[leg.idx];
        let to_local = (local - here).norm();
        let mut cap = Real::INFINITY;
        if leg.stop {
            cap = self
                .profile
                .stop_speed_mps(to_local + leg.suffix[leg.idx], dt_s);
        }
        if let Some(&next) = leg.route.get(leg.idx + 1)
            && let (Some(a), Some(b)) = (
                (local - here).try_normalize(1e-6),
                (next - local).try_normalize(1e-6),
            )
        {
            let turn = a.dot(&b).clamp(-1.0, 1.0).acos();
            let v_c = self
                .profile
                .corner_speed_mps(turn, self.cfg.corner_deviation_m);
            let brake = self.profile.brake_mps2;
            cap = cap.min((v_c * v_c + 2.0 * brake * to_local).sqrt());
        }
        cap
    }

    /// The step of a trolley that wants to stand: braking hardest, straight on (the ideal
    /// trolley stands at once).
    fn brake_step(&self, here: Point2<Real>, dt_s: Real) -> (Point2<Real>, Vector2<Real>) {
        let v = self.profile.braked(self.vel, dt_s);
        (here + v * dt_s, v)
    }

    /// Nothing acceptable along the field: stand (brake) if that is safe, else take the step
    /// that leaves the most room.
    ///
    /// "Most room" is lexicographic: first no collision and the margins kept (`hard ≥ 0`), then
    /// the most room left should the trolley stop from there (`ahead`): getting out of a
    /// walking person's way matters, but never more than not touching anything now. A
    /// physical trolley first takes only steps that go deeper into no margin
    /// ([`Self::no_worse`]), standing included; the rest only when no step is such.
    fn evade(&mut self, view: &WorldView<'_>, here: Point2<Real>, len: Real, dt_s: Real) -> Step {
        let key = |(hard, ahead): (Real, Real)| {
            if hard >= 0.0 {
                (0.0, ahead)
            } else {
                (hard, Real::NEG_INFINITY)
            }
        };
        let (stand_p, stand_v) = self.brake_step(here, dt_s);
        let stay = self.room(view, here, stand_p, stand_v, dt_s, 0.0);
        if stay.0 >= 0.0 && stay.1 >= 0.0 {
            return self.stand_or_move(stand_p, dt_s);
        }
        let n = (360.0 / self.cfg.heading_step_deg.max(1.0)).ceil() as usize;
        // A physical trolley that must break a margin breaks only the ones it is in already
        // (see [`Self::no_worse`]); only where every step would go deeper into some margin does
        // the most room overall decide alone.
        let floors = self
            .profile
            .is_physical()
            .then(|| self.margin_floors(view, here));
        let fair = |this: &Self, step: (Point2<Real>, Vector2<Real>)| {
            floors
                .as_deref()
                .is_none_or(|f| this.no_worse(view, here, step, dt_s, f))
        };
        let mut best = ((fair(self, (stand_p, stand_v)), key(stay)), stand_p);
        for frac in [1.0, 0.5] {
            for k in 0..n {
                let a = (k as Real) * std::f32::consts::TAU / n as Real;
                let dir = Vector2::new(a.cos(), a.sin());
                let (p, v) = self.candidate(view, here, dir, len * frac, dt_s);
                // Backing away from a person never buys a collision with a shelf: a step
                // into a static obstacle (or one it could not stop from before a shelf) is no
                // candidate, however the moving ones stand.
                if static_room(view.statics, here, p) < 0.0
                    || self.braking_room(
                        view.statics,
                        p,
                        v,
                        self.static_margin_from(view.statics, here),
                    ) < 0.0
                {
                    continue;
                }
                let s = (
                    fair(self, (p, v)),
                    key(self.room(view, here, p, v, dt_s, 0.0)),
                );
                if better(s, best.0) {
                    best = (s, p);
                }
            }
        }
        if best.0.1.0 < 0.0 {
            self.squeezes += 1;
        }
        self.stand_or_move(best.1, dt_s)
    }

    /// For each moving obstacle, how far into its margin the trolley at `here` is now (0 when
    /// outside it) [m, ≤ 0].
    fn margin_floors(&self, view: &WorldView<'_>, here: Point2<Real>) -> Vec<Real> {
        let r = view.statics.radius_m();
        view.moving
            .iter()
            .map(|o| {
                let gap = o.surface_at(here, o.now).distance - r - self.moving_margin_m(o.kind);
                gap.min(0.0)
            })
            .collect()
    }

    /// Whether a step from `here` to `p1` at `v1` leaves every moving obstacle at least as
    /// much room as `floors` (from [`Self::margin_floors`]), at its end and middle and along the
    /// stop from there, the obstacles going on: it goes into no margin it is not in already,
    /// and no deeper into one it is in, now or while it brakes. Backing out of a person's margin into a neighbour's is
    /// not getting out of a squeeze: measured, a trolley pressed by its own shopper crept up to
    /// 3 cm from a trolley standing beside it.
    fn no_worse(
        &self,
        view: &WorldView<'_>,
        here: Point2<Real>,
        (p1, v1): (Point2<Real>, Vector2<Real>),
        dt_s: Real,
        floors: &[Real],
    ) -> bool {
        let r = view.statics.radius_m();
        let mid = here + (p1 - here) * 0.5;
        let (at, _) = self.stop_samples(p1, v1, dt_s);
        let theirs = self.braking_neighbour(dt_s);
        view.moving.iter().zip(floors).all(|(o, &floor)| {
            let d = step_gap(o, mid, p1).min(stop_gap(o, &at, (&theirs, dt_s)));
            d - r - self.moving_margin_m(o.kind) >= floor - NO_WORSE_SLACK_M
        })
    }

    /// Takes a step to `p`; at rest where the trolley is, that is waiting (blocked).
    fn stand_or_move(&mut self, p: Point2<Real>, dt_s: Real) -> Step {
        if p == self.pos {
            self.vel = Vector2::zeros();
            Step::Waiting(WaitReason::Blocked)
        } else {
            self.commit(p, dt_s)
        }
    }

    /// The safety layer: the first safe step nearest the field's direction `dir` — turning up
    /// to 90° at full, then half length; beyond 90° (backing off) only at full length.
    /// `towards` is the goal's bearing, which breaks ties between turning left and right.
    fn choose(
        &mut self,
        view: &WorldView<'_>,
        here: Point2<Real>,
        dir: Vector2<Real>,
        towards: Vector2<Real>,
        len: Real,
        dt_s: Real,
    ) -> Option<Point2<Real>> {
        let da = self.cfg.heading_step_deg.max(1.0).to_radians();
        let quarter = (std::f32::consts::FRAC_PI_2 / da).round() as i32;
        let half = (std::f32::consts::PI / da).round() as i32;
        let try_at = |this: &mut Self, k: i32, frac: Real| -> Option<Point2<Real>> {
            // Of the two turns, first the one nearer the goal's bearing; on a tie, the side
            // taken last time (so the trolley does not dither).
            let a = k as Real * da;
            let (l, r) = (rotate(dir, a).dot(&towards), rotate(dir, -a).dot(&towards));
            let first = if (l - r).abs() < 0.05 {
                this.side
            } else if l > r {
                1.0
            } else {
                -1.0
            };
            let signs: &[Real] = if k == 0 { &[1.0] } else { &[first, -first] };
            for &s in signs {
                let heading = rotate(dir, s * k as Real * da);
                let (p, v) = this.candidate(view, here, heading, len * frac, dt_s);
                // A candidate its body holds back to nothing is no step that way.
                let moves = v.norm() > AT_REST_MPS || len <= 0.0;
                if moves && this.slack(view, here, p, v, dt_s, APPROACH_SLACK_M) >= 0.0 {
                    if k > 0 {
                        this.side = s;
                    }
                    return Some(p);
                }
            }
            None
        };
        for frac in [1.0, 0.5] {
            for k in 0..=quarter {
                if let Some(p) = try_at(self, k, frac) {
                    return Some(p);
                }
            }
        }
        let (stand_p, stand_v) = self.brake_step(here, dt_s);
        if self.slack(view, here, stand_p, stand_v, dt_s, 0.0) >= 0.0 {
            return None; // standing (braking) is safe: better than backing off
        }
        (quarter + 1..=half).find_map(|k| try_at(self, k, 1.0))
    }

    /// Room left by a step `p0 → p1` taken at velocity `v1` [m]: see [`Self::room`]. The step is
    /// safe when this is ≥ 0.
    ///
    /// A step the trolley chooses to drive (the safety layer, RHG) asks for `APPROACH_SLACK_M`:
    /// a physical trolley that comes closer to a moving obstacle (now, or along its stop) then
    /// keeps that much more from it. A neighbour's pose jitters by a centimetre or two from
    /// tick to tick; a trolley that drove up to exactly its margin found its stop a centimetre
    /// short the next tick, no step safe, and braked on into the margin (measured: 8 cm between
    /// footprints where 10 were to be kept). With the slack, braking there stays safe.
    fn slack(
        &self,
        view: &WorldView<'_>,
        p0: Point2<Real>,
        p1: Point2<Real>,
        v1: Vector2<Real>,
        dt_s: Real,
        approach_m: Real,
    ) -> Real {
        let (hard, ahead) = self.room(view, p0, p1, v1, dt_s, approach_m);
        hard.min(ahead)
    }

    /// The two parts of [`Self::slack`]: `hard`, the room at the step's end and middle (below 0
    /// is a collision, or closer than the margins), and `ahead`, the room left should the
    /// trolley stop from there while the moving obstacles walk on.
    ///
    /// The ideal trolley stops at `p1` at once, and the moving obstacles walk on for
    /// `moving_horizon_s`. A physical one brakes from `v1` ([`MotionProfile::braking_offset`]):
    /// `hard` then also holds the static margin along its whole stopping distance, and
    /// `ahead` the moving margins over the whole braking horizon (at least
    /// `moving_horizon_s`), the obstacles going on at their velocities.
    ///
    /// `approach_m` is [`Self::slack`]'s approach slack; the ideal trolley keeps none.
    fn room(
        &self,
        view: &WorldView<'_>,
        p0: Point2<Real>,
        p1: Point2<Real>,
        v1: Vector2<Real>,
        dt_s: Real,
        approach_m: Real,
    ) -> (Real, Real) {
        if self.profile.is_physical() {
            return self.physical_room(view, p0, p1, v1, dt_s, approach_m);
        }
        let mid = p0 + (p1 - p0) * 0.5;
        let r = view.statics.radius_m();
        let s = static_room(view.statics, p0, p1) - self.static_margin_m();
        let mut net = Real::INFINITY;
        let mut ahead = Real::INFINITY;
        let horizon = self.cfg.moving_horizon_s;
        for o in view.moving {
            let at_mid = (o.now + o.next) * 0.5;
            let later = o.next + o.velocity * horizon;
            let lb = o
                .lower_bound(p1, o.next)
                .min(o.lower_bound(mid, at_mid))
                .min(o.lower_bound(p1, later))
                - r;
            // Passed over only if it can lower neither part (see `physical_room`).
            if lb - self.moving_margin_m(o.kind) > net.min(1.0) && lb > ahead.min(1.0) {
                continue;
            }
            let d = step_gap(o, mid, p1) - r;
            // The margin of its kind (a scenario's `clearance` may ask for more than the
            // configured one, with no acceleration limit).
            net = net.min(d - self.moving_margin_m(o.kind));
            // Standing at p1, would it walk into the trolley within the horizon?
            if o.velocity != Vector2::zeros() {
                ahead = ahead.min(o.surface_at(p1, later).distance - r);
            }
        }
        (s.min(net), ahead)
    }

    /// The static margin a step from `here` must keep: the margin, or, where the trolley is
    /// already closer than that (squeezed in, or put there), no closer than it is [m].
    fn static_margin_from(&self, w: &StaticWorld, here: Point2<Real>) -> Real {
        self.static_margin_m().min(w.clearance_near(here) - 1e-3)
    }

    /// Room left along a stop from `p` at velocity `v`, `margin_m` taken off [m].
    fn braking_room(
        &self,
        w: &StaticWorld,
        p: Point2<Real>,
        v: Vector2<Real>,
        margin_m: Real,
    ) -> Real {
        if v.norm() <= AT_REST_MPS {
            return Real::INFINITY;
        }
        let stop = p + self.profile.braking_offset(v, Real::INFINITY);
        static_room(w, p, stop) - margin_m
    }

    /// How a braking neighbour (see [`MovingObstacle::braking`]) is predicted to stop from
    /// where it is now: a trolley like this one, whose own planner keeps clear its stop from
    /// the end of its next step (that step, then its reaction time: `t_r + dt` before it
    /// brakes). Counted from the end of its step instead, that stop came one step too far,
    /// and the trolley ahead still fled from it.
    fn braking_neighbour(&self, dt_s: Real) -> MotionProfile {
        MotionProfile {
            reaction_s: self.profile.reaction_s + dt_s,
            ..self.profile
        }
    }

    /// The trolley's stop from `p1` at `v1`, sampled: it goes on for the reaction time, then
    /// brakes; over the braking horizon (at least `moving_horizon_s`) [s, m]. And that
    /// horizon [s].
    fn stop_samples(
        &self,
        p1: Point2<Real>,
        v1: Vector2<Real>,
        dt_s: Real,
    ) -> ([(Real, Point2<Real>); HORIZON_SAMPLES + 1], Real) {
        let horizon = self
            .cfg
            .moving_horizon_s
            .max(self.profile.stop_time_s(v1.norm()) + dt_s);
        let mut at = [(0.0, p1); HORIZON_SAMPLES + 1];
        for (j, slot) in at.iter_mut().enumerate().skip(1) {
            let t = horizon * j as Real / HORIZON_SAMPLES as Real;
            *slot = (t, p1 + self.profile.braking_offset(v1, t));
        }
        (at, horizon)
    }

    /// [`Self::room`] of a physical trolley; a moving obstacle the step (or the stop after it)
    /// comes closer to than the trolley is now counts `approach_m` nearer [m].
    fn physical_room(
        &self,
        view: &WorldView<'_>,
        p0: Point2<Real>,
        p1: Point2<Real>,
        v1: Vector2<Real>,
        dt_s: Real,
        approach_m: Real,
    ) -> (Real, Real) {
        let mid = p0 + (p1 - p0) * 0.5;
        let r = view.statics.radius_m();
        let margin = self.static_margin_from(view.statics, p0);
        let mut hard = static_room(view.statics, p0, p1) - margin;
        hard = hard.min(self.braking_room(view.statics, p1, v1, margin));
        let (at, horizon) = self.stop_samples(p1, v1, dt_s);
        let theirs = self.braking_neighbour(dt_s);
        let travel = (at[HORIZON_SAMPLES].1 - p1).norm();
        let mut ahead = Real::INFINITY;
        for o in view.moving {
            let margin = self.moving_margin_m(o.kind);
            let at_mid = (o.now + o.next) * 0.5;
            let reach = travel + o.velocity.norm() * horizon;
            let lb = o.lower_bound(p1, o.next).min(o.lower_bound(mid, at_mid)) - r - margin;
            // Passed over only if it can lower neither part: `evade` compares the parts one by
            // one, so `hard` must count every obstacle within reach of it, however low `ahead`
            // is already (skipped against the lower of the two, a trolley standing inside the
            // margin went uncounted while one behind drove at it, and `evade` drove up to 8 cm
            // from the standing one).
            if lb - approach_m > hard.min(1.0) && lb - reach - approach_m > ahead.min(1.0) {
                continue;
            }
            let d = step_gap(o, mid, p1) - r - margin;
            let stop = stop_gap(o, &at, (&theirs, dt_s)) - r - margin;
            let closer =
                approach_m > 0.0 && d.min(stop) < o.surface_at(p0, o.now).distance - r - margin;
            let extra = if closer { approach_m } else { 0.0 };
            hard = hard.min(d - extra);
            ahead = ahead.min(stop - extra);
        }
        (hard, ahead)
    }

    /// Advances to the next waypoint once it is in sight; re-plans when the current one is lost.
    fn follow_route(&mut self, world: &StaticWorld) {
        let recheck = self
            .steps
            .is_multiple_of(u64::from(self.cfg.route_recheck_steps.max(1)));
        let pos = self.pos;
        let switch = self.cfg.waypoint_switch_m;
        let Some(leg) = self.leg.as_mut() else { return };
        let graph = world.route();
        let mut advanced = false;
        while leg.idx + 1 < leg.route.len() {
            let wp = leg.route[leg.idx];
            let d = (wp - pos).norm();
            let on_it = d < WAYPOINT_HIT_M;
            // Switch early only along a segment with the graph's full clearance: a trolley
            // squeezed against a corner would otherwise aim past it and dither there.
            if !on_it
                && (!(d < switch || recheck)
                    || !world.segment_clear(pos, leg.route[leg.idx + 1], graph.need_m()))
            {
                break;
            }
            leg.idx += 1;
            advanced = true;
        }
        if recheck
            && !advanced
            && !graph.visible(world, pos, leg.route[leg.idx])
            && let Some(route) = graph.route(world, pos, leg.goal)
        {
            *leg = Leg::new(leg.goal, leg.tolerance_m, route);
        }
    }

    /// Feeds the stall detector; enters RHG when the remaining route has not shrunk enough over
    /// the window (a stall, or an oscillation that goes nowhere).
    fn watch_progress(
        &mut self,
        remaining: Real,
        speed: Real,
        dt_s: Real,
        view: &WorldView<'_>,
        local: Point2<Real>,
    ) {
        let window = ((self.cfg.stall_window_s / dt_s).round() as usize).clamp(4, HISTORY - 1);
        self.hist[self.hist_len % HISTORY] = remaining;
        self.hist_len += 1;
        if !matches!(self.mode, Mode::Field) || self.hist_len <= window {
            return;
        }
        let then = self.hist[(self.hist_len - 1 - window) % HISTORY];
        let progress = then - remaining;
        if progress >= self.cfg.stall_progress_ratio * speed * dt_s * window as Real {
            return;
        }
        self.enter_escape(view, local);
    }

    /// Local minimum: build the virtual regular hexagon (report 3.2.3.2). Its y axis points at
    /// the goal; the trolley turns (90° − θ) to the side with more room (probing one and two
    /// hexagon sides round), and the escape ends once the trolley is nearer the goal than the
    /// obstacle that blocks the way to it.
    fn enter_escape(&mut self, view: &WorldView<'_>, local: Point2<Real>) {
        let here = self.pos;
        let Some(axis) = (local - here).try_normalize(1e-6) else {
            return;
        };
        let turn = (90.0 - self.cfg.rhg_theta_deg).to_radians();
        let probe = |sense: Real, k: Real| {
            let p = here + rotate(axis, sense * turn * k) * RHG_PROBE_M;
            self.probe_clearance(view, p)
        };
        let score = |sense: Real| (probe(sense, 1.0).min(0.3), probe(sense, 2.0));
        let (l, r) = (score(1.0), score(-1.0));
        let mut sense = if l.0 > r.0 || (l.0 == r.0 && l.1 >= r.1) {
            1.0
        } else {
            -1.0
        };
        // Stuck again where the last escape started: that side did not work, try the other.
        if let Some((at, last)) = self.last_escape
            && (at - here).norm() < RHG_SAME_PLACE_M
        {
            sense = -last;
        }
        self.last_escape = Some((here, sense));
        let obstacle_goal_m = blocker_goal_distance(view, here, local)
            .unwrap_or_else(|| (local - here).norm() - RHG_PROBE_M);
        self.mode = Mode::Escape {
            heading: rotate(axis, sense * turn),
            sense,
            obstacle_goal_m,
            steps: 0,
        };
        self.escapes += 1;
        self.hist_len = 0;
    }

    /// Clearance of the trolley's disc at `p` from everything, moving obstacles now [m].
    fn probe_clearance(&self, view: &WorldView<'_>, p: Point2<Real>) -> Real {
        let r = view.statics.radius_m();
        view.moving
            .iter()
            .map(|m| m.surface_at(p, m.now).distance - r)
            .fold(view.statics.clearance_near(p), Real::min)
    }

    /// One RHG step along the hexagon's sides; `None` hands back to the field.
    fn escape_step(
        &mut self,
        view: &WorldView<'_>,
        here: Point2<Real>,
        local: Point2<Real>,
        len: Real,
        dt_s: Real,
    ) -> Option<Point2<Real>> {
        let Mode::Escape {
            heading,
            sense,
            obstacle_goal_m,
            steps,
        } = self.mode
        else {
            return None;
        };
        if (local - here).norm() < obstacle_goal_m || steps >= self.cfg.rhg_max_steps {
            self.mode = Mode::Field;
            self.hist_len = 0;
            return None;
        }
        let side = (120.0 - 2.0 * self.cfg.rhg_theta_deg).to_radians(); // 60°: the hexagon's turn
        let axis = (local - here).try_normalize(1e-6).unwrap_or(heading);
        // Every few steps (a hexagon side) turn back towards the goal if that is free, never
        // past it; otherwise straight on, then back, then further round.
        let back = steps > 0 && steps.is_multiple_of(RHG_SIDE_STEPS);
        // Never straight back (that only undoes the last step): at most two sides round.
        let order: [i32; 4] = if back { [-1, 0, 1, 2] } else { [0, -1, 1, 2] };
        for k in order {
            let mut h = rotate(heading, sense * side * k as Real);
            if k < 0 && sense * (axis.x * h.y - axis.y * h.x) < 0.0 {
                h = axis; // a whole hexagon turn would pass the goal's bearing: stop at it
            }
            let (p, v) = self.candidate(view, here, h, len, dt_s);
            if v.norm() > AT_REST_MPS && self.slack(view, here, p, v, dt_s, APPROACH_SLACK_M) >= 0.0
            {
                self.mode = Mode::Escape {
                    heading: h,
                    sense,
                    obstacle_goal_m,
                    steps: steps + 1,
                };
                return Some(p);
            }
        }
        self.mode = Mode::Field;
        None
    }
}

/// How far ahead the RHG entry probes each side [m].
const RHG_PROBE_M: Real = 1.0;
/// An escape entered this close to where the last one was is taken to the other side [m].
const RHG_SAME_PLACE_M: Real = 1.5;
/// Steps along one side of the virtual hexagon before turning back towards the goal.
const RHG_SIDE_STEPS: u32 = 3;

/// The obstacle in the way from `here` to `goal` (static nearby, or moving), nearest the
/// trolley: how close its surface comes to the goal [m].
fn blocker_goal_distance(
    view: &WorldView<'_>,
    here: Point2<Real>,
    goal: Point2<Real>,
) -> Option<Real> {
    let w = view.statics;
    let need = w.radius_m() + 0.1;
    let mut best: Option<(Real, Real)> = None;
    let mut take = |to_trolley: Real, to_goal: Real| {
        if best.is_none_or(|b| to_trolley < b.0) {
            best = Some((to_trolley, to_goal));
        }
    };
    for &i in w.near(here) {
        let o = &w.obstacles()[i as usize];
        if o.segment_distance(here, goal) < need {
            take(o.distance(here), o.distance(goal));
        }
    }
    for m in view.moving {
        if m.lower_bound(here, m.now) > 3.0 {
            continue;
        }
        if m.shape.segment_distance(here - m.now, goal - m.now) < need {
            take(
                m.surface_at(here, m.now).distance,
                m.surface_at(goal, m.now).distance,
            );
        }
    }
    best.map(|b| b.1)
}

/// The trolley's clearance from shelves and walls along the step `p0 → p1` (its end, middle
/// and, for long steps, every `SAFETY_SAMPLE_M`), without any margin: below 0 is a collision.
fn static_room(w: &StaticWorld, p0: Point2<Real>, p1: Point2<Real>) -> Real {
    let mid = p0 + (p1 - p0) * 0.5;
    let mut s = w.clearance_near(p1).min(w.clearance_near(mid));
    // Long steps (a large dt) are sampled densely, so no thin wall is jumped.
    let n = ((p1 - p0).norm() / SAFETY_SAMPLE_M).ceil() as usize;
    for k in 1..n.min(MAX_SAFETY_SAMPLES) {
        s = s.min(w.clearance_near(p0 + (p1 - p0) * (k as Real / n as Real)));
    }
    s
}

/// Room closer than this counts as none in [`free_distance`] [m].
const TRACE_EPS_M: Real = 1e-3;

/// How far the trolley at `p` can go along the unit vector `dir` keeping `margin_m` from
/// shelves and walls, up to `max_m` [m]. Sphere tracing: each clearance is a step that cannot
/// hit anything. Where the trolley is already closer than the margin, the way counts as free
/// while it gets no closer than it is.
fn free_distance(
    w: &StaticWorld,
    p: Point2<Real>,
    dir: Vector2<Real>,
    margin_m: Real,
    max_m: Real,
) -> Real {
    // Squeezed within the margin already: no closer than it is, so that it can drive out (at
    // the start, the room left is then twice the trace's resolution, not none).
    let margin = margin_m.min(w.clearance_near(p) - 2.0 * TRACE_EPS_M);
    let mut s = 0.0;
    for _ in 0..TRACE_STEPS {
        let c = w.clearance_near(p + dir * s) - margin;
        if c <= TRACE_EPS_M {
            return s;
        }
        s += c;
        if s >= max_m {
            return max_m;
        }
    }
    s
}

/// How close the obstacle `o` comes to the centre of a trolley stepping to `p1` this tick: at
/// the step's middle `mid` half way through the tick, and at its end with the obstacle at
/// `next` [m from its surface].
fn step_gap(o: &MovingObstacle, mid: Point2<Real>, p1: Point2<Real>) -> Real {
    let at_mid = (o.now + o.next) * 0.5;
    o.surface_at(p1, o.next)
        .distance
        .min(o.surface_at(mid, at_mid).distance)
}

/// How close the obstacle `o` comes to the centre of a trolley stopping along `at` (see
/// `Planner::stop_samples`): over the horizon, its bounding circle against the stop, piece by
/// piece (exact for discs, which people and trolleys are; a polygon counts as its bounding
/// circle there, on the safe side) [m from its surface]. The obstacle goes on at its velocity,
/// or, if it brakes, stops as `theirs` does: the trolley behind another is the one to brake
/// (the rule of responsibility-sensitive safety), so the one ahead need not flee from it.
fn stop_gap(
    o: &MovingObstacle,
    at: &[(Real, Point2<Real>); HORIZON_SAMPLES + 1],
    (theirs, dt_s): (&MotionProfile, Real),
) -> Real {
    let (now, bound_r) = o.bounding_circle_at(o.now);
    let (next, _) = o.bounding_circle_at(o.next);
    // Where it is `t` after the step [m]: a braking one from where it is now, `dt` earlier.
    let centre = |t: Real| {
        if o.brakes {
            now + theirs.braking_offset(o.velocity, t + dt_s)
        } else {
            next + o.velocity * t
        }
    };
    // Each sample's place relative to the obstacle, once: every one but the ends starts one
    // piece and ends the one before.
    let mut rel = [Vector2::zeros(); HORIZON_SAMPLES + 1];
    for (slot, &(t, q)) in rel.iter_mut().zip(at) {
        *slot = q - centre(t);
    }
    rel.windows(2)
        .map(|w| segment_origin_distance(w[0], w[1]) - bound_r)
        .fold(Real::INFINITY, Real::min)
}

/// Distance from the origin to the segment `ab` [m].
fn segment_origin_distance(a: Vector2<Real>, b: Vector2<Real>) -> Real {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        (-a.dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t).norm()
}

impl Leg {
    fn new(goal: Point2<Real>, tolerance_m: Real, route: Vec<Point2<Real>>) -> Self {
        let mut suffix = vec![0.0; route.len()];
        for i in (0..route.len().saturating_sub(1)).rev() {
            suffix[i] = suffix[i + 1] + (route[i + 1] - route[i]).norm();
        }
        Self {
            goal,
            tolerance_m,
            route,
            suffix,
            idx: 0,
            stop: true,
        }
    }
}

/// Whether `p` is within `tolerance_m` of `goal`, computed in f64 like an outside checker.
pub fn reached(p: Point2<Real>, goal: Point2<Real>, tolerance_m: Real) -> bool {
    let (dx, dy) = (f64::from(p.x - goal.x), f64::from(p.y - goal.y));
    (dx * dx + dy * dy).sqrt() <= f64::from(tolerance_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::demo_store;
    use crate::geometry::shape::Obstacle;
    use crate::geometry::store_map::TrolleyProfile;
    use crate::planner::world::MovingObstacle;

    /// People of radius 0.3 m at `(centre, velocity)`, as the store's sensors report them.
    fn sensed_people(people: &[(Point2<Real>, Vector2<Real>)], dt: Real) -> Vec<MovingObstacle> {
        people
            .iter()
            .map(|(c, v)| {
                let shape = Obstacle::circle([c.x, c.y], 0.3).unwrap();
                MovingObstacle::sensed(shape, *v, ObstacleKind::Person, dt)
            })
            .collect()
    }

    /// The live store's way: one `StaticWorld`, a `Planner` per trolley, one step per tick
    /// against people the "sensors" report where they are now.
    #[test]
    fn live_ticks_take_a_trolley_from_the_bay_to_every_till_among_walking_people() {
        let cfg = PlannerConfig::default();
        let map = demo_store();
        let world = StaticWorld::from_map(&map, &cfg).unwrap();
        let dt = 0.1;
        for till in &map.tills {
            let bay = map
                .places
                .iter()
                .find(|p| p.id == "trolley-bay")
                .unwrap()
                .center;
            let mut planner = Planner::new(
                cfg.clone(),
                FieldKind::Improved,
                Point2::new(bay[0], bay[1]),
                MotionProfile::ideal(1.2),
            );
            let stop = Point2::new(till.stop[0], till.stop[1]);
            planner.set_goal(&world, stop, 0.3).unwrap();
            // Eight people walking east–west along the main cross aisle (y 15–25), bouncing
            // off the walls.
            let mut people: Vec<(Point2<Real>, Vector2<Real>)> = (0..8)
                .map(|k| {
                    let x = 6.0 + 6.0 * k as Real;
                    let v = if k % 2 == 0 { 0.7 } else { -0.7 };
                    (Point2::new(x, 16.5 + k as Real), Vector2::new(v, 0.0))
                })
                .collect();
            let mut arrived = false;
            for _ in 0..3000 {
                let moving = sensed_people(&people, dt);
                let view = WorldView {
                    statics: &world,
                    moving: &moving,
                };
                let before = planner.pos();
                if planner.step(&view, dt) == Step::Arrived {
                    arrived = true;
                    break;
                }
                let p = planner.pos();
                assert!((p - before).norm() <= 1.2 * dt);
                for (c, v) in &mut people {
                    *c += *v * dt;
                    if c.x < 1.0 || c.x > 46.0 {
                        v.x = -v.x;
                    }
                }
                assert!(world.clearance_exact(p) >= 0.0, "hits a fixture at {p:?}");
                for (c, _) in &people {
                    let d = (p - c).norm() - 0.3 - 0.25;
                    assert!(d >= 0.0, "hits a person at {p:?} ({d:.3} m)");
                }
            }
            assert!(arrived, "{} not reached: at {:?}", till.id, planner.pos());
            assert!((planner.pos() - stop).norm() <= 0.3);
        }
    }

    /// Found by the fleet: pressed against a shelf by people closing in from every open side,
    /// the escape used to pick the step with the most room from the people, even into the shelf.
    #[test]
    fn evading_people_never_steps_into_a_shelf() {
        let cfg = PlannerConfig::default();
        let shelf = Obstacle::rect(4.0, 0.0, 5.0, 10.0).unwrap();
        let world = StaticWorld::new(
            Point2::new(0.0, 0.0),
            Point2::new(10.0, 10.0),
            vec![shelf],
            0.25,
            &cfg,
        );
        let dt = 0.1;
        for gap_cm in [1, 3, 6] {
            for k in 0..12 {
                let start = Point2::new(4.0 - 0.25 - gap_cm as Real / 100.0, 5.0);
                let mut planner = Planner::new(
                    cfg.clone(),
                    FieldKind::Improved,
                    start,
                    MotionProfile::ideal(1.2),
                );
                planner
                    .set_goal(&world, Point2::new(1.0, 5.0), 0.2)
                    .unwrap();
                // Three people walking at the trolley from the aisle side, fanned out.
                let a0 = std::f32::consts::PI * (0.5 + k as Real / 12.0);
                let mut people: Vec<(Point2<Real>, Vector2<Real>)> = (-1..=1)
                    .map(|j| {
                        let a = a0 + 0.5 * j as Real;
                        let dir = Vector2::new(a.cos(), a.sin());
                        (start + dir * 0.9, -dir * 1.2)
                    })
                    .collect();
                for _ in 0..20 {
                    let moving = sensed_people(&people, dt);
                    let view = WorldView {
                        statics: &world,
                        moving: &moving,
                    };
                    planner.step(&view, dt);
                    let p = planner.pos();
                    assert!(
                        world.clearance_exact(p) >= 0.0,
                        "gap {gap_cm} cm, fan {k}: stepped into the shelf at {p:?}"
                    );
                    for (c, v) in &mut people {
                        *c += *v * dt;
                    }
                }
            }
        }
    }

    /// Found by the fleet (30 trolleys): a trolley whose detour world held a standing trolley
    /// 3 cm from its footprint could not move at all. Every way traced as no room, because
    /// the room it may not give up started at its own clearance; it stood for good, and the
    /// queue behind it with it.
    #[test]
    fn a_trolley_squeezed_within_its_margin_drives_out() {
        let cfg = PlannerConfig::default();
        let profile = MotionProfile::of_trolleys(&TrolleyProfile::default());
        for gap_cm in [0.5, 1.0, 3.0, 8.0] {
            let gap = gap_cm as Real / 100.0;
            // A standing trolley as a static disc north-west of the trolley, `gap` away.
            let dir = Vector2::new(-0.6, 0.8);
            let start = Point2::new(5.0, 5.0);
            let other = start + dir * (0.5 + gap);
            let disc = Obstacle::circle([other.x, other.y], 0.25).unwrap();
            let world = StaticWorld::new(
                Point2::new(0.0, 0.0),
                Point2::new(10.0, 10.0),
                vec![disc],
                0.25,
                &cfg,
            );
            let mut planner = Planner::new(cfg.clone(), FieldKind::Improved, start, profile);
            planner
                .set_goal(&world, Point2::new(8.0, 1.0), 0.2)
                .unwrap();
            let view = WorldView {
                statics: &world,
                moving: &[],
            };
            let mut moved = 0;
            for _ in 0..20 {
                let before = world.clearance_exact(planner.pos());
                if matches!(planner.step(&view, 0.1), Step::Moved(_)) {
                    moved += 1;
                }
                let after = world.clearance_exact(planner.pos());
                assert!(
                    after >= before.min(0.1) - 1e-4,
                    "{gap_cm} cm: {before} → {after}"
                );
            }
            assert_eq!(moved, 20, "{gap_cm} cm: stood {} of 20 steps", 20 - moved);
            assert!(
                (planner.pos() - start).norm() > 0.3,
                "{gap_cm} cm: {:?}",
                planner.pos()
            );
        }
    }

    /// Found by the 30-device test with a real trolley's footprint: a trolley pressed by a
    /// person standing within its margin backed out of that margin straight into the one it
    /// keeps from a trolley standing behind it, and crept to 3 cm from it. Here, in a corridor
    /// it cannot leave sideways, it backs off no closer to the trolley than that margin.
    #[test]
    fn backing_out_of_a_persons_margin_goes_into_no_trolleys() {
        let cfg = PlannerConfig::default();
        let profile = MotionProfile::of_trolleys(&TrolleyProfile::default());
        let r = 0.25;
        // Shelves 0.17 m from the trolley's footprint on both sides: more than the static
        // margin (0.14 m with the pose uncertainty), no room to move sideways.
        let wall = r + 0.17;
        let world = StaticWorld::new(
            Point2::new(-6.0, -3.0),
            Point2::new(6.0, 3.0),
            vec![
                Obstacle::rect(-6.0, wall, 6.0, 3.0).unwrap(),
                Obstacle::rect(-6.0, -3.0, 6.0, -wall).unwrap(),
            ],
            r,
            &cfg,
        );
        let mut planner = Planner::new(cfg.clone(), FieldKind::Improved, Point2::origin(), profile);
        planner
            .set_goal(&world, Point2::new(5.0, 0.0), 0.2)
            .unwrap();
        // A person standing 5 cm ahead (inside the 0.34 m margin), a trolley standing 0.25 m
        // behind (outside its 0.18 m margin).
        let person = Obstacle::circle([0.6, 0.0], 0.3).unwrap();
        let trolley = Obstacle::circle([-0.25 - 2.0 * r, 0.0], r).unwrap();
        let moving = [
            MovingObstacle::sensed(person, Vector2::zeros(), ObstacleKind::Person, 0.1),
            MovingObstacle::sensed(trolley, Vector2::zeros(), ObstacleKind::Trolley, 0.1),
        ];
        let view = WorldView {
            statics: &world,
            moving: &moving,
        };
        let keep = profile.trolley_margin_m + 2.0 * profile.uncertainty_m();
        let squeezes = planner.squeezes();
        for step in 0..30 {
            planner.step(&view, 0.1);
            let gap = moving[1].surface_at(planner.pos(), moving[1].now).distance - r;
            assert!(
                gap >= keep - 2e-3,
                "step {step}: {gap:.3} m from the trolley behind, at {:?}",
                planner.pos()
            );
        }
        assert!(planner.squeezes() > squeezes, "the squeeze was never met");
    }

    /// The demo store's floor for trolleys of radius `r_m`, and the default trolley profile
    /// with that footprint: the world the 30-device test with a real trolley's size runs in.
    fn real_size_demo(cfg: &PlannerConfig, r_m: Real) -> (StaticWorld, MotionProfile) {
        let map = demo_store().validate().unwrap();
        let world = StaticWorld::new(map.min, map.max, map.obstacles, r_m, cfg);
        let profile = MotionProfile::of_trolleys(&TrolleyProfile {
            radius_m: r_m,
            ..TrolleyProfile::default()
        });
        (world, profile)
    }

    /// Found by the 30-device test with a real trolley's footprint, replayed here as it was
    /// logged: a shopper's trolley driving up an aisle past a trolley standing 0.19 m ahead
    /// of its footprint, two trolleys coming up behind it at 1 m/s. No step was safe from
    /// those (`ahead` < 0), and the room of each step skipped every obstacle that could not
    /// lower the *lesser* of its two parts: the standing trolley went uncounted in `hard`,
    /// and `evade` drove 2.7 cm into its margin as if it were not there, step after step.
    #[test]
    fn the_room_of_a_step_counts_every_obstacle_in_both_parts() {
        let (cfg, r) = (PlannerConfig::default(), 0.4);
        let (world, profile) = real_size_demo(&cfg, r);
        let here = Point2::new(6.617, 8.100);
        let mut planner = Planner::new(cfg, FieldKind::Improved, here, profile);
        planner
            .set_goal(&world, Point2::new(9.0, 33.0), 0.5)
            .unwrap();
        planner.set_state(here, Vector2::new(-0.220, 0.382));
        let trolley = |x: Real, y: Real, vx: Real, vy: Real| {
            let v = Vector2::new(vx, vy);
            let at = Vector2::new(x, y);
            let shape = Obstacle::circle([0.0, 0.0], r).unwrap();
            MovingObstacle::new(shape, at, at + v * 0.1, v, ObstacleKind::Trolley)
        };
        let moving = [
            trolley(6.878, 6.465, 0.112, 0.956),
            trolley(6.741, 4.647, 0.504, 0.728),
            trolley(7.9, 4.5, 0.0, 0.0),
            trolley(7.9, 6.5, 0.0, 0.0),
            trolley(7.005, 9.014, 0.0, 0.0),
            trolley(9.003, 8.999, 0.0, 0.0),
            trolley(6.981, 10.998, 0.0, 0.0),
            trolley(9.017, 10.994, 0.0, 0.0),
        ];
        let view = WorldView {
            statics: &world,
            moving: &moving,
        };
        let keep = planner.moving_margin_m(ObstacleKind::Trolley);
        // Every step evade may weigh: `hard` is no more than what the standing trolley leaves.
        for k in 0..24 {
            let a = k as Real * std::f32::consts::TAU / 24.0;
            let (p, v) = planner.candidate(&view, here, Vector2::new(a.cos(), a.sin()), 0.1, 0.1);
            let (hard, _) = planner.room(&view, here, p, v, 0.1, 0.0);
            let mid = here + (p - here) * 0.5;
            let o = &moving[4];
            let left = o
                .surface_at(p, o.next)
                .distance
                .min(o.surface_at(mid, (o.now + o.next) * 0.5).distance)
                - r
                - keep;
            assert!(
                hard <= left + 1e-5,
                "heading {k}: hard {hard} but {left} left"
            );
        }
        // And the step taken goes no deeper into its margin than the least it must.
        let before = moving[4].surface_at(here, moving[4].now).distance - r;
        planner.step(&view, 0.1);
        let after = moving[4].surface_at(planner.pos(), moving[4].next).distance - r;
        assert!(
            after > before - 0.02,
            "{before:.3} → {after:.3} m from the standing trolley"
        );
    }

    /// Found by the 30-device test with a real trolley's footprint, replayed here: two
    /// trolleys of the fleet driving up the same aisle, the one behind faster, among trolleys
    /// standing at the tills' ends. Predicted at constant velocity over its whole braking
    /// horizon, the one behind seemed bound to run into the one ahead, which fled from it
    /// sideways into a standing trolley's margin (0.163 m from it, 0.18 m kept). The one
    /// behind brakes for the one ahead, as its own planner has it do.
    #[test]
    fn a_fleet_trolley_coming_up_behind_is_predicted_to_brake() {
        let (cfg, r) = (PlannerConfig::default(), 0.4);
        let (world, profile) = real_size_demo(&cfg, r);
        let planner = |from: Point2<Real>, v: Vector2<Real>, goal: Point2<Real>| {
            let mut p = Planner::new(cfg.clone(), FieldKind::Improved, from, profile);
            p.set_goal(&world, goal, 0.5).unwrap();
            p.set_state(from, v);
            p
        };
        let mut ahead = planner(
            Point2::new(6.828, 7.058),
            Vector2::new(0.08, 1.0),
            Point2::new(9.0, 33.0),
        );
        let mut behind = planner(
            Point2::new(6.75, 5.029),
            Vector2::new(0.09, 0.96),
            Point2::new(7.0, 9.0),
        );
        let disc = |at: Point2<Real>, v: Vector2<Real>| {
            let shape = Obstacle::circle([0.0, 0.0], r).unwrap();
            MovingObstacle::new(
                shape,
                at.coords,
                at.coords + v * 0.1,
                v,
                ObstacleKind::Trolley,
            )
            .braking()
        };
        let standing: Vec<MovingObstacle> = [(6.99, 8.99), (7.9, 6.5), (9.0, 9.0), (7.0, 11.0)]
            .into_iter()
            .chain([(9.0, 11.0)])
            .map(|(x, y)| disc(Point2::new(x, y), Vector2::zeros()))
            .collect();
        let keep = ahead.moving_margin_m(ObstacleKind::Trolley);
        for step in 0..40 {
            let (a, b) = (
                (ahead.pos(), ahead.velocity()),
                (behind.pos(), behind.velocity()),
            );
            for (me, other) in [(&mut ahead, b), (&mut behind, a)] {
                let mut moving = standing.clone();
                moving.push(disc(other.0, other.1));
                let view = WorldView {
                    statics: &world,
                    moving: &moving,
                };
                me.step(&view, 0.1);
                for o in &standing {
                    let gap = o.surface_at(me.pos(), o.now).distance - r;
                    assert!(
                        gap >= keep - 2e-3,
                        "step {step}: {gap:.3} m from a standing trolley, at {:?}",
                        me.pos()
                    );
                }
            }
            let between = (ahead.pos() - behind.pos()).norm() - 2.0 * r;
            assert!(
                between >= keep - 2e-3,
                "step {step}: the two {between:.3} m apart"
            );
        }
    }
}
