//! `/api/tune`: `mwr tune` run by the daemon, on the twin fitted from the
//! active calibration, with progress; its result is kept with that
//! calibration and, if asked, made the defaults for new runs.
//!
//! One tune at a time. The search runs on threads of its own at the lowest
//! CPU priority (nice 19), so the control loop keeps its 15 ms period while
//! the robot drives.

use std::sync::atomic::Ordering;

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{Empty, JsonBody};
use super::state::Shared;
use super::status::loop_status;
use super::tune_job::{TuneJob, TuneJobState, TuneState};
use crate::calibrate::file::CalibrationFile;
use crate::control::controller::ControllerKind;
use crate::daemon::storage::{self, StorageMsg};
use crate::tune::{
    Bench, DEFAULT_EVALUATIONS, DEFAULT_PATHS, DEFAULT_SEEDS, EVALUATIONS, SEEDS, TuneError, TuneProgress,
    TuneRequest, fitted_bench, paths_named, tune,
};

/// `POST /api/tune`: what to tune; unset fields take the defaults.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TuneStart {
    /// The controller; default: `/api/config`'s. The search starts from
    /// `/api/config`'s gains.
    pub controller: Option<ControllerKind>,
    /// Paths: `eight`, `infinity`, `line_<α0>`; default the 8, the ∞,
    /// `line_22.5` and `line_84.375`.
    #[schema(schema_with = path_names)]
    pub paths: Option<Vec<String>>,
    /// Noise seeds per candidate. Default 2. (Bounds: [`crate::tune::SEEDS`].)
    #[schema(minimum = 1, maximum = 8)]
    pub seeds: Option<u32>,
    /// Candidates to evaluate at most. Default 40. (Bounds: [`crate::tune::EVALUATIONS`].)
    #[schema(minimum = 1, maximum = 500)]
    pub evaluations: Option<u32>,
    /// Make the tuned gains the defaults for new runs when done. Default false.
    pub apply: Option<bool>,
}

/// The schema of `paths`: 1 to 34 of the suite's path names.
fn path_names() -> utoipa::openapi::schema::Array {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, SchemaType, Type};
    let names: Vec<String> = crate::experiment::suite::suite().into_iter().map(|p| p.name).collect();
    ArrayBuilder::new()
        .schema_type(SchemaType::from_iter([Type::Array, Type::Null]))
        .items(ObjectBuilder::new().schema_type(Type::String).enum_values(Some(names)))
        .min_items(Some(1))
        .max_items(Some(34))
        .description(Some("Paths to tune over; default the 8, the ∞, `line_22.5` and `line_84.375`."))
        .build()
}

/// The current or last tune.
#[utoipa::path(get, path = "/api/tune", tag = "tune", operation_id = "tune_job",
    responses((status = 200, description = "the tune's state", body = TuneJobState)))]
pub async fn job(State(state): State<Shared>) -> Json<TuneJobState> {
    Json(TuneJobState { job: state.tunes.with(|j| j.clone()) })
}

/// Start a tune; poll `GET /api/tune` for its progress and result.
#[utoipa::path(post, path = "/api/tune", tag = "tune", operation_id = "start_tune", request_body = TuneStart,
    responses((status = 202, description = "started", body = TuneJob),
              (status = 409, description = "a tune is running, or there is no twin to tune on", body = ErrorBody),
              (status = 422, description = "an unknown path or a setting out of range", body = ErrorBody)))]
pub async fn start(
    State(state): State<Shared>,
    JsonBody(req): JsonBody<TuneStart>,
) -> ApiResult<(StatusCode, Json<TuneJob>)> {
    let names: Vec<String> = req.paths.clone().unwrap_or_else(|| DEFAULT_PATHS.map(String::from).to_vec());
    if names.is_empty() || names.len() > 34 {
        return Err(ApiError::invalid(format!("field `paths` must hold 1 to 34 paths, got {}", names.len())));
    }
    let paths = paths_named(&names).map_err(|e| ApiError::invalid(format!("field `paths`: {e}")))?;
    let seeds = req.seeds.unwrap_or(DEFAULT_SEEDS as u32);
    SEEDS.check(f64::from(seeds))?;
    let evaluations = req.evaluations.unwrap_or(DEFAULT_EVALUATIONS as u32);
    EVALUATIONS.check(f64::from(evaluations))?;
    let defaults = *state.defaults.read().await;
    let controller = req.controller.unwrap_or(defaults.controller);
    let robot = loop_status(&state)?.robot.clone();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get().saturating_sub(1).max(1));

    // The one tune is claimed first, so that a second request is refused
    // at once rather than after a twin is fitted for it.
    let job = state.tunes.with(|slot| {
        if slot.as_ref().is_some_and(|j| j.state == TuneState::Running) {
            return Err(ApiError::conflict("a tune is running: wait for it, or POST /api/tune/stop"));
        }
        let job = TuneJob {
            id: slot.as_ref().map_or(1, |j| j.id + 1),
            state: TuneState::Running,
            controller,
            tuned_on: "(fitting the twin)".into(),
            progress: TuneProgress {
                evaluations: 0,
                max_evaluations: evaluations as usize + 1,
                best_cost: 1.0,
            },
            result: None,
            error: None,
            calibration_id: None,
            applied: false,
            wall_s: 0.0,
        };
        *slot = Some(job.clone());
        Ok(job)
    })?;
    let fitted = twin_to_tune(&state, paths, seeds as usize, threads, robot).await;
    let (bench, file, tuned_on, calibration_id) = match fitted {
        Ok(f) => f,
        Err(e) => {
            state.tunes.with(|j| {
                if let Some(j) = j.as_mut().filter(|j| j.id == job.id) {
                    j.state = TuneState::Failed;
                    j.error = Some(e.1.clone());
                }
            });
            return Err(e);
        }
    };
    let job = state.tunes.with(|j| {
        let j = j.as_mut().filter(|j| j.id == job.id)?;
        j.tuned_on = tuned_on.clone();
        j.calibration_id = calibration_id;
        Some(j.clone())
    });
    let job = job.ok_or_else(|| ApiError::internal("the tune's slot was taken"))?;
    state.tunes.stop.store(false, Ordering::Relaxed);
    let request = TuneRequest {
        base: crate::control::run::RunConfig { controller, ..defaults },
        max_evaluations: evaluations as usize,
    };
    let st = state.clone();
    let apply = req.apply.unwrap_or(false);
    tokio::spawn(async move { finish(st, bench, request, file, calibration_id, tuned_on, apply).await });
    Ok((StatusCode::ACCEPTED, Json(job)))
}

/// The twin a tune runs on: fitted from the active calibration (on a heavy
/// worker: a fit takes a few hundred ms), or the embedded twin itself while
/// no calibration with steps is active; with the file the result is kept
/// in, what to call the twin, and the calibration's id.
async fn twin_to_tune(
    state: &Shared,
    paths: Vec<crate::experiment::suite::SuitePath>,
    seeds: usize,
    threads: usize,
    robot: crate::robot::RobotDescription,
) -> ApiResult<(Bench, CalibrationFile, String, Option<i64>)> {
    let stored = state.db.read(|c| storage::calibration_json(c, None)).await?;
    let embedded = state.twin.as_ref().map(|t| t.config().clone());
    state
        .heavy
        .run("POST /api/tune", move || {
            let (id, file) =
                match stored.and_then(|(id, j)| CalibrationFile::from_json(&j).ok().map(|f| (id, f))) {
                    Some((id, f)) => (Some(id), f),
                    None => (None, CalibrationFile::paper()),
                };
            match fitted_bench(&file, &robot, paths.clone(), seeds, threads) {
                Ok((bench, _)) => {
                    let name = if file.name.is_empty() {
                        "the active calibration".to_string()
                    } else {
                        format!("\"{}\"", file.name)
                    };
                    Ok((bench, file, format!("the twin fitted from calibration {name}"), id))
                }
                Err(fit_error) => match embedded {
                    Some(twin) if id.is_none() => {
                        let linearizer = file
                            .linearizer()
                            .map_err(|e| ApiError::conflict(format!("the active calibration: {e}")))?;
                        let bench = Bench::new(twin, linearizer, paths, seeds, threads);
                        let on = "the embedded twin itself (no calibration with steps is active)".to_string();
                        Ok((bench, file, on, None))
                    }
                    _ => Err(ApiError::conflict(format!(
                        "{fit_error}: calibrate first (the Calibration tab, or `mwr calibrate`)"
                    ))),
                },
            }
        })
        .await?
}

/// Runs the search on a thread of its own, then keeps and applies the result.
async fn finish(
    state: Shared,
    bench: Bench,
    request: TuneRequest,
    mut file: CalibrationFile,
    calibration_id: Option<i64>,
    tuned_on: String,
    apply: bool,
) {
    let t0 = std::time::Instant::now();
    let (tx, rx) = tokio::sync::oneshot::channel();
    let st = state.clone();
    let spawned = std::thread::Builder::new().name("tune".into()).spawn(move || {
        lowest_priority();
        let stop = st.tunes.stop.clone();
        let r = tune(&bench, &request, &mut |p| {
            st.tunes.with(|j| {
                if let Some(j) = j {
                    j.progress = *p;
                    j.wall_s = t0.elapsed().as_secs_f64();
                }
            });
            !stop.load(Ordering::Relaxed)
        });
        let _ = tx.send(r);
    });
    let outcome = match spawned {
        Ok(_) => rx.await.unwrap_or(Err(TuneError::Lost("its thread panicked".into()))),
        Err(e) => Err(TuneError::Lost(format!("its thread could not start: {e}"))),
    };
    let (mut applied, mut error) = (false, None);
    let result = match outcome {
        Ok(mut r) => {
            r.tuned_on = tuned_on;
            if let Some(id) = calibration_id {
                file.keep_tune(r.clone());
                let json = serde_json::to_string(&file).unwrap_or_default();
                if let Err(e) = state.db.ask(|reply| StorageMsg::UpdateCalibration { id, json, reply }).await
                {
                    tracing::warn!(error = %e, "the tune could not be kept with its calibration");
                }
            }
            if apply && !r.stopped {
                // Gains tuned for one calibration are not the defaults of another.
                let active = state.db.read(|c| storage::calibration_json(c, None)).await.ok().flatten();
                let active_id = active.map(|(id, _)| id);
                if active_id != calibration_id {
                    error = Some(format!(
                        "not applied: the tune was for calibration {}, and calibration {} is active now",
                        calibration_id.map_or("(none)".into(), |i| format!("#{i}")),
                        active_id.map_or("(none)".into(), |i| format!("#{i}"))
                    ));
                } else {
                    let d = r.applied_to(*state.defaults.read().await);
                    match super::robot::set_defaults(&state, d).await {
                        Ok(_) => applied = true,
                        Err(e) => error = Some(format!("not applied: {}", e.1)),
                    }
                }
            }
            Some(r)
        }
        Err(e) => {
            error = Some(e.to_string());
            None
        }
    };
    tracing::info!(
        cost = result.as_ref().map(|r| r.cost),
        applied,
        wall_s = t0.elapsed().as_secs_f64(),
        "tune ended"
    );
    state.tunes.with(|j| {
        if let Some(j) = j {
            j.state = match &result {
                None => TuneState::Failed,
                Some(r) if r.stopped => TuneState::Stopped,
                Some(_) => TuneState::Done,
            };
            j.result = result;
            j.error = error;
            j.applied = applied;
            j.wall_s = t0.elapsed().as_secs_f64();
        }
    });
}

/// Nice 19 for the calling thread and the workers it starts (Linux: a
/// thread's nice value is its own and is inherited).
fn lowest_priority() {
    // SAFETY: setpriority only reads its arguments; 0 names the calling thread.
    let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, 19) };
    if r != 0 {
        tracing::debug!("could not lower the tune's priority");
    }
}

/// `POST /api/tune/stop`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TuneStopping {
    /// Whether a tune was running (it ends with the best gains so far).
    pub stopping: bool,
}

/// Stop the running tune; it answers with the best gains so far.
#[utoipa::path(post, path = "/api/tune/stop", tag = "tune", operation_id = "stop_tune",
    request_body(content = Empty, description = "`{}`"),
    responses((status = 200, description = "stopping, or nothing to stop", body = TuneStopping)))]
pub async fn stop(State(state): State<Shared>, JsonBody(Empty {}): JsonBody<Empty>) -> Json<TuneStopping> {
    let running = state.tunes.with(|j| j.as_ref().is_some_and(|j| j.state == TuneState::Running));
    if running {
        state.tunes.stop.store(true, Ordering::Relaxed);
    }
    Json(TuneStopping { stopping: running })
}
