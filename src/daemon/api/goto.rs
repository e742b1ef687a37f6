//! `POST /api/goto` and `POST /api/goto/start`: drive to a pose, as a run.
//!
//! A go-to is a run of a path from where the robot is to the target
//! ([`crate::control::goto`]), with the chosen controller and the run
//! defaults, but that it stops within 1.5 mm and its end also waits for
//! the heading (within 0.5°) unless the request says otherwise. Its path is stored, since the run replays from
//! it, but is not listed with the user's paths; `/api/goto/start` goes back to
//! where the last run of a user's path began.

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Deserialize;
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{Empty, JsonBody};
use super::runs::{RunCreated, start_run};
use super::state::Shared;
use super::status::loop_status;
use crate::control::goto::{Target, arrival};
use crate::control::run::RunConfig;
use crate::daemon::storage;
use crate::geometry::{Pose, Vec2};
use crate::partial::Partial;
use crate::supervisor::Command;

/// `POST /api/goto`: the target, and any of a run's `config` fields.
#[derive(Debug, Deserialize)]
pub struct GoTo {
    /// Where to.
    #[serde(flatten)]
    pub target: Target,
    /// The fields of [`RunConfig`] the request sets.
    #[serde(flatten)]
    pub config: Partial<RunConfig>,
}

impl utoipa::PartialSchema for GoTo {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ObjectBuilder, Type};
        let num = |lo: f64, hi: f64, what: &str, nullable: bool| {
            let t = if nullable {
                utoipa::openapi::schema::SchemaType::from_iter([Type::Number, Type::Null])
            } else {
                utoipa::openapi::schema::SchemaType::new(Type::Number)
            };
            ObjectBuilder::new()
                .schema_type(t)
                .format(Some(utoipa::openapi::SchemaFormat::KnownFormat(
                    utoipa::openapi::KnownFormat::Double,
                )))
                .minimum(Some(lo))
                .maximum(Some(hi))
                .description(Some(what))
                .into()
        };
        let mut s = Partial::<RunConfig>::schema(
            "`POST /api/goto`: where to, and how; the fields of a run's `config` that are left out take the \
             defaults of `/api/config` (but `tolerance_mm`, 1.5, and `heading_tolerance_deg`, 0.5).",
            vec![
                ("x_mm", num(-100000.0, 100000.0, "World x, mm.", false)),
                ("y_mm", num(-100000.0, 100000.0, "World y, mm.", false)),
                (
                    "heading_deg",
                    num(
                        -360.0,
                        360.0,
                        "Heading at the target, degrees counter-clockwise; left out or null, the robot keeps its own.",
                        true,
                    ),
                ),
            ],
        );
        if let utoipa::openapi::RefOr::T(utoipa::openapi::schema::Schema::Object(o)) = &mut s {
            o.required.retain(|r| r != "heading_deg");
        }
        s
    }
}

impl ToSchema for GoTo {
    fn schemas(schemas: &mut Vec<(String, utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>)>) {
        schemas.push((RunConfig::name().into(), <RunConfig as utoipa::PartialSchema>::schema()));
        RunConfig::schemas(schemas);
    }
}

/// Drive to a pose.
#[utoipa::path(post, path = "/api/goto", tag = "runs", operation_id = "goto", request_body = GoTo,
    responses((status = 201, description = "the go-to's run started", body = RunCreated, links(
                  ("GetRun" = (operation_id = "get_run", parameters(("id" = "$response.body#/id")))),
                  ("StopRun" = (operation_id = "stop_run", parameters(("id" = "$response.body#/id"))))
              )),
              (status = 409, description = "another job is active, the e-stop is latched, the link is not \
                ready, or the speed exceeds the calibration's limit", body = ErrorBody),
              (status = 422, description = "a field out of its bounds", body = ErrorBody)))]
pub async fn goto(
    State(state): State<Shared>,
    JsonBody(req): JsonBody<GoTo>,
) -> ApiResult<(StatusCode, Json<RunCreated>)> {
    req.target.validate().map_err(|e| ApiError::invalid(e.to_string()))?;
    let id = drive_to(&state, req.target, req.config).await?;
    Ok((StatusCode::CREATED, Json(RunCreated { id })))
}

/// Drive back to where the last run began.
#[utoipa::path(post, path = "/api/goto/start", tag = "runs", operation_id = "goto_start",
    request_body(content = Empty, description = "`{}`"),
    responses((status = 201, description = "the go-to's run started", body = RunCreated),
              (status = 404, description = "no run has been driven yet", body = ErrorBody),
              (status = 409, description = "another job is active, the e-stop is latched, or the link is not ready", body = ErrorBody)))]
pub async fn to_start(
    State(state): State<Shared>,
    JsonBody(Empty {}): JsonBody<Empty>,
) -> ApiResult<(StatusCode, Json<RunCreated>)> {
    let (_, [x_mm, y_mm, heading_deg]) =
        state.db.read(storage::last_run_start).await?.ok_or_else(|| {
            ApiError::not_found("no run has been driven yet: there is no start to go back to")
        })?;
    let target = Target { x_mm, y_mm, heading_deg: Some(heading_deg) };
    let id = drive_to(&state, target, Partial::default()).await?;
    Ok((StatusCode::CREATED, Json(RunCreated { id })))
}

/// Stores the path from the robot's pose to `target` and runs it.
async fn drive_to(state: &Shared, target: Target, config: Partial<RunConfig>) -> ApiResult<i64> {
    state.fleet_free()?;
    state.storage_writes()?;
    // Refused before a path is stored for nothing.
    state.robot_loop.command(Command::MayStartRun).await??;
    let p = loop_status(state)?.status.pose;
    let from = Pose { pos: Vec2::new(p.x_mm, p.y_mm), heading_rad: p.heading_deg.to_radians() };
    let (points, shape) = target.route(from);
    let path_id = super::paths::store_route(state, target.describe(), &points, &shape, "goto").await?;
    start_run(state, path_id, config, arrival).await
}
