//! `POST /api/v1/simulations`: a scenario in, the planner's Result (or its figure) out.
//!
//! Content negotiation by `Accept`: `image/svg+xml` gets the figure, anything else the JSON
//! Result. The work and its bounds live in [`crate::runtime::simulations`].

use axum::Json;
use axum::Router;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::http::header::{ACCEPT, CONTENT_TYPE};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use serde::Deserialize;

use super::auth::{Allowed, Planners};
use super::extract::AppQuery;
use crate::http::error::ApiError;
use crate::planner::FieldKind;
use crate::runtime::simulations::{SimOutput, Simulations};
use crate::state::AppState;

/// The media type of the figure.
pub const SVG: &str = "image/svg+xml";

/// `/api/v1/simulations`.
pub fn router() -> Router<AppState> {
    Router::new().route("/api/v1/simulations", post(simulate))
}

#[derive(Debug, Deserialize)]
struct SimQuery {
    /// `improved` (default) or `classic`.
    #[serde(default)]
    planner: FieldKind,
}

/// Whether the caller asked for the figure.
pub fn wants_svg(headers: &HeaderMap) -> bool {
    headers
        .get_all(ACCEPT)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|m| {
            m.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .eq_ignore_ascii_case(SVG)
        })
}

async fn simulate(
    State(simulations): State<Simulations>,
    _staff: Allowed<Planners>,
    AppQuery(query): AppQuery<SimQuery>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Response, ApiError> {
    let figure = wants_svg(&headers);
    Ok(match simulations.run(body, query.planner, figure).await? {
        SimOutput::Result(r) => Json(r).into_response(),
        SimOutput::Svg(svg) => ([(CONTENT_TYPE, SVG)], svg).into_response(),
    })
}
