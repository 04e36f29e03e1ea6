//! `GET /api/v1/bills/{id}/receipt`: a paid bill's receipt as `text/html` (an 80 mm roll) or
//! `text/plain` (42 columns), chosen by `Accept`.
//!
//! # Choosing the format
//! Each of the two types gets the quality of the most specific `Accept` range that matches it
//! (`text/html` over `text/*` over `*/*`; no `Accept` counts as `*/*`). The higher quality
//! wins; on a tie (`*/*`, `text/*`, or no header at all) `text/plain` does, the form a terminal
//! or a till printer reads. A browser asks for `text/html` by name and gets it. Both at
//! quality 0, or neither named nor covered by a range, is 406.
//!
//! # The HTML page and the CSP
//! The page is self-contained (its style and its Print button's script inline), so it carries
//! its own Content-Security-Policy with a fresh nonce for both; it allows nothing else but a
//! `data:` image, its empty icon (without one, Firefox fetches `/favicon.ico`, which the
//! policy would refuse and report).

use std::sync::Arc;

use axum::Router;
use axum::extract::State;
use axum::http::header::{ACCEPT, CACHE_CONTROL, CONTENT_SECURITY_POLICY, CONTENT_TYPE, VARY};
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use rand::RngCore as _;

use super::auth::Allowed;
use super::extract::AppPath;
use super::live::Staff;
use crate::config::Config;
use crate::db::Db;
use crate::http::error::ApiError;
use crate::state::AppState;

/// `/api/v1/bills/{id}/receipt`.
pub fn router() -> Router<AppState> {
    Router::new().route("/api/v1/bills/{id}/receipt", get(receipt))
}

/// The two forms of a receipt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `text/html; charset=utf-8`.
    Html,
    /// `text/plain; charset=utf-8`.
    Text,
}

/// The format `accept` asks for (see the module doc); `None` for 406.
pub fn negotiate(accept: Option<&str>) -> Option<Format> {
    let accept = accept.map(str::trim).filter(|a| !a.is_empty());
    let Some(accept) = accept else {
        return Some(Format::Text);
    };
    // (specificity, quality) of the best-matching range for each type; -1 = not matched.
    let mut html = (-1, 0u16);
    let mut text = (-1, 0u16);
    for range in accept.split(',') {
        let mut parts = range.split(';');
        let media = parts.next().unwrap_or("").trim().to_ascii_lowercase();
        let mut q = 1000u16;
        for p in parts {
            if let Some((k, v)) = p.split_once('=')
                && k.trim().eq_ignore_ascii_case("q")
            {
                q = quality(v.trim()).unwrap_or(0);
            }
        }
        let specificity = |want: &str| match media.as_str() {
            "*/*" => 0,
            "text/*" => 1,
            m if m == want => 2,
            _ => -1,
        };
        for (best, want) in [(&mut html, "text/html"), (&mut text, "text/plain")] {
            let s = specificity(want);
            if s > best.0 {
                *best = (s, q);
            }
        }
    }
    match (html.1, text.1) {
        (0, 0) => None,
        (h, t) if h > t => Some(Format::Html),
        _ => Some(Format::Text),
    }
}

/// An HTTP quality value (`0` to `1` with up to three decimals) in thousandths.
fn quality(v: &str) -> Option<u16> {
    let (int, frac) = v.split_once('.').unwrap_or((v, ""));
    if frac.len() > 3 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let whole: u16 = match int {
        "0" => 0,
        "1" => 1,
        _ => return None,
    };
    let mut thousandths: u16 = 0;
    for (i, b) in frac.bytes().enumerate() {
        thousandths += u16::from(b - b'0') * [100, 10, 1][i];
    }
    let q = whole * 1000 + thousandths;
    (q <= 1000).then_some(q)
}

fn nonce() -> String {
    let mut bytes = [0u8; 16];
    rand::rng().fill_bytes(&mut bytes);
    hex::encode(bytes)
}

async fn receipt(
    State(db): State<Db>,
    State(config): State<Arc<Config>>,
    _staff: Allowed<Staff>,
    AppPath(id): AppPath<i64>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let format = wanted(&headers)?;
    let store = &config.store;
    let receipt = crate::runtime::receipts::sale(&db, store, id).await?;
    respond(
        format,
        || receipt.text(&store.info),
        |nonce| receipt.html(&store.info, nonce),
    )
}

/// The format the request's `Accept` asks for, or 406 (decided before anything is read, so an
/// unacceptable request learns nothing else).
pub(crate) fn wanted(headers: &HeaderMap) -> Result<Format, ApiError> {
    let accept = headers.get(ACCEPT).and_then(|v| v.to_str().ok());
    negotiate(accept).ok_or_else(|| ApiError::Rejected {
        status: StatusCode::NOT_ACCEPTABLE,
        detail: "a receipt is text/html or text/plain; Accept allows neither".into(),
    })
}

/// A receipt in `format`: `text()` as `text/plain`, or `html(nonce)` as `text/html` under its
/// own Content-Security-Policy (see the module doc); `Vary: Accept`, `Cache-Control: no-store`.
/// The sale receipt's response and a refund's (`http::refunds`).
pub(crate) fn respond(
    format: Format,
    text: impl FnOnce() -> String,
    html: impl FnOnce(&str) -> String,
) -> Result<Response, ApiError> {
    let vary = (VARY, HeaderValue::from_static("accept"));
    let no_store = (CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(match format {
        Format::Text => (
            [
                (
                    CONTENT_TYPE,
                    HeaderValue::from_static("text/plain; charset=utf-8"),
                ),
                vary,
                no_store,
            ],
            text(),
        )
            .into_response(),
        Format::Html => {
            let nonce = nonce();
            let csp = format!(
                "default-src 'none'; style-src 'nonce-{nonce}'; script-src 'nonce-{nonce}'; \
                 img-src data:; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
            );
            let csp = HeaderValue::from_str(&csp)
                .map_err(|e| ApiError::Internal(anyhow::anyhow!("receipt CSP header: {e}")))?;
            (
                [
                    (
                        CONTENT_TYPE,
                        HeaderValue::from_static("text/html; charset=utf-8"),
                    ),
                    (CONTENT_SECURITY_POLICY, csp),
                    vary,
                    no_store,
                ],
                html(&nonce),
            )
                .into_response()
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accept_picks_the_format() {
        let browser = "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8";
        assert_eq!(negotiate(Some(browser)), Some(Format::Html));
        assert_eq!(negotiate(None), Some(Format::Text));
        assert_eq!(negotiate(Some("*/*")), Some(Format::Text));
        assert_eq!(negotiate(Some("text/*")), Some(Format::Text));
        assert_eq!(negotiate(Some("text/plain")), Some(Format::Text));
        assert_eq!(negotiate(Some("text/html")), Some(Format::Html));
        assert_eq!(
            negotiate(Some("text/plain;q=0.5, text/html")),
            Some(Format::Html)
        );
        assert_eq!(
            negotiate(Some("text/html;q=0.2, */*;q=0.9")),
            Some(Format::Text)
        );
        assert_eq!(negotiate(Some("application/json")), None);
        assert_eq!(negotiate(Some("text/html;q=0, text/plain;q=0")), None);
        assert_eq!(negotiate(Some("*/*;q=0")), None);
        // A more specific range overrides a wildcard: html refused, plain via */*.
        assert_eq!(negotiate(Some("text/html;q=0, */*")), Some(Format::Text));
        assert_eq!(negotiate(Some("TEXT/HTML")), Some(Format::Html));
    }

    #[test]
    fn qualities_are_read_exactly() {
        assert_eq!(quality("1"), Some(1000));
        assert_eq!(quality("0.8"), Some(800));
        assert_eq!(quality("0.125"), Some(125));
        assert_eq!(quality("1.000"), Some(1000));
        assert_eq!(quality("1.5"), None);
        assert_eq!(quality("2"), None);
        assert_eq!(quality("0.1234"), None);
        assert_eq!(quality("x"), None);
    }
}
