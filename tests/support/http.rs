//! Plain HTTP calls to a server by its base URL, for tests that talk to it over the wire with a
//! `reqwest::Client` of their own (the server as a child process, [`super::process::Server`]):
//! no check against `api.yaml`, only a status and a JSON body.

use std::time::Duration;

use serde_json::Value;
use tokio::time::timeout;

/// One request (connect to answer).
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(15);

/// `method` on `url` with `token` (and `body` as JSON): its status and JSON body, or why there
/// was none.
pub async fn call(
    http: &reqwest::Client,
    method: reqwest::Method,
    url: String,
    token: &str,
    body: Option<Value>,
) -> Result<(u16, Value), String> {
    let mut req = http.request(method, url).bearer_auth(token);
    if let Some(b) = body {
        req = req.json(&b);
    }
    let r = req.send().await.map_err(|e| e.to_string())?;
    let status = r.status().as_u16();
    let body = r.json::<Value>().await.map_err(|e| e.to_string())?;
    Ok((status, body))
}

/// `GET {base}{path}` within [`REQUEST_TIMEOUT`]; its JSON body, which must come with a 200.
pub async fn get_ok(http: &reqwest::Client, base: &str, path: &str, token: &str) -> Value {
    let (status, body) = timeout(
        REQUEST_TIMEOUT,
        call(
            http,
            reqwest::Method::GET,
            format!("{base}{path}"),
            token,
            None,
        ),
    )
    .await
    .expect("answer in time")
    .expect("answered");
    assert_eq!(status, 200, "GET {path}: {body}");
    body
}

/// One request within [`REQUEST_TIMEOUT`]: its status and JSON body, `None` without an answer.
pub async fn send(
    http: &reqwest::Client,
    base: &str,
    method: reqwest::Method,
    path: String,
    token: String,
    body: Option<Value>,
) -> Option<(u16, Value)> {
    match timeout(
        REQUEST_TIMEOUT,
        call(http, method, format!("{base}{path}"), &token, body),
    )
    .await
    {
        Ok(Ok(answer)) => Some(answer),
        _ => None,
    }
}
