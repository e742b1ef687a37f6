//! The calibration's figures, after the paper: step responses (Fig. 4),
//! velocity against PWM (Fig. 5), and the fitted PWM(v) with its data (Fig. 7).

use std::path::{Path, PathBuf};

use super::file::CalibrationFile;
use crate::control::linearizer::{Cubic, PAPER_CUBICS};
use crate::geometry::Vec2;
use crate::robot::Actuation;
use crate::svg::{COLORS, Plot, Series, Style, grid};

/// `(file name, SVG)` for each figure.
pub fn render(cal: &CalibrationFile) -> Vec<(&'static str, String)> {
    vec![
        ("step_responses.svg", step_responses(cal)),
        ("velocity_vs_pwm.svg", velocity_vs_pwm(cal)),
        ("fits.svg", fits(cal)),
    ]
}

/// Writes the figures into `dir`; returns their paths.
pub fn write(cal: &CalibrationFile, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    render(cal)
        .into_iter()
        .map(|(name, svg)| {
            let p = dir.join(name);
            std::fs::write(&p, svg)?;
            Ok(p)
        })
        .collect()
}

fn panel_title(i: usize, a: Actuation) -> String {
    format!("({}) {}", ["a", "b", "c", "d"][i], a.name())
}

fn step_responses(cal: &CalibrationFile) -> String {
    let plots: Vec<Plot> = Actuation::ALL
        .iter()
        .enumerate()
        .map(|(i, &a)| {
            let mut p = Plot::new(&panel_title(i, a), "time [s]", "45° displacement [mm]");
            p.legend = false;
            let dir = a.direction();
            let steps = cal.steps.iter().filter(|s| s.actuation == a && s.wheel.is_none() && s.moved);
            for (k, s) in steps.enumerate() {
                let pts = s.trace.iter().map(|q| (q[0], Vec2::new(q[1], q[2]).dot(dir))).collect();
                p.series.push(Series::new(
                    format!("PWM {}", s.pwm),
                    pts,
                    Style::Line,
                    COLORS[k % COLORS.len()],
                ));
            }
            p
        })
        .collect();
    grid(&plots, 2)
}

fn velocity_vs_pwm(cal: &CalibrationFile) -> String {
    let plots: Vec<Plot> = Actuation::ALL
        .iter()
        .enumerate()
        .map(|(i, &a)| {
            let pts = cal
                .steps
                .iter()
                .filter(|s| s.actuation == a && s.wheel.is_none())
                .map(|s| (s.pwm as f64, s.v_mm_s))
                .collect();
            Plot::new(&panel_title(i, a), "PWM", "45° velocity [mm/s]").with(Series::new(
                "measured",
                pts,
                Style::Markers,
                COLORS[0],
            ))
        })
        .collect();
    grid(&plots, 2)
}

fn curve(c: &Cubic, v_max: f64) -> Vec<(f64, f64)> {
    (0..=80).map(|k| k as f64 / 80.0 * v_max).map(|v| (v, c.eval(v))).collect()
}

fn fits(cal: &CalibrationFile) -> String {
    let v_top = cal.steps.iter().map(|s| s.v_mm_s).fold(cal.v_max_mm_s, f64::max);
    let plots: Vec<Plot> = Actuation::ALL
        .iter()
        .enumerate()
        .map(|(i, &a)| {
            let mut p = Plot::new(&panel_title(i, a), "45° velocity [mm/s]", "PWM");
            let used = |o: bool| {
                cal.steps
                    .iter()
                    .filter(move |s| s.actuation == a && s.wheel.is_none() && s.moved && s.outlier == o)
            };
            p.series.push(Series::new(
                "steps",
                used(false).map(|s| (s.v_mm_s, s.pwm as f64)).collect(),
                Style::Markers,
                COLORS[0],
            ));
            let outliers: Vec<(f64, f64)> = used(true).map(|s| (s.v_mm_s, s.pwm as f64)).collect();
            if !outliers.is_empty() {
                p.series.push(Series::new("outliers", outliers, Style::Markers, COLORS[1]));
            }
            {
                let e = cal.actuations.get(a);
                let label = match e.r2 {
                    Some(r2) => format!("fit, R² = {r2:.4}"),
                    None => "fit".to_string(),
                };
                p.series.push(Series::new(
                    label,
                    curve(&Cubic::new(e.coeffs), v_top),
                    Style::Line,
                    COLORS[2],
                ));
            }
            p.series.push(Series::new(
                "paper eq.",
                curve(&PAPER_CUBICS[a.index()], v_top),
                Style::Dashed,
                COLORS[3],
            ));
            p
        })
        .collect();
    grid(&plots, 2)
}
