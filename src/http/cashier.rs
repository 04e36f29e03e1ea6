//! What only the cashier dashboard needs: a trolley's till audit and its confirmation, its
//! bill's scan log, a cashier void with a reason, a cashier scan at the till, the people on the floor for the map — and the pages: the display board at `/display` and `static/` as the
//! fallback, both with a strict Content-Security-Policy.

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::HeaderValue;
use axum::http::StatusCode;
use axum::http::header::CONTENT_SECURITY_POLICY;
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};
use tower_http::services::{ServeDir, ServeFile};
use tower_http::set_header::SetResponseHeader;

use super::auth::{Allowed, Planners, TrolleyAccess};
use super::extract::{AppJson, AppPath};
use crate::db::Db;
use crate::geometry::Real;
use crate::http::error::ApiError;
use crate::runtime::audit::{AuditAnswer, Audits, BillLog};
use crate::runtime::bills::{Bills, ScanAnswer};
use crate::runtime::fleet::Fleet;
use crate::runtime::live::Live;
use crate::runtime::sessions::Sessions;
use crate::runtime::shop::{ConfirmAnswer, ConfirmRequest, ReturnAnswer, Shop};
use crate::state::AppState;

/// `/api/v1/trolleys/{n}/audit`, `…/audit/confirm`, `/api/v1/trolleys/{n}/bill/log`,
/// `/api/v1/bills/{id}/log`,
/// `/api/v1/trolleys/{n}/bill/cashier-voids`, `…/bill/cashier-scans`,
/// `/api/v1/trolleys/{n}/return`, `/api/v1/people`, and the page `/display`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/trolleys/{n}/audit", get(audit))
        .route("/api/v1/trolleys/{n}/audit/confirm", post(confirm))
        .route(
            "/api/v1/trolleys/{n}/bill/cashier-scans",
            post(cashier_scan),
        )
        .route("/api/v1/trolleys/{n}/bill/log", get(log))
        .route("/api/v1/bills/{id}/log", get(bill_log))
        .route(
            "/api/v1/trolleys/{n}/bill/cashier-voids",
            post(cashier_void),
        )
        .route("/api/v1/trolleys/{n}/return", post(return_trolley))
        .route("/api/v1/people", get(people))
        .route_service(
            "/display",
            with_csp(ServeFile::new(super::static_dir().join("display.html"))),
        )
}

/// The pages' Content-Security-Policy: scripts, styles and connections (WebSockets included)
/// from this origin only, no inline script or style, no framing.
pub const PAGE_CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; \
    img-src 'self' data:; connect-src 'self'; object-src 'none'; base-uri 'none'; \
    form-action 'self'; frame-ancestors 'none'";

fn with_csp<S>(service: S) -> SetResponseHeader<S, HeaderValue> {
    SetResponseHeader::overriding(
        service,
        CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(PAGE_CSP),
    )
}

/// `static/` (the dashboard at `/`, its scripts and styles) with [`PAGE_CSP`].
pub fn static_files() -> SetResponseHeader<ServeDir, HeaderValue> {
    with_csp(ServeDir::new(super::static_dir()))
}

/// Staff at the till: the cashier and the admin (the same set as [`Planners`]).
type Cashiers = Planners;

async fn audit(
    State(audits): State<Audits>,
    State(db): State<Db>,
    State(bills): State<Bills>,
    access: TrolleyAccess<Cashiers>,
) -> Result<Json<AuditAnswer>, ApiError> {
    Ok(Json(audits.audit(&db, &bills, access.trolley).await?))
}

/// A trolley left in the store: its open bill is closed as abandoned and it drives back to the
/// trolley bay; a repeat answers `already_returned` (see `runtime::shop`).
async fn return_trolley(
    State(shop): State<Shop>,
    State(sessions): State<Sessions>,
    access: TrolleyAccess<Cashiers>,
) -> Result<Json<ReturnAnswer>, ApiError> {
    let actor = super::actor::actor_of(&access.principal, &sessions);
    Ok(Json(shop.return_trolley(access.trolley, actor).await?))
}

/// What the cashier checked (an age check, a count), recorded in the bill's log; a repeat
/// answers `already_confirmed` (see `runtime::shop`).
async fn confirm(
    State(shop): State<Shop>,
    State(sessions): State<Sessions>,
    access: TrolleyAccess<Cashiers>,
    AppJson(body): AppJson<ConfirmRequest>,
) -> Result<Json<ConfirmAnswer>, ApiError> {
    let actor = super::actor::actor_of(&access.principal, &sessions);
    Ok(Json(shop.confirm_audit(access.trolley, body, actor).await?))
}

/// An item the customer brings to the till, added to a submitted or at-till bill. The same
/// `scan_id` again answers the first answer and adds nothing.
async fn cashier_scan(
    State(shop): State<Shop>,
    State(sessions): State<Sessions>,
    access: TrolleyAccess<Cashiers>,
    AppJson(body): AppJson<super::bills::ScanRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let actor = super::actor::actor_of(&access.principal, &sessions);
    let answer = shop
        .cashier_scan(
            access.trolley,
            body.scan_id,
            &body.code,
            body.quantity,
            actor,
        )
        .await?;
    Ok((StatusCode::CREATED, Json(answer)))
}

async fn log(
    State(audits): State<Audits>,
    State(db): State<Db>,
    access: TrolleyAccess<Cashiers>,
) -> Result<Json<BillLog>, ApiError> {
    Ok(Json(audits.log(&db, access.trolley).await?))
}

/// The log of a bill by id, also a paid or abandoned one: who scanned, checked and took the
/// payment.
async fn bill_log(
    State(audits): State<Audits>,
    State(db): State<Db>,
    _who: Allowed<Cashiers>,
    AppPath(id): AppPath<i64>,
) -> Result<Json<BillLog>, ApiError> {
    audits
        .bill_log(&db, id)
        .await?
        .map(Json)
        .ok_or_else(|| ApiError::not_found("bill", id))
}

/// A person on the floor as the map draws them (here and in the dashboard's `people` message).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct Person {
    /// East [m].
    x: Real,
    /// North [m].
    y: Real,
    /// Velocity east [m/s].
    vx: Real,
    /// Velocity north [m/s].
    vy: Real,
    /// Radius [m].
    radius_m: Real,
}

/// Everybody on the floor now, as the map draws them.
pub(crate) fn people_now(fleet: &Fleet) -> Vec<Person> {
    fleet
        .people()
        .into_iter()
        .map(|([x, y], [vx, vy], radius_m)| Person {
            x,
            y,
            vx,
            vy,
            radius_m,
        })
        .collect()
}

/// Everybody the store's sensors and simulated shoppers see now (what the planners avoid).
async fn people(
    State(live): State<Live>,
    _who: Allowed<Cashiers>,
) -> Result<Json<Vec<Person>>, ApiError> {
    Ok(Json(people_now(live.fleet()?)))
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
    State(shop): State<Shop>,
    State(sessions): State<Sessions>,
    access: TrolleyAccess<Cashiers>,
    AppJson(body): AppJson<CashierVoidRequest>,
) -> Result<(StatusCode, Json<ScanAnswer>), ApiError> {
    let actor = super::actor::actor_of(&access.principal, &sessions);
    let answer = shop
        .cashier_void(access.trolley, body.scan_id, body.line, body.reason, actor)
        .await?;
    Ok((StatusCode::CREATED, Json(answer)))
}
