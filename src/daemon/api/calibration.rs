//! `/api/calibration*`: the active linearizer, stored calibrations, and the
//! calibration procedure run from the web UI.

use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::Empty;
use super::extract::{ApiPath, JsonBody, check_name};
use super::state::Shared;
use super::status::loop_status;
use crate::calibrate::file::CalibrationFile;
use crate::calibrate::plots;
use crate::calibrate::procedure::CalibrationConfig;
use crate::daemon::storage::{self, CalibrationRecord, StorageMsg};
use crate::status::CalJob;
use crate::supervisor::Command;

/// The active calibration.
#[derive(Debug, Serialize, ToSchema)]
pub struct ActiveCalibration {
    /// Its name.
    pub name: String,
    /// Its id among the stored calibrations (`null` for the paper's coefficients).
    pub stored_id: Option<i64>,
    /// The file.
    pub file: CalibrationFile,
}

/// A calibration made active.
#[derive(Debug, Serialize, ToSchema)]
pub struct Activated {
    /// Its id.
    pub id: i64,
    /// Always true.
    pub active: bool,
}

/// `GET /api/calibrations`.
#[derive(Debug, Serialize, ToSchema)]
pub struct CalibrationList {
    /// Every stored calibration.
    pub calibrations: Vec<CalibrationRecord>,
}

/// What a sweep will take: `202` of `POST /api/calibration/run`, and the
/// default sweep's in `GET /api/calibration/run` (to show before starting).
#[derive(Debug, Serialize, ToSchema)]
pub struct CalibrationPlan {
    /// Steps: every PWM of the sweep on each of the four actuations, then
    /// the dead-zone refinement.
    pub steps: usize,
    /// Rough duration on a real robot, s.
    pub estimated_s: f64,
    /// The clear area the robot needs around its start, `[x_mm, y_mm]`.
    pub area_mm: [f64; 2],
}

impl CalibrationPlan {
    fn of(cfg: &CalibrationConfig) -> Self {
        let area = 2.0 * cfg.area_half_side_mm(40.0);
        CalibrationPlan {
            steps: cfg.planned_steps(),
            estimated_s: cfg.estimated_duration_s(),
            area_mm: [area, area],
        }
    }
}

/// The procedure's state.
#[derive(Debug, Serialize, ToSchema)]
pub struct CalibrationJobState {
    /// `null` when none has run since the daemon started.
    pub job: Option<CalJob>,
    /// What the default sweep (`POST /api/calibration/run` with `{}`) takes.
    pub default_plan: CalibrationPlan,
}

/// `POST /api/calibration/stop`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Stopping {
    /// Always true: the procedure stops and what was measured is fitted.
    pub stopping: bool,
}

/// A plot of a calibration.
#[derive(Debug, Clone, Copy, Deserialize, ToSchema)]
pub enum PlotName {
    /// Step responses (paper Fig. 4).
    #[serde(rename = "step_responses.svg")]
    StepResponses,
    /// Velocity against PWM (Fig. 5).
    #[serde(rename = "velocity_vs_pwm.svg")]
    VelocityVsPwm,
    /// The fitted curves (Fig. 7).
    #[serde(rename = "fits.svg")]
    Fits,
}

impl PlotName {
    fn file(self) -> &'static str {
        match self {
            PlotName::StepResponses => "step_responses.svg",
            PlotName::VelocityVsPwm => "velocity_vs_pwm.svg",
            PlotName::Fits => "fits.svg",
        }
    }
}

/// The active calibration.
#[utoipa::path(get, path = "/api/calibration", tag = "calibration", operation_id = "get_calibration",
    responses((status = 200, description = "the active calibration", body = ActiveCalibration)))]
pub async fn get_active(State(state): State<Shared>) -> ApiResult<Json<ActiveCalibration>> {
    let name = loop_status(&state)?.status.calibration.name.clone();
    let stored = state.db.read(|c| storage::calibration_json(c, None)).await?;
    let (id, file) =
        match stored.and_then(|(id, json)| CalibrationFile::from_json(&json).ok().map(|f| (id, f))) {
            Some((id, f)) => (Some(id), f),
            None => (None, CalibrationFile::paper()),
        };
    Ok(Json(ActiveCalibration { name, stored_id: id, file }))
}

async fn activate_file(state: &Shared, file: CalibrationFile, id: i64) -> ApiResult<()> {
    let lin = file.linearizer().map_err(|e| ApiError::invalid(e.to_string()))?;
    let name = if file.name.is_empty() { format!("calibration {id}") } else { file.name.clone() };
    state.robot_loop.command(Command::SetLinearizer(name, Box::new(lin))).await??;
    let robot = loop_status(state)?.robot.clone();
    let model = state
        .heavy
        .run("fitting the shadow twin", move || crate::sim::shadow::ShadowTwin::fitted(&file, &robot))
        .await?;
    state.robot_loop.command(Command::SetModel(model)).await??;
    Ok(())
}

/// Upload a calibration file and make it active.
#[utoipa::path(put, path = "/api/calibration", tag = "calibration", operation_id = "put_calibration",
    request_body = CalibrationFile,
    responses((status = 200, description = "stored and active", body = Activated, links(
        ("GetCalibration" = (operation_id = "get_stored_calibration", parameters(("id" = "$response.body#/id")))),
        ("ActivateCalibration" = (operation_id = "activate_calibration", parameters(("id" = "$response.body#/id")))),
        ("CalibrationPlot" = (operation_id = "calibration_plot", parameters(("id" = "$response.body#/id"))))
    ))))]
pub async fn put_active(
    State(state): State<Shared>,
    JsonBody(file): JsonBody<CalibrationFile>,
) -> ApiResult<Json<Activated>> {
    if !file.name.is_empty() {
        check_name("name", &file.name)?;
    }
    file.linearizer().map_err(|e| ApiError::invalid(e.to_string()))?;
    let json = serde_json::to_string(&file).unwrap_or_default();
    let name = file.name.clone();
    let id = state.db.ask(|reply| StorageMsg::SaveCalibration { name, json, activate: true, reply }).await?;
    activate_file(&state, file, id).await?;
    Ok(Json(Activated { id, active: true }))
}

/// Every stored calibration.
#[utoipa::path(get, path = "/api/calibrations", tag = "calibration", operation_id = "list_calibrations",
    responses((status = 200, description = "stored calibrations", body = CalibrationList)))]
pub async fn list(State(state): State<Shared>) -> ApiResult<Json<CalibrationList>> {
    Ok(Json(CalibrationList { calibrations: state.db.read(storage::list_calibrations).await? }))
}

async fn load(state: &Shared, id: i64) -> ApiResult<CalibrationFile> {
    let (_, json) = state
        .db
        .read(move |c| storage::calibration_json(c, Some(id)))
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no calibration {id}")))?;
    serde_json::from_str(&json).map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))
}

/// One stored calibration file.
#[utoipa::path(get, path = "/api/calibrations/{id}", tag = "calibration", operation_id = "get_stored_calibration",
    params(("id" = i64, Path, description = "calibration id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64)),
    responses((status = 200, description = "the file", body = CalibrationFile),
              (status = 404, description = "no such calibration", body = ErrorBody)))]
pub async fn get_one(
    State(state): State<Shared>,
    ApiPath(id): ApiPath<i64>,
) -> ApiResult<Json<CalibrationFile>> {
    Ok(Json(load(&state, id).await?))
}

/// Make a stored calibration the active one.
#[utoipa::path(post, path = "/api/calibrations/{id}/activate", tag = "calibration", operation_id = "activate_calibration",
    params(("id" = i64, Path, description = "calibration id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64)),
    request_body(content = Empty, description = "`{}`"),
    responses((status = 200, description = "active", body = Activated),
              (status = 404, description = "no such calibration", body = ErrorBody)))]
pub async fn activate(
    State(state): State<Shared>,
    ApiPath(id): ApiPath<i64>,
    JsonBody(Empty {}): JsonBody<Empty>,
) -> ApiResult<Json<Activated>> {
    let f = load(&state, id).await?;
    f.linearizer().map_err(|e| ApiError::invalid(format!("calibration {id}: {e}")))?;
    if !state.db.ask(|reply| StorageMsg::ActivateCalibration(id, reply)).await? {
        return Err(ApiError::not_found(format!("no calibration {id}")));
    }
    activate_file(&state, f, id).await?;
    Ok(Json(Activated { id, active: true }))
}

/// A figure of a stored calibration.
#[utoipa::path(get, path = "/api/calibrations/{id}/plots/{name}", tag = "calibration", operation_id = "calibration_plot",
    params(("id" = i64, Path, description = "calibration id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64), ("name" = inline(PlotName), Path, description = "which figure")),
    responses((status = 200, description = "an SVG figure", content_type = "image/svg+xml", body = String),
              (status = 404, description = "no such calibration", body = ErrorBody)))]
pub async fn plot(
    State(state): State<Shared>,
    ApiPath((id, name)): ApiPath<(i64, PlotName)>,
) -> ApiResult<impl IntoResponse> {
    let f = load(&state, id).await?;
    let svg = plots::render(&f)
        .into_iter()
        .find(|(n, _)| *n == name.file())
        .map(|(_, s)| s)
        .ok_or_else(|| ApiError::not_found(format!("no plot {}", name.file())))?;
    Ok(([(header::CONTENT_TYPE, "image/svg+xml")], svg))
}

/// Start the calibration procedure.
#[utoipa::path(post, path = "/api/calibration/run", tag = "calibration", operation_id = "start_calibration",
    request_body(content = CalibrationConfig, description = "the sweep; `{}` is the defaults"),
    responses((status = 202, description = "started", body = CalibrationPlan),
              (status = 409, description = "a run or calibration is active, the e-stop is latched, or the link is not ready", body = ErrorBody)))]
pub async fn start(
    State(state): State<Shared>,
    JsonBody(cfg): JsonBody<CalibrationConfig>,
) -> ApiResult<(StatusCode, Json<CalibrationPlan>)> {
    let plan = CalibrationPlan::of(&cfg);
    state.fleet_free()?;
    state.robot_loop.command(Command::StartCalibration(cfg)).await??;
    Ok((StatusCode::ACCEPTED, Json(plan)))
}

/// The procedure's state.
#[utoipa::path(get, path = "/api/calibration/run", tag = "calibration", operation_id = "calibration_job",
    responses((status = 200, description = "the procedure's state", body = CalibrationJobState)))]
pub async fn job(State(state): State<Shared>) -> ApiResult<Json<CalibrationJobState>> {
    Ok(Json(CalibrationJobState {
        job: loop_status(&state)?.status.calibration.job.clone(),
        default_plan: CalibrationPlan::of(&CalibrationConfig::default()),
    }))
}

/// Stop the procedure; what was measured is fitted and stored.
#[utoipa::path(post, path = "/api/calibration/stop", tag = "calibration", operation_id = "stop_calibration",
    request_body(content = Empty, description = "`{}`"),
    responses((status = 200, description = "stopping", body = Stopping)))]
pub async fn stop(
    State(state): State<Shared>,
    JsonBody(Empty {}): JsonBody<Empty>,
) -> ApiResult<Json<Stopping>> {
    state.robot_loop.command(Command::StopCalibration).await??;
    Ok(Json(Stopping { stopping: true }))
}
