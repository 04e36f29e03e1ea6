//! Admin routes for the store's fixtures: trolleys and devices (tokens: issue, revoke, rotate).

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{delete, post};
use serde::Deserialize;
use serde_json::{Value, json};

use super::auth::{AdminRole, Allowed};
use super::extract::{AppJson, AppPath};
use crate::db::Db;
use crate::http::error::ApiError;
use crate::runtime::devices::{Devices, NewDevice, Role};
use crate::runtime::live::Live;
use crate::state::AppState;

/// `POST /api/v1/trolleys`, `POST /api/v1/devices`, `DELETE /api/v1/devices/{id}`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/trolleys", post(create_trolley))
        .route("/api/v1/devices", post(create_device))
        .route("/api/v1/devices/{id}", delete(revoke_device))
        .route("/api/v1/devices/{id}/rotate", post(rotate_device))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NewTrolley {
    number: i64,
}

async fn create_trolley(
    State(devices): State<Devices>,
    State(db): State<Db>,
    State(live): State<Live>,
    _admin: Allowed<AdminRole>,
    AppJson(body): AppJson<NewTrolley>,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    devices.add_trolley(&db, body.number).await?;
    live.add_trolley(body.number).await?;
    Ok((StatusCode::CREATED, Json(json!({"number": body.number}))))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DeviceRequest {
    role: Role,
    #[serde(default)]
    trolley: Option<i64>,
}

async fn create_device(
    State(devices): State<Devices>,
    State(db): State<Db>,
    _admin: Allowed<AdminRole>,
    AppJson(body): AppJson<DeviceRequest>,
) -> Result<(StatusCode, Json<NewDevice>), ApiError> {
    let made = devices.create(&db, body.role, body.trolley).await?;
    Ok((StatusCode::CREATED, Json(made)))
}

async fn revoke_device(
    State(devices): State<Devices>,
    State(db): State<Db>,
    _admin: Allowed<AdminRole>,
    AppPath(id): AppPath<i64>,
) -> Result<StatusCode, ApiError> {
    devices.revoke(&db, id).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn rotate_device(
    State(devices): State<Devices>,
    State(db): State<Db>,
    _admin: Allowed<AdminRole>,
    AppPath(id): AppPath<i64>,
) -> Result<Json<NewDevice>, ApiError> {
    Ok(Json(devices.rotate(&db, id).await?))
}
