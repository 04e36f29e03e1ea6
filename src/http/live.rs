//! The living store's REST: trolleys and tills as they are now, calling a customer, payments,
//! opening and closing tills, obstacles seen by sensors, and bills by id (receipts).
//!
//! Handlers extract, make one call into `runtime` (the fleet, `runtime::shop`), map the result.

use std::hash::{Hash, Hasher};

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};

use super::auth::{Allowed, Roles, TrolleyAccess, TrolleyReaders};
use super::extract::{AppJson, AppPath};
use crate::db::Db;
use crate::domain::till_queue::{QueueConfig, Reassignment, TillId};
use crate::geometry::Real;
use crate::http::error::ApiError;
use crate::runtime::bills::BillAnswer;
use crate::runtime::devices::Role;
use crate::runtime::fleet::{FleetSnapshot, PersonReport, Pose, TillView, TrolleyView};
use crate::runtime::live::Live;
use crate::runtime::shop::{PaymentAnswer, PaymentRequest, Shop};
use crate::state::AppState;

/// `/api/v1/trolleys` (GET), `/api/v1/trolleys/{n}`, `/api/v1/tills…`, `/api/v1/obstacles`,
/// `/api/v1/bills/{id}`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/trolleys", get(list_trolleys))
        .route("/api/v1/trolleys/{n}", get(one_trolley))
        .route("/api/v1/tills", get(list_tills))
        .route("/api/v1/tills/{id}", get(one_till))
        .route("/api/v1/tills/{id}/call", post(call))
        .route("/api/v1/tills/{id}/open", post(open))
        .route("/api/v1/tills/{id}/close", post(close))
        .route("/api/v1/tills/{id}/payments", post(pay))
        .route("/api/v1/obstacles", post(obstacles))
        .route("/api/v1/bills/{id}", get(bill))
}

/// Staff who watch the store: the admin and cashiers.
#[derive(Debug)]
pub struct Staff;
impl Roles for Staff {
    const ROLES: &'static [Role] = &[Role::Admin, Role::Cashier];
}

/// Who reports obstacles: the admin and trolleys (their sensors).
#[derive(Debug)]
pub struct Sensors;
impl Roles for Sensors {
    const ROLES: &'static [Role] = &[Role::Admin, Role::Trolley];
}

/// A trolley as `GET /api/v1/trolleys[/{n}]` shows it.
#[derive(Debug, Serialize)]
struct TrolleyState {
    number: u32,
    phase: Option<crate::domain::trip::TripPhase>,
    pose: Pose,
    #[serde(skip_serializing_if = "Option::is_none")]
    till: Option<TillId>,
    #[serde(skip_serializing_if = "Option::is_none")]
    queue_position: Option<u32>,
    lines: u32,
    device: bool,
    stopped: bool,
}

impl From<&TrolleyView> for TrolleyState {
    fn from(v: &TrolleyView) -> Self {
        Self {
            number: v.number,
            phase: v.phase.phase,
            pose: v.pose,
            till: v.phase.till,
            queue_position: v.phase.queue_position,
            lines: v.lines,
            device: v.device,
            stopped: v.stopped,
        }
    }
}

/// One queued trolley of a till.
#[derive(Debug, Serialize)]
struct QueueItem {
    trolley: u32,
    queue_position: u32,
    lines: u32,
    estimated_wait_ms: u64,
}

/// A till as `GET /api/v1/tills[/{id}]` shows it.
#[derive(Debug, Serialize)]
struct TillState {
    id: TillId,
    name: String,
    open: bool,
    serving: Option<u32>,
    queue: Vec<QueueItem>,
    /// Its latest open or close and who did it (`None`: never since the database began).
    last_change: Option<crate::db::tills::TillChange>,
}

/// The queue with each trolley's wait: the cashier's work on the trolley being served and on
/// every trolley ahead (`TILLWAY_MS_PER_LINE`, `TILLWAY_MS_PER_PAYMENT`).
fn till_state(
    q: QueueConfig,
    snap: &FleetSnapshot,
    t: &TillView,
    changes: &[(TillId, crate::db::tills::TillChange)],
) -> TillState {
    let lines = |n: u32| {
        snap.trolleys
            .iter()
            .find(|v| v.number == n)
            .map_or(0, |v| v.lines)
    };
    let queued: Vec<u32> = t.queue.iter().map(|&n| lines(n)).collect();
    let waits = q.waits_ms(t.serving.map(|s| (lines(s), 0)), &queued);
    let queue = t
        .queue
        .iter()
        .zip(queued.iter().zip(waits))
        .enumerate()
        .map(|(i, (&n, (&l, wait)))| QueueItem {
            trolley: n,
            queue_position: u32::try_from(i + 1).unwrap_or(u32::MAX),
            lines: l,
            estimated_wait_ms: wait,
        })
        .collect();
    TillState {
        id: t.id,
        name: t.name.clone(),
        open: t.open,
        serving: t.serving,
        queue,
        last_change: changes
            .iter()
            .find(|(id, _)| *id == t.id)
            .map(|(_, c)| c.clone()),
    }
}

async fn snapshot(live: &Live) -> Result<FleetSnapshot, ApiError> {
    Ok(live.fleet()?.snapshot().await?)
}

async fn list_trolleys(
    State(live): State<Live>,
    _staff: Allowed<Staff>,
) -> Result<Json<Vec<TrolleyState>>, ApiError> {
    let snap = snapshot(&live).await?;
    Ok(Json(snap.trolleys.iter().map(TrolleyState::from).collect()))
}

async fn one_trolley(
    State(live): State<Live>,
    access: TrolleyAccess<TrolleyReaders>,
) -> Result<Json<TrolleyState>, ApiError> {
    let n = u32::try_from(access.trolley)
        .map_err(|_| ApiError::not_found("trolley", access.trolley))?;
    let v = live.fleet()?.trolley(n).await?;
    Ok(Json(TrolleyState::from(&v)))
}

async fn list_tills(
    State(live): State<Live>,
    State(db): State<Db>,
    _staff: Allowed<Staff>,
) -> Result<Json<Vec<TillState>>, ApiError> {
    let fleet = live.fleet()?;
    let snap = fleet.snapshot().await?;
    let q = fleet.config().queue;
    let changes = crate::db::tills::latest(&db).await?;
    Ok(Json(
        snap.tills
            .iter()
            .map(|t| till_state(q, &snap, t, &changes))
            .collect(),
    ))
}

async fn the_till(live: &Live, db: &Db, id: i64) -> Result<TillState, ApiError> {
    let fleet = live.fleet()?;
    let snap = fleet.snapshot().await?;
    let changes = crate::db::tills::latest(db).await?;
    snap.tills
        .iter()
        .find(|t| i64::from(t.id) == id)
        .map(|t| till_state(fleet.config().queue, &snap, t, &changes))
        .ok_or_else(|| ApiError::not_found("till", id))
}

fn till_id(id: i64) -> Result<TillId, ApiError> {
    TillId::try_from(id).map_err(|_| ApiError::not_found("till", id))
}

async fn one_till(
    State(live): State<Live>,
    State(db): State<Db>,
    _staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
) -> Result<Json<TillState>, ApiError> {
    the_till(&live, &db, id).await.map(Json)
}

#[derive(Debug, Serialize)]
struct Called {
    till: TillId,
    trolley: u32,
}

async fn call(
    State(live): State<Live>,
    _staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
) -> Result<Json<Called>, ApiError> {
    let t = till_id(id)?;
    let trolley = live.fleet()?.call(t).await?;
    Ok(Json(Called { till: t, trolley }))
}

#[derive(Debug, Serialize)]
struct Moved {
    trolley: u32,
    from: TillId,
    to: TillId,
}

#[derive(Debug, Serialize)]
struct TillChange {
    till: TillState,
    moved: Vec<Moved>,
}

fn moved(r: Vec<Reassignment>) -> Vec<Moved> {
    r.into_iter()
        .map(|m| Moved {
            trolley: m.trolley,
            from: m.from,
            to: m.to.till,
        })
        .collect()
}

async fn open(
    State(live): State<Live>,
    State(db): State<Db>,
    State(shop): State<Shop>,
    State(sessions): State<crate::runtime::sessions::Sessions>,
    staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
) -> Result<Json<TillChange>, ApiError> {
    let t = till_id(id)?;
    let actor = super::actor::actor_of(&staff.0, &sessions);
    let r = shop.open_till(t, actor).await?;
    let till = the_till(&live, &db, id).await?;
    Ok(Json(TillChange {
        till,
        moved: moved(r),
    }))
}

async fn close(
    State(live): State<Live>,
    State(db): State<Db>,
    State(shop): State<Shop>,
    State(sessions): State<crate::runtime::sessions::Sessions>,
    staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
) -> Result<Json<TillChange>, ApiError> {
    let t = till_id(id)?;
    let actor = super::actor::actor_of(&staff.0, &sessions);
    let r = shop.close_till(t, actor).await?;
    let till = the_till(&live, &db, id).await?;
    Ok(Json(TillChange {
        till,
        moved: moved(r),
    }))
}

async fn pay(
    State(shop): State<Shop>,
    State(sessions): State<crate::runtime::sessions::Sessions>,
    staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
    AppJson(body): AppJson<PaymentRequest>,
) -> Result<(StatusCode, Json<PaymentAnswer>), ApiError> {
    let t = till_id(id)?;
    let actor = super::actor::actor_of(&staff.0, &sessions);
    let (answer, _new) = shop.pay(t, body, actor).await?;
    Ok((StatusCode::CREATED, Json(answer)))
}

async fn bill(
    State(db): State<Db>,
    _staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
) -> Result<Json<BillAnswer>, ApiError> {
    Ok(Json(crate::runtime::bills::stored(&db, id).await?))
}

/// Most items in one obstacle report.
pub const MAX_OBSTACLES: usize = 256;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObstacleReport {
    #[serde(default)]
    source: Option<String>,
    items: Vec<Obstacle>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Obstacle {
    x: f64,
    y: f64,
    vx: f64,
    vy: f64,
    radius_m: f64,
    ttl_ms: u64,
}

fn person(o: &Obstacle, i: usize) -> Result<PersonReport, ApiError> {
    if ![o.x, o.y, o.vx, o.vy, o.radius_m]
        .iter()
        .all(|v| v.is_finite())
    {
        return Err(ApiError::Invalid(format!(
            "items[{i}]: every number must be finite"
        )));
    }
    if !(0.05..=3.0).contains(&o.radius_m) {
        return Err(ApiError::Invalid(format!(
            "items[{i}]: radius_m must be from 0.05 to 3"
        )));
    }
    if !(100..=60_000).contains(&o.ttl_ms) {
        return Err(ApiError::Invalid(format!(
            "items[{i}]: ttl_ms must be from 100 to 60000"
        )));
    }
    if o.x.abs() > 1e6 || o.y.abs() > 1e6 || o.vx.abs() > 100.0 || o.vy.abs() > 100.0 {
        return Err(ApiError::Invalid(format!(
            "items[{i}]: position beyond 1e6 m or speed beyond 100 m/s"
        )));
    }
    Ok(PersonReport {
        x: o.x as Real,
        y: o.y as Real,
        vx: o.vx as Real,
        vy: o.vy as Real,
        radius_m: o.radius_m as Real,
        ttl_ms: o.ttl_ms,
    })
}

#[derive(Debug, Serialize)]
struct Accepted {
    accepted: usize,
}

/// People and things on the floor; each report replaces what the same device and `source`
/// reported before.
async fn obstacles(
    State(live): State<Live>,
    who: Allowed<Sensors>,
    AppJson(body): AppJson<ObstacleReport>,
) -> Result<(StatusCode, Json<Accepted>), ApiError> {
    if body.items.len() > MAX_OBSTACLES {
        return Err(ApiError::Invalid(format!(
            "at most {MAX_OBSTACLES} items per report"
        )));
    }
    if body
        .source
        .as_ref()
        .is_some_and(|s| s.is_empty() || s.len() > 64)
    {
        return Err(ApiError::Invalid(
            "source must be 1 to 64 characters".into(),
        ));
    }
    let items = body
        .items
        .iter()
        .enumerate()
        .map(|(i, o)| person(o, i))
        .collect::<Result<Vec<_>, _>>()?;
    let fleet = live.fleet()?;
    let mut h = std::collections::hash_map::DefaultHasher::new();
    (who.0.device_id, body.source.as_deref()).hash(&mut h);
    // Sensor sources live in their own range (shoppers use 1 << 40 | i).
    let source = (3u64 << 56) | (h.finish() & ((1u64 << 56) - 1));
    fleet.report_people(source, &items, true);
    Ok((
        StatusCode::ACCEPTED,
        Json(Accepted {
            accepted: items.len(),
        }),
    ))
}
