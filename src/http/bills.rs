//! A trolley's running bill: read it, scan, void, check out.

use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};

use super::auth::{TrolleyAccess, TrolleyReaders, TrolleyScanners};
use super::extract::AppJson;
use crate::domain::bill::ScanId;
use crate::domain::gtin::{Resolution, resolve};
use crate::domain::product::Product;
use crate::error::ApiError;
use crate::runtime::bills::{BillAnswer, ScanAnswer};
use crate::runtime::catalogue::{MAX_CODE_CHARS, code_error};
use crate::runtime::live::fleet_error;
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

fn scan_id(s: String) -> Result<ScanId, ApiError> {
    ScanId::new(s).map_err(|e| ApiError::Invalid(e.to_string()))
}

fn read_code(st: &AppState, code: &str) -> Result<Resolution, ApiError> {
    if code.chars().count() > MAX_CODE_CHARS {
        return Err(ApiError::Invalid(format!(
            "code too long: at most {MAX_CODE_CHARS} characters"
        )));
    }
    resolve(code, st.catalogue.layouts()).map_err(code_error)
}

fn find(st: &AppState, code: &str) -> Result<(Resolution, Arc<Product>), ApiError> {
    let r = read_code(st, code)?;
    let gtin = r.item.gtin();
    let p = st
        .catalogue
        .get(&gtin)
        .ok_or_else(|| ApiError::not_found("product", gtin))?;
    Ok((r, p))
}

async fn scan(
    State(st): State<AppState>,
    access: TrolleyAccess<TrolleyScanners>,
    AppJson(body): AppJson<ScanRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let n = access.trolley;
    let id = scan_id(body.scan_id)?;
    let item = find(&st, &body.code);
    let answer = st.bills.scan(n, id, item, body.quantity).await;
    if let Err(ApiError::NotFound { .. }) = &answer {
        // An unknown code: the till audit counts these (see runtime::audit).
        st.audits.unknown_scan(n);
    }
    Ok((StatusCode::CREATED, Json(answer?)))
}

async fn void(
    State(st): State<AppState>,
    access: TrolleyAccess<TrolleyScanners>,
    AppJson(body): AppJson<VoidRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let n = access.trolley;
    let id = scan_id(body.scan_id)?;
    let item = read_code(&st, &body.code);
    let answer = st.bills.void(n, id, item).await?;
    Ok((StatusCode::CREATED, Json(answer)))
}

/// The checkout answer: the frozen bill and where the trolley is sent.
#[derive(Debug, Serialize)]
struct CheckoutAnswer {
    #[serde(flatten)]
    bill: BillAnswer,
    trip: TripAnswer,
}

#[derive(Debug, Serialize)]
struct TripAnswer {
    till: u32,
    queue_position: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    estimated_wait_ms: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    estimated_finish_ms: Option<u64>,
}

/// Freezes the bill (durably), then queues the trolley at the best till and starts its drive.
/// A second press answers the trolley's current till and place.
async fn checkout(
    State(st): State<AppState>,
    access: TrolleyAccess<TrolleyReaders>,
) -> Result<Json<CheckoutAnswer>, ApiError> {
    let fleet = st.live.fleet()?;
    let n = access.trolley;
    let number = u32::try_from(n).map_err(|_| ApiError::not_found("trolley", n))?;
    let bill = st.bills.checkout(n).await?;
    let lines = u32::try_from(bill.view.lines.len()).unwrap_or(u32::MAX);
    let trip = match fleet.checkout(number, lines).await {
        Ok(a) => TripAnswer {
            till: a.till,
            queue_position: a.queue_position,
            estimated_wait_ms: Some(a.estimated_wait_ms),
            estimated_finish_ms: Some(a.estimated_finish_ms),
        },
        Err(refused) => {
            let view = fleet.trolley(number).await.map_err(fleet_error)?;
            match (view.phase.till, view.phase.queue_position) {
                (Some(till), Some(queue_position)) => TripAnswer {
                    till,
                    queue_position,
                    estimated_wait_ms: None,
                    estimated_finish_ms: None,
                },
                _ => return Err(fleet_error(refused)),
            }
        }
    };
    Ok(Json(CheckoutAnswer { bill, trip }))
}
