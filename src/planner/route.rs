//! The route guide: shortest routes over the static map inflated by the trolley's radius, on a
//! visibility graph whose nodes sit just outside every convex corner (and around every circle).
//!
//! The field follows the route's next visible waypoint, so a goal reachable on the static map is
//! reached even behind concave bays and through serpentine aisles, where a potential field alone
//! stalls. Rejected: a grid A* (paths hug cell centres and zig-zag, and its cost grows with the
//! floor's area rather than with its corners).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::{Point2, Vector2};

use super::config::PlannerConfig;
use crate::geometry::Real;
use crate::geometry::shape::Obstacle;

/// What the route guide asks of a static floor. [`super::StaticWorld`] is the one floor there
/// is; the trait lets the route guide sit below it (the world holds its route graph, so the
/// graph cannot name the world's type without a cycle).
pub trait Floor {
    /// The trolley radius the floor was prepared for [m].
    fn radius_m(&self) -> Real;
    /// The static obstacles.
    fn obstacles(&self) -> &[Obstacle];
    /// Exact clearance of the trolley's disc at `p` from obstacles and walls [m].
    fn clearance_exact(&self, p: Point2<Real>) -> Real;
    /// Clearance at `p`, exact up to the floor's index reach, a lower bound beyond it [m].
    fn clearance_near(&self, p: Point2<Real>) -> Real;
    /// Whether every point of `ab` is at least `need_m` (a centre distance) from every
    /// obstacle and wall [m].
    fn segment_clear(&self, a: Point2<Real>, b: Point2<Real>, need_m: Real) -> bool;
}

/// The visibility graph of a static map.
#[derive(Debug, Clone, Default)]
pub struct RouteGraph {
    nodes: Vec<Point2<Real>>,
    /// Neighbours and edge lengths [m], per node.
    adj: Vec<Vec<(u32, Real)>>,
    /// Centre distance every edge keeps from obstacles and walls [m].
    need_m: Real,
}

#[derive(PartialEq)]
struct Entry(Real, usize);
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0)
    }
}

fn rot90(v: Vector2<Real>) -> Vector2<Real> {
    Vector2::new(-v.y, v.x)
}

/// Candidate nodes just outside `o`'s convex corners, `off_m` from the surface.
fn corner_nodes(o: &Obstacle, off_m: Real, circle_nodes: usize, out: &mut Vec<Point2<Real>>) {
    match o {
        Obstacle::Circle { center, ball } => {
            let k = circle_nodes.max(4);
            let step = std::f32::consts::TAU / k as Real;
            let rr = (ball.radius + off_m) / (step / 2.0).cos();
            for i in 0..k {
                let a = step * i as Real;
                out.push(center + Vector2::new(a.cos(), a.sin()) * rr);
            }
        }
        Obstacle::Polygon(p) => {
            let v = p.vertices();
            let n = v.len();
            let s = if p.is_ccw() { 1.0 } else { -1.0 };
            for i in 0..n {
                let (prev, cur, next) = (v[(i + n - 1) % n], v[i], v[(i + 1) % n]);
                let (Some(d1), Some(d2)) = (
                    (cur - prev).try_normalize(1e-9),
                    (next - cur).try_normalize(1e-9),
                ) else {
                    continue;
                };
                if s * (d1.x * d2.y - d1.y * d2.x) <= 0.0 {
                    continue; // reflex (or straight) corner: never on a shortest route
                }
                // Outward normals (right of each edge for ccw).
                let (n1, n2) = (-rot90(d1) * s, -rot90(d2) * s);
                let c = 1.0 + n1.dot(&n2);
                if c > 0.5 {
                    out.push(cur + (n1 + n2) * (off_m / c));
                } else {
                    // Sharp corner: a miter would reach far out; cap it with two nodes.
                    out.push(cur + (n1 + d1) * off_m);
                    out.push(cur + (n2 - d2) * off_m);
                }
            }
        }
    }
}

impl RouteGraph {
    /// Builds the graph of `world` (its obstacles, walls and trolley radius).
    pub fn build(world: &impl Floor, cfg: &PlannerConfig) -> Self {
        let r = world.radius_m();
        let need = r + cfg.visibility_margin_m;
        let mut cand = Vec::new();
        for o in world.obstacles() {
            corner_nodes(o, r + cfg.node_margin_m, cfg.circle_nodes, &mut cand);
        }
        let nodes: Vec<Point2<Real>> = cand
            .into_iter()
            .filter(|&p| world.clearance_exact(p) >= cfg.visibility_margin_m)
            .collect();
        let mut adj = vec![Vec::new(); nodes.len()];
        for i in 0..nodes.len() {
            for j in i + 1..nodes.len() {
                if world.segment_clear(nodes[i], nodes[j], need) {
                    let d = (nodes[j] - nodes[i]).norm();
                    adj[i].push((j as u32, d));
                    adj[j].push((i as u32, d));
                }
            }
        }
        Self {
            nodes,
            adj,
            need_m: need,
        }
    }

    /// The graph's nodes [m].
    pub fn nodes(&self) -> &[Point2<Real>] {
        &self.nodes
    }

    /// Centre distance a route keeps from obstacles and walls [m].
    pub fn need_m(&self) -> Real {
        self.need_m
    }

    /// Centre distance needed on a segment that starts (or ends) at `p`: the graph's, unless the
    /// trolley is already closer than that, in which case a little under where it is.
    pub fn need_from(&self, world: &impl Floor, p: Point2<Real>) -> Real {
        // `clearance_near` is exact below the index reach, which is beyond `need_m`.
        let here = world.clearance_near(p) + world.radius_m();
        self.need_m.min(here - 1e-3).max(world.radius_m())
    }

    /// Whether the straight segment `a → b` is free for the trolley.
    pub fn visible(&self, world: &impl Floor, a: Point2<Real>, b: Point2<Real>) -> bool {
        let need = self.need_from(world, a).min(self.need_from(world, b));
        world.segment_clear(a, b, need)
    }

    /// The shortest route from `from` to `to`: the waypoints after `from`, ending with `to`;
    /// `None` when there is none on the static map.
    pub fn route(
        &self,
        world: &impl Floor,
        from: Point2<Real>,
        to: Point2<Real>,
    ) -> Option<Vec<Point2<Real>>> {
        let (nf, nt) = (self.need_from(world, from), self.need_from(world, to));
        if world.segment_clear(from, to, nf.min(nt)) {
            return Some(vec![to]);
        }
        let n = self.nodes.len();
        let (src, dst) = (n, n + 1);
        let to_dst: Vec<Option<Real>> = self
            .nodes
            .iter()
            .map(|&q| world.segment_clear(q, to, nt).then(|| (to - q).norm()))
            .collect();
        if to_dst.iter().all(Option::is_none) {
            return None;
        }
        let mut dist = vec![Real::INFINITY; n + 2];
        let mut prev = vec![usize::MAX; n + 2];
        let mut heap = BinaryHeap::new();
        dist[src] = 0.0;
        for (i, &q) in self.nodes.iter().enumerate() {
            if world.segment_clear(from, q, nf) {
                dist[i] = (q - from).norm();
                prev[i] = src;
                heap.push(Entry(dist[i], i));
            }
        }
        while let Some(Entry(d, u)) = heap.pop() {
            if d > dist[u] {
                continue;
            }
            if u == dst {
                break;
            }
            let mut relax = |v: usize, w: Real, heap: &mut BinaryHeap<Entry>| {
                if d + w < dist[v] {
                    dist[v] = d + w;
                    prev[v] = u;
                    heap.push(Entry(dist[v], v));
                }
            };
            if let Some(w) = to_dst[u] {
                relax(dst, w, &mut heap);
            }
            for &(v, w) in &self.adj[u] {
                relax(v as usize, w, &mut heap);
            }
        }
        if !dist[dst].is_finite() {
            return None;
        }
        let mut out = vec![to];
        let mut u = prev[dst];
        while u != src {
            out.push(self.nodes[u]);
            u = prev[u];
        }
        out.reverse();
        Some(out)
    }
}

/// Length of the polyline `from → route…` [m].
pub fn route_length(from: Point2<Real>, route: &[Point2<Real>]) -> Real {
    let mut here = from;
    let mut len = 0.0;
    for &p in route {
        len += (p - here).norm();
        here = p;
    }
    len
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::StaticWorld;

    fn u_trap() -> StaticWorld {
        let obstacles = vec![
            Obstacle::rect(10.0, 3.0, 11.0, 9.0).unwrap(),
            Obstacle::rect(7.0, 3.0, 10.0, 3.6).unwrap(),
            Obstacle::rect(7.0, 8.4, 10.0, 9.0).unwrap(),
        ];
        let cfg = PlannerConfig::default();
        StaticWorld::new(
            Point2::new(0.0, 0.0),
            Point2::new(20.0, 12.0),
            obstacles,
            0.25,
            &cfg,
        )
    }

    #[test]
    fn route_round_a_u_trap_is_near_the_shortest() {
        let w = u_trap();
        let (a, b) = (Point2::new(2.0, 6.0), Point2::new(17.0, 6.0));
        let route = w.route().route(&w, a, b).unwrap();
        let len = route_length(a, &route);
        // expected.json: 16.791 m on the obstacles inflated by exactly the radius; ours keeps
        // 12 cm more off each corner.
        assert!(len > 16.7 && len < 16.791 * 1.02, "{len} via {route:?}");
        // Every leg keeps the graph's clearance.
        let mut here = a;
        for &p in &route {
            assert!(w.segment_clear(here, p, w.radius_m()));
            here = p;
        }
    }

    #[test]
    fn no_route_into_a_closed_box() {
        let obstacles = vec![
            Obstacle::rect(4.0, 4.0, 8.0, 4.5).unwrap(),
            Obstacle::rect(4.0, 7.5, 8.0, 8.0).unwrap(),
            Obstacle::rect(4.0, 4.5, 4.5, 7.5).unwrap(),
            Obstacle::rect(7.5, 4.5, 8.0, 7.5).unwrap(),
        ];
        let cfg = PlannerConfig::default();
        let w = StaticWorld::new(
            Point2::new(0.0, 0.0),
            Point2::new(12.0, 12.0),
            obstacles,
            0.25,
            &cfg,
        );
        assert!(
            w.route()
                .route(&w, Point2::new(1.0, 1.0), Point2::new(6.0, 6.0))
                .is_none()
        );
        assert!(
            w.route()
                .route(&w, Point2::new(1.0, 1.0), Point2::new(10.0, 10.0))
                .is_some()
        );
    }
}
