//! `/api/paths`: upload, preview, list, fetch, delete.

use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{ApiPath, RawBody, check_name, parse_json};
use super::state::Shared;
use crate::control::path::{MAX_POINTS, Path, Preset};
use crate::control::reference::AutoReference;
use crate::control::route::{HeadingSpec, Shape, heading_marks, with_heading};
use crate::daemon::storage::{self, PathRecord, StorageMsg};
use crate::geometry::Vec2;

/// Largest coordinate accepted, mm (100 m).
pub const MAX_COORD_MM: f64 = 100_000.0;

/// A path given by its vertices.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PointsPath {
    /// A label, 1 to 200 characters.
    #[schema(min_length = 1, max_length = 200, pattern = "^[^\\u0000-\\u001F\\u007F-\\u009F]*$")]
    pub name: String,
    /// Vertices `[[x_mm, y_mm], …]`, world frame, each coordinate within
    /// ±100 000 mm. Consecutive duplicates are dropped; a path whose points
    /// all coincide is a target to drive to.
    #[schema(min_items = 1, max_items = 100000)]
    pub points: Vec<Coord>,
    /// Follow a smooth curve through the points (centripetal Catmull-Rom)
    /// instead of straight segments. Default false.
    #[serde(default)]
    pub smooth: bool,
    /// Where the robot faces. Default `{"mode": "hold"}`.
    #[serde(default)]
    pub heading: HeadingSpec,
}

/// One vertex, `[x_mm, y_mm]`.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Coord(pub [f64; 2]);

impl utoipa::PartialSchema for Coord {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
        let coord = ObjectBuilder::new()
            .schema_type(Type::Number)
            .minimum(Some(-MAX_COORD_MM))
            .maximum(Some(MAX_COORD_MM));
        ArrayBuilder::new()
            .items(coord)
            .min_items(Some(2))
            .max_items(Some(2))
            .description(Some("[x_mm, y_mm], world frame"))
            .build()
            .into()
    }
}

impl ToSchema for Coord {}

/// A path generated on the daemon.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PresetPath {
    /// A label, 1 to 200 characters.
    #[schema(min_length = 1, max_length = 200, pattern = "^[^\\u0000-\\u001F\\u007F-\\u009F]*$")]
    pub name: String,
    /// The shape.
    pub preset: Preset,
    /// Where the robot faces (`hold` or `tangent`; a preset has no
    /// waypoints). Default `{"mode": "hold"}`.
    #[serde(default)]
    pub heading: HeadingSpec,
}

/// `POST /api/paths`: either `points` or a `preset`. (Documentation only:
/// the body is dispatched on its keys, see `build`.)
#[derive(Debug, Deserialize, ToSchema)]
#[serde(untagged)]
#[allow(dead_code)]
pub enum NewPath {
    /// Vertices.
    Points(PointsPath),
    /// A preset.
    Preset(PresetPath),
}

/// `201` of `POST /api/paths`.
#[derive(Debug, Serialize, ToSchema)]
pub struct PathCreated {
    /// The new path's id.
    pub id: i64,
    /// Its length, mm.
    pub length_mm: f64,
}

/// `200` of `POST /api/paths/preview`: what a path would be, not stored.
#[derive(Debug, Serialize, ToSchema)]
pub struct PathPreview {
    /// Its length, mm.
    pub length_mm: f64,
    /// What the robot would follow `[x_mm, y_mm]`: the sampled curve of a
    /// smooth path, the polyline otherwise.
    pub curve: Vec<[f64; 2]>,
    /// The heading reference `[x_mm, y_mm, heading_deg]` every 25 mm
    /// (empty for `hold`).
    pub heading_marks: Vec<[f64; 3]>,
    /// What a run with `reference: auto` (the default) would drive it with, and why.
    pub auto_reference: AutoReference,
}

/// Spacing of the heading marks, mm.
const MARK_EVERY_MM: f64 = 25.0;

/// `GET /api/paths`.
#[derive(Debug, Serialize, ToSchema)]
pub struct PathList {
    /// Every stored path, without its points.
    pub paths: Vec<PathRecord>,
}

/// A path as the body gives it: its name, the points storage keeps, the
/// built path, the preset and how the points are built.
struct Built {
    name: String,
    points: Vec<Vec2>,
    path: Path,
    preset: Option<Preset>,
    shape: Shape,
}

/// Which of the two shapes a body holds, decided by its keys so that the
/// error names the field at fault rather than "no variant matched".
fn build(body: &[u8]) -> ApiResult<Built> {
    let keys: serde_json::Map<String, serde_json::Value> = parse_json(body)?;
    let path = match (keys.contains_key("points"), keys.contains_key("preset")) {
        (true, true) => return Err(ApiError::invalid("give either `points` or `preset`, not both")),
        (false, false) => return Err(ApiError::invalid("give `points` ([[x_mm, y_mm], …]) or a `preset`")),
        (true, false) => {
            let p: PointsPath = parse_json(body)?;
            check_name("name", &p.name)?;
            let n = p.points.len();
            if n > MAX_POINTS {
                return Err(ApiError::invalid(format!(
                    "field `points` has {n} points; at most {MAX_POINTS} are accepted"
                )));
            }
            if let Some(i) =
                p.points.iter().position(|q| q.0.iter().any(|c| !c.is_finite() || c.abs() > MAX_COORD_MM))
            {
                return Err(ApiError::invalid(format!(
                    "field `points[{i}]` must hold finite coordinates within ±{MAX_COORD_MM} mm"
                )));
            }
            let pts: Vec<Vec2> = p.points.iter().map(|q| Vec2::new(q.0[0], q.0[1])).collect();
            let shape = Shape { smooth: p.smooth, heading: p.heading };
            let path = shape.build(&pts).map_err(|e| ApiError::invalid(format!("field `points`: {e}")))?;
            Built { name: p.name, points: pts, path, preset: None, shape }
        }
        (false, true) => {
            let p: PresetPath = parse_json(body)?;
            check_name("name", &p.name)?;
            let generated =
                p.preset.build().map_err(|e| ApiError::invalid(format!("field `preset`: {e}")))?;
            let points = generated.points().to_vec();
            let path = with_heading(generated, &p.heading)
                .map_err(|e| ApiError::invalid(format!("field `heading`: {e}")))?;
            let shape = Shape { smooth: false, heading: p.heading };
            Built { name: p.name, points, path, preset: Some(p.preset), shape }
        }
    };
    Ok(path)
}

/// Store a path.
#[utoipa::path(post, path = "/api/paths", tag = "paths", operation_id = "create_path",
    request_body(content = inline(NewPath), description = "`{name, points}` or `{name, preset}`"),
    responses((status = 201, description = "stored", body = PathCreated, links(
        ("GetPath" = (operation_id = "get_path", parameters(("id" = "$response.body#/id")))),
        ("DeletePath" = (operation_id = "delete_path", parameters(("id" = "$response.body#/id"))))
    ))))]
pub async fn create(
    State(state): State<Shared>,
    RawBody(body): RawBody,
) -> ApiResult<(StatusCode, Json<PathCreated>)> {
    state.storage_writes()?;
    // Parsing and building 100,000 points is not for an async worker.
    let (name, points, preset, shape, length_mm) = state
        .heavy
        .run("POST /api/paths", move || {
            let Built { name, points, path, preset, shape } = build(&body)?;
            let points: Vec<[f64; 2]> = points.iter().map(|p| [p.x, p.y]).collect();
            let preset = preset.map(|p| serde_json::to_string(&p).unwrap_or_default());
            let shape = serde_json::to_string(&shape).unwrap_or_default();
            Ok::<_, ApiError>((name, points, preset, shape, path.length_mm()))
        })
        .await??;
    let id = state
        .db
        .ask(|reply| StorageMsg::SavePath { name, points, preset, shape, length_mm, purpose: None, reply })
        .await?;
    Ok((StatusCode::CREATED, Json(PathCreated { id, length_mm })))
}

/// What a path would be — its curve and heading reference — without storing it.
#[utoipa::path(post, path = "/api/paths/preview", tag = "paths", operation_id = "preview_path",
    request_body(content = inline(NewPath), description = "the body `POST /api/paths` takes"),
    responses((status = 200, description = "the path as it would be driven", body = PathPreview),
              (status = 400, description = "not a path", body = ErrorBody)))]
pub async fn preview(State(state): State<Shared>, RawBody(body): RawBody) -> ApiResult<Response> {
    state
        .heavy
        .run("POST /api/paths/preview", move || Ok(json_response(&preview_of(&build(&body)?.path))))
        .await?
}

/// A JSON answer serialized where it is built (a heavy worker), not on an
/// async worker as axum's `Json` would.
fn json_response<T: Serialize>(value: &T) -> Response {
    match serde_json::to_vec(value) {
        Ok(bytes) => ([(header::CONTENT_TYPE, "application/json")], bytes).into_response(),
        Err(e) => ApiError::internal(format!("encoding the answer: {e}")).into_response(),
    }
}

fn preview_of(path: &Path) -> PathPreview {
    PathPreview {
        length_mm: path.length_mm(),
        curve: path.points().iter().map(|p| [p.x, p.y]).collect(),
        heading_marks: heading_marks(path, MARK_EVERY_MM),
        auto_reference: AutoReference::for_shape(path.heading().steers(), path.is_curve()),
    }
}

/// Rebuilds a stored path as it was uploaded (runs drive this).
pub fn rebuild(record: &PathRecord) -> Result<Path, crate::control::path::PathError> {
    let pts: Vec<Vec2> = record.points.iter().flatten().map(|p| Vec2::new(p[0], p[1])).collect();
    Shape { smooth: record.smooth, heading: record.heading.clone() }.build(&pts)
}

/// Stores the path through `points` as `shape` builds it, for a run
/// (`purpose`: a go-to's, a fleet order's; such paths are not listed);
/// its id. A path that cannot be built is a 422 that names `name`.
pub(crate) async fn store_route(
    state: &Shared,
    name: String,
    points: &[Vec2],
    shape: &Shape,
    purpose: &'static str,
) -> ApiResult<i64> {
    let path = shape.build(points).map_err(|e| ApiError::invalid(format!("{name}: {e}")))?;
    let length_mm = path.length_mm();
    let points: Vec<[f64; 2]> = points.iter().map(|p| [p.x, p.y]).collect();
    let shape = serde_json::to_string(shape).unwrap_or_default();
    Ok(state
        .db
        .ask(|reply| StorageMsg::SavePath {
            name,
            points,
            preset: None,
            shape,
            length_mm,
            purpose: Some(purpose),
            reply,
        })
        .await?)
}

/// List paths (without their points).
#[utoipa::path(get, path = "/api/paths", tag = "paths", operation_id = "list_paths",
    responses((status = 200, description = "every stored path", body = PathList)))]
pub async fn list(State(state): State<Shared>) -> ApiResult<Json<PathList>> {
    Ok(Json(PathList { paths: state.db.read(storage::list_paths).await? }))
}

/// One path, with its points.
#[utoipa::path(get, path = "/api/paths/{id}", tag = "paths", operation_id = "get_path",
    params(("id" = i64, Path, description = "path id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64)),
    responses((status = 200, description = "the path", body = PathRecord),
              (status = 404, description = "no such path", body = ErrorBody)))]
pub async fn get_one(State(state): State<Shared>, ApiPath(id): ApiPath<i64>) -> ApiResult<Response> {
    // A kept answer is served while its path is stored (a GET that raced a
    // DELETE may have kept one for a path just deleted).
    if let Some(bytes) = state.built_paths.get(id) {
        if state.db.read(move |c| storage::path_exists(c, id)).await? {
            return Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response());
        }
        state.built_paths.remove(id);
    }
    let Some(record) = state.db.read(move |c| storage::get_path(c, id)).await? else {
        return Err(ApiError::not_found(format!("no path {id}")));
    };
    // The curve is built once per daemon and kept (within a budget): a
    // stored path never changes.
    let bytes = state
        .heavy
        .run("GET /api/paths/{id}", move || {
            let mut p = record;
            if let Ok(path) = rebuild(&p) {
                let v = preview_of(&path);
                (p.curve, p.heading_marks) = (Some(v.curve), Some(v.heading_marks));
            }
            serde_json::to_vec(&p).map(bytes::Bytes::from)
        })
        .await?
        .map_err(|e| ApiError::internal(format!("encoding path {id}: {e}")))?;
    state.built_paths.insert(id, bytes.clone());
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

/// Delete a path.
#[utoipa::path(delete, path = "/api/paths/{id}", tag = "paths", operation_id = "delete_path",
    params(("id" = i64, Path, description = "path id", minimum = -9223372036854775808i64, maximum = 9223372036854775807i64)),
    responses((status = 204, description = "deleted"),
              (status = 404, description = "no such path", body = ErrorBody)))]
pub async fn delete(State(state): State<Shared>, ApiPath(id): ApiPath<i64>) -> ApiResult<StatusCode> {
    state.built_paths.remove(id);
    if state.db.ask(|reply| StorageMsg::DeletePath(id, reply)).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::not_found(format!("no path {id}")))
    }
}
