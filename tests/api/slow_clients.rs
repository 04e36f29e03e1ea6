//! A slow or stuck client never holds back the others: one dribbles its request headers a
//! byte every 100 ms, others send requests and never read the answers, while normal clients
//! are answered as usual.
//!
//! Each connection is its own task, so a slow one costs the others nothing but a socket and a
//! small buffer; and a connection whose headers are not all in within
//! `TILLWAY_HEADER_READ_TIMEOUT_MS` is closed (`http::serve`; `axum::serve` cannot do that).

use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::support::{TestApp, on_both};

on_both!(
    slow_and_stuck_clients_do_not_delay_the_others,
    unfinished_headers_are_cut_off_after_the_header_read_timeout,
);

async fn unfinished_headers_are_cut_off_after_the_header_read_timeout(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[("TILLWAY_HEADER_READ_TIMEOUT_MS", "1000")]).await;
    let mut s = TcpStream::connect(app.addr).await.unwrap();
    let started = tokio::time::Instant::now();
    s.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\nX-Slow: ")
        .await
        .unwrap();
    let mut buf = [0u8; 1024];
    let closed = tokio::time::timeout(Duration::from_secs(15), async {
        loop {
            match s.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            }
        }
    })
    .await;
    let took = started.elapsed();
    assert!(closed.is_ok(), "the connection was still open after 15 s");
    assert!(
        took >= Duration::from_millis(900),
        "closed too early: {took:?}"
    );
    // A complete request on another connection is served as usual.
    let r = app.call("GET", "/api/v1/health", None, None).await;
    assert_eq!(r.status, 200);
}

async fn slow_and_stuck_clients_do_not_delay_the_others(app: TestApp) {
    let addr = app.addr;
    // 1. Dribbles the headers of one request, a byte per 100 ms (about 8 s in all).
    let request = format!(
        "GET /api/v1/health HTTP/1.1\r\nHost: {addr}\r\nUser-Agent: slowloris\r\nX-Pad: {}\r\n\r\n",
        "p".repeat(10)
    );
    let dribbler = tokio::spawn(async move {
        let mut s = TcpStream::connect(addr).await.unwrap();
        for b in request.bytes() {
            if s.write_all(&[b]).await.is_err() {
                return false;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        true
    });
    // 2. Twenty connections that ask for api.yaml a hundred times each and never read.
    let mut stuck = Vec::new();
    for _ in 0..20 {
        let mut s = TcpStream::connect(addr).await.unwrap();
        let one = format!("GET /api.yaml HTTP/1.1\r\nHost: {addr}\r\n\r\n");
        let _ = tokio::time::timeout(
            Duration::from_secs(2),
            s.write_all(one.repeat(100).as_bytes()),
        )
        .await;
        stuck.push(s);
    }
    // 3. Normal clients, each on a fresh connection, are answered within a generous bound.
    let cashier = app.cashier();
    let started = tokio::time::Instant::now();
    for i in 0..30 {
        let client = reqwest::Client::builder()
            .timeout(Duration::from_secs(10))
            .build()
            .unwrap();
        let t = tokio::time::Instant::now();
        let (path, token) = if i % 2 == 0 {
            ("/api/v1/health", None)
        } else {
            ("/api/v1/trolleys/1/bill", Some(&cashier))
        };
        let mut req = client.get(app.url(path));
        if let Some(tok) = token {
            req = req.bearer_auth(tok);
        }
        let res = req.send().await.expect("a normal client is answered");
        assert_eq!(res.status(), 200, "{path}");
        let _ = res.bytes().await.unwrap();
        let took = t.elapsed();
        assert!(
            took < Duration::from_secs(2),
            "request {i} to {path} took {took:?} beside the slow clients"
        );
    }
    assert!(
        !dribbler.is_finished(),
        "the slow client was still dribbling while the others were served ({:?})",
        started.elapsed()
    );
    drop(stuck);
    dribbler.abort();
}
