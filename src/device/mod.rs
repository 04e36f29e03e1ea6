//! A physical trolley simulator: a client that drives like a real trolley over the trolley
//! WebSocket (`GET /api/v1/trolleys/{n}/ws`) and tells whoever runs it where it TRULY is
//! (issue 11). The integration tests run many of them against the real server and measure
//! safety on their true positions; `tillway device` runs one against any server.
//!
//! * [`body`] — PURE: the true position and velocity, the limits, and the controller that tracks
//!   the server's timed plan within them.
//! * [`link`] — PURE: pose period, noise, drops, the lag queue, the disconnect schedule.
//! * [`protocol`] — PURE: the socket's messages in protocols 1 and 2, and the clock arithmetic.
//! * [`driver`] — PURE: what the trolley does with each message and each instant, and what it
//!   counts.
//! * [`args`] — the command line of `tillway device`.
//! * this file — the IO edge, and the only one: the socket (connect, read, write, reconnect),
//!   the wall clock, and the [`DeviceHandle`] the caller holds.
//!
//! The device knows the server only by its messages: it imports nothing of `runtime`, `http`
//! or `db`, so what it does is what any other trolley could do.
//!
//! # The loop
//! One task per device. Every physics step (10 ms of wall time) it runs the body up to now,
//! hands the poses that are due to the socket, and publishes the true samples; a text frame goes
//! to the driver and its answers back out. Writes go through a small queue to a writer task with
//! a timeout, so a slow socket never holds the physics up.
//!
//! A simulated connection loss stops reading and writing the socket but leaves the TCP
//! connection open, as a Wi-Fi drop does: the server hears nothing until the device opens a new
//! socket, which takes the trolley over (the old one is closed with 4409). Rejected: closing the
//! socket cleanly, which would tell the server at once and make it simulate the trolley itself
//! for the length of the loss, which no Wi-Fi drop does.

pub mod args;
pub mod body;
pub mod driver;
pub mod link;
pub mod protocol;

use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::stream::SplitStream;
use futures::{SinkExt as _, StreamExt as _};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, MissedTickBehavior, interval, timeout};
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};
use tokio_util::sync::CancellationToken;
use tokio_util::task::AbortOnDropHandle;

pub use driver::{ConfigError, Counters, Driver, DriverConfig, TrueSample};
pub use protocol::{Button, PhaseView, Protocol};

/// Longest wait for a handshake (or for reading the start pose).
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// Longest wait for one write; the socket is given up after it (the server's is 10 s too).
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(10);
/// First wait before a new socket after a close or a failed attempt [ms]; doubles each time.
pub const MIN_BACKOFF_MS: u64 = 250;
/// Longest wait between attempts [ms].
pub const MAX_BACKOFF_MS: u64 = 5_000;
/// Messages queued for the writer before more are counted as lost.
const SEND_QUEUE: usize = 64;

/// Where and as whom the device connects, and what it is.
#[derive(Clone)]
pub struct DeviceConfig {
    /// The server's base URL, `http://host:port` (`https://` needs a TLS build of
    /// tokio-tungstenite, which this crate does not have).
    pub server: String,
    /// The trolley's number.
    pub trolley: u32,
    /// That trolley's token (`tw_…`).
    pub token: String,
    /// Body, link, protocol, clock, seed.
    pub driver: DriverConfig,
    /// Where it stands at the start [m]; `None`: where the server says (`GET
    /// /api/v1/trolleys/{n}`, its `pose`).
    pub start: Option<[f64; 2]>,
    /// Time zero of the true clock (`TrueSample::t_ms`); `None`: when it is spawned. Give every
    /// device of a test the same one to compare their trajectories.
    pub epoch: Option<Instant>,
    /// True samples kept, newest last [samples] (default 6000: a minute at 10 ms).
    pub history_len: usize,
}

impl DeviceConfig {
    /// A device for trolley `trolley` at `server` with every other setting at its default.
    pub fn new(server: impl Into<String>, trolley: u32, token: impl Into<String>) -> Self {
        Self {
            server: server.into(),
            trolley,
            token: token.into(),
            driver: DriverConfig::default(),
            start: None,
            epoch: None,
            history_len: 6_000,
        }
    }
}

impl std::fmt::Debug for DeviceConfig {
    // The token is a secret: never in a log.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DeviceConfig")
            .field("server", &self.server)
            .field("trolley", &self.trolley)
            .field("driver", &self.driver)
            .field("start", &self.start)
            .field("history_len", &self.history_len)
            .finish_non_exhaustive()
    }
}

/// Why a device could not start.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// A body or link setting.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The server URL.
    #[error("server URL `{0}` must start with http:// or https://")]
    Url(String),
    /// The start pose could not be read from the server.
    #[error("reading trolley {trolley}'s pose from the server: {why}")]
    Start {
        /// The trolley.
        trolley: u32,
        /// Why.
        why: String,
    },
}

/// What the device knows of its trip and its link.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Status {
    /// Whether a socket is open.
    pub connected: bool,
    /// Whether the server told it to stop (and not yet to resume).
    pub stopped: bool,
    /// Its trip, as the last `phase` message said.
    pub phase: Option<PhaseView>,
    /// The till it was last called to.
    pub called: Option<u64>,
    /// The last `error` the server sent, or why the last connection failed.
    pub last_error: Option<String>,
    /// The last waypoint the server sent, as it came: in protocol 2 with the server's plan
    /// and its estimate of the device's clock offset.
    pub waypoint: Option<protocol::WaypointMsg>,
}

/// What the task shares with the handle. Locked for a copy at a time only.
#[derive(Debug)]
struct Shared {
    history: VecDeque<TrueSample>,
    history_len: usize,
    counters: Counters,
    status: Status,
}

/// A running simulated trolley. Dropping it stops the device (its socket dies with the task).
#[derive(Debug)]
pub struct DeviceHandle {
    trolley: u32,
    epoch: Instant,
    latest: watch::Receiver<TrueSample>,
    shared: Arc<Mutex<Shared>>,
    /// Buttons pressed, to the task.
    presses: mpsc::UnboundedSender<Button>,
    stop: CancellationToken,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl DeviceHandle {
    /// Starts a device: checks its settings, finds its start (from the server when not given),
    /// and spawns its task, which connects and keeps reconnecting until [`DeviceHandle::stop`].
    pub async fn spawn(cfg: DeviceConfig) -> Result<Self, DeviceError> {
        let url = socket_url(&cfg.server, cfg.trolley)?;
        // Bad settings fail here, before anything goes over the network.
        cfg.driver.body.validate().map_err(ConfigError::from)?;
        cfg.driver.link.validate().map_err(ConfigError::from)?;
        let start = match cfg.start {
            Some(p) => p,
            None => fetch_start(&cfg.server, cfg.trolley, &cfg.token)
                .await
                .map_err(|why| DeviceError::Start {
                    trolley: cfg.trolley,
                    why,
                })?,
        };
        let epoch = cfg.epoch.unwrap_or_else(Instant::now);
        let driver = Driver::new(
            cfg.driver,
            body::Vec2::new(start[0], start[1]),
            since_ms(epoch),
        )?;
        let (latest_tx, latest) = watch::channel(driver.latest());
        let shared = Arc::new(Mutex::new(Shared {
            history: VecDeque::with_capacity(cfg.history_len.min(100_000)),
            history_len: cfg.history_len.max(1),
            counters: driver.counters(),
            status: Status::default(),
        }));
        let stop = CancellationToken::new();
        let (presses, pressed) = mpsc::unbounded_channel();
        let task = Task {
            driver,
            pressed,
            url,
            token: cfg.token,
            epoch,
            shared: shared.clone(),
            latest: latest_tx,
            stop: stop.clone(),
        };
        let span = tracing::info_span!("device", trolley.id = cfg.trolley);
        let task = tokio::spawn(tracing::Instrument::instrument(task.run(), span));
        Ok(Self {
            trolley: cfg.trolley,
            epoch,
            latest,
            shared,
            presses,
            stop,
            task: Some(task),
        })
    }

    /// Presses a button on the trolley: its `button` message goes out on the socket at the next
    /// physics step (or, with no socket open, on the next one that opens).
    pub fn press(&self, button: Button) {
        // The task ends only with the handle or `stop`; a press after that goes nowhere.
        let _ = self.presses.send(button);
    }

    /// The trolley it drives.
    pub fn trolley(&self) -> u32 {
        self.trolley
    }

    /// Time zero of its true clock.
    pub fn epoch(&self) -> Instant {
        self.epoch
    }

    /// The true clock now [ms since the epoch].
    pub fn now_ms(&self) -> u64 {
        since_ms(self.epoch)
    }

    /// Its true state as of its last physics step (at most one step old).
    pub fn latest(&self) -> TrueSample {
        *self.latest.borrow()
    }

    /// A receiver of its true state, changed every physics step.
    pub fn subscribe(&self) -> watch::Receiver<TrueSample> {
        self.latest.clone()
    }

    /// Its true trajectory, one sample per physics step, oldest first (the last
    /// `history_len`).
    pub fn truth(&self) -> Vec<TrueSample> {
        self.lock().history.iter().copied().collect()
    }

    /// The samples of its true trajectory later than `t_ms`, oldest first.
    pub fn truth_since(&self, t_ms: u64) -> Vec<TrueSample> {
        let g = self.lock();
        let from = g.history.partition_point(|s| s.t_ms <= t_ms);
        g.history.range(from..).copied().collect()
    }

    /// What it counted so far.
    pub fn counters(&self) -> Counters {
        self.lock().counters
    }

    /// What it knows of its trip and its link.
    pub fn status(&self) -> Status {
        self.lock().status.clone()
    }

    /// Stops the device: closes its socket (1000) and waits for its task (at most 2 s).
    pub async fn stop(mut self) {
        self.stop.cancel();
        if let Some(task) = self.task.take() {
            let _ = timeout(Duration::from_secs(2), task).await;
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Drop for DeviceHandle {
    fn drop(&mut self) {
        self.stop.cancel();
    }
}

/// Runs `tillway device`: drives one trolley until Ctrl-C, printing one JSON line per
/// `--print-every-ms` on stdout (its true pose and its counters; logs go to stderr).
pub fn run(args: args::DeviceArgs) -> anyhow::Result<ExitCode> {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("tillway=info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let device = DeviceHandle::spawn(args.config()).await?;
        let mut every = interval(Duration::from_millis(args.print_every_ms.max(1)));
        let ctrl_c = tokio::signal::ctrl_c();
        tokio::pin!(ctrl_c);
        loop {
            tokio::select! {
                _ = &mut ctrl_c => break,
                _ = every.tick() => println!("{}", report_line(&device)),
            }
        }
        println!("{}", report_line(&device));
        device.stop().await;
        Ok(ExitCode::SUCCESS)
    })
}

/// One line of `tillway device`: the true pose (to the millimetre) and the counters.
fn report_line(device: &DeviceHandle) -> String {
    let s = device.latest();
    let st = device.status();
    let mm = |v: f64| (v * 1_000.0).round() / 1_000.0;
    serde_json::json!({
        "trolley": device.trolley(),
        "t_ms": s.t_ms,
        "x": mm(s.x),
        "y": mm(s.y),
        "vx": mm(s.vx),
        "vy": mm(s.vy),
        "speed_mps": mm(s.speed_mps()),
        "connected": st.connected,
        "stopped": st.stopped,
        "phase": st.phase.as_ref().and_then(|p| p.phase.clone()),
        "till": st.phase.as_ref().and_then(|p| p.till),
        "last_error": st.last_error,
        "counters": device.counters(),
    })
    .to_string()
}

/// Milliseconds since `epoch` (0 before it).
fn since_ms(epoch: Instant) -> u64 {
    Instant::now().saturating_duration_since(epoch).as_millis() as u64
}

/// The trolley socket's URL for a server's base URL.
///
/// ```
/// use tillway::device::socket_url;
/// assert_eq!(socket_url("http://127.0.0.1:8080/", 3).unwrap(),
///            "ws://127.0.0.1:8080/api/v1/trolleys/3/ws");
/// assert!(socket_url("ftp://x", 3).is_err());
/// ```
pub fn socket_url(server: &str, trolley: u32) -> Result<String, DeviceError> {
    let base = server.trim_end_matches('/');
    let (scheme, rest) = if let Some(rest) = base.strip_prefix("http://") {
        ("ws://", rest)
    } else if let Some(rest) = base.strip_prefix("https://") {
        ("wss://", rest)
    } else {
        return Err(DeviceError::Url(server.to_owned()));
    };
    Ok(format!("{scheme}{rest}/api/v1/trolleys/{trolley}/ws"))
}

/// Where the server has trolley `n` now: `pose` of `GET /api/v1/trolleys/{n}` [m].
async fn fetch_start(server: &str, n: u32, token: &str) -> Result<[f64; 2], String> {
    let url = format!("{}/api/v1/trolleys/{n}", server.trim_end_matches('/'));
    let http = reqwest::Client::builder()
        .timeout(CONNECT_TIMEOUT)
        .build()
        .map_err(|e| e.to_string())?;
    let res = http
        .get(&url)
        .bearer_auth(token)
        .send()
        .await
        .map_err(|e| e.to_string())?;
    let status = res.status();
    if !status.is_success() {
        return Err(format!("GET {url} answered {status}"));
    }
    let body: serde_json::Value = res.json().await.map_err(|e| e.to_string())?;
    match (body["pose"]["x"].as_f64(), body["pose"]["y"].as_f64()) {
        (Some(x), Some(y)) => Ok([x, y]),
        _ => Err(format!("GET {url}: no pose in {body}")),
    }
}

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;
type Connecting = Pin<Box<dyn Future<Output = Result<Ws, String>> + Send>>;

/// Opens the trolley socket with the trolley's token.
async fn connect(url: String, token: String) -> Result<Ws, String> {
    let mut req = url.into_client_request().map_err(|e| e.to_string())?;
    let auth = HeaderValue::from_str(&format!("Bearer {token}"))
        .map_err(|_| "the token is not a valid header value".to_owned())?;
    req.headers_mut().insert("authorization", auth);
    match timeout(CONNECT_TIMEOUT, tokio_tungstenite::connect_async(req)).await {
        Err(_) => Err(format!("no handshake within {CONNECT_TIMEOUT:?}")),
        Ok(Err(tungstenite::Error::Http(res))) => {
            Err(format!("the server refused the socket: {}", res.status()))
        }
        Ok(Err(e)) => Err(format!("connecting: {e}")),
        Ok(Ok((ws, _))) => Ok(ws),
    }
}

/// An open socket: its read half here, its write half in a writer task fed by a queue.
struct Conn {
    rx: SplitStream<Ws>,
    tx: mpsc::Sender<Message>,
    writer: AbortOnDropHandle<()>,
}

impl Conn {
    fn open(ws: Ws) -> Self {
        let (mut sink, rx) = ws.split();
        let (tx, mut queue) = mpsc::channel::<Message>(SEND_QUEUE);
        let writer = tokio::spawn(async move {
            while let Some(m) = queue.recv().await {
                let last = matches!(m, Message::Close(_));
                if !matches!(timeout(WRITE_TIMEOUT, sink.send(m)).await, Ok(Ok(()))) || last {
                    break;
                }
            }
        });
        Self {
            rx,
            tx,
            writer: AbortOnDropHandle::new(writer),
        }
    }

    /// Queues a text; `false` when the queue is full or the writer gone.
    fn send(&self, text: String) -> bool {
        self.tx.try_send(Message::Text(text.into())).is_ok()
    }

    /// A simulated loss: the writer stops, the read half is kept unread (the TCP connection
    /// stays open, silent) until a new socket has taken over.
    fn lose(self) -> SplitStream<Ws> {
        drop(self.writer);
        self.rx
    }

    /// A polite end: a close frame (1000), then the writer is given a moment to send it.
    async fn close(self) {
        let frame = CloseFrame {
            code: CloseCode::Normal,
            reason: "device stopped".into(),
        };
        if self.tx.try_send(Message::Close(Some(frame))).is_ok() {
            let _ = timeout(Duration::from_secs(1), self.writer).await;
        }
    }
}

/// The next message of the socket, if one is open (else never).
async fn read(conn: &mut Option<Conn>) -> Option<Result<Message, tungstenite::Error>> {
    match conn {
        Some(c) => c.rx.next().await,
        None => std::future::pending().await,
    }
}

/// The outcome of the connection attempt under way, if any (else never).
async fn connected(attempt: &mut Option<Connecting>) -> Result<Ws, String> {
    match attempt {
        Some(f) => f.await,
        None => std::future::pending().await,
    }
}

/// The device's task: the driver, and the socket it talks through.
struct Task {
    driver: Driver,
    pressed: mpsc::UnboundedReceiver<Button>,
    url: String,
    token: String,
    epoch: Instant,
    shared: Arc<Mutex<Shared>>,
    latest: watch::Sender<TrueSample>,
    stop: CancellationToken,
}

impl Task {
    async fn run(mut self) {
        let step = u64::from(self.driver.config().body.step_ms);
        let mut tick = interval(Duration::from_millis(step));
        tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut conn: Option<Conn> = None;
        // A socket lost on purpose, kept open and unread until a new one has taken over.
        let mut lost: Option<SplitStream<Ws>> = None;
        let mut attempt: Option<Connecting> = None;
        // No new socket before this [true ms]: the end of a loss, or the backoff.
        let mut not_before_ms = 0u64;
        let mut backoff_ms = MIN_BACKOFF_MS;
        loop {
            tokio::select! {
                _ = self.stop.cancelled() => break,
                Some(button) = self.pressed.recv() => self.driver.press(button),
                _ = tick.tick() => {
                    let now = since_ms(self.epoch);
                    let samples = self.driver.advance(now);
                    if let Some(until) = self.driver.loss_due(now) {
                        tracing::debug!(until_ms = until, "simulated connection loss");
                        if let Some(c) = conn.take() {
                            lost = Some(c.lose());
                            self.driver.disconnected();
                        }
                        attempt = None;
                        not_before_ms = not_before_ms.max(until);
                    }
                    for text in self.driver.outgoing(now) {
                        if !conn.as_ref().is_some_and(|c| c.send(text)) {
                            self.driver.unsent();
                        }
                    }
                    if conn.is_none() && attempt.is_none() && now >= not_before_ms {
                        attempt = Some(Box::pin(connect(self.url.clone(), self.token.clone())));
                    }
                    self.publish(&samples);
                }
                res = connected(&mut attempt) => {
                    attempt = None;
                    match res {
                        Ok(ws) => {
                            tracing::debug!("trolley socket open");
                            conn = Some(Conn::open(ws));
                            self.driver.connected();
                            backoff_ms = MIN_BACKOFF_MS;
                        }
                        Err(why) => {
                            tracing::debug!(error = %why, "trolley socket failed");
                            self.driver.connect_failed(why);
                            not_before_ms = since_ms(self.epoch) + backoff_ms;
                            backoff_ms = (backoff_ms * 2).min(MAX_BACKOFF_MS);
                        }
                    }
                }
                msg = read(&mut conn) => {
                    let now = since_ms(self.epoch);
                    match msg {
                        Some(Ok(Message::Text(text))) => {
                            // The new socket speaks: it has taken the trolley over.
                            lost = None;
                            for answer in self.driver.on_text(now, text.as_str()) {
                                if let Some(c) = conn.as_ref() {
                                    c.send(answer);
                                }
                            }
                        }
                        Some(Ok(Message::Close(frame))) => {
                            tracing::debug!(?frame, "the server closed the trolley socket");
                            conn = None;
                            self.driver.disconnected();
                            not_before_ms = now + backoff_ms;
                            backoff_ms = (backoff_ms * 2).min(MAX_BACKOFF_MS);
                        }
                        Some(Err(_)) | None => {
                            conn = None;
                            self.driver.disconnected();
                            not_before_ms = now + backoff_ms;
                            backoff_ms = (backoff_ms * 2).min(MAX_BACKOFF_MS);
                        }
                        Some(Ok(_)) => {}
                    }
                }
            }
        }
        drop(lost);
        if let Some(c) = conn.take() {
            c.close().await;
        }
        self.driver.disconnected();
        self.publish(&[]);
    }

    /// The new true samples, the counters and the status, for the handle.
    fn publish(&self, samples: &[TrueSample]) {
        let d = &self.driver;
        {
            let mut g = self.shared.lock().unwrap_or_else(|p| p.into_inner());
            for s in samples {
                if g.history.len() >= g.history_len {
                    g.history.pop_front();
                }
                g.history.push_back(*s);
            }
            g.counters = d.counters();
            g.status = Status {
                connected: d.is_connected(),
                stopped: d.is_stopped(),
                phase: d.phase().cloned(),
                called: d.called(),
                last_error: d.last_error().map(str::to_owned),
                waypoint: d.last_waypoint().cloned(),
            };
        }
        if !samples.is_empty() {
            self.latest.send_replace(d.latest());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{Value, json};
    use tokio::net::TcpListener;

    /// A stand-in for a protocol-2 server: on each socket a `clock`, then every 100 ms a waypoint
    /// whose plan drives east at 0.5 m/s from (1, 1) on the shared clock; whatever the device
    /// sends comes back as (socket number, message).
    async fn fake_server(epoch: Instant) -> (String, mpsc::UnboundedReceiver<(usize, Value)>) {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("address");
        let (seen_tx, seen) = mpsc::unbounded_channel();
        tokio::spawn(async move {
            for socket in 0.. {
                let Ok((stream, _)) = listener.accept().await else {
                    return;
                };
                let check = |req: &tungstenite::handshake::server::Request, res| {
                    assert_eq!(req.uri().path(), "/api/v1/trolleys/3/ws");
                    assert_eq!(req.headers()["authorization"], "Bearer tw_test");
                    Ok(res)
                };
                let Ok(ws) = tokio_tungstenite::accept_hdr_async(stream, check).await else {
                    continue;
                };
                let seen_tx = seen_tx.clone();
                tokio::spawn(async move {
                    let (mut tx, mut rx) = ws.split();
                    let now = || since_ms(epoch);
                    let clock = json!({"type": "clock", "server_ms": now()});
                    if tx
                        .send(Message::Text(clock.to_string().into()))
                        .await
                        .is_err()
                    {
                        return;
                    }
                    let mut tick = interval(Duration::from_millis(100));
                    let mut seq = 0;
                    loop {
                        tokio::select! {
                            _ = tick.tick() => {
                                seq += 1;
                                let t = now();
                                let at = |t: u64| 1.0 + 0.5 * t as f64 / 1_000.0;
                                let plan: Vec<Value> = (0..=15)
                                    .map(|i| json!({"t_ms": t + 100 * i, "x": at(t + 100 * i), "y": 1.0}))
                                    .collect();
                                let wp = json!({"type": "waypoint", "seq": seq, "t_ms": t,
                                    "t_us": 0, "x": at(t), "y": 1.0, "speed_mps": 0.5,
                                    "mode": "moving", "clock_offset_ms": 987_654, "plan": plan,
                                    "surprise": true});
                                if tx.send(Message::Text(wp.to_string().into())).await.is_err() {
                                    return;
                                }
                            }
                            m = rx.next() => match m {
                                Some(Ok(Message::Text(t))) => {
                                    let v: Value = serde_json::from_str(&t).expect("JSON");
                                    let _ = seen_tx.send((socket, v));
                                }
                                Some(Ok(_)) => {}
                                _ => return,
                            },
                        }
                    }
                });
            }
        });
        (format!("http://{addr}"), seen)
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn protocol_2_against_a_stand_in_server_with_losses() {
        let epoch = Instant::now();
        let (server, mut seen) = fake_server(epoch).await;
        let mut cfg = DeviceConfig::new(server, 3, "tw_test");
        cfg.start = Some([1.0, 1.0]);
        cfg.epoch = Some(epoch);
        cfg.driver.clock_offset_ms = 987_654;
        cfg.driver.link.disconnect_every_s = 1.0;
        cfg.driver.link.disconnect_ms = 200;
        let device = DeviceHandle::spawn(cfg).await.expect("spawn");
        tokio::time::sleep(Duration::from_millis(4_000)).await;
        let truth = device.truth();
        let counters = device.counters();
        device.stop().await;

        // It drove the plan: once it has caught up with its late start (from 2.5 s on), within
        // 2 cm of x = 1 + 0.5·t, whatever the losses.
        let worst = truth
            .iter()
            .filter(|s| s.t_ms >= 2_500)
            .map(|s| (s.x - (1.0 + 0.5 * s.t_ms as f64 / 1_000.0)).abs() + (s.y - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.02, "{worst} m off the plan");
        assert!(truth.windows(2).all(|w| w[1].t_ms == w[0].t_ms + 10));

        let mut sockets = std::collections::BTreeSet::new();
        let (mut poses, mut clocks) = (0, 0);
        while let Ok((socket, m)) = seen.try_recv() {
            sockets.insert(socket);
            match m["type"].as_str() {
                Some("pose") => {
                    poses += 1;
                    let t = m["t_ms"].as_i64().expect("protocol 2 stamps poses");
                    assert!(t > 987_654, "{m}");
                }
                Some("clock") => {
                    clocks += 1;
                    let skew = m["device_ms"].as_i64().unwrap() - m["server_ms"].as_i64().unwrap();
                    // The offset, plus the time the answer took on a busy test machine.
                    assert!((987_654..987_654 + 500).contains(&skew), "{m}");
                }
                _ => panic!("unexpected {m}"),
            }
        }
        assert!(poses >= 20 && clocks >= 2, "{poses} poses, {clocks} clocks");
        assert!(
            sockets.len() >= 2,
            "no new socket after a loss: {sockets:?}"
        );
        assert!(
            counters.disconnects >= 1 && counters.reconnects >= 1,
            "{counters:?}"
        );
        assert!(counters.poses_offline >= 1, "{counters:?}");
        assert_eq!(counters.unreadable, 0);
    }

    #[tokio::test]
    async fn a_server_that_is_not_there_is_retried_and_reported() {
        // A port nobody listens on (bound, then freed).
        let port = TcpListener::bind("127.0.0.1:0")
            .await
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let mut cfg = DeviceConfig::new(format!("http://127.0.0.1:{port}"), 1, "tw_x");
        cfg.start = Some([0.0, 0.0]);
        let device = DeviceHandle::spawn(cfg).await.expect("spawn");
        tokio::time::sleep(Duration::from_millis(700)).await;
        let (c, st) = (device.counters(), device.status());
        device.stop().await;
        assert!(c.connect_failures >= 2, "{c:?}");
        assert!(!st.connected && st.last_error.is_some(), "{st:?}");
        assert!(
            matches!(
                DeviceHandle::spawn(DeviceConfig::new("ws://x", 1, "t")).await,
                Err(DeviceError::Url(_))
            ),
            "a URL that is no http one"
        );
    }
}
