//! Robot-wide controls: e-stop, run defaults, the choices the UI offers,
//! and pose reset.

use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{Empty, JsonBody, check_range};
use super::state::Shared;
use super::status::loop_status;
use crate::control::controller::ControllerKind;
use crate::control::reference::ReferenceKind;
use crate::control::run::RunConfig;
use crate::daemon::storage::StorageMsg;
use crate::geometry::{Pose, Vec2};
use crate::robot::RobotDescription;
use crate::status::PoseJson;
use crate::supervisor::Command;
use axum::http::StatusCode;

/// The e-stop's state.
#[derive(Debug, Serialize, ToSchema)]
pub struct EStopState {
    /// Whether it is latched.
    pub estop: bool,
    /// When the loop sent `Stop`, on the clock of the ticks' `t_s`
    /// (`POST /api/estop` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped_at_s: Option<f64>,
}

/// Motors off now, the run aborted, new runs refused until cleared.
///
/// The one POST that needs no JSON: whatever body it has (none, `{}`, a
/// form) is ignored, because stopping is always safe and a person stopping
/// a robot in a hurry types `curl -X POST …/api/estop`. A page of another
/// origin is still refused by the Origin check.
#[utoipa::path(post, path = "/api/estop", tag = "robot", operation_id = "estop",
    description = "Motors off now, the run aborted, new runs refused until cleared. Any body (none, `{}`) is \
        ignored: stopping is always safe.",
    responses((status = 200, description = "latched; the loop has sent Stop", body = EStopState)))]
pub async fn estop(State(state): State<Shared>) -> ApiResult<Json<EStopState>> {
    // Answered as soon as the loop has sent Stop: nothing (storage, the
    // other requests) is waited for.
    let at = state.robot_loop.estop().await?;
    Ok(Json(EStopState { estop: true, stopped_at_s: Some(at) }))
}

/// Allow runs again.
#[utoipa::path(post, path = "/api/estop/clear", tag = "robot", operation_id = "estop_clear",
    request_body(content = Empty, description = "`{}`"),
    responses((status = 200, description = "cleared", body = EStopState)))]
pub async fn estop_clear(
    State(state): State<Shared>,
    JsonBody(Empty {}): JsonBody<Empty>,
) -> ApiResult<Json<EStopState>> {
    state.robot_loop.command(Command::EStopClear).await??;
    Ok(Json(EStopState { estop: false, stopped_at_s: None }))
}

/// Defaults for new runs: the shape of a run's `config`.
#[utoipa::path(get, path = "/api/config", tag = "robot", operation_id = "get_config",
    responses((status = 200, description = "the defaults", body = RunConfig)))]
pub async fn get_config(State(state): State<Shared>) -> Json<RunConfig> {
    Json(*state.defaults.read().await)
}

/// New defaults for new runs (fields left out take the built-in defaults).
/// A running run keeps its own settings: retune it with `PUT
/// /api/runs/{id}/tuning`.
#[utoipa::path(put, path = "/api/config", tag = "robot", operation_id = "put_config", request_body = RunConfig,
    responses((status = 200, description = "stored", body = RunConfig),
              (status = 409, description = "the speed exceeds the active calibration's limit", body = ErrorBody)))]
pub async fn put_config(
    State(state): State<Shared>,
    JsonBody(d): JsonBody<RunConfig>,
) -> ApiResult<Json<RunConfig>> {
    set_defaults(&state, d).await.map(Json)
}

/// Validates `d` against the active calibration, makes it the defaults for
/// new runs and stores it (`PUT /api/config`, and a tune's `apply`).
pub async fn set_defaults(state: &Shared, d: RunConfig) -> ApiResult<RunConfig> {
    let v_max = loop_status(state)?.status.calibration.v_max_mm_s;
    d.validate(v_max)?;
    state.storage_writes()?;
    let json = serde_json::to_string(&d).map_err(|e| ApiError::internal(e.to_string()))?;
    // Saved first: a change that did not reach the disk is refused, not
    // kept until the next restart forgets it.
    state.db.ask(|reply| StorageMsg::SetSetting("defaults".into(), json, reply)).await.map_err(|e| {
        ApiError::conflict(format!(
            "storage: {e}: the defaults were not changed (free some space in the data directory)"
        ))
    })?;
    *state.defaults.write().await = d;
    Ok(d)
}

/// One choice the UI offers.
#[derive(Debug, Serialize, ToSchema)]
pub struct Choice<T> {
    /// The API value.
    pub name: T,
    /// What to show.
    pub label: &'static str,
}

/// What runs can be configured with.
#[derive(Debug, Serialize, ToSchema)]
pub struct Options {
    /// Controllers.
    pub controllers: Vec<Choice<ControllerKind>>,
    /// References.
    pub references: Vec<Choice<ReferenceKind>>,
}

/// The controllers and references runs can use.
#[utoipa::path(get, path = "/api/options", tag = "robot", operation_id = "options",
    responses((status = 200, description = "the choices", body = Options)))]
pub async fn options() -> Json<Options> {
    let controllers = ControllerKind::ALL
        .into_iter()
        .map(|k| Choice {
            name: k,
            label: match k {
                ControllerKind::Lag => "lag (paper)",
                ControllerKind::Ik => "ik (inverse kinematics)",
                ControllerKind::LagPlus => "lag_plus (improved)",
            },
        })
        .collect();
    let references = [ReferenceKind::Auto, ReferenceKind::Ramp, ReferenceKind::Profile, ReferenceKind::Step]
        .into_iter()
        .map(|k| Choice {
            name: k,
            label: match k {
                ReferenceKind::Auto => {
                    "auto (profile where the path turns the robot or is smooth, else ramp)"
                }
                ReferenceKind::Ramp => "ramp (moving target)",
                ReferenceKind::Step => "step (end point)",
                ReferenceKind::Profile => "profile (speed the robot allows)",
            },
        })
        .collect();
    Json(Options { controllers, references })
}

/// The robot the daemon drives: its description, and where its wheels and
/// mice are (robot frame: x right, y forward) for drawing it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RobotJson {
    /// The description (`robot.toml`).
    pub description: RobotDescription,
    /// Wheel centres `[x_mm, y_mm]`, wheels 1..4.
    pub wheels_mm: [[f64; 2]; 4],
    /// Mouse positions `[x_mm, y_mm]`, mice 1 and 2.
    pub mice_mm: [[f64; 2]; 2],
}

impl RobotJson {
    /// From a description.
    pub fn new(d: &RobotDescription) -> Self {
        Self {
            description: d.clone(),
            wheels_mm: d.geometry().positions_mm(),
            mice_mm: [[0.0, 0.0], [0.0, d.mouse_spacing_mm]],
        }
    }
}

/// The robot description in use.
#[utoipa::path(get, path = "/api/robot", tag = "robot", operation_id = "robot",
    responses((status = 200, description = "the robot", body = RobotJson)))]
pub async fn robot(State(state): State<Shared>) -> ApiResult<Json<RobotJson>> {
    Ok(Json(RobotJson::new(&loop_status(&state)?.robot)))
}

/// `PUT /api/robot`'s answer.
#[derive(Debug, Serialize, ToSchema)]
pub struct RobotChanged {
    /// The robot now in use.
    pub robot: RobotJson,
    /// The file the description was written to; `null` when it came from
    /// the `[robot]` table of the config file, which mwr does not rewrite.
    pub written_to: Option<String>,
}

/// Use another robot description from now on (e.g. the bring-up's
/// proposal), and write it to the robot file.
#[utoipa::path(put, path = "/api/robot", tag = "robot", operation_id = "put_robot",
    request_body(content = RobotDescription, description = "the description; every key optional, defaults the paper's robot"),
    responses((status = 200, description = "in use, and written", body = RobotChanged),
              (status = 409, description = "a job is active", body = ErrorBody),
              (status = 422, description = "a value cannot describe a robot (the field is named)", body = ErrorBody)))]
pub async fn put_robot(
    State(state): State<Shared>,
    JsonBody(d): JsonBody<RobotDescription>,
) -> ApiResult<Json<RobotChanged>> {
    d.validate().map_err(|e| ApiError::invalid(e.to_string()))?;
    // One change at a time, in use and on disk in the same order: the last
    // PUT's description is both the one in use and the one in the file.
    static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    let _turn = ONE_AT_A_TIME.lock().await;
    state.robot_loop.command(Command::SetRobot(Box::new(d.clone()))).await??;
    let written_to = match &state.robot_file {
        Some(path) => {
            write_description(path, &d).await.map_err(|e| {
                ApiError(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    format!("the description is in use, but writing {} failed: {e}", path.display()),
                )
            })?;
            tracing::info!(file = %path.display(), "robot description written");
            Some(path.display().to_string())
        }
        None => None,
    };
    Ok(Json(RobotChanged { robot: RobotJson::new(&d), written_to }))
}

/// Writes a file of its own beside the target (a name no other write
/// uses), syncs it and renames it over the target: a crash leaves the old
/// file or the new one, never half of one.
async fn write_description(path: &std::path::Path, d: &RobotDescription) -> std::io::Result<()> {
    use std::io::Write;
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let text = format!("# Robot description, written by mwr (PUT /api/robot).\n\n{}", d.to_toml());
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = path.to_path_buf();
    let tmp = path.with_extension(format!("toml.{}.{n}.tmp", std::process::id()));
    tokio::task::spawn_blocking(move || {
        let written = std::fs::File::create(&tmp).and_then(|mut f| {
            f.write_all(text.as_bytes())?;
            f.sync_all()
        });
        match written.and_then(|()| std::fs::rename(&tmp, &path)) {
            Ok(()) => Ok(()),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(e)
            }
        }
    })
    .await
    .map_err(std::io::Error::other)?
}

/// Where dead reckoning restarts.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseBody {
    /// World x, mm.
    #[serde(default)]
    #[schema(minimum = -100000.0, maximum = 100000.0, default = 0.0)]
    x_mm: f64,
    /// World y, mm.
    #[serde(default)]
    #[schema(minimum = -100000.0, maximum = 100000.0, default = 0.0)]
    y_mm: f64,
    /// Heading, degrees counter-clockwise.
    #[serde(default)]
    #[schema(minimum = -360.0, maximum = 360.0, default = 0.0)]
    heading_deg: f64,
}

/// The pose after a reset.
#[derive(Debug, Serialize, ToSchema)]
pub struct PoseReset {
    /// The new pose.
    pub pose: PoseJson,
}

/// Restart dead reckoning (default: the origin, facing +y).
#[utoipa::path(post, path = "/api/pose/reset", tag = "robot", operation_id = "reset_pose",
    request_body(content = PoseBody, description = "the new pose; `{}` is the origin"),
    responses((status = 200, description = "reset", body = PoseReset),
              (status = 409, description = "a run or calibration is active", body = ErrorBody)))]
pub async fn reset_pose(
    State(state): State<Shared>,
    JsonBody(b): JsonBody<PoseBody>,
) -> ApiResult<Json<PoseReset>> {
    check_range("x_mm", b.x_mm, -1e5, 1e5, true)?;
    check_range("y_mm", b.y_mm, -1e5, 1e5, true)?;
    check_range("heading_deg", b.heading_deg, -360.0, 360.0, true)?;
    let pose = Pose { pos: Vec2::new(b.x_mm, b.y_mm), heading_rad: b.heading_deg.to_radians() };
    state.fleet_free()?;
    state.robot_loop.command(Command::ResetPose(pose)).await??;
    Ok(Json(PoseReset { pose: PoseJson::from(pose) }))
}
