//! Layers that protect the server and the browser: security headers on every response, the
//! Origin check (cross-site WebSocket hijacking and cookie-borne writes), CORS only where
//! configured, and the global in-flight limit that sheds load with 503 instead of queueing.

use std::sync::Arc;

use axum::BoxError;
use axum::extract::{Request, State};
use axum::http::header::{self, HeaderName, HeaderValue};
use axum::http::{HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tower_http::cors::{AllowOrigin, CorsLayer};

use super::auth::uses_session_cookie;
use crate::config::{Config, TrustConfig};
use crate::http::error::ApiError;

/// The dashboard's Content-Security-Policy: no inline script, nothing from elsewhere, no
/// framing.
pub const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; \
                       img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'; \
                       base-uri 'none'; form-action 'self'";

/// Adds the security headers to every response that does not set them itself.
pub async fn security_headers(req: Request, next: Next) -> Response {
    let mut res = next.run(req).await;
    let h = res.headers_mut();
    let set = [
        (header::CONTENT_SECURITY_POLICY, CSP),
        (header::X_FRAME_OPTIONS, "DENY"),
        (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        (header::REFERRER_POLICY, "no-referrer"),
    ];
    for (name, value) in set {
        h.entry(name)
            .or_insert_with(|| HeaderValue::from_static(value));
    }
    res
}

/// `scheme://authority` of a URL, lowercase, without a path.
fn origin_of(url: &str) -> Option<String> {
    let (scheme, rest) = url.split_once("://")?;
    let authority = rest.split(['/', '?', '#']).next()?;
    (!authority.is_empty()).then(|| format!("{scheme}://{authority}").to_ascii_lowercase())
}

/// Whether `origin` is this server's own (its `TILLWAY_PUBLIC_URL`, or the request's `Host`
/// over http or https) or one of `TILLWAY_ALLOWED_ORIGINS`.
pub fn origin_allowed(origin: &str, headers: &HeaderMap, cfg: &Config) -> bool {
    let origin = origin.trim().trim_end_matches('/').to_ascii_lowercase();
    if cfg.trust.allowed_origins.contains(&origin) {
        return true;
    }
    if cfg
        .public_url
        .as_deref()
        .and_then(origin_of)
        .is_some_and(|o| o == origin)
    {
        return true;
    }
    let Some(host) = headers.get(header::HOST).and_then(|h| h.to_str().ok()) else {
        return false;
    };
    let host = host.trim().to_ascii_lowercase();
    !host.is_empty() && (origin == format!("http://{host}") || origin == format!("https://{host}"))
}

fn is_websocket_upgrade(headers: &HeaderMap) -> bool {
    headers
        .get(header::UPGRADE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.eq_ignore_ascii_case("websocket"))
}

/// 403 for a WebSocket upgrade, or a write authenticated by the session cookie, whose `Origin`
/// is present and not allowed ([`origin_allowed`]). Without an `Origin` (a device, a tool)
/// the request passes: browsers always send one on these requests.
pub async fn check_origin(State(cfg): State<Arc<Config>>, req: Request, next: Next) -> Response {
    let h = req.headers();
    let unsafe_method = !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    let guarded = is_websocket_upgrade(h) || (unsafe_method && uses_session_cookie(h));
    if guarded && let Some(origin) = h.get(header::ORIGIN) {
        let text = origin.to_str().unwrap_or("");
        if !origin_allowed(text, h, &cfg) {
            return ApiError::Forbidden(format!(
                "requests from origin {text:?} may not use this server's login or WebSockets"
            ))
            .into_response();
        }
    }
    next.run(req).await
}

/// CORS for `TILLWAY_CORS_ORIGINS`; `None` (no CORS headers at all) when there are none.
/// Bearer tokens only: credentials (cookies) are not allowed cross-origin.
pub fn cors(cfg: &TrustConfig) -> Option<CorsLayer> {
    if cfg.cors_origins.is_empty() {
        return None;
    }
    let origins: Vec<HeaderValue> = cfg
        .cors_origins
        .iter()
        .filter_map(|o| HeaderValue::from_str(o).ok())
        .collect();
    Some(
        CorsLayer::new()
            .allow_origin(AllowOrigin::list(origins))
            .allow_methods([Method::GET, Method::POST, Method::PUT, Method::DELETE])
            .allow_headers([header::AUTHORIZATION, header::CONTENT_TYPE])
            .expose_headers([header::RETRY_AFTER, HeaderName::from_static("x-request-id")])
            .max_age(std::time::Duration::from_secs(600)),
    )
}

/// The in-flight limit's refusal (tower's `Overloaded`) as a 503 problem with `Retry-After`.
pub async fn overloaded(err: BoxError) -> Response {
    if err.is::<tower::load_shed::error::Overloaded>() {
        ApiError::Limited {
            status: StatusCode::SERVICE_UNAVAILABLE,
            detail: "the server is handling as many requests as it may".into(),
            retry_after_s: 1,
        }
        .into_response()
    } else {
        ApiError::Internal(anyhow::anyhow!("middleware error: {err}")).into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(pairs: &[(&str, &str)]) -> Config {
        let map: std::collections::HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| ((*k).into(), (*v).into()))
            .collect();
        Config::from_lookup(|k| map.get(k).cloned()).unwrap()
    }

    fn host(h: &str) -> HeaderMap {
        let mut m = HeaderMap::new();
        m.insert(header::HOST, h.parse().unwrap());
        m
    }

    #[test]
    fn own_origin_by_host_public_url_or_list() {
        let c = cfg(&[]);
        let h = host("127.0.0.1:8080");
        assert!(origin_allowed("http://127.0.0.1:8080", &h, &c));
        assert!(origin_allowed("HTTPS://127.0.0.1:8080/", &h, &c));
        assert!(!origin_allowed("http://127.0.0.1:9999", &h, &c));
        assert!(!origin_allowed("http://evil.example", &h, &c));
        assert!(!origin_allowed("null", &h, &c));
        assert!(!origin_allowed(
            "http://evil.example",
            &HeaderMap::new(),
            &c
        ));
        let c = cfg(&[
            ("TILLWAY_PUBLIC_URL", "https://till.shop.example/app"),
            ("TILLWAY_ALLOWED_ORIGINS", "https://ops.example"),
        ]);
        let h = host("10.0.0.5:8080");
        assert!(origin_allowed("https://till.shop.example", &h, &c));
        assert!(origin_allowed("https://ops.example", &h, &c));
        assert!(!origin_allowed("https://other.example", &h, &c));
    }

    #[test]
    fn origins_of_urls() {
        assert_eq!(
            origin_of("https://A.example:8443/x?y").as_deref(),
            Some("https://a.example:8443")
        );
        assert_eq!(origin_of("nonsense"), None);
    }
}
