//! The WebSocket mode: waypoint latency from the planning task to the trolley's socket, and the
//! dashboard fan-out, with `--trolleys` trolley clients (200) and `--dashboards` dashboards (20)
//! connected to the real release server.
//!
//! Setup (through the server's own routes, outside the measured window): trolleys 21…N and a
//! trolley token for each, a cashier token, one scanned product and a checkout per trolley, so
//! every planning task has a goal. Each trolley client stands still at its own spot of the demo
//! floor (1 m grid points clear of shelves) and reports that pose twice a second; its task, which
//! takes the device's pose as the truth, plans a fresh step from it every tick, so every trolley
//! publishes a waypoint per tick (10 Hz: 2,000 waypoints/s for 200 trolleys, each fanned out to
//! every dashboard).
//!
//! Measurement: the planning task stamps each waypoint with `t_us`, µs since the Unix epoch on
//! the system clock, as it publishes it; a client takes the same clock when the frame has been
//! read off its socket. Both run on this machine, so there is no offset to correct; the figure
//! includes the client's own scheduling (the load tool runs all clients on one thread on core 1,
//! the server on core 0). Waypoints a trolley never got (latest wins: a newer one replaced it
//! before its socket was written) are counted, not timed; dashboard resyncs (`snapshot` after
//! lag) are counted too.

use std::net::SocketAddr;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Context, bail};
use futures::{SinkExt as _, StreamExt as _};
use hdrhistogram::Histogram;
use serde_json::{Value, json};
use tokio::time::Instant;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

use crate::Opts;
use crate::client::{Conn, RequestBuilder};
use crate::drive::cpu_ticks;
use crate::server::Server;
use crate::setup;

/// What one client saw in the measured window.
struct Seen {
    hist: Histogram<u64>,
    /// Waypoints replaced before they were sent (seq gaps; trolley clients only).
    skipped: u64,
    /// Fresh snapshots after lag (dashboards only).
    resyncs: u64,
    /// Frames read.
    frames: u64,
}

impl Seen {
    fn new() -> Self {
        Self {
            hist: Histogram::new_with_bounds(1, 100_000_000, 3).expect("valid bounds"),
            skipped: 0,
            resyncs: 0,
            frames: 0,
        }
    }

    fn add(&mut self, o: &Seen) {
        self.hist.add(&o.hist).expect("same bounds");
        self.skipped += o.skipped;
        self.resyncs += o.resyncs;
        self.frames += o.frames;
    }
}

fn now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// The value of the integer field `key` in a JSON text, without parsing the rest (the client
/// must not be the bottleneck).
fn int_field(text: &str, key: &str) -> Option<u64> {
    let at = text.find(key)? + key.len();
    let digits: &str = &text[at..];
    let end = digits
        .find(|c: char| !c.is_ascii_digit())
        .unwrap_or(digits.len());
    digits[..end].parse().ok()
}

/// Self-checks of the frame reader, run by `selfcheck`.
pub fn selfcheck() -> Result<(), String> {
    let wp =
        r#"{"type":"waypoint","trolley":4,"seq":12,"t_ms":1200,"t_us":1765629000123456,"x":1.0}"#;
    if int_field(wp, "\"t_us\":") != Some(1_765_629_000_123_456) {
        return Err("t_us of a waypoint frame".into());
    }
    if int_field(wp, "\"seq\":") != Some(12) || int_field(wp, "\"nope\":").is_some() {
        return Err("seq of a waypoint frame".into());
    }
    Ok(())
}

/// Spots on the demo floor 1 m apart with room for a trolley, as many as asked.
fn spots(n: usize) -> anyhow::Result<Vec<[f32; 2]>> {
    let cfg = tillway::runtime::fleet::FleetConfig::default();
    let state =
        tillway::runtime::fleet::MapState::prepare(tillway::geometry::demo_store(), 1, &cfg)
            .map_err(|e| anyhow::anyhow!("the demo map: {e}"))?;
    let (lo, hi) = (state.world.min(), state.world.max());
    let mut out = Vec::new();
    let mut y = lo.y + 1.0;
    while y < hi.y && out.len() < n {
        let mut x = lo.x + 1.0;
        while x < hi.x && out.len() < n {
            if state.world.clearance_exact(nalgebra::Point2::new(x, y)) > 0.3 {
                out.push([x, y]);
            }
            x += 1.0;
        }
        y += 1.0;
    }
    anyhow::ensure!(
        out.len() == n,
        "only {} free spots for {n} trolleys",
        out.len()
    );
    Ok(out)
}

async fn post(
    conn: &mut Conn,
    addr: SocketAddr,
    token: &str,
    path: &str,
    body: Value,
) -> anyhow::Result<Value> {
    if !conn.is_open() {
        conn.reconnect().await?;
    }
    let res = conn
        .send(&RequestBuilder::new(addr, Some(token)).post_json(path, &body))
        .await?;
    if !matches!(res.status, 200..=299) {
        bail!(
            "POST {path} answered {}: {}",
            res.status,
            setup::truncate(&res.text(), 300)
        );
    }
    Ok(serde_json::from_slice(&res.body).unwrap_or(Value::Null))
}

async fn connect(
    addr: SocketAddr,
    path: &str,
    token: &str,
) -> anyhow::Result<
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
> {
    let mut req = format!("ws://{addr}{path}").into_client_request()?;
    req.headers_mut()
        .insert("authorization", format!("Bearer {token}").parse()?);
    let (ws, _) = tokio_tungstenite::connect_async(req)
        .await
        .with_context(|| format!("connecting {path}"))?;
    Ok(ws)
}

/// Runs the mode and prints its table.
pub async fn run(opts: &Opts) -> anyhow::Result<()> {
    anyhow::ensure!(
        opts.server.exists(),
        "{} does not exist; run `cargo build --release` first",
        opts.server.display()
    );
    let trolleys = opts.trolleys.max(1);
    let places = spots(trolleys as usize)?;
    eprintln!(
        "load: ws: starting {} (core 0): {trolleys} trolleys, {} dashboards",
        opts.server.display(),
        opts.dashboards
    );
    let mut server = Server::spawn(&opts.server, &["serve"], &[], 0)?;
    server.wait_ready("/api/v1/health").await?;
    let creds = setup::read_credentials(server.dir.path()).await?;
    let addr = server.addr;
    let codes = setup::import_catalogue(addr, &creds.admin, 100).await?;
    let mut conn = Conn::connect(addr).await?;
    let cashier = post(
        &mut conn,
        addr,
        &creds.admin,
        "/api/v1/devices",
        json!({"role": "cashier"}),
    )
    .await?["token"]
        .as_str()
        .context("cashier token")?
        .to_owned();
    let mut tokens = Vec::new();
    for n in 1..=trolleys {
        if n > 20 {
            post(
                &mut conn,
                addr,
                &creds.admin,
                "/api/v1/trolleys",
                json!({"number": n}),
            )
            .await?;
        }
        let v = post(
            &mut conn,
            addr,
            &creds.admin,
            "/api/v1/devices",
            json!({"role": "trolley", "trolley": n}),
        )
        .await?;
        tokens.push(v["token"].as_str().context("trolley token")?.to_owned());
    }
    // Clients are spawned now; each measures only between `from` and `to`, set below.
    let (window_tx, window_rx) = tokio::sync::watch::channel(None::<(Instant, Instant)>);
    let mut tasks = tokio::task::JoinSet::new();
    for d in 0..opts.dashboards {
        let ws = connect(addr, "/api/v1/dashboard/ws", &cashier).await?;
        let window = window_rx.clone();
        tasks.spawn(async move { (false, d, listen(ws, None, window).await) });
    }
    for (i, token) in tokens.iter().enumerate() {
        let n = i as u32 + 1;
        let mut ws = connect(addr, &format!("/api/v1/trolleys/{n}/ws"), token).await?;
        let [x, y] = places[i];
        let pose = json!({"type": "pose", "x": x, "y": y, "heading_rad": 0.0}).to_string();
        ws.send(Message::Text(pose.clone().into())).await?;
        let window = window_rx.clone();
        tasks.spawn(async move { (true, i, listen(ws, Some(pose), window).await) });
        // Something to pay for, then checkout: the planning task gets its goal.
        let code = &codes[i % codes.len()];
        post(
            &mut conn,
            addr,
            &cashier,
            &format!("/api/v1/trolleys/{n}/bill/scans"),
            json!({"scan_id": format!("ws-{n}"), "code": code}),
        )
        .await?;
        post(
            &mut conn,
            addr,
            &cashier,
            &format!("/api/v1/trolleys/{n}/checkout"),
            json!({}),
        )
        .await?;
    }
    server.check_alive()?;
    let timing = opts.timing();
    let from = Instant::now() + timing.warmup;
    let to = from + timing.duration;
    window_tx.send_replace(Some((from, to)));
    tokio::time::sleep_until(from).await;
    let pid = server.pid().to_string();
    let me = std::process::id().to_string();
    let (s0, l0) = (cpu_ticks(&pid), cpu_ticks(&me));
    tokio::time::sleep_until(to).await;
    let (s1, l1) = (cpu_ticks(&pid), cpu_ticks(&me));
    let mut trolley = Seen::new();
    let mut dash = Seen::new();
    let mut failures = Vec::new();
    while let Some(r) = tasks.join_next().await {
        match r {
            Ok((true, _, Ok(s))) => trolley.add(&s),
            Ok((false, _, Ok(s))) => dash.add(&s),
            Ok((kind, i, Err(e))) => failures.push(format!(
                "{} {i}: {e:#}",
                if kind { "trolley" } else { "dashboard" }
            )),
            Err(e) => failures.push(format!("a client task failed: {e}")),
        }
    }
    server.check_alive()?;
    let secs = timing.duration.as_secs_f64();
    let cpu = |a: Option<u64>, b: Option<u64>| match (a, b) {
        (Some(a), Some(b)) => format!("{:.0} %", (b - a) as f64 / 100.0 / secs * 100.0),
        _ => "unknown".into(),
    };
    let row = |what: &str, s: &Seen| {
        format!(
            "| {what} | {} | {:.0}/s | {} | {} | {} |",
            s.hist.len(),
            s.hist.len() as f64 / secs,
            s.hist.value_at_quantile(0.50),
            s.hist.value_at_quantile(0.99),
            s.hist.max()
        )
    };
    println!(
        "| WebSocket latency, planning task → client | waypoints | rate | p50 µs | p99 µs | max µs |"
    );
    println!("| --- | ---: | ---: | ---: | ---: | ---: |");
    println!(
        "{}",
        row(
            &format!("waypoint → its trolley's socket ({trolleys} trolley clients)"),
            &trolley
        )
    );
    println!(
        "{}",
        row(
            &format!(
                "fan-out: waypoint → every dashboard ({} dashboards)",
                opts.dashboards
            ),
            &dash
        )
    );
    println!();
    println!(
        "- {secs:.0} s measured after {:.0} s warm-up; server (core 0) {} of a core, load tool (core 1) {}",
        timing.warmup.as_secs_f64(),
        cpu(s0, s1),
        cpu(l0, l1)
    );
    println!(
        "- waypoints replaced before their trolley's socket was written (latest wins): {}; dashboard resyncs after lag: {}",
        trolley.skipped, dash.resyncs
    );
    println!("- machine load average at the end: {}", crate::loadavg());
    if !failures.is_empty() {
        bail!(
            "{} client(s) failed: {}",
            failures.len(),
            failures.join("; ")
        );
    }
    anyhow::ensure!(
        !trolley.hist.is_empty(),
        "no waypoint reached a trolley in the window"
    );
    Ok(())
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Reads one socket until the window closes, timing waypoints inside it. A trolley client
/// (`pose` given) reports its pose twice a second.
async fn listen(
    mut ws: Socket,
    pose: Option<String>,
    mut window: tokio::sync::watch::Receiver<Option<(Instant, Instant)>>,
) -> anyhow::Result<Seen> {
    let mut seen = Seen::new();
    let mut every = tokio::time::interval(Duration::from_millis(500));
    let mut last_seq: Option<u64> = None;
    let mut span: Option<(Instant, Instant)> = *window.borrow();
    loop {
        let end = span.map(|(_, to)| to);
        tokio::select! {
            _ = every.tick(), if pose.is_some() => {
                if let Some(p) = &pose {
                    ws.send(Message::Text(p.clone().into())).await?;
                }
            }
            _ = window.changed(), if span.is_none() => span = *window.borrow(),
            () = async { tokio::time::sleep_until(end.unwrap_or_else(Instant::now)).await }, if end.is_some() => {
                let _ = ws.close(None).await;
                return Ok(seen);
            }
            m = ws.next() => {
                let received = now_us();
                let at = Instant::now();
                let text = match m {
                    Some(Ok(Message::Text(t))) => t,
                    Some(Ok(Message::Close(f))) => bail!("the server closed: {f:?}"),
                    Some(Ok(_)) => continue,
                    Some(Err(e)) => bail!("read: {e}"),
                    None => bail!("the server went away"),
                };
                let inside = span.is_some_and(|(from, to)| at >= from && at < to);
                if !inside {
                    continue;
                }
                seen.frames += 1;
                if text.starts_with(r#"{"type":"snapshot""#) {
                    seen.resyncs += 1;
                    continue;
                }
                if !text.starts_with(r#"{"type":"waypoint""#) {
                    continue;
                }
                let Some(t_us) = int_field(&text, "\"t_us\":") else {
                    bail!("a waypoint without t_us: {}", setup::truncate(&text, 200));
                };
                seen.hist.saturating_record(received.saturating_sub(t_us).max(1));
                if pose.is_some()
                    && let Some(seq) = int_field(&text, "\"seq\":")
                {
                    if let Some(last) = last_seq
                        && seq > last + 1
                    {
                        seen.skipped += seq - last - 1;
                    }
                    last_seq = Some(seq);
                }
            }
        }
    }
}
