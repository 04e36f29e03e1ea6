//! HTTP: the router, its layers, and one file of handlers per resource.
//!
//! axum only. Handlers extract, make one call into `runtime`/`db`/`domain`, and map the result;
//! no SQL and no arithmetic here. Every error response, including those made by layers and the
//! fallback (404, 405, 413, timeouts), leaves as `application/problem+json`.

pub mod actor;
pub mod auth;
pub mod bills;
pub mod cashier;
pub mod codes;
pub mod devices;
pub mod error;
mod error_map;
pub mod extract;
pub mod health;
pub mod live;
pub mod map;
pub mod products;
pub mod receipts;
pub mod refunds;
pub mod reports;
pub mod security;
pub mod serve;
pub mod sessions;
pub mod simulations;
pub mod ws;

use std::path::PathBuf;
use std::time::Instant;

use axum::Router;
use axum::extract::{DefaultBodyLimit, MatchedPath, Request, State};
use axum::http::StatusCode;
use axum::http::header::CONTENT_TYPE;
use axum::middleware::{self, Next};
use axum::response::Response;
use tower_http::request_id::{
    MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;

use self::error::{PROBLEM_JSON, problem};
use crate::state::AppState;
use crate::telemetry::Metrics;

/// Where the dashboard's files are: `TILLWAY_STATIC_DIR`, else `static/` of the source tree
/// when it exists, else `./static`.
pub fn static_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("TILLWAY_STATIC_DIR") {
        return dir.into();
    }
    let built = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/static"));
    if built.is_dir() {
        built
    } else {
        PathBuf::from("static")
    }
}

/// The whole application router with its layers.
pub fn router(state: AppState) -> Router {
    let cfg = state.config.clone();
    let x_request_id = axum::http::HeaderName::from_static("x-request-id");
    Router::new()
        .merge(health::router())
        .merge(devices::router())
        .merge(products::router())
        .merge(codes::router())
        .merge(bills::router())
        .merge(simulations::router())
        .merge(map::router())
        .merge(sessions::router())
        .merge(ws::router())
        .merge(cashier::router())
        // The living store (engineer "live").
        .merge(live::router())
        // Receipts (engineer "receipts").
        .merge(receipts::router())
        // Refunds (issue 13).
        .merge(refunds::router())
        .merge(reports::router())
        .fallback_service(cashier::static_files())
        .layer(DefaultBodyLimit::max(cfg.body_limit_bytes))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::SERVICE_UNAVAILABLE,
            cfg.request_timeout,
        ))
        // Outside the timeout, so its bare 503 becomes problem+json too.
        .layer(middleware::from_fn(problem_for_bare_errors))
        // --- trust (issue 6): Origin check, in-flight limit, CORS, security headers ---
        .layer(middleware::from_fn_with_state(
            cfg.clone(),
            security::check_origin,
        ))
        .layer(
            tower::ServiceBuilder::new()
                .layer(axum::error_handling::HandleErrorLayer::new(
                    security::overloaded,
                ))
                .layer(tower::load_shed::LoadShedLayer::new())
                .layer(tower::limit::GlobalConcurrencyLimitLayer::new(
                    cfg.trust.max_in_flight,
                )),
        )
        .layer(tower::util::option_layer(security::cors(&cfg.trust)))
        .layer(middleware::from_fn(security::security_headers))
        // --- end of the trust block ---
        .layer(middleware::from_fn_with_state(
            state.metrics.clone(),
            record_metrics,
        ))
        .layer(PropagateRequestIdLayer::new(x_request_id.clone()))
        .layer(
            TraceLayer::new_for_http().make_span_with(|req: &Request| {
                let route = req
                    .extensions()
                    .get::<MatchedPath>()
                    .map_or("unmatched", MatchedPath::as_str);
                let id = req
                    .headers()
                    .get("x-request-id")
                    .and_then(|v| v.to_str().ok())
                    .unwrap_or("");
                // DEBUG, not INFO: an enabled span costs ~7 µs of formatting per request, a
                // third of a code lookup (measured with wrk, see docs/performance.md). Errors are logged
                // where they happen, with what they need.
                tracing::debug_span!("http", http.method = %req.method(), http.route = route, request.id = id)
            }),
        )
        .layer(SetRequestIdLayer::new(x_request_id, CountingRequestId::new()))
        .with_state(state)
}

/// Request ids `<process>-<n>`: unique per process start, and unlike a v4 UUID they cost no
/// `getrandom` system call per request.
#[derive(Debug, Clone)]
struct CountingRequestId {
    process: u32,
    next: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl CountingRequestId {
    fn new() -> Self {
        Self {
            process: rand::random(),
            next: Default::default(),
        }
    }
}

impl MakeRequestId for CountingRequestId {
    fn make_request_id<B>(&mut self, _req: &axum::http::Request<B>) -> Option<RequestId> {
        let n = self.next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        axum::http::HeaderValue::from_str(&format!("{:08x}-{n}", self.process))
            .ok()
            .map(RequestId::new)
    }
}

/// Counts every response by matched route, method and status, with its latency.
async fn record_metrics(State(metrics): State<Metrics>, req: Request, next: Next) -> Response {
    let start = Instant::now();
    let method = req.method().clone();
    // MatchedPath is an Arc<str> inside: cloning it does not allocate.
    let route = req.extensions().get::<MatchedPath>().cloned();
    let res = next.run(req).await;
    let route = route.as_ref().map_or("unmatched", MatchedPath::as_str);
    metrics.record_request(
        method.as_str(),
        route,
        res.status().as_u16(),
        start.elapsed(),
    );
    res
}

/// Turns any error response that is not problem+json yet (axum's 405, the static 404, a
/// timeout) into one, so clients see one error format.
async fn problem_for_bare_errors(req: Request, next: Next) -> Response {
    let res = next.run(req).await;
    let status = res.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return res;
    }
    let is_problem = res
        .headers()
        .get(CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(PROBLEM_JSON.as_bytes()));
    if is_problem {
        return res;
    }
    let detail = match status {
        StatusCode::NOT_FOUND => "no such resource".to_owned(),
        StatusCode::METHOD_NOT_ALLOWED => "method not allowed on this resource".to_owned(),
        StatusCode::PAYLOAD_TOO_LARGE => "request body too large".to_owned(),
        s => s.canonical_reason().unwrap_or("error").to_owned(),
    };
    let mut out = problem(status, Some(detail), None);
    if let Some(allow) = res.headers().get(axum::http::header::ALLOW) {
        out.headers_mut()
            .insert(axum::http::header::ALLOW, allow.clone());
    }
    out
}
