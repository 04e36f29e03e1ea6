//! tillway: the backend of a supermarket whose trolleys drive themselves to the till.
//!
//! Module map (the whole picture is in `docs/ARCHITECTURE.md`):
//!
//! * [`domain`], [`geometry`], [`planner`] — the pure core: plain data and functions, no IO,
//!   no tokio, no sqlx, no axum. This is where the hard thinking lives and the most tests are.
//! * [`db`] — sqlx only: the [`db::Db`] handle and one file per table group.
//! * [`runtime`] — tokio only: long-lived tasks (group commit, planning tasks, event hub).
//! * [`http`] — axum only: routers, extractors, auth, WebSocket handlers, static files, and
//!   the one HTTP error ([`http::error::ApiError`], problem+json) with the mapping of every
//!   runtime service's error to it.
//! * [`config`], [`telemetry`], [`state`], [`app`] — the edges that tie it together.
//! * [`simulate`] — the offline scenario runner behind `tillway simulate`; [`svg`] draws.
//! * [`device`] — a physical trolley simulator that drives a trolley over its WebSocket like a
//!   real one (limits, latency, noise, drops, disconnects) and reports its true positions.

pub mod app;
pub mod config;
pub mod db;
pub mod device;
pub mod domain;
pub mod geometry;
pub mod http;
pub mod planner;
pub mod runtime;
pub mod simulate;
pub mod state;
pub mod svg;
pub mod telemetry;
