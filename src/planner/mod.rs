//! The planner: the report's improved potential field, its local-minimum escape, moving
//! obstacles, the route guide and the scenario runner.
//!
//! PURE: no IO, no tokio, no sqlx, no axum.
//!
//! * [`world`]: the static floor prepared once ([`StaticWorld`]) and one tick's moving obstacles.
//! * [`route`]: the route guide (visibility graph over the map inflated by the trolley's radius).
//! * [`field`]: the improved field and the classical baseline.
//! * [`give_way`]: refuges from people walking down the trolley's way.
//! * [`motion`]: the trolley's body ([`MotionProfile`]): limits, margins, stopping distances.
//! * [`step`]: [`Planner`], one step per tick: waypoints, RHG escape, safety layer.
//! * [`run`]: whole scenarios ([`plan`]) and a field probe for drawing.
//!
//! The live store keeps one [`Planner`] per trolley and calls [`Planner::step`] each tick with a
//! [`WorldView`] of the store as it is; [`plan`] does the same for a scenario file.

pub mod config;
pub mod error;
pub mod field;
pub mod give_way;
pub mod motion;
pub mod route;
pub mod run;
pub mod scenario;
pub mod step;
pub mod world;

pub use config::PlannerConfig;
pub use error::PlanError;
pub use field::FieldKind;
pub use motion::MotionProfile;
pub use run::{FieldProbe, PreparedScenario, plan, plan_json};
pub use step::{Planner, Step, WaitReason};
pub use world::{MovingObstacle, StaticWorld, WorldView};
