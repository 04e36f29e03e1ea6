//! WebSockets: the trolley's own socket ([`trolley`]), the cashier dashboard ([`dashboard`]) and
//! the customer display board ([`display`]). Every message is a JSON text frame with a `type`;
//! api.yaml documents each one with an example.
//!
//! What every socket shares lives here:
//! * the upgrade: auth and path checks run first (401, 403, 404, 409 as problem+json), then the
//!   upgrade itself (a plain GET is answered 426); a browser `Origin` must be this server's or
//!   one of `TILLWAY_ALLOWED_ORIGINS` (the `security::check_origin` layer, before any handler);
//! * one send task per socket ([`Control`] + [`Writer`]): the fleet's `watch` and `broadcast`
//!   channels never wait for a client, so a slow client only ever delays itself; every write has
//!   a timeout, after which the client is dropped;
//! * the read loop ([`read_loop`]): a message size limit (close 1009), a rate limit (token bucket
//!   per socket, close 1008), `{"type":"error","detail"}` for a message it cannot use;
//! * keepalive: a ping every `TILLWAY_WS_PING_MS`; a client silent for two intervals is dropped;
//! * shutdown: the server's shutdown closes every socket with 1001; the tasks are on the
//!   server's [`TaskTracker`](tokio_util::task::TaskTracker), so shutdown waits for them.
//!
//! Close codes: 1000 normal, 1001 shutdown or no pong, 1008 too many messages, 1009 a message
//! too large, 4401 the caller's token or session ended, 4409 a newer socket of the same trolley.

pub mod dashboard;
pub mod display;
pub mod trolley;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use axum::extract::ws::{
    CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade,
    rejection::WebSocketUpgradeRejection,
};
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Extension, Router};
use futures::stream::{SplitSink, SplitStream};
use futures::{SinkExt as _, StreamExt as _};
use serde::Serialize;
use tokio::sync::mpsc;
use tokio::time::{Instant, MissedTickBehavior};
use tokio_util::sync::CancellationToken;

use crate::config::WsConfig;
use crate::http::error::ApiError;
use crate::state::AppState;

/// Close codes this server sends.
pub mod close {
    /// The client closed, or the server ended the conversation normally.
    pub const NORMAL: u16 = 1000;
    /// The server is shutting down, or the client stopped answering pings.
    pub const GOING_AWAY: u16 = 1001;
    /// The client sent more messages per second than allowed.
    pub const POLICY: u16 = 1008;
    /// The client sent a message larger than allowed.
    pub const TOO_BIG: u16 = 1009;
    /// The caller's token was revoked or rotated, or its session ended.
    pub const REVOKED: u16 = 4401;
    /// A newer socket of the same trolley took over.
    pub const REPLACED: u16 = 4409;
}

/// A write slower than this drops the client: it is not reading.
const SEND_TIMEOUT: Duration = Duration::from_secs(10);

/// Replies (errors) waiting for the send task; more are dropped, the client is over its rate.
const OUT_CAPACITY: usize = 16;

/// The WebSocket routes.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/trolleys/{n}/ws", get(trolley::upgrade))
        .route("/api/v1/dashboard/ws", get(dashboard::upgrade))
        .route("/api/v1/display/ws", get(display::upgrade))
        .layer(Extension(trolley::Connections::default()))
}

/// The upgrade itself, after every other check: 426 for a request that is not a WebSocket
/// handshake. (A browser page of another origin was refused 403 before the handler, by
/// `security::check_origin`: cross-site WebSocket hijacking, since a cookie travels with the
/// handshake whatever page opens it; `TILLWAY_ALLOWED_ORIGINS` widens it.)
pub(crate) fn accept(
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
    cfg: &WsConfig,
) -> Result<WebSocketUpgrade, ApiError> {
    let ws = ws.map_err(|r| ApiError::Rejected {
        status: StatusCode::UPGRADE_REQUIRED,
        detail: format!(
            "this route speaks WebSocket only (send an Upgrade: websocket handshake): {}",
            r.body_text()
        ),
    })?;
    Ok(ws
        .max_message_size(cfg.max_message_bytes)
        .max_frame_size(cfg.max_message_bytes))
}

/// What the read loop asks the send task to do.
#[derive(Debug)]
pub(crate) enum Out {
    /// Send this text frame.
    Text(String),
    /// Close with this code and reason, then stop.
    Close(u16, &'static str),
}

/// The `{"type":"error","detail"}` reply.
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename = "error")]
struct ErrorReply<'a> {
    detail: &'a str,
}

/// The writing half of a socket, owned by its send task.
pub(crate) struct Writer {
    sink: SplitSink<WebSocket, Message>,
}

impl Writer {
    /// Sends one frame; `false` when the client is gone or too slow (then stop).
    pub(crate) async fn send(&mut self, m: Message) -> bool {
        matches!(
            tokio::time::timeout(SEND_TIMEOUT, self.sink.send(m)).await,
            Ok(Ok(()))
        )
    }

    /// Sends `v` as JSON text.
    pub(crate) async fn json<T: Serialize>(&mut self, v: &T) -> bool {
        match serde_json::to_string(v) {
            Ok(s) => self.send(Message::Text(s.into())).await,
            Err(e) => {
                tracing::error!(error = %e, "a WebSocket message did not serialize");
                false
            }
        }
    }

    /// Sends a close frame and flushes; the client answers it and the connection ends.
    pub(crate) async fn close(mut self, code: u16, reason: &'static str) {
        let frame = CloseFrame {
            code,
            reason: Utf8Bytes::from_static(reason),
        };
        let _ = self.send(Message::Close(Some(frame))).await;
        let _ = tokio::time::timeout(SEND_TIMEOUT, self.sink.close()).await;
    }
}

/// When the client was last heard from (any frame) [ms since the socket opened].
#[derive(Debug, Clone)]
pub(crate) struct Heard {
    opened: Instant,
    last_ms: Arc<AtomicU64>,
}

impl Heard {
    fn new() -> Self {
        Self {
            opened: Instant::now(),
            last_ms: Arc::default(),
        }
    }

    fn touch(&self) {
        let ms = self.opened.elapsed().as_millis() as u64;
        self.last_ms.store(ms, Ordering::Relaxed);
    }

    fn silent_for(&self) -> Duration {
        let now = self.opened.elapsed().as_millis() as u64;
        Duration::from_millis(now.saturating_sub(self.last_ms.load(Ordering::Relaxed)))
    }
}

/// What every send task listens to besides its own feed: replies from the read loop, the end
/// of the read loop, the server's shutdown, the caller's credentials, the keepalive.
pub(crate) struct Control {
    out: mpsc::Receiver<Out>,
    /// Cancelled when the read loop ends (the client closed or broke the rules).
    ended: CancellationToken,
    shutdown: CancellationToken,
    /// Cancelled when the caller's token or session ends (close 4401).
    revoked: CancellationToken,
    /// Cancelled when a newer socket takes over (close 4409).
    replaced: CancellationToken,
    ping: tokio::time::Interval,
    ping_every: Duration,
    heard: Heard,
}

/// What [`Control::next`] says the send task must do.
pub(crate) enum Step {
    /// Send this frame and go on.
    Send(Message),
    /// Close with this code and reason, then stop.
    Close(u16, &'static str),
    /// Stop without a close frame (the client is gone).
    Stop,
}

impl Control {
    /// The next thing to do. Cancel-safe: use it as one `select!` arm.
    pub(crate) async fn next(&mut self) -> Step {
        tokio::select! {
            biased;
            () = self.shutdown.cancelled() => Step::Close(close::GOING_AWAY, "the server is shutting down"),
            () = self.revoked.cancelled() => Step::Close(close::REVOKED, "your token or session has ended"),
            () = self.replaced.cancelled() => Step::Close(close::REPLACED, "a newer connection of this trolley took over"),
            out = self.out.recv() => match out {
                Some(Out::Text(s)) => Step::Send(Message::Text(s.into())),
                Some(Out::Close(code, why)) => Step::Close(code, why),
                None => Step::Stop,
            },
            () = self.ended.cancelled() => Step::Stop,
            _ = self.ping.tick() => {
                if self.heard.silent_for() > self.ping_every * 2 {
                    Step::Close(close::GOING_AWAY, "no pong")
                } else {
                    Step::Send(Message::Ping(Default::default()))
                }
            }
        }
    }
}

/// One socket cut in its halves, with the channels between them.
pub(crate) struct Session {
    /// The writing half, for the send task.
    pub writer: Writer,
    /// Its control, for the send task.
    pub control: Control,
    /// The reading half, for [`read_loop`].
    pub reader: Reader,
}

/// The reading half of a socket with its limits.
pub(crate) struct Reader {
    stream: SplitStream<WebSocket>,
    out: mpsc::Sender<Out>,
    ended: CancellationToken,
    heard: Heard,
    bucket: Bucket,
}

impl Session {
    /// Splits `socket`; `replaced` closes it with 4409 when cancelled.
    pub(crate) fn new(
        socket: WebSocket,
        st: &AppState,
        replaced: CancellationToken,
        revoked: CancellationToken,
    ) -> Self {
        let cfg = st.config.ws;
        let (sink, stream) = socket.split();
        let (out_tx, out_rx) = mpsc::channel(OUT_CAPACITY);
        let ended = CancellationToken::new();
        let heard = Heard::new();
        let every = Duration::from_millis(cfg.ping_ms.max(1));
        let mut ping = tokio::time::interval_at(Instant::now() + every, every);
        ping.set_missed_tick_behavior(MissedTickBehavior::Delay);
        Self {
            writer: Writer { sink },
            control: Control {
                out: out_rx,
                ended: ended.clone(),
                shutdown: st.shutdown.clone(),
                revoked,
                replaced,
                ping,
                ping_every: every,
                heard: heard.clone(),
            },
            reader: Reader {
                stream,
                out: out_tx,
                ended,
                heard,
                bucket: Bucket::new(cfg.messages_per_s),
            },
        }
    }
}

/// What a socket does with the text messages its client sends.
pub(crate) trait Inbox: Send {
    /// Handles one message; `Err(detail)` is answered `{"type":"error","detail"}`.
    fn text(&mut self, text: &str) -> impl Future<Output = Result<(), String>> + Send;
}

/// Whether a read error is tungstenite's "message too long" (axum hides the error type; its
/// text is the only handle, see `tungstenite::error::CapacityError`).
fn too_long(e: &axum::Error) -> bool {
    let s = e.to_string();
    s.contains("Message too long") || s.contains("Space limit exceeded")
}

/// Reads until the client closes, breaks a limit or the send task stops; then ends the send
/// task's control (so it stops too).
pub(crate) async fn read_loop(mut r: Reader, inbox: &mut impl Inbox) {
    loop {
        let msg = tokio::select! {
            () = r.ended.cancelled() => break,
            m = r.stream.next() => m,
        };
        let msg = match msg {
            None => break,
            Some(Err(e)) => {
                if too_long(&e) {
                    let _ = r
                        .out
                        .send(Out::Close(close::TOO_BIG, "message too large"))
                        .await;
                }
                break;
            }
            Some(Ok(m)) => m,
        };
        r.heard.touch();
        let text = match msg {
            Message::Close(_) => break,
            Message::Pong(_) => continue,
            Message::Ping(_) | Message::Text(_) | Message::Binary(_) if !r.bucket.take() => {
                let _ = r
                    .out
                    .send(Out::Close(close::POLICY, "too many messages per second"))
                    .await;
                // The send task takes queued replies before it notices the end: it closes.
                break;
            }
            Message::Ping(_) => continue,
            Message::Binary(_) => Err("binary frames are not accepted: send JSON text".to_owned()),
            Message::Text(t) => inbox.text(t.as_str()).await,
        };
        if let Err(detail) = text {
            let reply = serde_json::to_string(&ErrorReply { detail: &detail })
                .unwrap_or_else(|_| r#"{"type":"error","detail":"bad message"}"#.into());
            // A client sending faster than its replies drain loses replies, not the socket.
            let _ = r.out.try_send(Out::Text(reply));
        }
    }
    r.ended.cancel();
}

/// Runs `send` (the socket's send task) on the server's task tracker and the read loop here;
/// returns when both are done.
pub(crate) async fn run<F>(st: &AppState, reader: Reader, inbox: &mut impl Inbox, send: F)
where
    F: Future<Output = ()> + Send + 'static,
{
    let ended = reader.ended.clone();
    let sender = st.tasks.spawn(async move {
        send.await;
        // The send task stopped (shutdown, a close, a dead client): stop reading too.
        ended.cancel();
    });
    read_loop(reader, inbox).await;
    let _ = sender.await;
}

/// A token bucket: `rate` per second, bursts of `2 × rate`.
#[derive(Debug)]
struct Bucket {
    tokens: f64,
    rate: f64,
    burst: f64,
    at: Instant,
}

impl Bucket {
    fn new(rate: u32) -> Self {
        let rate = f64::from(rate.max(1));
        Self {
            tokens: rate * 2.0,
            rate,
            burst: rate * 2.0,
            at: Instant::now(),
        }
    }

    fn take(&mut self) -> bool {
        let now = Instant::now();
        let dt = now.saturating_duration_since(self.at).as_secs_f64();
        self.at = now;
        self.tokens = (self.tokens + dt * self.rate).min(self.burst);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(start_paused = true)]
    async fn bucket_allows_bursts_of_twice_the_rate_then_refills() {
        let mut b = Bucket::new(10);
        assert_eq!((0..30).filter(|_| b.take()).count(), 20);
        tokio::time::advance(Duration::from_millis(500)).await;
        assert_eq!((0..30).filter(|_| b.take()).count(), 5);
    }
}
