//! The HTTP and WebSocket API (axum), its contract generated from the code.
//!
//! Request and response bodies are Rust types; each handler carries a
//! `#[utoipa::path]` with its responses, and the router is built by
//! `utoipa-axum` from the same handlers, so `/api/openapi.json` is the
//! router and cannot drift from it. Units are in field names; headings are
//! degrees **counter-clockwise** (0 = facing world +y).
//!
//! Every handler is thin: validate, then ask the robot loop or the
//! storage thread; none touches the robot itself. Every error is
//! `{"error": "…"}` ([`error`]).

mod assets;
mod auth;
mod built_paths;
mod calibration;
mod docs;
mod doctor;
pub mod error;
pub mod extract;
mod fleet;
mod goto;
pub mod guard;
mod heavy;
mod limits;
pub(crate) mod paths;
mod remote;
pub mod robot;
pub(crate) mod runs;
mod sim;
mod state;
mod status;
mod teleop;
mod tune;
mod tune_job;
mod ws;

use std::sync::Arc;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::middleware;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub use error::{ApiError, ApiResult, ErrorBody};
pub use limits::BODY_LIMIT;
pub use remote::remote_control;
pub use state::{AppState, Shared};

/// Every documented route, with its OpenAPI description.
fn routes() -> OpenApiRouter<Shared> {
    OpenApiRouter::with_openapi(docs::ApiDoc::openapi())
        .routes(routes!(status::health))
        .routes(routes!(status::status))
        .routes(routes!(status::metrics))
        .routes(routes!(paths::list, paths::create))
        .routes(routes!(paths::preview))
        .routes(routes!(paths::get_one, paths::delete))
        .routes(routes!(runs::list, runs::create))
        .routes(routes!(runs::get_one))
        .routes(routes!(runs::stop))
        .routes(routes!(runs::tune))
        .routes(routes!(runs::telemetry))
        .routes(routes!(runs::recording))
        .routes(routes!(robot::estop))
        .routes(routes!(robot::estop_clear))
        .routes(routes!(robot::get_config, robot::put_config))
        .routes(routes!(robot::options))
        .routes(routes!(robot::robot, robot::put_robot))
        .routes(routes!(doctor::state))
        .routes(routes!(doctor::start))
        .routes(routes!(doctor::hand_turn))
        .routes(routes!(doctor::hand_push))
        .routes(routes!(doctor::stop))
        .routes(routes!(robot::reset_pose))
        .routes(routes!(teleop::command))
        .routes(routes!(teleop::stop))
        .routes(routes!(teleop::upgrade))
        .routes(routes!(goto::goto))
        .routes(routes!(goto::to_start))
        .routes(routes!(calibration::get_active, calibration::put_active))
        .routes(routes!(calibration::job, calibration::start))
        .routes(routes!(calibration::stop))
        .routes(routes!(calibration::list))
        .routes(routes!(calibration::get_one))
        .routes(routes!(calibration::activate))
        .routes(routes!(calibration::plot))
        .routes(routes!(tune::job, tune::start))
        .routes(routes!(tune::stop))
        .routes(routes!(fleet::status))
        .routes(routes!(sim::truth))
        .routes(routes!(sim::inject))
        .routes(routes!(sim::clear))
        .routes(routes!(ws::upgrade))
        .routes(routes!(docs::openapi))
        .routes(routes!(docs::page))
}

/// Every route of the daemon.
pub fn router(state: Shared) -> Router {
    let (api, doc) = routes().split_for_parts();
    let doc = Arc::new(docs::served(doc));
    api.fallback(assets::serve)
        .layer(axum::Extension(doc))
        .layer(middleware::from_fn_with_state(state.clone(), auth::auth))
        .layer(middleware::from_fn_with_state(state.clone(), auth::guard))
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(middleware::from_fn(error::json_errors))
        .with_state(state)
}

/// The OpenAPI document, as served at `/api/openapi.json`.
pub fn openapi_document() -> serde_json::Value {
    docs::served(routes().split_for_parts().1)
}
