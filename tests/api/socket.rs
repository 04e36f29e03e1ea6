//! A WebSocket client for the integration tests (tokio-tungstenite) whose every server message
//! is checked against its documented schema in api.yaml (`x-websocket-messages`).

use std::time::Duration;

use futures::{SinkExt as _, StreamExt as _};
use serde_json::Value;
use tokio::net::TcpStream;
use tokio::time::{Instant, timeout};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

use crate::support::contract::pointer_escape;
use crate::support::{TestApp, contract};

/// A network wait longer than this fails the test.
pub(crate) const WAIT: Duration = Duration::from_secs(15);

/// The templated route of a socket path.
pub(crate) fn route_of(path: &str) -> &'static str {
    if path.starts_with("/api/v1/trolleys/") {
        "/api/v1/trolleys/{n}/ws"
    } else if path.starts_with("/api/v1/dashboard") {
        "/api/v1/dashboard/ws"
    } else {
        "/api/v1/display/ws"
    }
}

/// The documented messages of a route: (index, direction, type, example).
pub(crate) fn documented(route: &str) -> Vec<(usize, String, String, Value)> {
    contract().doc["paths"][route]["get"]["x-websocket-messages"]
        .as_array()
        .unwrap_or_else(|| panic!("{route} has no x-websocket-messages"))
        .iter()
        .enumerate()
        .map(|(i, m)| {
            (
                i,
                m["direction"].as_str().unwrap().to_owned(),
                m["example"]["type"].as_str().unwrap().to_owned(),
                m["example"].clone(),
            )
        })
        .collect()
}

/// Panics unless `msg` is a documented server message of `route` and matches its schema.
pub(crate) fn check_server_message(route: &str, msg: &Value) {
    let kind = msg["type"]
        .as_str()
        .unwrap_or_else(|| panic!("no type: {msg}"));
    let (i, ..) = documented(route)
        .into_iter()
        .find(|(_, dir, t, _)| dir == "server" && t == kind)
        .unwrap_or_else(|| panic!("{route} sent an undocumented message: {msg}"));
    let pointer = format!(
        "#/paths/{}/get/x-websocket-messages/{i}/schema",
        pointer_escape(route)
    );
    let errors = contract().errors_at(&pointer, msg);
    assert!(
        errors.is_empty(),
        "{route}: a real message breaks its schema:\n{}\n{msg}",
        errors.join("\n")
    );
}

/// A WebSocket client whose every server message is checked against api.yaml.
pub(crate) struct Ws {
    pub(crate) route: &'static str,
    pub(crate) inner: WebSocketStream<MaybeTlsStream<TcpStream>>,
}

/// What the server said when it ended the conversation.
#[derive(Debug, PartialEq)]
pub(crate) enum End {
    Closed(Option<u16>),
    Gone,
}

impl Ws {
    pub(crate) async fn connect(app: &TestApp, path: &str, token: Option<&str>) -> Result<Ws, u16> {
        let mut req = format!("ws://{}{}", app.addr, path)
            .into_client_request()
            .unwrap();
        if let Some(t) = token {
            req.headers_mut()
                .insert("authorization", format!("Bearer {t}").parse().unwrap());
        }
        match timeout(WAIT, tokio_tungstenite::connect_async(req))
            .await
            .expect("handshake within the wait")
        {
            Ok((inner, res)) => {
                assert_eq!(res.status(), 101);
                Ok(Ws {
                    route: route_of(path),
                    inner,
                })
            }
            Err(tokio_tungstenite::tungstenite::Error::Http(res)) => {
                let ct = res
                    .headers()
                    .get("content-type")
                    .map(|v| v.to_str().unwrap().to_owned());
                assert_eq!(ct.as_deref(), Some("application/problem+json"));
                Err(res.status().as_u16())
            }
            Err(e) => panic!("handshake failed: {e}"),
        }
    }

    /// The next JSON message (skipping pings), or how the conversation ended.
    pub(crate) async fn recv(&mut self) -> Result<Value, End> {
        loop {
            let m = timeout(WAIT, self.inner.next())
                .await
                .unwrap_or_else(|_| panic!("{}: nothing within {WAIT:?}", self.route));
            match m {
                Some(Ok(Message::Text(t))) => {
                    let v: Value = serde_json::from_str(&t).expect("JSON text");
                    check_server_message(self.route, &v);
                    return Ok(v);
                }
                Some(Ok(Message::Close(f))) => {
                    return Err(End::Closed(f.map(|f| u16::from(f.code))));
                }
                Some(Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_))) => {}
                Some(Ok(Message::Binary(_))) => panic!("binary frame from the server"),
                Some(Err(_)) | None => return Err(End::Gone),
            }
        }
    }

    pub(crate) async fn next(&mut self) -> Value {
        self.recv().await.expect("a message")
    }

    /// The next message of type `kind` (others skipped).
    pub(crate) async fn next_of(&mut self, kind: &str) -> Value {
        let deadline = Instant::now() + WAIT;
        loop {
            assert!(
                Instant::now() < deadline,
                "no {kind} message within {WAIT:?}"
            );
            let m = self.next().await;
            if m["type"] == kind {
                return m;
            }
        }
    }

    /// The next message for which `want` holds (others skipped), within `within`.
    pub(crate) async fn until(
        &mut self,
        what: &str,
        within: Duration,
        want: impl Fn(&Value) -> bool,
    ) -> Value {
        let deadline = Instant::now() + within;
        loop {
            assert!(Instant::now() < deadline, "no {what} within {within:?}");
            let m = self.next().await;
            if want(&m) {
                return m;
            }
        }
    }

    pub(crate) async fn send(&mut self, v: Value) {
        timeout(WAIT, self.inner.send(Message::Text(v.to_string().into())))
            .await
            .expect("send within the wait")
            .expect("send");
    }

    /// Reads until the server closes; its close code.
    pub(crate) async fn closed(&mut self) -> End {
        loop {
            match self.recv().await {
                Ok(_) => {}
                Err(end) => return end,
            }
        }
    }
}

/// A cashier's dashboard socket (every message checked against api.yaml) and its snapshot.
pub(crate) async fn dashboard(app: &TestApp) -> (Ws, Value) {
    let mut ws = Ws::connect(app, "/api/v1/dashboard/ws", Some(&app.cashier()))
        .await
        .expect("the dashboard upgrade");
    let snap = ws.next().await;
    assert_eq!(snap["type"], "snapshot", "{snap}");
    (ws, snap)
}
