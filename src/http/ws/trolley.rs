//! `GET /api/v1/trolleys/{n}/ws`: trolley `n`'s onboard computer (its trolley token only).
//!
//! Server → trolley, in this order on connect: its current `phase` (`phase: null`, and no till
//! or queue place, while the trolley is free: no trip), its latest `waypoint` (if any); then
//! each new waypoint (latest wins: a slow trolley skips stale ones, never gets a backlog) and
//! its `phase`, `call`, `stop` and `resume` events in order. When its event stream lags, the
//! missed events are replaced by its current `phase`.
//!
//! The first `phase` is the trolley's real state, `null` included, not a placeholder: a
//! computer that reconnects mid-trip resumes from it, and a free trolley hears that it is free.
//! Rejected: sending `shopping` for a free trolley (it would claim a trip the fleet does not
//! have, and disagree with `GET /api/v1/trolleys/{n}` and the dashboard, which say `null`).
//!
//! Trolley → server: `pose` (its pose is the truth while it is connected; a pose older than
//! `TILLWAY_POSE_STALE_MS` stops it and raises an alert), `obstacles` (what its sensors see,
//! replacing what it reported before, source `2⁴¹ + n`), `clock` (protocol 2, below) and
//! `button`:
//! * `checkout`: exactly `POST /api/v1/trolleys/{n}/checkout` (freezes the bill, queues the
//!   trolley at the best till; pressing it again changes nothing). The answer arrives as a
//!   `phase` event; a refusal (an empty bill, say) as an `error` message.
//! * `help`: an `alert` of kind `help` on every dashboard; the trip goes on.
//! * `collected`: exactly `POST /api/v1/trolleys/{n}/collect` (the customer took the trolley at
//!   the pickup bay; it drives back to the trolley bay). The answer arrives as `phase` events
//!   (`released`, `returning`, `parked`); a refusal (not at the pickup bay) as an `error`.
//! * `cancel`: exactly `POST /api/v1/trolleys/{n}/checkout/cancel` (the customer changed their
//!   mind before the till: the bill opens again and the trolley drives back to where checkout
//!   was pressed). The answer arrives as a `phase` event (`shopping`); a refusal (already
//!   entering its till) as an `error`.
//!
//! **Protocol 2** (issue 11): after the first `phase` and `waypoint`, and every
//! [`CLOCK_EVERY`], the server sends `{"type":"clock","server_ms"}` (the fleet's clock). A
//! device that answers `{"type":"clock","server_ms","device_ms"}` (the echo and its own clock)
//! speaks protocol 2: from its first answer its waypoints carry `clock_offset_ms` (device −
//! fleet, the estimate of `runtime::fleet::clock`) and `plan` (the next 1–2 s as timed points
//! on the fleet's clock), and a pose's `t_ms` (device clock) is converted to the fleet's and
//! the pose moved on to the present by the trolley's task. A protocol-1 device never answers:
//! its waypoints stay exactly as they were, its poses unstamped (a `t_ms` before any answer is
//! ignored, there is no clock to read it by). Rejected: a `?protocol=2` query on the upgrade
//! (a device would have to know the server's version before it connects; the answer tells it
//! after), and plans for every device (a protocol-1 client reads a waypoint as one point; the
//! bundled simulator would follow a plan it was sent, so protocol 1 would change).
//!
//! While the socket is open the trolley's device is connected (the server stops simulating its
//! motion); when it closes, the server moves it again. A newer socket of the same trolley takes
//! over (the older one is closed with 4409), so a reconnect after a Wi-Fi drop never waits for
//! the dead socket's ping timeout.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use axum::Extension;
use axum::extract::State;
use axum::extract::ws::{WebSocketUpgrade, rejection::WebSocketUpgradeRejection};
use axum::response::Response;
use serde::{Deserialize, Serialize};
use tokio::sync::broadcast::error::RecvError;
use tokio::time::{Instant, MissedTickBehavior};
use tokio_util::sync::CancellationToken;

use super::{Control, Inbox, Session, Step, Writer, close};
use crate::geometry::Real;
use crate::http::auth::{Roles, TrolleyAccess};
use crate::http::error::ApiError;
use crate::runtime::devices::Role;
use crate::runtime::fleet::clock::DeviceClock;
use crate::runtime::fleet::{
    AlertKind, Fleet, PersonReport, PlanPoint, Planned, Pose, TrolleyEvent, TrolleyFeed, Waypoint,
};
use crate::runtime::shop::Shop;
use crate::state::AppState;

/// Only a trolley's own onboard computer.
#[derive(Debug)]
pub struct TrolleyDevices;
impl Roles for TrolleyDevices {
    const ROLES: &'static [Role] = &[Role::Trolley];
}

/// Most items in one `obstacles` message.
pub const MAX_OBSTACLES: usize = 64;
/// Largest obstacle radius a trolley may report [m].
pub const MAX_RADIUS_M: Real = 5.0;
/// Time to live of a reported obstacle without `ttl_ms` [ms].
pub const DEFAULT_TTL_MS: u64 = 1_000;
/// Longest time to live a trolley may give an obstacle [ms].
pub const MAX_TTL_MS: u64 = 10_000;

/// Between two `clock` messages of a socket (the first follows the first `phase` and
/// `waypoint`): often enough to follow a drifting device clock, rare enough to cost nothing.
pub const CLOCK_EVERY: Duration = Duration::from_secs(5);

/// The people source of trolley `n`'s sensors (shoppers use `2⁴⁰ + i`).
pub fn obstacle_source(n: u32) -> u64 {
    (2u64 << 40) | u64::from(n)
}

/// The open trolley sockets: one per trolley, the newest wins. Short lock sections only.
#[derive(Debug, Clone, Default)]
pub struct Connections {
    inner: Arc<Mutex<Tickets>>,
}

/// The last ticket given out, and each trolley's current ticket with its takeover token.
type Tickets = (u64, HashMap<u32, (u64, CancellationToken)>);

impl Connections {
    /// Takes trolley `n` over: closes its older socket; answers this socket's ticket.
    fn claim(&self, n: u32) -> (u64, CancellationToken) {
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        g.0 += 1;
        let ticket = g.0;
        let token = CancellationToken::new();
        if let Some((_, old)) = g.1.insert(n, (ticket, token.clone())) {
            old.cancel();
        }
        (ticket, token)
    }

    /// Gives trolley `n` back; `true` when no newer socket has taken it over.
    fn release(&self, n: u32, ticket: u64) -> bool {
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        if g.1.get(&n).is_some_and(|(t, _)| *t == ticket) {
            g.1.remove(&n);
            true
        } else {
            false
        }
    }
}

/// One socket's view of its device's clock, shared by its read loop (answers, stamps) and its
/// send task (`clock` messages out, the offset into waypoints). Short lock sections only.
#[derive(Debug, Clone, Default)]
struct SocketClock {
    inner: Arc<Mutex<DeviceClock>>,
}

impl SocketClock {
    fn lock(&self) -> MutexGuard<'_, DeviceClock> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The upgrade: 401, 403 (not this trolley's token), 400, 404, 409 (no map yet), 426.
pub(crate) async fn upgrade(
    State(st): State<AppState>,
    Extension(conns): Extension<Connections>,
    access: TrolleyAccess<TrolleyDevices>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let fleet = st.live.fleet()?.clone();
    let n = u32::try_from(access.trolley)
        .map_err(|_| ApiError::not_found("trolley", access.trolley))?;
    let feed = fleet.feed(n)?;
    let ws = super::accept(ws, &st.config.ws)?;
    let tasks = st.tasks.clone();
    // Taken before the upgrade: a credential ended in between gives a cancelled guard.
    let revoked = st.auth_guard(&access.principal);
    let actor = crate::http::actor::actor_of(&access.principal, &st.sessions);
    Ok(ws.on_upgrade(move |socket| {
        tasks.track_future(async move {
            let (ticket, replaced) = conns.claim(n);
            if let Err(e) = fleet.connect_device(n) {
                tracing::warn!(trolley.id = n, error = %e, "trolley socket: no such trolley");
                return;
            }
            tracing::info!(trolley.id = n, "trolley socket open");
            let Session {
                writer,
                control,
                reader,
            } = Session::new(socket, &st, replaced, revoked);
            let clock = SocketClock::default();
            let mut inbox = TrolleyInbox {
                shop: st.shop.clone(),
                actor: actor.clone(),
                fleet: fleet.clone(),
                clock: clock.clone(),
                n,
            };
            let out = Outbox {
                fleet: fleet.clone(),
                clock,
            };
            super::run(&st, reader, &mut inbox, send(writer, control, feed, out)).await;
            if conns.release(n, ticket) {
                let _ = fleet.disconnect_device(n);
            }
            tracing::info!(trolley.id = n, "trolley socket closed");
        })
    }))
}

/// What the server sends a trolley (besides its [`TrolleyEvent`]s).
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum ToTrolley<'a> {
    Waypoint(WaypointOut<'a>),
    Clock {
        /// The fleet's clock [ms since it started].
        server_ms: u64,
    },
}

/// A waypoint as the trolley gets it: protocol 2 adds the plan ahead and the clock offset.
#[derive(Debug, Serialize)]
struct WaypointOut<'a> {
    #[serde(flatten)]
    waypoint: &'a Waypoint,
    #[serde(skip_serializing_if = "Option::is_none")]
    plan: Option<&'a [PlanPoint]>,
    /// Device clock − fleet clock [ms].
    #[serde(skip_serializing_if = "Option::is_none")]
    clock_offset_ms: Option<i64>,
}

/// What the send task needs besides the socket and the trolley's feed.
struct Outbox {
    fleet: Fleet,
    clock: SocketClock,
}

impl Outbox {
    /// The waypoint message of `p` for this socket (see [`waypoint_out`]).
    fn waypoint<'a>(&self, p: &'a Planned) -> ToTrolley<'a> {
        let offset = self.clock.lock().offset_ms();
        waypoint_out(p, offset)
    }

    /// A `clock` message, noted as sent before it goes (the answer may be quick).
    fn clock(&self) -> ToTrolley<'static> {
        let server_ms = self.fleet.now_ms();
        self.clock.lock().sent(server_ms);
        ToTrolley::Clock { server_ms }
    }
}

/// The waypoint message of `p` for a socket whose device clock offset is `offset_ms`
/// (`None` until its device answers a `clock`): protocol 1 without the plan and the offset,
/// whatever the planning task made (a newer socket may speak another protocol than the one
/// the plan was made for).
fn waypoint_out(p: &Planned, offset_ms: Option<f64>) -> ToTrolley<'_> {
    ToTrolley::Waypoint(WaypointOut {
        waypoint: &p.waypoint,
        plan: offset_ms.and(p.plan.as_deref()),
        clock_offset_ms: offset_ms.map(|o| o.round() as i64),
    })
}

/// The send task: waypoints (latest wins), events in order, clocks, control.
async fn send(mut w: Writer, mut ctl: Control, mut feed: TrolleyFeed, out: Outbox) {
    let phase = TrolleyEvent::Phase(*feed.status.borrow());
    if !w.json(&phase).await {
        return;
    }
    let current = feed.planned.borrow_and_update().clone();
    if let Some(p) = current
        && !w.json(&out.waypoint(&p)).await
    {
        return;
    }
    if !w.json(&out.clock()).await {
        return;
    }
    let mut clocks = tokio::time::interval_at(Instant::now() + CLOCK_EVERY, CLOCK_EVERY);
    clocks.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        let ok = tokio::select! {
            biased;
            step = ctl.next() => match step {
                Step::Send(m) => w.send(m).await,
                Step::Close(code, why) => return w.close(code, why).await,
                Step::Stop => return,
            },
            ev = feed.events.recv() => match ev {
                Ok(ev) => w.json(&ev).await,
                Err(RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "trolley feed lagged; resending the phase");
                    let now = *feed.status.borrow();
                    w.json(&TrolleyEvent::Phase(now)).await
                }
                Err(RecvError::Closed) => return w.close(close::GOING_AWAY, "the store is shutting down").await,
            },
            changed = feed.planned.changed() => {
                if changed.is_err() {
                    return w.close(close::GOING_AWAY, "the store is shutting down").await;
                }
                let p = feed.planned.borrow_and_update().clone();
                match p {
                    Some(p) => w.json(&out.waypoint(&p)).await,
                    None => true,
                }
            }
            _ = clocks.tick() => w.json(&out.clock()).await,
        };
        if !ok {
            return;
        }
    }
}

/// What a trolley may send.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum FromTrolley {
    /// Where it is; protocol 2 stamps it with the device clock when it was measured [ms].
    Pose {
        x: Real,
        y: Real,
        heading_rad: Real,
        #[serde(default)]
        speed_mps: Real,
        #[serde(default)]
        t_ms: Option<i64>,
    },
    /// The answer to a `clock` (protocol 2): its `server_ms`, and the device clock then [ms].
    Clock { server_ms: u64, device_ms: i64 },
    /// What its sensors see.
    Obstacles { items: Vec<Seen> },
    /// A button pressed on the trolley.
    Button { button: Button },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seen {
    x: Real,
    y: Real,
    #[serde(default)]
    vx: Real,
    #[serde(default)]
    vy: Real,
    radius_m: Real,
    #[serde(default)]
    ttl_ms: Option<u64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Button {
    Checkout,
    Help,
    Collected,
    Cancel,
}

struct TrolleyInbox {
    shop: Shop,
    /// The trolley's device, as its buttons' bill events record it.
    actor: crate::domain::actor::Actor,
    fleet: Fleet,
    clock: SocketClock,
    n: u32,
}

impl Inbox for TrolleyInbox {
    async fn text(&mut self, text: &str) -> Result<(), String> {
        let msg: FromTrolley =
            serde_json::from_str(text).map_err(|e| format!("unreadable message: {e}"))?;
        match msg {
            FromTrolley::Pose {
                x,
                y,
                heading_rad,
                speed_mps,
                t_ms,
            } => {
                let pose = Pose {
                    x,
                    y,
                    heading_rad,
                    speed_mps,
                };
                let measured = t_ms.and_then(|t| {
                    let now = self.fleet.now_ms();
                    self.clock.lock().measured_ms(t, now)
                });
                self.fleet
                    .report_pose_at(self.n, pose, measured)
                    .map_err(|e| e.to_string())
            }
            FromTrolley::Clock {
                server_ms,
                device_ms,
            } => self.clock_answer(server_ms, device_ms),
            FromTrolley::Obstacles { items } => {
                let items = obstacles(&items)?;
                self.fleet
                    .report_people(obstacle_source(self.n), &items, true);
                Ok(())
            }
            FromTrolley::Button {
                button: Button::Help,
            } => self
                .fleet
                .alert(self.n, AlertKind::Help)
                .map_err(|e| e.to_string()),
            FromTrolley::Button {
                button: Button::Checkout,
            } => self.checkout().await,
            FromTrolley::Button {
                button: Button::Collected,
            } => self.collected().await,
            FromTrolley::Button {
                button: Button::Cancel,
            } => self.cancel().await,
        }
    }
}

impl TrolleyInbox {
    /// A `clock` answer: a sample of the device's clock; the first makes the socket protocol 2
    /// (its waypoints carry plans from the next tick on).
    fn clock_answer(&mut self, server_ms: u64, device_ms: i64) -> Result<(), String> {
        let now = self.fleet.now_ms();
        let (first, offset_ms) = {
            let mut c = self.clock.lock();
            let first = !c.answered();
            c.answer(server_ms, device_ms, now)
                .map_err(|e| e.to_string())?;
            (first, c.offset_ms())
        };
        if first {
            tracing::info!(
                trolley.id = self.n,
                clock.offset_ms = offset_ms,
                clock.rtt_ms = now.saturating_sub(server_ms),
                "trolley {} speaks protocol 2",
                self.n
            );
            self.fleet
                .device_takes_plans(self.n)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// The checkout button: what `POST /api/v1/trolleys/{n}/checkout` does (the same code).
    async fn checkout(&self) -> Result<(), String> {
        self.shop
            .checkout(i64::from(self.n), self.actor.clone())
            .await
            .map(|_| ())
            // The detail the REST route would answer, so both say the same.
            .map_err(|e| ApiError::from(e).to_string())
    }
}

impl TrolleyInbox {
    /// The collected button: what `POST /api/v1/trolleys/{n}/collect` does (the same code).
    async fn collected(&self) -> Result<(), String> {
        self.shop
            .collect(i64::from(self.n))
            .await
            .map(|_| ())
            .map_err(|e| ApiError::from(e).to_string())
    }
}

impl TrolleyInbox {
    /// The cancel button: what `POST /api/v1/trolleys/{n}/checkout/cancel` does (the same code).
    async fn cancel(&self) -> Result<(), String> {
        self.shop
            .cancel_checkout(i64::from(self.n), self.actor.clone())
            .await
            .map(|_| ())
            .map_err(|e| ApiError::from(e).to_string())
    }
}

/// Checks and converts an `obstacles` message.
fn obstacles(items: &[Seen]) -> Result<Vec<PersonReport>, String> {
    if items.len() > MAX_OBSTACLES {
        return Err(format!(
            "{} obstacles in one message; at most {MAX_OBSTACLES}",
            items.len()
        ));
    }
    items
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let finite = [s.x, s.y, s.vx, s.vy, s.radius_m]
                .iter()
                .all(|v| v.is_finite());
            if !finite {
                return Err(format!("obstacle {i}: every number must be finite"));
            }
            if !(s.radius_m > 0.0 && s.radius_m <= MAX_RADIUS_M) {
                return Err(format!(
                    "obstacle {i}: radius_m must be above 0 and at most {MAX_RADIUS_M}"
                ));
            }
            let ttl_ms = s.ttl_ms.unwrap_or(DEFAULT_TTL_MS);
            if ttl_ms == 0 || ttl_ms > MAX_TTL_MS {
                return Err(format!(
                    "obstacle {i}: ttl_ms must be from 1 to {MAX_TTL_MS}"
                ));
            }
            Ok(PersonReport {
                x: s.x,
                y: s.y,
                vx: s.vx,
                vy: s.vy,
                radius_m: s.radius_m,
                ttl_ms,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_parse_or_are_refused_with_a_reason() {
        let ok = [
            r#"{"type":"pose","x":1,"y":2,"heading_rad":0.5,"speed_mps":0.3}"#,
            r#"{"type":"pose","x":1,"y":2,"heading_rad":0}"#,
            r#"{"type":"obstacles","items":[{"x":1,"y":2,"vx":0,"vy":0,"radius_m":0.3}]}"#,
            r#"{"type":"button","button":"checkout"}"#,
            r#"{"type":"button","button":"help"}"#,
            r#"{"type":"button","button":"collected"}"#,
            r#"{"type":"button","button":"cancel"}"#,
            r#"{"type":"pose","x":1,"y":2,"heading_rad":0.5,"speed_mps":0.3,"t_ms":988790}"#,
            r#"{"type":"pose","x":1,"y":2,"heading_rad":0,"t_ms":-5}"#,
            r#"{"type":"clock","server_ms":1200,"device_ms":988856}"#,
            r#"{"type":"clock","server_ms":0,"device_ms":-3600000}"#,
        ];
        for m in ok {
            assert!(serde_json::from_str::<FromTrolley>(m).is_ok(), "{m}");
        }
        let bad = [
            r#"{"type":"pose","x":"a","y":2,"heading_rad":0}"#,
            r#"{"type":"teleport"}"#,
            r#"{"type":"button","button":"self_destruct"}"#,
            r#"{"type":"pose","x":1,"y":2,"heading_rad":0,"extra":1}"#,
            r#"{"type":"pose","x":1,"y":2,"heading_rad":0,"t_ms":"soon"}"#,
            r#"{"type":"pose","x":1,"y":2,"heading_rad":0,"t_ms":1.5}"#,
            r#"{"type":"clock","server_ms":1200}"#,
            r#"{"type":"clock","server_ms":-1,"device_ms":5}"#,
            r#"{"type":"clock","server_ms":1200,"device_ms":5,"rtt_ms":1}"#,
            "[]",
        ];
        for m in bad {
            assert!(serde_json::from_str::<FromTrolley>(m).is_err(), "{m}");
        }
    }

    /// What the inbox does with a text frame before it touches the fleet: parse, and for
    /// `obstacles` check. Either a clear refusal or values the fleet can take.
    fn take(text: &str) -> Result<(), String> {
        let msg: FromTrolley =
            serde_json::from_str(text).map_err(|e| format!("unreadable message: {e}"))?;
        if let FromTrolley::Obstacles { items } = msg {
            for p in obstacles(&items)? {
                assert!(
                    [p.x, p.y, p.vx, p.vy, p.radius_m]
                        .iter()
                        .all(|v| v.is_finite()),
                    "{text}"
                );
                assert!(
                    p.radius_m > 0.0 && p.ttl_ms > 0 && p.ttl_ms <= MAX_TTL_MS,
                    "{text}"
                );
            }
        }
        Ok(())
    }

    const VALID: [&str; 7] = [
        r#"{"type":"pose","x":1.5,"y":2,"heading_rad":0.5,"speed_mps":0.3}"#,
        r#"{"type":"pose","x":1.5,"y":2,"heading_rad":0.5,"speed_mps":0.3,"t_ms":988790}"#,
        r#"{"type":"clock","server_ms":1200,"device_ms":988856}"#,
        r#"{"type":"obstacles","items":[{"x":1,"y":2,"vx":0.5,"vy":0,"radius_m":0.3,"ttl_ms":800}]}"#,
        r#"{"type":"obstacles","items":[]}"#,
        r#"{"type":"button","button":"checkout"}"#,
        r#"{"type":"button","button":"help"}"#,
    ];

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(512))]

        /// Any text: a refusal with a reason, never a panic.
        #[test]
        fn any_text_is_taken_or_refused(text in ".{0,300}") {
            if let Err(e) = take(&text) {
                proptest::prop_assert!(!e.is_empty());
            }
        }

        /// Valid messages with one byte range replaced by arbitrary text (numbers, nesting,
        /// huge exponents, broken quoting): a refusal with a reason, never a panic.
        #[test]
        fn mutated_messages_are_taken_or_refused(
            which in 0usize..VALID.len(),
            at in 0usize..120,
            len in 0usize..12,
            with in r#"[-+0-9eE.\[\]{}",:a-z ]{0,16}|1e999|-1e39|NaN|null|true"#,
        ) {
            let base = VALID[which];
            let at = at.min(base.len());
            let end = (at + len).min(base.len());
            let text = format!("{}{}{}", &base[..at], with, &base[end..]);
            if let Err(e) = take(&text) {
                proptest::prop_assert!(!e.is_empty());
            }
        }
    }

    #[test]
    fn waypoints_carry_the_plan_and_the_offset_only_in_protocol_2() {
        let planned = Planned {
            waypoint: Waypoint {
                seq: 12,
                t_ms: 1_200,
                t_us: 1_765_629_000_123_456,
                x: 10.5,
                y: 3.25,
                speed_mps: 1.0,
                mode: crate::runtime::fleet::DriveMode::Moving,
            },
            plan: Some(Arc::from(vec![
                PlanPoint {
                    t_ms: 1_300,
                    x: 10.5,
                    y: 3.25,
                },
                PlanPoint {
                    t_ms: 1_400,
                    x: 10.75,
                    y: 3.25,
                },
            ])),
        };
        let v1 = serde_json::to_value(waypoint_out(&planned, None)).unwrap();
        let today = serde_json::json!({"type": "waypoint", "seq": 12, "t_ms": 1200,
            "t_us": 1_765_629_000_123_456u64, "x": 10.5, "y": 3.25, "speed_mps": 1.0,
            "mode": "moving"});
        assert_eq!(v1, today, "protocol 1: exactly today's waypoint");
        let text = serde_json::to_string(&waypoint_out(&planned, Some(987_653.6))).unwrap();
        assert!(text.starts_with(r#"{"type":"waypoint","#), "{text}");
        let v2: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v2["clock_offset_ms"], 987_654);
        assert_eq!(
            v2["plan"],
            serde_json::json!([{"t_ms": 1300, "x": 10.5, "y": 3.25}, {"t_ms": 1400, "x": 10.75, "y": 3.25}])
        );
        // Protocol 2 before the planning task has made a plan: the offset alone.
        let bare = Planned {
            plan: None,
            ..planned.clone()
        };
        let v = serde_json::to_value(waypoint_out(&bare, Some(-4.0))).unwrap();
        assert_eq!(
            (v["clock_offset_ms"].as_i64(), v.get("plan")),
            (Some(-4), None)
        );
        let clock = serde_json::to_value(ToTrolley::Clock { server_ms: 4_242 }).unwrap();
        assert_eq!(
            clock,
            serde_json::json!({"type": "clock", "server_ms": 4242})
        );
    }

    #[test]
    fn obstacles_are_bounded() {
        let one = |r: Real, ttl: Option<u64>| Seen {
            x: 1.0,
            y: 1.0,
            vx: 0.0,
            vy: 0.0,
            radius_m: r,
            ttl_ms: ttl,
        };
        assert_eq!(
            obstacles(&[one(0.3, None)]).unwrap()[0].ttl_ms,
            DEFAULT_TTL_MS
        );
        assert!(obstacles(&[one(0.0, None)]).is_err());
        assert!(obstacles(&[one(Real::NAN, None)]).is_err());
        assert!(obstacles(&[one(0.3, Some(MAX_TTL_MS + 1))]).is_err());
        let many: Vec<Seen> = (0..=MAX_OBSTACLES).map(|_| one(0.3, None)).collect();
        assert!(obstacles(&many).is_err());
    }

    #[test]
    fn a_newer_socket_takes_the_trolley_over() {
        let c = Connections::default();
        let (a, ta) = c.claim(3);
        let (b, tb) = c.claim(3);
        assert!(ta.is_cancelled() && !tb.is_cancelled());
        assert!(
            !c.release(3, a),
            "the older socket must not disconnect the device"
        );
        assert!(c.release(3, b));
    }
}
