//! The scenario runner: validates a scenario, prepares its world, drives one [`Planner`] step by
//! step with the moving obstacles where the scenario puts them, keeps the hold rule, and reports
//! a truthful [`PlanResult`] (clearance recomputed at every row and mid-step).

use std::time::Instant;

use nalgebra::{Point2, Vector2};

use super::config::PlannerConfig;
use super::error::PlanError;
use super::field::{FieldKind, evaluate};
use super::motion::AT_REST_MPS;
use super::scenario::{HoldZone, MovingShape, ObstacleKind, PlanResult, Scenario};
use super::step::{Planner, reached};
use super::world::{MovingObstacle, StaticWorld, WorldView};
use crate::geometry::Real;
use crate::geometry::shape::Obstacle;

/// A scenario, validated and prepared: the static world and the moving obstacles' motion laws.
#[derive(Debug, Clone)]
pub struct PreparedScenario {
    /// The static floor.
    pub world: StaticWorld,
    motions: Vec<MovingShape>,
    moving: Vec<MovingObstacle>,
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> PlanError {
    PlanError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

fn positive(field: &str, v: Real) -> Result<(), PlanError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("{v} is not a positive number")))
    }
}

fn finite_xy(field: &str, v: [Real; 2]) -> Result<Point2<Real>, PlanError> {
    if v[0].is_finite() && v[1].is_finite() {
        Ok(Point2::new(v[0], v[1]))
    } else {
        Err(invalid(field, "is not a finite point"))
    }
}

/// Translation of a moving shape at time `t` [m] (FORMAT.md: velocity × clamp(t − start, 0, stop − start)).
pub fn offset_at(m: &MovingShape, t: Real) -> Vector2<Real> {
    let span = m
        .stop_after_s
        .map_or(Real::INFINITY, |s| s - m.start_after_s);
    let moved = (t - m.start_after_s).clamp(0.0, span.max(0.0));
    Vector2::new(m.velocity[0], m.velocity[1]) * moved
}

fn velocity_at(m: &MovingShape, t: Real) -> Vector2<Real> {
    let moving = t >= m.start_after_s && m.stop_after_s.is_none_or(|s| t < s);
    if moving {
        Vector2::new(m.velocity[0], m.velocity[1])
    } else {
        Vector2::zeros()
    }
}

/// Whether any `trolley` obstacle lies within the zone (at its `now`, or its predicted `next`).
pub fn hold_zone_occupied(moving: &[MovingObstacle], zone: &HoldZone, predicted: bool) -> bool {
    let c = Point2::new(zone.center[0], zone.center[1]);
    moving.iter().any(|m| {
        m.kind == ObstacleKind::Trolley
            && m.surface_at(c, if predicted { m.next } else { m.now })
                .distance
                <= zone.radius
    })
}

impl PreparedScenario {
    /// Validates `sc` and prepares its world (with the route guide kept clear of the margin
    /// the scenario asks for).
    pub fn new(sc: &Scenario, cfg: &PlannerConfig) -> Result<Self, PlanError> {
        positive("dt", sc.dt)?;
        positive("max_time_s", sc.max_time_s)?;
        positive("trolley.radius", sc.trolley.radius)?;
        positive("trolley.max_speed", sc.trolley.max_speed)?;
        if let Some(a) = sc.trolley.max_accel {
            positive("trolley.max_accel", a)?;
        }
        if let Some(c) = sc.trolley.clearance
            && !(c.is_finite() && c >= 0.0)
        {
            return Err(invalid(
                "trolley.clearance",
                format!("{c} is not a number ≥ 0"),
            ));
        }
        let cfg = &cfg.keeping(sc.trolley.clearance.unwrap_or(0.0));
        let steps = f64::from(sc.max_time_s) / f64::from(sc.dt);
        if steps > cfg.max_steps as f64 {
            return Err(PlanError::TooManySteps {
                steps,
                limit: cfg.max_steps,
            });
        }
        let lo = finite_xy("bounds[0]", sc.bounds[0])?;
        let hi = finite_xy("bounds[1]", sc.bounds[1])?;
        if !(lo.x < hi.x && lo.y < hi.y) {
            return Err(invalid(
                "bounds",
                "min corner is not below and left of max corner",
            ));
        }
        if sc.goals.is_empty() {
            return Err(invalid("goals", "no goal"));
        }
        for (i, g) in sc.goals.iter().enumerate() {
            finite_xy(&format!("goals[{i}].at"), g.at)?;
            positive(&format!("goals[{i}].tolerance"), g.tolerance)?;
            if let Some(h) = &g.hold_while_occupied {
                finite_xy(&format!("goals[{i}].hold_while_occupied.center"), h.center)?;
                positive(&format!("goals[{i}].hold_while_occupied.radius"), h.radius)?;
            }
        }
        let mut obstacles = Vec::with_capacity(sc.static_obstacles.len());
        for (i, s) in sc.static_obstacles.iter().enumerate() {
            obstacles.push(Obstacle::from_shape(s).map_err(|source| PlanError::Shape {
                element: format!("static_obstacles[{i}]"),
                source,
            })?);
        }
        let mut moving = Vec::with_capacity(sc.dynamic_obstacles.len());
        for (i, m) in sc.dynamic_obstacles.iter().enumerate() {
            let element = format!("dynamic_obstacles[{i}]");
            let shape = Obstacle::from_shape(&m.shape).map_err(|source| PlanError::Shape {
                element: element.clone(),
                source,
            })?;
            let times_ok = m.start_after_s.is_finite()
                && m.stop_after_s
                    .is_none_or(|s| s.is_finite() && s >= m.start_after_s);
            if !(m.velocity.iter().all(|v| v.is_finite()) && times_ok) {
                return Err(invalid(
                    element,
                    "velocity or times are not finite and ordered",
                ));
            }
            moving.push(MovingObstacle::new(
                shape,
                offset_at(m, 0.0),
                offset_at(m, 0.0),
                velocity_at(m, 0.0),
                m.kind,
            ));
        }
        let world = StaticWorld::new(lo, hi, obstacles, sc.trolley.radius, cfg);
        Ok(Self {
            world,
            motions: sc.dynamic_obstacles.clone(),
            moving,
        })
    }

    /// Places the moving obstacles at time `t` with their predicted place at `t_next`.
    pub fn move_to(&mut self, t: Real, t_next: Real) -> &[MovingObstacle] {
        for (m, law) in self.moving.iter_mut().zip(&self.motions) {
            m.now = offset_at(law, t);
            m.next = offset_at(law, t_next);
            m.velocity = velocity_at(law, t);
        }
        &self.moving
    }

    /// The moving obstacles as last placed.
    pub fn moving(&self) -> &[MovingObstacle] {
        &self.moving
    }

    /// Clearance of the trolley's disc at `p` at time `t` [m]: static obstacles, walls and
    /// moving obstacles where the scenario puts them at `t`; negative where they overlap.
    /// With `exact == false` the static part is exact only below the index reach (see
    /// [`StaticWorld::clearance_near`]).
    pub fn clearance_at(&self, p: Point2<Real>, t: Real, exact: bool) -> Real {
        let r = self.world.radius_m();
        let statics = if exact {
            self.world.clearance_exact(p)
        } else {
            self.world.clearance_near(p)
        };
        self.moving
            .iter()
            .zip(&self.motions)
            .map(|(m, law)| m.surface_at(p, offset_at(law, t)).distance - r)
            .fold(statics, Real::min)
    }
}

/// Parses a scenario document and plans it.
pub fn plan_json(
    text: &str,
    cfg: &PlannerConfig,
    kind: FieldKind,
) -> Result<PlanResult, PlanError> {
    let sc: Scenario = serde_json::from_str(text).map_err(|e| PlanError::Json(e.to_string()))?;
    plan(&sc, cfg, kind)
}

/// Plans a whole scenario with the `kind` field: one step per `dt` until the last goal is reached
/// or `max_time_s` runs out. Errors for malformed scenarios, blocked starts or goals, and goals
/// no route on the static map reaches.
pub fn plan(sc: &Scenario, cfg: &PlannerConfig, kind: FieldKind) -> Result<PlanResult, PlanError> {
    let clock = Instant::now();
    let mut prep = PreparedScenario::new(sc, cfg)?;
    let start = finite_xy("trolley.start", sc.trolley.start)?;
    let blocked = prep.clearance_at(start, 0.0, true);
    if blocked < 0.0 {
        return Err(PlanError::StartBlocked {
            at: sc.trolley.start,
            what: format!("an obstacle or wall ({blocked:.3} m)"),
        });
    }
    let world = &prep.world;
    let mut from = start;
    let mut first_route = None;
    for (i, g) in sc.goals.iter().enumerate() {
        let at = Point2::new(g.at[0], g.at[1]);
        let c = world.clearance_exact(at);
        if c < 0.0 {
            return Err(PlanError::GoalBlocked {
                index: i,
                at: g.at,
                what: format!("a static obstacle or wall ({c:.3} m)"),
            });
        }
        let Some(route) = world.route().route(world, from, at) else {
            return Err(PlanError::Unreachable {
                index: i,
                at: g.at,
                from: [from.x, from.y],
            });
        };
        if i == 0 {
            first_route = Some(route);
        }
        from = at;
    }

    let dt = sc.dt;
    let n_steps = (f64::from(sc.max_time_s) / f64::from(dt) + 1e-6).floor() as usize;
    let profile = sc.trolley.profile();
    let mut planner = Planner::new(cfg.clone(), kind, start, profile);
    let mut path = vec![[0.0, start.x, start.y]];
    let goal_at = |i: usize| Point2::new(sc.goals[i].at[0], sc.goals[i].at[1]);
    let within = |p: Point2<Real>, i: usize| reached(p, goal_at(i), sc.goals[i].tolerance);
    let mut leg = 0;
    while leg < sc.goals.len() && within(start, leg) {
        leg += 1;
    }
    let mut time_s = (leg == sc.goals.len()).then_some(0.0);
    let mut leg_started = false;
    match first_route {
        // Leg 0 from the start: the route is already known.
        Some(route) if leg == 0 && kind == FieldKind::Improved && cfg.use_route_guide => {
            planner.follow(goal_at(0), sc.goals[0].tolerance, route);
            pass_through_unless_stop(&mut planner, sc, 0);
        }
        _ if leg < sc.goals.len() => set_leg(&mut planner, &prep.world, sc, leg)?,
        _ => {}
    }
    for k in 1..=n_steps {
        // Done once the last goal is reached and, for a physical trolley, it stands there.
        let at_rest = !profile.is_physical() || planner.velocity().norm() <= AT_REST_MPS;
        if time_s.is_some() && at_rest {
            break;
        }
        let (t0, t1) = ((k - 1) as Real * dt, k as Real * dt);
        prep.move_to(t0, t1);
        let view = WorldView {
            statics: &prep.world,
            moving: prep.moving(),
        };
        let hold = sc
            .goals
            .get(leg)
            .and_then(|g| g.hold_while_occupied.as_ref())
            .filter(|_| !leg_started && leg > 0);
        let holding = hold.is_some_and(|z| {
            hold_zone_occupied(view.moving, z, false) || hold_zone_occupied(view.moving, z, true)
        });
        if holding {
            planner.hold(&view, dt);
        } else {
            leg_started = true;
            planner.step(&view, dt);
        }
        let p = planner.pos();
        path.push([t1, p.x, p.y]);
        while leg < sc.goals.len() && within(p, leg) {
            leg += 1;
            leg_started = false;
            if leg == sc.goals.len() {
                time_s = Some(t1);
            } else {
                set_leg(&mut planner, &prep.world, sc, leg)?;
            }
        }
    }

    // The report: recomputed from the path, at every row and mid-step, like an outside checker.
    // Static clearance comes from the index, exact below its reach; only if the whole path
    // stays beyond that reach is it recomputed against every obstacle.
    let clearance = |exact: bool| {
        let mut min_clearance = Real::INFINITY;
        for (i, row) in path.iter().enumerate() {
            let p = Point2::new(row[1], row[2]);
            min_clearance = min_clearance.min(prep.clearance_at(p, row[0], exact));
            if i > 0 {
                let q = path[i - 1];
                let mid = Point2::new((row[1] + q[1]) * 0.5, (row[2] + q[2]) * 0.5);
                let c = prep.clearance_at(mid, (row[0] + q[0]) * 0.5, exact);
                min_clearance = min_clearance.min(c);
            }
        }
        min_clearance
    };
    let mut min_clearance = clearance(false);
    if min_clearance >= prep.world.index_reach_m() - prep.world.radius_m() - 1e-4 {
        min_clearance = clearance(true);
    }
    let length: f64 = path
        .windows(2)
        .map(|w| {
            let (dx, dy) = (f64::from(w[1][1] - w[0][1]), f64::from(w[1][2] - w[0][2]));
            (dx * dx + dy * dy).sqrt()
        })
        .sum();
    Ok(PlanResult {
        scenario: sc.name.clone(),
        reached: time_s.is_some(),
        time_s,
        path,
        path_length_m: length as Real,
        min_clearance_m: min_clearance,
        local_minimum_escapes: planner.escapes(),
        compute_ms: clock.elapsed().as_secs_f64() * 1e3,
    })
}

fn set_leg(
    planner: &mut Planner,
    world: &StaticWorld,
    sc: &Scenario,
    leg: usize,
) -> Result<(), PlanError> {
    let g = &sc.goals[leg];
    planner
        .set_goal(world, Point2::new(g.at[0], g.at[1]), g.tolerance)
        .map_err(|e| match e {
            PlanError::Unreachable { at, from, .. } => PlanError::Unreachable {
                index: leg,
                at,
                from,
            },
            e => e,
        })?;
    pass_through_unless_stop(planner, sc, leg);
    Ok(())
}

/// A goal is a stop (the trolley comes to rest on it) when it is the last, or when the leg
/// after it may have to wait (a hold); otherwise the trolley passes through it.
fn pass_through_unless_stop(planner: &mut Planner, sc: &Scenario, leg: usize) {
    if sc
        .goals
        .get(leg + 1)
        .is_some_and(|next| next.hold_while_occupied.is_none())
    {
        planner.pass_through();
    }
}

/// The field of a scenario frozen at one time, for drawing: potential and force at any point.
#[derive(Debug, Clone)]
pub struct FieldProbe {
    prep: PreparedScenario,
    kind: FieldKind,
    cfg: PlannerConfig,
    goal: Point2<Real>,
}

impl FieldProbe {
    /// The field of leg `leg` (its goal attracts) at time `t_s`, moving obstacles in place.
    pub fn new(
        sc: &Scenario,
        cfg: &PlannerConfig,
        kind: FieldKind,
        leg: usize,
        t_s: Real,
    ) -> Result<Self, PlanError> {
        let mut prep = PreparedScenario::new(sc, cfg)?;
        let g = sc
            .goals
            .get(leg)
            .ok_or_else(|| invalid("goals", format!("no leg {leg}")))?;
        prep.move_to(t_s, t_s + sc.dt);
        Ok(Self {
            prep,
            kind,
            cfg: cfg.clone(),
            goal: Point2::new(g.at[0], g.at[1]),
        })
    }

    /// `(potential, force)` at `p` for a trolley standing still; `None` where the trolley's
    /// disc would overlap an obstacle or wall.
    pub fn sample(&self, p: Point2<Real>) -> Option<(Real, [Real; 2])> {
        if self.prep.world.clearance_exact(p) <= 0.0
            || self
                .prep
                .moving()
                .iter()
                .any(|m| m.surface_at(p, m.now).distance <= self.prep.world.radius_m())
        {
            return None;
        }
        let view = WorldView {
            statics: &self.prep.world,
            moving: self.prep.moving(),
        };
        let out = evaluate(self.kind, &self.cfg, &view, p, self.goal, Vector2::zeros());
        Some((out.potential, [out.force.x, out.force.y]))
    }
}
