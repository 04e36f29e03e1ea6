//! The scenario file format (`tests/scenarios/FORMAT.md`, version 2) and the Result a run reports.
//!
//! Plain serde data: parsing and field names only. Validation (simple polygons, a start in free
//! space, …) lives with the planner, which knows what it needs.

use serde::{Deserialize, Serialize};

use super::motion::MotionProfile;
use crate::geometry::Real;

/// The plain shapes of a file belong to geometry; the format uses them as they are.
pub use crate::geometry::shape::{Shape, XY};

/// One planner scenario: a floor, one trolley, its goals, and what is in its way.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Identifier, `[a-z0-9.-]+`.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// `[[xmin, ymin], [xmax, ymax]]`: the walls of the floor [m].
    pub bounds: [XY; 2],
    /// Simulation time step [s], > 0.
    pub dt: Real,
    /// Give up after this much simulated time [s], > 0.
    pub max_time_s: Real,
    /// The trolley: start, footprint radius, speed limit.
    pub trolley: TrolleySpec,
    /// Visited in order; solved when the last is reached.
    pub goals: Vec<Goal>,
    /// Shelves, gondolas, bins, walls.
    #[serde(default)]
    pub static_obstacles: Vec<Shape>,
    /// People and other trolleys.
    #[serde(default)]
    pub dynamic_obstacles: Vec<MovingShape>,
}

/// The trolley of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrolleySpec {
    /// Position at t = 0 [m].
    pub start: XY,
    /// Radius of the disc footprint [m], > 0.
    pub radius: Real,
    /// Speed limit [m/s], > 0: never more than `max_speed * dt` in one step.
    pub max_speed: Real,
    /// Version 2: the acceleration limit [m/s²], > 0: with `v_k = (p_k − p_{k−1})/dt` and
    /// `v_0 = 0`, every step keeps `|v_k − v_{k−1}| ≤ max_accel·dt`. Absent: no limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_accel: Option<Real>,
    /// Version 2: the margin to keep from every obstacle and wall [m], ≥ 0. Absent: 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance: Option<Real>,
}

impl TrolleySpec {
    /// The body the scenario asks for: the ideal point mass of version 1, or the limits and
    /// margin of version 2 (one limit for speeding up and braking, no latency, no noise).
    pub fn profile(&self) -> MotionProfile {
        let accel = self.max_accel.unwrap_or(Real::INFINITY);
        let margin = self.clearance.unwrap_or(0.0);
        MotionProfile {
            accel_mps2: accel,
            brake_mps2: accel,
            static_margin_m: margin,
            trolley_margin_m: margin,
            person_margin_m: margin,
            ..MotionProfile::ideal(self.max_speed)
        }
    }
}

/// A point to reach.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// The point [m].
    pub at: XY,
    /// Reached when the trolley's centre is this close [m], > 0.
    pub tolerance: Real,
    /// Do not start this leg while a `trolley` obstacle is inside this zone (the 2 m till rule).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_while_occupied: Option<HoldZone>,
}

/// A disc that must be free of other trolleys before a leg starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HoldZone {
    /// Centre [m].
    pub center: XY,
    /// Radius [m].
    pub radius: Real,
}

/// What a moving obstacle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObstacleKind {
    /// A walking customer.
    Person,
    /// Another trolley.
    Trolley,
}

/// A shape moving at constant velocity between `start_after_s` and `stop_after_s`.
///
/// At time t it is its initial shape translated by
/// `velocity * clamp(t - start_after_s, 0, stop_after_s - start_after_s)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MovingShape {
    /// The shape at t = 0.
    #[serde(flatten)]
    pub shape: Shape,
    /// Constant velocity while moving [m/s].
    #[serde(default)]
    pub velocity: XY,
    /// It stands still before this time [s].
    #[serde(default)]
    pub start_after_s: Real,
    /// It stands still after this time [s]; `None` is never.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_after_s: Option<Real>,
    /// Person or trolley.
    pub kind: ObstacleKind,
}

/// What a planner run reports (FORMAT.md, "Result").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanResult {
    /// The scenario's name.
    pub scenario: String,
    /// Whether every goal was reached, in order.
    pub reached: bool,
    /// When the last goal was reached [s]; `None` when it was not.
    pub time_s: Option<Real>,
    /// `[t, x, y]` rows, one per step, the first at t = 0 on the start.
    pub path: Vec<[Real; 3]>,
    /// Sum of the step lengths [m].
    pub path_length_m: Real,
    /// Smallest distance between the trolley's disc and any obstacle or the bounds over the
    /// whole path [m]; negative where they overlap.
    pub min_clearance_m: Real,
    /// How many times the local-minimum escape was entered.
    pub local_minimum_escapes: u32,
    /// Wall-clock compute time of the plan [ms] (measured, so it differs run to run).
    pub compute_ms: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_public_scenario() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/scenarios");
        let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{dir}: {e}"));
        let mut n = 0;
        for e in entries {
            let path = e.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if !name.ends_with(".json") || name == "expected.json" {
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let sc: Scenario =
                serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(format!("{}.json", sc.name), name);
            n += 1;
        }
        assert!(n >= 10, "expected the public scenarios, found {n}");
    }

    #[test]
    fn moving_shape_flattens_its_shape() {
        let m: MovingShape = serde_json::from_str(
            r#"{"circle":{"center":[1,2],"radius":0.3},"kind":"person","velocity":[0,0.8]}"#,
        )
        .unwrap();
        assert_eq!(
            m.shape,
            Shape::Circle {
                center: [1.0, 2.0],
                radius: 0.3
            }
        );
        assert_eq!(m.kind, ObstacleKind::Person);
        assert_eq!(m.stop_after_s, None);
    }
}
