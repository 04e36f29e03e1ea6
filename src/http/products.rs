//! The catalogue: product CRUD for admins, reads and search for every device, CSV import.

use axum::Json;
use axum::Router;
use axum::body::{Body, to_bytes};
use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::http::{HeaderMap, StatusCode};
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::auth::{AdminRole, Allowed, Auth};
use super::extract::{AppJson, AppPath, AppQuery};
use std::sync::Arc;

use crate::config::Config;
use crate::db::{self, Db};
use crate::domain::gtin::Gtin;
use crate::domain::import::parse_products;
use crate::domain::product::{Product, ProductDraft};
use crate::http::error::ApiError;
use crate::runtime::catalogue::Catalogue;
use crate::state::AppState;

/// Default page size of the product search.
pub const DEFAULT_LIMIT: i64 = 50;
/// Largest page size of the product search.
pub const MAX_LIMIT: i64 = 500;

/// `/api/v1/products…`.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/v1/products", get(search))
        .route("/api/v1/products/import", post(import))
        .route(
            "/api/v1/products/{gtin}",
            get(read).put(replace).delete(remove),
        )
}

fn parse_gtin(s: &str) -> Result<Gtin, ApiError> {
    Ok(Gtin::parse(s)?)
}

async fn read(
    State(catalogue): State<Catalogue>,
    _auth: Auth,
    AppPath(gtin): AppPath<String>,
) -> Result<Json<Product>, ApiError> {
    let gtin = parse_gtin(&gtin)?;
    catalogue
        .get(&gtin)
        .map(|p| Json((*p).clone()))
        .ok_or_else(|| ApiError::not_found("product", gtin))
}

async fn replace(
    State(catalogue): State<Catalogue>,
    State(db): State<Db>,
    _admin: Allowed<AdminRole>,
    AppPath(gtin): AppPath<String>,
    AppJson(draft): AppJson<ProductDraft>,
) -> Result<(StatusCode, Json<Product>), ApiError> {
    let gtin = parse_gtin(&gtin)?;
    let product = draft
        .validate()
        .map_err(|e| ApiError::Invalid(e.to_string()))?;
    if product.gtin != gtin {
        return Err(ApiError::Invalid(format!(
            "gtin in the body ({}) differs from the one in the path ({gtin})",
            product.gtin
        )));
    }
    let created = catalogue.put(&db, product.clone()).await?;
    let status = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((status, Json(product)))
}

async fn remove(
    State(catalogue): State<Catalogue>,
    State(db): State<Db>,
    _admin: Allowed<AdminRole>,
    AppPath(gtin): AppPath<String>,
) -> Result<StatusCode, ApiError> {
    let gtin = parse_gtin(&gtin)?;
    catalogue.delete(&db, &gtin).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Debug, Deserialize)]
struct SearchQuery {
    #[serde(default)]
    q: String,
    limit: Option<i64>,
    cursor: Option<String>,
}

#[derive(Debug, Serialize)]
struct Page {
    items: Vec<Product>,
    next_cursor: Option<String>,
}

async fn search(
    State(db): State<Db>,
    _auth: Auth,
    AppQuery(query): AppQuery<SearchQuery>,
) -> Result<Json<Page>, ApiError> {
    let limit = query.limit.unwrap_or(DEFAULT_LIMIT);
    if !(1..=MAX_LIMIT).contains(&limit) {
        return Err(ApiError::BadRequest(format!(
            "limit must be 1 to {MAX_LIMIT}"
        )));
    }
    if query.q.chars().count() > 200 {
        return Err(ApiError::BadRequest("q: at most 200 characters".into()));
    }
    // Product names hold no control characters, and PostgreSQL refuses a NUL in text outright.
    if query.q.chars().any(char::is_control) {
        return Err(ApiError::BadRequest("q: no control characters".into()));
    }
    let cursor = match query.cursor.as_deref().filter(|c| !c.is_empty()) {
        Some(c) => {
            Some(Gtin::parse(c).map_err(|_| ApiError::BadRequest("cursor is not valid".into()))?)
        }
        None => None,
    };
    let items = db::products::search(&db, query.q.trim(), cursor.as_ref(), limit + 1).await?;
    let mut items = items;
    let next_cursor = if items.len() as i64 > limit {
        items.truncate(limit as usize);
        items.last().map(|p| p.gtin.as_str().to_owned())
    } else {
        None
    };
    Ok(Json(Page { items, next_cursor }))
}

async fn import(
    State(catalogue): State<Catalogue>,
    State(db): State<Db>,
    State(config): State<Arc<Config>>,
    _admin: Allowed<AdminRole>,
    headers: HeaderMap,
    body: Body,
) -> Result<Json<Value>, ApiError> {
    let is_csv = headers
        .get(CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.trim_start().to_ascii_lowercase().starts_with("text/csv"));
    if !is_csv {
        return Err(ApiError::Rejected {
            status: StatusCode::UNSUPPORTED_MEDIA_TYPE,
            detail: "expected Content-Type: text/csv".into(),
        });
    }
    let bytes = to_bytes(body, config.import_limit_bytes)
        .await
        .map_err(|_| ApiError::Rejected {
            status: StatusCode::PAYLOAD_TOO_LARGE,
            detail: format!(
                "the file is larger than {} bytes",
                config.import_limit_bytes
            ),
        })?;
    let text = std::str::from_utf8(&bytes)
        .map_err(|_| ApiError::BadRequest("the file is not UTF-8".into()))?;
    let products = parse_products(text).map_err(ApiError::ImportRejected)?;
    let n = catalogue.put_all(&db, products).await?;
    Ok(Json(json!({ "imported": n })))
}
