//! Every planner parameter, in one struct, with units in the names and the defaults chosen by
//! the experiments recorded in docs/planner.md.
//!
//! Forces are per unit mass, in the field's own unit `[F]` (think m/s²): only their direction and
//! their ratio matter, because the trolley moves a fixed step along the force.

use serde::{Deserialize, Serialize};

use super::motion::MotionProfile;
use super::scenario::ObstacleKind;
use crate::geometry::Real;

/// The planner's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlannerConfig {
    /// `a_g`: the largest attraction (improved field) [F].
    pub attract_max: Real,
    /// `b_g`: width constant of the Gaussian attraction [1/m²].
    pub attract_width_per_m2: Real,
    /// `k_rep` of static obstacles (improved field) [F·m^(3−n)].
    pub k_rep: Real,
    /// `d₀` of static obstacles: repulsion acts while the trolley's disc is this close [m].
    pub influence_m: Real,
    /// `n`: exponent of the GNRON distance correction `d_gⁿ` [–].
    pub gnron_exponent: Real,
    /// `d_g` is capped here before it enters `d_gⁿ`, so a far goal does not blow up the
    /// repulsion (beyond the report, which plans 10 m floors) [m].
    pub gnron_distance_cap_m: Real,
    /// `k_rep` of moving obstacles [F·m^(3−n)].
    pub k_rep_moving: Real,
    /// `d₀` of moving obstacles (the report: "detects an obstacle … before 2 metres") [m].
    pub moving_influence_m: Real,
    /// `k_v`: gain of the relative-velocity term `F(V) = k_v·v_ao/d` [F·s].
    pub k_velocity: Real,
    /// Gain of the sideways part of `F(V)`, which makes the trolley pass a moving obstacle on
    /// the side it is not heading to (on the right when head-on) (beyond the report) [F·s].
    pub k_pass_side: Real,
    /// Classic (Khatib) attraction gain: `F_att = k·(goal − q)` [F/m].
    pub classic_k_att_per_m: Real,
    /// Classic (Khatib) repulsion gain: `F_rep = k·(1/d − 1/d₀)/d²` [F·m³].
    pub classic_k_rep: Real,
    /// No step ends within this distance of a goal's tolerance circle (it is nudged out), so a
    /// checker reading the path as decimal text agrees on when the goal was reached [m].
    pub goal_band_m: Real,
    /// Steps are at most this fraction of `max_speed × dt`, a hair under the limit [–].
    pub step_fraction: Real,
    /// No step may end (or pass its middle) closer than this to a static obstacle or wall [m].
    pub static_margin_m: Real,
    /// No step may end (or pass its middle) closer than this to a moving obstacle at its
    /// predicted position [m].
    pub moving_margin_m: Real,
    /// A step may not end where a moving obstacle, going on at its velocity, would touch the
    /// trolley within this time if the trolley stopped there: get out of the way early [s].
    pub moving_horizon_s: Real,
    /// Within this clearance of a person the speed is limited [m].
    pub near_person_m: Real,
    /// The speed limit near people [m/s].
    pub near_person_speed_mps: Real,
    /// A physical trolley takes a corner of its route no faster than keeps it within this of
    /// the corner's two legs (`MotionProfile::corner_speed_mps`) [m].
    pub corner_deviation_m: Real,
    /// The safety layer tries headings this many degrees apart when the field's is unsafe [°].
    pub heading_step_deg: Real,
    /// Whether the improved planner follows the route guide's waypoints (`false`: the report's
    /// field alone, aimed straight at the goal, with RHG; for experiments) [–].
    pub use_route_guide: bool,
    /// Route-guide corner nodes sit this far beyond the trolley's radius off each corner [m].
    pub node_margin_m: Real,
    /// A route segment keeps at least this clearance beyond the trolley's radius [m].
    pub visibility_margin_m: Real,
    /// Nodes placed around each circular obstacle [–].
    pub circle_nodes: usize,
    /// Within this distance of its current waypoint the trolley looks for the next one every
    /// step (otherwise every `route_recheck_steps`) [m].
    pub waypoint_switch_m: Real,
    /// How often the route guide re-checks that its waypoint is still in sight [steps].
    pub route_recheck_steps: u32,
    /// Obstacles closer than `2·radius + this` act as one wall group [m].
    pub wall_group_gap_m: Real,
    /// The stall detector looks back this far [s].
    pub stall_window_s: Real,
    /// Stalled when the distance to the goal shrank by less than this fraction of what full
    /// speed would have made over the window (also catches oscillation) [–].
    pub stall_progress_ratio: Real,
    /// RHG angle θ (the report: 30°, from the hexagon's 120° inner angles) [°].
    pub rhg_theta_deg: Real,
    /// RHG gives up after this many steps and hands back to the field [steps].
    pub rhg_max_steps: u32,
    /// Cell size of the static spatial index [m].
    pub grid_cell_m: Real,
    /// A scenario may not ask for more steps than this (`max_time_s / dt`) [steps].
    pub max_steps: usize,
}

impl PlannerConfig {
    /// This configuration for a trolley that keeps `margin_m` from shelves and walls: the
    /// safety layer's static margin at least that, and the route guide's segments and corner
    /// nodes that much farther out (a route along which the trolley could not keep its margin
    /// would have it brake at every corner).
    pub fn keeping(&self, margin_m: Real) -> Self {
        let visibility = self.visibility_margin_m.max(margin_m + ROUTE_EXTRA_M);
        Self {
            static_margin_m: self.static_margin_m.max(margin_m),
            visibility_margin_m: visibility,
            node_margin_m: self
                .node_margin_m
                .max(visibility + (self.node_margin_m - self.visibility_margin_m)),
            ..self.clone()
        }
    }

    /// Room a trolley of `profile` keeps from shelves and walls [m]: its margin, grown by the
    /// uncertainty of its pose, or this configuration's if wider.
    pub fn static_keep_m(&self, profile: &MotionProfile) -> Real {
        self.static_margin_m
            .max(profile.static_margin_m + profile.uncertainty_m())
    }

    /// Room a trolley of `profile` keeps from a moving obstacle of `kind` [m]: its margin,
    /// grown by the uncertainty of its pose, and for another trolley by that of its pose too
    /// (the store's trolleys share one profile; a device-driven neighbour is where its noisy
    /// pose says); or this configuration's if wider.
    pub fn moving_keep_m(&self, profile: &MotionProfile, kind: ObstacleKind) -> Real {
        let u = profile.uncertainty_m();
        let own = match kind {
            ObstacleKind::Person => profile.person_margin_m + u,
            ObstacleKind::Trolley => profile.trolley_margin_m + 2.0 * u,
        };
        self.moving_margin_m.max(own)
    }
}

/// A route keeps this much more than the trolley's margin, so that following it with a little
/// slack of the field never breaks the margin [m].
const ROUTE_EXTRA_M: Real = 0.02;

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            attract_max: 1.0,
            attract_width_per_m2: 0.5,
            k_rep: 1e-4,
            influence_m: 0.8,
            gnron_exponent: 2.0,
            gnron_distance_cap_m: 3.0,
            k_rep_moving: 2e-3,
            moving_influence_m: 2.0,
            k_velocity: 0.4,
            k_pass_side: 0.6,
            classic_k_att_per_m: 0.2,
            classic_k_rep: 0.05,
            goal_band_m: 1e-4,
            step_fraction: 0.999,
            static_margin_m: 0.03,
            moving_margin_m: 0.08,
            moving_horizon_s: 1.0,
            near_person_m: 0.5,
            near_person_speed_mps: 0.9,
            corner_deviation_m: 0.15,
            heading_step_deg: 15.0,
            use_route_guide: true,
            node_margin_m: 0.12,
            visibility_margin_m: 0.06,
            circle_nodes: 8,
            waypoint_switch_m: 1.0,
            route_recheck_steps: 4,
            wall_group_gap_m: 0.1,
            stall_window_s: 2.0,
            stall_progress_ratio: 0.15,
            rhg_theta_deg: 30.0,
            rhg_max_steps: 40,
            grid_cell_m: 1.0,
            max_steps: 1_000_000,
        }
    }
}
