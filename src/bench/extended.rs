//! `mwr bench paper --suite extended`: paths as users draw them, beyond
//! the paper's — turning while driving, smooth curves, the speed profile —
//! and the paper's claim that LA-G needs no kinematic model, measured
//! where the geometry matters: on paths that turn the robot.
//!
//! Every run uses the `profile` reference at 20 mm/s on one calibrated unit
//! of the twin, like the paper suite. The geometry claim drives the turning
//! paths with a description whose wheel geometry and mouse spacing D are
//! the twin's true build, 10 % larger, and 10 % smaller — and, to tell the
//! controller's model from the localization's, the wheel geometry alone
//! ±10 % off with D true.

use std::sync::Arc;

use serde::Serialize;

use super::paper::Scores;
use crate::control::controller::ControllerKind;
use crate::control::linearizer::Linearizer;
use crate::control::path::{Path, Preset};
use crate::control::reference::ReferenceKind;
use crate::control::route::{HeadingSpec, from_waypoints, with_heading};
use crate::control::run::RunConfig;
use crate::experiment::{Trial, run_trial};
use crate::geometry::{Vec2, wrap_deg_180};
use crate::robot::RobotDescription;
use crate::sim::TwinConfig;

/// The robot is "at" a corner within this of it, mm.
pub const CORNER_RADIUS_MM: f64 = 10.0;

/// Side of the square, mm.
const SQUARE_MM: f64 = 200.0;

/// One path of the extended suite.
#[derive(Debug, Clone)]
pub struct ExtendedPath {
    /// Its name in the tables.
    pub name: &'static str,
    /// The path.
    pub path: Arc<Path>,
    /// Heading targets at corners `(corner, heading_deg)` to check.
    pub corners: Vec<(Vec2, f64)>,
}

/// The 8 facing along the path; the square turning 90° along each side to
/// the heading given at its next corner; a spline slalom.
pub fn suite() -> Vec<ExtendedPath> {
    let eight = Preset::Eight { size_mm: 200.0 }.build().expect("the preset builds");
    let eight = with_heading(eight, &HeadingSpec::Tangent { offset_deg: 0.0 }).expect("a valid heading");
    let s = SQUARE_MM;
    let corners = [Vec2::ZERO, Vec2::new(s, 0.0), Vec2::new(s, s), Vec2::new(0.0, s), Vec2::ZERO];
    let headings = [0.0, 90.0, 180.0, 270.0, 360.0];
    let square = from_waypoints(
        &corners,
        false,
        &HeadingSpec::Waypoints { headings_deg: headings.iter().map(|h| Some(*h)).collect() },
    )
    .expect("a valid square");
    let slalom = [(0.0, 0.0), (60.0, 80.0), (-60.0, 160.0), (60.0, 240.0), (-60.0, 320.0), (0.0, 400.0)];
    let slalom: Vec<Vec2> = slalom.iter().map(|&(x, y)| Vec2::new(x, y)).collect();
    let slalom = from_waypoints(&slalom, true, &HeadingSpec::Hold).expect("a valid slalom");
    vec![
        ExtendedPath { name: "eight_tangent", path: Arc::new(eight), corners: Vec::new() },
        ExtendedPath {
            name: "square_corners",
            path: Arc::new(square),
            corners: corners[1..].iter().copied().zip(headings[1..].iter().copied()).collect(),
        },
        ExtendedPath { name: "slalom_spline", path: Arc::new(slalom), corners: Vec::new() },
    ]
}

/// How the description differs from the twin's build in a run: scales of
/// the described wheel geometry and of the mouse spacing D (1.0 = true).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Geometry {
    /// Half wheelbase and half track, over the true ones.
    pub wheels: f64,
    /// Mouse spacing D, over the true one.
    pub spacing: f64,
}

impl Geometry {
    /// The description as built.
    pub const TRUE: Geometry = Geometry { wheels: 1.0, spacing: 1.0 };
    /// The variations of the geometry claim, in table order.
    pub const OFF: [Geometry; 4] = [
        Geometry { wheels: 1.1, spacing: 1.1 },
        Geometry { wheels: 0.9, spacing: 0.9 },
        Geometry { wheels: 1.1, spacing: 1.0 },
        Geometry { wheels: 0.9, spacing: 1.0 },
    ];
}

/// One run of the extended suite.
#[derive(Debug, Clone, Serialize)]
pub struct ExtendedRun {
    /// Path name.
    pub path: &'static str,
    /// Controller name.
    pub controller: &'static str,
    /// Described geometry over the true one.
    pub geometry: Geometry,
    /// Twin seed.
    pub seed: u64,
    /// Ended completed.
    pub completed: bool,
    /// Why not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Scores of the true pose.
    #[serde(rename = "true")]
    pub truth: Scores,
    /// Largest true heading error from the reference once aligned, degrees.
    pub heading_max_error_deg: f64,
    /// True heading IAE once aligned, degree·s.
    pub heading_iae_deg_s: f64,
    /// The worst corner: the smallest true heading error reached within
    /// [`CORNER_RADIUS_MM`] of a corner, largest over the corners, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corner_error_deg: Option<f64>,
    /// Run duration, s.
    pub duration_s: f64,
    /// How far from the end the run ended, by the estimate (what the run
    /// judged arrival on), mm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_error_mm: Option<f64>,
}

/// The description of `twin`'s build with its geometry scaled by `g`.
pub fn described(twin: &TwinConfig, g: Geometry) -> RobotDescription {
    let mut d = twin.robot.clone();
    d.wheels.half_wheelbase_mm *= g.wheels;
    d.wheels.half_track_mm *= g.wheels;
    d.mouse_spacing_mm *= g.spacing;
    d
}

/// One run of `p` by `controller` on `twin`, described as `g` says.
pub fn one(
    p: &ExtendedPath,
    controller: ControllerKind,
    g: Geometry,
    twin: &TwinConfig,
    lin: &Linearizer,
) -> ExtendedRun {
    let run =
        RunConfig { controller, reference: ReferenceKind::Profile, speed_mm_s: 20.0, ..RunConfig::default() };
    let trial = Trial {
        twin: twin.clone(),
        described: Some(described(twin, g)),
        path: p.path.clone(),
        run,
        keep_trace: !p.corners.is_empty(),
    };
    let base = ExtendedRun {
        path: p.name,
        controller: controller.name(),
        geometry: g,
        seed: twin.seed,
        completed: false,
        reason: None,
        truth: crate::control::metrics::TrackingMetrics::default().into(),
        heading_max_error_deg: 0.0,
        heading_iae_deg_s: 0.0,
        corner_error_deg: None,
        duration_s: 0.0,
        final_error_mm: None,
    };
    match run_trial(&trial, lin) {
        Ok(r) => {
            let corner_error_deg = (!p.corners.is_empty()).then(|| {
                p.corners
                    .iter()
                    .map(|&(c, h)| {
                        r.trace
                            .iter()
                            .filter(|t| (t.truth - c).norm() <= CORNER_RADIUS_MM)
                            .map(|t| wrap_deg_180(t.true_heading_deg - h).abs())
                            .fold(f64::INFINITY, f64::min)
                    })
                    .fold(0.0, f64::max)
            });
            ExtendedRun {
                completed: r.completed(),
                reason: r.reason().map(str::to_string),
                truth: r.truth.into(),
                heading_max_error_deg: r.truth.heading_max_error_deg,
                heading_iae_deg_s: r.truth.heading_iae_deg_s,
                corner_error_deg,
                duration_s: r.truth.duration_s,
                final_error_mm: r.est.final_error_mm,
                ..base
            }
        }
        Err(e) => ExtendedRun { reason: Some(e.to_string()), ..base },
    }
}

/// Every run: each path by each controller with the true description,
/// then the turning paths by `lag` and `ik` with [`Geometry::OFF`];
/// `repeats` seeds each, on `threads` workers.
pub fn run_suite(
    twin: &TwinConfig,
    lin: &Linearizer,
    repeats: u32,
    threads: usize,
    progress: impl Fn(usize, usize) + Sync,
) -> Vec<ExtendedRun> {
    let paths = suite();
    let mut jobs = Vec::new();
    for (pi, p) in paths.iter().enumerate() {
        for r in 0..repeats {
            for c in ControllerKind::ALL {
                jobs.push((pi, p, c, 0, r));
            }
            if p.path.heading().steers() {
                for c in [ControllerKind::Lag, ControllerKind::Ik] {
                    for gi in 1..=Geometry::OFF.len() {
                        jobs.push((pi, p, c, gi, r));
                    }
                }
            }
        }
    }
    // Report order: path, controller, geometry, repeat.
    let ci = |c: ControllerKind| ControllerKind::ALL.iter().position(|x| *x == c).unwrap_or(0);
    jobs.sort_by_key(|&(pi, _, c, gi, r)| (pi, ci(c), gi, r));
    crate::experiment::pool::run_all(&jobs, threads, progress, |&(pi, p, c, gi, r)| {
        let seed = twin.seed + 1000 * r as u64 + pi as u64;
        let g = if gi == 0 { Geometry::TRUE } else { Geometry::OFF[gi - 1] };
        one(p, c, g, &TwinConfig { seed, ..twin.clone() }, lin)
    })
}
