//! The fleet's settings: one plain struct with defaults, units in every name. The service reads
//! them from the environment (`config.rs`); the runtime never looks at env itself.

use crate::domain::till_queue::QueueConfig;
use crate::geometry::Real;
use crate::geometry::store_map::PartialProfile;
use crate::planner::PlannerConfig;

/// Everything the living store needs to know, with the defaults of [`FleetConfig::default`].
#[derive(Debug, Clone, PartialEq)]
pub struct FleetConfig {
    /// Planning tick of every trolley task and of the trip controller [ms] (default 100: 10 Hz).
    pub tick_ms: u64,
    /// Simulated time runs this many times faster than the wall clock (`TILLWAY_SIM_SPEED`):
    /// ticks keep their rate, each step covers `tick_ms × sim_speed` of simulated time [–].
    pub sim_speed: f64,
    /// Settings that override the map's trolley profile, field by field.
    pub trolley: TrolleyOverride,
    /// Cashier timing for the till choice (per line, per payment) and the 2 m entry rule.
    pub queue: QueueConfig,
    /// A connected device whose last pose is older than this is stopped and raised as an
    /// alert [ms, wall clock].
    pub pose_stale_ms: u64,
    /// Capacity of the dashboard event stream (`broadcast`) [events].
    pub event_capacity: usize,
    /// Capacity of each trolley's own event stream (phases, calls, stops) [events].
    pub trolley_feed_capacity: usize,
    /// Other trolleys and people farther than this from a trolley are left out of its world
    /// (the planner's influence reach is 2 m; this leaves room for prediction) [m].
    pub neighbour_range_m: Real,
    /// A queue slot counts as reached within this distance [m].
    pub slot_tolerance_m: Real,
    /// The till stop counts as reached within this distance [m].
    pub stop_tolerance_m: Real,
    /// Pickup, bay and waiting spots count as reached within this distance [m].
    pub spot_tolerance_m: Real,
    /// Distance between neighbouring pickup, bay and waiting spots [m].
    pub spot_spacing_m: Real,
    /// Opening a till moves the back of other queues over when that saves at least this [ms].
    pub rebalance_min_gain_ms: u64,
    /// A released trolley without a device is driven back to the trolley bay.
    pub return_to_bay: bool,
    /// A failed route is retried this often [ticks].
    pub reroute_every_ticks: u32,
    /// The planner's parameters.
    pub planner: PlannerConfig,
}

impl Default for FleetConfig {
    fn default() -> Self {
        Self {
            tick_ms: 100,
            sim_speed: 1.0,
            trolley: TrolleyOverride::default(),
            queue: QueueConfig::default(),
            pose_stale_ms: 2_000,
            event_capacity: 4_096,
            trolley_feed_capacity: 32,
            neighbour_range_m: 4.0,
            slot_tolerance_m: 0.25,
            stop_tolerance_m: 0.3,
            spot_tolerance_m: 0.5,
            spot_spacing_m: 1.0,
            rebalance_min_gain_ms: 30_000,
            return_to_bay: true,
            reroute_every_ticks: 10,
            planner: PlannerConfig::default(),
        }
    }
}

impl FleetConfig {
    /// Simulated seconds covered by one tick [s].
    pub fn dt_s(&self) -> Real {
        (self.tick_ms as f64 / 1_000.0 * self.sim_speed.max(1e-3)) as Real
    }

    /// The wall-clock length of a simulated duration [ms → wall ms].
    pub fn wall_ms(&self, sim_ms: u64) -> u64 {
        (sim_ms as f64 / self.sim_speed.max(1e-3)).round() as u64
    }
}

/// Settings of the simulated shoppers and cashier (the demo).
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// How many shoppers (`TILLWAY_SIM_SHOPPERS`; 0 for none). Each uses its own trolley.
    pub shoppers: usize,
    /// Whether a simulated cashier takes payment at every till.
    pub cashier: bool,
    /// Whether simulated customers take their trolley at the pickup bay.
    pub pickup: bool,
    /// Fewest and most products a shopper scans.
    pub items: (u32, u32),
    /// Aisle stops per trip (products are scanned at each) [–].
    pub stops: u32,
    /// Walking speed of a shopper [m/s]; with `walk_speed_max_mps` above it, the slowest.
    pub walk_speed_mps: Real,
    /// The fastest shopper [m/s]: each draws its own speed from `walk_speed_mps ..=
    /// walk_speed_max_mps` (seeded); at or below `walk_speed_mps`, all walk at that.
    pub walk_speed_max_mps: Real,
    /// What a shopper keeps between its footprint and a standing trolley's when it walks round
    /// one [m].
    pub comfort_m: Real,
    /// Whether shoppers walk as people do (the default): round a standing trolley, never
    /// waiting for a moving one. `false`: the old rule, stopping for any trolley about to be
    /// touched (kept while the trolleys' planners learn to keep their margin from people who
    /// walk on at them).
    pub walk_round_trolleys: bool,
    /// A shopper's footprint [m].
    pub person_radius_m: Real,
    /// How long a shopper's reported position stays valid [ms].
    pub person_ttl_ms: u64,
    /// A customer collects a ready trolley after this long [ms, simulated].
    pub pickup_delay_ms: u64,
    /// Pause between two trips of one shopper [ms, simulated].
    pub pause_ms: u64,
    /// Seed of the shoppers' random choices.
    pub seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            shoppers: 0,
            cashier: true,
            pickup: true,
            items: (3, 25),
            stops: 3,
            walk_speed_mps: 1.0,
            walk_speed_max_mps: 1.0,
            comfort_m: 0.35,
            walk_round_trolleys: true,
            person_radius_m: 0.3,
            person_ttl_ms: 1_000,
            pickup_delay_ms: 20_000,
            pause_ms: 30_000,
            seed: 7,
        }
    }
}

/// The trolley profile's fields the settings override (`None`: the map's value), applied
/// with [`PartialProfile::apply`] over the map's profile when a map version is prepared.
pub type TrolleyOverride = PartialProfile;
