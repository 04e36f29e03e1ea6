//! Prepared obstacle shapes: circles and simple polygons, with the exact distance queries the
//! planner needs (point to surface, segment to surface).
//!
//! Owns the conversion from the file/database [`Shape`] to a prepared [`Obstacle`] and the checks
//! that make a shape well formed (finite, simple, non-degenerate). Must not know about trolleys,
//! goals or time.
//!
//! Frame: x east (right), y north (up), metres. Polygons may be given in either orientation; a
//! prepared polygon remembers its orientation so that surface normals always point outwards.

use nalgebra::{Point2, Vector2};
use parry2d::bounding_volume::Aabb;
use parry2d::shape::Ball;
use serde::{Deserialize, Serialize};

use super::Real;

/// A point or vector as it appears in the file: `[x, y]`, metres (or m/s for velocities).
pub type XY = [Real; 2];

/// An obstacle's shape: `{"circle": {"center": [x, y], "radius": r}}` or `{"polygon": [[x, y], …]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A disc.
    Circle {
        /// Centre [m].
        center: XY,
        /// Radius [m].
        radius: Real,
    },
    /// A simple polygon, either orientation, not closed by repeating its first vertex.
    Polygon(Vec<XY>),
}

/// Below this length [m] an edge or a radius counts as degenerate: far below any shelf or bin,
/// far above f32 noise at store scale (1e-6 × 100 m).
pub const DEGENERATE_M: Real = 1e-4;

/// Most vertices a polygon may have.
pub const MAX_VERTICES: usize = 1024;

/// Why a shape is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A coordinate or radius is NaN or infinite.
    #[error("has a coordinate or radius that is not a finite number")]
    NotFinite,
    /// A circle's radius is not positive.
    #[error("circle radius {0} is not positive")]
    BadRadius(Real),
    /// A polygon has fewer than three vertices.
    #[error("polygon has {0} vertices, needs at least 3")]
    TooFewVertices(usize),
    /// A polygon has more vertices than a store fixture needs (and than the O(n²) simplicity
    /// check should chew on).
    #[error("polygon has {0} vertices, at most {MAX_VERTICES} are accepted")]
    TooManyVertices(usize),
    /// Two consecutive vertices coincide.
    #[error("polygon vertices {0} and {1} coincide")]
    RepeatedVertex(usize, usize),
    /// Two edges that are not neighbours touch or cross.
    #[error("polygon is not simple: edges {0} and {1} intersect")]
    SelfIntersecting(usize, usize),
    /// The polygon encloses no area.
    #[error("polygon encloses no area")]
    ZeroArea,
}

/// One polygon edge, prepared for fast projection: `a + s·ab`, `s ∈ [0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Edge {
    a: Point2<Real>,
    ab: Vector2<Real>,
    inv_len2: Real,
}

/// The nearest point of an obstacle's surface, seen from a query point `p`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// Signed distance from `p` to the surface [m]: positive outside, negative inside.
    pub distance: Real,
    /// Unit vector from the nearest surface point towards `p` when outside (away from the
    /// obstacle), outward normal when inside.
    pub normal: Vector2<Real>,
}

/// A prepared static or moving obstacle.
#[derive(Debug, Clone, PartialEq)]
pub enum Obstacle {
    /// A disc (parry2d [`Ball`] around `center`).
    Circle {
        /// Centre [m].
        center: Point2<Real>,
        /// The disc, in its local frame.
        ball: Ball,
    },
    /// A simple polygon.
    Polygon(PolygonShape),
}

/// A prepared simple polygon.
#[derive(Debug, Clone, PartialEq)]
pub struct PolygonShape {
    vertices: Vec<Point2<Real>>,
    edges: Vec<Edge>,
    /// +1 for counter-clockwise, −1 for clockwise vertex order.
    orientation: Real,
    aabb: Aabb,
}

fn finite(p: &[Real; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

/// Orientation of the triangle (a, b, c): > 0 counter-clockwise.
fn orient(a: Point2<Real>, b: Point2<Real>, c: Point2<Real>) -> f64 {
    let (ax, ay) = (f64::from(a.x), f64::from(a.y));
    (f64::from(b.x) - ax) * (f64::from(c.y) - ay) - (f64::from(b.y) - ay) * (f64::from(c.x) - ax)
}

fn on_segment(a: Point2<Real>, b: Point2<Real>, p: Point2<Real>) -> bool {
    p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
}

/// Whether the closed segments `ab` and `cd` touch or cross (exact in f64 for f32 input).
pub fn segments_touch(a: Point2<Real>, b: Point2<Real>, c: Point2<Real>, d: Point2<Real>) -> bool {
    let d1 = orient(c, d, a);
    let d2 = orient(c, d, b);
    let d3 = orient(a, b, c);
    let d4 = orient(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

/// Squared distance from `p` to the segment `a + s·ab` and the parameter `s` of the nearest point.
#[inline]
fn project(p: Point2<Real>, e: &Edge) -> (Real, Point2<Real>) {
    let ap = p - e.a;
    let s = (ap.dot(&e.ab) * e.inv_len2).clamp(0.0, 1.0);
    let q = e.a + e.ab * s;
    ((p - q).norm_squared(), q)
}

/// Distance between the closed segments `ab` and `cd` [m]; 0 when they touch.
pub fn segment_segment_distance(
    a: Point2<Real>,
    b: Point2<Real>,
    c: Point2<Real>,
    d: Point2<Real>,
) -> Real {
    if segments_touch(a, b, c, d) {
        return 0.0;
    }
    let e1 = Edge::new(a, b);
    let e2 = Edge::new(c, d);
    let m = project(c, &e1)
        .0
        .min(project(d, &e1).0)
        .min(project(a, &e2).0)
        .min(project(b, &e2).0);
    m.sqrt()
}

impl Edge {
    fn new(a: Point2<Real>, b: Point2<Real>) -> Self {
        let ab = b - a;
        let l2 = ab.norm_squared();
        Self {
            a,
            ab,
            inv_len2: if l2 > 0.0 { 1.0 / l2 } else { 0.0 },
        }
    }
}

impl PolygonShape {
    /// Prepares a simple polygon, checking that it is one.
    pub fn new(points: &[[Real; 2]]) -> Result<Self, ShapeError> {
        if points.iter().any(|p| !finite(p)) {
            return Err(ShapeError::NotFinite);
        }
        let n = points.len();
        if n < 3 {
            return Err(ShapeError::TooFewVertices(n));
        }
        if n > MAX_VERTICES {
            return Err(ShapeError::TooManyVertices(n));
        }
        let v: Vec<Point2<Real>> = points.iter().map(|p| Point2::new(p[0], p[1])).collect();
        for i in 0..n {
            let j = (i + 1) % n;
            if (v[j] - v[i]).norm() < DEGENERATE_M {
                return Err(ShapeError::RepeatedVertex(i, j));
            }
        }
        // Simple: no two edges intersect except neighbours at their shared vertex.
        for i in 0..n {
            let (a, b) = (v[i], v[(i + 1) % n]);
            for j in i + 1..n {
                let (c, d) = (v[j], v[(j + 1) % n]);
                let neighbours = j == i + 1 || (i == 0 && j == n - 1);
                if neighbours {
                    // Neighbours share one vertex; they must not fold back onto each other.
                    let (shared, other_i, other_j) = if j == i + 1 { (b, a, d) } else { (a, b, c) };
                    let o = orient(other_i, shared, other_j);
                    let back = (other_i - shared).dot(&(other_j - shared)) > 0.0;
                    if o == 0.0 && back {
                        return Err(ShapeError::SelfIntersecting(i, j));
                    }
                    continue;
                }
                if segments_touch(a, b, c, d) {
                    return Err(ShapeError::SelfIntersecting(i, j));
                }
            }
        }
        let area2: f64 = (0..n)
            .map(|i| orient(Point2::origin(), v[i], v[(i + 1) % n]))
            .sum();
        if area2.abs() < f64::from(DEGENERATE_M * DEGENERATE_M) {
            return Err(ShapeError::ZeroArea);
        }
        let edges = (0..n).map(|i| Edge::new(v[i], v[(i + 1) % n])).collect();
        let aabb = Aabb::from_points(v.iter().copied());
        Ok(Self {
            vertices: v,
            edges,
            orientation: if area2 > 0.0 { 1.0 } else { -1.0 },
            aabb,
        })
    }

    /// The vertices, in the order given.
    pub fn vertices(&self) -> &[Point2<Real>] {
        &self.vertices
    }

    /// Whether the vertices run counter-clockwise.
    pub fn is_ccw(&self) -> bool {
        self.orientation > 0.0
    }

    /// Whether `p` lies inside (crossing-number test; boundary points may go either way).
    pub fn contains(&self, p: Point2<Real>) -> bool {
        let mut inside = false;
        for e in &self.edges {
            let (a, b) = (e.a, e.a + e.ab);
            if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) * e.ab.x / e.ab.y {
                inside = !inside;
            }
        }
        inside
    }

    fn surface(&self, p: Point2<Real>) -> Surface {
        let mut best = Real::INFINITY;
        let mut best_q = p;
        let mut best_edge = 0;
        let mut inside = false;
        for (k, e) in self.edges.iter().enumerate() {
            let (d2, q) = project(p, e);
            if d2 < best {
                best = d2;
                best_q = q;
                best_edge = k;
            }
            let a = e.a;
            let by = a.y + e.ab.y;
            if (a.y > p.y) != (by > p.y) && p.x < a.x + (p.y - a.y) * e.ab.x / e.ab.y {
                inside = !inside;
            }
        }
        let d = best.sqrt();
        let outward = || {
            // Outward normal of the nearest edge: right of the edge for ccw polygons.
            let ab = self.edges[best_edge].ab;
            let n = Vector2::new(ab.y, -ab.x) * self.orientation;
            n.try_normalize(0.0).unwrap_or(Vector2::x())
        };
        let normal = if d > 1e-7 {
            let v = (p - best_q) / d;
            if inside { -v } else { v }
        } else {
            outward()
        };
        Surface {
            distance: if inside { -d } else { d },
            normal,
        }
    }
}

impl Obstacle {
    /// Prepares a file/database shape.
    pub fn from_shape(shape: &Shape) -> Result<Self, ShapeError> {
        match shape {
            Shape::Circle { center, radius } => Self::circle(*center, *radius),
            Shape::Polygon(points) => Ok(Self::Polygon(PolygonShape::new(points)?)),
        }
    }

    /// A disc at `center` with `radius` [m].
    pub fn circle(center: [Real; 2], radius: Real) -> Result<Self, ShapeError> {
        if !finite(&center) || !radius.is_finite() {
            return Err(ShapeError::NotFinite);
        }
        if radius < DEGENERATE_M {
            return Err(ShapeError::BadRadius(radius));
        }
        Ok(Self::Circle {
            center: Point2::new(center[0], center[1]),
            ball: Ball::new(radius),
        })
    }

    /// An axis-aligned rectangle `[x0, x1] × [y0, y1]` [m] (a gondola, a counter).
    pub fn rect(x0: Real, y0: Real, x1: Real, y1: Real) -> Result<Self, ShapeError> {
        Ok(Self::Polygon(PolygonShape::new(&[
            [x0, y0],
            [x1, y0],
            [x1, y1],
            [x0, y1],
        ])?))
    }

    /// The axis-aligned bounding box.
    pub fn aabb(&self) -> Aabb {
        match self {
            Self::Circle { center, ball } => {
                Aabb::from_half_extents(*center, Vector2::new(ball.radius, ball.radius))
            }
            Self::Polygon(p) => p.aabb,
        }
    }

    /// A circle enclosing the obstacle: centre and radius [m] (for cheap rejection tests).
    pub fn bounding_circle(&self) -> (Point2<Real>, Real) {
        match self {
            Self::Circle { center, ball } => (*center, ball.radius),
            Self::Polygon(p) => {
                let c = p.aabb.center();
                let r = p
                    .vertices
                    .iter()
                    .map(|v| (v - c).norm())
                    .fold(0.0, Real::max);
                (c, r)
            }
        }
    }

    /// The nearest surface point seen from `p`: signed distance and direction.
    ///
    /// ```
    /// use tillway::geometry::shape::Obstacle;
    /// use nalgebra::Point2;
    /// // Unit square [0,1]²; from (2, 0.5) the nearest surface is the edge x = 1, 1 m away,
    /// // and the normal points along +x.
    /// let sq = Obstacle::rect(0.0, 0.0, 1.0, 1.0).unwrap();
    /// let s = sq.surface(Point2::new(2.0, 0.5));
    /// assert!((s.distance - 1.0).abs() < 1e-6 && (s.normal.x - 1.0).abs() < 1e-6);
    /// // From the centre it is 0.5 m inside: distance −0.5.
    /// assert!((sq.surface(Point2::new(0.5, 0.5)).distance + 0.5).abs() < 1e-6);
    /// ```
    #[inline]
    pub fn surface(&self, p: Point2<Real>) -> Surface {
        match self {
            Self::Circle { center, ball } => {
                let v = p - center;
                let n = v.norm();
                let normal = if n > 1e-7 { v / n } else { Vector2::x() };
                Surface {
                    distance: n - ball.radius,
                    normal,
                }
            }
            Self::Polygon(poly) => poly.surface(p),
        }
    }

    /// Signed distance from `p` to the surface [m] (negative inside).
    #[inline]
    pub fn distance(&self, p: Point2<Real>) -> Real {
        self.surface(p).distance
    }

    /// Distance from the segment `ab` to the obstacle [m]; 0 when they touch or overlap.
    pub fn segment_distance(&self, a: Point2<Real>, b: Point2<Real>) -> Real {
        match self {
            Self::Circle { center, ball } => {
                let e = Edge::new(a, b);
                (project(*center, &e).0.sqrt() - ball.radius).max(0.0)
            }
            Self::Polygon(poly) => {
                if poly.contains(a) || poly.contains(b) {
                    return 0.0;
                }
                let mut best = Real::INFINITY;
                for e in &poly.edges {
                    let d = segment_segment_distance(a, b, e.a, e.a + e.ab);
                    if d == 0.0 {
                        return 0.0;
                    }
                    best = best.min(d);
                }
                best
            }
        }
    }

    /// The same obstacle moved by `v` [m].
    pub fn translated(&self, v: Vector2<Real>) -> Self {
        match self {
            Self::Circle { center, ball } => Self::Circle {
                center: center + v,
                ball: *ball,
            },
            Self::Polygon(p) => Self::Polygon(PolygonShape {
                vertices: p.vertices.iter().map(|x| x + v).collect(),
                edges: p.edges.iter().map(|e| Edge { a: e.a + v, ..*e }).collect(),
                orientation: p.orientation,
                aabb: p.aabb.translated(&v),
            }),
        }
    }

    /// The shape in file form.
    pub fn to_shape(&self) -> Shape {
        match self {
            Self::Circle { center, ball } => Shape::Circle {
                center: [center.x, center.y],
                radius: ball.radius,
            },
            Self::Polygon(p) => Shape::Polygon(p.vertices.iter().map(|v| [v.x, v.y]).collect()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rejects_bow_tie() {
        let e = PolygonShape::new(&[[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]).unwrap_err();
        assert!(matches!(e, ShapeError::SelfIntersecting(0, 2)), "{e}");
    }

    #[test]
    fn rejects_degenerate() {
        assert!(matches!(
            PolygonShape::new(&[[0.0, 0.0], [1.0, 0.0]]),
            Err(ShapeError::TooFewVertices(2))
        ));
        assert!(matches!(
            PolygonShape::new(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]),
            Err(ShapeError::SelfIntersecting(..) | ShapeError::ZeroArea)
        ));
        let many: Vec<[Real; 2]> = (0..=MAX_VERTICES)
            .map(|k| {
                let a = k as Real * std::f32::consts::TAU / (MAX_VERTICES + 1) as Real;
                [a.cos() * 10.0, a.sin() * 10.0]
            })
            .collect();
        assert!(matches!(
            PolygonShape::new(&many),
            Err(ShapeError::TooManyVertices(_))
        ));
        assert!(matches!(
            Obstacle::circle([0.0, Real::NAN], 1.0),
            Err(ShapeError::NotFinite)
        ));
        assert!(matches!(
            Obstacle::circle([0.0, 0.0], -1.0),
            Err(ShapeError::BadRadius(_))
        ));
    }

    #[test]
    fn clockwise_and_concave_distances() {
        // A U shape, clockwise: the notch [1,2]×[1,3] is outside.
        let u = Obstacle::Polygon(
            PolygonShape::new(&[
                [0.0, 0.0],
                [0.0, 3.0],
                [1.0, 3.0],
                [1.0, 1.0],
                [2.0, 1.0],
                [2.0, 3.0],
                [3.0, 3.0],
                [3.0, 0.0],
            ])
            .unwrap(),
        );
        let s = u.surface(Point2::new(1.5, 2.0));
        assert_relative_eq!(s.distance, 0.5, epsilon = 1e-6);
        let s = u.surface(Point2::new(1.5, 0.5));
        assert_relative_eq!(s.distance, -0.5, epsilon = 1e-6);
        assert_relative_eq!(s.normal.y, 1.0, epsilon = 1e-6);
        // Segment through the notch misses; one across the base hits.
        assert!(u.segment_distance(Point2::new(1.5, 1.2), Point2::new(1.5, 4.0)) > 0.1);
        assert_eq!(
            u.segment_distance(Point2::new(-1.0, 0.5), Point2::new(4.0, 0.5)),
            0.0
        );
    }

    #[test]
    fn circle_segment_distance() {
        let c = Obstacle::circle([0.0, 0.0], 1.0).unwrap();
        let d = c.segment_distance(Point2::new(-5.0, 2.0), Point2::new(5.0, 2.0));
        assert_relative_eq!(d, 1.0, epsilon = 1e-6);
    }
}
