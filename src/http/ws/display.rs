//! `GET /api/v1/display/ws`: the customer display board (no login; no prices, no names).
//!
//! `{"type":"board","tills":[{"id","name","open","serving","queue":[trolley numbers],
//! "waits":[{"trolley","minutes"}]}]}` first, after every queue change and every
//! `BOARD_REFRESH` (the whole board each time: a board is small and a screen that missed one is
//! right again at the next), and `{"type":"call","till","trolley"}` when a cashier calls.
//! A lagging board, and every new map version, gets a board built from a fresh snapshot.
//!
//! The waits are those of `GET /api/v1/tills` (the cashier's work on the bill at the till and
//! on every bill ahead, [`QueueConfig::waits_ms`]), less the time the bill at the till has been
//! there since this board saw it arrive, rounded up to whole minutes: refreshed every 30 s, they
//! count down while a customer waits (the report this product comes from: an unexplained wait
//! feels longer). Trolley numbers and minutes only: no prices, no names.

use std::collections::HashMap;
use std::time::Duration;

use axum::extract::State;
use axum::extract::ws::{WebSocketUpgrade, rejection::WebSocketUpgradeRejection};
use axum::response::Response;
use serde::Serialize;
use tokio::sync::broadcast::{self, error::RecvError};
use tokio_util::sync::CancellationToken;

use super::dashboard::NoInput;
use super::{Control, Session, Step, Writer, close};
use crate::domain::till_queue::{QueueConfig, TillId};
use crate::http::error::ApiError;
use crate::runtime::fleet::{Fleet, FleetEvent, FleetSnapshot, TillView};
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

/// How often the board is sent again unasked, so that its waits count down.
const BOARD_REFRESH: Duration = Duration::from_secs(30);

/// The board: tills, who is served, who waits, and for how long.
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename = "board")]
pub struct Board<'a> {
    /// Every till, by id.
    pub tills: Vec<BoardTill<'a>>,
}

/// One till on the board.
#[derive(Debug, Serialize)]
pub struct BoardTill<'a> {
    /// The till and its queue.
    #[serde(flatten)]
    pub till: &'a TillView,
    /// Each queued trolley's estimated wait, head first.
    pub waits: Vec<Wait>,
}

/// A queued trolley's estimated wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Wait {
    /// The trolley.
    pub trolley: u32,
    /// Minutes, rounded up (0: it is next, and the till is free or about to be).
    pub minutes: u64,
}

/// What the board knows beyond the tills: each trolley's bill lines (from the last snapshot)
/// and, per till, the trolley at it and since when this board has seen it there.
#[derive(Debug, Default)]
struct Waits {
    lines: HashMap<u32, u32>,
    serving_since: HashMap<TillId, (u32, tokio::time::Instant)>,
}

impl Waits {
    fn take_snapshot(&mut self, snap: &FleetSnapshot) {
        self.lines = snap.trolleys.iter().map(|t| (t.number, t.lines)).collect();
    }

    /// Whether every trolley at or queued for `till` has known lines.
    fn knows(&self, till: &TillView) -> bool {
        till.serving
            .iter()
            .chain(&till.queue)
            .all(|n| self.lines.contains_key(n))
    }

    /// The board of `tills` as of now.
    fn board<'a>(&mut self, q: QueueConfig, tills: &'a [TillView]) -> Board<'a> {
        let now = tokio::time::Instant::now();
        let lines = |n: &u32| self.lines.get(n).copied().unwrap_or(0);
        let mut out = Vec::with_capacity(tills.len());
        for t in tills {
            let serving = t.serving.map(|n| {
                let since = match self.serving_since.get(&t.id) {
                    Some(&(m, since)) if m == n => since,
                    _ => {
                        self.serving_since.insert(t.id, (n, now));
                        now
                    }
                };
                let served_ms =
                    u64::try_from(now.duration_since(since).as_millis()).unwrap_or(u64::MAX);
                (lines(&n), served_ms)
            });
            if t.serving.is_none() {
                self.serving_since.remove(&t.id);
            }
            let queued: Vec<u32> = t.queue.iter().map(lines).collect();
            let waits = q
                .waits_ms(serving, &queued)
                .into_iter()
                .zip(&t.queue)
                .map(|(ms, &trolley)| Wait {
                    trolley,
                    minutes: ms.div_ceil(60_000),
                })
                .collect();
            out.push(BoardTill { till: t, waits });
        }
        Board { tills: out }
    }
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
    let q = fleet.config().queue;
    let mut tills: Vec<TillView> = Vec::new();
    let mut waits = Waits::default();
    let mut refresh = tokio::time::interval(BOARD_REFRESH);
    refresh.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    refresh.reset();
    let mut resync = true;
    loop {
        if resync {
            resync = false;
            let Ok(snap) = fleet.snapshot().await else {
                return w
                    .close(close::GOING_AWAY, "the store is shutting down")
                    .await;
            };
            waits.take_snapshot(&snap);
            tills = snap.tills;
            if !w.json(&waits.board(q, &tills)).await {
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
                // A trolley new to the board: its lines come with a fresh snapshot.
                Ok(FleetEvent::Queue(till)) if !waits.knows(&till) => {
                    resync = true;
                    true
                }
                Ok(FleetEvent::Queue(till)) => {
                    match tills.iter_mut().find(|t| t.id == till.id) {
                        Some(t) => *t = till,
                        None => {
                            tills.push(till);
                            tills.sort_by_key(|t| t.id);
                        }
                    }
                    w.json(&waits.board(q, &tills)).await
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
            _ = refresh.tick() => w.json(&waits.board(q, &tills)).await,
        };
        if !ok {
            return;
        }
    }
}
