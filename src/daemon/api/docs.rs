//! `GET /api/openapi.json` (OpenAPI 3.1, written here by hand) and the
//! offline docs page that renders it (`/api/docs`).
//!
//! A hand-written document keeps the build free of a proc-macro stack and a
//! Swagger UI bundle; an integration test calls every documented operation
//! so the document cannot drift from the router unnoticed.

use axum::Json;
use axum::http::header;
use axum::response::IntoResponse;
use serde_json::{Value, json};

fn op(summary: &str, description: &str, body: Option<Value>, ok: &str) -> Value {
    let mut o = json!({
        "summary": summary,
        "description": description,
        "responses": {
            ok: { "description": "success" },
            "4XX": { "description": "client error: `{ \"error\": \"…\" }` naming the problem",
                     "content": { "application/json": { "schema": { "$ref": "#/components/schemas/Error" } } } }
        }
    });
    if let Some(schema) = body {
        o["requestBody"] =
            json!({ "required": true, "content": { "application/json": { "schema": schema } } });
    }
    o
}

fn id_param() -> Value {
    json!([{ "name": "id", "in": "path", "required": true, "schema": { "type": "integer" } }])
}

fn with_id(mut v: Value) -> Value {
    v["parameters"] = id_param();
    v
}

/// The document.
pub fn document() -> Value {
    let num = json!({ "type": "number" });
    let run_body = json!({
        "type": "object", "required": ["path_id"],
        "properties": {
            "path_id": { "type": "integer" },
            "controller": { "enum": ["lag", "ik", "lag_plus"], "default": "lag" },
            "reference": { "enum": ["ramp", "step"], "default": "ramp" },
            "speed_mm_s": { "type": "number", "default": 20, "exclusiveMinimum": 0 },
            "pos_kp": { "type": "number", "default": 2.0, "exclusiveMinimum": 0, "maximum": 20 },
            "head_kp": { "type": "number", "default": 1.0, "minimum": 0, "maximum": 20 },
            "tolerance_mm": num, "timeout_s": num
        }
    });
    let path_body = json!({
        "type": "object", "required": ["name"],
        "properties": {
            "name": { "type": "string" },
            "points": { "type": "array", "maxItems": 100000,
                        "items": { "type": "array", "items": num, "minItems": 2, "maxItems": 2 },
                        "description": "[[x_mm, y_mm], …], world frame" },
            "preset": { "type": "object", "description": "{kind: line, alpha0_deg, length_mm} | {kind: eight, size_mm} | {kind: infinity, size_mm} | {kind: circle, radius_mm}" }
        }
    });
    let config_body = json!({
        "type": "object",
        "required": ["controller", "reference", "speed_mm_s", "pos_kp", "head_kp"],
        "properties": { "controller": { "enum": ["lag", "ik", "lag_plus"] }, "reference": { "enum": ["ramp", "step"] },
                        "speed_mm_s": num, "pos_kp": num, "head_kp": num }
    });
    json!({
        "openapi": "3.1.0",
        "info": {
            "title": "mwr daemon API",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Units are in field names (x_mm, heading_deg, v_mm_s). World frame: x right, y up, mm. \
                            Headings are degrees COUNTER-CLOCKWISE, 0 = facing world +y. With --token, every \
                            mutating request and the WebSocket need `Authorization: Bearer <token>` (the WebSocket \
                            also accepts `?token=`)."
        },
        "components": { "schemas": { "Error": { "type": "object", "properties": { "error": { "type": "string" } } } } },
        "paths": {
            "/api/health": { "get": op("Liveness", "Always 200 while the daemon runs.", None, "200") },
            "/api/status": { "get": op("Status", "Link, loop timing (p50/p99/max over the last 4000 ticks), pose, run, calibration.", None, "200") },
            "/metrics": { "get": op("Prometheus metrics", "Loop period and jitter, link counters, runs.", None, "200") },
            "/api/paths": {
                "get": op("List paths", "Stored paths, without their points.", None, "200"),
                "post": op("Upload a path", "Points or a preset. 201 `{id}`.", Some(path_body), "201")
            },
            "/api/paths/{id}": {
                "get": with_id(op("Get a path", "With its points.", None, "200")),
                "delete": with_id(op("Delete a path", "204.", None, "204"))
            },
            "/api/runs": {
                "get": op("List runs", "Newest first, with metrics.", None, "200"),
                "post": op("Start a run", "201 `{id}`; 409 while another run or a calibration is active, or e-stop latched.", Some(run_body), "201")
            },
            "/api/runs/{id}": { "get": with_id(op("Get a run", "state: running | completed | aborted | failed | interrupted; metrics {iae, ise, max_error_mm, rms_error_mm, duration_s}.", None, "200")) },
            "/api/runs/{id}/stop": { "post": with_id(op("Stop a run", "Aborts it; motors stop.", None, "200")) },
            "/api/runs/{id}/telemetry": { "get": with_id(op("Run telemetry", "`?format=csv|ndjson`, one row per control tick.", None, "200")) },
            "/api/estop": { "post": op("E-STOP", "Motors stop at once, the run aborts, new runs are refused until cleared.", None, "200") },
            "/api/estop/clear": { "post": op("Clear the e-stop", "", None, "200") },
            "/api/config": {
                "get": op("Run defaults", "Controller, reference, speed, gains for new runs.", None, "200"),
                "put": op("Set run defaults", "Also retunes the active run live (controller, speed, gains).", Some(config_body), "200")
            },
            "/api/pose/reset": { "post": op("Reset the pose", "`{x_mm, y_mm, heading_deg}` (all optional, default 0). 409 during a run.", None, "200") },
            "/api/calibration": {
                "get": op("Active calibration", "Its name and file.", None, "200"),
                "put": op("Activate a calibration file", "A version-1 calibration JSON.", Some(json!({ "type": "object" })), "200")
            },
            "/api/calibration/run": {
                "get": op("Calibration job", "running (progress) | fitting | done (calibration_id) | failed.", None, "200"),
                "post": op("Start calibrating", "Optional CalibrationConfig body. 202 with the estimated time and area.", None, "202")
            },
            "/api/calibration/stop": { "post": op("Stop calibrating", "Keeps and fits what was measured.", None, "200") },
            "/api/calibrations": { "get": op("List calibrations", "", None, "200") },
            "/api/calibrations/{id}": { "get": with_id(op("Get a calibration", "The file, with raw steps.", None, "200")) },
            "/api/calibrations/{id}/activate": { "post": with_id(op("Activate a stored calibration", "", None, "200")) },
            "/api/calibrations/{id}/plots/{name}": { "get": {
                "summary": "Calibration figure (SVG)",
                "description": "name: step_responses.svg | velocity_vs_pwm.svg | fits.svg",
                "parameters": [
                    { "name": "id", "in": "path", "required": true, "schema": { "type": "integer" } },
                    { "name": "name", "in": "path", "required": true, "schema": { "type": "string" } }
                ],
                "responses": { "200": { "description": "image/svg+xml" } }
            } },
            "/api/sim/truth": { "get": op("Twin ground truth", "Only with the embedded twin (404 otherwise).", None, "200") },
            "/api/sim/faults": { "post": op("Inject a twin fault", "`{kind: link_cut|mcu_reset|mouse_lifted|mouse_slip|mouse_unplugged, mouse?, factor?, duration_s}`.", None, "200") },
            "/api/sim/faults/clear": { "post": op("Clear twin faults", "", None, "200") },
            "/api/ws": { "get": op("Telemetry WebSocket", "One JSON message per control tick: {t_s, run_id, pose: {x_mm, y_mm, heading_deg}, ref: {x_mm, y_mm} | null, error_mm, wheels: {v_mm_s: [4], pwm: [4]}, link_state, rotating, estop}. Slow clients lose messages.", None, "101") },
            "/api/openapi.json": { "get": op("This document", "", None, "200") },
            "/api/docs": { "get": op("API docs page", "Renders this document; works offline.", None, "200") }
        }
    })
}

/// `GET /api/openapi.json`.
pub async fn openapi() -> Json<Value> {
    Json(document())
}

/// `GET /api/docs`.
pub async fn page() -> impl IntoResponse {
    let body = super::assets::find("api.html").map(|(_, b)| b).unwrap_or(b"");
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], body)
}
