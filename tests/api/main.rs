//! The integration suite: the real server on port 0, on SQLite and (with `TEST_DATABASE_URL`)
//! on PostgreSQL, one fresh database per test. Every response a test reads through
//! [`support::TestApp::call`] is checked against its schema in `api.yaml`.

#[path = "../support/mod.rs"]
mod support;

mod bills;
mod cancel_return;
mod cashier;
mod checks;
mod codes;
mod contract;
mod dashboard;
mod device;
mod devices;
mod health;
mod live;
mod map;
mod products;
mod receipts;
mod refunds;
mod reports;
mod security;
mod sessions;
mod simulations;
mod slow_clients;
mod socket;
mod trips;
mod ws;
