//! `/api/runs`: start, list, inspect, stop, telemetry.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{ApiPath, ApiQuery, Empty, JsonBody};
use super::state::Shared;
use super::status::loop_status;
use crate::control::run::{RunConfig, RunPlan, RunState};
use crate::daemon::storage::{self, RunRecord};
use crate::partial::Partial;
use crate::status::Tuning;
use crate::supervisor::{Command, RunStart};
use crate::telemetry::{ColumnValue, Tick};

/// `POST /api/runs`: the path, and any of a run's `config` fields; the
/// rest take the defaults of `/api/config`.
#[derive(Debug, Deserialize)]
pub struct NewRun {
    /// The path to track.
    pub path_id: i64,
    /// The fields of [`RunConfig`] the request sets.
    #[serde(flatten)]
    pub config: Partial<RunConfig>,
}

impl utoipa::PartialSchema for NewRun {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ObjectBuilder, Type};
        let path_id = ObjectBuilder::new()
            .schema_type(Type::Integer)
            .format(Some(utoipa::openapi::SchemaFormat::KnownFormat(utoipa::openapi::KnownFormat::Int64)))
            .minimum(Some(i64::MIN as f64))
            .maximum(Some(i64::MAX as f64))
            .description(Some("The path to track."));
        Partial::<RunConfig>::schema(
            "`POST /api/runs`: what to run and how; the fields of a run's `config` \
             that are left out take the defaults of `/api/config`.",
            vec![("path_id", path_id.into())],
        )
    }
}

impl ToSchema for NewRun {
    fn schemas(schemas: &mut Vec<(String, utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>)>) {
        schemas.push((RunConfig::name().into(), <RunConfig as utoipa::PartialSchema>::schema()));
        RunConfig::schemas(schemas);
    }
}

/// `PUT /api/runs/{id}/tuning`: any of the running run's [`Tuning`]
/// fields; the rest keep their value.
#[derive(Debug, Deserialize)]
pub struct TuningChange(pub Partial<Tuning>);

impl utoipa::PartialSchema for TuningChange {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        // A run's tuning is a part of its configuration: documented as that
        // part, with the configuration's bounds.
        Partial::<RunConfig>::schema_of_part::<Tuning>(
            "`PUT /api/runs/{id}/tuning`: what to change while the run drives; unset fields keep their value.",
        )
    }
}

impl ToSchema for TuningChange {
    fn schemas(schemas: &mut Vec<(String, utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>)>) {
        RunConfig::schemas(schemas);
    }
}

/// `201` of `POST /api/runs`.
#[derive(Debug, Serialize, ToSchema)]
pub struct RunCreated {
    /// The new run's id.
    pub id: i64,
}

/// `GET /api/runs`.
#[derive(Debug, Serialize, ToSchema)]
pub struct RunList {
    /// Runs, newest first.
    pub runs: Vec<RunRecord>,
}

/// `POST /api/runs/{id}/stop`.
#[derive(Debug, Serialize, ToSchema)]
pub struct RunStopped {
    /// The run.
    pub id: i64,
    /// Always true: it was running and is now stopped.
    pub stopped: bool,
}

/// Start a run.
#[utoipa::path(post, path = "/api/runs", tag = "runs", operation_id = "create_run", request_body = NewRun,
    responses((status = 201, description = "started", body = RunCreated, links(
                  ("GetRun" = (operation_id = "get_run", parameters(("id" = "$response.body#/id")))),
                  ("StopRun" = (operation_id = "stop_run", parameters(("id" = "$response.body#/id")))),
                  ("RunTelemetry" = (operation_id = "run_telemetry", parameters(("id" = "$response.body#/id"))))
              )),
              (status = 404, description = "no such path", body = ErrorBody),
              (status = 409, description = "another run or a calibration is active, the e-stop is latched, \
                the link is not ready, or the speed exceeds the calibration's limit", body = ErrorBody)))]
pub async fn create(
    State(state): State<Shared>,
    JsonBody(req): JsonBody<NewRun>,
) -> ApiResult<(StatusCode, Json<RunCreated>)> {
    state.fleet_free()?;
    let id = start_run(&state, req.path_id, req.config, |d| d).await?;
    Ok((StatusCode::CREATED, Json(RunCreated { id })))
}

/// Starts a run of stored path `path_id` with the fields `config` sets
/// over `/api/config`'s defaults (as `adjust` changes them); its id once
/// its row is stored.
pub(crate) async fn start_run(
    state: &Shared,
    path_id: i64,
    config: Partial<RunConfig>,
    adjust: impl FnOnce(RunConfig) -> RunConfig,
) -> ApiResult<i64> {
    let d = adjust(*state.defaults.read().await);
    let status = loop_status(state)?;
    let v_max = status.status.calibration.v_max_mm_s;
    // A default speed above a new calibration's limit is lowered to it; a
    // speed asked for is checked against it.
    let defaults = RunConfig { speed_mm_s: d.speed_mm_s.min(v_max), ..d };
    let cfg = config.over(&defaults).map_err(ApiError::invalid)?;
    // Settings out of bounds are refused before the path is looked up.
    cfg.validate(v_max)?;
    state.storage_writes()?;
    // Refused at once (another job, the e-stop, a fault) rather than after
    // the plan is built; the loop decides again when the run is handed over.
    state.robot_loop.command(Command::MayStartRun).await??;
    let record = state
        .db
        .read(move |c| storage::get_path(c, path_id))
        .await?
        .ok_or_else(|| ApiError::not_found(format!("field `path_id`: no path {path_id}")))?;
    // The path and what the run needs before its first tick, built off the
    // async workers and off the control loop's thread.
    let robot = status.robot.clone();
    let (path, plan, cfg) = state
        .heavy
        .run("POST /api/runs", move || {
            let path = super::paths::rebuild(&record).map(Arc::new)?;
            // `auto` is resolved here so that the stored run says what it drove with.
            let cfg = RunConfig { reference: cfg.reference.resolve(&path), ..cfg };
            let plan = Arc::new(RunPlan::new(&path, &cfg, &robot));
            Ok::<_, crate::control::path::PathError>((path, plan, cfg))
        })
        .await?
        .map_err(|e| ApiError::internal(format!("stored path {path_id}: {e}")))?;
    let start = RunStart { id: 0, path_id, path, cfg, plan: Some(plan) };
    let started = state.robot_loop.start_run(start).await??;
    match started.stored.await {
        Ok(Ok(id)) => {
            // The run row is committed before anyone can ask for it.
            state.db.flush().await;
            Ok(id)
        }
        Ok(Err(e)) => {
            // Started but not stored (the disk filled in between): stop it.
            let _ = state.robot_loop.command(Command::StopRun(started.id)).await;
            Err(ApiError::conflict(format!(
                "storage: {e}: the run was stopped; free some space in the data directory"
            )))
        }
        Err(_) => Err(ApiError::unavailable()),
    }
}

/// Query of `GET /api/runs`.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// How many runs, newest first (default 100).
    #[param(minimum = 1, maximum = 10000)]
    limit: Option<i64>,
}

/// List runs (live metrics for the active one).
#[utoipa::path(get, path = "/api/runs", tag = "runs", operation_id = "list_runs", params(ListQuery),
    responses((status = 200, description = "runs, newest first", body = RunList),
              (status = 422, description = "`limit` out of range", body = ErrorBody)))]
pub async fn list(State(state): State<Shared>, ApiQuery(q): ApiQuery<ListQuery>) -> ApiResult<Json<RunList>> {
    let limit = q.limit.unwrap_or(100);
    if !(1..=10_000).contains(&limit) {
        return Err(ApiError::invalid(format!("query `limit` must be in 1..=10000, got {limit}")));
    }
    let mut runs = state.db.read(move |c| storage::list_runs(c, limit)).await?;
    let run = loop_status(&state)?.status.run.clone();
    for r in &mut runs {
        as_the_loop_knows(r, &run);
    }
    Ok(Json(RunList { runs }))
}

/// One run (live metrics while it runs).
#[utoipa::path(get, path = "/api/runs/{id}", tag = "runs", operation_id = "get_run",
    params(("id" = i64, Path, description = "run id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64)),
    responses((status = 200, description = "the run", body = RunRecord),
              (status = 404, description = "no such run", body = ErrorBody)))]
pub async fn get_one(State(state): State<Shared>, ApiPath(id): ApiPath<i64>) -> ApiResult<Json<RunRecord>> {
    let run = loop_status(&state)?.status.run.clone();
    if run.active() != Some(id) {
        // A run that just ended may still be on its way to disk.
        state.db.flush().await;
    }
    let mut r = state
        .db
        .read(move |c| storage::get_run(c, id))
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no run {id}")))?;
    as_the_loop_knows(&mut r, &run);
    Ok(Json(r))
}

/// One truth for a run's state: the loop's. The running run's metrics are
/// live; a run the loop has ended but storage still has running (its end
/// could not be written: the disk is full) is shown as it ended.
fn as_the_loop_knows(r: &mut RunRecord, run: &crate::status::RunStatus) {
    if run.id != Some(r.id) {
        return;
    }
    if let Some(m) = run.metrics {
        r.metrics = m;
    }
    if run.active() == Some(r.id) {
        r.state = RunState::Running;
    } else if r.state == RunState::Running
        && let Some(ended) = run.state.state()
    {
        r.state = ended;
        r.reason.clone_from(&run.reason);
    }
}

/// Stop a run (the motors stop at once).
#[utoipa::path(post, path = "/api/runs/{id}/stop", tag = "runs", operation_id = "stop_run",
    params(("id" = i64, Path, description = "run id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64)),
    request_body(content = Empty, description = "`{}`"),
    responses((status = 200, description = "stopped", body = RunStopped),
              (status = 404, description = "no such run", body = ErrorBody),
              (status = 409, description = "the run is not running", body = ErrorBody)))]
pub async fn stop(
    State(state): State<Shared>,
    ApiPath(id): ApiPath<i64>,
    JsonBody(Empty {}): JsonBody<Empty>,
) -> ApiResult<Json<RunStopped>> {
    match state.robot_loop.command(Command::StopRun(id)).await? {
        Ok(()) => {
            state.db.flush().await;
            Ok(Json(RunStopped { id, stopped: true }))
        }
        Err(_) => match state.db.read(move |c| storage::get_run(c, id)).await? {
            Some(r) => Err(ApiError::conflict(format!("run {id} is not running (it is {})", r.state.name()))),
            None => Err(ApiError::not_found(format!("no run {id}"))),
        },
    }
}

/// Retune the run while it drives: controller, speed, gains. The defaults
/// for new runs (`/api/config`) stay as they are.
#[utoipa::path(put, path = "/api/runs/{id}/tuning", tag = "runs", operation_id = "tune_run",
    params(("id" = i64, Path, description = "run id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64)),
    request_body = TuningChange,
    responses((status = 200, description = "the run's tuning now", body = Tuning),
              (status = 404, description = "no such run", body = ErrorBody),
              (status = 409, description = "the run is not running, or the speed exceeds the calibration's limit",
               body = ErrorBody)))]
pub async fn tune(
    State(state): State<Shared>,
    ApiPath(id): ApiPath<i64>,
    JsonBody(req): JsonBody<TuningChange>,
) -> ApiResult<Json<Tuning>> {
    let status = loop_status(&state)?;
    let Some(was) = status.status.run.tuning.filter(|_| status.status.run.active() == Some(id)) else {
        return match state.db.read(move |c| storage::get_run(c, id)).await? {
            Some(r) => Err(ApiError::conflict(format!("run {id} is not running (it is {})", r.state.name()))),
            None => Err(ApiError::not_found(format!("no run {id}"))),
        };
    };
    let t = req.0.over(&was).map_err(ApiError::invalid)?;
    state.robot_loop.command(Command::Tune(id, t)).await??;
    Ok(Json(t))
}

/// Telemetry download formats.
#[derive(Debug, Clone, Copy, Default, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TelemetryFormat {
    /// One JSON object per line.
    #[default]
    Ndjson,
    /// Comma-separated, with a header.
    Csv,
}

/// Query of the telemetry download.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct TelemetryQuery {
    /// `ndjson` (default) or `csv`.
    #[param(inline)]
    format: Option<TelemetryFormat>,
}

/// A run's telemetry, one row per control tick (the fields of `Tick`; in
/// the CSV a field with no value is an empty cell).
#[utoipa::path(get, path = "/api/runs/{id}/telemetry", tag = "runs", operation_id = "run_telemetry",
    params(("id" = i64, Path, description = "run id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64), TelemetryQuery),
    responses((status = 200, description = "rows of `Tick`, as NDJSON or CSV",
               content((Tick = "application/x-ndjson"), (String = "text/csv"))),
              (status = 404, description = "no such run", body = ErrorBody)))]
pub async fn telemetry(
    State(state): State<Shared>,
    ApiPath(id): ApiPath<i64>,
    ApiQuery(q): ApiQuery<TelemetryQuery>,
) -> ApiResult<Response> {
    state.db.flush().await;
    let (run, rows) =
        state.db.read(move |c| Ok((storage::get_run(c, id)?, storage::telemetry(c, id)?))).await?;
    if run.is_none() {
        return Err(ApiError::not_found(format!("no run {id}")));
    }
    let internal = |e: String| ApiError(StatusCode::INTERNAL_SERVER_ERROR, e);
    match q.format.unwrap_or_default() {
        TelemetryFormat::Csv => {
            let mut w = csv::Writer::from_writer(Vec::with_capacity(rows.len() * 160));
            w.write_record(Tick::COLUMNS).map_err(|e| internal(e.to_string()))?;
            let mut cells: Vec<String> = Vec::with_capacity(Tick::COLUMNS.len());
            for r in &rows {
                cells.clear();
                cells.extend(r.values().into_iter().map(|v| match v {
                    ColumnValue::Null => String::new(),
                    ColumnValue::Real(x) => x.to_string(),
                    ColumnValue::Int(i) => i.to_string(),
                    ColumnValue::Text(t) => t,
                }));
                w.write_record(&cells).map_err(|e| internal(e.to_string()))?;
            }
            let out = w.into_inner().map_err(|e| internal(e.to_string()))?;
            let name = format!("attachment; filename=\"run-{id}.csv\"");
            Ok(([(header::CONTENT_TYPE, "text/csv".to_string()), (header::CONTENT_DISPOSITION, name)], out)
                .into_response())
        }
        TelemetryFormat::Ndjson => {
            let mut out = Vec::with_capacity(rows.len() * 200);
            for r in &rows {
                serde_json::to_writer(&mut out, r).map_err(|e| internal(e.to_string()))?;
                out.push(b'\n');
            }
            Ok(([(header::CONTENT_TYPE, "application/x-ndjson")], out).into_response())
        }
    }
}

/// A run's recording (MCAP): the live Foxglove topics, every raw MCU sample
/// and every command sent, the robot description and calibration attached.
/// Open it in Foxglove or Lichtblick, or replay it with `mwr replay`.
#[utoipa::path(get, path = "/api/runs/{id}/recording.mcap", tag = "runs", operation_id = "run_recording",
    params(("id" = i64, Path, description = "run id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64)),
    responses((status = 200, description = "the MCAP file", content_type = "application/octet-stream", body = Vec<u8>),
              (status = 404, description = "no such run, or no recording of it", body = ErrorBody),
              (status = 409, description = "the run is still being recorded", body = ErrorBody)))]
pub async fn recording(State(state): State<Shared>, ApiPath(id): ApiPath<i64>) -> ApiResult<Response> {
    if loop_status(&state)?.status.run.active() == Some(id) {
        return Err(ApiError::conflict(format!(
            "run {id} is still running; its recording is ready when it ends"
        )));
    }
    let path = crate::dash::recorder::path_for(&state.recordings, id);
    // The recorder finishes the file just after the run ends: wait briefly.
    let mut file = None;
    for _ in 0..20 {
        match finished_file(&path).await {
            Ok(Some(f)) => {
                file = Some(f);
                break;
            }
            Ok(None) => tokio::time::sleep(std::time::Duration::from_millis(50)).await,
            Err(_) => break,
        }
    }
    let Some((file, len)) = file else {
        return match state.db.read(move |c| storage::get_run(c, id)).await? {
            Some(_) => Err(ApiError::not_found(format!("run {id} has no recording"))),
            None => Err(ApiError::not_found(format!("no run {id}"))),
        };
    };
    let name = format!("attachment; filename=\"run-{id}.mcap\"");
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_DISPOSITION, name),
            (header::CONTENT_LENGTH, len.to_string()),
        ],
        axum::body::Body::from_stream(chunks(file)),
    )
        .into_response())
}

/// The recording at `path`, opened, with its length, if it is finished
/// (ends with the MCAP magic); `None` while the recorder is still on it.
async fn finished_file(path: &std::path::Path) -> std::io::Result<Option<(tokio::fs::File, u64)>> {
    use tokio::io::{AsyncReadExt, AsyncSeekExt};
    let mut f = tokio::fs::File::open(path).await?;
    let len = f.metadata().await?.len();
    let magic = crate::dash::mcap_check::MAGIC;
    if len < 2 * magic.len() as u64 {
        return Ok(None);
    }
    f.seek(std::io::SeekFrom::End(-(magic.len() as i64))).await?;
    let mut tail = [0u8; 8];
    f.read_exact(&mut tail).await?;
    if &tail != magic {
        return Ok(None);
    }
    f.seek(std::io::SeekFrom::Start(0)).await?;
    Ok(Some((f, len)))
}

/// A file as a stream of [`crate::daemon::http::CHUNK_BYTES`] chunks: a
/// download holds a chunk or two (the one read, the one hyper is writing),
/// not the file.
fn chunks(file: tokio::fs::File) -> impl futures_util::Stream<Item = std::io::Result<bytes::Bytes>> {
    use tokio::io::AsyncReadExt;
    futures_util::stream::unfold(Some(file), |file| async move {
        let mut file = file?;
        let mut buf = vec![0u8; crate::daemon::http::CHUNK_BYTES];
        match file.read(&mut buf).await {
            Ok(0) => None,
            Ok(n) => {
                buf.truncate(n);
                Some((Ok(bytes::Bytes::from(buf)), Some(file)))
            }
            Err(e) => Some((Err(e), None)),
        }
    })
}
