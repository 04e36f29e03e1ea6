//! `GET /api/v1/dashboard/ws`: the cashier dashboard (a cashier session, or an admin or cashier
//! token).
//!
//! First a `snapshot` (every trolley, till, bill and active alert now), then the fleet's events as they are
//! (`waypoint`, `path`, `phase`, `queue`, `alert`, `call`, `map`) and the bill writer's `bill`
//! events, and every [`PEOPLE_EVERY`] the people on the floor (`people`) when they changed:
//! they move continuously, so they are sampled rather than sent per report. Rejected: the page
//! polling `GET /api/v1/people` every second (one request per second per dashboard, and a
//! second channel to keep in step; the page still polls while its socket is down). Both streams are subscribed to before the snapshot is taken, so nothing falls in
//! between. A client that lags behind either stream gets a fresh `snapshot` instead of what it
//! missed; it is never disconnected for being slow, only for not reading at all (the write
//! timeout). The dashboard sends nothing but pings and pongs; anything else is answered with an
//! `error`.

use axum::extract::State;
use axum::extract::ws::{WebSocketUpgrade, rejection::WebSocketUpgradeRejection};
use axum::response::Response;
use serde::Serialize;
use tokio::sync::broadcast::{self, error::RecvError};
use tokio_util::sync::CancellationToken;

use super::{Control, Inbox, Session, Step, Writer, close};
use crate::domain::bill::BillState;
use crate::domain::money::Minor;
use crate::http::auth::{Allowed, Roles};
use crate::http::cashier::{Person, people_now};
use crate::http::error::ApiError;
use crate::runtime::alerts::ActiveAlert;
use crate::runtime::devices::Role;
use crate::runtime::events::Event;
use crate::runtime::fleet::{Fleet, FleetEvent, TillView, TrolleyView};
use crate::state::AppState;

/// Staff: the admin and cashiers.
#[derive(Debug)]
pub struct DashboardViewers;
impl Roles for DashboardViewers {
    const ROLES: &'static [Role] = &[Role::Admin, Role::Cashier];
}

/// The upgrade: 401, 403, 409 (no map yet), 426.
pub(crate) async fn upgrade(
    State(st): State<AppState>,
    allowed: Allowed<DashboardViewers>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let fleet = st.live.fleet()?.clone();
    let ws = super::accept(ws, &st.config.ws)?;
    let tasks = st.tasks.clone();
    // Taken before the upgrade: a credential ended in between gives a cancelled guard.
    let revoked = st.auth_guard(&allowed.0);
    Ok(ws.on_upgrade(move |socket| {
        tasks.track_future(async move {
            let Session {
                writer,
                control,
                reader,
            } = Session::new(socket, &st, CancellationToken::new(), revoked);
            let fleet_events = fleet.subscribe();
            let bill_events = st.events.subscribe();
            let send = send(
                writer,
                control,
                st.clone(),
                fleet,
                fleet_events,
                bill_events,
            );
            super::run(&st, reader, &mut NoInput, send).await;
        })
    }))
}

/// How often the people on the floor are sampled for the `people` message.
pub const PEOPLE_EVERY: std::time::Duration = std::time::Duration::from_millis(500);

/// The people on the floor now (sent when they changed since the last one).
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename = "people")]
struct People<'a> {
    people: &'a [Person],
}

/// A bill as the dashboard's snapshot lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BillSummary {
    /// The trolley.
    pub trolley: i64,
    /// Its state.
    pub state: BillState,
    /// Its total [minor units].
    pub total_minor: Minor,
    /// Its item count.
    pub item_count: u32,
}

/// The first message, and the resync of a lagging client.
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename = "snapshot")]
pub struct Snapshot {
    /// The map version the fleet plans on.
    pub map_version: u64,
    /// Every trolley.
    pub trolleys: Vec<TrolleyView>,
    /// Every till.
    pub tills: Vec<TillView>,
    /// Every trolley's bill with something on it.
    pub bills: Vec<BillSummary>,
    /// Every alert active now, oldest first (see `runtime::alerts`).
    pub alerts: Vec<ActiveAlert>,
}

/// Everything now. The bills come from the bill writer's memory, one question per trolley, all
/// at once.
pub async fn snapshot(st: &AppState, fleet: &Fleet) -> Option<Snapshot> {
    let fleet_now = fleet.snapshot().await.ok()?;
    let asks = fleet_now.trolleys.iter().map(|t| {
        let bills = st.bills.clone();
        let n = i64::from(t.number);
        async move { bills.get(n).await.ok() }
    });
    let bills = futures::future::join_all(asks)
        .await
        .into_iter()
        .flatten()
        .filter(|b| b.id.is_some())
        .map(|b| BillSummary {
            trolley: b.trolley,
            state: b.view.state,
            total_minor: b.view.total_minor,
            item_count: b.view.item_count,
        })
        .collect();
    Some(Snapshot {
        map_version: fleet_now.map_version,
        trolleys: fleet_now.trolleys,
        tills: fleet_now.tills,
        bills,
        alerts: st.live.alerts().active(),
    })
}

async fn send(
    mut w: Writer,
    mut ctl: Control,
    st: AppState,
    fleet: Fleet,
    mut fleet_events: broadcast::Receiver<FleetEvent>,
    mut bill_events: broadcast::Receiver<Event>,
) {
    let mut resync = true;
    let mut people_tick = tokio::time::interval(PEOPLE_EVERY);
    people_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // What the page shows: a snapshot clears its people, so nobody until someone is seen.
    let mut people_sent: Vec<Person> = Vec::new();
    loop {
        if resync {
            resync = false;
            people_sent.clear();
            let Some(snap) = snapshot(&st, &fleet).await else {
                return w
                    .close(close::GOING_AWAY, "the store is shutting down")
                    .await;
            };
            if !w.json(&snap).await {
                return;
            }
        }
        let ok = tokio::select! {
            biased;
            step = ctl.next() => match step {
                Step::Send(m) => w.send(m).await,
                Step::Close(code, why) => return w.close(code, why).await,
                Step::Stop => return,
            },
            ev = fleet_events.recv() => match ev {
                Ok(ev) => w.json(&ev).await,
                Err(RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "dashboard lagged; resyncing with a snapshot");
                    // Drop both backlogs: the snapshot covers them.
                    fleet_events = fleet_events.resubscribe();
                    bill_events = bill_events.resubscribe();
                    resync = true;
                    true
                }
                Err(RecvError::Closed) => return w.close(close::GOING_AWAY, "the store is shutting down").await,
            },
            ev = bill_events.recv() => match ev {
                Ok(ev) => w.json(&ev).await,
                Err(RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "dashboard lagged on bills; resyncing with a snapshot");
                    fleet_events = fleet_events.resubscribe();
                    bill_events = bill_events.resubscribe();
                    resync = true;
                    true
                }
                Err(RecvError::Closed) => return w.close(close::GOING_AWAY, "the server is shutting down").await,
            },
            _ = people_tick.tick() => {
                let now = people_now(&fleet);
                if now == people_sent {
                    true
                } else {
                    let ok = w.json(&People { people: &now }).await;
                    people_sent = now;
                    ok
                }
            }
        };
        if !ok {
            return;
        }
    }
}

/// The dashboard and display sockets take no messages.
pub(crate) struct NoInput;

impl Inbox for NoInput {
    async fn text(&mut self, _text: &str) -> Result<(), String> {
        Err("this socket takes no messages".into())
    }
}
