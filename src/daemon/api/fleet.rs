//! `GET /api/fleet`: the VDA 5050 link to a fleet's broker (`--mqtt`).

use axum::Json;
use axum::extract::State;

use super::state::Shared;
use crate::daemon::fleet::FleetStatus;

/// The fleet link: its state, broker, topics, last error, and the fleet
/// order being driven (REST runs are refused with 409 meanwhile).
#[utoipa::path(get, path = "/api/fleet", tag = "status", operation_id = "fleet",
    responses((status = 200, description = "the VDA 5050 link (`state: off` without --mqtt)", body = FleetStatus)))]
pub async fn status(State(state): State<Shared>) -> Json<FleetStatus> {
    Json(state.fleet.status())
}
