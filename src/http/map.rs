//! The store map: `GET /api/v1/map` (any device; with the trolley profile in effect),
//! `PUT /api/v1/map` (admin: validated, checked against the fleet's settings, stored as a new
//! version), `GET /api/v1/map.svg` (the floor drawn, for the dashboard).

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Serialize;

use super::auth::{AdminRole, Allowed, Auth};
use super::extract::AppJson;
use super::simulations::SVG;
use crate::db::Db;
use crate::geometry::store_map::{StoreMap, TrolleyProfile};
use crate::http::error::ApiError;
use crate::runtime::map::{CurrentMap, StoreMapHandle};
use crate::state::AppState;

/// `/api/v1/map`, `/api/v1/map.svg`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/map", get(read).put(replace))
        .route("/api/v1/map.svg", get(figure))
}

/// A map version as the API shows it.
#[derive(Debug, Serialize)]
struct MapBody<'a> {
    version: i64,
    created_ms: i64,
    map: &'a StoreMap,
    /// Who stored this version (`null`: from before actors were recorded).
    actor: Option<&'a crate::domain::actor::Actor>,
    /// The profile the fleet plans with: `map.trolley` with the settings' overrides.
    trolley_in_effect: &'a TrolleyProfile,
}

fn body(c: &CurrentMap) -> Response {
    Json(MapBody {
        version: c.stored.version,
        created_ms: c.stored.created_ms,
        map: &c.stored.map,
        actor: c.stored.actor.as_ref(),
        trolley_in_effect: &c.profile,
    })
    .into_response()
}

fn current(map: &StoreMapHandle) -> Result<std::sync::Arc<CurrentMap>, ApiError> {
    map.current()
        .ok_or_else(|| ApiError::not_found("store map", "current"))
}

async fn read(State(map): State<StoreMapHandle>, _auth: Auth) -> Result<Response, ApiError> {
    let c = current(&map)?;
    Ok(body(&c))
}

async fn replace(
    State(handle): State<StoreMapHandle>,
    State(db): State<Db>,
    State(sessions): State<crate::runtime::sessions::Sessions>,
    admin: Allowed<AdminRole>,
    AppJson(map): AppJson<StoreMap>,
) -> Result<Response, ApiError> {
    let actor = super::actor::actor_of(&admin.0, &sessions);
    let c = handle.replace(&db, map, &actor).await?;
    Ok(body(&c))
}

async fn figure(State(map): State<StoreMapHandle>, _auth: Auth) -> Result<Response, ApiError> {
    let c = current(&map)?;
    let m = &c.stored.map;
    let shapes: Vec<_> = m.fixtures.iter().map(|f| f.shape.clone()).collect();
    let labels: Vec<_> = m
        .tills
        .iter()
        .map(|t| (t.name.clone(), t.stop))
        .chain(m.places.iter().map(|p| (p.id.clone(), p.center)))
        .collect();
    let svg = crate::svg::floor_svg(m.bounds, &shapes, &labels);
    Ok(([(CONTENT_TYPE, SVG)], svg).into_response())
}
