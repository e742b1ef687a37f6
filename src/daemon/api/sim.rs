//! `/api/sim/*`: the embedded twin's ground truth and fault injection
//! (404 when the daemon drives a real serial port).

use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::Empty;
use super::extract::JsonBody;
use super::state::Shared;
use crate::sim::{FaultKind, PtyTwin};
use crate::status::PoseJson;

/// The twin's wheels.
#[derive(Debug, Serialize, ToSchema)]
pub struct TruthWheels {
    /// True surface speeds, mm/s, wheels 1..4.
    pub surface_mm_s: [f64; 4],
    /// Duties the MCU applies.
    pub duty: [i16; 4],
}

/// `GET /api/sim/truth`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Truth {
    /// Twin time, s.
    pub t_s: f64,
    /// True pose.
    pub pose: PoseJson,
    /// The wheels.
    pub wheels: TruthWheels,
    /// MCU resets so far.
    pub mcu_resets: u32,
}

/// A fault to inject, for `duration_s` — but `mcu_reset`, which takes no
/// other field (a reboot is an instant; sending `duration_s` with it is a 422).
#[derive(Debug, Clone, Copy, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultRequest {
    /// Nothing crosses the line either way.
    LinkCut {
        /// How long, s.
        #[schema(minimum = 0.0, maximum = 3600.0)]
        duration_s: f64,
    },
    /// The MCU reboots.
    McuReset {},
    /// A mouse lifted off the floor: it reports, but no motion.
    MouseLifted {
        /// 0 = mouse 1 (centre), 1 = mouse 2.
        #[schema(minimum = 0, maximum = 1)]
        mouse: u8,
        /// How long, s.
        #[schema(minimum = 0.0, maximum = 3600.0)]
        duration_s: f64,
    },
    /// A mouse's ball slips: it reports only `factor` of its motion.
    MouseSlip {
        /// 0 = mouse 1 (centre), 1 = mouse 2.
        #[schema(minimum = 0, maximum = 1)]
        mouse: u8,
        /// Fraction of the motion reported.
        #[schema(minimum = 0.0, maximum = 1.0)]
        factor: f64,
        /// How long, s.
        #[schema(minimum = 0.0, maximum = 3600.0)]
        duration_s: f64,
    },
    /// A mouse's cable cut: no packets.
    MouseUnplugged {
        /// 0 = mouse 1 (centre), 1 = mouse 2.
        #[schema(minimum = 0, maximum = 1)]
        mouse: u8,
        /// How long, s.
        #[schema(minimum = 0.0, maximum = 3600.0)]
        duration_s: f64,
    },
    /// Someone turns the robot by hand about its centre (the bring-up's
    /// hand-turn step), `turns` full turns over `duration_s`.
    HandTurn {
        /// Full turns, counter-clockwise positive.
        #[schema(minimum = -10.0, maximum = 10.0)]
        turns: f64,
        /// How long the turn takes, s.
        #[schema(minimum = 0.5, maximum = 60.0)]
        duration_s: f64,
    },
    /// Someone pushes the robot straight ahead by `forward_mm` over
    /// `duration_s` (the bring-up's measured push).
    HandPush {
        /// Distance along the robot's forward axis, mm (negative: back).
        #[schema(minimum = -5000.0, maximum = 5000.0)]
        forward_mm: f64,
        /// How long the push takes, s.
        #[schema(minimum = 0.5, maximum = 60.0)]
        duration_s: f64,
    },
}

/// By hand, so that an error names the field (see [`crate::tagged`]).
impl<'de> Deserialize<'de> for FaultRequest {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Timed {
            duration_s: f64,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct None {}
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Mouse {
            mouse: u8,
            duration_s: f64,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Turn {
            turns: f64,
            duration_s: f64,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Pushed {
            forward_mm: f64,
            duration_s: f64,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Slip {
            mouse: u8,
            factor: f64,
            duration_s: f64,
        }
        use crate::tagged::{fields, split, unknown};
        let (kind, rest) = split(d, "kind")?;
        Ok(match kind.as_str() {
            "link_cut" => FaultRequest::LinkCut { duration_s: fields::<Timed, _>(rest)?.duration_s },
            "mcu_reset" => {
                fields::<None, _>(rest)?;
                FaultRequest::McuReset {}
            }
            "mouse_lifted" => {
                let Mouse { mouse, duration_s } = fields(rest)?;
                FaultRequest::MouseLifted { mouse, duration_s }
            }
            "mouse_slip" => {
                let Slip { mouse, factor, duration_s } = fields(rest)?;
                FaultRequest::MouseSlip { mouse, factor, duration_s }
            }
            "mouse_unplugged" => {
                let Mouse { mouse, duration_s } = fields(rest)?;
                FaultRequest::MouseUnplugged { mouse, duration_s }
            }
            "hand_turn" => {
                let Turn { turns, duration_s } = fields(rest)?;
                FaultRequest::HandTurn { turns, duration_s }
            }
            "hand_push" => {
                let Pushed { forward_mm, duration_s } = fields(rest)?;
                FaultRequest::HandPush { forward_mm, duration_s }
            }
            other => {
                return Err(unknown(
                    "kind",
                    other,
                    &[
                        "link_cut",
                        "mcu_reset",
                        "mouse_lifted",
                        "mouse_slip",
                        "mouse_unplugged",
                        "hand_turn",
                        "hand_push",
                    ],
                ));
            }
        })
    }
}

impl FaultRequest {
    fn check(self) -> ApiResult<(FaultKind, f64)> {
        let mouse = |m: u8| {
            if m <= 1 {
                Ok(m as usize)
            } else {
                Err(ApiError::invalid(format!("field `mouse` must be 0 or 1, got {m}")))
            }
        };
        let duration = |d: f64| super::extract::check_range("duration_s", d, 0.0, 3600.0, true);
        Ok(match self {
            FaultRequest::LinkCut { duration_s } => (FaultKind::LinkCut, duration(duration_s)?),
            FaultRequest::McuReset {} => (FaultKind::McuReset, 0.0),
            FaultRequest::MouseLifted { mouse: m, duration_s } => {
                (FaultKind::MouseLifted { mouse: mouse(m)? }, duration(duration_s)?)
            }
            FaultRequest::MouseSlip { mouse: m, factor, duration_s } => {
                let factor = super::extract::check_range("factor", factor, 0.0, 1.0, true)?;
                (FaultKind::MouseSlip { mouse: mouse(m)?, factor }, duration(duration_s)?)
            }
            FaultRequest::MouseUnplugged { mouse: m, duration_s } => {
                (FaultKind::MouseUnplugged { mouse: mouse(m)? }, duration(duration_s)?)
            }
            FaultRequest::HandTurn { turns, duration_s } => {
                let turns = super::extract::check_range("turns", turns, -10.0, 10.0, true)?;
                let d = super::extract::check_range("duration_s", duration_s, 0.5, 60.0, true)?;
                (FaultKind::HandTurn { turns }, d)
            }
            FaultRequest::HandPush { forward_mm, duration_s } => {
                let forward_mm =
                    super::extract::check_range("forward_mm", forward_mm, -5000.0, 5000.0, true)?;
                let d = super::extract::check_range("duration_s", duration_s, 0.5, 60.0, true)?;
                (FaultKind::HandPush { forward_mm }, d)
            }
        })
    }
}

/// What was injected.
#[derive(Debug, Serialize, ToSchema)]
pub struct Injected {
    /// The fault.
    pub injected: FaultKind,
    /// For how long, s.
    pub duration_s: f64,
}

/// `POST /api/sim/faults/clear`.
#[derive(Debug, Serialize, ToSchema)]
pub struct Cleared {
    /// Always true.
    pub cleared: bool,
}

fn twin(state: &Shared) -> ApiResult<&PtyTwin> {
    state
        .twin
        .as_deref()
        .ok_or_else(|| ApiError::not_found("no simulated robot: the daemon drives a real serial port"))
}

/// The twin's ground truth (never seen by the controller).
#[utoipa::path(get, path = "/api/sim/truth", tag = "sim", operation_id = "sim_truth",
    responses((status = 200, description = "ground truth", body = Truth),
              (status = 404, description = "no twin: a real robot is connected", body = ErrorBody),
              (status = 409, description = "the twin has not started yet", body = ErrorBody)))]
pub async fn truth(State(state): State<Shared>) -> ApiResult<Json<Truth>> {
    let twin = twin(&state)?;
    let t = twin.truth().ok_or_else(|| ApiError::conflict("the twin has not started yet"))?;
    Ok(Json(Truth {
        t_s: t.t_s,
        pose: PoseJson::from(t.pose),
        wheels: TruthWheels { surface_mm_s: t.wheel_mm_s, duty: t.duty },
        mcu_resets: twin.resets(),
    }))
}

/// Inject a fault into the twin, now.
#[utoipa::path(post, path = "/api/sim/faults", tag = "sim", operation_id = "sim_inject", request_body = FaultRequest,
    responses((status = 200, description = "injected", body = Injected),
              (status = 404, description = "no twin: a real robot is connected", body = ErrorBody)))]
pub async fn inject(
    State(state): State<Shared>,
    JsonBody(f): JsonBody<FaultRequest>,
) -> ApiResult<Json<Injected>> {
    let (kind, duration_s) = f.check()?;
    twin(&state)?.inject(kind, duration_s);
    Ok(Json(Injected { injected: kind, duration_s }))
}

/// End every injected fault.
#[utoipa::path(post, path = "/api/sim/faults/clear", tag = "sim", operation_id = "sim_clear",
    request_body(content = Empty, description = "`{}`"),
    responses((status = 200, description = "cleared", body = Cleared),
              (status = 404, description = "no twin: a real robot is connected", body = ErrorBody)))]
pub async fn clear(
    State(state): State<Shared>,
    JsonBody(Empty {}): JsonBody<Empty>,
) -> ApiResult<Json<Cleared>> {
    twin(&state)?.clear_faults();
    Ok(Json(Cleared { cleared: true }))
}
