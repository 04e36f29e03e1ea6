//! Giving way to people: when someone walks down the trolley's way towards it, the trolley
//! pulls over (or backs off) to a refuge out of their path, stands there until they are by,
//! and goes on.
//!
//! PURE. The braking envelope of the safety layer keeps a trolley from running into anyone,
//! but it only looks one braking horizon ahead and one step at a time: in an aisle too narrow
//! to pass a person, stopping there is all it can do, and the person walks on into it. A
//! refuge is chosen far enough ahead of time instead: a place the trolley can reach before
//! the person gets there, along a way that keeps the margins from them, and out of the
//! corridor they sweep for as long as they are predicted.
//!
//! People walk on at the velocity they have now (a sensed velocity: nothing better is known).
//! Only people coming *against* the trolley's direction of travel are given way to: a person
//! walking ahead in the same direction is followed (the braking envelope slows the trolley to
//! their pace), and one crossing is waited for.
//!
//! Rejected: a velocity obstacle over a long horizon alone (it finds no velocity that keeps
//! the margin in a narrow aisle, only the least bad one, and it never backs out of the aisle
//! in time); rebuilding the route graph with people as obstacles (milliseconds per tick, and a
//! walking person is not where the graph puts them a second later).

use nalgebra::{Point2, Vector2};

use super::motion::MotionProfile;
use super::scenario::ObstacleKind;
use super::world::{MovingObstacle, StaticWorld};
use crate::geometry::Real;

/// A person is a threat while the trolley, going on along its way, would come this close to
/// them within this time [s].
pub const THREAT_HORIZON_S: Real = 4.0;
/// A refuge must stay out of a threat's path for this long [s].
pub const REFUGE_HORIZON_S: Real = 8.0;
/// Slower than this a person counts as standing: no threat, the safety layer handles them
/// [m/s].
const WALKING_MPS: Real = 0.2;
/// Coming against the trolley means a velocity at least this much opposed to its direction
/// of travel (cosine: 120° or more apart) [–].
const AGAINST_COS: Real = -0.5;
/// Extra room a refuge keeps beyond the margins, for the trolley's own tolerance [m].
const REFUGE_SLACK_M: Real = 0.1;
/// Where no refuge keeps `REFUGE_SLACK_M`, the slacks tried next, widest first [m]. A refuge
/// is reached within its slack (`Refuge::tolerance_m`), so the trolley standing anywhere it
/// counts as there keeps the margins.
const REFUGE_SLACKS_M: [Real; 3] = [REFUGE_SLACK_M, 0.05, 0.02];
/// Refuges are sought on rings of these radii round the trolley [m].
const RINGS_M: [Real; 10] = [0.5, 0.8, 1.2, 1.6, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0];
/// And this many directions on each ring.
const RING_DIRECTIONS: usize = 16;
/// A place beside a person's path is sought this much beyond what must be kept from it [m].
const BESIDE_PATH_M: Real = 0.01;
/// Time samples along a way [s].
const SAMPLE_S: Real = 0.25;

/// How far and how widely [`threatened`] looks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Look {
    /// Whether to give way: people coming against the trolley within the margins over
    /// `THREAT_HORIZON_S`.
    Ahead,
    /// Whether a trolley giving way must stay where it gives way: anyone walking, from any
    /// direction (the way out of a refuge crosses the path of the people it let by), within the
    /// margins and `REFUGE_SLACK_M` more over `REFUGE_HORIZON_S`. The longer look and the wider
    /// berth keep it from leaving a refuge between two people coming down an aisle one after
    /// the other, or while one is still passing it.
    Leaving,
}

impl Look {
    /// The horizon [s], the slack beyond the margins [m], and whether any direction counts.
    fn reach(self) -> (Real, Real, bool) {
        match self {
            Self::Ahead => (THREAT_HORIZON_S, 0.0, false),
            Self::Leaving => (REFUGE_HORIZON_S, REFUGE_SLACK_M, true),
        }
    }
}

/// The people the trolley must give way to on `way` (its position, then the route ahead),
/// driving it as its body allows from velocity `v0` [m/s]: whether any comes within the margins,
/// looking as `look` says.
pub fn threatened(
    profile: &MotionProfile,
    view_moving: &[MovingObstacle],
    radius_m: Real,
    margin: impl Fn(ObstacleKind) -> Real,
    way: &[Point2<Real>],
    v0: Vector2<Real>,
    look: Look,
) -> bool {
    let (horizon_s, slack_m, any_direction) = look.reach();
    let Some(&here) = way.first() else {
        return false;
    };
    // Most people are too far off to meet the trolley within the horizon however either
    // moves: those are passed over without driving the way at all.
    let travel_m = travel_bound_m(profile, v0, horizon_s);
    let may_meet = |o: &MovingObstacle| {
        let reach = radius_m + margin(o.kind) + slack_m;
        walks(o) && could_meet(o, here, travel_m, horizon_s, reach)
    };
    if !view_moving.iter().any(may_meet) {
        return false;
    }
    let timed = drive_along(profile, way, start_along(profile, way, v0), horizon_s);
    view_moving.iter().filter(|o| may_meet(o)).any(|o| {
        is_threat(
            o,
            &timed,
            radius_m + margin(o.kind) + slack_m,
            any_direction,
        )
    })
}

/// An upper bound on how far from its start the trolley gets within `horizon_s` driving
/// along any way from velocity `v0` [m]: it never goes faster than it goes now or its top
/// speed, whichever is more.
fn travel_bound_m(profile: &MotionProfile, v0: Vector2<Real>, horizon_s: Real) -> Real {
    v0.norm().max(profile.max_speed_mps) * horizon_s
}

/// Whether `o`, walking on at its velocity for `horizon_s`, can come within `reach_m` (plus
/// its own bounding radius) of a trolley that starts at `here` and gets at most `travel_m`
/// from it. False only when they cannot; a cheap test before the exact one.
fn could_meet(
    o: &MovingObstacle,
    here: Point2<Real>,
    travel_m: Real,
    horizon_s: Real,
    reach_m: Real,
) -> bool {
    let (c, bound) = o.bounding_circle_at(o.now);
    let end = c + o.velocity * horizon_s;
    segment_distance(here, c, end) <= travel_m + reach_m + bound
}

/// Whether `o` is a walking person coming against the trolley's way `timed` (sampled every
/// `SAMPLE_S` from now; with `any_direction`, from any direction) and passing within `reach_m`
/// of the trolley's centre plus its own bounding radius.
fn is_threat(
    o: &MovingObstacle,
    timed: &[(Point2<Real>, Vector2<Real>)],
    reach_m: Real,
    any_direction: bool,
) -> bool {
    if o.kind != ObstacleKind::Person || o.velocity.norm() < WALKING_MPS {
        return false;
    }
    let (c, bound) = o.bounding_circle_at(o.now);
    let u = o.velocity;
    let speed = u.norm();
    timed.iter().enumerate().any(|(j, &(_, dir))| {
        let against = any_direction || dir.dot(&u) <= AGAINST_COS * speed * dir.norm().max(1e-6);
        against && closest(timed, j, c, u) < reach_m + bound
    })
}

/// How close the trolley driving `timed` comes to a disc centre starting at `c` and moving at
/// `u` between sample `j` and the next (both moving straight meanwhile) [m]. Not only at the
/// samples: a trolley and a person closing at 2.5 m/s move 0.6 m past each other between two
/// samples, and checked at the samples alone the closest moment fell between them (a refuge
/// left while a person came on 3 cm inside the margin and the slack).
fn closest(
    timed: &[(Point2<Real>, Vector2<Real>)],
    j: usize,
    c: Point2<Real>,
    u: Vector2<Real>,
) -> Real {
    let rel = |k: usize| timed[k].0 - (c + u * (k as Real * SAMPLE_S));
    let a = rel(j);
    let b = if j + 1 < timed.len() { rel(j + 1) } else { a };
    segment_distance(Point2::origin(), Point2::from(a), Point2::from(b))
}

/// How the trolley sets off along a way from velocity `v0`: see [`start_along`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Start {
    /// The speed it already has along the way's first leg [m/s].
    speed_mps: Real,
    /// The time it takes to brake off the rest of its velocity (going the other way, or
    /// sideways) before it drives along the way [s].
    delay_s: Real,
    /// That rest of its velocity [m/s]: while braking it off, the trolley drifts this way.
    off_mps: Vector2<Real>,
}

/// How the trolley sets off along `way` from velocity `v0`. A trolley still rushing into a
/// refuge does not drive out of it at once: it first brakes off the velocity that is not
/// along the way, drifting on with it meanwhile.
fn start_along(profile: &MotionProfile, way: &[Point2<Real>], v0: Vector2<Real>) -> Start {
    let dir = way
        .windows(2)
        .find_map(|w| (w[1] - w[0]).try_normalize(1e-6));
    let Some(dir) = dir else {
        return Start {
            speed_mps: 0.0,
            delay_s: 0.0,
            off_mps: Vector2::zeros(),
        };
    };
    let along = v0.dot(&dir).max(0.0);
    let off = v0 - dir * along;
    let delay_s = if profile.brake_mps2.is_finite() {
        off.norm() / profile.brake_mps2
    } else {
        0.0
    };
    Start {
        speed_mps: along.min(profile.max_speed_mps),
        delay_s,
        off_mps: off,
    }
}

/// How far the trolley has drifted `t_s` into braking off `start.off_mps` [m].
fn drift(profile: &MotionProfile, start: &Start, t_s: Real) -> Vector2<Real> {
    let t = t_s.min(start.delay_s);
    if t <= 0.0 || !profile.brake_mps2.is_finite() {
        return Vector2::zeros();
    }
    let off = start.off_mps.norm();
    start.off_mps * ((off * t - 0.5 * profile.brake_mps2 * t * t) / off)
}

/// Where the trolley is (and which way it heads) every `SAMPLE_S` for `horizon_s` when it
/// drives along the polyline `way` from its first point: braking off the velocity that is not
/// along the way for `start.delay_s` (and drifting with it), then speeding up from
/// `start.speed_mps` as its profile allows; it stands at the end of the way.
fn drive_along(
    profile: &MotionProfile,
    way: &[Point2<Real>],
    start: Start,
    horizon_s: Real,
) -> Vec<(Point2<Real>, Vector2<Real>)> {
    let (v0, delay) = (start.speed_mps, start.delay_s);
    let n = (horizon_s / SAMPLE_S).ceil() as usize;
    let vmax = profile.max_speed_mps;
    let a = profile.accel_mps2;
    let t_acc = if a.is_finite() {
        ((vmax - v0) / a).max(0.0)
    } else {
        0.0
    };
    let s_at = |t: Real| {
        if t <= t_acc {
            v0 * t + 0.5 * a * t * t
        } else {
            let s_acc = if a.is_finite() {
                v0 * t_acc + 0.5 * a * t_acc * t_acc
            } else {
                0.0
            };
            s_acc + vmax * (t - t_acc)
        }
    };
    let mut out = Vec::with_capacity(n + 1);
    let mut cursor = Cursor::default();
    for j in 0..=n {
        let t_all = j as Real * SAMPLE_S;
        let (p, dir) = cursor.point_along(way, s_at((t_all - delay).max(0.0)));
        out.push((p + drift(profile, &start, t_all), dir));
    }
    out
}

/// A walk along a polyline at distances that only grow: each [`Cursor::point_along`] goes on
/// from the segment the last one ended on, so sampling a way costs its segments once, not
/// once per sample.
#[derive(Debug, Clone, Copy, Default)]
struct Cursor {
    /// The segment the last point was on (index of its first point).
    seg: usize,
    /// How far along the way that segment starts [m].
    start_m: Real,
}

impl Cursor {
    /// The point `s` metres along the polyline `way`, and its direction there (zero at its
    /// end). `s` must not be less than at the last call.
    fn point_along(&mut self, way: &[Point2<Real>], s: Real) -> (Point2<Real>, Vector2<Real>) {
        while self.seg + 1 < way.len() {
            let (a, b) = (way[self.seg], way[self.seg + 1]);
            let d = b - a;
            let len = d.norm();
            let left = s - self.start_m;
            if left <= len && len > 0.0 {
                return (a + d * (left / len), d / len);
            }
            self.start_m += len;
            self.seg += 1;
        }
        (
            way.last().copied().unwrap_or_else(Point2::origin),
            Vector2::zeros(),
        )
    }
}

/// A place to give way at, and the way there (waypoints after the trolley's position).
#[derive(Debug, Clone, PartialEq)]
pub struct Refuge {
    /// Where to stand [m].
    pub at: Point2<Real>,
    /// The way there, ending with `at` [m].
    pub route: Vec<Point2<Real>>,
    /// How near `at` the trolley must come to be there [m]: the slack the refuge keeps beyond
    /// the margins, so that anywhere within it the margins hold.
    pub tolerance_m: Real,
}

/// The best refuge from the people coming against the trolley at `here` (heading along
/// `way`): a place with room to stand, out of every such person's path for
/// `REFUGE_HORIZON_S`, reached (straight, or by the route guide) before they get near, along
/// a way that keeps the margins from them. Of those, the one that costs least: the time to
/// get there plus the straight distance left from there to `goal` at top speed. `None` when
/// there is none (the safety layer then does what it can).
///
/// The people counted are those coming against the trolley within `REFUGE_HORIZON_S`, not
/// only the first: a refuge from the first person that stands in the path of the one behind
/// is no refuge. Places are sought on rings round the trolley and, because in an aisle barely
/// wide enough the only room is a band a few centimetres wide beside a person's path, also
/// just beside each person's path, level with the trolley and a little ahead of and behind it.
/// A refuge keeps `REFUGE_SLACK_M` beyond the margins when one does; else the widest of the
/// smaller `REFUGE_SLACKS_M` one keeps, and it is reached within that slack.
#[expect(
    clippy::too_many_arguments,
    reason = "one call site, every input a plain value"
)]
pub fn find_refuge(
    profile: &MotionProfile,
    world: &StaticWorld,
    moving: &[MovingObstacle],
    margin: impl Fn(ObstacleKind) -> Real,
    static_margin_m: Real,
    here: Point2<Real>,
    way: &[Point2<Real>],
    v0: Vector2<Real>,
    goal: Point2<Real>,
) -> Option<Refuge> {
    let r = world.radius_m();
    let timed = drive_along(
        profile,
        way,
        start_along(profile, way, v0),
        REFUGE_HORIZON_S,
    );
    let threats: Vec<&MovingObstacle> = moving
        .iter()
        .filter(|o| is_threat(o, &timed, r + margin(o.kind), false))
        .collect();
    if threats.is_empty() {
        return None;
    }
    // A refuge stays out of the path of everyone walking, not only of those it gives way to:
    // the one walking behind the trolley in its own direction walks into it where it stands.
    let walkers: Vec<&MovingObstacle> = moving.iter().filter(|o| walks(o)).collect();
    REFUGE_SLACKS_M.into_iter().find_map(|slack| {
        let candidates = refuge_candidates(&walkers, here, way, |o| {
            r + o.bounding_circle_at(o.now).1 + margin(o.kind) + slack
        });
        best_refuge(
            profile,
            world,
            &walkers,
            moving,
            &margin,
            static_margin_m,
            here,
            v0,
            goal,
            slack,
            &candidates,
        )
    })
}

/// Where a refuge may be: on rings round `here`, and beside each threat's path at `keep(o)`
/// from it, level with points of `way` from 2 m behind the trolley to 2 m ahead.
fn refuge_candidates(
    threats: &[&MovingObstacle],
    here: Point2<Real>,
    way: &[Point2<Real>],
    keep: impl Fn(&MovingObstacle) -> Real,
) -> Vec<Point2<Real>> {
    let mut out = Vec::with_capacity(RINGS_M.len() * RING_DIRECTIONS + threats.len() * 18);
    for &rho in &RINGS_M {
        for k in 0..RING_DIRECTIONS {
            let a = k as Real * std::f32::consts::TAU / RING_DIRECTIONS as Real;
            out.push(here + Vector2::new(a.cos(), a.sin()) * rho);
        }
    }
    let ahead = way
        .get(1)
        .and_then(|&p| (p - here).try_normalize(1e-6))
        .unwrap_or_else(Vector2::zeros);
    for o in threats {
        let Some(u) = o.velocity.try_normalize(1e-6) else {
            continue;
        };
        let (c, _) = o.bounding_circle_at(o.now);
        let n = Vector2::new(-u.y, u.x);
        let d = keep(o) + BESIDE_PATH_M;
        for s in [-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0, 4.0] {
            let level = here + ahead * s;
            // The point of the path level with `level`, then out to either side.
            let on_path = c + u * (level - c).dot(&u);
            out.push(on_path + n * d);
            out.push(on_path - n * d);
        }
    }
    out
}

/// The cheapest of `candidates` that is a refuge keeping `slack_m` beyond the margins: out of
/// the path of every one of `walkers`, reached along a way that keeps the margins from all of
/// `moving` (see [`find_refuge`]).
#[expect(
    clippy::too_many_arguments,
    reason = "one call site, every input a plain value"
)]
fn best_refuge(
    profile: &MotionProfile,
    world: &StaticWorld,
    walkers: &[&MovingObstacle],
    moving: &[MovingObstacle],
    margin: &impl Fn(ObstacleKind) -> Real,
    static_margin_m: Real,
    here: Point2<Real>,
    v0: Vector2<Real>,
    goal: Point2<Real>,
    slack_m: Real,
    candidates: &[Point2<Real>],
) -> Option<Refuge> {
    let r = world.radius_m();
    let clear_of_paths = |q: Point2<Real>| {
        walkers.iter().all(|o| {
            let (c, bound) = o.bounding_circle_at(o.now);
            let end = c + o.velocity * REFUGE_HORIZON_S;
            segment_distance(q, c, end) >= r + bound + margin(o.kind) + slack_m
        })
    };
    let need = r + static_margin_m;
    let mut best: Option<(Real, Refuge)> = None;
    for &q in candidates {
        if world.clearance_near(q) < static_margin_m + slack_m || !clear_of_paths(q) {
            continue;
        }
        let route = if world.segment_clear(here, q, need) {
            vec![q]
        } else {
            match world.route().route(world, here, q) {
                Some(route) => route,
                None => continue,
            }
        };
        let mut way = Vec::with_capacity(route.len() + 1);
        way.push(here);
        way.extend_from_slice(&route);
        let length: Real = way.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let start = start_along(profile, &way, v0);
        let t = start.delay_s + travel_time_s(profile, length, start.speed_mps);
        let cost = t + (goal - q).norm() / profile.max_speed_mps;
        if best.as_ref().is_some_and(|(c, _)| *c <= cost) {
            continue;
        }
        // On the way there, the trolley keeps its margins from everyone moving or standing
        // (from one it is closer to already, it gets no closer than it is).
        let timed = drive_along(profile, &way, start, t + SAMPLE_S);
        let safe = moving.iter().all(|o| {
            let (c, bound) = o.bounding_circle_at(o.now);
            let keep = (r + bound + margin(o.kind)).min((here - c).norm() - 1e-3);
            (0..timed.len()).all(|j| closest(&timed, j, c, o.velocity) >= keep)
        });
        if safe {
            let refuge = Refuge {
                at: q,
                route,
                tolerance_m: slack_m,
            };
            best = Some((cost, refuge));
        }
    }
    best.map(|(_, refuge)| refuge)
}

/// Whether a trolley standing at `at` stays out of the path of every walking person for
/// `REFUGE_HORIZON_S`, margins kept.
pub fn refuge_holds(
    moving: &[MovingObstacle],
    at: Point2<Real>,
    radius_m: Real,
    margin: impl Fn(ObstacleKind) -> Real,
) -> bool {
    moving.iter().filter(|o| walks(o)).all(|o| {
        let (c, bound) = o.bounding_circle_at(o.now);
        let end = c + o.velocity * REFUGE_HORIZON_S;
        segment_distance(at, c, end) >= radius_m + bound + margin(o.kind)
    })
}

/// Whether `o` is a person walking (not standing).
fn walks(o: &MovingObstacle) -> bool {
    o.kind == ObstacleKind::Person && o.velocity.norm() >= WALKING_MPS
}

/// How long driving `length_m` takes from speed `v0`, speeding up to the top speed and
/// braking to a stop at the end, as the profile allows [s] (a turn back costs the braking
/// first; counted as if the way were straight on, which it is not: a lower bound).
fn travel_time_s(profile: &MotionProfile, length_m: Real, v0: Real) -> Real {
    let vmax = profile.max_speed_mps;
    let (a, b) = (profile.accel_mps2, profile.brake_mps2);
    if !a.is_finite() || !b.is_finite() {
        return length_m / vmax;
    }
    // Accelerate to v_peak ≤ v_max, then brake: d = (v_p² − v0²)/(2a) + v_p²/(2b).
    let v_full = ((length_m + v0 * v0 / (2.0 * a)) / (1.0 / (2.0 * a) + 1.0 / (2.0 * b))).sqrt();
    if v_full <= vmax {
        (v_full - v0).max(0.0) / a + v_full / b
    } else {
        let d_acc = (vmax * vmax - v0 * v0) / (2.0 * a);
        let d_brake = vmax * vmax / (2.0 * b);
        (vmax - v0) / a + vmax / b + (length_m - d_acc - d_brake).max(0.0) / vmax
    }
}

/// Distance from `p` to the segment `ab` [m].
fn segment_distance(p: Point2<Real>, a: Point2<Real>, b: Point2<Real>) -> Real {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shape::Obstacle;
    use crate::planner::PlannerConfig;

    fn profile() -> MotionProfile {
        MotionProfile {
            accel_mps2: 1.5,
            brake_mps2: 1.5,
            ..MotionProfile::ideal(1.2)
        }
    }

    fn person(x: Real, y: Real, vx: Real) -> MovingObstacle {
        let shape = Obstacle::circle([x, y], 0.3).unwrap();
        MovingObstacle::sensed(shape, Vector2::new(vx, 0.0), ObstacleKind::Person, 0.1)
    }

    #[test]
    fn only_people_coming_against_the_trolley_are_threats() {
        let way = [Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)];
        let p = profile();
        let threat = |o: MovingObstacle| {
            threatened(&p, &[o], 0.25, |_| 0.1, &way, Vector2::zeros(), Look::Ahead)
        };
        assert!(threat(person(6.0, 0.0, -1.2)));
        // The same person walking ahead, or standing: no.
        assert!(!threat(person(6.0, 0.0, 0.8)));
        assert!(!threat(person(6.0, 0.0, 0.0)));
        // Coming against it two metres to the side: no.
        assert!(!threat(person(6.0, 2.0, -1.2)));
        // Far off: not within the horizon.
        assert!(!threat(person(60.0, 0.0, -1.2)));
    }

    #[test]
    fn in_a_narrow_aisle_the_refuge_is_its_side_gap() {
        // An aisle 1.5 m wide (y 3–4.5) from x 3 to 18, with a gap in its south side at
        // x 9.6–11.4; a person comes down it at 1.3 m/s.
        let obstacles = vec![
            Obstacle::rect(3.0, 2.0, 9.6, 3.0).unwrap(),
            Obstacle::rect(11.4, 2.0, 18.0, 3.0).unwrap(),
            Obstacle::rect(3.0, 4.5, 18.0, 5.5).unwrap(),
        ];
        let cfg = PlannerConfig::default();
        let world = StaticWorld::new(
            Point2::new(0.0, 0.0),
            Point2::new(24.0, 7.5),
            obstacles,
            0.25,
            &cfg,
        );
        let here = Point2::new(7.0, 3.75);
        let goal = Point2::new(21.0, 3.75);
        let way = [here, goal];
        let people = [person(16.0, 3.75, -1.3)];
        let refuge = find_refuge(
            &profile(),
            &world,
            &people,
            |_| 0.08,
            0.05,
            here,
            &way,
            Vector2::new(1.2, 0.0),
            goal,
        )
        .expect("a refuge");
        // In the gap's mouth or deeper, out of the person's path by the margins and the slack:
        // 3.75 − (0.25 + 0.3 + 0.08 + 0.1) = 3.02.
        assert!(
            refuge.at.y <= 3.02 && (9.6..11.4).contains(&refuge.at.x),
            "{refuge:?}"
        );
    }

    #[test]
    fn a_trolley_still_moving_the_other_way_drifts_on_before_it_turns() {
        // Heading down at 0.75 m/s, told to go up: it brakes for 0.5 s at 1.5 m/s², drifting
        // 0.1875 m on down, and only then drives up from there. A refuge just behind it is
        // reached by way of that overshoot, not straight.
        let p = profile();
        let way = [Point2::new(0.0, 0.0), Point2::new(0.0, 1.0)];
        let start = start_along(&p, &way, Vector2::new(0.0, -0.75));
        assert!((start.delay_s - 0.5).abs() < 1e-6, "{start:?}");
        assert_eq!(start.speed_mps, 0.0);
        let timed = drive_along(&p, &way, start, 1.0);
        // Samples every 0.25 s: 0, 0.25, 0.5 (the turn), 0.75, 1.0.
        assert!((timed[1].0.y - -(0.75 * 0.25 - 0.75 * 0.25 * 0.25)).abs() < 1e-5);
        assert!((timed[2].0.y - -0.1875).abs() < 1e-5, "{timed:?}");
        // A quarter second into driving up: 0.5·1.5·0.25² = 0.047 m up from the overshoot.
        assert!(
            (timed[3].0.y - (-0.1875 + 0.046875)).abs() < 1e-5,
            "{timed:?}"
        );
        assert!(timed.iter().all(|(q, _)| q.x.abs() < 1e-6));
    }

    #[test]
    fn the_closest_moment_between_two_samples_counts() {
        // A trolley 0.6 m along in a sample's 0.25 s, a person 0.7 m to the side coming the
        // other way at 2.4 m/s: 0.92 m apart at both samples, 0.7 m halfway between them.
        let timed = [
            (Point2::new(0.0, 0.0), Vector2::new(1.0, 0.0)),
            (Point2::new(0.6, 0.0), Vector2::new(1.0, 0.0)),
        ];
        let d = closest(&timed, 0, Point2::new(0.6, 0.7), Vector2::new(-2.4, 0.0));
        assert!((d - 0.7).abs() < 1e-5, "{d}");
        // The last sample stands for itself.
        let d = closest(&timed, 1, Point2::new(0.6, 0.7), Vector2::new(-2.4, 0.0));
        assert!((d - 0.92195).abs() < 1e-4, "{d}");
    }

    proptest::proptest! {
        /// The cheap test passes over nobody the exact one finds a threat, from any direction,
        /// however the trolley moves now and whatever its way.
        #[test]
        fn the_cheap_test_never_passes_over_a_threat(
            px in -12f32..12.0, py in -12f32..12.0, ux in -1.6f32..1.6, uy in -1.6f32..1.6,
            v0x in -1.5f32..1.5, v0y in -1.5f32..1.5,
            way in proptest::collection::vec((-8f32..8.0, -8f32..8.0), 1..6),
            leaving in proptest::bool::ANY,
        ) {
            let p = profile();
            let look = if leaving { Look::Leaving } else { Look::Ahead };
            let (horizon_s, slack_m, _) = look.reach();
            let mut pts = vec![Point2::origin()];
            pts.extend(way.iter().map(|&(x, y)| Point2::new(x, y)));
            let v0 = Vector2::new(v0x, v0y);
            let o = MovingObstacle::sensed(
                Obstacle::circle([px, py], 0.3).unwrap(),
                Vector2::new(ux, uy),
                ObstacleKind::Person,
                0.1,
            );
            let reach = 0.25 + 0.3 + slack_m;
            let timed = drive_along(&p, &pts, start_along(&p, &pts, v0), horizon_s);
            if is_threat(&o, &timed, reach, true) {
                let travel = travel_bound_m(&p, v0, horizon_s);
                proptest::prop_assert!(could_meet(&o, pts[0], travel, horizon_s, reach));
            }
        }

        /// Walking a way at growing distances with a cursor finds the points a walk from its
        /// start finds.
        #[test]
        fn the_cursor_finds_what_a_walk_from_the_start_finds(
            way in proptest::collection::vec((-8f32..8.0, -8f32..8.0), 1..6),
            mut at in proptest::collection::vec(0f32..30.0, 1..20),
        ) {
            let pts: Vec<Point2<Real>> = way.iter().map(|&(x, y)| Point2::new(x, y)).collect();
            at.sort_by(Real::total_cmp);
            let mut cursor = Cursor::default();
            for s in at {
                let (q, dir) = cursor.point_along(&pts, s);
                let (q0, dir0) = Cursor::default().point_along(&pts, s);
                proptest::prop_assert!((q - q0).norm() < 1e-3 && (dir - dir0).norm() < 1e-4,
                    "{s}: {q:?} {dir:?} against {q0:?} {dir0:?}");
            }
        }
    }

    #[test]
    fn travel_time_speeds_up_and_brakes() {
        let p = profile();
        // 1.2 m/s from rest at 1.5 m/s²: 0.8 s and 0.48 m up, the same down; 10 m in
        // 1.6 s + (10 − 0.96)/1.2 s = 9.133 s.
        assert!((travel_time_s(&p, 10.0, 0.0) - 9.133).abs() < 1e-3);
        // Short: never reaching the top speed; 0.24 m: up to 0.6 m/s and down, 0.8 s.
        assert!((travel_time_s(&p, 0.24, 0.0) - 0.8).abs() < 1e-3);
    }
}
