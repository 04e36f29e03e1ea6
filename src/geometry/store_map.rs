//! The store map: the floor's bounds, its fixtures (gondolas, bins, walls, counters) and its
//! named places (tills with their queue lanes and slots, the pickup bay, the trolley bay, the
//! rest area), as plain serde data that can live in a database as JSON; and its validation.
//!
//! Frame: x east, y north, metres, origin at the floor's south-west corner (see `geometry`).

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::Real;
use super::shape::{Obstacle, Shape, ShapeError, XY};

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

/// What the store's trolleys are: their footprint, how fast they may go and stop, how late
/// and how well they know where they are, and the room they keep. Every field has a default
/// (today's trolleys), so a map without `trolley` keeps its meaning; a map from before the
/// profile gives the footprint as `trolley_radius_m` (see [`StoreMap`]'s JSON).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "PartialProfile")]
pub struct TrolleyProfile {
    /// Radius of the trolley's disc footprint [m]: places must leave room for it.
    pub radius_m: Real,
    /// Top speed [m/s].
    pub max_speed_mps: Real,
    /// Acceleration limit [m/s²].
    pub accel_mps2: Real,
    /// Braking limit [m/s²].
    pub brake_mps2: Real,
    /// Expected latency of a device's pose, from measuring to the server acting on it [ms].
    pub pose_latency_ms: u32,
    /// Standard deviation of a device's pose [m].
    pub pose_sigma_m: Real,
    /// Room kept from shelves and walls [m].
    pub shelf_margin_m: Real,
    /// Room kept from other trolleys [m].
    pub trolley_margin_m: Real,
    /// Room kept from people [m].
    pub person_margin_m: Real,
}

impl Default for TrolleyProfile {
    fn default() -> Self {
        Self {
            radius_m: 0.25,
            max_speed_mps: 1.0,
            accel_mps2: 1.0,
            brake_mps2: 1.2,
            pose_latency_ms: 150,
            pose_sigma_m: 0.02,
            shelf_margin_m: 0.10,
            trolley_margin_m: 0.10,
            person_margin_m: 0.30,
        }
    }
}

/// Some of a profile's fields, the others left as they are (`None`): the map's `trolley`
/// object as it is sent (a missing field takes its default), and the settings that override a
/// map's profile (`runtime::fleet::TrolleyOverride`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartialProfile {
    /// [`TrolleyProfile::radius_m`] [m].
    pub radius_m: Option<Real>,
    /// [`TrolleyProfile::max_speed_mps`] [m/s].
    pub max_speed_mps: Option<Real>,
    /// [`TrolleyProfile::accel_mps2`] [m/s²].
    pub accel_mps2: Option<Real>,
    /// [`TrolleyProfile::brake_mps2`] [m/s²].
    pub brake_mps2: Option<Real>,
    /// [`TrolleyProfile::pose_latency_ms`] [ms].
    pub pose_latency_ms: Option<u32>,
    /// [`TrolleyProfile::pose_sigma_m`] [m].
    pub pose_sigma_m: Option<Real>,
    /// [`TrolleyProfile::shelf_margin_m`] [m].
    pub shelf_margin_m: Option<Real>,
    /// [`TrolleyProfile::trolley_margin_m`] [m].
    pub trolley_margin_m: Option<Real>,
    /// [`TrolleyProfile::person_margin_m`] [m].
    pub person_margin_m: Option<Real>,
}

impl PartialProfile {
    /// `base` with the fields given here.
    pub fn apply(&self, base: TrolleyProfile) -> TrolleyProfile {
        TrolleyProfile {
            radius_m: self.radius_m.unwrap_or(base.radius_m),
            max_speed_mps: self.max_speed_mps.unwrap_or(base.max_speed_mps),
            accel_mps2: self.accel_mps2.unwrap_or(base.accel_mps2),
            brake_mps2: self.brake_mps2.unwrap_or(base.brake_mps2),
            pose_latency_ms: self.pose_latency_ms.unwrap_or(base.pose_latency_ms),
            pose_sigma_m: self.pose_sigma_m.unwrap_or(base.pose_sigma_m),
            shelf_margin_m: self.shelf_margin_m.unwrap_or(base.shelf_margin_m),
            trolley_margin_m: self.trolley_margin_m.unwrap_or(base.trolley_margin_m),
            person_margin_m: self.person_margin_m.unwrap_or(base.person_margin_m),
        }
    }

    /// Whether the field named as [`MapError::Profile`] names it (`trolley.brake_mps2`) is
    /// given here.
    pub fn sets(&self, field: &str) -> bool {
        match field.strip_prefix("trolley.").unwrap_or(field) {
            "radius_m" => self.radius_m.is_some(),
            "max_speed_mps" => self.max_speed_mps.is_some(),
            "accel_mps2" => self.accel_mps2.is_some(),
            "brake_mps2" => self.brake_mps2.is_some(),
            "pose_latency_ms" => self.pose_latency_ms.is_some(),
            "pose_sigma_m" => self.pose_sigma_m.is_some(),
            "shelf_margin_m" => self.shelf_margin_m.is_some(),
            "trolley_margin_m" => self.trolley_margin_m.is_some(),
            "person_margin_m" => self.person_margin_m.is_some(),
            _ => false,
        }
    }
}

impl From<PartialProfile> for TrolleyProfile {
    /// The given fields, the defaults for the others.
    fn from(p: PartialProfile) -> Self {
        p.apply(Self::default())
    }
}

/// The largest latency a profile may expect [ms]: beyond, a trolley hears of what is in its
/// way after it has passed it.
pub const MAX_POSE_LATENCY_MS: u32 = 2_000;
/// The largest margin or pose deviation a profile may ask for [m]: wider than any aisle.
pub const MAX_MARGIN_M: Real = 2.0;
/// The largest footprint radius [m]: a trolley 2 m across fills an aisle.
pub const MAX_RADIUS_M: Real = 1.0;

impl TrolleyProfile {
    /// Checks every field: footprint and limits positive, margins and noise at least 0, all
    /// finite, within the bounds above. The error names the field (`trolley.brake_mps2`) and
    /// why. Whether the trolleys fit a floor with these margins is the fleet's check
    /// (`runtime::fleet::MapState::prepare`).
    pub fn validate(&self) -> Result<(), MapError> {
        let bad = |field: &'static str, reason: String| Err(MapError::Profile { field, reason });
        let r = self.radius_m;
        if !(r.is_finite() && r > 0.0 && r <= MAX_RADIUS_M) {
            return bad(
                "trolley.radius_m",
                format!("{r} is not a number above 0 and at most {MAX_RADIUS_M} m"),
            );
        }
        for (field, v) in [
            ("trolley.max_speed_mps", self.max_speed_mps),
            ("trolley.accel_mps2", self.accel_mps2),
            ("trolley.brake_mps2", self.brake_mps2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(
                    field,
                    format!("{v} is not a positive number: a trolley must move, speed up and stop"),
                );
            }
        }
        for (field, v) in [
            ("trolley.pose_sigma_m", self.pose_sigma_m),
            ("trolley.shelf_margin_m", self.shelf_margin_m),
            ("trolley.trolley_margin_m", self.trolley_margin_m),
            ("trolley.person_margin_m", self.person_margin_m),
        ] {
            if !(v.is_finite() && (0.0..=MAX_MARGIN_M).contains(&v)) {
                return bad(
                    field,
                    format!("{v} is not a number from 0 to {MAX_MARGIN_M} m"),
                );
            }
        }
        if self.pose_latency_ms > MAX_POSE_LATENCY_MS {
            return bad(
                "trolley.pose_latency_ms",
                format!(
                    "{} ms is more than {MAX_POSE_LATENCY_MS} ms: the trolley would hear of what is in its way too late",
                    self.pose_latency_ms
                ),
            );
        }
        Ok(())
    }
}

/// A store floor.
///
/// JSON: the footprint radius is `trolley.radius_m`. A map from before the profile has it as
/// `trolley_radius_m` and no `trolley` (stored maps and old clients); it is read as
/// `trolley.radius_m`, never written. Both given with different values is refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "StoreMapJson")]
pub struct StoreMap {
    /// The store's name.
    pub name: String,
    /// `[[xmin, ymin], [xmax, ymax]]`: the outer walls [m].
    pub bounds: [XY; 2],
    /// The trolleys' footprint, limits and margins (defaults for what a map leaves out).
    pub trolley: TrolleyProfile,
    /// Shelves, bins, walls, counters.
    pub fixtures: Vec<Fixture>,
    /// The tills.
    pub tills: Vec<Till>,
    /// Pickup bay, trolley bay, rest area.
    pub places: Vec<Place>,
}

/// A [`StoreMap`] as JSON sends it: the profile's fields each optional, the radius perhaps by
/// its old name.
#[derive(Deserialize)]
struct StoreMapJson {
    name: String,
    bounds: [XY; 2],
    /// The radius's name before the profile.
    trolley_radius_m: Option<Real>,
    #[serde(default)]
    trolley: PartialProfile,
    fixtures: Vec<Fixture>,
    tills: Vec<Till>,
    places: Vec<Place>,
}

impl TryFrom<StoreMapJson> for StoreMap {
    type Error = String;

    fn try_from(m: StoreMapJson) -> Result<Self, String> {
        let radius_m = match (m.trolley_radius_m, m.trolley.radius_m) {
            (Some(old), Some(new)) if old != new => {
                return Err(format!(
                    "trolley_radius_m ({old}) and trolley.radius_m ({new}) disagree: \
                     send trolley.radius_m only (trolley_radius_m is its old name)"
                ));
            }
            (old, new) => new.or(old),
        };
        let given = PartialProfile {
            radius_m,
            ..m.trolley
        };
        Ok(Self {
            name: m.name,
            bounds: m.bounds,
            trolley: given.apply(TrolleyProfile::default()),
            fixtures: m.fixtures,
            tills: m.tills,
            places: m.places,
        })
    }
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
    /// The trolley profile cannot work.
    #[error("{field}: {reason}")]
    Profile {
        /// The field, e.g. `trolley.brake_mps2`.
        field: &'static str,
        /// Why.
        reason: String,
    },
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
    /// polygon or a circle inside the bounds; the trolley profile within its bounds
    /// ([`TrolleyProfile::validate`]); every till stop, queue slot and place centre in free
    /// space with room for a trolley's footprint; ids unique.
    pub fn validate(&self) -> Result<PreparedMap, MapError> {
        let [lo, hi] = self.bounds;
        if !(lo.iter().chain(hi.iter()).all(|v| v.is_finite()) && lo[0] < hi[0] && lo[1] < hi[1]) {
            return Err(MapError::Bounds(format!(
                "{lo:?}..{hi:?} is not a finite box with min < max"
            )));
        }
        self.trolley.validate()?;
        let r = self.trolley.radius_m;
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
        trolley: TrolleyProfile::default(),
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

    /// The demo map as JSON, `edit`ed.
    fn demo_json(edit: impl FnOnce(&mut serde_json::Map<String, serde_json::Value>)) -> String {
        let mut v = serde_json::to_value(demo_store()).unwrap();
        edit(v.as_object_mut().unwrap());
        v.to_string()
    }

    #[test]
    fn the_profile_is_written_with_its_radius_and_read_back() {
        let mut m = demo_store();
        m.trolley.radius_m = 0.3;
        m.trolley.brake_mps2 = 2.5;
        let v = serde_json::to_value(&m).unwrap();
        assert!(v.get("trolley_radius_m").is_none(), "{v}");
        assert_eq!(v["trolley"]["radius_m"].as_f64().unwrap() as Real, 0.3);
        assert_eq!(v["trolley"]["brake_mps2"], 2.5);
        let back: StoreMap = serde_json::from_value(v).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn a_map_from_before_the_profile_reads_with_the_defaults() {
        // As stored before the profile: the radius at the top, no `trolley`.
        let old = demo_json(|m| {
            m.remove("trolley");
            m.insert("trolley_radius_m".into(), 0.3.into());
        });
        let m: StoreMap = serde_json::from_str(&old).unwrap();
        assert_eq!(
            m.trolley,
            TrolleyProfile {
                radius_m: 0.3,
                ..TrolleyProfile::default()
            }
        );
        m.validate().unwrap();
        // As stored by the first profile: the radius at the top, `trolley` without it.
        let first = demo_json(|m| {
            m.insert("trolley_radius_m".into(), 0.3.into());
            m.insert("trolley".into(), serde_json::json!({"brake_mps2": 2.0}));
        });
        let m: StoreMap = serde_json::from_str(&first).unwrap();
        assert_eq!((m.trolley.radius_m, m.trolley.brake_mps2), (0.3, 2.0));
        assert_eq!(m.trolley.person_margin_m, 0.30);
        // Neither: today's trolleys.
        let bare = demo_json(|m| {
            m.remove("trolley");
        });
        let m: StoreMap = serde_json::from_str(&bare).unwrap();
        assert_eq!(m.trolley, TrolleyProfile::default());
    }

    #[test]
    fn two_radii_that_disagree_or_an_unknown_profile_field_are_refused() {
        let both = demo_json(|m| {
            m.insert("trolley_radius_m".into(), 0.3.into());
        });
        let e = serde_json::from_str::<StoreMap>(&both)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("trolley_radius_m") && e.contains("trolley.radius_m"),
            "{e}"
        );
        let same = demo_json(|m| {
            m.insert("trolley_radius_m".into(), 0.25.into());
        });
        assert_eq!(
            serde_json::from_str::<StoreMap>(&same).unwrap(),
            demo_store()
        );
        let typo = demo_json(|m| {
            m.insert("trolley".into(), serde_json::json!({"brake_mps": 2.0}));
        });
        let e = serde_json::from_str::<StoreMap>(&typo)
            .unwrap_err()
            .to_string();
        assert!(e.contains("brake_mps"), "{e}");
    }

    #[test]
    fn a_profile_that_cannot_work_names_its_field() {
        type Edit = fn(&mut TrolleyProfile);
        let cases: [(&str, Edit); 8] = [
            ("trolley.radius_m", |p| p.radius_m = 0.0),
            ("trolley.radius_m", |p| p.radius_m = 1.5),
            ("trolley.max_speed_mps", |p| {
                p.max_speed_mps = Real::INFINITY
            }),
            ("trolley.accel_mps2", |p| p.accel_mps2 = -1.0),
            ("trolley.brake_mps2", |p| p.brake_mps2 = 0.0),
            ("trolley.pose_latency_ms", |p| p.pose_latency_ms = 2_001),
            ("trolley.pose_sigma_m", |p| p.pose_sigma_m = Real::NAN),
            ("trolley.person_margin_m", |p| p.person_margin_m = 2.5),
        ];
        for (field, edit) in cases {
            let mut m = demo_store();
            edit(&mut m.trolley);
            match m.validate() {
                Err(MapError::Profile { field: f, reason }) => {
                    assert_eq!(f, field, "{reason}");
                    assert!(!reason.is_empty());
                }
                other => panic!("{field}: {other:?}"),
            }
        }
        // The bounds themselves are allowed.
        let mut m = demo_store();
        m.trolley.pose_latency_ms = MAX_POSE_LATENCY_MS;
        m.trolley.shelf_margin_m = 0.0;
        m.trolley.radius_m = 0.2;
        m.validate().unwrap();
    }

    #[test]
    fn a_partial_profile_sets_only_its_fields() {
        let p = PartialProfile {
            brake_mps2: Some(3.0),
            radius_m: Some(0.4),
            ..PartialProfile::default()
        };
        let base = TrolleyProfile::default();
        let out = p.apply(base);
        assert_eq!((out.brake_mps2, out.radius_m), (3.0, 0.4));
        assert_eq!(out.max_speed_mps, base.max_speed_mps);
        assert!(p.sets("trolley.brake_mps2") && p.sets("radius_m"));
        assert!(!p.sets("trolley.shelf_margin_m") && !p.sets("trolley.nonsense"));
        let d: TrolleyProfile = serde_json::from_str(r#"{"shelf_margin_m":0.2}"#).unwrap();
        assert_eq!(
            d,
            TrolleyProfile {
                shelf_margin_m: 0.2,
                ..base
            }
        );
    }
}
