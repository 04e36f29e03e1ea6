//! A trolley's running bill: read it, scan, void, check out, cancel the checkout; and collecting
//! it at the pickup bay.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use serde::Deserialize;

use super::actor::actor_of;
use super::auth::{TrolleyAccess, TrolleyReaders, TrolleyScanners};
use super::extract::AppJson;
use crate::http::error::ApiError;
use crate::runtime::bills::{BillAnswer, Bills, ScanAnswer};
use crate::runtime::sessions::Sessions;
use crate::runtime::shop::{CancelAnswer, CheckoutAnswer, CollectAnswer, Shop};
use crate::state::AppState;

/// `/api/v1/trolleys/{n}/bill…`, `/api/v1/trolleys/{n}/checkout`, `…/checkout/cancel` and
/// `…/collect`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/trolleys/{n}/bill", get(read))
        .route("/api/v1/trolleys/{n}/bill/scans", post(scan))
        .route("/api/v1/trolleys/{n}/bill/voids", post(void))
        .route("/api/v1/trolleys/{n}/checkout", post(checkout))
        .route(
            "/api/v1/trolleys/{n}/checkout/cancel",
            post(cancel_checkout),
        )
        .route("/api/v1/trolleys/{n}/collect", post(collect))
}

async fn read(
    State(bills): State<Bills>,
    access: TrolleyAccess<TrolleyReaders>,
) -> Result<Json<BillAnswer>, ApiError> {
    Ok(Json(bills.get(access.trolley).await?))
}

/// A scan's body: the scanner's, and a cashier's at the till (`http::cashier`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ScanRequest {
    pub(super) scan_id: String,
    pub(super) code: String,
    #[serde(default)]
    pub(super) quantity: Option<u32>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VoidRequest {
    scan_id: String,
    code: String,
}

async fn scan(
    State(shop): State<Shop>,
    State(sessions): State<Sessions>,
    access: TrolleyAccess<TrolleyScanners>,
    AppJson(body): AppJson<ScanRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let actor = actor_of(&access.principal, &sessions);
    let answer = shop
        .scan(
            access.trolley,
            body.scan_id,
            &body.code,
            body.quantity,
            actor,
        )
        .await?;
    Ok((StatusCode::CREATED, Json(answer)))
}

async fn void(
    State(shop): State<Shop>,
    State(sessions): State<Sessions>,
    access: TrolleyAccess<TrolleyScanners>,
    AppJson(body): AppJson<VoidRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let actor = actor_of(&access.principal, &sessions);
    let answer = shop
        .void(access.trolley, body.scan_id, &body.code, actor)
        .await?;
    Ok((StatusCode::CREATED, Json(answer)))
}

/// Freezes the bill (durably), then queues the trolley at the best till and starts its drive;
/// a retried press answers the trolley's current till (see `runtime::shop`).
async fn checkout(
    State(shop): State<Shop>,
    State(sessions): State<Sessions>,
    access: TrolleyAccess<TrolleyReaders>,
) -> Result<Json<CheckoutAnswer>, ApiError> {
    let actor = actor_of(&access.principal, &sessions);
    Ok(Json(shop.checkout(access.trolley, actor).await?))
}

/// The customer cancelled the checkout: the bill opens again and the trolley leaves its queue
/// for where checkout was pressed; a repeat answers `already_cancelled` (see `runtime::shop`).
async fn cancel_checkout(
    State(shop): State<Shop>,
    State(sessions): State<Sessions>,
    access: TrolleyAccess<TrolleyReaders>,
) -> Result<Json<CancelAnswer>, ApiError> {
    let actor = actor_of(&access.principal, &sessions);
    Ok(Json(shop.cancel_checkout(access.trolley, actor).await?))
}

/// The customer took the trolley at the pickup bay: the trip is released and the trolley drives
/// back to the trolley bay; a repeat answers where it is now (see `runtime::shop`).
async fn collect(
    State(shop): State<Shop>,
    access: TrolleyAccess<TrolleyReaders>,
) -> Result<Json<CollectAnswer>, ApiError> {
    Ok(Json(shop.collect(access.trolley).await?))
}
