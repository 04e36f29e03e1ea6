//! Long-lived state and tasks of the running server: the bill writer (group commit), the
//! catalogue and token caches, the store map, the fleet of trolleys with their planning tasks
//! and trip controller, the simulated shoppers, the demo seeding.
//!
//! tokio only (no axum): the HTTP layer calls in here; nothing here knows about requests.

pub mod alerts;
pub mod audit;
pub mod bills;
pub mod catalogue;
pub mod devices;
pub mod events;
pub mod fleet;
pub mod guards;
pub mod limits;
pub mod live;
pub mod map;
pub mod receipts;
pub mod refunds;
pub mod reports;
pub mod seed;
pub mod sessions;
pub mod shop;
pub mod simulations;
pub mod trips;
