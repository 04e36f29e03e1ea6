//! A slow or stuck client never holds back the others: one dribbles its request headers a
//! byte every 100 ms, others send requests and never read the answers, while normal clients
//! are answered as usual.
//!
//! What bounds a slowloris today: each connection is its own task, so it costs the others
//! nothing but a socket and a small buffer. `axum::serve` sets no timer on hyper, so hyper's
//! `header_read_timeout` is off: a connection that never finishes its headers stays open
//! until the client goes away (README, Security).

use std::time::Duration;

use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

use crate::helpers::{TestApp, on_both};

on_both!(slow_and_stuck_clients_do_not_delay_the_others);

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
