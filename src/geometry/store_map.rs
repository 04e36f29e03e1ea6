//! The store map: the floor's bounds, its fixtures (gondolas, bins, walls, counters) and its
//! named places (tills with their queue lanes and slots, the pickup bay, the trolley bay, the
//! rest area), as plain serde data that can live in a database as JSON; and its validation.
//!
//! Frame: x east, y north, metres, origin at the floor's south-west corner (see `geometry`).

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::Real;
use super::shape::{Obstacle, ShapeError};
use crate::planner::scenario::{Shape, XY};

/// What a fixture is (it only changes how it is drawn and named; all are obstacles).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixtureKind {
    /// A shelving unit.
    Gondola,
    /// A bin or a display stand.
    Bin,
    /// A wall, a pillar, a queue-lane barrier.
    Wall,
    /// A till counter.
    Counter,
}

/// A static obstacle of the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fixture {
    /// Unique id, e.g. `gondola-3`.
    pub id: String,
    /// What it is.
    pub kind: FixtureKind,
    /// Its footprint.
    #[serde(flatten)]
    pub shape: Shape,
}

/// A till and the lane trolleys queue in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Till {
    /// Unique id, e.g. `till-1`.
    pub id: String,
    /// Shown to customers, e.g. "Till 1".
    pub name: String,
    /// Where the trolley stands while it is billed [m].
    pub stop: XY,
    /// Queue slots, slot 0 next to the till, the last at the lane's entry [m].
    pub queue_slots: Vec<XY>,
    /// The head enters the till only when no other trolley is this close to `stop` [m].
    pub clear_radius_m: Real,
}

/// What a named place is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlaceKind {
    /// Where a paid trolley waits for its customer.
    PickupBay,
    /// Where idle trolleys park.
    TrolleyBay,
    /// Seats for customers waiting to be called.
    RestArea,
}

/// A named disc-shaped area of the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Place {
    /// Unique id.
    pub id: String,
    /// What it is for.
    pub kind: PlaceKind,
    /// Centre [m]: a trolley sent there drives to this point.
    pub center: XY,
    /// Radius [m].
    pub radius_m: Real,
}

/// A store floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoreMap {
    /// The store's name.
    pub name: String,
    /// `[[xmin, ymin], [xmax, ymax]]`: the outer walls [m].
    pub bounds: [XY; 2],
    /// Radius of the trolleys' disc footprint [m]: places must leave room for it.
    pub trolley_radius_m: Real,
    /// Shelves, bins, walls, counters.
    pub fixtures: Vec<Fixture>,
    /// The tills.
    pub tills: Vec<Till>,
    /// Pickup bay, trolley bay, rest area.
    pub places: Vec<Place>,
}

/// Why a map is not valid; always names the element.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// The bounds are not a finite, non-empty box.
    #[error("bounds: {0}")]
    Bounds(String),
    /// A fixture's shape is malformed.
    #[error("fixture `{id}`: {source}")]
    Shape {
        /// The fixture.
        id: String,
        /// Why.
        #[source]
        source: ShapeError,
    },
    /// A fixture, till or place is not where it may be.
    #[error("{element} `{id}`: {reason}")]
    Placement {
        /// `fixture`, `till`, `queue slot` or `place`.
        element: &'static str,
        /// Its id.
        id: String,
        /// Why.
        reason: String,
    },
    /// Two elements share an id.
    #[error("id `{0}` is used twice")]
    DuplicateId(String),
}

/// A validated map, prepared for distance queries.
#[derive(Debug, Clone)]
pub struct PreparedMap {
    /// Min corner [m].
    pub min: Point2<Real>,
    /// Max corner [m].
    pub max: Point2<Real>,
    /// The fixtures, prepared, in map order.
    pub obstacles: Vec<Obstacle>,
}

/// Signed distance from `p` to the inside of the box `[min, max]` (positive inside) [m].
pub fn inside_box_distance(min: Point2<Real>, max: Point2<Real>, p: Point2<Real>) -> Real {
    (p.x - min.x)
        .min(max.x - p.x)
        .min(p.y - min.y)
        .min(max.y - p.y)
}

impl StoreMap {
    /// Checks the map and prepares its shapes: bounds a non-empty box; every fixture a simple
    /// polygon or a circle inside the bounds; every till stop, queue slot and place centre in free
    /// space with room for a trolley; ids unique.
    pub fn validate(&self) -> Result<PreparedMap, MapError> {
        let [lo, hi] = self.bounds;
        if !(lo.iter().chain(hi.iter()).all(|v| v.is_finite()) && lo[0] < hi[0] && lo[1] < hi[1]) {
            return Err(MapError::Bounds(format!(
                "{lo:?}..{hi:?} is not a finite box with min < max"
            )));
        }
        let r = self.trolley_radius_m;
        if !(r.is_finite() && r > 0.0) {
            return Err(MapError::Bounds(format!(
                "trolley_radius_m {r} is not positive"
            )));
        }
        let (min, max) = (Point2::new(lo[0], lo[1]), Point2::new(hi[0], hi[1]));
        let mut ids = std::collections::HashSet::new();
        let ids_iter = self
            .fixtures
            .iter()
            .map(|f| &f.id)
            .chain(self.tills.iter().map(|t| &t.id))
            .chain(self.places.iter().map(|p| &p.id));
        for id in ids_iter {
            if !ids.insert(id.as_str()) {
                return Err(MapError::DuplicateId(id.clone()));
            }
        }
        let mut obstacles = Vec::with_capacity(self.fixtures.len());
        for f in &self.fixtures {
            let o = Obstacle::from_shape(&f.shape).map_err(|source| MapError::Shape {
                id: f.id.clone(),
                source,
            })?;
            let b = o.aabb();
            if b.mins.x < min.x || b.mins.y < min.y || b.maxs.x > max.x || b.maxs.y > max.y {
                return Err(MapError::Placement {
                    element: "fixture",
                    id: f.id.clone(),
                    reason: "reaches outside the bounds".into(),
                });
            }
            obstacles.push(o);
        }
        let free = |element: &'static str, id: &str, at: XY| -> Result<(), MapError> {
            let p = Point2::new(at[0], at[1]);
            if !(at[0].is_finite() && at[1].is_finite()) {
                return Err(MapError::Placement {
                    element,
                    id: id.into(),
                    reason: "position is not finite".into(),
                });
            }
            if inside_box_distance(min, max, p) < r {
                return Err(MapError::Placement {
                    element,
                    id: id.into(),
                    reason: format!("{at:?} leaves no room for a trolley inside the bounds"),
                });
            }
            for (f, o) in self.fixtures.iter().zip(&obstacles) {
                let d = o.distance(p);
                if d < r {
                    return Err(MapError::Placement {
                        element,
                        id: id.into(),
                        reason: format!(
                            "{at:?} is {d:.2} m from fixture `{}`, a trolley needs {r} m",
                            f.id
                        ),
                    });
                }
            }
            Ok(())
        };
        for t in &self.tills {
            free("till", &t.id, t.stop)?;
            if t.queue_slots.is_empty() {
                return Err(MapError::Placement {
                    element: "till",
                    id: t.id.clone(),
                    reason: "has no queue slots".into(),
                });
            }
            for (k, s) in t.queue_slots.iter().enumerate() {
                free("queue slot", &format!("{}#{k}", t.id), *s)?;
            }
        }
        for p in &self.places {
            free("place", &p.id, p.center)?;
        }
        Ok(PreparedMap {
            min,
            max,
            obstacles,
        })
    }
}

/// The report's demo store (chapter 4.2 and its appendix code): a 60 × 40 m floor with the
/// twelve 1 × 10 m gondolas of paper-4.2, three tills along the east wall with queue lanes of
/// thin barriers (the middle one is the report's lane, y 18.75–22.75), a few bins, the pickup bay,
/// the trolley bay by the entrance (south-west) and a rest area.
pub fn demo_store() -> StoreMap {
    let rect = |x0: Real, y0: Real, x1: Real, y1: Real| {
        Shape::Polygon(vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    };
    let mut fixtures = Vec::new();
    let mut n = 0;
    for x in [5.0, 10.0, 25.0, 30.0, 40.0, 45.0] {
        for y in [5.0, 25.0] {
            n += 1;
            fixtures.push(Fixture {
                id: format!("gondola-{n}"),
                kind: FixtureKind::Gondola,
                shape: rect(x, y, x + 1.0, y + 10.0),
            });
        }
    }
    // Three tills at the east wall, lanes 3.75 m wide, centred on y = 10, 20, 30. The middle lane
    // is the report's (walls y 18.75–18.9 from x 47 to 55 and y 22.5–22.75 from x 47 to 58.5)
    // with its six slots. The other two face gondolas (x 45–46): their lanes start 2.5 m from
    // them (x 48.5, five slots), so trolleys entering and leaving pass each other there; a 1 m
    // corridor in front of a lane mouth jams head-on. Past each counter a bagging shelf closes
    // the lane's east end up to the wall: a paid trolley leaves by the lane's open south side,
    // not through the 0.7 m gap beside the counter and across the next till.
    let mut tills = Vec::new();
    for (k, yc) in [10.0, 20.0, 30.0].into_iter().enumerate() {
        let id = k + 1;
        let (mouth, slots) = if id == 2 { (47.0, 6) } else { (48.5, 5) };
        fixtures.push(Fixture {
            id: format!("lane-{id}-south"),
            kind: FixtureKind::Wall,
            shape: rect(mouth, yc - 1.25, 55.0, yc - 1.1),
        });
        fixtures.push(Fixture {
            id: format!("lane-{id}-north"),
            kind: FixtureKind::Wall,
            shape: rect(mouth, yc + 2.5, 58.5, yc + 2.75),
        });
        fixtures.push(Fixture {
            id: format!("counter-{id}"),
            kind: FixtureKind::Counter,
            shape: rect(59.2, yc - 0.6, 59.8, yc + 2.2),
        });
        fixtures.push(Fixture {
            id: format!("bagging-{id}"),
            kind: FixtureKind::Counter,
            shape: rect(58.5, yc + 2.2, 60.0, yc + 2.75),
        });
        tills.push(Till {
            id: format!("till-{id}"),
            name: format!("Till {id}"),
            stop: [58.5, yc],
            queue_slots: (0..slots).map(|s| [55.5 - 1.5 * s as Real, yc]).collect(),
            clear_radius_m: 2.0,
        });
    }
    for (k, c) in [[18.0, 5.0], [18.0, 35.0], [35.5, 20.0 + 8.0]]
        .into_iter()
        .enumerate()
    {
        fixtures.push(Fixture {
            id: format!("bin-{}", k + 1),
            kind: FixtureKind::Bin,
            shape: Shape::Circle {
                center: c,
                radius: 0.4,
            },
        });
    }
    let places = vec![
        Place {
            id: "pickup-bay".into(),
            kind: PlaceKind::PickupBay,
            center: [53.0, 37.0],
            radius_m: 2.0,
        },
        Place {
            id: "trolley-bay".into(),
            kind: PlaceKind::TrolleyBay,
            center: [2.5, 2.5],
            radius_m: 2.0,
        },
        Place {
            id: "rest-area".into(),
            kind: PlaceKind::RestArea,
            center: [53.0, 3.0],
            radius_m: 2.0,
        },
    ];
    StoreMap {
        name: "tillway demo store".into(),
        bounds: [[0.0, 0.0], [60.0, 40.0]],
        trolley_radius_m: 0.25,
        fixtures,
        tills,
        places,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_store_is_valid_and_round_trips_as_json() {
        let m = demo_store();
        let p = m.validate().unwrap();
        assert_eq!(p.obstacles.len(), m.fixtures.len());
        assert_eq!(m.tills.len(), 3);
        let json = serde_json::to_string(&m).unwrap();
        let back: StoreMap = serde_json::from_str(&json).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn errors_name_the_element() {
        let mut m = demo_store();
        m.fixtures[0].shape = Shape::Polygon(vec![[1.0, 1.0], [2.0, 2.0], [2.0, 1.0], [1.0, 2.0]]);
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("gondola-1") && e.contains("not simple"), "{e}");

        let mut m = demo_store();
        m.places[0].center = [5.5, 10.0];
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("pickup-bay") && e.contains("gondola-1"), "{e}");

        let mut m = demo_store();
        m.fixtures[1].shape = Shape::Circle {
            center: [59.9, 20.0],
            radius: 1.0,
        };
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("gondola-2") && e.contains("outside"), "{e}");

        let mut m = demo_store();
        m.tills[1].id = "till-1".into();
        assert_eq!(
            m.validate().unwrap_err(),
            MapError::DuplicateId("till-1".into())
        );
    }
}
