//! The world every trolley task plans in: the prepared map of one version ([`MapState`]: static
//! world, till geometry, parking and waiting spots), the live board of trolley poses
//! ([`Board`]) and the people the sensors and shoppers report ([`People`]).
//!
//! Concurrency: [`Board`] and [`People`] hide a `std::sync::RwLock` each. Every critical section
//! is a few microseconds of copying, never held across an `.await` (clippy denies it), so a
//! trolley task never waits on another one for longer than that.

use std::collections::HashMap;
use std::sync::RwLock;

use nalgebra::{Point2, Vector2};
use tokio::time::Instant;

use super::config::FleetConfig;
use super::error::FleetError;
use crate::domain::till_queue::TillId;
use crate::geometry::Real;
use crate::geometry::shape::{Obstacle, PolygonShape, segment_segment_distance};
use crate::geometry::store_map::{FixtureKind, MapError, PlaceKind, StoreMap};
use crate::planner::motion::POSE_SIGMA_K;
use crate::planner::scenario::ObstacleKind;
use crate::planner::{MotionProfile, MovingObstacle, PlannerConfig, StaticWorld};

/// A parking or waiting spot keeps this much clearance beyond the trolley's radius [m]: enough
/// that a trolley standing there leaves room for another to pass on one side, so spots are never
/// put in a narrow passage (a waiting trolley in the 1 m strip by a lane entry blocks the lane).
const SPOT_CLEARANCE_M: Real = 0.8;
/// The gap between two neighbours in a parking row: room for a trolley to pass [m].
const LOT_PASS_M: Real = 1.0;
/// How many pickup, bay and waiting spots are prepared per place (more are shared) [–].
const SPOTS_PER_PLACE: usize = 40;

/// A till's geometry, from the map.
#[derive(Debug, Clone)]
pub struct TillGeom {
    /// Its number: its 1-based position in `StoreMap::tills`.
    pub id: TillId,
    /// Its name.
    pub name: String,
    /// Where the trolley is billed [m].
    pub stop: Point2<Real>,
    /// Queue slots, 0 at the head [m].
    pub slots: Vec<Point2<Real>>,
    /// The 2 m rule's radius [m].
    pub clear_radius_m: Real,
    /// Where trolleys wait while its lane is full, nearest the lane entry first [m].
    pub waiting: Vec<Point2<Real>>,
}

/// One version of the map, prepared once and shared by every task.
#[derive(Debug)]
pub struct MapState {
    /// The version (from the service; 0 for the first).
    pub version: u64,
    /// The map as stored.
    pub map: StoreMap,
    /// The trolleys' body and margins: the map's profile, with the settings' overrides.
    pub profile: MotionProfile,
    /// The planner's prepared floor.
    pub world: StaticWorld,
    /// The same floor with every till's queue lane gated shut just past its last slot: where
    /// trolleys plan that are not in a queue (leaving a till, shopping, parking) and shoppers
    /// walk, so no route runs through a lane, against its queue. A trolley leaving its till
    /// takes the lane's other open side.
    pub through: StaticWorld,
    /// Tills by id - 1.
    pub tills: Vec<TillGeom>,
    /// Where paid trolleys wait for their customer.
    pub pickup: Vec<Point2<Real>>,
    /// Where free trolleys park.
    pub bay: Vec<Point2<Real>>,
    /// Points next to the shelves, for shoppers (none round the tills: `keep_clear`).
    pub aisles: Vec<Point2<Real>>,
    /// The shelves (gondolas): a trolley beside one stands in an aisle.
    gondolas: Vec<Obstacle>,
    /// Where nobody may wait: every lane's box, the ring round every till's stop, the way into
    /// every lane.
    keep_clear: KeepClear,
}

/// The floor round the tills that waiting trolleys must leave free.
#[derive(Debug, Clone)]
struct KeepClear {
    /// Boxes round every lane, slots and stop (min, max) [m].
    lanes: Vec<(Point2<Real>, Point2<Real>)>,
    /// Round every till's stop: centre and radius [m].
    stops: Vec<(Point2<Real>, Real)>,
    /// The way into every lane: its last slot and its outward direction.
    approaches: Vec<(Point2<Real>, Vector2<Real>)>,
    /// The trolley's radius [m].
    radius_m: Real,
}

impl KeepClear {
    /// Whether a trolley at `p` stands in the lanes, by a stop or in a lane's way in.
    fn contains(&self, p: Point2<Real>) -> bool {
        let in_lane = self
            .lanes
            .iter()
            .any(|(lo, hi)| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y);
        let by_stop = self.stops.iter().any(|(c, r)| (p - c).norm() < *r);
        let in_approach = self.approaches.iter().any(|(last, out)| {
            let d = p - last;
            let along = d.dot(out);
            let across = (d - out * along).norm();
            (0.0..=APPROACH_M).contains(&along) && across <= LANE_HALF_M + self.radius_m
        });
        in_lane || by_stop || in_approach
    }
}

/// The least distance between the centres of two parking spots for trolleys of `profile`: two
/// footprints and the trolley margin between them (at least 0.1 m) [m].
pub fn bay_spacing_m(profile: &crate::geometry::store_map::TrolleyProfile) -> Real {
    2.0 * profile.radius_m + profile.trolley_margin_m.max(0.1)
}

/// A trolley this close to a shelf stands in an aisle, where a shopper leaves it [m].
const AISLE_REACH_M: Real = 1.5;

/// Within this of a shelf's end, along its length, a place is the aisle's mouth, where the
/// ways along the aisle and across its end meet: not in the aisle, and nobody waits there [m].
const AISLE_END_M: Real = 1.0;

/// Whether `p` lies beside one of the `gondolas`, along its length and off its ends: in an
/// aisle. (A trolley left waiting at an aisle's mouth stood in the way of every trolley turning
/// round the shelf's end, and jammed the queue it waited for.)
fn beside_shelf(gondolas: &[Obstacle], p: Point2<Real>) -> bool {
    gondolas.iter().any(|g| {
        let b = g.aabb();
        let size = b.maxs - b.mins;
        let (lo, hi, along) = if size.x >= size.y {
            (b.mins.x, b.maxs.x, p.x)
        } else {
            (b.mins.y, b.maxs.y, p.y)
        };
        along > lo + AISLE_END_M && along < hi - AISLE_END_M && g.distance(p) < AISLE_REACH_M
    })
}

fn pt(xy: [Real; 2]) -> Point2<Real> {
    Point2::new(xy[0], xy[1])
}

/// How far out from a lane's last slot its way in is kept free of spots [m].
const APPROACH_M: Real = 3.5;
/// How far from its axis a trolley still counts as inside a queue lane [m].
const LANE_HALF_M: Real = 1.5;
/// A trolley less than this ahead of a slot's place counts as level with it [m].
const LEVEL_M: Real = 0.5;

impl TillGeom {
    /// Whether a trolley at `p` is not ahead of slot `slot`'s place in this till's lane: outside
    /// the lane (more than `LANE_HALF_M` from its axis, stop to one slot past the last), level
    /// with the slot, or further out. For `TillQueues::reorder`.
    pub fn behind(&self, p: Point2<Real>, slot: u32) -> bool {
        let Some(&at) = self.slots.get(slot as usize) else {
            return false;
        };
        let out = lane_out(self.stop, &self.slots);
        let mouth = self.slots[self.slots.len() - 1] + out;
        if segment_segment_distance(self.stop, mouth, p, p) > LANE_HALF_M {
            return true;
        }
        (p - self.stop).dot(&out) > (at - self.stop).dot(&out) - LEVEL_M
    }
}

/// The planner configuration the floors are prepared with: routes keep the shelf margin, grown
/// by the pose's uncertainty.
fn route_config(cfg: &FleetConfig, profile: &MotionProfile) -> PlannerConfig {
    cfg.planner
        .keeping(profile.static_margin_m + profile.uncertainty_m())
}

impl MapState {
    /// The floor a stuck trolley's detour is planned on (milliseconds: off the async threads):
    /// the map's (`through` when `gated`) with a trolley's footprint at every point of
    /// `standing`, but for those on the goal `to` (it is reached when they go).
    ///
    /// The footprints are grown by what the planner keeps from a trolley beyond what it keeps
    /// from a shelf, and the route guide is the map's, which keeps the shelf margin: a route
    /// round them keeps the trolley margin. With bare footprints and the bare configuration,
    /// the detour of a trolley boxed in by three standing devices led between two of them
    /// 1.2 m apart, 0.065 m from one, where the planner (keeping 0.18 m from each) would not
    /// drive: it stood there for minutes (a run of the 30-device test with a real trolley's
    /// footprint, round (28, 32)).
    pub fn detour_floor(
        &self,
        gated: bool,
        cfg: &FleetConfig,
        to: Point2<Real>,
        standing: &[Point2<Real>],
    ) -> StaticWorld {
        let floor = if gated { &self.through } else { &self.world };
        let r = floor.radius_m();
        let planner = route_config(cfg, &self.profile);
        let shelf = planner.static_keep_m(&self.profile);
        let trolley = planner.moving_keep_m(&self.profile, ObstacleKind::Trolley);
        let grown = r + (trolley - shelf).max(0.0);
        let mut obstacles = floor.obstacles().to_vec();
        obstacles.extend(
            standing
                .iter()
                .filter(|p| (*p - to).norm() > 2.0 * r)
                .filter_map(|p| Obstacle::circle([p.x, p.y], grown).ok()),
        );
        StaticWorld::new(floor.min(), floor.max(), obstacles, r, &planner)
    }

    /// Validates and prepares a map (milliseconds: call it off the async threads).
    pub fn prepare(map: StoreMap, version: u64, cfg: &FleetConfig) -> Result<Self, FleetError> {
        let mut map = map;
        map.trolley = cfg.trolley.apply(map.trolley);
        let prepared = map.validate()?;
        let profile = MotionProfile::of_trolleys(&map.trolley);
        let planner = route_config(cfg, &profile);
        let world = StaticWorld::new(
            prepared.min,
            prepared.max,
            prepared.obstacles.clone(),
            map.trolley.radius_m,
            &planner,
        );
        let mut gated = prepared.obstacles;
        gated.extend(map.tills.iter().filter_map(|t| {
            let slots: Vec<Point2<Real>> = t.queue_slots.iter().map(|s| pt(*s)).collect();
            lane_gate(&world, pt(t.stop), &slots)
        }));
        let through = StaticWorld::new(
            prepared.min,
            prepared.max,
            gated,
            map.trolley.radius_m,
            &planner,
        );
        // Boxes around every lane (slots and stop) where no spot may lie.
        let lanes: Vec<(Point2<Real>, Point2<Real>)> = map
            .tills
            .iter()
            .map(|t| {
                let mut lo = pt(t.stop);
                let mut hi = lo;
                for s in &t.queue_slots {
                    lo = lo.inf(&pt(*s));
                    hi = hi.sup(&pt(*s));
                }
                let m = Vector2::new(1.0, 1.5);
                (lo - m, hi + m)
            })
            .collect();
        let stops: Vec<(Point2<Real>, Real)> = map
            .tills
            .iter()
            .map(|t| (pt(t.stop), t.clear_radius_m + map.trolley.radius_m + 0.3))
            .collect();
        // The way into each lane: no spot may stand in it, or trolleys waiting for a slot wall the
        // lane's mouth off from the one whose slot it is (measured: a 300 s jam at till 2).
        let approaches: Vec<(Point2<Real>, Vector2<Real>)> = map
            .tills
            .iter()
            .filter(|t| !t.queue_slots.is_empty())
            .map(|t| {
                let slots: Vec<Point2<Real>> = t.queue_slots.iter().map(|s| pt(*s)).collect();
                (slots[slots.len() - 1], lane_out(pt(t.stop), &slots))
            })
            .collect();
        let keep_clear = KeepClear {
            lanes,
            stops,
            approaches,
            radius_m: map.trolley.radius_m,
        };
        let allowed = |p: Point2<Real>| {
            world.clearance_exact(p) >= SPOT_CLEARANCE_M && !keep_clear.contains(p)
        };
        // Two trolleys on neighbouring spots keep the trolley margin between their footprints.
        let spacing = cfg.spot_spacing_m.max(bay_spacing_m(&map.trolley));
        let mut taken: Vec<Point2<Real>> = Vec::new();
        // Waiting spots stand as far apart as parking spots: room to pass between them.
        let grid = Vector2::repeat((2.0 * map.trolley.radius_m + LOT_PASS_M).max(spacing));
        let spots = |center: Point2<Real>, n: usize, taken: &mut Vec<Point2<Real>>| {
            let out = spots_near(&world, center, n, grid, spacing, &allowed, taken, false);
            taken.extend(out.iter().copied());
            out
        };
        // Parking lots (pickup and trolley bay) in rows with a free lane between every two, so
        // every parked trolley can drive out: on a full grid the first trolleys parked are
        // boxed in by the later ones and never leave. And with room to pass between two parked
        // in a row: a row of trolleys 1 m apart is a wall the field cannot see round, and a
        // trolley cutting across it to a spot beyond stuck there (measured: 300 s in a
        // 30-trolley run).
        let lot_grid = Vector2::new(2.0 * map.trolley.radius_m + LOT_PASS_M, spacing);
        let lots = |center: Point2<Real>, n: usize, taken: &mut Vec<Point2<Real>>| {
            let out = spots_near(&world, center, n, lot_grid, spacing, &allowed, taken, true);
            taken.extend(out.iter().copied());
            out
        };
        let place = |kind: PlaceKind, fallback: Point2<Real>| {
            map.places
                .iter()
                .find(|p| p.kind == kind)
                .map_or(fallback, |p| pt(p.center))
        };
        let mid = Point2::from((prepared.min.coords + prepared.max.coords) * 0.5);
        let pickup = lots(
            place(PlaceKind::PickupBay, mid),
            SPOTS_PER_PLACE,
            &mut taken,
        );
        let bay = lots(
            place(PlaceKind::TrolleyBay, prepared.min + Vector2::new(2.0, 2.0)),
            SPOTS_PER_PLACE,
            &mut taken,
        );
        let mut tills = Vec::with_capacity(map.tills.len());
        for (i, t) in map.tills.iter().enumerate() {
            let slots: Vec<Point2<Real>> = t.queue_slots.iter().map(|s| pt(*s)).collect();
            // The lane entry, extended one slot further out.
            let last = slots[slots.len() - 1];
            let entry = last + lane_out(pt(t.stop), &slots) * (spacing + 0.5);
            let waiting = spots(entry, SPOTS_PER_PLACE / 2, &mut taken);
            tills.push(TillGeom {
                id: i as TillId + 1,
                name: t.name.clone(),
                stop: pt(t.stop),
                slots,
                clear_radius_m: t.clear_radius_m,
                waiting,
            });
        }
        let gondolas: Vec<Obstacle> = map
            .fixtures
            .iter()
            .filter(|f| f.kind == FixtureKind::Gondola)
            .filter_map(|f| Obstacle::from_shape(&f.shape).ok())
            .collect();
        let mut aisles = Vec::new();
        let step = 2.0;
        let mut y = prepared.min.y + 1.0;
        while y < prepared.max.y {
            let mut x = prepared.min.x + 1.0;
            while x < prepared.max.x {
                let p = Point2::new(x, y);
                if beside_shelf(&gondolas, p)
                    && world.clearance_exact(p) >= 0.5
                    && !keep_clear.contains(p)
                {
                    aisles.push(p);
                }
                x += step;
            }
            y += step;
        }
        if aisles.is_empty() {
            aisles = bay.clone();
        }
        room_for_trolleys(&world, &map, cfg, (&bay, &tills, &pickup))?;
        Ok(Self {
            version,
            profile,
            map,
            world,
            through,
            tills,
            pickup,
            bay,
            aisles,
            gondolas,
            keep_clear,
        })
    }

    /// Whether a trolley at `p` may wait there for a queue slot: it stands in an aisle, beside
    /// a shelf, where its customer left it to shop, and not round the tills. Elsewhere (on the
    /// way to the tills, in a lane) it waits at a waiting spot.
    pub fn holds_here(&self, p: Point2<Real>) -> bool {
        beside_shelf(&self.gondolas, p)
            && !self.keep_clear.contains(p)
            && self.world.clearance_exact(p) >= 0.0
    }

    /// A till's geometry.
    pub fn till(&self, id: TillId) -> Option<&TillGeom> {
        (id as usize).checked_sub(1).and_then(|i| self.tills.get(i))
    }
}

/// Whether the trolleys fit the floor with the room their profile keeps (`need`: radius, shelf
/// margin and the pose's uncertainty, from every fixture and wall). Else the profile cannot work
/// on this floor: 422, naming the margin and the place.
/// * A trolley keeping its margin must come within its tolerance of every till's stop and
///   queue slot. A point's clearance grows at most as fast as the point moves, so a place with
///   less than `need − tolerance` has no point within the tolerance the trolley may stand on.
/// * Two trolleys on neighbouring places of a queue (the stop, slot 1, slot 2, …) must keep
///   their margin from each other, as the planner makes them.
/// * From the trolley bay the route guide (on the floor inflated by radius and shelf margin)
///   must reach every till's stop and queue slots and the pickup bay.
fn room_for_trolleys(
    world: &StaticWorld,
    map: &StoreMap,
    cfg: &FleetConfig,
    places: (&[Point2<Real>], &[TillGeom], &[Point2<Real>]),
) -> Result<(), FleetError> {
    let (bay, tills, pickup) = places;
    let p = map.trolley;
    let r = p.radius_m;
    let need = r + p.shelf_margin_m + POSE_SIGMA_K * p.pose_sigma_m;
    for t in tills {
        let stop = std::iter::once((t.stop, cfg.stop_tolerance_m, format!("{}'s stop", t.name)));
        let slots = t.slots.iter().enumerate().map(|(k, &s)| {
            let what = format!("queue slot {} of {}", k + 1, t.name);
            (s, cfg.slot_tolerance_m, what)
        });
        for (at, tolerance, what) in stop.chain(slots) {
            let room = world.clearance_exact(at) + r;
            if room + tolerance < need {
                return Err(FleetError::Map(MapError::Profile {
                    field: "trolley.shelf_margin_m",
                    reason: format!(
                        "{what} is {room:.2} m from the nearest fixture or wall; with a \
                         footprint radius of {r} m, this margin and the pose's uncertainty a \
                         trolley keeps {need:.2} m and so never comes within {tolerance} m of it"
                    ),
                }));
            }
        }
    }
    // Both trolleys' poses are uncertain: the margin grows by both (as the planner keeps it).
    let apart = 2.0 * r + p.trolley_margin_m + 2.0 * POSE_SIGMA_K * p.pose_sigma_m;
    for t in tills {
        let mut places = std::iter::once(t.stop).chain(t.slots.iter().copied());
        let Some(mut ahead) = places.next() else {
            continue;
        };
        for (k, at) in places.enumerate() {
            let d = (at - ahead).norm();
            if d < apart {
                let before = if k == 0 {
                    "the stop".to_owned()
                } else {
                    format!("slot {k}")
                };
                return Err(FleetError::Map(MapError::Profile {
                    field: "trolley.trolley_margin_m",
                    reason: format!(
                        "queue slot {} of {} is {d:.2} m from {before}; two trolleys with a \
                         footprint radius of {r} m keeping this margin and the pose's \
                         uncertainty need {apart:.2} m",
                        k + 1,
                        t.name
                    ),
                }));
            }
            ahead = at;
        }
    }
    let Some(&from) = bay.first() else {
        return Ok(());
    };
    let unreachable = |what: String| {
        FleetError::Map(MapError::Profile {
            field: "trolley.shelf_margin_m",
            reason: format!(
                "with a footprint radius of {r} m, this margin and the pose's uncertainty a \
                 trolley needs passages {w:.2} m wide, and none leads from the trolley bay to \
                 {what}",
                w = 2.0 * need,
            ),
        })
    };
    let reach = |to: Point2<Real>| {
        world.clearance_exact(to) >= 0.0 && world.route().route(world, from, to).is_some()
    };
    for t in tills {
        if !reach(t.stop) {
            return Err(unreachable(format!("{}'s stop", t.name)));
        }
        if let Some(k) = t.slots.iter().position(|&s| !reach(s)) {
            return Err(unreachable(format!("queue slot {} of {}", k + 1, t.name)));
        }
    }
    if let Some(&to) = pickup.first()
        && !reach(to)
    {
        return Err(unreachable("the pickup bay".into()));
    }
    Ok(())
}

/// How far past the centre of a lane's last slot its gate lies, beyond the trolley's radius [m].
const GATE_OFFSET_M: Real = 0.3;
/// Half the widest gate: a lane without side walls is gated this far each side [m].
const GATE_HALF_M: Real = 3.0;

/// The outward direction of a queue lane at its last slot (away from the till).
fn lane_out(stop: Point2<Real>, slots: &[Point2<Real>]) -> Vector2<Real> {
    let last = slots[slots.len() - 1];
    let from = if slots.len() > 1 {
        slots[slots.len() - 2]
    } else {
        stop
    };
    (last - from)
        .try_normalize(1e-6)
        .or_else(|| (last - stop).try_normalize(1e-6))
        .unwrap_or(Vector2::x())
}

/// A thin gate across a queue lane just past its last slot, reaching across to the lane's walls
/// (or `GATE_HALF_M` each side where there are none); `None` for a lane without slots.
fn lane_gate(world: &StaticWorld, stop: Point2<Real>, slots: &[Point2<Real>]) -> Option<Obstacle> {
    let last = *slots.last()?;
    let out = lane_out(stop, slots);
    let across = Vector2::new(-out.y, out.x);
    let c = last + out * (world.radius_m() + GATE_OFFSET_M);
    let reach = |side: Real| {
        let step = 0.05;
        let mut t: Real = 0.0;
        while t < GATE_HALF_M {
            // The surface distance at `p`: the wall is reached.
            if world.clearance_exact(c + across * side * t) + world.radius_m() <= step {
                return t + step;
            }
            t += step;
        }
        GATE_HALF_M
    };
    let (a, b) = (c + across * reach(1.0), c - across * reach(-1.0));
    let h = out * 0.05;
    let corners = [a - h, b - h, b + h, a + h].map(|p| [p.x, p.y]);
    PolygonShape::new(&corners).ok().map(Obstacle::Polygon)
}

/// Up to `n` free spots on a grid of `step` (x, y) around `center`, nearest first, at least
/// `spacing` from the spots in `taken`; with `lanes`, only every other row (the rows between
/// stay free to drive along).
#[allow(clippy::too_many_arguments)]
fn spots_near(
    world: &StaticWorld,
    center: Point2<Real>,
    n: usize,
    step: Vector2<Real>,
    spacing: Real,
    allowed: &impl Fn(Point2<Real>) -> bool,
    taken: &[Point2<Real>],
    lanes: bool,
) -> Vec<Point2<Real>> {
    let mut cand = Vec::new();
    let k = 12i32;
    for i in -k..=k {
        for j in -k..=k {
            if lanes && j % 2 != 0 {
                continue;
            }
            let p = center + Vector2::new(i as Real * step.x, j as Real * step.y);
            if allowed(p) && taken.iter().all(|q| (p - q).norm() >= spacing - 1e-3) {
                cand.push(p);
            }
        }
    }
    cand.sort_by(|a, b| (a - center).norm().total_cmp(&(b - center).norm()));
    // Reachable from the nearest free candidate (the centre itself may be inside a fixture).
    let Some(&from) = cand.first() else {
        return Vec::new();
    };
    cand.into_iter()
        .filter(|&p| p == from || world.route().route(world, from, p).is_some())
        .take(n)
        .collect()
}

/// A trolley on the board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardEntry {
    /// Its number.
    pub trolley: u32,
    /// Position [m].
    pub pos: Point2<Real>,
    /// Velocity [m/s].
    pub vel: Vector2<Real>,
    /// Where a device-driven trolley last said it was while it drives to `pos` (its waypoint):
    /// the device is somewhere between the two, so neighbours keep clear of both [m].
    pub trail: Option<Point2<Real>>,
}

/// A trail closer than this to the board position adds nothing [m].
const TRAIL_MIN_M: Real = 0.005;
/// Rounding a sweep may eat into the kept distance without counting as closer [m].
const TOUCH_SLACK_M: Real = 1e-4;
/// What two trolleys' footprints keep between them beyond touching, whatever the planners
/// did: room for a device's tracking error [m].
pub const SEPARATION_M: Real = 0.03;

/// One planner step of a trolley, for [`Board::try_move`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// Where it is (a device-driven one: where its device last said) [m].
    pub from: Point2<Real>,
    /// Where the step takes it (its waypoint) [m].
    pub to: Point2<Real>,
    /// Its velocity after the step [m/s].
    pub vel: Vector2<Real>,
    /// Whether a device drives it (it stays on the board at `from` until its next step).
    pub device: bool,
}

/// Latest pose of every trolley, shared by all tasks (one slot per trolley).
#[derive(Debug, Default)]
pub struct Board {
    /// Slots by index; an index is handed out once per trolley and never reused.
    entries: RwLock<Vec<BoardEntry>>,
}

impl Board {
    /// Adds a trolley; returns its slot index.
    pub fn insert(&self, e: BoardEntry) -> usize {
        let mut v = self.entries.write().unwrap_or_else(|p| p.into_inner());
        v.push(e);
        v.len() - 1
    }

    /// Updates a trolley's slot: a trolley that stands where the board says (no trail; a
    /// step, with its trail, goes through [`Board::try_move`]).
    pub fn set(&self, idx: usize, pos: Point2<Real>, vel: Vector2<Real>) {
        let mut v = self.entries.write().unwrap_or_else(|p| p.into_inner());
        if let Some(e) = v.get_mut(idx) {
            e.pos = pos;
            e.vel = vel;
            e.trail = None;
        }
    }

    /// Moves a trolley's slot from `from` to `to` (its trail `from` when a device drives it) if
    /// the sweep between them keeps `2 · radius + SEPARATION_M` from every other trolley's
    /// footprint (the segment from its trail to its position), or at least does not come
    /// closer to one that is nearer already. Otherwise the slot is set standing at `from` and
    /// the answer is false.
    ///
    /// Check and write are one critical section: two tasks stepping at the same moment into
    /// the same gap each planned against the other's old position, and only this makes the
    /// second one see the first one's new one (measured before it: 6-8 cm overlaps between
    /// server-driven trolleys under load in tests/api/ws.rs).
    pub fn try_move(&self, idx: usize, step: Move, radius: Real) -> bool {
        let mut v = self.entries.write().unwrap_or_else(|p| p.into_inner());
        let contact = 2.0 * radius + SEPARATION_M;
        let reach = contact + (step.to - step.from).norm();
        let ok = v.iter().enumerate().all(|(i, e)| {
            if i == idx {
                return true;
            }
            let tail = e.trail.unwrap_or(e.pos);
            // Far from both ends of the other's footprint: no need for the exact sweep.
            if (e.pos - step.from).norm() - reach > contact
                && (tail - step.from).norm() - reach > contact
            {
                return true;
            }
            let swept = segment_segment_distance(step.from, step.to, tail, e.pos);
            let now = segment_segment_distance(step.from, step.from, tail, e.pos);
            swept >= contact.min(now) - TOUCH_SLACK_M
        });
        if let Some(e) = v.get_mut(idx) {
            if ok {
                e.pos = step.to;
                e.vel = step.vel;
                e.trail = step.device.then_some(step.from);
            } else {
                e.pos = step.from;
                e.vel = Vector2::zeros();
                e.trail = None;
            }
        }
        ok
    }

    /// Puts trolley `idx` where `step` takes it, unchecked: a refused trolley braking on
    /// (its footprint from `from` to `to` while a device drives it), or standing at `to`.
    pub fn place(&self, idx: usize, step: Move) {
        let mut v = self.entries.write().unwrap_or_else(|p| p.into_inner());
        if let Some(e) = v.get_mut(idx) {
            e.pos = step.to;
            e.vel = step.vel;
            e.trail = step.device.then_some(step.from);
        }
    }

    /// A copy of one entry.
    pub fn get(&self, idx: usize) -> Option<BoardEntry> {
        self.entries
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .get(idx)
            .copied()
    }

    /// A copy of every entry.
    pub fn all(&self) -> Vec<BoardEntry> {
        self.entries
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Where the other trolleys within `range` of `at` stand that move slower than
    /// `standing_mps` (a device-driven one on its way: its waypoint and its trail) [m].
    pub fn standing(
        &self,
        me: usize,
        at: Point2<Real>,
        range: Real,
        standing_mps: Real,
    ) -> Vec<Point2<Real>> {
        let v = self.entries.read().unwrap_or_else(|p| p.into_inner());
        let mut out = Vec::new();
        for (i, e) in v.iter().enumerate() {
            if i == me || (e.pos - at).norm() > range || e.vel.norm() >= standing_mps {
                continue;
            }
            out.push(e.pos);
            out.extend(e.trail.filter(|t| (t - e.pos).norm() > TRAIL_MIN_M));
        }
        out
    }

    /// Pushes the other trolleys within `range` of `at` onto `out`, as moving obstacles
    /// predicted `dt_s` ahead. A device-driven trolley on its way to its waypoint is pushed
    /// twice: at the waypoint, moving with its velocity, and standing at its last reported
    /// position (its trail): the device is somewhere between them, a round trip behind the plan,
    /// and a device that lags more is still at its trail, not where its velocity would take it.
    /// Every trolley of the fleet brakes for what is in its way (see `MovingObstacle::braking`).
    pub fn neighbours(
        &self,
        me: usize,
        at: Point2<Real>,
        range: Real,
        radius: Real,
        dt_s: Real,
        out: &mut Vec<MovingObstacle>,
    ) {
        let v = self.entries.read().unwrap_or_else(|p| p.into_inner());
        let r2 = range * range;
        for (i, e) in v.iter().enumerate() {
            if i == me || (e.pos - at).norm_squared() > r2 {
                continue;
            }
            let trail = e
                .trail
                .filter(|t| (t - e.pos).norm_squared() > TRAIL_MIN_M * TRAIL_MIN_M)
                .map(|t| (t, Vector2::zeros()));
            for (p, v) in std::iter::once((e.pos, e.vel)).chain(trail) {
                if let Ok(shape) = Obstacle::circle([0.0, 0.0], radius) {
                    out.push(
                        MovingObstacle::new(
                            shape,
                            p.coords,
                            p.coords + v * dt_s,
                            v,
                            ObstacleKind::Trolley,
                        )
                        .braking(),
                    );
                }
            }
        }
    }
}

/// A person (or thing) seen on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonReport {
    /// Position [m].
    pub x: Real,
    /// Position [m].
    pub y: Real,
    /// Velocity [m/s].
    pub vx: Real,
    /// Velocity [m/s].
    pub vy: Real,
    /// Footprint radius [m].
    pub radius_m: Real,
    /// How long the report stays valid [ms, wall clock].
    pub ttl_ms: u64,
}

#[derive(Debug, Clone, Copy)]
struct Person {
    p: PersonReport,
    seen: Instant,
    expires: Instant,
}

/// People on the floor, by source (a sensor, a shopper, a trolley's own sensors).
#[derive(Debug, Default)]
pub struct People {
    by_source: RwLock<HashMap<u64, Vec<Person>>>,
}

impl People {
    /// Replaces (`replace`) or extends what `source` sees.
    pub fn report(&self, source: u64, items: &[PersonReport], replace: bool, now: Instant) {
        let mut m = self.by_source.write().unwrap_or_else(|p| p.into_inner());
        let v = m.entry(source).or_default();
        if replace {
            v.clear();
        }
        v.extend(items.iter().filter(|p| valid(p)).map(|&p| Person {
            p,
            seen: now,
            expires: now + std::time::Duration::from_millis(p.ttl_ms),
        }));
    }

    /// Drops expired reports.
    pub fn prune(&self, now: Instant) {
        let mut m = self.by_source.write().unwrap_or_else(|p| p.into_inner());
        m.retain(|_, v| {
            v.retain(|p| p.expires > now);
            !v.is_empty()
        });
    }

    /// Where every live person is now (extrapolated from the report): centre, velocity, radius.
    pub fn all(&self, now: Instant, sim_speed: f64) -> Vec<(Point2<Real>, Vector2<Real>, Real)> {
        let m = self.by_source.read().unwrap_or_else(|p| p.into_inner());
        m.values()
            .flatten()
            .filter(|p| p.expires > now)
            .map(|p| person_now(p, now, sim_speed))
            .collect()
    }

    /// Pushes the people within `range` of `at` onto `out`, predicted `dt_s` ahead.
    pub fn neighbours(
        &self,
        at: Point2<Real>,
        range: Real,
        now: Instant,
        sim_speed: f64,
        dt_s: Real,
        out: &mut Vec<MovingObstacle>,
    ) {
        let m = self.by_source.read().unwrap_or_else(|p| p.into_inner());
        for p in m.values().flatten() {
            if p.expires <= now {
                continue;
            }
            let (c, v, r) = person_now(p, now, sim_speed);
            if (c - at).norm() - r > range {
                continue;
            }
            if let Ok(shape) = Obstacle::circle([0.0, 0.0], r) {
                out.push(MovingObstacle::new(
                    shape,
                    c.coords,
                    c.coords + v * dt_s,
                    v,
                    ObstacleKind::Person,
                ));
            }
        }
    }
}

fn valid(p: &PersonReport) -> bool {
    [p.x, p.y, p.vx, p.vy, p.radius_m]
        .iter()
        .all(|v| v.is_finite())
        && p.radius_m > 0.0
}

fn person_now(p: &Person, now: Instant, sim_speed: f64) -> (Point2<Real>, Vector2<Real>, Real) {
    let v = Vector2::new(p.p.vx, p.p.vy);
    // Simulated seconds since the report, capped at one second (beyond, constant velocity is a guess).
    let age = (now.saturating_duration_since(p.seen).as_secs_f64() * sim_speed).min(1.0) as Real;
    (Point2::new(p.p.x, p.p.y) + v * age, v, p.p.radius_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::demo_store;
    use crate::runtime::fleet::walkers::point_segment_distance;

    /// Found by the 30-device test with a real trolley's footprint: a trolley boxed in by
    /// three devices standing on the aisle points round it, 2 m apart, its route north between
    /// two of them. Its detour keeps the trolley margin from every standing one (here it goes
    /// round them), where the bare footprints let the route guide through the 1.2 m between
    /// two of them, and the planner would not drive it.
    #[test]
    fn a_detour_keeps_the_trolley_margin_from_the_trolleys_standing() {
        let mut cfg = FleetConfig::default();
        cfg.trolley.radius_m = Some(0.4);
        let m = MapState::prepare(demo_store(), 1, &cfg).unwrap();
        let r = m.world.radius_m();
        let keep = route_config(&cfg, &m.profile).moving_keep_m(&m.profile, ObstacleKind::Trolley);
        let (from, to) = (Point2::new(27.0, 31.0), Point2::new(46.5, 35.5));
        let standing = [
            Point2::new(29.0, 31.0),
            Point2::new(27.0, 33.0),
            Point2::new(29.0, 33.0),
        ];
        let gap = |route: &[Point2<Real>]| {
            let mut legs = vec![from];
            legs.extend_from_slice(route);
            standing
                .iter()
                .flat_map(|c| {
                    legs.windows(2)
                        .map(move |w| point_segment_distance(*c, w[0], w[1]))
                })
                .fold(Real::INFINITY, Real::min)
                - 2.0 * r
        };
        let floor = m.detour_floor(false, &cfg, to, &standing);
        let route = floor.route().route(&floor, from, to).expect("a way round");
        assert!(
            gap(&route) >= keep,
            "{:.3} m from a standing trolley: {route:?}",
            gap(&route)
        );
    }

    #[test]
    fn a_device_on_its_way_is_avoided_at_its_waypoint_and_standing_at_its_trail() {
        let board = Board::default();
        let me = board.insert(BoardEntry {
            trolley: 1,
            pos: Point2::new(0.0, 0.0),
            vel: Vector2::zeros(),
            trail: None,
        });
        let other = board.insert(BoardEntry {
            trolley: 2,
            pos: Point2::new(1.0, 0.0),
            vel: Vector2::zeros(),
            trail: None,
        });
        let vel = Vector2::new(1.0, 0.0);
        let device_step = |from: Point2<Real>| Move {
            from,
            to: Point2::new(1.2, 0.0),
            vel,
            device: true,
        };
        assert!(board.try_move(other, device_step(Point2::new(1.0, 0.0)), 0.25));
        let mut out = Vec::new();
        board.neighbours(me, Point2::new(0.0, 0.0), 4.0, 0.25, 0.5, &mut out);
        assert_eq!(out.len(), 2, "the waypoint and the trail");
        assert_eq!(out[0].now, Vector2::new(1.2, 0.0));
        assert_eq!(out[0].next, Vector2::new(1.7, 0.0), "the waypoint moves on");
        assert_eq!(out[1].now, Vector2::new(1.0, 0.0));
        assert_eq!(out[1].next, out[1].now, "the trail stands");
        // Arrived (no trail) or a trail on the waypoint itself: one obstacle.
        assert!(board.try_move(other, device_step(Point2::new(1.2, 0.001)), 0.25));
        out.clear();
        board.neighbours(me, Point2::new(0.0, 0.0), 4.0, 0.25, 0.5, &mut out);
        assert_eq!(out.len(), 1);
        board.set(other, Point2::new(1.2, 0.0), Vector2::zeros());
        out.clear();
        board.neighbours(me, Point2::new(0.0, 0.0), 4.0, 0.25, 0.5, &mut out);
        assert_eq!(out.len(), 1);
    }

    fn entry(trolley: u32, x: Real, y: Real) -> BoardEntry {
        BoardEntry {
            trolley,
            pos: Point2::new(x, y),
            vel: Vector2::zeros(),
            trail: None,
        }
    }

    fn step(from: Point2<Real>, to: Point2<Real>, device: bool) -> Move {
        Move {
            from,
            to,
            vel: to - from,
            device,
        }
    }

    #[test]
    fn of_two_trolleys_stepping_into_one_gap_only_the_first_moves() {
        let board = Board::default();
        let a = board.insert(entry(1, 0.0, 0.0));
        let b = board.insert(entry(2, 1.0, 0.0));
        // Both planned against the other's old position: each step alone is fine.
        let (to_a, to_b) = (Point2::new(0.2, 0.0), Point2::new(0.65, 0.0));
        assert!(board.try_move(a, step(Point2::new(0.0, 0.0), to_a, false), 0.25));
        assert!(!board.try_move(b, step(Point2::new(1.0, 0.0), to_b, false), 0.25));
        assert_eq!(board.get(a).unwrap().pos, to_a);
        let e = board.get(b).unwrap();
        assert_eq!((e.pos, e.vel), (Point2::new(1.0, 0.0), Vector2::zeros()));
        // Moving away, or alongside at contact distance, is allowed.
        assert!(board.try_move(
            b,
            step(Point2::new(1.0, 0.0), Point2::new(1.2, 0.0), false),
            0.25
        ));
    }

    #[test]
    fn standing_trolleys_are_the_slow_ones_in_range_with_their_trails() {
        let board = Board::default();
        let me = board.insert(entry(1, 0.0, 0.0));
        let parked = board.insert(entry(2, 2.0, 0.0));
        let far = board.insert(entry(3, 20.0, 0.0));
        let moving = board.insert(entry(4, 0.0, 2.0));
        let device = board.insert(entry(5, 0.0, -2.0));
        board.set(moving, Point2::new(0.0, 2.0), Vector2::new(0.5, 0.0));
        // A device stepping slowly: its waypoint and its trail both stand in the way.
        let slow = Move {
            from: Point2::new(0.0, -2.0),
            to: Point2::new(0.0, -2.02),
            vel: Vector2::new(0.0, -0.02),
            device: true,
        };
        assert!(board.try_move(device, slow, 0.25));
        let got = board.standing(me, Point2::new(0.0, 0.0), 10.0, 0.05);
        assert_eq!(
            got,
            vec![
                Point2::new(2.0, 0.0),
                Point2::new(0.0, -2.02),
                Point2::new(0.0, -2.0)
            ]
        );
        assert!(
            board
                .standing(parked, Point2::new(2.0, 0.0), 1.0, 0.05)
                .is_empty()
        );
        assert_eq!(
            board.standing(me, Point2::new(20.0, 0.0), 1.0, 0.05),
            vec![board.get(far).unwrap().pos]
        );
    }

    #[test]
    fn a_device_driven_trolley_blocks_the_whole_way_to_its_waypoint() {
        let board = Board::default();
        let dev = board.insert(entry(1, 0.0, 0.0));
        let other = board.insert(entry(2, 1.0, 1.0));
        assert!(board.try_move(
            dev,
            step(Point2::new(0.0, 0.0), Point2::new(2.0, 0.0), true),
            0.25
        ));
        let e = board.get(dev).unwrap();
        assert_eq!(e.trail, Some(Point2::new(0.0, 0.0)));
        // (1, 0.45) is 1 m from both ends but 0.45 m from the segment between them.
        assert!(!board.try_move(
            other,
            step(Point2::new(1.0, 1.0), Point2::new(1.0, 0.45), false),
            0.25
        ));
        assert!(board.try_move(
            other,
            step(Point2::new(1.0, 1.0), Point2::new(1.0, 0.55), false),
            0.25
        ));
        // The sweep counts, not only where the step ends: no jumping through.
        let c = board.insert(entry(3, 3.0, -1.0));
        let across = step(Point2::new(3.0, -1.0), Point2::new(3.0, 1.0), false);
        assert!(board.try_move(c, across, 0.25), "3 m from the other two");
        let d = board.insert(entry(4, 1.8, -0.6));
        let across = step(Point2::new(1.8, -0.6), Point2::new(1.8, 0.6), false);
        assert!(!board.try_move(d, across, 0.25), "through the device's way");
    }

    #[test]
    fn trolleys_that_touch_may_part_but_not_come_closer() {
        let board = Board::default();
        let a = board.insert(entry(1, 0.0, 0.0));
        let _b = board.insert(entry(2, 0.4, 0.0));
        assert!(!board.try_move(
            a,
            step(Point2::new(0.0, 0.0), Point2::new(0.05, 0.0), false),
            0.25
        ));
        assert!(board.try_move(
            a,
            step(Point2::new(0.0, 0.0), Point2::new(0.0, 0.05), false),
            0.25
        ));
        assert!(board.try_move(
            a,
            step(Point2::new(0.0, 0.05), Point2::new(-0.1, 0.05), false),
            0.25
        ));
    }

    proptest::proptest! {
        /// Whatever steps are tried, in whatever order, trolleys that start apart never overlap
        /// (each step is checked against where the others are at that moment).
        #[test]
        fn no_sequence_of_steps_makes_two_trolleys_overlap(
            starts in proptest::collection::vec((0u8..8, 0u8..8), 2..10),
            steps in proptest::collection::vec((0usize..10, -0.3f32..0.3, -0.3f32..0.3, proptest::bool::ANY, proptest::bool::ANY), 1..200),
        ) {
            let r = 0.25;
            let board = Board::default();
            let mut seen = std::collections::BTreeSet::new();
            let mut idx = Vec::new();
            for (k, (i, j)) in starts.iter().enumerate() {
                if seen.insert((*i, *j)) {
                    idx.push(board.insert(entry(k as u32, Real::from(*i) * 0.6, Real::from(*j) * 0.6)));
                }
            }
            for (who, dx, dy, device, lag) in steps {
                let i = idx[who % idx.len()];
                let e = board.get(i).unwrap();
                // A device-driven trolley's device is at its trail or has reached its waypoint.
                let from = if lag { e.trail.unwrap_or(e.pos) } else { e.pos };
                let _ = board.try_move(i, step(from, e.pos + Vector2::new(dx, dy), device), r);
                let all = board.all();
                for (m, p) in all.iter().enumerate() {
                    for q in &all[m + 1..] {
                        let d = segment_segment_distance(p.trail.unwrap_or(p.pos), p.pos, q.trail.unwrap_or(q.pos), q.pos);
                        proptest::prop_assert!(d >= 2.0 * r + SEPARATION_M - 1e-3, "{p:?} {q:?}: {d}");
                    }
                }
            }
        }
    }

    /// Whether the polyline `from → route` passes within `d` of `p`.
    fn passes(from: Point2<Real>, route: &[Point2<Real>], p: Point2<Real>, d: Real) -> bool {
        let mut here = from;
        route.iter().any(|&q| {
            let near = segment_segment_distance(here, q, p, p) < d;
            here = q;
            near
        })
    }

    #[test]
    fn a_trolley_leaving_a_till_keeps_out_of_every_queue_lane() {
        let m = MapState::prepare(demo_store(), 1, &FleetConfig::default()).unwrap();
        let w = &m.through;
        for t in &m.tills {
            for to in m.pickup.iter().take(5).chain(m.bay.iter().take(5)) {
                let route = w.route().route(w, t.stop, *to).expect("a way out");
                // Not back through its own queue, nor through anybody else's.
                for (k, g) in m.tills.iter().enumerate() {
                    for s in &g.slots[usize::from(g.id == t.id)..] {
                        assert!(
                            !passes(t.stop, &route, *s, 0.6),
                            "till {} → {to:?} passes slot {s:?} of till {}: {route:?}",
                            t.id,
                            k + 1
                        );
                    }
                }
            }
        }
        // On the open floor the shortest way from till 1 to the pickup bay runs back through
        // its own lane: the gate is what keeps leaving trolleys out of the queue.
        let t = &m.tills[0];
        let open = m
            .world
            .route()
            .route(&m.world, t.stop, m.pickup[0])
            .unwrap();
        let b = lane_gate(&m.world, t.stop, &t.slots).unwrap().aabb();
        let x = (b.mins.x + b.maxs.x) / 2.0;
        let (lo, hi) = (Point2::new(x, b.mins.y), Point2::new(x, b.maxs.y));
        let mut here = t.stop;
        let crosses = open.iter().any(|&q| {
            let c = crate::geometry::shape::segments_touch(here, q, lo, hi);
            here = q;
            c
        });
        assert!(crosses, "{open:?} misses the gate {lo:?}–{hi:?}");
        // Slots, waiting spots and stops stay reachable on the open floor, and a gate never
        // shuts a slot in.
        for g in &m.tills {
            for s in &g.slots {
                assert!(m.through.clearance_exact(*s) > 0.0, "{s:?}");
                assert!(m.world.route().route(&m.world, m.bay[0], *s).is_some());
            }
        }
    }

    #[test]
    fn a_trolley_is_behind_a_slot_when_outside_the_lane_or_not_clearly_ahead() {
        let m = MapState::prepare(demo_store(), 1, &FleetConfig::default()).unwrap();
        // Till 3: stop (58.5, 30), slots 55.5 … 49.5 along y = 30, the mouth at x 48.5.
        let t = &m.tills[2];
        let at = |x, y| Point2::new(x, y);
        assert!(
            !t.behind(at(52.5, 30.0), 4),
            "in the lane, well ahead of slot 4"
        );
        assert!(
            t.behind(at(49.28, 29.23), 4),
            "beside slot 4 (the jam of a stress run)"
        );
        assert!(t.behind(at(49.28, 29.23), 3));
        assert!(t.behind(at(47.0, 30.0), 4), "at the mouth");
        assert!(
            t.behind(at(52.5, 26.0), 1),
            "beside the lane, behind its wall"
        );
        assert!(!t.behind(at(55.0, 30.0), 1));
        assert!(!t.behind(at(55.0, 30.0), 9), "no such slot");
    }

    #[test]
    fn a_lane_without_walls_gets_a_gate_of_bounded_width() {
        let cfg = PlannerConfig::default();
        let w = StaticWorld::new(
            Point2::new(0.0, 0.0),
            Point2::new(20.0, 20.0),
            Vec::new(),
            0.25,
            &cfg,
        );
        let slots = [Point2::new(10.0, 10.0), Point2::new(8.5, 10.0)];
        let gate = lane_gate(&w, Point2::new(12.0, 10.0), &slots).unwrap();
        let b = gate.aabb();
        // Just past the last slot, across the lane (x), 2·GATE_HALF_M wide (y).
        let x = 8.5 - 0.25 - GATE_OFFSET_M;
        assert!((b.mins.x - (x - 0.05)).abs() < 1e-3 && (b.maxs.x - (x + 0.05)).abs() < 1e-3);
        assert!(
            (b.maxs.y - b.mins.y - 2.0 * GATE_HALF_M).abs() < 1e-3,
            "{b:?}"
        );
        assert!(lane_gate(&w, Point2::new(12.0, 10.0), &[]).is_none());
    }

    #[test]
    fn demo_store_spots_are_free_apart_and_clear_of_the_tills() {
        let cfg = FleetConfig::default();
        let m = MapState::prepare(demo_store(), 3, &cfg).unwrap();
        assert_eq!(m.version, 3);
        assert_eq!(m.tills.len(), 3);
        assert!(
            m.pickup.len() >= 20 && m.bay.len() >= 20,
            "{} {}",
            m.pickup.len(),
            m.bay.len()
        );
        assert!(m.aisles.len() >= 40);
        // In a lot, two spots side by side leave a trolley room to pass between them.
        for lot in [&m.pickup, &m.bay] {
            for (i, p) in lot.iter().enumerate() {
                for q in &lot[i + 1..] {
                    if (p.y - q.y).abs() < 1e-3 {
                        assert!(
                            (p - q).norm() >= 2.0 * 0.25 + LOT_PASS_M - 1e-3,
                            "{p:?} {q:?}"
                        );
                    }
                }
            }
        }
        let mut all: Vec<Point2<Real>> = m.pickup.iter().chain(&m.bay).copied().collect();
        for t in &m.tills {
            // The report's lane has six slots; the two facing gondolas five.
            assert_eq!(t.slots.len(), if t.id == 2 { 6 } else { 5 });
            assert!(
                t.waiting.len() >= 5,
                "till {} has too few places to wait",
                t.id
            );
            // None in the way into any lane, and two never closer than a trolley can pass.
            for w in &t.waiting {
                for g in &m.tills {
                    let last = g.slots[g.slots.len() - 1];
                    let out = lane_out(g.stop, &g.slots);
                    let along = (w - last).dot(&out);
                    let across = ((w - last) - out * along).norm();
                    assert!(
                        !(0.0..=APPROACH_M).contains(&along) || across > LANE_HALF_M + 0.25,
                        "waiting spot {w:?} of till {} is in the way into till {}",
                        t.id,
                        g.id
                    );
                }
                for v in &t.waiting {
                    assert!(v == w || (v - w).norm() >= 2.0 * 0.25 + LOT_PASS_M - 1e-3);
                }
            }
            all.extend(&t.waiting);
        }
        for (i, p) in all.iter().enumerate() {
            assert!(m.world.clearance_exact(*p) >= SPOT_CLEARANCE_M, "{p:?}");
            for t in &m.tills {
                // A parked or waiting trolley never blocks a till's 2 m rule.
                assert!(
                    (p - t.stop).norm() > t.clear_radius_m + m.world.radius_m(),
                    "{p:?}"
                );
            }
            for q in &all[i + 1..] {
                assert!((p - q).norm() >= cfg.spot_spacing_m - 1e-3, "{p:?} {q:?}");
            }
        }
        assert!(m.till(0).is_none() && m.till(4).is_none() && m.till(2).is_some());
    }

    #[test]
    fn trolleys_wait_for_a_slot_in_the_aisles_but_never_round_the_tills() {
        let m = MapState::prepare(demo_store(), 1, &FleetConfig::default()).unwrap();
        // Every aisle point a shopper goes to is a place to wait.
        assert!(m.aisles.iter().all(|&p| m.holds_here(p)));
        let p = |x: Real, y: Real| Point2::new(x, y);
        // Beside a shelf, across the store.
        for q in [p(7.0, 10.0), p(27.0, 30.0), p(39.5, 12.0)] {
            assert!(m.holds_here(q), "{q:?}");
        }
        // In the open between the shelves and the tills (where the waiting spots stand), in a
        // lane, by a stop, in the way into a lane even beside a shelf, inside a shelf.
        for q in [
            p(43.0, 20.0),
            p(52.5, 10.0),
            p(57.5, 31.0),
            p(46.8, 20.0),
            p(5.5, 10.0),
        ] {
            assert!(!m.holds_here(q), "{q:?}");
        }
    }

    #[test]
    fn people_expire_and_sources_replace_their_reports() {
        let people = People::default();
        let now = Instant::now();
        let p = PersonReport {
            x: 1.0,
            y: 2.0,
            vx: 0.0,
            vy: 0.0,
            radius_m: 0.3,
            ttl_ms: 1_000,
        };
        people.report(1, &[p, p], true, now);
        people.report(
            2,
            &[PersonReport {
                radius_m: Real::NAN,
                ..p
            }],
            false,
            now,
        );
        assert_eq!(people.all(now, 1.0).len(), 2, "malformed report dropped");
        people.report(1, &[p], true, now);
        assert_eq!(people.all(now, 1.0).len(), 1);
        let later = now + std::time::Duration::from_millis(1_001);
        assert!(people.all(later, 1.0).is_empty());
        people.prune(later);
        assert!(people.by_source.read().unwrap().is_empty());
    }

    /// Issue 13: no two bay spots are so close that two trolleys parked on them would come
    /// closer than the trolley margin, with the demo's trolleys and with fat ones that keep a
    /// wide margin; and every spot is clear of the shelves and walls.
    #[test]
    fn issue_13_parked_trolleys_never_overlap() {
        let fat = FleetConfig {
            trolley: super::super::config::TrolleyOverride {
                radius_m: Some(0.35),
                trolley_margin_m: Some(0.5),
                ..Default::default()
            },
            ..FleetConfig::default()
        };
        for cfg in [FleetConfig::default(), fat] {
            let m = MapState::prepare(demo_store(), 1, &cfg).unwrap();
            let p = m.map.trolley;
            assert!(m.bay.len() >= 20, "{} spots", m.bay.len());
            for (i, a) in m.bay.iter().enumerate() {
                assert!(
                    m.world.clearance_exact(*a) >= 0.0,
                    "spot {i} {a:?} in a fixture"
                );
                for b in &m.bay[i + 1..] {
                    let gap = (a - b).norm() - 2.0 * p.radius_m;
                    assert!(
                        gap >= p.trolley_margin_m - 1e-3,
                        "spots {a:?} {b:?}: {gap} m between two parked trolleys"
                    );
                }
            }
            assert!(bay_spacing_m(&p) >= 2.0 * p.radius_m + p.trolley_margin_m);
        }
    }

    #[test]
    fn issue_11_the_settings_override_the_maps_profile_field_by_field() {
        let map = demo_store();
        let cfg = FleetConfig {
            trolley: super::super::config::TrolleyOverride {
                radius_m: Some(0.3),
                max_speed_mps: Some(0.6),
                shelf_margin_m: Some(0.05),
                pose_latency_ms: Some(400),
                ..Default::default()
            },
            ..FleetConfig::default()
        };
        let m = MapState::prepare(map.clone(), 1, &cfg).unwrap();
        assert_eq!(m.map.trolley.radius_m, 0.3);
        assert_eq!(m.map.trolley.max_speed_mps, 0.6);
        assert_eq!(m.map.trolley.brake_mps2, map.trolley.brake_mps2);
        assert_eq!(m.map.trolley.person_margin_m, map.trolley.person_margin_m);
        // What the planners get: the motion profile and the floor of the overridden trolley.
        assert_eq!(m.profile, MotionProfile::of_trolleys(&m.map.trolley));
        assert_eq!(m.profile.max_speed_mps, 0.6);
        assert_eq!(m.profile.static_margin_m, 0.05);
        assert!((m.profile.reaction_s - 0.4).abs() < 1e-6);
        assert_eq!(m.world.radius_m(), 0.3);
        assert_eq!(m.through.radius_m(), 0.3);
        // Without settings, the map's own profile.
        let m = MapState::prepare(map.clone(), 1, &FleetConfig::default()).unwrap();
        assert_eq!(m.map.trolley, map.trolley);
        assert_eq!(m.world.radius_m(), map.trolley.radius_m);
    }

    /// The field and reason of a profile `prepare` refuses.
    fn refusal(map: StoreMap) -> (&'static str, String) {
        match MapState::prepare(map, 1, &FleetConfig::default()) {
            Err(FleetError::Map(MapError::Profile { field, reason })) => (field, reason),
            other => panic!("{:?}", other.map(|m| m.map.trolley)),
        }
    }

    #[test]
    fn issue_11_a_shelf_margin_the_floor_has_no_room_for_is_refused_naming_it() {
        // Till stops stand 0.70 m from their counters: a trolley keeping 0.25 + 0.70 + 2·0.02
        // from them comes within 0.29 m of its stop, inside the stop tolerance of 0.3 m.
        let mut map = demo_store();
        map.trolley.shelf_margin_m = 0.70;
        MapState::prepare(map.clone(), 1, &FleetConfig::default()).unwrap();
        map.trolley.shelf_margin_m = 0.75;
        let (field, reason) = refusal(map.clone());
        assert_eq!(field, "trolley.shelf_margin_m");
        assert!(reason.contains("Till 1's stop is 0.70 m"), "{reason}");
        // The pose's uncertainty counts too: 0.25 + 0.70 + 2·0.05 > 0.70 + 0.3.
        map.trolley.shelf_margin_m = 0.70;
        map.trolley.pose_sigma_m = 0.05;
        assert_eq!(refusal(map.clone()).0, "trolley.shelf_margin_m");
        // With a wider tolerance at the stop, the aisle of 2.5 m between the shelves and the
        // mouths of lanes 1 and 3 is what a margin of 1.0 m (2.58 m wide) cannot pass.
        let mut map = demo_store();
        map.trolley.shelf_margin_m = 1.0;
        let cfg = FleetConfig {
            stop_tolerance_m: 2.0,
            slot_tolerance_m: 2.0,
            ..FleetConfig::default()
        };
        match MapState::prepare(map, 1, &cfg) {
            Err(FleetError::Map(MapError::Profile { field, reason })) => {
                assert_eq!(field, "trolley.shelf_margin_m");
                assert!(reason.contains("2.58 m wide"), "{reason}");
                assert!(
                    reason.contains("none leads from the trolley bay"),
                    "{reason}"
                );
            }
            other => panic!("{:?}", other.map(|m| m.map.trolley)),
        }
    }

    #[test]
    fn issue_11_a_trolley_margin_wider_than_a_queue_leaves_is_refused_naming_it() {
        // Demo slots are 1.5 m apart: 2·0.25 + 0.90 + 2·2·0.02 = 1.48 fits.
        let mut map = demo_store();
        map.trolley.trolley_margin_m = 0.90;
        MapState::prepare(map.clone(), 1, &FleetConfig::default()).unwrap();
        map.trolley.trolley_margin_m = 1.0;
        let (field, reason) = refusal(map);
        assert_eq!(field, "trolley.trolley_margin_m");
        assert!(
            reason.contains("queue slot 2 of Till 1") && reason.contains("1.50 m from slot 1"),
            "{reason}"
        );
    }
}
