//! Request extractors that reject in the API's own words: strict JSON
//! bodies, path parameters and queries, each error naming what was wrong.

use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, PathRejection, QueryRejection};
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::StatusCode;
use axum::http::request::Parts;
use serde::de::DeserializeOwned;

use super::error::ApiError;
use crate::control::bounds::Bound;

/// A JSON body, strictly: an object (not an array or a scalar), nothing
/// after it, no unknown fields (the types deny them), every error naming
/// the field. 400 for malformed JSON, 422 for JSON of the wrong shape.
pub struct JsonBody<T>(pub T);

/// The raw bytes of a JSON body: declared `application/json` (415
/// otherwise), the size limit turned into a JSON 413.
pub struct RawBody(pub Bytes);

fn body_error(e: BytesRejection) -> ApiError {
    let status = e.status();
    if status == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError(status, format!("request body too large: at most {} bytes", super::limits::BODY_LIMIT))
    } else {
        ApiError(status, format!("request body: {}", e.body_text()))
    }
}

impl<S: Send + Sync> FromRequest<S> for RawBody {
    type Rejection = ApiError;

    /// The body of a request declared `application/json` (415 otherwise).
    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        super::guard::content_type(req.method(), req.headers())?;
        Bytes::from_request(req, state).await.map(RawBody).map_err(body_error)
    }
}

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let RawBody(bytes) = RawBody::from_request(req, state).await?;
        parse_json(&bytes).map(JsonBody)
    }
}

/// Parses a JSON object strictly (see [`JsonBody`]).
pub fn parse_json<T: DeserializeOwned>(body: &[u8]) -> Result<T, ApiError> {
    match body.iter().find(|b| !b.is_ascii_whitespace()) {
        None => return Err(ApiError::bad("the request needs a JSON object body")),
        Some(b'{') => {}
        Some(b'[') => return Err(ApiError::invalid("expected a JSON object, got an array")),
        Some(_) => {
            // Malformed, or a scalar: tell the two apart for the message.
            return Err(match serde_json::from_slice::<serde_json::Value>(body) {
                Ok(_) => ApiError::invalid("expected a JSON object, got a scalar"),
                Err(e) => ApiError::bad(format!("malformed JSON: {e}")),
            });
        }
    }
    // Syntax first (this also refuses anything after the object) …
    let mut value: serde_json::Value =
        serde_json::from_slice(body).map_err(|e| ApiError::bad(format!("malformed JSON: {e}")))?;
    // … then the shape (an object wherever the schema says object, see
    // `strict_json`). JSON has one number type: `3.0` is the integer 3
    // (as JSON Schema says), so integral floats are made integers first.
    integral_floats_to_ints(&mut value);
    crate::strict_json::from_value::<T>(&value)
        .map_err(|e| ApiError::invalid(crate::strict_json::field_message(e)))
}

/// Largest integer an `f64` holds exactly.
const EXACT_INT: f64 = 9_007_199_254_740_992.0;

fn integral_floats_to_ints(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Number(n) if n.is_f64() => {
            if let Some(x) = n.as_f64()
                && x.fract() == 0.0
                && x.abs() <= EXACT_INT
            {
                *n = serde_json::Number::from(x as i64);
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(integral_floats_to_ints),
        serde_json::Value::Object(o) => o.values_mut().for_each(integral_floats_to_ints),
        _ => {}
    }
}

/// Path parameters, rejected as JSON 400 naming the parameter.
pub struct ApiPath<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned + Send> FromRequestParts<S> for ApiPath<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match axum::extract::Path::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Path(v)) => Ok(ApiPath(v)),
            Err(PathRejection::FailedToDeserializePathParams(e)) => {
                Err(ApiError::bad(format!("path parameter: {}", e.body_text())))
            }
            Err(e) => Err(ApiError(e.status(), e.body_text())),
        }
    }
}

/// A query string, rejected as JSON 400 naming the parameter.
pub struct ApiQuery<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match axum::extract::Query::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Query(v)) => Ok(ApiQuery(v)),
            Err(QueryRejection::FailedToDeserializeQueryString(e)) => {
                Err(ApiError::bad(format!("query: {}", e.body_text())))
            }
            Err(e) => Err(ApiError::bad(e.body_text())),
        }
    }
}

/// Checks `lo < v ≤ hi` (or `lo ≤ v` when `lo_inclusive`), naming the field.
pub fn check_range(
    field: &'static str,
    v: f64,
    lo: f64,
    hi: f64,
    lo_inclusive: bool,
) -> Result<f64, ApiError> {
    let bound = if lo_inclusive { Bound::closed(field, lo, hi) } else { Bound::open(field, lo, hi) };
    Ok(bound.check(v)?)
}

/// An empty request body (`{}`), for actions that take no parameters.
#[derive(Debug, Default, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Empty {}

/// Checks a name: 1 to 200 characters (not bytes), none of them a control character.
pub fn check_name(field: &str, name: &str) -> Result<(), ApiError> {
    let n = name.chars().count();
    if n == 0 || n > NAME_MAX_CHARS {
        return Err(ApiError::invalid(format!(
            "field `{field}` must be 1 to {NAME_MAX_CHARS} characters, got {n}"
        )));
    }
    if let Some(c) = name.chars().find(|c| c.is_control()) {
        return Err(ApiError::invalid(format!(
            "field `{field}` may not contain control characters (found U+{:04X})",
            c as u32
        )));
    }
    Ok(())
}

/// Longest name, in characters. (The OpenAPI documents say the same with
/// `maxLength: 200` and a pattern excluding control characters.)
pub const NAME_MAX_CHARS: usize = 200;

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Body {
        speed_mm_s: f64,
    }

    #[test]
    fn strict_json_names_the_problem() {
        let e = parse_json::<Body>(br#"{"speed_mm_s": "fast"}"#).unwrap_err();
        assert_eq!(e.0, StatusCode::UNPROCESSABLE_ENTITY);
        assert!(e.1.contains("speed_mm_s"), "{}", e.1);
        assert_eq!(parse_json::<Body>(br#"{"speed_mm_s": NaN}"#).unwrap_err().0, StatusCode::BAD_REQUEST);
        let e = parse_json::<Body>(br#"{"speed_mm_s": 1} xyz"#).unwrap_err();
        assert_eq!(e.0, StatusCode::BAD_REQUEST, "trailing garbage: {}", e.1);
        let e = parse_json::<Body>(b"[1]").unwrap_err();
        assert_eq!(e.0, StatusCode::UNPROCESSABLE_ENTITY, "an array is not an object: {}", e.1);
        assert_eq!(parse_json::<Body>(b"5").unwrap_err().0, StatusCode::UNPROCESSABLE_ENTITY);
        let e = parse_json::<Body>(br#"{"speed_mm_s": 1, "x": 2}"#).unwrap_err();
        assert!(e.1.contains("unknown field `x`"), "{}", e.1);
        #[derive(Debug, serde::Deserialize)]
        struct Id {
            id: u8,
        }
        assert_eq!(parse_json::<Id>(br#"{"id": 7.0}"#).unwrap().id, 7, "7.0 is the integer 7");
        assert!(parse_json::<Id>(br#"{"id": 7.5}"#).is_err());
        assert!(parse_json::<Body>(b" {\"speed_mm_s\": 1}\n ").is_ok());
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Outer {
            inner: Body,
        }
        let e = parse_json::<Outer>(br#"{"inner": [1]}"#).unwrap_err();
        assert_eq!(e.0, StatusCode::UNPROCESSABLE_ENTITY, "a struct from an array: {}", e.1);
        assert!(e.1.starts_with("field `inner`: invalid type: sequence"), "{}", e.1);
        let e = check_range("pos_kp", f64::INFINITY, 0.0, 20.0, false).unwrap_err();
        assert!(e.1.contains("pos_kp"));
    }

    #[test]
    fn names_count_characters_and_refuse_control_characters() {
        assert!(check_name("name", &"é".repeat(200)).is_ok(), "200 characters, 400 bytes");
        assert!(check_name("name", &"é".repeat(201)).unwrap_err().1.contains("201"));
        assert!(check_name("name", "").is_err());
        assert!(check_name("name", "a\u{7}b").unwrap_err().1.contains("U+0007"));
    }
}
