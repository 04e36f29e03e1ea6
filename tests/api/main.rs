//! The integration suite: the real server on port 0, on SQLite and (with `TEST_DATABASE_URL`)
//! on PostgreSQL, one fresh database per test. Every response a test reads through
//! [`helpers::TestApp::call`] is checked against its schema in `api.yaml`.

mod helpers;

mod bills;
mod cashier;
mod codes;
mod contract;
mod dashboard;
mod devices;
mod health;
mod live;
mod map;
mod products;
mod security;
mod sessions;
mod simulations;
mod slow_clients;
mod socket;
mod ws;
