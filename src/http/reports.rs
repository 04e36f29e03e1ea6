//! `GET /api/v1/reports/day?date=YYYY-MM-DD`: the day's report (`domain::report`) of a day in
//! the store's time zone, as `application/json` or `text/csv`, chosen by `Accept`.
//!
//! `text/csv` when `Accept` names it (or `text/*`) with a higher quality than
//! `application/json`; JSON otherwise, and with no `Accept`; 406 when it allows neither.

use std::sync::Arc;

use axum::Router;
use axum::extract::State;
use axum::http::header::{ACCEPT, CACHE_CONTROL, CONTENT_DISPOSITION, CONTENT_TYPE, VARY};
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Deserialize;

use super::auth::Allowed;
use super::extract::AppQuery;
use super::live::Staff;
use crate::config::Config;
use crate::db::Db;
use crate::http::error::ApiError;
use crate::state::AppState;

/// `/api/v1/reports/day`.
pub fn router() -> Router<AppState> {
    Router::new().route("/api/v1/reports/day", get(day))
}

/// The query.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DayQuery {
    /// `YYYY-MM-DD`.
    date: String,
}

/// The two forms of the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Json,
    Csv,
}

/// The format `accept` asks for; `None` for 406.
fn negotiate(accept: Option<&str>) -> Option<Format> {
    let Some(accept) = accept.map(str::trim).filter(|a| !a.is_empty()) else {
        return Some(Format::Json);
    };
    // (specificity, quality in thousandths) of the best range for each; -1: not matched.
    let (mut json, mut csv) = ((-1, 0u16), (-1, 0u16));
    for range in accept.split(',') {
        let mut parts = range.split(';');
        let media = parts.next().unwrap_or("").trim().to_ascii_lowercase();
        let q = parts
            .filter_map(|p| p.split_once('='))
            .find(|(k, _)| k.trim().eq_ignore_ascii_case("q"))
            .map_or(1000, |(_, v)| {
                v.trim()
                    .parse::<f32>()
                    .ok()
                    .filter(|q| (0.0..=1.0).contains(q))
                    .map_or(0, |q| (q * 1000.0).round() as u16)
            });
        for (best, kind, sub) in [
            (&mut json, "application", "json"),
            (&mut csv, "text", "csv"),
        ] {
            let s = match media.split_once('/') {
                Some(("*", "*")) => 0,
                Some((k, "*")) if k == kind => 1,
                Some((k, s)) if k == kind && s == sub => 2,
                _ => -1,
            };
            if s > best.0 {
                *best = (s, q);
            }
        }
    }
    match (json.1, csv.1) {
        (0, 0) => None,
        (j, c) if c > j => Some(Format::Csv),
        _ => Some(Format::Json),
    }
}

async fn day(
    State(db): State<Db>,
    State(config): State<Arc<Config>>,
    _staff: Allowed<Staff>,
    AppQuery(query): AppQuery<DayQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let accept = headers.get(ACCEPT).and_then(|v| v.to_str().ok());
    let format = negotiate(accept).ok_or_else(|| ApiError::Rejected {
        status: StatusCode::NOT_ACCEPTABLE,
        detail: "the report is application/json or text/csv; Accept allows neither".into(),
    })?;
    let date: jiff::civil::Date = query
        .date
        .parse()
        .ok()
        .filter(|_| query.date.len() == 10)
        .ok_or_else(|| {
            ApiError::Invalid(format!(
                "date: {:?} is no day; expected YYYY-MM-DD",
                query.date
            ))
        })?;
    let report = crate::runtime::reports::day(&db, &config.store, date).await?;
    let vary = (VARY, HeaderValue::from_static("accept"));
    let no_store = (CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(match format {
        Format::Json => (
            [
                (CONTENT_TYPE, HeaderValue::from_static("application/json")),
                vary,
                no_store,
            ],
            serde_json::to_string(&report)
                .map_err(|e| ApiError::Internal(anyhow::anyhow!("report JSON: {e}")))?,
        )
            .into_response(),
        Format::Csv => {
            let name = format!("attachment; filename=\"tillway-day-{date}.csv\"");
            let disposition = HeaderValue::from_str(&name)
                .map_err(|e| ApiError::Internal(anyhow::anyhow!("report header: {e}")))?;
            (
                [
                    (
                        CONTENT_TYPE,
                        HeaderValue::from_static("text/csv; charset=utf-8; header=present"),
                    ),
                    (CONTENT_DISPOSITION, disposition),
                    vary,
                    no_store,
                ],
                report.csv(),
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
        assert_eq!(negotiate(None), Some(Format::Json));
        assert_eq!(negotiate(Some("*/*")), Some(Format::Json));
        assert_eq!(negotiate(Some("application/json")), Some(Format::Json));
        assert_eq!(negotiate(Some("text/csv")), Some(Format::Csv));
        assert_eq!(negotiate(Some("text/*")), Some(Format::Csv));
        assert_eq!(
            negotiate(Some("application/json;q=0.5, text/csv")),
            Some(Format::Csv)
        );
        assert_eq!(
            negotiate(Some("text/csv;q=0.2, */*;q=0.8")),
            Some(Format::Json)
        );
        assert_eq!(negotiate(Some("text/html")), None);
        assert_eq!(negotiate(Some("text/csv;q=0, application/json;q=0")), None);
    }
}
