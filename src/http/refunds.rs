//! Refunds of paid bills: `POST /api/v1/bills/{id}/refunds` (give money back on lines),
//! `GET /api/v1/bills/{id}/refunds` (a bill's refunds) and `GET
//! /api/v1/refunds/{refund_id}/receipt` (a refund's receipt, negotiated like a sale's).
//!
//! Staff only (cashier, admin), as payments. A new refund is 201, a retry of its `refund_id`
//! 200 with the stored refund; the rules and the statuses are `runtime::refunds`'.

use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use axum::routing::{get, post};
use serde::Deserialize;

use super::auth::Allowed;
use super::extract::{AppJson, AppPath};
use super::live::Staff;
use super::receipts::{respond, wanted};
use crate::config::Config;
use crate::db::Db;
use crate::domain::bill::Method;
use crate::domain::refund::{LineRequest, RefundRequest};
use crate::http::error::ApiError;
use crate::runtime::live::Live;
use crate::runtime::refunds::{self, NewRefund, RefundAnswer};
use crate::runtime::sessions::Sessions;
use crate::state::AppState;

/// `/api/v1/bills/{id}/refunds` and `/api/v1/refunds/{refund_id}/receipt`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/bills/{id}/refunds", post(create).get(list))
        .route("/api/v1/refunds/{refund_id}/receipt", get(receipt))
}

/// `POST /api/v1/bills/{id}/refunds`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RefundBody {
    refund_id: String,
    lines: Vec<LineRequest>,
    reason: String,
    method: Method,
    #[serde(default)]
    till: Option<u32>,
}

async fn create(
    State(db): State<Db>,
    State(live): State<Live>,
    State(sessions): State<Sessions>,
    staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
    AppJson(body): AppJson<RefundBody>,
) -> Result<(StatusCode, Json<RefundAnswer>), ApiError> {
    let actor = super::actor::actor_of(&staff.0, &sessions);
    let new = NewRefund {
        refund_id: body.refund_id,
        request: RefundRequest {
            lines: body.lines,
            reason: body.reason,
            method: body.method,
        },
        till: body.till,
    };
    let (answer, created) = refunds::refund(&db, &live, id, new, actor).await?;
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((status, Json(answer)))
}

async fn list(
    State(db): State<Db>,
    _staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
) -> Result<Json<Vec<RefundAnswer>>, ApiError> {
    Ok(Json(refunds::of_bill(&db, id).await?))
}

async fn receipt(
    State(db): State<Db>,
    State(config): State<Arc<Config>>,
    _staff: Allowed<Staff>,
    AppPath(refund_id): AppPath<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = wanted(&headers)?;
    let store = &config.store;
    let receipt = refunds::receipt(&db, store, &refund_id).await?;
    respond(
        format,
        || receipt.text(&store.info),
        |nonce| receipt.html(&store.info, nonce),
    )
}
