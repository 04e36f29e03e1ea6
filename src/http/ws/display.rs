//! `GET /api/v1/display/ws`: the customer display board (no login; no prices, no names).
//!
//! `{"type":"board","tills":[{"id","name","open","serving","queue":[trolley numbers]}]}` first and
//! after every queue change (the whole board each time: a board is small and a screen that missed
//! one is right again at the next), and `{"type":"call","till","trolley"}` when a cashier calls.
//! A lagging board, and every new map version, gets a board built from a fresh snapshot.

use axum::extract::State;
use axum::extract::ws::{WebSocketUpgrade, rejection::WebSocketUpgradeRejection};
use axum::response::Response;
use serde::Serialize;
use tokio::sync::broadcast::{self, error::RecvError};
use tokio_util::sync::CancellationToken;

use super::dashboard::NoInput;
use super::{Control, Session, Step, Writer, close};
use crate::domain::till_queue::TillId;
use crate::http::error::ApiError;
use crate::runtime::fleet::{Fleet, FleetEvent, TillView};
use crate::state::AppState;

/// The upgrade: 409 (no map yet), 426.
pub(crate) async fn upgrade(
    State(st): State<AppState>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let fleet = st.live.fleet()?.clone();
    let ws = super::accept(ws, &st.config.ws)?;
    let tasks = st.tasks.clone();
    Ok(ws.on_upgrade(move |socket| {
        tasks.track_future(async move {
            let Session {
                writer,
                control,
                reader,
            } = Session::new(
                socket,
                &st,
                CancellationToken::new(),
                CancellationToken::new(),
            );
            let events = fleet.subscribe();
            super::run(
                &st,
                reader,
                &mut NoInput,
                send(writer, control, fleet, events),
            )
            .await;
        })
    }))
}

/// The board: tills, who is served, who waits.
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename = "board")]
pub struct Board<'a> {
    /// Every till, by id.
    pub tills: &'a [TillView],
}

/// A call on the board.
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename = "call")]
pub struct Call {
    /// The calling till.
    pub till: TillId,
    /// The trolley called.
    pub trolley: u32,
}

async fn send(
    mut w: Writer,
    mut ctl: Control,
    fleet: Fleet,
    mut events: broadcast::Receiver<FleetEvent>,
) {
    let mut tills: Vec<TillView> = Vec::new();
    let mut resync = true;
    loop {
        if resync {
            resync = false;
            let Ok(snap) = fleet.snapshot().await else {
                return w
                    .close(close::GOING_AWAY, "the store is shutting down")
                    .await;
            };
            tills = snap.tills;
            if !w.json(&Board { tills: &tills }).await {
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
            ev = events.recv() => match ev {
                Ok(FleetEvent::Queue(till)) => {
                    match tills.iter_mut().find(|t| t.id == till.id) {
                        Some(t) => *t = till,
                        None => {
                            tills.push(till);
                            tills.sort_by_key(|t| t.id);
                        }
                    }
                    w.json(&Board { tills: &tills }).await
                }
                Ok(FleetEvent::Call { till, trolley }) => w.json(&Call { till, trolley }).await,
                Ok(FleetEvent::Map { .. }) => {
                    resync = true;
                    true
                }
                Ok(_) => true,
                Err(RecvError::Lagged(_)) => {
                    events = events.resubscribe();
                    resync = true;
                    true
                }
                Err(RecvError::Closed) => return w.close(close::GOING_AWAY, "the store is shutting down").await,
            },
        };
        if !ok {
            return;
        }
    }
}
