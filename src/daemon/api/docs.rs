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
        (name = "teleop", description = "Driving by hand, behind a deadman"),
        (name = "doctor", description = "Bring-up: the mice judge the wiring against the description"),
        (name = "calibration", description = "The linearizer and the calibration procedure"),
        (name = "tune", description = "Gains searched on a twin of the robot (`mwr tune`)"),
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

    use crate::control::bounds::Bound;

    /// Whether a settings type accepts `v` in `field`.
    type Validates = fn(&str, f64) -> bool;
    /// Each schema with the prefix its properties take in the bounds' names.
    type Schemas<'a> = &'a [(&'a str, &'a str)];

    /// `{"a": {"b": v}}` for the field `a.b`.
    fn nested(field: &str, v: serde_json::Value) -> serde_json::Value {
        field.rsplit('.').fold(v, |inner, key| serde_json::json!({ key: inner }))
    }

    /// Whole numbers go as JSON integers so integer fields can read them; a
    /// value its type cannot hold (a u8 past 255) is refused.
    fn read<T: serde::de::DeserializeOwned>(field: &str, v: f64) -> Option<T> {
        let n = if v.fract() == 0.0 { serde_json::json!(v as i64) } else { serde_json::json!(v) };
        serde_json::from_value::<T>(nested(field, n)).ok()
    }

    fn accepts<T: serde::de::DeserializeOwned>(field: &str, v: f64, ok: fn(&T) -> bool) -> bool {
        read::<T>(field, v).is_some_and(|c| ok(&c))
    }

    /// A robot description with `field` at `v` validates.
    fn robot_accepts(f: &str, v: f64) -> bool {
        use crate::robot::RobotDescription;
        let Some(mut d) = read::<RobotDescription>(f, v) else { return false };
        // A wheel probed onto another's channel: that wheel takes this
        // one's, so only the bound is judged.
        if let Some(i) = f.strip_prefix("motors.wheel").and_then(|r| r[..1].parse::<usize>().ok()) {
            let mut all = d.motors.all();
            let i = i - 1;
            if let Some(j) = (0..4).find(|&j| j != i && all[j].channel == all[i].channel) {
                all[j].channel = i as u8;
            }
            d.motors = crate::robot::description::Motors::from_array(all);
        }
        d.validate().is_ok()
    }

    fn props(doc: &serde_json::Value, schema: &str) -> serde_json::Map<String, serde_json::Value> {
        let p = doc["components"]["schemas"][schema]["properties"].as_object().cloned();
        p.unwrap_or_else(|| panic!("{schema} is not in the document"))
    }

    /// Every `minimum`/`maximum` the schemas document is a bound of the
    /// table; returns how many were seen.
    fn documented_are_in_the_table(doc: &serde_json::Value, schemas: Schemas, bounds: &[Bound]) -> usize {
        let mut seen = 0;
        for (schema, prefix) in schemas {
            for (field, p) in props(doc, schema) {
                let field = format!("{prefix}{field}");
                let (min, xmin, max) = (p.get("minimum"), p.get("exclusiveMinimum"), p.get("maximum"));
                let b = bounds.iter().find(|b| b.field == field);
                if b.is_some() && min.is_none() && xmin.is_none() && max.is_none() {
                    panic!("{schema}.{field} is bounded by the checks but documents no bound");
                }
                // An integer without a bound of its own is bounded by its type.
                if (min.is_none() && xmin.is_none() && max.is_none())
                    || (b.is_none() && p.to_string().contains("\"integer\""))
                {
                    continue;
                }
                let b =
                    b.unwrap_or_else(|| panic!("{schema}.{field} documents a bound the checks do not know"));
                let lo = min.or(xmin).and_then(|v| v.as_f64());
                assert_eq!(lo, Some(b.lo), "{schema}.{field}: lower bound");
                assert_eq!(min.is_some(), b.lo_inclusive, "{schema}.{field}: lower bound inclusive");
                assert_eq!(max.and_then(|v| v.as_f64()), Some(b.hi), "{schema}.{field}: upper bound");
                seen += 1;
            }
        }
        seen
    }

    /// Every bound of the table is documented, and `validates` accepts its
    /// ends and refuses just past them.
    fn table_is_documented_and_enforced(
        doc: &serde_json::Value,
        schemas: Schemas,
        bounds: &[Bound],
        validates: Validates,
    ) {
        for b in bounds {
            let p = schemas
                .iter()
                .find_map(|(schema, prefix)| {
                    b.field.strip_prefix(prefix).and_then(|f| props(doc, schema).get(f).cloned())
                })
                .unwrap_or_else(|| panic!("{} is not documented", b.field));
            // Just past an end: the next integer, or a hair for a real.
            let (past_hi, past_lo) = if p.to_string().contains("\"integer\"") {
                (b.hi + 1.0, b.lo - 1.0)
            } else {
                (b.hi + b.hi.abs().max(1.0) * 1e-9, b.lo - b.lo.abs().max(1.0) * 1e-9)
            };
            assert!(validates(b.field, b.hi), "{} refuses its documented maximum", b.field);
            assert!(!validates(b.field, past_hi), "{} accepts past its maximum", b.field);
            assert_eq!(validates(b.field, b.lo), b.lo_inclusive, "{} at its lower end", b.field);
            assert!(!validates(b.field, past_lo), "{} accepts below its minimum", b.field);
        }
    }

    /// Every documented bound of a command's settings (and of a robot
    /// description) is the one the supervisor enforces, in both
    /// directions: each `minimum`/`maximum` in the schema is a bound of the
    /// settings' table, and the settings' `validate` accepts each bound's
    /// ends and refuses just past them.
    #[test]
    fn documented_bounds_are_the_enforced_ones() {
        use crate::calibrate::procedure::{CALIBRATION_BOUNDS, CalibrationConfig};
        use crate::control::bounds::{LAG_PLUS, RUN_CONFIG};
        use crate::control::run::RunConfig;
        use crate::doctor::procedure::{DOCTOR_BOUNDS, DoctorConfig};
        use crate::robot::RobotDescription;
        use crate::robot::description::{NAME_MAX_CHARS, ROBOT_BOUNDS};
        let run: Validates = |f, v| accepts::<RunConfig>(f, v, |c| c.validate(f64::INFINITY).is_ok());
        let cal: Validates = |f, v| accepts::<CalibrationConfig>(f, v, |c| c.validate().is_ok());
        let doc_: Validates = |f, v| accepts::<DoctorConfig>(f, v, |c| c.validate().is_ok());
        let robot_schemas: Schemas = &[
            ("RobotDescription", ""),
            ("Wheels", "wheels."),
            ("MotorWiring", "motors.wheel1."),
            ("MotorWiring", "motors.wheel2."),
            ("MotorWiring", "motors.wheel3."),
            ("MotorWiring", "motors.wheel4."),
            ("MouseMount", "mice.mouse1."),
            ("MouseMount", "mice.mouse2."),
            ("Motion", "motion."),
        ];
        let sets: [(Schemas, &[Bound], Validates); 5] = [
            (&[("RunConfig", ""), ("NewRun", ""), ("TuningChange", "")], &RUN_CONFIG, run),
            (&[("LagPlusGains", "lag_plus.")], &LAG_PLUS, run),
            (&[("CalibrationConfig", "")], &CALIBRATION_BOUNDS, cal),
            (&[("DoctorConfig", "")], &DOCTOR_BOUNDS, doc_),
            (robot_schemas, &ROBOT_BOUNDS, robot_accepts),
        ];
        let doc = crate::daemon::api::openapi_document();
        let mut seen = 0;
        for (schemas, bounds, validates) in sets {
            seen += documented_are_in_the_table(&doc, schemas, bounds);
            table_is_documented_and_enforced(&doc, schemas, bounds, validates);
        }
        let all = RUN_CONFIG.len()
            + LAG_PLUS.len()
            + 3
            + CALIBRATION_BOUNDS.len()
            + DOCTOR_BOUNDS.len()
            + ROBOT_BOUNDS.len();
        assert!(seen >= all, "only {seen} of {all} bounds documented");
        // The name's length, documented and enforced.
        let name = &props(&doc, "RobotDescription")["name"];
        assert_eq!(name["maxLength"].as_u64(), Some(NAME_MAX_CHARS as u64), "{name}");
        assert_eq!(name["minLength"].as_u64(), Some(1), "{name}");
        let named =
            |n: usize| RobotDescription { name: "r".repeat(n), ..Default::default() }.validate().is_ok();
        assert!(named(1) && named(NAME_MAX_CHARS) && !named(NAME_MAX_CHARS + 1) && !named(0));
    }
}
