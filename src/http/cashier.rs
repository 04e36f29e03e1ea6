//! What only the cashier dashboard needs: a trolley's till audit, its bill's scan log, a cashier
//! void with a reason — and the display board's page at `/display`.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use serde::Deserialize;
use tower_http::services::ServeFile;

use super::auth::{Planners, TrolleyAccess};
use super::extract::AppJson;
use crate::domain::bill::{BillEvent, ScanId};
use crate::error::ApiError;
use crate::runtime::audit::{AuditAnswer, BillLog};
use crate::runtime::bills::ScanAnswer;
use crate::state::AppState;

/// `/api/v1/trolleys/{n}/audit`, `/api/v1/trolleys/{n}/bill/log`,
/// `/api/v1/trolleys/{n}/bill/cashier-voids`, and the page `/display`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/trolleys/{n}/audit", get(audit))
        .route("/api/v1/trolleys/{n}/bill/log", get(log))
        .route(
            "/api/v1/trolleys/{n}/bill/cashier-voids",
            post(cashier_void),
        )
        .route_service(
            "/display",
            ServeFile::new(super::static_dir().join("display.html")),
        )
}

/// Staff at the till: the cashier and the admin (the same set as [`Planners`]).
type Cashiers = Planners;

async fn audit(
    State(st): State<AppState>,
    access: TrolleyAccess<Cashiers>,
) -> Result<Json<AuditAnswer>, ApiError> {
    st.audits
        .audit(&st.db, &st.bills, access.trolley)
        .await
        .map(Json)
}

async fn log(
    State(st): State<AppState>,
    access: TrolleyAccess<Cashiers>,
) -> Result<Json<BillLog>, ApiError> {
    st.audits.log(&st.db, access.trolley).await.map(Json)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CashierVoidRequest {
    scan_id: String,
    line: u32,
    reason: String,
}

/// Takes one unit (or a weighed / labelled item) off a line of a submitted or at-till bill.
/// The same `scan_id` again answers the first outcome and takes nothing more.
async fn cashier_void(
    State(st): State<AppState>,
    access: TrolleyAccess<Cashiers>,
    AppJson(body): AppJson<CashierVoidRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let scan_id = ScanId::new(body.scan_id).map_err(|e| ApiError::Invalid(e.to_string()))?;
    let event = BillEvent::CashierVoid {
        scan_id: scan_id.clone(),
        line: body.line,
        reason: body.reason,
    };
    let (outcome, _) = st.bills.event(access.trolley, event).await?;
    Ok((
        StatusCode::CREATED,
        Json(ScanAnswer::from_outcome(scan_id, outcome)),
    ))
}
