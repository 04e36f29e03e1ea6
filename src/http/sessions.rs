//! Cashier login: `POST /api/v1/sessions`, `GET`/`DELETE /api/v1/sessions/current`, and the
//! admin's `PUT`/`DELETE /api/v1/cashiers/{username}`.

use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::extract::{ConnectInfo, FromRequestParts, State};
use axum::http::header::SET_COOKIE;
use axum::http::request::Parts;
use axum::http::{HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{post, put};
use serde::Deserialize;
use serde_json::json;

use super::auth::{AdminRole, Allowed, Auth, SESSION_COOKIE};
use super::extract::{AppJson, AppPath};
use crate::config::Config;
use crate::db::Db;
use crate::http::error::ApiError;
use crate::runtime::sessions::Sessions;
use crate::state::AppState;

/// The login and cashier-account routes.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/sessions", post(login))
        .route(
            "/api/v1/sessions/current",
            axum::routing::get(current).delete(logout),
        )
        .route(
            "/api/v1/cashiers/{username}",
            put(set_cashier).delete(delete_cashier),
        )
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Login {
    username: String,
    password: String,
}

/// `Secure` only when the public URL is https (a plain-http LAN deployment would otherwise
/// never send the cookie back).
fn cookie(config: &Config, value: &str, max_age_s: u64) -> Result<HeaderValue, ApiError> {
    let secure = config
        .public_url
        .as_deref()
        .is_some_and(|u| u.starts_with("https://"));
    let text = format!(
        "{SESSION_COOKIE}={value}; HttpOnly; SameSite=Strict; Path=/; Max-Age={max_age_s}{}",
        if secure { "; Secure" } else { "" }
    );
    HeaderValue::from_str(&text).map_err(|e| ApiError::Internal(e.into()))
}

/// The peer's address, when the server was started with connect info (always, but a router
/// driven in-process has none).
#[derive(Debug, Clone, Copy)]
pub struct ClientAddr(pub Option<IpAddr>);

impl<S: Send + Sync> FromRequestParts<S> for ClientAddr {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(Self(
            parts
                .extensions
                .get::<ConnectInfo<SocketAddr>>()
                .map(|c| c.0.ip()),
        ))
    }
}

async fn login(
    State(sessions): State<Sessions>,
    State(db): State<Db>,
    State(config): State<Arc<Config>>,
    ClientAddr(from): ClientAddr,
    AppJson(body): AppJson<Login>,
) -> Result<Response, ApiError> {
    let made = sessions
        .login(&db, &body.username, &body.password, from)
        .await?;
    let set = cookie(&config, &made.token, sessions.ttl().as_secs())?;
    let mut res = (StatusCode::CREATED, Json(made)).into_response();
    res.headers_mut().insert(SET_COOKIE, set);
    Ok(res)
}

/// The caller's session, or 401 when the caller is not a login session.
fn session_of(auth: &Auth) -> Result<i64, ApiError> {
    auth.0.session.ok_or(ApiError::Unauthorized)
}

async fn current(State(sessions): State<Sessions>, auth: Auth) -> Result<Response, ApiError> {
    let s = sessions
        .get(session_of(&auth)?)
        .ok_or(ApiError::Unauthorized)?;
    Ok(Json(json!({
        "username": s.username,
        "role": "cashier",
        "expires_at_ms": s.expires_at_ms,
    }))
    .into_response())
}

async fn logout(
    State(sessions): State<Sessions>,
    State(db): State<Db>,
    State(config): State<Arc<Config>>,
    auth: Auth,
) -> Result<Response, ApiError> {
    sessions.logout(&db, session_of(&auth)?).await?;
    let mut res = StatusCode::NO_CONTENT.into_response();
    res.headers_mut()
        .insert(SET_COOKIE, cookie(&config, "", 0)?);
    Ok(res)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SetPassword {
    password: String,
}

async fn set_cashier(
    State(sessions): State<Sessions>,
    State(db): State<Db>,
    _admin: Allowed<AdminRole>,
    AppPath(username): AppPath<String>,
    AppJson(body): AppJson<SetPassword>,
) -> Result<Response, ApiError> {
    let created = sessions
        .set_password(&db, &username, &body.password)
        .await?;
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((
        status,
        Json(json!({"username": username, "created": created})),
    )
        .into_response())
}

async fn delete_cashier(
    State(sessions): State<Sessions>,
    State(db): State<Db>,
    _admin: Allowed<AdminRole>,
    AppPath(username): AppPath<String>,
) -> Result<StatusCode, ApiError> {
    sessions.delete_account(&db, &username).await?;
    Ok(StatusCode::NO_CONTENT)
}
