//! One error type for every handler, answered as `application/problem+json` (RFC 9457).
//!
//! Owns the mapping from failure to HTTP status: each variant's here, each runtime service's
//! error's in the sibling `error_map` (one `From` impl per error type). 5xx bodies never carry
//! internal text: the error is logged once, here, and the client sees only the status's
//! canonical reason.

use axum::Json;
use axum::http::StatusCode;
use axum::http::header::CONTENT_TYPE;
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// The media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

pub use crate::domain::import::RowError;

/// Everything a request can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// 404: the entity does not exist.
    #[error("{entity} `{id}` not found")]
    NotFound {
        /// What was looked for ("product", "trolley", …).
        entity: &'static str,
        /// The key that was looked up.
        id: String,
    },
    /// 400: the request is malformed (syntax, path or query).
    #[error("{0}")]
    BadRequest(String),
    /// 422: well-formed but refused (a bad check digit, a negative price).
    #[error("{0}")]
    Invalid(String),
    /// 422: a CSV import with bad rows; every one is listed.
    #[error("{} row(s) refused; nothing was imported", .0.len())]
    ImportRejected(Vec<RowError>),
    /// 401: no token, or one that is unknown or revoked.
    #[error("a valid bearer token is required")]
    Unauthorized,
    /// 403: the token is valid but may not do this.
    #[error("{0}")]
    Forbidden(String),
    /// 409: conflicts with the current state.
    #[error("{0}")]
    Conflict(String),
    /// A rejection from an extractor or a layer, with its own status (413, 415, 400, 422…).
    #[error("{detail}")]
    Rejected {
        /// The status the rejection carries.
        status: StatusCode,
        /// Its message, safe to show.
        detail: String,
    },
    /// 503: the database (or the bill writer) cannot take the request now.
    #[error("service unavailable: {0}")]
    Unavailable(String),
    /// 429 or 503 with `Retry-After`: a rate or capacity limit was hit; nothing was done.
    #[error("{detail}")]
    Limited {
        /// 429 (this caller is too fast) or 503 (the server is full).
        status: StatusCode,
        /// What was limited, safe to show (not shown on 503).
        detail: String,
        /// Seconds to wait, for `Retry-After`.
        retry_after_s: u64,
    },
    /// 500: a bug or an unexpected failure.
    #[error("internal error")]
    Internal(#[from] anyhow::Error),
}

impl ApiError {
    /// The HTTP status of this error.
    pub fn status(&self) -> StatusCode {
        match self {
            Self::NotFound { .. } => StatusCode::NOT_FOUND,
            Self::BadRequest(_) => StatusCode::BAD_REQUEST,
            Self::Invalid(_) | Self::ImportRejected(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Self::Unauthorized => StatusCode::UNAUTHORIZED,
            Self::Forbidden(_) => StatusCode::FORBIDDEN,
            Self::Conflict(_) => StatusCode::CONFLICT,
            Self::Rejected { status, .. } => *status,
            Self::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            Self::Limited { status, .. } => *status,
            Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// Shorthand for [`ApiError::NotFound`].
    pub fn not_found(entity: &'static str, id: impl ToString) -> Self {
        Self::NotFound {
            entity,
            id: id.to_string(),
        }
    }
}

impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        match e {
            sqlx::Error::Database(d) if d.is_unique_violation() => {
                Self::Conflict("already exists".into())
            }
            sqlx::Error::Database(d) if d.is_foreign_key_violation() => {
                Self::Conflict("refers to something that does not exist".into())
            }
            sqlx::Error::Database(d) if d.code().as_deref().is_some_and(is_transient) => {
                tracing::warn!(error = %d, "database busy");
                Self::Unavailable("database busy".into())
            }
            e @ (sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed | sqlx::Error::Io(_)) => {
                tracing::warn!(error = %e, "database unavailable");
                Self::Unavailable("database unavailable".into())
            }
            e => Self::Internal(e.into()),
        }
    }
}

/// Database error codes that mean "try again", not "bug": SQLite busy/locked (with their
/// extended codes) and PostgreSQL serialization failure, deadlock, too many connections,
/// shutdown.
fn is_transient(code: &str) -> bool {
    matches!(
        code,
        "5" | "6"
            | "261"
            | "262"
            | "517"
            | "773"
            | "40001"
            | "40P01"
            | "53300"
            | "57P01"
            | "57P02"
            | "57P03"
    )
}

/// The RFC 9457 body.
#[derive(Debug, Serialize)]
pub struct Problem {
    /// Always `about:blank`: the status says it all.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The status's canonical reason.
    pub title: &'static str,
    /// The HTTP status code.
    pub status: u16,
    /// Human-readable, safe to show on a scanner screen; absent on 5xx.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// The bad rows of a refused import.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub errors: Option<Vec<RowError>>,
}

/// Builds a problem+json response for `status` with an optional detail.
pub fn problem(
    status: StatusCode,
    detail: Option<String>,
    errors: Option<Vec<RowError>>,
) -> Response {
    let body = Problem {
        kind: "about:blank",
        title: status.canonical_reason().unwrap_or("Error"),
        status: status.as_u16(),
        detail: if status.is_server_error() {
            None
        } else {
            detail
        },
        errors,
    };
    (status, [(CONTENT_TYPE, PROBLEM_JSON)], Json(body)).into_response()
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        if status == StatusCode::INTERNAL_SERVER_ERROR {
            tracing::error!(error = ?self, "request failed: {self}");
        }
        let detail = Some(self.to_string());
        let retry_after = match &self {
            Self::Limited { retry_after_s, .. } => Some(*retry_after_s),
            _ => None,
        };
        let errors = match self {
            Self::ImportRejected(rows) => Some(rows),
            _ => None,
        };
        let mut res = problem(status, detail, errors);
        if let Some(s) = retry_after {
            res.headers_mut()
                .insert(axum::http::header::RETRY_AFTER, s.into());
        }
        res
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn body_of(r: Response) -> serde_json::Value {
        let bytes = axum::body::to_bytes(r.into_body(), 1 << 20).await.unwrap();
        serde_json::from_slice(&bytes).unwrap()
    }

    #[tokio::test]
    async fn client_errors_carry_their_detail() {
        let r = ApiError::not_found("product", "04006381333931").into_response();
        assert_eq!(r.status(), 404);
        assert_eq!(r.headers()[CONTENT_TYPE], PROBLEM_JSON);
        let b = body_of(r).await;
        assert_eq!(b["status"], 404);
        assert_eq!(b["detail"], "product `04006381333931` not found");
    }

    #[tokio::test]
    async fn server_errors_leak_nothing() {
        let r = ApiError::Internal(anyhow::anyhow!("password=hunter2 at /srv/x")).into_response();
        assert_eq!(r.status(), 500);
        let b = body_of(r).await;
        assert!(b.get("detail").is_none());
        assert!(!b.to_string().contains("hunter2"));
    }

    #[tokio::test]
    async fn limits_carry_retry_after() {
        let r = ApiError::Limited {
            status: StatusCode::TOO_MANY_REQUESTS,
            detail: "slow down".into(),
            retry_after_s: 3,
        }
        .into_response();
        assert_eq!(r.status(), 429);
        assert_eq!(r.headers()[axum::http::header::RETRY_AFTER], "3");
        assert_eq!(body_of(r).await["detail"], "slow down");
    }

    #[tokio::test]
    async fn import_rejection_lists_rows() {
        let r = ApiError::ImportRejected(vec![RowError {
            line: 3,
            reason: "bad gtin".into(),
        }])
        .into_response();
        assert_eq!(r.status(), 422);
        let b = body_of(r).await;
        assert_eq!(b["errors"][0]["line"], 3);
    }
}
