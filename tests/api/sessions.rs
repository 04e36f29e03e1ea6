//! Cashier login (argon2 passwords, cookie and bearer sessions, expiry, logout, login limits),
//! cashier accounts, token rotation, and the auth guards that close long-lived connections.

use std::time::Duration;

use serde_json::{Value, json};

use crate::support::{Engine, Reply, TestApp, on_both};

on_both!(
    login_works_by_cookie_and_by_bearer_until_logout,
    wrong_logins_are_401_then_429_per_account,
    failed_logins_are_limited_per_address,
    admin_sets_passwords_and_deletes_cashiers,
    rotating_a_token_stops_the_old_one_at_once,
    guards_fire_on_revoke_rotate_and_logout,
);

/// The demo cashier's username and password.
pub fn demo_login(app: &TestApp) -> (String, String) {
    let l = app
        .creds
        .as_ref()
        .expect("demo credentials")
        .cashier_login
        .clone()
        .expect("cashier_login in demo-credentials.json");
    (l.username, l.password)
}

/// `POST /api/v1/sessions` through `client` (its own local address, say).
pub async fn login_via(
    app: &TestApp,
    client: &reqwest::Client,
    username: &str,
    password: &str,
) -> (Reply, Option<String>) {
    let res = client
        .post(app.url("/api/v1/sessions"))
        .json(&json!({"username": username, "password": password}))
        .send()
        .await
        .expect("login request");
    let cookie = set_cookie(&res);
    let retry_after = res.headers().get("retry-after").cloned();
    let r = app.finish("POST", "/api/v1/sessions", res).await;
    if r.status == 429 {
        let s: u64 = retry_after
            .expect("429 carries Retry-After")
            .to_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!(s >= 1, "Retry-After {s}");
    }
    (r, cookie)
}

/// Logs in as the demo cashier; the session token.
pub async fn login(app: &TestApp) -> String {
    let (u, p) = demo_login(app);
    let (r, _) = login_via(app, &app.http, &u, &p).await;
    assert_eq!(r.status, 201, "{}", r.text);
    r.body["token"].as_str().unwrap().to_owned()
}

fn set_cookie(res: &reqwest::Response) -> Option<String> {
    res.headers()
        .get("set-cookie")
        .map(|v| v.to_str().unwrap().to_owned())
}

/// A request authenticated by the session cookie only.
pub async fn with_cookie(
    app: &TestApp,
    method: &str,
    path: &str,
    secret: &str,
    body: Option<Value>,
) -> Reply {
    let mut req = app
        .http
        .request(method.parse().unwrap(), app.url(path))
        .header("cookie", format!("tillway_session={secret}"));
    if let Some(b) = &body {
        req = req.json(b);
    }
    let res = req.send().await.expect("request");
    app.finish(method, path, res).await
}

fn client_from(ip: &str) -> reqwest::Client {
    reqwest::Client::builder()
        .local_address(Some(ip.parse().unwrap()))
        .timeout(Duration::from_secs(15))
        .build()
        .unwrap()
}

async fn login_works_by_cookie_and_by_bearer_until_logout(app: TestApp) {
    let (u, p) = demo_login(&app);
    assert_eq!(u, "cashier");
    let (r, cookie) = login_via(&app, &app.http, &u, &p).await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body["username"], "cashier");
    assert_eq!(r.body["role"], "cashier");
    let token = r.body["token"].as_str().unwrap().to_owned();
    let cookie = cookie.expect("Set-Cookie");
    assert_eq!(
        cookie,
        format!("tillway_session={token}; HttpOnly; SameSite=Strict; Path=/; Max-Age=43200")
    );
    let now = tillway::db::now_ms();
    let expires = r.body["expires_at_ms"].as_i64().unwrap();
    assert!(
        (expires - now - 43_200_000).abs() < 60_000,
        "{expires} vs {now}"
    );

    let r = with_cookie(&app, "GET", "/api/v1/sessions/current", &token, None).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["username"], "cashier");
    assert_eq!(r.body["expires_at_ms"], expires);
    let r = app.get("/api/v1/sessions/current", &token).await;
    assert_eq!(r.status, 200);
    // Where a cashier token goes, the session goes; where it does not, neither does it.
    let r = with_cookie(&app, "GET", "/api/v1/trolleys/4/bill", &token, None).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(app.get("/api/v1/trolleys/4/bill", &token).await.status, 200);
    let r = with_cookie(
        &app,
        "POST",
        "/api/v1/trolleys",
        &token,
        Some(json!({"number": 77})),
    )
    .await;
    assert_eq!(r.status, 403);
    // A device token is not a session.
    let r = app.get("/api/v1/sessions/current", &app.cashier()).await;
    assert_eq!(r.status, 401);
    // The cashier's device token keeps working beside the sessions.
    assert_eq!(
        app.get("/api/v1/trolleys/4/bill", &app.cashier())
            .await
            .status,
        200
    );

    let other = login(&app).await;
    let res = app
        .http
        .delete(app.url("/api/v1/sessions/current"))
        .header("cookie", format!("tillway_session={token}"))
        .send()
        .await
        .unwrap();
    let cleared = set_cookie(&res).expect("logout clears the cookie");
    assert!(cleared.starts_with("tillway_session=;"), "{cleared}");
    assert!(cleared.contains("Max-Age=0"), "{cleared}");
    let r = app.finish("DELETE", "/api/v1/sessions/current", res).await;
    assert_eq!(r.status, 204);
    for r in [
        with_cookie(&app, "GET", "/api/v1/sessions/current", &token, None).await,
        app.get("/api/v1/sessions/current", &token).await,
        app.get("/api/v1/trolleys/4/bill", &token).await,
        with_cookie(&app, "DELETE", "/api/v1/sessions/current", &token, None).await,
    ] {
        assert_eq!(r.status, 401, "{}", r.text);
    }
    assert_eq!(
        app.get("/api/v1/sessions/current", &other).await.status,
        200,
        "another session of the same account lives on"
    );
    let r = with_cookie(&app, "GET", "/api/v1/trolleys/4/bill", "tws_forged", None).await;
    assert_eq!(r.status, 401);
}

async fn wrong_logins_are_401_then_429_per_account(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[("TILLWAY_LOGIN_MAX_FAILURES_PER_ACCOUNT", "3")]).await;
    let (u, p) = demo_login(&app);
    for bad in ["wrong password 1", "", "x"] {
        let (r, cookie) = login_via(&app, &app.http, &u, bad).await;
        assert_eq!(r.status, 401, "{}", r.text);
        assert!(cookie.is_none());
    }
    let (r, _) = login_via(&app, &app.http, "nobody", "whatever at all").await;
    assert_eq!(r.status, 401, "an unknown user answers as a wrong password");
    let (r, _) = login_via(&app, &app.http, &u, "wrong password 4").await;
    assert_eq!(r.status, 429, "{}", r.text);
    assert!(r.body["detail"].as_str().unwrap().contains("account"));
    let (r, cookie) = login_via(&app, &app.http, &u, &p).await;
    assert_eq!(r.status, 429, "the right password waits out the lock too");
    assert!(cookie.is_none());
    // A lock on one account leaves the others alone.
    let admin = app.admin();
    let r = app
        .call(
            "PUT",
            "/api/v1/cashiers/bea",
            Some(&admin),
            Some(json!({"password": "bea's long password"})),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    let (r, _) = login_via(&app, &app.http, "bea", "bea's long password").await;
    assert_eq!(r.status, 201, "{}", r.text);
}

async fn failed_logins_are_limited_per_address(app: TestApp) {
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[("TILLWAY_LOGIN_MAX_FAILURES_PER_ADDRESS", "3")]).await;
    let (u, p) = demo_login(&app);
    let attacker = client_from("127.0.0.2");
    let cashier = client_from("127.0.0.3");
    for name in ["a", "b", "c"] {
        let (r, _) = login_via(&app, &attacker, name, "guess guess guess").await;
        assert_eq!(r.status, 401, "{}", r.text);
    }
    let (r, _) = login_via(&app, &attacker, "d", "guess guess guess").await;
    assert_eq!(r.status, 429, "{}", r.text);
    assert!(r.body["detail"].as_str().unwrap().contains("address"));
    let (r, _) = login_via(&app, &cashier, &u, &p).await;
    assert_eq!(r.status, 201, "another address logs in: {}", r.text);
    let (r, _) = login_via(&app, &attacker, &u, &p).await;
    assert_eq!(
        r.status, 429,
        "a success elsewhere does not reset this address: {}",
        r.text
    );
}

async fn admin_sets_passwords_and_deletes_cashiers(app: TestApp) {
    let admin = app.admin();
    let put = |name: &str, pw: &str, token: &str| {
        let (path, body, token) = (
            format!("/api/v1/cashiers/{name}"),
            json!({ "password": pw }),
            token.to_owned(),
        );
        let app = &app;
        async move { app.call("PUT", &path, Some(&token), Some(body)).await }
    };
    assert_eq!(put("anna", "short", &admin).await.status, 422);
    assert_eq!(put("anna", &"x".repeat(257), &admin).await.status, 422);
    assert_eq!(
        put("not valid", "a long enough one", &admin).await.status,
        422
    );
    assert_eq!(
        put("anna", "a long enough one", &app.cashier())
            .await
            .status,
        403
    );
    let r = put("anna", "a long enough one", &admin).await;
    assert_eq!(r.status, 201, "{}", r.text);
    assert_eq!(r.body, json!({"username": "anna", "created": true}));
    let stored: (String,) =
        sqlx::query_as("select password_hash from cashier_account where username = 'anna'")
            .fetch_one(&any_pool(&app).await)
            .await
            .unwrap();
    assert!(stored.0.starts_with("$argon2id$"), "only a hash is stored");
    assert!(!stored.0.contains("a long enough one"));

    let (r, _) = login_via(&app, &app.http, "anna", "a long enough one").await;
    assert_eq!(r.status, 201);
    let session = r.body["token"].as_str().unwrap().to_owned();
    let r = put("anna", "another long password", &admin).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["created"], false);
    assert_eq!(
        app.get("/api/v1/sessions/current", &session).await.status,
        401,
        "a new password ends the account's sessions"
    );
    let (r, _) = login_via(&app, &app.http, "anna", "a long enough one").await;
    assert_eq!(r.status, 401);
    let (r, _) = login_via(&app, &app.http, "anna", "another long password").await;
    assert_eq!(r.status, 201);
    let session = r.body["token"].as_str().unwrap().to_owned();

    let r = app
        .call(
            "DELETE",
            "/api/v1/cashiers/anna",
            Some(&app.cashier()),
            None,
        )
        .await;
    assert_eq!(r.status, 403);
    let r = app
        .call("DELETE", "/api/v1/cashiers/anna", Some(&admin), None)
        .await;
    assert_eq!(r.status, 204);
    assert_eq!(
        app.get("/api/v1/sessions/current", &session).await.status,
        401
    );
    let (r, _) = login_via(&app, &app.http, "anna", "another long password").await;
    assert_eq!(r.status, 401);
    let r = app
        .call("DELETE", "/api/v1/cashiers/anna", Some(&admin), None)
        .await;
    assert_eq!(r.status, 404);
}

async fn any_pool(app: &TestApp) -> sqlx::AnyPool {
    sqlx::any::install_default_drivers();
    sqlx::any::AnyPoolOptions::new()
        .max_connections(1)
        .connect(&app.db.url)
        .await
        .unwrap()
}

async fn rotating_a_token_stops_the_old_one_at_once(app: TestApp) {
    let admin = app.admin();
    let r = app
        .post(
            "/api/v1/devices",
            &admin,
            json!({"role": "scanner", "trolley": 5}),
        )
        .await;
    let id = r.body["id"].as_i64().unwrap();
    let old = r.body["token"].as_str().unwrap().to_owned();
    let path = format!("/api/v1/devices/{id}/rotate");
    let r = app.call("POST", &path, Some(&app.cashier()), None).await;
    assert_eq!(r.status, 403);
    let r = app.call("POST", &path, Some(&admin), None).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.body["id"], id);
    assert_eq!(r.body["role"], "scanner");
    assert_eq!(r.body["trolley"], 5);
    let new = r.body["token"].as_str().unwrap().to_owned();
    assert_ne!(new, old);
    assert_eq!(app.get("/api/v1/trolleys/5/bill", &old).await.status, 401);
    assert_eq!(app.get("/api/v1/trolleys/5/bill", &new).await.status, 200);
    // The new token survives a restart; the old one stays dead.
    let db = app.stop().await;
    let app = TestApp::start_on(db, &[]).await;
    assert_eq!(app.get("/api/v1/trolleys/5/bill", &old).await.status, 401);
    assert_eq!(app.get("/api/v1/trolleys/5/bill", &new).await.status, 200);
    let r = app
        .call(
            "DELETE",
            &format!("/api/v1/devices/{id}"),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 204);
    let r = app.call("POST", &path, Some(&admin), None).await;
    assert_eq!(r.status, 404, "a revoked device cannot be rotated back");
    let r = app
        .call("POST", "/api/v1/devices/12345/rotate", Some(&admin), None)
        .await;
    assert_eq!(r.status, 404);
}

async fn fires(guard: &tokio_util::sync::CancellationToken) -> bool {
    tokio::time::timeout(Duration::from_secs(10), guard.cancelled())
        .await
        .is_ok()
}

async fn guards_fire_on_revoke_rotate_and_logout(app: TestApp) {
    let admin = app.admin();
    let st = app.state.clone();
    let mut made = Vec::new();
    for _ in 0..2 {
        let r = app
            .post(
                "/api/v1/devices",
                &admin,
                json!({"role": "trolley", "trolley": 6}),
            )
            .await;
        made.push((
            r.body["id"].as_i64().unwrap(),
            r.body["token"].as_str().unwrap().to_owned(),
        ));
    }
    let revoked = st.devices.authenticate(&made[0].1).unwrap();
    let rotated = st.devices.authenticate(&made[1].1).unwrap();
    let g_revoked = st.auth_guard(&revoked);
    let g_rotated = st.auth_guard(&rotated);
    let bystander = st.auth_guard(&st.devices.authenticate(&app.trolley(6)).unwrap());
    let secret = login(&app).await;
    let session = st.sessions.authenticate(&secret).unwrap();
    assert_eq!(session.role, tillway::runtime::devices::Role::Cashier);
    let g_session = st.auth_guard(&session);
    let g_session_2 = st.auth_guard(&session);
    assert!(!g_revoked.is_cancelled() && !g_session.is_cancelled());

    let r = app
        .call(
            "DELETE",
            &format!("/api/v1/devices/{}", made[0].0),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 204);
    assert!(fires(&g_revoked).await, "revoke fires the guard");
    assert!(!g_rotated.is_cancelled());
    let r = app
        .call(
            "POST",
            &format!("/api/v1/devices/{}/rotate", made[1].0),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 200);
    assert!(fires(&g_rotated).await, "rotate fires the guard");
    let r = with_cookie(&app, "DELETE", "/api/v1/sessions/current", &secret, None).await;
    assert_eq!(r.status, 204);
    assert!(
        fires(&g_session).await && fires(&g_session_2).await,
        "logout fires"
    );
    assert!(!bystander.is_cancelled(), "other credentials are untouched");
    // A guard asked for after the end is cancelled from the start.
    assert!(st.auth_guard(&revoked).is_cancelled());
    assert!(st.auth_guard(&session).is_cancelled());
}

/// A session's guard fires when it expires, by a timer; the session is 401 after.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_expire_and_their_guards_fire() {
    let app = TestApp::spawn_with(Engine::Sqlite, &[("TILLWAY_SESSION_TTL_MS", "1500")])
        .await
        .unwrap();
    let secret = login(&app).await;
    let session = app.state.sessions.authenticate(&secret).unwrap();
    let guard = app.state.auth_guard(&session);
    assert_eq!(
        app.get("/api/v1/sessions/current", &secret).await.status,
        200
    );
    assert!(fires(&guard).await, "expiry fires the guard");
    let r = with_cookie(&app, "GET", "/api/v1/trolleys/1/bill", &secret, None).await;
    assert_eq!(r.status, 401, "{}", r.text);
    assert_eq!(
        app.get("/api/v1/sessions/current", &secret).await.status,
        401
    );
    // An expired session gives a cancelled guard at once.
    assert!(app.state.auth_guard(&session).is_cancelled());
}

on_both!(open_websockets_close_with_4401_when_their_credential_ends);

/// Reads until the server closes; its close code (`None`: no close within 15 s).
async fn close_code<S>(ws: &mut S) -> Option<u16>
where
    S: futures::Stream<
            Item = Result<
                tokio_tungstenite::tungstenite::Message,
                tokio_tungstenite::tungstenite::Error,
            >,
        > + Unpin,
{
    use futures::StreamExt;
    use tokio_tungstenite::tungstenite::Message;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(15);
    loop {
        match tokio::time::timeout_at(deadline, ws.next()).await {
            Ok(Some(Ok(Message::Close(frame)))) => return frame.map(|f| u16::from(f.code)),
            Ok(Some(Ok(_))) => continue,
            _ => return None,
        }
    }
}

async fn open_ws(
    app: &TestApp,
    path: &str,
    header: (&'static str, String),
) -> tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut req = format!("ws://{}{path}", app.addr)
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert(header.0, header.1.parse().unwrap());
    let (ws, res) = tokio_tungstenite::connect_async(req)
        .await
        .unwrap_or_else(|e| panic!("{path}: {e}"));
    assert_eq!(res.status(), 101);
    ws
}

async fn open_websockets_close_with_4401_when_their_credential_ends(app: TestApp) {
    let admin = app.admin();
    // A dashboard on a login session (cookie), closed by logout.
    let secret = login(&app).await;
    let mut dash = open_ws(
        &app,
        "/api/v1/dashboard/ws",
        ("cookie", format!("tillway_session={secret}")),
    )
    .await;
    let r = app
        .call("DELETE", "/api/v1/sessions/current", Some(&secret), None)
        .await;
    assert_eq!(r.status, 204);
    assert_eq!(
        close_code(&mut dash).await,
        Some(4401),
        "logout closes the dashboard"
    );

    // A trolley's socket, closed by rotating its token; another trolley's stays open.
    let r = app
        .post(
            "/api/v1/devices",
            &admin,
            json!({"role": "trolley", "trolley": 7}),
        )
        .await;
    let id = r.body["id"].as_i64().unwrap();
    let token = r.body["token"].as_str().unwrap().to_owned();
    let mut own = open_ws(
        &app,
        "/api/v1/trolleys/7/ws",
        ("authorization", format!("Bearer {token}")),
    )
    .await;
    let mut other = open_ws(
        &app,
        "/api/v1/trolleys/8/ws",
        ("authorization", format!("Bearer {}", app.trolley(8))),
    )
    .await;
    let r = app
        .call(
            "POST",
            &format!("/api/v1/devices/{id}/rotate"),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 200);
    assert_eq!(
        close_code(&mut own).await,
        Some(4401),
        "rotation closes the socket"
    );

    // A cashier-token dashboard, closed by revoking the device.
    let r = app
        .post("/api/v1/devices", &admin, json!({"role": "cashier"}))
        .await;
    let id = r.body["id"].as_i64().unwrap();
    let token = r.body["token"].as_str().unwrap().to_owned();
    let mut dash = open_ws(
        &app,
        "/api/v1/dashboard/ws",
        ("authorization", format!("Bearer {token}")),
    )
    .await;
    let r = app
        .call(
            "DELETE",
            &format!("/api/v1/devices/{id}"),
            Some(&admin),
            None,
        )
        .await;
    assert_eq!(r.status, 204);
    assert_eq!(
        close_code(&mut dash).await,
        Some(4401),
        "revocation closes the socket"
    );

    {
        use futures::SinkExt;
        other
            .send(tokio_tungstenite::tungstenite::Message::Ping(
                vec![1].into(),
            ))
            .await
            .expect("the bystander's socket is still open");
    }
}
