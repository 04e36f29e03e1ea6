//! A trolley's running bill: read it, scan, void, check out.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use serde::Deserialize;

use super::auth::{TrolleyAccess, TrolleyReaders, TrolleyScanners};
use super::extract::AppJson;
use crate::error::ApiError;
use crate::runtime::bills::{BillAnswer, ScanAnswer};
use crate::runtime::shop::{self, CheckoutAnswer};
use crate::state::AppState;

/// `/api/v1/trolleys/{n}/bill…` and `/api/v1/trolleys/{n}/checkout`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/trolleys/{n}/bill", get(read))
        .route("/api/v1/trolleys/{n}/bill/scans", post(scan))
        .route("/api/v1/trolleys/{n}/bill/voids", post(void))
        .route("/api/v1/trolleys/{n}/checkout", post(checkout))
}

async fn read(
    State(st): State<AppState>,
    access: TrolleyAccess<TrolleyReaders>,
) -> Result<Json<BillAnswer>, ApiError> {
    st.bills.get(access.trolley).await.map(Json)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScanRequest {
    scan_id: String,
    code: String,
    #[serde(default)]
    quantity: Option<u32>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VoidRequest {
    scan_id: String,
    code: String,
}

async fn scan(
    State(st): State<AppState>,
    access: TrolleyAccess<TrolleyScanners>,
    AppJson(body): AppJson<ScanRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let answer = shop::scan(&st, access.trolley, body.scan_id, &body.code, body.quantity).await?;
    Ok((StatusCode::CREATED, Json(answer)))
}

async fn void(
    State(st): State<AppState>,
    access: TrolleyAccess<TrolleyScanners>,
    AppJson(body): AppJson<VoidRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let answer = shop::void(&st, access.trolley, body.scan_id, &body.code).await?;
    Ok((StatusCode::CREATED, Json(answer)))
}

/// Freezes the bill (durably), then queues the trolley at the best till and starts its drive;
/// a retried press answers the trolley's current till (see `runtime::shop`).
async fn checkout(
    State(st): State<AppState>,
    access: TrolleyAccess<TrolleyReaders>,
) -> Result<Json<CheckoutAnswer>, ApiError> {
    shop::checkout(&st, access.trolley).await.map(Json)
}
