//! `GET /api/openapi.json` — generated from the handlers and types — and
//! the offline page that renders it (`/api/docs`).

use std::sync::Arc;

use axum::Json;
use axum::extract::Extension;
use axum::http::header;
use axum::response::IntoResponse;
use utoipa::OpenApi;
use utoipa::openapi::path::Operation;
use utoipa::openapi::{ContentBuilder, Ref, RefOr, ResponseBuilder};

use super::assets;
use super::error::ErrorBody;
use crate::telemetry::Tick;

/// The document's fixed parts; the paths come from the router.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "mwr daemon API",
        description = "Drive a Mecanum-wheeled robot: upload paths, start and stop runs, stream live pose, \
                       calibrate the linearizer. Units are in field names (mm, mm/s, s, degrees); headings are \
                       counter-clockwise, 0 = facing world +y. Every error is `{\"error\": \"…\"}` naming the \
                       problem. `GET /api/ws` streams one `Tick` JSON message per control tick.",
        license(name = "MIT OR Apache-2.0")
    ),
    components(schemas(ErrorBody, Tick)),
    tags(
        (name = "status", description = "Health, status and metrics"),
        (name = "paths", description = "Paths to track"),
        (name = "runs", description = "Runs: start, stop, results, telemetry"),
        (name = "robot", description = "The robot description, e-stop, run defaults, pose"),
        (name = "doctor", description = "Bring-up: the mice judge the wiring against the description"),
        (name = "calibration", description = "The linearizer and the calibration procedure"),
        (name = "sim", description = "The embedded twin (only without --serial)"),
        (name = "docs", description = "This document")
    )
)]
pub struct ApiDoc;

fn error_response(description: &str) -> RefOr<utoipa::openapi::Response> {
    RefOr::T(
        ResponseBuilder::new()
            .description(description)
            .content(
                "application/json",
                ContentBuilder::new().schema(Some(Ref::from_schema_name("ErrorBody"))).build(),
            )
            .build(),
    )
}

fn add(op: &mut Operation, status: &str, description: &str) {
    op.responses.responses.entry(status.to_string()).or_insert_with(|| error_response(description));
}

/// Every request type here refuses unknown fields, and no response carries
/// fields its type does not declare: say so on every object schema, which
/// the derive does not do for enum variants.
fn close_objects(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(o) => {
            if o.contains_key("properties") && !o.contains_key("additionalProperties") {
                o.insert("additionalProperties".into(), serde_json::Value::Bool(false));
            }
            o.values_mut().for_each(close_objects);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(close_objects),
        _ => {}
    }
}

/// A `#[serde(flatten)]` field comes out of the derive as an `allOf` of
/// its type and the rest of the struct; closed one by one, each half would
/// refuse the other half's fields. Merge such an `allOf` into one object
/// (properties and `required` of every member, `$ref`s resolved) before the
/// objects are closed.
fn merge_flattened(v: &mut serde_json::Value, schemas: &serde_json::Value) {
    use serde_json::{Map, Value};
    let resolve = |m: &Value| -> Option<Value> {
        match m.get("$ref").and_then(Value::as_str) {
            Some(r) => schemas.get(r.strip_prefix("#/components/schemas/")?).cloned(),
            None => Some(m.clone()),
        }
    };
    match v {
        Value::Object(o) => {
            let parts = o.get("allOf").and_then(Value::as_array).filter(|a| a.len() > 1).and_then(|a| {
                a.iter()
                    .map(resolve)
                    .collect::<Option<Vec<_>>>()
                    .filter(|parts| parts.iter().all(|p| p.get("properties").is_some_and(Value::is_object)))
            });
            if let Some(parts) = parts {
                let (mut props, mut required) = (Map::new(), Vec::new());
                for p in parts {
                    if let Some(Value::Object(ps)) = p.get("properties") {
                        props.extend(ps.clone());
                    }
                    if let Some(Value::Array(r)) = p.get("required") {
                        required.extend(r.iter().cloned());
                    }
                }
                o.remove("allOf");
                o.insert("type".into(), "object".into());
                o.insert("properties".into(), Value::Object(props));
                o.insert("required".into(), Value::Array(required));
            }
            o.values_mut().for_each(|c| merge_flattened(c, schemas));
        }
        Value::Array(a) => a.iter_mut().for_each(|c| merge_flattened(c, schemas)),
        _ => {}
    }
}

/// The document as served: [`finish`]ed, flattened structs merged, every
/// object closed.
pub fn served(doc: utoipa::openapi::OpenApi) -> serde_json::Value {
    let mut v = serde_json::to_value(finish(doc)).unwrap_or_default();
    let schemas = v.pointer("/components/schemas").cloned().unwrap_or_default();
    merge_flattened(&mut v, &schemas);
    close_objects(&mut v);
    v
}

/// Adds the errors every operation of a kind can answer with — so that
/// no status the server sends is undocumented — and the version.
pub fn finish(mut doc: utoipa::openapi::OpenApi) -> utoipa::openapi::OpenApi {
    doc.info.version = env!("CARGO_PKG_VERSION").to_string();
    for (path, item) in doc.paths.paths.iter_mut() {
        let ops = [&mut item.get, &mut item.put, &mut item.post, &mut item.delete];
        for op in ops.into_iter() {
            let Some(op) = op.as_mut() else { continue };
            let has_params = op.parameters.as_ref().is_some_and(|p| !p.is_empty());
            if op.request_body.is_some() {
                add(op, "400", "malformed JSON, or not a JSON object");
                add(op, "413", "the body is larger than 4 MiB");
                add(op, "415", "the body is not declared `Content-Type: application/json`");
                add(op, "422", "a field is invalid (the message names it)");
            }
            if has_params {
                add(op, "400", "a path or query parameter is malformed");
            }
            if path != "/api/health" {
                add(op, "401", "missing or wrong bearer token (only when the daemon has one)");
            }
            add(op, "403", "sent by a web page of another origin");
            add(op, "421", "the Host header does not name this daemon");
            add(op, "503", "the daemon is shutting down");
        }
    }
    doc
}

/// `GET /api/openapi.json`: this document.
#[utoipa::path(get, path = "/api/openapi.json", tag = "docs", operation_id = "openapi",
    responses((status = 200, description = "the OpenAPI 3.1 document", content_type = "application/json", body = Object)))]
pub async fn openapi(Extension(doc): Extension<Arc<serde_json::Value>>) -> Json<serde_json::Value> {
    Json((*doc).clone())
}

/// `GET /api/docs`: the document rendered, offline.
#[utoipa::path(get, path = "/api/docs", tag = "docs", operation_id = "docs_page",
    responses((status = 200, description = "an HTML page rendering /api/openapi.json", content_type = "text/html")))]
pub async fn page() -> impl IntoResponse {
    let (_, body) = assets::find("api.html").unwrap_or(("", b""));
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], body)
}

#[cfg(test)]
mod tests {
    /// `/api/status` flattens the published status into its response: the
    /// served schema must be one closed object that names both halves'
    /// fields, or a validator refuses every status the daemon sends.
    #[test]
    fn flattened_structs_are_one_closed_object() {
        let doc = crate::daemon::api::openapi_document();
        let s = &doc["components"]["schemas"]["StatusResponse"];
        assert!(s.get("allOf").is_none(), "{s}");
        assert_eq!(s["additionalProperties"], false);
        for field in ["link", "pose", "run", "faults", "ws_clients", "sim"] {
            assert!(s["properties"].get(field).is_some(), "{field} missing from {s}");
        }
        let required = s["required"].as_array().unwrap();
        assert!(required.iter().any(|r| r == "link") && required.iter().any(|r| r == "sim"));
        assert!(!doc.to_string().contains("\"allOf\":[{\"$ref\":\"#/components/schemas/Status\""));
    }
}
