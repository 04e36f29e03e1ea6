//! `GET /api/v1/codes/{code}`: what a scanner read, resolved against the catalogue.
//!
//! The hottest read of the store: one token lookup and one product lookup, both in memory.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::routing::get;

use super::auth::Auth;
use super::extract::AppPath;
use crate::http::error::ApiError;
use crate::runtime::catalogue::{Catalogue, Resolved};
use crate::state::AppState;

/// `/api/v1/codes/{code}`.
pub fn router() -> Router<AppState> {
    Router::new().route("/api/v1/codes/{code}", get(resolve))
}

async fn resolve(
    State(catalogue): State<Catalogue>,
    _auth: Auth,
    AppPath(code): AppPath<String>,
) -> Result<Json<Resolved>, ApiError> {
    Ok(Json(catalogue.resolve(&code)?))
}
