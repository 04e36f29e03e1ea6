//! Extractors whose rejections are [`ApiError`]s, so malformed input is problem+json too.

use axum::body::Bytes;
use axum::extract::rejection::{
    BytesRejection, JsonRejection, MissingJsonContentType, PathRejection, QueryRejection,
};
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::header::CONTENT_TYPE;
use axum::http::{HeaderMap, StatusCode};
use serde::de::DeserializeOwned;

use crate::http::error::ApiError;

/// `Json<T>` whose rejection is problem+json (400 syntax, 422 types/fields, 415, 413).
///
/// JSON Schema (and so `api.yaml`) counts `2.0` as an integer, serde does not: a body that
/// fails only because a whole-number float stands where an integer belongs is read again with
/// those floats made integers. The common body never pays for that second reading.
#[derive(Debug, Clone, Copy, Default)]
pub struct AppJson<T>(pub T);

impl<T, S> FromRequest<S> for AppJson<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        if !is_json(req.headers()) {
            return Err(JsonRejection::from(MissingJsonContentType::default()).into());
        }
        let bytes = Bytes::from_request(req, state).await?;
        if nesting_depth(&bytes) > MAX_JSON_DEPTH {
            return Err(ApiError::BadRequest(format!(
                "the JSON body is nested deeper than {MAX_JSON_DEPTH} levels"
            )));
        }
        match axum::Json::<T>::from_bytes(&bytes) {
            Ok(axum::Json(value)) => Ok(Self(value)),
            Err(rejection @ JsonRejection::JsonDataError(_)) => {
                let retry = serde_json::from_slice::<serde_json::Value>(&bytes)
                    .ok()
                    .and_then(|mut v| integral_floats_to_integers(&mut v).then_some(v))
                    .and_then(|v| serde_json::from_value::<T>(v).ok());
                retry.map(Self).ok_or_else(|| rejection.into())
            }
            Err(rejection) => Err(rejection.into()),
        }
    }
}

/// Deepest nesting of arrays and objects a JSON body may have (a store map needs about 5).
/// serde_json's own limit is 128; a deep body costs stack in every recursive pass over it.
pub const MAX_JSON_DEPTH: usize = 32;

/// The deepest nesting of `[`/`{` in `bytes`, outside strings; one pass, no allocation.
/// Malformed JSON gets a number too; the parser refuses it afterwards.
fn nesting_depth(bytes: &[u8]) -> usize {
    let (mut depth, mut deepest) = (0usize, 0usize);
    let (mut in_string, mut escaped) = (false, false);
    for &b in bytes {
        if in_string {
            match (escaped, b) {
                (true, _) => escaped = false,
                (false, b'\\') => escaped = true,
                (false, b'"') => in_string = false,
                _ => {}
            }
            continue;
        }
        match b {
            b'"' => in_string = true,
            b'[' | b'{' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    deepest
}

/// `application/json` or any `application/*+json`, as `axum::Json` accepts.
fn is_json(headers: &HeaderMap) -> bool {
    let Some(ct) = headers.get(CONTENT_TYPE).and_then(|v| v.to_str().ok()) else {
        return false;
    };
    let essence = ct
        .split(';')
        .next()
        .unwrap_or_default()
        .trim()
        .to_ascii_lowercase();
    essence == "application/json"
        || (essence.starts_with("application/") && essence.ends_with("+json"))
}

/// Turns every float with no fractional part that fits an `i64` into an integer; says whether
/// it changed anything.
fn integral_floats_to_integers(v: &mut serde_json::Value) -> bool {
    use serde_json::Value;
    match v {
        Value::Number(n) if !n.is_i64() && !n.is_u64() => match n.as_f64() {
            // The bounds are exact powers of two; `as` is exact for every whole f64 inside.
            Some(f)
                if f.fract() == 0.0
                    && (-9.223_372_036_854_776e18..9.223_372_036_854_776e18).contains(&f) =>
            {
                *v = Value::from(f as i64);
                true
            }
            _ => false,
        },
        Value::Array(items) => items
            .iter_mut()
            .fold(false, |c, i| integral_floats_to_integers(i) | c),
        Value::Object(map) => map
            .values_mut()
            .fold(false, |c, i| integral_floats_to_integers(i) | c),
        _ => false,
    }
}

/// `Path<T>` whose rejection is a 400 problem+json.
#[derive(Debug, Clone, Copy, FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(ApiError))]
pub struct AppPath<T>(pub T);

/// `Query<T>` whose rejection is a 400 problem+json.
#[derive(Debug, Clone, Copy, FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(ApiError))]
pub struct AppQuery<T>(pub T);

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> Self {
        let status = match &r {
            JsonRejection::BytesRejection(b) => b.status(),
            other => other.status(),
        };
        ApiError::Rejected {
            status,
            detail: r.body_text(),
        }
    }
}

impl From<BytesRejection> for ApiError {
    fn from(r: BytesRejection) -> Self {
        ApiError::Rejected {
            status: r.status(),
            detail: r.body_text(),
        }
    }
}

impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> Self {
        let status = if r.status().is_server_error() {
            StatusCode::INTERNAL_SERVER_ERROR
        } else {
            StatusCode::BAD_REQUEST
        };
        ApiError::Rejected {
            status,
            detail: r.body_text(),
        }
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> Self {
        ApiError::Rejected {
            status: StatusCode::BAD_REQUEST,
            detail: r.body_text(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_floats_become_integers_and_fractions_stay() {
        let mut v = serde_json::json!({"number": 18242.0, "q": [2.0, 2.5], "s": "1.0"});
        assert!(integral_floats_to_integers(&mut v));
        assert_eq!(
            v,
            serde_json::json!({"number": 18242, "q": [2, 2.5], "s": "1.0"})
        );
        let mut plain = serde_json::json!({"number": 3});
        assert!(!integral_floats_to_integers(&mut plain));
        let mut huge = serde_json::json!(1e300);
        assert!(!integral_floats_to_integers(&mut huge));
    }

    #[test]
    fn nesting_is_counted_outside_strings() {
        assert_eq!(nesting_depth(b"{}"), 1);
        assert_eq!(nesting_depth(br#"{"a":[1,{"b":[]}]}"#), 4);
        assert_eq!(nesting_depth(br#"{"a":"[[[[{{{{\"[["}"#), 1);
        assert_eq!(nesting_depth(br#"["\\",[[]]]"#), 3);
        assert_eq!(nesting_depth(b"42"), 0);
        let deep = "[".repeat(33) + &"]".repeat(33);
        assert_eq!(nesting_depth(deep.as_bytes()), 33);
    }

    #[test]
    fn json_content_types() {
        let mut h = HeaderMap::new();
        assert!(!is_json(&h));
        h.insert(
            CONTENT_TYPE,
            "application/json; charset=utf-8".parse().unwrap(),
        );
        assert!(is_json(&h));
        h.insert(CONTENT_TYPE, "application/problem+json".parse().unwrap());
        assert!(is_json(&h));
        h.insert(CONTENT_TYPE, "text/plain".parse().unwrap());
        assert!(!is_json(&h));
    }
}
