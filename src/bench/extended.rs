//! `mwr bench paper --suite extended`: paths as users draw them, beyond
//! the paper's — turning while driving, smooth curves, the speed profile —
//! and the paper's claim that LA-G needs no kinematic model, measured
//! where the geometry matters: on paths that turn the robot.
//!
//! Every run uses the defaults a user gets — `RunConfig::default()` with
//! only the controller set, so the `auto` reference (`profile` on these
//! paths) at 20 mm/s — on one calibrated unit of the twin, like the paper
//! suite. The geometry claim drives the turning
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
use crate::control::route::{HeadingSpec, from_waypoints, with_heading};
use crate::control::run::RunConfig;
use crate::experiment::{TracePoint, Trial, run_trial};
use crate::geometry::{Vec2, wrap_deg_180};
use crate::robot::RobotDescription;
use crate::sim::TwinConfig;

/// Side of the square, mm.
const SQUARE_MM: f64 = 200.0;
/// Radius of the tight loop and of the crab path's circle, mm.
pub const LOOP_RADIUS_MM: f64 = 80.0;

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
/// the heading given at its next corner; a spline slalom; a tight loop
/// facing along it; the same loop driven sideways (facing 90° left of the
/// direction of travel, a crab).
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
        ExtendedPath { name: "loop_tangent", path: Arc::new(circle(0.0)), corners: Vec::new() },
        ExtendedPath { name: "crab_loop", path: Arc::new(circle(90.0)), corners: Vec::new() },
    ]
}

/// The circle of [`LOOP_RADIUS_MM`] faced along its tangent plus `offset_deg`.
fn circle(offset_deg: f64) -> Path {
    let c = Preset::Circle { radius_mm: LOOP_RADIUS_MM }.build().expect("the preset builds");
    with_heading(c, &HeadingSpec::Tangent { offset_deg }).expect("a valid heading")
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
    /// Largest true heading error from the path's heading where the true
    /// robot is, once aligned, degrees.
    pub heading_max_error_deg: f64,
    /// Its IAE once aligned, degree·s.
    pub heading_iae_deg_s: f64,
    /// The largest true heading error from the run's heading reference
    /// once aligned, degrees (what the geometry claim shows: the robot
    /// believes it faces its reference).
    pub heading_vs_reference_max_deg: f64,
    /// The worst corner: the true heading error at the robot's closest
    /// approach to a corner's heading target, largest over the corners,
    /// degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corner_error_deg: Option<f64>,
    /// The longest time the true robot stood still (no translation above
    /// 1 mm/s, no turn above 1°/s) between its start and its end, s.
    pub longest_still_s: f64,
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
    let run = RunConfig { controller, ..RunConfig::default() };
    let trial = Trial {
        twin: twin.clone(),
        described: Some(described(twin, g)),
        path: p.path.clone(),
        run,
        keep_trace: true,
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
        heading_vs_reference_max_deg: 0.0,
        corner_error_deg: None,
        longest_still_s: 0.0,
        duration_s: 0.0,
        final_error_mm: None,
    };
    match run_trial(&trial, lin) {
        Ok(r) => {
            let corner_error_deg = (!p.corners.is_empty()).then(|| {
                p.corners.iter().map(|&(c, h)| at_closest_approach(&r.trace, c, h)).fold(0.0, f64::max)
            });
            ExtendedRun {
                longest_still_s: longest_still_s(&r.trace, p.path.length_mm()),
                completed: r.completed(),
                reason: r.reason().map(str::to_string),
                truth: r.truth.into(),
                heading_max_error_deg: r.truth.heading_max_error_deg,
                heading_iae_deg_s: r.truth.heading_iae_deg_s,
                heading_vs_reference_max_deg: r.heading_vs_reference_max_deg,
                corner_error_deg,
                duration_s: r.truth.duration_s,
                final_error_mm: r.est.final_error_mm,
                ..base
            }
        }
        Err(e) => ExtendedRun { reason: Some(e.to_string()), ..base },
    }
}

/// The true heading error at the tick the true robot came closest to
/// `corner`, from the heading `target_deg` asked for there, degrees.
pub fn at_closest_approach(trace: &[TracePoint], corner: Vec2, target_deg: f64) -> f64 {
    trace
        .iter()
        .min_by(|a, b| (a.truth - corner).norm().total_cmp(&(b.truth - corner).norm()))
        .map_or(f64::INFINITY, |t| wrap_deg_180(t.true_heading_deg - target_deg).abs())
}

/// Still: slower than this, mm/s and degrees/s (the true motion over
/// [`STILL_WINDOW_S`]).
const STILL_MM_S: f64 = 1.0;
const STILL_DEG_S: f64 = 1.0;
/// The window the motion is judged over, s (a tick's motion is mostly noise).
const STILL_WINDOW_S: f64 = 0.1;

/// The longest the true robot stood still between its first motion and
/// its arrival (its projection within 5 mm of the path's length, or the
/// last tick), s. A turn on the spot is not standing still.
pub fn longest_still_s(trace: &[TracePoint], length_mm: f64) -> f64 {
    let Some(first) = trace.iter().position(|t| (t.truth - trace[0].truth).norm() > 1.0) else { return 0.0 };
    let end = trace.iter().rposition(|t| t.true_s_mm < length_mm - 5.0).map_or(trace.len(), |i| i + 1);
    let (mut still_since, mut longest) = (None::<f64>, 0.0f64);
    let mut j = first;
    for i in first..end {
        while trace[i].t_s - trace[j].t_s > STILL_WINDOW_S {
            j += 1;
        }
        let dt = trace[i].t_s - trace[j].t_s;
        let moving = dt <= 0.0
            || (trace[i].truth - trace[j].truth).norm() / dt > STILL_MM_S
            || wrap_deg_180(trace[i].true_heading_deg - trace[j].true_heading_deg).abs() / dt > STILL_DEG_S;
        match (moving, still_since) {
            (false, None) => still_since = Some(trace[j].t_s),
            (true, Some(t0)) => {
                longest = longest.max(trace[i].t_s - t0);
                still_since = None;
            }
            _ => {}
        }
    }
    if let Some(t0) = still_since {
        longest = longest.max(trace[end - 1].t_s - t0);
    }
    longest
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
