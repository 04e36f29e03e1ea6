//! Liveness, readiness and the Prometheus metrics endpoint (no token needed).

use axum::Json;
use axum::Router;
use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::response::IntoResponse;
use axum::routing::get;
use serde_json::{Value, json};

use crate::db::{Backend, Db};
use crate::http::error::ApiError;
use crate::state::AppState;
use crate::telemetry::Metrics;

/// `/api/v1/health`, `/api/v1/ready`, `/metrics`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/health", get(health))
        .route("/api/v1/ready", get(ready))
        .route("/metrics", get(metrics))
        .route("/api.yaml", get(api_yaml))
}

async fn health() -> Json<Value> {
    Json(json!({"status": "ok"}))
}

async fn ready(State(db): State<Db>) -> Result<Json<Value>, ApiError> {
    db.ping()
        .await
        .map_err(|_| ApiError::Unavailable("database unreachable".into()))?;
    let database = match db.backend() {
        Backend::Sqlite => "sqlite",
        Backend::Postgres => "postgres",
    };
    Ok(Json(json!({"status": "ready", "database": database})))
}

async fn metrics(State(metrics): State<Metrics>, State(db): State<Db>) -> impl IntoResponse {
    (
        [(CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")],
        metrics.render(db.pool_stats()),
    )
}

/// The contract, compiled in so the binary always serves the document it was built with.
const API_YAML: &str = include_str!("../../api.yaml");

async fn api_yaml() -> impl IntoResponse {
    ([(CONTENT_TYPE, "application/yaml")], API_YAML)
}
