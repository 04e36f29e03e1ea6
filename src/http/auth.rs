//! Authentication (device token, or a cashier's login session by bearer or cookie), the
//! per-caller rate limit, and the role checks handlers call.
//!
//! The extractor costs one SHA-256 and two hash-map lookups (see `runtime::devices`).

use axum::extract::FromRequestParts;
use axum::http::header::{AUTHORIZATION, COOKIE};
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode};

use crate::http::error::ApiError;
use crate::runtime::devices::{Principal, Role};
use crate::runtime::limits::retry_after_secs;
use crate::runtime::sessions::SESSION_PREFIX;
use crate::state::AppState;

/// The authenticated caller. Rejects with 401 when the token is missing, unknown or revoked.
#[derive(Debug, Clone, Copy)]
pub struct Auth(pub Principal);

/// The cookie that carries a login session's secret.
pub const SESSION_COOKIE: &str = "tillway_session";

/// The value of cookie `name` in the request's `Cookie` headers.
pub fn cookie<'a>(headers: &'a HeaderMap, name: &str) -> Option<&'a str> {
    headers
        .get_all(COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|pair| pair.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.trim())
}

/// Whether the request would be authenticated by the session cookie (it has one and no
/// `Authorization` header, which takes precedence).
pub fn uses_session_cookie(headers: &HeaderMap) -> bool {
    headers.get(AUTHORIZATION).is_none() && cookie(headers, SESSION_COOKIE).is_some()
}

fn authenticate(headers: &HeaderMap, state: &AppState) -> Result<Principal, ApiError> {
    if let Some(header) = headers.get(AUTHORIZATION) {
        let header = header.to_str().map_err(|_| ApiError::Unauthorized)?;
        let token = header
            .strip_prefix("Bearer ")
            .or_else(|| header.strip_prefix("bearer "))
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .ok_or(ApiError::Unauthorized)?;
        return if token.starts_with(SESSION_PREFIX) {
            state.sessions.authenticate(token)
        } else {
            state.devices.authenticate(token)
        }
        .ok_or(ApiError::Unauthorized);
    }
    cookie(headers, SESSION_COOKIE)
        .filter(|s| s.starts_with(SESSION_PREFIX))
        .and_then(|s| state.sessions.authenticate(s))
        .ok_or(ApiError::Unauthorized)
}

impl FromRequestParts<AppState> for Auth {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        // Authenticated (and counted against the rate) once per request, however many
        // extractors ask.
        if let Some(p) = parts.extensions.get::<Principal>() {
            return Ok(Auth(*p));
        }
        let p = authenticate(&parts.headers, state)?;
        let key = (p.session.is_some(), p.device_id);
        if let Err(wait) = state.rate.check(&key) {
            let s = retry_after_secs(wait);
            return Err(ApiError::Limited {
                status: StatusCode::TOO_MANY_REQUESTS,
                detail: format!(
                    "more than {} requests a second from this caller; retry in {s} s",
                    state.config.trust.device_rate_per_s
                ),
                retry_after_s: s,
            });
        }
        parts.extensions.insert(p);
        Ok(Auth(p))
    }
}

impl Auth {
    /// 403 unless the caller has one of `roles`.
    pub fn require(&self, roles: &[Role]) -> Result<(), ApiError> {
        if roles.contains(&self.0.role) {
            Ok(())
        } else {
            Err(ApiError::Forbidden(format!(
                "a {} token may not do this",
                self.0.role.as_str()
            )))
        }
    }

    /// 403 unless the caller has one of `roles` and, when bound to a trolley, it is `trolley`.
    pub fn require_for_trolley(&self, roles: &[Role], trolley: i64) -> Result<(), ApiError> {
        self.require(roles)?;
        match self.0.trolley {
            Some(own) if own != trolley => Err(ApiError::Forbidden(format!(
                "this device belongs to trolley {own}, not trolley {trolley}"
            ))),
            _ => Ok(()),
        }
    }
}

/// A set of roles allowed on a route, as a type (so the check runs in an extractor, before
/// the body is read: an unauthorised caller learns nothing about the body's validation).
pub trait Roles: Send + Sync + 'static {
    /// The roles allowed.
    const ROLES: &'static [Role];
}

/// Only the admin.
#[derive(Debug)]
pub struct AdminRole;
impl Roles for AdminRole {
    const ROLES: &'static [Role] = &[Role::Admin];
}

/// Who may read a trolley's bill or press its checkout: its own scanner or trolley, a
/// cashier, the admin.
#[derive(Debug)]
pub struct TrolleyReaders;
impl Roles for TrolleyReaders {
    const ROLES: &'static [Role] = &[Role::Admin, Role::Cashier, Role::Scanner, Role::Trolley];
}

/// Who may scan and void on a trolley's bill: its own scanner, a cashier, the admin.
#[derive(Debug)]
pub struct TrolleyScanners;
impl Roles for TrolleyScanners {
    const ROLES: &'static [Role] = &[Role::Admin, Role::Cashier, Role::Scanner];
}

/// Who may run the planner on a scenario (`POST /api/v1/simulations`): staff, not devices on
/// the floor (a plan costs CPU seconds; a scanner has no use for it).
#[derive(Debug)]
pub struct Planners;
impl Roles for Planners {
    const ROLES: &'static [Role] = &[Role::Admin, Role::Cashier];
}

/// A caller with one of `R`'s roles: 401 without a valid token, 403 with another role.
#[derive(Debug)]
pub struct Allowed<R: Roles>(pub Principal, std::marker::PhantomData<R>);

impl<R: Roles> FromRequestParts<AppState> for Allowed<R> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let Auth(p) = Auth::from_request_parts(parts, state).await?;
        Auth(p).require(R::ROLES)?;
        Ok(Self(p, std::marker::PhantomData))
    }
}

/// Access to trolley `{n}` of the path for one of `R`'s roles: 401, then 403 (role, or a
/// device bound to another trolley), then 400 (not a number), then 404 (no such trolley) —
/// all before the body is read.
#[derive(Debug)]
pub struct TrolleyAccess<R: Roles> {
    /// The caller.
    pub principal: Principal,
    /// The trolley number from the path.
    pub trolley: i64,
    _roles: std::marker::PhantomData<R>,
}

impl<R: Roles> FromRequestParts<AppState> for TrolleyAccess<R> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let Auth(p) = Auth::from_request_parts(parts, state).await?;
        let auth = Auth(p);
        auth.require(R::ROLES)?;
        let super::extract::AppPath(n) =
            super::extract::AppPath::<i64>::from_request_parts(parts, state).await?;
        auth.require_for_trolley(R::ROLES, n)?;
        if !state.devices.trolley_exists(n) {
            return Err(ApiError::not_found("trolley", n));
        }
        Ok(Self {
            principal: p,
            trolley: n,
            _roles: std::marker::PhantomData,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cookies_are_found_among_others() {
        let mut h = HeaderMap::new();
        assert_eq!(cookie(&h, SESSION_COOKIE), None);
        h.append(COOKIE, "a=1; tillway_session=tws_ab ; b=2".parse().unwrap());
        assert_eq!(cookie(&h, SESSION_COOKIE), Some("tws_ab"));
        assert!(uses_session_cookie(&h));
        h.insert(AUTHORIZATION, "Bearer tw_x".parse().unwrap());
        assert!(!uses_session_cookie(&h), "a bearer token takes precedence");
        let mut h = HeaderMap::new();
        h.append(COOKIE, "x_tillway_session=1".parse().unwrap());
        assert_eq!(cookie(&h, SESSION_COOKIE), None);
    }
}
