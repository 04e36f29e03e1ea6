//! What the planner sees: the static floor (prepared once: obstacles, spatial index, wall groups,
//! route graph) and the moving obstacles of the current tick.
//!
//! The live store builds one [`StaticWorld`] per map and, every tick, a slice of
//! [`MovingObstacle`]s from the trolleys' poses and the sensors; [`WorldView`] pairs the two.

use nalgebra::{Point2, Vector2};
use parry2d::bounding_volume::Aabb;

use super::config::PlannerConfig;
use super::route::{Floor, RouteGraph};
use super::scenario::ObstacleKind;
use crate::geometry::Real;
use crate::geometry::index::GridIndex;
use crate::geometry::shape::{Obstacle, Surface};
use crate::geometry::store_map::{MapError, StoreMap, inside_box_distance};

/// The static floor, prepared for fast queries. Immutable once built; share it behind an `Arc`.
#[derive(Debug, Clone)]
pub struct StaticWorld {
    min: Point2<Real>,
    max: Point2<Real>,
    obstacles: Vec<Obstacle>,
    /// Wall group of each obstacle (3.3.2): touching or near-touching obstacles share one.
    group: Vec<u32>,
    index: GridIndex,
    radius_m: Real,
    route: RouteGraph,
}

/// An obstacle that moves: its shape at offset zero, where it is now and where it is predicted
/// at the end of the step.
#[derive(Debug, Clone)]
pub struct MovingObstacle {
    /// The shape, untranslated.
    pub shape: Obstacle,
    /// Its translation now [m].
    pub now: Vector2<Real>,
    /// Its predicted translation at the end of the step [m].
    pub next: Vector2<Real>,
    /// Its velocity now [m/s].
    pub velocity: Vector2<Real>,
    /// Person or trolley.
    pub kind: ObstacleKind,
    /// Whether it brakes for what is ahead of it, as a trolley of the fleet does: its stop is
    /// then predicted as a braking one (see [`Self::braking`]); otherwise it goes on at its
    /// velocity.
    pub brakes: bool,
    center: Point2<Real>,
    bound_r: Real,
}

impl MovingObstacle {
    /// A moving obstacle at translation `now`, predicted at `next` after the step.
    pub fn new(
        shape: Obstacle,
        now: Vector2<Real>,
        next: Vector2<Real>,
        velocity: Vector2<Real>,
        kind: ObstacleKind,
    ) -> Self {
        let (center, bound_r) = shape.bounding_circle();
        Self {
            shape,
            now,
            next,
            velocity,
            kind,
            brakes: false,
            center,
            bound_r,
        }
    }

    /// The same obstacle, known to brake for what is in its way: a trolley of the fleet, whose
    /// own planner keeps its stop clear. Predicting it at constant velocity over a whole
    /// braking horizon had the trolley ahead flee from the one behind it, which brakes anyway.
    /// People are never assumed to brake.
    #[must_use]
    pub fn braking(mut self) -> Self {
        self.brakes = true;
        self
    }

    /// A sensed obstacle, predicted at constant velocity over a step of `dt_s`.
    pub fn sensed(
        shape: Obstacle,
        velocity: Vector2<Real>,
        kind: ObstacleKind,
        dt_s: Real,
    ) -> Self {
        Self::new(shape, Vector2::zeros(), velocity * dt_s, velocity, kind)
    }

    /// Surface seen from `p` with the obstacle at translation `at`.
    #[inline]
    pub fn surface_at(&self, p: Point2<Real>, at: Vector2<Real>) -> Surface {
        self.shape.surface(p - at)
    }

    /// The obstacle's bounding circle at translation `at`: centre [m] and radius [m] (exactly
    /// the obstacle for a disc).
    #[inline]
    pub fn bounding_circle_at(&self, at: Vector2<Real>) -> (Point2<Real>, Real) {
        (self.center + at, self.bound_r)
    }

    /// A lower bound of the distance from `p` to the obstacle at translation `at` [m] (cheap).
    #[inline]
    pub fn lower_bound(&self, p: Point2<Real>, at: Vector2<Real>) -> Real {
        (p - (self.center + at)).norm() - self.bound_r
    }
}

/// One tick's view of the world.
#[derive(Debug, Clone, Copy)]
pub struct WorldView<'a> {
    /// The floor.
    pub statics: &'a StaticWorld,
    /// People and other trolleys, now and predicted.
    pub moving: &'a [MovingObstacle],
}

impl Floor for StaticWorld {
    fn radius_m(&self) -> Real {
        self.radius_m
    }
    fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
    fn clearance_exact(&self, p: Point2<Real>) -> Real {
        StaticWorld::clearance_exact(self, p)
    }
    fn clearance_near(&self, p: Point2<Real>) -> Real {
        StaticWorld::clearance_near(self, p)
    }
    fn segment_clear(&self, a: Point2<Real>, b: Point2<Real>, need_m: Real) -> bool {
        StaticWorld::segment_clear(self, a, b, need_m)
    }
}

impl StaticWorld {
    /// Prepares a floor `[min, max]` with `obstacles` for a trolley of `radius_m`.
    pub fn new(
        min: Point2<Real>,
        max: Point2<Real>,
        obstacles: Vec<Obstacle>,
        radius_m: Real,
        cfg: &PlannerConfig,
    ) -> Self {
        let aabbs: Vec<Aabb> = obstacles.iter().map(Obstacle::aabb).collect();
        let group = wall_groups(&obstacles, &aabbs, 2.0 * radius_m + cfg.wall_group_gap_m);
        let reach = radius_m + cfg.influence_m.max(cfg.static_margin_m + 0.6);
        let index = GridIndex::build(Aabb::new(min, max), &aabbs, cfg.grid_cell_m, reach, |i| {
            group[i]
        });
        let mut world = Self {
            min,
            max,
            obstacles,
            group,
            index,
            radius_m,
            route: RouteGraph::default(),
        };
        world.route = RouteGraph::build(&world, cfg);
        world
    }

    /// Validates a store map and prepares it for trolleys of the map's radius.
    pub fn from_map(map: &StoreMap, cfg: &PlannerConfig) -> Result<Self, MapError> {
        let p = map.validate()?;
        Ok(Self::new(
            p.min,
            p.max,
            p.obstacles,
            map.trolley.radius_m,
            cfg,
        ))
    }

    /// Min corner of the bounds [m].
    pub fn min(&self) -> Point2<Real> {
        self.min
    }

    /// Max corner of the bounds [m].
    pub fn max(&self) -> Point2<Real> {
        self.max
    }

    /// The trolley radius the world was prepared for [m].
    pub fn radius_m(&self) -> Real {
        self.radius_m
    }

    /// The static obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Wall group of obstacle `i`.
    pub fn group_of(&self, i: usize) -> u32 {
        self.group[i]
    }

    /// The route graph over the inflated static map.
    pub fn route(&self) -> &RouteGraph {
        &self.route
    }

    /// Distance from the trolley's centre at `p` to the walls, minus the radius [m].
    #[inline]
    pub fn bounds_clearance(&self, p: Point2<Real>) -> Real {
        inside_box_distance(self.min, self.max, p) - self.radius_m
    }

    /// How far the spatial index looks [m] (centre distance).
    pub fn index_reach_m(&self) -> Real {
        self.index.reach_m()
    }

    /// Index entries near `p` (obstacle indices sorted by wall group).
    #[inline]
    pub fn near(&self, p: Point2<Real>) -> &[u32] {
        self.index.near(p)
    }

    /// Clearance of the trolley's disc at `p` from static obstacles and walls [m], exact up to
    /// the index reach; beyond it, a lower bound no smaller than the reach (cheap: for safety).
    #[inline]
    pub fn clearance_near(&self, p: Point2<Real>) -> Real {
        let mut best = self.index.reach_m() - self.radius_m;
        for &i in self.index.near(p) {
            best = best.min(self.obstacles[i as usize].distance(p) - self.radius_m);
        }
        best.min(self.bounds_clearance(p))
    }

    /// Exact clearance of the trolley's disc at `p` from static obstacles and walls [m];
    /// negative where they overlap.
    pub fn clearance_exact(&self, p: Point2<Real>) -> Real {
        let reach = self.index.reach_m() - self.radius_m;
        let near = self.clearance_near(p);
        if near < reach {
            return near;
        }
        self.obstacles
            .iter()
            .map(|o| o.distance(p) - self.radius_m)
            .fold(self.bounds_clearance(p), Real::min)
    }

    /// The nearest obstacle (index) at `p` and its clearance, if any lies within the reach.
    pub fn nearest(&self, p: Point2<Real>) -> Option<(usize, Real)> {
        self.index
            .near(p)
            .iter()
            .map(|&i| {
                (
                    i as usize,
                    self.obstacles[i as usize].distance(p) - self.radius_m,
                )
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Whether every point of the segment `ab` is at least `need_m` [m] from every static
    /// obstacle and wall (`need_m` is a centre distance: the trolley's radius plus a margin).
    pub fn segment_clear(&self, a: Point2<Real>, b: Point2<Real>, need_m: Real) -> bool {
        if inside_box_distance(self.min, self.max, a) < need_m
            || inside_box_distance(self.min, self.max, b) < need_m
        {
            return false;
        }
        let lo = Point2::new(a.x.min(b.x) - need_m, a.y.min(b.y) - need_m);
        let hi = Point2::new(a.x.max(b.x) + need_m, a.y.max(b.y) + need_m);
        for o in &self.obstacles {
            let bb = o.aabb();
            if bb.maxs.x < lo.x || bb.mins.x > hi.x || bb.maxs.y < lo.y || bb.mins.y > hi.y {
                continue;
            }
            if !slab_hits(
                a,
                b,
                bb.mins.coords.add_scalar(-need_m),
                bb.maxs.coords.add_scalar(need_m),
            ) {
                continue;
            }
            if o.segment_distance(a, b) < need_m {
                return false;
            }
        }
        true
    }
}

/// Whether the segment `ab` meets the box `[lo, hi]` (Liang–Barsky slab test).
fn slab_hits(a: Point2<Real>, b: Point2<Real>, lo: Vector2<Real>, hi: Vector2<Real>) -> bool {
    let d = b - a;
    let (mut t0, mut t1): (Real, Real) = (0.0, 1.0);
    for k in 0..2 {
        if d[k].abs() < 1e-12 {
            if a[k] < lo[k] || a[k] > hi[k] {
                return false;
            }
        } else {
            let inv = 1.0 / d[k];
            let (mut ta, mut tb) = ((lo[k] - a[k]) * inv, (hi[k] - a[k]) * inv);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Wall groups (report 3.3.2): obstacles closer to each other than `gap_m` — a gap the trolley
/// cannot pass — are one group (union–find over bounding-box neighbours).
fn wall_groups(obstacles: &[Obstacle], aabbs: &[Aabb], gap_m: Real) -> Vec<u32> {
    let n = obstacles.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (&aabbs[i], &aabbs[j]);
            if a.mins.x - gap_m > b.maxs.x
                || b.mins.x - gap_m > a.maxs.x
                || a.mins.y - gap_m > b.maxs.y
                || b.mins.y - gap_m > a.maxs.y
            {
                continue;
            }
            if shape_gap(&obstacles[i], &obstacles[j]) < gap_m {
                let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                parent[ri] = rj;
            }
        }
    }
    (0..n).map(|i| find(&mut parent, i) as u32).collect()
}

/// Distance between two obstacles' surfaces (0 when they touch or overlap) [m].
fn shape_gap(a: &Obstacle, b: &Obstacle) -> Real {
    use crate::geometry::shape::segment_segment_distance;
    match (a, b) {
        (Obstacle::Circle { center, ball }, other) | (other, Obstacle::Circle { center, ball }) => {
            (other.distance(*center) - ball.radius).max(0.0)
        }
        (Obstacle::Polygon(pa), Obstacle::Polygon(pb)) => {
            let (va, vb) = (pa.vertices(), pb.vertices());
            if pa.contains(vb[0]) || pb.contains(va[0]) {
                return 0.0;
            }
            let mut best = Real::INFINITY;
            for i in 0..va.len() {
                for j in 0..vb.len() {
                    best = best.min(segment_segment_distance(
                        va[i],
                        va[(i + 1) % va.len()],
                        vb[j],
                        vb[(j + 1) % vb.len()],
                    ));
                }
            }
            best
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::demo_store;

    #[test]
    fn demo_store_groups_touching_walls_and_routes_to_every_till() {
        let cfg = PlannerConfig::default();
        let map = demo_store();
        let w = StaticWorld::from_map(&map, &cfg).unwrap();
        // Lane walls are far apart (3.75 m): each is its own group, gondolas too; a lane's
        // north wall, its counter and the bagging shelf between them close the lane's east end
        // together, as one wall.
        let group = |id: &str| {
            let i = map.fixtures.iter().position(|f| f.id == id).unwrap();
            w.group_of(i)
        };
        for t in 1..=3 {
            let g = group(&format!("lane-{t}-north"));
            assert_eq!(group(&format!("counter-{t}")), g);
            assert_eq!(group(&format!("bagging-{t}")), g);
            assert_ne!(group(&format!("lane-{t}-south")), g);
        }
        let groups: std::collections::BTreeSet<u32> =
            (0..w.obstacles().len()).map(|i| w.group_of(i)).collect();
        assert_eq!(groups.len(), w.obstacles().len() - 2 * 3);
        let bay = Point2::new(2.5, 2.5);
        for t in &map.tills {
            let stop = Point2::new(t.stop[0], t.stop[1]);
            let route = w.route().route(&w, bay, stop).expect("till reachable");
            assert_eq!(route.last(), Some(&stop));
        }
    }

    #[test]
    fn touching_obstacles_form_one_wall_group() {
        let cfg = PlannerConfig::default();
        let obstacles = vec![
            Obstacle::rect(0.0, 0.0, 1.0, 1.0).unwrap(),
            Obstacle::rect(1.0, 0.0, 2.0, 1.0).unwrap(), // touches the first
            Obstacle::rect(2.3, 0.0, 3.0, 1.0).unwrap(), // 0.3 m gap: narrower than a trolley
            Obstacle::rect(5.0, 0.0, 6.0, 1.0).unwrap(), // far
        ];
        let w = StaticWorld::new(
            Point2::new(-1.0, -1.0),
            Point2::new(8.0, 3.0),
            obstacles,
            0.25,
            &cfg,
        );
        assert_eq!(w.group_of(0), w.group_of(1));
        assert_eq!(w.group_of(1), w.group_of(2));
        assert_ne!(w.group_of(2), w.group_of(3));
    }

    #[test]
    fn clearance_near_is_exact_below_the_reach() {
        let cfg = PlannerConfig::default();
        let obstacles = vec![Obstacle::circle([5.0, 5.0], 1.0).unwrap()];
        let w = StaticWorld::new(
            Point2::new(0.0, 0.0),
            Point2::new(10.0, 10.0),
            obstacles,
            0.25,
            &cfg,
        );
        let p = Point2::new(6.5, 5.0);
        assert!((w.clearance_near(p) - 0.25).abs() < 1e-5);
        assert!((w.clearance_exact(p) - 0.25).abs() < 1e-5);
        // Far from everything: the cheap query reports at least its reach, the exact one the wall.
        let far = Point2::new(9.0, 1.0);
        assert!((w.clearance_exact(far) - 0.75).abs() < 1e-5);
        assert!(w.clearance_near(far) >= 0.75 - 1e-5);
    }
}
