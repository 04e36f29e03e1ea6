//! How a simulated shopper walks among the trolleys. PURE: geometry and one walker's state over
//! plain data (no tokio, no clock); `sim::walk` feeds it the board every tick and reports what
//! it answers.
//!
//! People do not wait for self-driving trolleys. A *moving* trolley is its planner's business:
//! it keeps its margin from people and gives way to those walking at it, so a walker walks on at
//! its own speed whatever moving trolleys do. A *standing* one (parked, queued, waiting: slower
//! than [`STANDING_MPS`]) is walked round: when the way to the next waypoint passes within
//! [`Body::keep_m`] (both radii and a comfort distance) of one, the walker goes round it on the
//! side with room ([`detour`]), keeping the comfort distance from its footprint all the way round
//! and its own disc clear of shelves and walls. Trolleys standing too close together to pass
//! between (a row of parked ones) are gone round as one group. With no room on either side (a
//! trolley filling an aisle) the walker waits; it never walks into a standing trolley, and one
//! that comes to a stand closer than the comfort distance is walked away from, never towards.
//! A trolley creeping slower than half a walker's pace ([`CREEPING_MPS`]), and one the walker
//! overtakes, are walked round too, where they are and where they will be over the next second
//! ([`Overtaking::walk_round`]): people go round what barely moves in their way and what they
//! overtake, never into its back or its side, nor across its way just ahead of it.
//!
//! Rejected: stopping whenever a trolley is near (the old rule: a shopper stood in front of a
//! trolley that was giving way to them, each waiting for the other, and gave up after 20 s);
//! planning on the route graph with the standing trolleys as obstacles (a new graph takes
//! milliseconds: the trolley tasks do that off the tick for a jam, not every time a shopper
//! meets a parked trolley).

use std::collections::VecDeque;

use nalgebra::{Point2, Vector2};

use crate::geometry::Real;
use crate::planner::StaticWorld;

/// A trolley slower than this stands: it is walked round [m/s] (the trolley tasks' own limit
/// for a standing neighbour).
pub const STANDING_MPS: Real = 0.05;
/// A detour goes round this far beyond the kept distance, so rounding never counts as too
/// close [m].
const RING_SLACK_M: Real = 0.02;
/// A trolley's ring is gone round as a polygon of this many corners (circumscribed: its edges
/// stay outside the ring; 16 adds 2 % to the ring's radius) [–].
const RING_CORNERS: usize = 16;
/// Besides the tangents, a way round may start (or end) at this many nearest corners [–].
const NEAREST_CORNERS: usize = 3;
/// A group that has no way round grows by the trolleys standing in its ways this many times.
const GROW_ROUNDS: usize = 3;
/// Distances closer than this to the limit count as at it [m].
const EPS_M: Real = 1e-4;
/// A blocked walker looks for a way round again after this many steps (a detour costs tens of
/// microseconds; a walker waiting for a trolley filling an aisle need not pay them every tick).
const RETRY_STEPS: u32 = 5;
/// Legs (waypoints reached) walked in one step at most [–].
const LEGS_PER_STEP: usize = 8;
/// How fast a walker gets going [m/s²]: from a stand to 1.5 m/s in a second, a brisk start
/// (people reach their walking speed within a step or two). A planner therefore sees a person
/// who sets off at the pace of the tick before, never a whole stride at full speed out of a
/// standstill: a shopper boxed in by trolleys who stood, set off for one tick and stood again
/// jumped 0.10–0.15 m at a trolley passing 0.37 m away, which no trolley sees coming.
pub const START_MPS2: Real = 1.5;

/// A trolley slower than this creeps, whichever way it goes: it is walked round where it is and
/// where it will be over the next [`OVERTAKE_AHEAD_S`] [m/s]. One creeping out of a squeeze,
/// settling at a refuge or edging round a lane's corner has no room left to give way, and a
/// person goes round a trolley that moves at less than half their pace rather than into it.
/// With this at 0.3 m/s, a shopper at 1 m/s took a trolley crossing its way at 0.33 m/s beside
/// a lane wall's end for one that would give way (CI's 30-trolley run, radius 0.40 m); boxed in
/// by the wall it could not, and they met 0.02 m deep.
pub const CREEPING_MPS: Real = 0.5;
/// A trolley going the walker's way slower than the walker by at least this is one the walker
/// overtakes, and walks round [m/s] (for as long as it stays that much slower).
pub const OVERTAKE_MPS: Real = 0.1;
/// A trolley goes the walker's way when its heading is within 30° of the walker's bearing, this
/// cosine [–]; one going more across is crossing (a trolley giving way to a walker by turning
/// off at 54° was taken for one to overtake, and the walker went round it on the side it was
/// turning to).
const OVERTAKE_COS: Real = 0.866;
/// A trolley being overtaken is walked round where it is and where it will be over this long
/// [s], in [`OVERTAKE_STEPS`] steps.
pub const OVERTAKE_AHEAD_S: Real = 1.0;
/// Steps of [`OVERTAKE_AHEAD_S`] [–].
const OVERTAKE_STEPS: usize = 4;

/// The trolleys one walker is overtaking, by number: an overtake lasts from when the walker
/// comes up behind a trolley going its way until it is past it, even where its own way turns
/// across the trolley's meanwhile (see [`Overtaking::walk_round`]).
#[derive(Debug, Clone, Default)]
pub struct Overtaking {
    trolleys: Vec<u32>,
}

impl Overtaking {
    /// Adds to `standing` the places `walk`'s walker walks round trolley `trolley` at, as
    /// round a standing one; the trolley is seen at `seen` (where the board has it, and where
    /// it last reported itself: it is somewhere between) moving at `velocity`. The walker means
    /// to go along its [`Walk::bearing`] (the way its route goes, not the way a detour takes
    /// it) at its speed. Adds nothing for a trolley it walks on past.
    ///
    /// - A trolley that stands (slower than [`STANDING_MPS`]) is walked round where it is seen.
    /// - One that creeps (slower than [`CREEPING_MPS`]), whichever way it goes, and one the
    ///   walker overtakes are walked round where they are seen and where they will be over the
    ///   next [`OVERTAKE_AHEAD_S`]. A creeping trolley has little way left to give; gone round
    ///   only where it stood each tick, one creeping across the walker's way at 0.32 m/s was
    ///   cut in front of, 0.16 m from it, as a trolley overtaken was (below).
    /// - The overtake begins when the trolley is ahead on the walker's way, going that way
    ///   (within 30° of its bearing) slower than the walker by at least [`OVERTAKE_MPS`]. It
    ///   lasts while the trolley stays that much slower and the walker is not yet
    ///   [`Body::keep_m`] ahead of it, along the trolley's own way, at any place it is seen.
    ///   People go round what they overtake, never into its back; once level they go on round
    ///   rather than cutting back across its side, and they cross its way only ahead of where
    ///   it is going. A walker that dropped the trolley on drawing level, or went round only
    ///   where it stood that tick, turned into the side of one doing 0.4 m/s at a lane mouth,
    ///   0.24 m deep.
    /// - One coming at the walker or across its way at speed is its planner's to give way to.
    pub fn walk_round(
        &mut self,
        standing: &mut Vec<Point2<Real>>,
        walk: &Walk,
        trolley: u32,
        seen: &[Point2<Real>],
        velocity: Vector2<Real>,
    ) {
        let (here, bearing, keep_m) = (walk.here, walk.bearing(), walk.body.keep_m());
        let speed = velocity.norm();
        if speed < STANDING_MPS {
            self.forget(trolley);
            standing.extend_from_slice(seen);
            return;
        }
        let slower = speed < walk.speed_mps - OVERTAKE_MPS;
        let along = velocity.dot(&bearing);
        let was = self.trolleys.contains(&trolley);
        let overtaken = slower
            && if was {
                let way = velocity / speed;
                seen.iter().any(|p| (p - here).dot(&way) > -keep_m)
            } else {
                along >= OVERTAKE_COS * speed && seen.iter().any(|p| (p - here).dot(&bearing) > 0.0)
            };
        if overtaken != was {
            if overtaken {
                self.trolleys.push(trolley);
            } else {
                self.forget(trolley);
            }
        }
        if overtaken || speed < CREEPING_MPS {
            for k in 0..=OVERTAKE_STEPS {
                let t = OVERTAKE_AHEAD_S * k as Real / OVERTAKE_STEPS as Real;
                standing.extend(seen.iter().map(|p| p + velocity * t));
            }
        }
    }

    /// Ends any overtake of trolley `trolley` (one out of sight).
    pub fn forget(&mut self, trolley: u32) {
        self.trolleys.retain(|&t| t != trolley);
    }
}

/// The bodies involved: the walker's, a trolley's, and the room a walker keeps between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// The walker's footprint [m].
    pub person_radius_m: Real,
    /// A trolley's footprint [m].
    pub trolley_radius_m: Real,
    /// What a walker keeps between its footprint and a standing trolley's [m].
    pub comfort_m: Real,
}

impl Body {
    /// The centre distance a walker keeps from a standing trolley [m]:
    /// `trolley_radius_m + person_radius_m + comfort_m`.
    pub fn keep_m(&self) -> Real {
        self.trolley_radius_m + self.person_radius_m + self.comfort_m
    }

    /// Distance between a walker's footprint at `walker` and a trolley's at `trolley` [m]
    /// (negative where they overlap).
    pub fn gap_m(&self, walker: Point2<Real>, trolley: Point2<Real>) -> Real {
        (walker - trolley).norm() - self.trolley_radius_m - self.person_radius_m
    }
}

/// How to get past the standing trolleys to the next waypoint.
#[derive(Debug, Clone, PartialEq)]
pub enum Detour {
    /// None stands in the way: walk straight on.
    Clear,
    /// Walk through `via` first, then on along the route without its first `skip` waypoints
    /// (1 when the next waypoint itself is too close to a standing trolley: `via` ends beside
    /// it, as near as the comfort distance allows).
    Round {
        /// Detour points, in walking order [m].
        via: Vec<Point2<Real>>,
        /// Route waypoints the detour replaces (0 or 1).
        skip: usize,
    },
    /// No room on either side: wait.
    Blocked,
}

/// Distance from `p` to the segment `ab` [m].
pub fn point_segment_distance(p: Point2<Real>, a: Point2<Real>, b: Point2<Real>) -> Real {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 <= Real::EPSILON {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// Whether walking straight from `here` to `to` keeps the centre distance `keep_m` from every
/// point of `standing` — or, from one the walker is closer to already, comes no closer.
pub fn way_clear(
    here: Point2<Real>,
    to: Point2<Real>,
    standing: &[Point2<Real>],
    keep_m: Real,
) -> bool {
    standing.iter().all(|&c| clear_of(here, to, c, keep_m))
}

fn clear_of(here: Point2<Real>, to: Point2<Real>, c: Point2<Real>, keep_m: Real) -> bool {
    let need = keep_m.min((c - here).norm() - EPS_M);
    point_segment_distance(c, here, to) >= need
}

/// How far the walker can walk from `here` straight towards `to` before it would come closer
/// than `keep_m` to a point of `standing` (or, to one it is closer to already, any closer) [m].
///
/// # Formula
/// ```text
/// |w + s·û|² = keep²,  w = here − c,  û = (to − here)/|to − here|
/// s₁ = −(w·û) − √((w·û)² − |w|² + keep²)     the first time the walker would come that close
/// ```
fn reach(here: Point2<Real>, to: Point2<Real>, standing: &[Point2<Real>], keep_m: Real) -> Real {
    let d = to - here;
    let len = d.norm();
    if len < EPS_M {
        return 0.0;
    }
    let u = d / len;
    let mut best = len;
    for &c in standing {
        let w = here - c;
        let b = w.dot(&u);
        let inside = w.norm_squared() - keep_m * keep_m;
        if b >= 0.0 {
            continue; // walking away from it
        }
        if inside <= 0.0 {
            return 0.0; // closer already, and walking towards it
        }
        let disc = b * b - inside;
        if disc >= 0.0 {
            best = best.min(-b - disc.sqrt() - 1e-3);
        }
    }
    best.max(0.0)
}

/// The way past the standing trolleys (`standing`: their centres, a device-driven one's trail
/// too) from `here` to `route[0]` on `floor`, for `body`.
///
/// The trolley that stands first in the way is taken with every trolley standing less than
/// two rings from it, and from those, and so on (no room to pass between them): the group. Its
/// rings (`keep_m` + 2 cm round each centre, as circumscribed 16-gons) have a convex hull, and a
/// way round goes from `here` to a corner of it (a tangent or one of the nearest), along it in
/// either direction, and off it to the waypoint (or, when the waypoint lies inside the hull,
/// to the one after it; when it is the last, the walk ends on the hull beside it). The shortest
/// of these that keeps `keep_m` from every standing trolley (from one closer already: comes no
/// closer) and the walker's radius from every shelf and wall wins. When none does, the trolleys
/// standing in their ways join the group and it is tried again (up to three times); then
/// [`Detour::Blocked`].
///
/// Every hull edge keeps the ring's radius from the centres it was built round: a 16-gon's
/// corners stand at `ring / cos(π/16)`, so the middle of each edge is at `ring` (hand-worked:
/// `keep 0.9 m → ring 0.92 m → corners at 0.938 m`).
pub fn detour(
    floor: &StaticWorld,
    body: &Body,
    here: Point2<Real>,
    route: &[Point2<Real>],
    standing: &[Point2<Real>],
) -> Detour {
    let Some(&to) = route.first() else {
        return Detour::Clear;
    };
    let keep = body.keep_m();
    if way_clear(here, to, standing, keep) {
        return Detour::Clear;
    }
    let along = |c: &Point2<Real>| {
        let d = to - here;
        (c - here).dot(&d) / d.norm_squared().max(Real::EPSILON)
    };
    let Some(first) = standing
        .iter()
        .copied()
        .filter(|&c| !clear_of(here, to, c, keep))
        .min_by(|a, b| along(a).total_cmp(&along(b)))
    else {
        return Detour::Clear;
    };
    let ring = keep + RING_SLACK_M;
    let mut group = vec![first];
    grow(&mut group, standing, 2.0 * ring);
    let ways = Ways {
        floor,
        body,
        standing,
        keep,
    };
    for _ in 0..=GROW_ROUNDS {
        let hull = hull_of_rings(&group, ring);
        let mut blockers = Vec::new();
        if let Some(d) = ways.best(here, route, &hull, &mut blockers) {
            return d;
        }
        let before = group.len();
        for b in blockers {
            if !group.contains(&b) {
                group.push(b);
            }
        }
        if group.len() == before {
            break;
        }
        grow(&mut group, standing, 2.0 * ring);
    }
    Detour::Blocked
}

/// Adds to `group` every point of `standing` closer than `link_m` to one in it, transitively.
fn grow(group: &mut Vec<Point2<Real>>, standing: &[Point2<Real>], link_m: Real) {
    let mut i = 0;
    while i < group.len() {
        let g = group[i];
        for &c in standing {
            if (c - g).norm() < link_m && !group.contains(&c) {
                group.push(c);
            }
        }
        i += 1;
    }
}

/// The convex hull (counter-clockwise) of the circumscribed `RING_CORNERS`-gons of radius
/// `ring_m` round every centre.
fn hull_of_rings(centres: &[Point2<Real>], ring_m: Real) -> Vec<Point2<Real>> {
    let half = std::f32::consts::PI / RING_CORNERS as Real;
    let r = ring_m / half.cos();
    let mut pts: Vec<Point2<Real>> = centres
        .iter()
        .flat_map(|c| {
            (0..RING_CORNERS).map(move |k| {
                let a = 2.0 * half * k as Real;
                c + Vector2::new(a.cos(), a.sin()) * r
            })
        })
        .collect();
    convex_hull(&mut pts)
}

fn cross(o: Point2<Real>, a: Point2<Real>, b: Point2<Real>) -> Real {
    (a - o).perp(&(b - o))
}

/// Andrew's monotone chain: the hull of `pts`, counter-clockwise, without collinear points.
fn convex_hull(pts: &mut [Point2<Real>]) -> Vec<Point2<Real>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let mut hull: Vec<Point2<Real>> = Vec::with_capacity(pts.len() + 1);
    for pass in 0..2 {
        let start = hull.len();
        let push = |p: Point2<Real>, hull: &mut Vec<Point2<Real>>| {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        };
        if pass == 0 {
            for &p in pts.iter() {
                push(p, &mut hull);
            }
        } else {
            for &p in pts.iter().rev() {
                push(p, &mut hull);
            }
        }
        hull.pop();
    }
    hull
}

/// Whether `p` lies inside the counter-clockwise convex `hull`, more than `EPS_M` from its
/// boundary.
fn strictly_inside(hull: &[Point2<Real>], p: Point2<Real>) -> bool {
    let n = hull.len();
    n >= 3
        && (0..n).all(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % n]);
            cross(a, b, p) > EPS_M * (b - a).norm()
        })
}

/// The corners of `hull` where lines from `p` (outside it, or on it) touch it.
fn tangents(hull: &[Point2<Real>], p: Point2<Real>) -> Vec<usize> {
    let centre = hull.iter().fold(Vector2::zeros(), |s, q| s + q.coords) / hull.len() as Real;
    let r = Point2::from(centre) - p;
    if r.norm() < EPS_M {
        return Vec::new();
    }
    let (mut lo, mut hi) = ((Real::INFINITY, None), (Real::NEG_INFINITY, None));
    for (i, q) in hull.iter().enumerate() {
        let d = q - p;
        if d.norm() < EPS_M {
            continue;
        }
        let a = r.perp(&d).atan2(r.dot(&d));
        if a < lo.0 {
            lo = (a, Some(i));
        }
        if a > hi.0 {
            hi = (a, Some(i));
        }
    }
    lo.1.into_iter().chain(hi.1).collect()
}

/// The `k` corners of `hull` nearest `p`.
fn nearest(hull: &[Point2<Real>], p: Point2<Real>, k: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..hull.len()).collect();
    idx.sort_by(|&a, &b| (hull[a] - p).norm().total_cmp(&(hull[b] - p).norm()));
    idx.truncate(k);
    idx
}

/// Where the ways round may start (or end) from `p`: its tangents when it is outside the hull,
/// and its nearest corners.
fn ends(hull: &[Point2<Real>], p: Point2<Real>) -> Vec<usize> {
    let mut out = if strictly_inside(hull, p) {
        Vec::new()
    } else {
        tangents(hull, p)
    };
    for i in nearest(hull, p, NEAREST_CORNERS) {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

/// What a way round must keep clear of.
struct Ways<'a> {
    floor: &'a StaticWorld,
    body: &'a Body,
    standing: &'a [Point2<Real>],
    keep: Real,
}

impl Ways<'_> {
    /// Centre distance from `p` to the nearest shelf or wall [m] (exact this close).
    fn room(&self, p: Point2<Real>) -> Real {
        self.floor.clearance_near(p) + self.floor.radius_m()
    }

    /// Whether the walker may walk `a → b`: the standing trolleys kept at bay (those that are
    /// not go into `blockers`), and its disc clear of shelves and walls. A `loose` end (where
    /// it is, a route waypoint) needs only a little less room than it has.
    fn leg_ok(
        &self,
        a: Point2<Real>,
        b: Point2<Real>,
        loose: (bool, bool),
        blockers: &mut Vec<Point2<Real>>,
    ) -> bool {
        let mut ok = true;
        for &c in self.standing {
            if !clear_of(a, b, c, self.keep) {
                ok = false;
                if !blockers.contains(&c) {
                    blockers.push(c);
                }
            }
        }
        if !ok {
            return false;
        }
        let mut need = self.body.person_radius_m;
        if loose.0 {
            need = need.min(self.room(a) - 1e-3);
        }
        if loose.1 {
            need = need.min(self.room(b) - 1e-3);
        }
        self.floor.segment_clear(a, b, need.max(0.0))
    }

    /// The shortest valid way round `hull` from `here` to `route[0]` (see [`detour`]).
    fn best(
        &self,
        here: Point2<Real>,
        route: &[Point2<Real>],
        hull: &[Point2<Real>],
        blockers: &mut Vec<Point2<Real>>,
    ) -> Option<Detour> {
        let n = hull.len();
        if n < 3 {
            return None;
        }
        let to = route[0];
        // Where the way leaves the hull for, and what it skips.
        let (exits, end, skip) = if !strictly_inside(hull, to) {
            (ends(hull, to), Some(to), 0)
        } else if let Some(&next) = route.get(1) {
            let mut exits = nearest(hull, to, NEAREST_CORNERS);
            for i in ends(hull, next) {
                if !exits.contains(&i) {
                    exits.push(i);
                }
            }
            (exits, Some(next), 1)
        } else {
            (nearest(hull, to, NEAREST_CORNERS), None, 1)
        };
        let mut best: Option<(Real, Vec<Point2<Real>>)> = None;
        for &e in &ends(hull, here) {
            for &x in &exits {
                for dir in [1, n - 1] {
                    let mut via = vec![hull[e]];
                    let mut i = e;
                    while i != x {
                        i = (i + dir) % n;
                        via.push(hull[i]);
                    }
                    let mut cost = (via[0] - here).norm()
                        + via.windows(2).map(|w| (w[1] - w[0]).norm()).sum::<Real>();
                    cost += match end {
                        Some(p) => (p - via[via.len() - 1]).norm(),
                        // Ending beside the waypoint: the nearer the better.
                        None => 2.0 * (to - via[via.len() - 1]).norm(),
                    };
                    if best.as_ref().is_some_and(|(c, _)| *c <= cost) {
                        continue;
                    }
                    let ok = self.leg_ok(here, via[0], (true, false), blockers)
                        && via
                            .windows(2)
                            .all(|w| self.leg_ok(w[0], w[1], (false, false), blockers))
                        && end.is_none_or(|p| {
                            self.leg_ok(via[via.len() - 1], p, (false, true), blockers)
                        });
                    if ok {
                        best = Some((cost, via));
                    }
                }
            }
        }
        best.map(|(_, mut via)| {
            // Already on the first corner (walking round from the last detour).
            if via.len() > 1 && (via[0] - here).norm() < EPS_M {
                via.remove(0);
            }
            Detour::Round { via, skip }
        })
    }
}

/// One walker on its way: where it is, the route ahead and the detour it is walking.
#[derive(Debug, Clone)]
pub struct Walk {
    here: Point2<Real>,
    route: VecDeque<Point2<Real>>,
    via: VecDeque<Point2<Real>>,
    speed_mps: Real,
    /// Its pace now, up to `speed_mps` at [`START_MPS2`] [m/s].
    pace_mps: Real,
    body: Body,
    retry: u32,
    waited_s: Real,
}

/// What one step of a [`Walk`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stride {
    /// Where the walker is now [m].
    pub at: Point2<Real>,
    /// Its velocity now, for the planners that predict it: its pace along the way it goes on,
    /// zero when it waits or has arrived [m/s].
    pub velocity: Vector2<Real>,
    /// Whether it waits for a standing trolley it has no room to pass.
    pub waiting: bool,
}

impl Walk {
    /// A walk from a stand at `from` along `route` (the waypoints after `from`) at
    /// `speed_mps`.
    pub fn new(from: Point2<Real>, route: Vec<Point2<Real>>, speed_mps: Real, body: Body) -> Self {
        Self {
            here: from,
            route: route.into(),
            via: VecDeque::new(),
            speed_mps: speed_mps.max(0.0),
            pace_mps: 0.0,
            body,
            retry: 0,
            waited_s: 0.0,
        }
    }

    /// Where the walker is [m].
    pub fn here(&self) -> Point2<Real> {
        self.here
    }

    /// Whether it has arrived (at the route's end, or beside it when a trolley stands there).
    pub fn done(&self) -> bool {
        self.route.is_empty() && self.via.is_empty()
    }

    /// The way it means to go: the unit vector from where it is to its route's next waypoint,
    /// whatever detour it walks round a trolley now; zero once arrived.
    pub fn bearing(&self) -> Vector2<Real> {
        self.route
            .iter()
            .find_map(|w| (w - self.here).try_normalize(1e-6))
            .unwrap_or_else(Vector2::zeros)
    }

    /// How long it has been waiting without a step [s].
    pub fn waited_s(&self) -> Real {
        self.waited_s
    }

    /// Walks `dt_s` on `floor` among trolleys standing at `standing` (centres; moving ones are
    /// not given): `pace · dt_s` along the route, round the standing ones, or not at all when
    /// none leaves room (then it waits, looking for a way every few steps, and sets off from a
    /// stand again). The pace gains at most [`START_MPS2`] `· dt_s` a step, up to `speed_mps`.
    pub fn step(&mut self, floor: &StaticWorld, standing: &[Point2<Real>], dt_s: Real) -> Stride {
        let keep = self.body.keep_m();
        let dt_s = dt_s.max(0.0);
        let pace = (self.pace_mps + START_MPS2 * dt_s).min(self.speed_mps);
        let full = pace * dt_s;
        let mut budget = full;
        let mut waiting = false;
        for _ in 0..LEGS_PER_STEP {
            let Some(&target) = self.via.front().or(self.route.front()) else {
                break;
            };
            if budget <= 0.0 {
                break;
            }
            if way_clear(self.here, target, standing, keep) {
                self.retry = 0;
            } else {
                let round = if self.retry > 0 {
                    self.retry -= 1;
                    None
                } else {
                    Some(detour(
                        floor,
                        &self.body,
                        self.here,
                        self.route.make_contiguous(),
                        standing,
                    ))
                };
                match round {
                    Some(Detour::Round { via, skip }) => {
                        self.via = via.into();
                        self.route.drain(..skip.min(self.route.len()));
                        continue;
                    }
                    // On the limit: the way is as clear as a detour would make it.
                    Some(Detour::Clear) => {}
                    blocked => {
                        if blocked.is_some() {
                            self.retry = RETRY_STEPS;
                        }
                        // Up to the comfort distance, and wait there.
                        let can = reach(self.here, target, standing, keep).min(budget);
                        if let Some(u) = (target - self.here).try_normalize(EPS_M) {
                            self.here += u * can;
                        }
                        budget -= can;
                        waiting = budget > 0.0;
                        break;
                    }
                }
            }
            let d = target - self.here;
            let len = d.norm();
            if len <= budget {
                self.here = target;
                budget -= len;
                if self.via.pop_front().is_none() {
                    self.route.pop_front();
                }
            } else {
                self.here += d * (budget / len);
                budget = 0.0;
            }
        }
        if waiting {
            self.waited_s += dt_s;
        } else if budget < full {
            self.waited_s = 0.0;
        }
        self.pace_mps = if waiting || budget >= full { 0.0 } else { pace };
        let on = self
            .via
            .front()
            .or(self.route.front())
            .and_then(|t| (t - self.here).try_normalize(EPS_M));
        let velocity = match on {
            Some(u) if !waiting => u * self.pace_mps,
            _ => Vector2::zeros(),
        };
        Stride {
            at: self.here,
            velocity,
            waiting,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::shape::{Obstacle, PolygonShape};
    use crate::planner::PlannerConfig;

    const BODY: Body = Body {
        person_radius_m: 0.3,
        trolley_radius_m: 0.25,
        comfort_m: 0.35,
    };

    fn p(x: Real, y: Real) -> Point2<Real> {
        Point2::new(x, y)
    }

    fn shelf(x0: Real, y0: Real, x1: Real, y1: Real) -> Obstacle {
        let c = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
        Obstacle::Polygon(PolygonShape::new(&c).unwrap())
    }

    /// A 20 × 20 m floor with `shelves`, for trolleys of 0.25 m.
    fn floor(shelves: Vec<Obstacle>) -> StaticWorld {
        StaticWorld::new(
            p(0.0, 0.0),
            p(20.0, 20.0),
            shelves,
            0.25,
            &PlannerConfig::default(),
        )
    }

    /// The polyline `from → via… → then`.
    fn way(
        from: Point2<Real>,
        via: &[Point2<Real>],
        then: Option<Point2<Real>>,
    ) -> Vec<Point2<Real>> {
        std::iter::once(from)
            .chain(via.iter().copied())
            .chain(then)
            .collect()
    }

    /// The smallest footprint gap between a walker on `way` and a trolley at `c` [m].
    fn closest_gap(way: &[Point2<Real>], c: Point2<Real>) -> Real {
        way.windows(2)
            .map(|w| point_segment_distance(c, w[0], w[1]))
            .fold(Real::INFINITY, Real::min)
            - BODY.trolley_radius_m
            - BODY.person_radius_m
    }

    fn length(way: &[Point2<Real>]) -> Real {
        way.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }

    #[test]
    fn the_kept_distance_is_both_radii_and_the_comfort() {
        // 0.25 + 0.3 + 0.35 = 0.9 m between centres; footprints 0.35 m apart there.
        assert!((BODY.keep_m() - 0.9).abs() < 1e-6);
        assert!((BODY.gap_m(p(0.9, 0.0), p(0.0, 0.0)) - 0.35).abs() < 1e-6);
    }

    #[test]
    fn a_way_is_clear_when_it_keeps_the_distance_or_comes_no_closer() {
        let c = [p(10.0, 10.0)];
        assert!(way_clear(p(8.0, 5.0), p(8.0, 15.0), &c, 0.9), "2 m off");
        assert!(
            !way_clear(p(10.5, 5.0), p(10.5, 15.0), &c, 0.9),
            "0.5 m off"
        );
        // Already 0.6 m from it: away or across, not towards.
        assert!(way_clear(p(10.0, 10.6), p(10.0, 15.0), &c, 0.9));
        assert!(way_clear(p(10.0, 10.6), p(12.0, 10.6), &c, 0.9));
        assert!(!way_clear(p(10.0, 10.6), p(10.0, 5.0), &c, 0.9));
    }

    #[test]
    fn nothing_standing_in_the_way_needs_no_detour() {
        let f = floor(Vec::new());
        let route = [p(10.0, 15.0)];
        assert_eq!(detour(&f, &BODY, p(10.0, 5.0), &route, &[]), Detour::Clear);
        assert_eq!(
            detour(&f, &BODY, p(10.0, 5.0), &route, &[p(12.0, 10.0)]),
            Detour::Clear
        );
    }

    #[test]
    fn a_standing_trolley_on_the_straight_way_is_gone_round_at_the_comfort_distance() {
        let f = floor(Vec::new());
        let (from, to, c) = (p(10.0, 5.0), p(10.0, 15.0), p(10.0, 10.0));
        let Detour::Round { via, skip } = detour(&f, &BODY, from, &[to], &[c]) else {
            panic!("no detour");
        };
        assert_eq!(skip, 0);
        let w = way(from, &via, Some(to));
        let gap = closest_gap(&w, c);
        // The ring is 2 cm beyond the kept 0.9 m: the footprints stay 0.37 m apart.
        assert!(gap >= BODY.comfort_m, "{gap} m: {w:?}");
        assert!(gap < BODY.comfort_m + 0.05, "a tight detour: {gap} m");
        // Round one side, a little longer than the straight way (10 m).
        let side = via[0].x - 10.0;
        assert!(via.iter().all(|v| (v.x - 10.0) * side > 0.0), "{via:?}");
        assert!(length(&w) < 10.5, "{} m: {w:?}", length(&w));
    }

    #[test]
    fn the_side_with_a_shelf_is_not_taken() {
        // A shelf 0.4 m left of the trolley's footprint (x ≤ 9.35): no room for the walker's
        // disc between them; the detour goes right. Mirrored, it goes left.
        for (left, shelf_box) in [
            (true, shelf(7.0, 7.0, 9.35, 13.0)),
            (false, shelf(10.65, 7.0, 13.0, 13.0)),
        ] {
            let f = floor(vec![shelf_box]);
            let (from, to, c) = (p(10.0, 5.0), p(10.0, 15.0), p(10.0, 10.0));
            let Detour::Round { via, .. } = detour(&f, &BODY, from, &[to], &[c]) else {
                panic!("no detour");
            };
            let w = way(from, &via, Some(to));
            assert!(
                via.iter()
                    .all(|v| if left { v.x > 10.0 } else { v.x < 10.0 }),
                "shelf {}: {via:?}",
                if left { "left" } else { "right" }
            );
            assert!(closest_gap(&w, c) >= BODY.comfort_m);
            for s in w.windows(2) {
                assert!(f.segment_clear(s[0], s[1], BODY.person_radius_m), "{s:?}");
            }
        }
    }

    #[test]
    fn a_trolley_filling_an_aisle_leaves_no_way_round() {
        // An aisle 1.6 m wide (x 9.2–10.8), the trolley in its middle: 0.55 m either side.
        let f = floor(vec![
            shelf(5.0, 5.0, 9.2, 15.0),
            shelf(10.8, 5.0, 15.0, 15.0),
        ]);
        let (from, to, c) = (p(10.0, 3.0), p(10.0, 17.0), p(10.0, 10.0));
        assert_eq!(detour(&f, &BODY, from, &[to], &[c]), Detour::Blocked);
        // In 20.1 s the walker walks up to the comfort distance (6.1 m: 6.43 s, a third of a
        // second of it lost getting up to speed), waits there (13.67 s), and sets off from a
        // stand once the trolley is gone (found by the 30-device test: a shopper boxed in by
        // trolleys set off for one tick at a time, a whole 1 m/s stride out of a standstill
        // each time, at a trolley passing 0.37 m away).
        let mut walk = Walk::new(from, vec![to], 1.0, BODY);
        let mut s = walk.step(&f, &[c], 0.1);
        for _ in 0..200 {
            s = walk.step(&f, &[c], 0.1);
            assert!(BODY.gap_m(s.at, c) >= BODY.comfort_m, "{:?}", s.at);
        }
        assert!(s.waiting && s.velocity == Vector2::zeros());
        assert!(BODY.gap_m(s.at, c) < BODY.comfort_m + 0.01, "{:?}", s.at);
        assert!(
            (walk.waited_s() - 13.67).abs() < 0.15,
            "{}",
            walk.waited_s()
        );
        let before = walk.here();
        let s = walk.step(&f, &[], 0.1);
        assert!(!s.waiting && (s.velocity.norm() - 0.15).abs() < 1e-5);
        assert!(((s.at - before).norm() - 0.015).abs() < 1e-5, "{:?}", s.at);
    }

    #[test]
    fn a_row_of_trolleys_too_close_to_pass_between_is_gone_round_as_one() {
        let f = floor(Vec::new());
        // 1.5 m apart: 1.0 m between footprints, less than a walker's 0.6 m and the comfort
        // distance each side.
        let row = [p(8.5, 10.0), p(10.0, 10.0), p(11.5, 10.0)];
        let (from, to) = (p(10.0, 5.0), p(10.0, 15.0));
        let Detour::Round { via, .. } = detour(&f, &BODY, from, &[to], &row) else {
            panic!("no detour");
        };
        let w = way(from, &via, Some(to));
        for c in row {
            assert!(closest_gap(&w, c) >= BODY.comfort_m, "{c:?}: {w:?}");
        }
        assert!(
            via.iter().all(|v| (v.x - 10.0).abs() > 1.5),
            "round the end: {via:?}"
        );
    }

    #[test]
    fn a_walker_a_trolley_stopped_beside_never_walks_closer_to_it() {
        let f = floor(Vec::new());
        // It came to a stand 0.6 m ahead of the walker (centres), across its way.
        let (from, to, c) = (p(10.0, 10.0), p(10.0, 15.0), p(10.0, 10.6));
        let Detour::Round { via, .. } = detour(&f, &BODY, from, &[to], &[c]) else {
            panic!("no detour");
        };
        let w = way(from, &via, Some(to));
        assert!(point_segment_distance(c, w[0], w[1]) >= 0.6 - 1e-3, "{w:?}");
        for s in w[1..].windows(2) {
            assert!(
                point_segment_distance(c, s[0], s[1]) >= BODY.keep_m(),
                "{s:?}"
            );
        }
    }

    #[test]
    fn a_last_waypoint_beside_a_standing_trolley_is_reached_as_near_as_comfort_allows() {
        let f = floor(Vec::new());
        let (from, to, c) = (p(10.0, 5.0), p(10.0, 10.0), p(10.0, 10.3));
        let Detour::Round { via, skip } = detour(&f, &BODY, from, &[to], &[c]) else {
            panic!("no detour");
        };
        assert_eq!(skip, 1);
        let end = via[via.len() - 1];
        assert!(closest_gap(&way(from, &via, None), c) >= BODY.comfort_m);
        assert!((end - to).norm() < 1.0, "ends beside the goal: {end:?}");
        let mut walk = Walk::new(from, vec![to], 1.0, BODY);
        for _ in 0..200 {
            walk.step(&f, &[c], 0.1);
        }
        assert!(walk.done() && (walk.here() - end).norm() < 1e-3);
    }

    #[test]
    fn a_walk_gets_up_to_its_speed_and_keeps_it_and_the_comfort_distance() {
        let f = floor(vec![shelf(7.0, 7.0, 9.35, 13.0)]);
        let (from, to, c) = (p(10.0, 5.0), p(10.0, 15.0), p(10.0, 10.0));
        let mut walk = Walk::new(from, vec![to], 1.5, BODY);
        let mut last = from;
        let mut steps = 0;
        while !walk.done() {
            let s = walk.step(&f, &[c], 0.1);
            steps += 1;
            assert!(steps < 200, "never arrives");
            assert!(!s.waiting);
            assert!(BODY.gap_m(s.at, c) >= BODY.comfort_m, "{:?}", s.at);
            if !walk.done() {
                // 0.15 m/s more every step from a stand, then a whole stride every step
                // (corners are cut inside one only by their chord).
                let pace = (0.15 * steps as Real).min(1.5);
                assert!(
                    (s.at - last).norm() > pace * 0.1 - 0.01,
                    "step {steps}: {:?} → {:?}",
                    last,
                    s.at
                );
                assert!((s.velocity.norm() - pace).abs() < 1e-4, "step {steps}");
            }
            last = s.at;
        }
        assert_eq!(walk.here(), to);
        // Moving trolleys are not given to the walk: it walks straight through where they are,
        // setting off at 0.15 m/s, 1.5 cm in its first tenth of a second.
        let mut walk = Walk::new(from, vec![to], 1.5, BODY);
        let s = walk.step(&f, &[], 0.1);
        assert!((s.at - p(10.0, 5.015)).norm() < 1e-4 && (s.velocity.y - 0.15).abs() < 1e-4);
    }

    #[test]
    fn a_trolley_is_walked_round_while_it_stands_creeps_or_is_being_overtaken() {
        let (here, north, keep) = (p(10.0, 10.0), Vector2::new(0.0, 1.0), BODY.keep_m());
        let v = |vx: Real, vy: Real| Vector2::new(vx, vy);
        let places = |o: &mut Overtaking, bearing: Vector2<Real>, seen: &[Point2<Real>], vel| {
            // A walker at `here` at 1 m/s, its route going along `bearing` (none when zero).
            let route = (bearing != Vector2::zeros()).then(|| here + bearing * 5.0);
            let walk = Walk::new(here, route.into_iter().collect(), 1.0, BODY);
            let mut standing = Vec::new();
            o.walk_round(&mut standing, &walk, 7, seen, vel);
            standing
        };
        let round = |at: Point2<Real>, vel: Vector2<Real>| {
            !places(&mut Overtaking::default(), north, &[at], vel).is_empty()
        };
        // Standing: where it is, whichever way the walker goes.
        let mut o = Overtaking::default();
        assert_eq!(
            places(&mut o, north, &[p(10.0, 12.0)], v(0.0, 0.0)),
            [p(10.0, 12.0)]
        );
        let still = [p(9.0, 9.0), p(9.0, 8.9)];
        assert_eq!(
            places(&mut o, Vector2::zeros(), &still, v(0.04, 0.0)),
            still
        );
        // Creeping, whichever way: where it is seen and where it will be a second on, coming
        // at the walker and across its way too.
        let creeping = places(&mut o, Vector2::zeros(), &still, v(0.2, 0.0));
        assert_eq!(creeping.len(), 2 * (OVERTAKE_STEPS + 1));
        assert!(creeping.contains(&still[0]) && creeping.contains(&still[1]));
        assert!(creeping.iter().any(|c| (c - p(9.2, 8.9)).norm() < 1e-9));
        assert!(round(p(10.0, 12.0), v(0.0, -0.45)));
        assert!(round(p(9.0, 10.5), v(0.4, -0.1)));
        // Ahead on the walker's way, going that way slower: walked round where it is seen and
        // where it will be a second on.
        let ahead = places(&mut o, north, &[p(10.0, 11.0)], v(0.0, 0.6));
        assert_eq!(ahead.len(), OVERTAKE_STEPS + 1);
        assert_eq!(ahead.first(), Some(&p(10.0, 11.0)));
        assert!((ahead.last().unwrap() - p(10.0, 11.6)).norm() < 1e-9);
        // Level beside or just passed but not seen before: not one being overtaken.
        assert!(!round(p(9.1, 10.0), v(0.0, 0.6)));
        // Once overtaken: still while level, just passed, and after the walker has turned
        // across the trolley's way, until it is past it by the kept distance.
        for at in [p(9.1, 10.0), p(9.1, 9.2), p(9.1, 10.0 - keep + 0.01)] {
            assert!(
                !places(&mut o, north, &[at], v(0.0, 0.6)).is_empty(),
                "{at:?}"
            );
        }
        let west = Vector2::new(-1.0, 0.0);
        assert!(!places(&mut o, west, &[p(10.5, 9.5)], v(0.0, 0.6)).is_empty());
        let seen = [p(9.1, 10.0 - keep - 0.01), p(9.1, 9.5)];
        assert_eq!(
            places(&mut o, north, &seen, v(0.0, 0.6)).len(),
            2 * (OVERTAKE_STEPS + 1)
        );
        assert!(places(&mut o, north, &[p(9.1, 10.0 - keep - 0.01)], v(0.0, 0.6)).is_empty());
        // Over: seen level again, it is not overtaken again.
        assert!(places(&mut o, north, &[p(9.1, 10.0)], v(0.0, 0.6)).is_empty());
        // One that speeds up to the walker's pace ends the overtake; so does losing sight of it.
        assert!(!places(&mut o, north, &[p(10.0, 11.0)], v(0.0, 0.6)).is_empty());
        assert!(places(&mut o, north, &[p(10.0, 11.0)], v(0.0, 0.95)).is_empty());
        assert!(places(&mut o, north, &[p(10.0, 10.5)], v(0.0, 0.6)).len() > 1);
        o.forget(7);
        assert!(places(&mut o, north, &[p(9.1, 10.0)], v(0.0, 0.6)).is_empty());
        // One that comes to a stand is walked round as standing, and its overtake is over: set
        // off again level beside the walker, it is not one being overtaken.
        assert!(!places(&mut o, north, &[p(10.0, 11.0)], v(0.0, 0.6)).is_empty());
        assert_eq!(
            places(&mut o, north, &[p(9.1, 10.0)], v(0.0, 0.0)),
            [p(9.1, 10.0)]
        );
        assert!(places(&mut o, north, &[p(9.1, 10.0)], v(0.0, 0.6)).is_empty());
        // Coming at the walker, crossing its way (turning off at 54°), or as fast as it, at
        // speed: the trolley's planner's business.
        assert!(!round(p(10.0, 12.0), v(0.0, -0.6)));
        assert!(!round(p(9.0, 10.5), v(0.6, 0.0)));
        assert!(!round(p(9.0, 10.5), v(0.476, 0.35)));
        assert!(round(p(9.0, 10.5), v(0.2, 0.55)));
        assert!(!round(p(10.0, 11.0), v(0.0, 0.95)));
        // A walker with nowhere to go overtakes nothing (but still goes round a creeper).
        let mut o = Overtaking::default();
        assert!(places(&mut o, Vector2::zeros(), &[p(10.0, 11.0)], v(0.0, 0.6)).is_empty());
    }

    /// The smallest footprint gap, on true positions, between a walker at 1.0 m/s going along
    /// `route` from `from`, and a trolley whose velocity at each tick is `drive(t_s)`, driving
    /// on whatever the walker does (no planner giving way), from `trolley`. The walker sees the
    /// trolley as the live store shows it: at its waypoint, 0.2 s ahead of where it is, and at
    /// its last pose, 0.15 s behind.
    fn gap_walking(
        from: Point2<Real>,
        route: Vec<Point2<Real>>,
        mut trolley: Point2<Real>,
        drive: impl Fn(Real) -> Vector2<Real>,
    ) -> Real {
        let f = floor(vec![]);
        let mut walk = Walk::new(from, route, 1.0, BODY);
        let (mut overtaking, mut gap) = (Overtaking::default(), Real::INFINITY);
        for k in 0..400 {
            let v = drive(k as Real * 0.1);
            let seen = [trolley + v * 0.2, trolley - v * 0.15];
            let mut standing = Vec::new();
            overtaking.walk_round(&mut standing, &walk, 1, &seen, v);
            let s = walk.step(&f, &standing, 0.1);
            trolley += v * 0.1;
            gap = gap.min(BODY.gap_m(s.at, trolley));
            if walk.done() {
                break;
            }
        }
        assert!(walk.done(), "the walker never arrived");
        gap
    }

    #[test]
    fn a_walker_overtaking_a_slow_trolley_goes_on_round_it_before_turning_across_its_way() {
        // Turning either way, from just past the trolley to well beyond where it is overtaken,
        // a creeping trolley and one at 0.7 m/s. Going round one at 0.4 m/s only where it
        // stood each tick came within 0.104 m of it (turning 7.25 m on); dropping it once
        // level, within 0.213 m. Between the two, at 0.5–0.6 m/s, the walker is past the
        // trolley by the kept distance only just before its turn, and crossing its way comes
        // within 0.18 m of one that drives on blind: there the trolley's planner brakes for
        // the person crossing ahead, as it does for anyone in its way.
        for speed in [0.4, 0.7] {
            for i in 0..25 {
                for to_x in [4.0, 16.0] {
                    let turn_m = 2.0 + 0.25 * i as Real;
                    let route = vec![p(10.0, 4.0 + turn_m), p(to_x, 4.0 + turn_m)];
                    let v = Vector2::new(0.0, speed);
                    let gap = gap_walking(p(10.0, 1.0), route, p(10.0, 4.0), |_| v);
                    assert!(
                        gap >= BODY.comfort_m - 0.05,
                        "{speed} m/s, turn at {turn_m} m towards x {to_x}: gap {gap:.3} m"
                    );
                }
            }
        }
    }

    #[test]
    fn a_walker_goes_round_a_trolley_creeping_across_or_at_its_way() {
        // A walker going east at 1 m/s; a trolley creeping at 0.32–0.48 m/s from 45° to 180°
        // off the walker's heading, timed to meet the walker's straight way anywhere from
        // 1.5 s before to 1.5 s after the walker gets there. Walking on past anything that
        // moved at 0.3 m/s or more met one at 0.33 m/s, boxed in by a lane wall, 0.02 m deep
        // (CI); going round a creeping one only where it stood each tick cut back in front of
        // it, 0.163 m from it (0.32 m/s at 45°).
        let (from, to) = (p(4.0, 10.0), p(16.0, 10.0));
        for speed in [0.32, 0.4, 0.48] {
            for deg in [45.0, 90.0, 106.0, 135.0, 180.0] {
                for lead_s in [-1.5, -0.75, 0.0, 0.75, 1.5] {
                    let a = (deg as Real).to_radians();
                    let v = Vector2::new(a.cos(), a.sin()) * speed;
                    // It creeps for 2 s, through (10, 10) 1 s in, when the walker gets there
                    // (6 s on) plus `lead_s`, and stands before and after.
                    let start = p(10.0, 10.0) - v;
                    let (go, stop) = (5.0 + lead_s, 7.0 + lead_s);
                    let drive = |t: Real| {
                        if (go..stop).contains(&t) {
                            v
                        } else {
                            Vector2::zeros()
                        }
                    };
                    let gap = gap_walking(from, vec![to], start, drive);
                    assert!(
                        gap >= BODY.comfort_m - 0.05,
                        "{speed} m/s at {deg}°, {lead_s} s: gap {gap:.3} m"
                    );
                }
            }
        }
    }

    #[test]
    fn this_module_stays_pure() {
        let code = include_str!("walkers.rs");
        let code = code.split("#[cfg(test)]").next().unwrap_or_default();
        for word in ["tokio", "sqlx", "axum", "std::fs", "std::net"] {
            assert!(!code.contains(&format!("use {word}")), "{word}");
        }
    }
}
