//! A path as users give it — waypoints, whether to smooth them, and where
//! the robot faces — turned into the [`Path`] the controllers follow.
//!
//! The API, storage and the benchmarks build paths here only, so a stored
//! path is rebuilt exactly as it was uploaded: storage keeps the waypoints
//! and these options, never the sampled curve.

use serde::{Deserialize, Serialize};

use super::path::{Path, PathError};
use super::spline::catmull_rom;
use super::steering::{HeadingProfile, HeadingTarget};
use crate::geometry::Vec2;

/// Where the robot faces along a path (`docs/method.md` §4.6).
#[derive(Debug, Clone, Default, PartialEq, Serialize, utoipa::ToSchema)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum HeadingSpec {
    /// The heading the run starts with, all the way (the paper's runs).
    #[default]
    Hold,
    /// Face along the direction of travel, turned by `offset_deg`
    /// counter-clockwise (90: the robot's left side leads).
    Tangent {
        /// Offset, degrees counter-clockwise, within ±360. Default 0.
        #[serde(default)]
        #[schema(minimum = -360.0, maximum = 360.0, default = 0.0)]
        offset_deg: f64,
    },
    /// A heading at some waypoints (`null` elsewhere), interpolated along
    /// the arc between them the short way round; the robot turns to the
    /// first before it sets off and keeps the last to the end.
    Waypoints {
        /// One entry per point of the path: degrees counter-clockwise,
        /// 0 = facing world +y, within ±360; or `null`. At least one is a number.
        headings_deg: Vec<Option<f64>>,
    },
}

/// By hand, so that an error names the field (see [`crate::tagged`]).
impl<'de> Deserialize<'de> for HeadingSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Tangent {
            #[serde(default)]
            offset_deg: f64,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Waypoints {
            headings_deg: Vec<Option<f64>>,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Hold {}
        use crate::tagged::{fields, split, unknown};
        let (mode, rest) = split(d, "mode")?;
        Ok(match mode.as_str() {
            "hold" => {
                let Hold {} = fields(rest)?;
                HeadingSpec::Hold
            }
            "tangent" => HeadingSpec::Tangent { offset_deg: fields::<Tangent, _>(rest)?.offset_deg },
            "waypoints" => {
                HeadingSpec::Waypoints { headings_deg: fields::<Waypoints, _>(rest)?.headings_deg }
            }
            other => return Err(unknown("mode", other, &["hold", "tangent", "waypoints"])),
        })
    }
}

/// How a path is built from its points, beside them: what storage keeps
/// (JSON) and the API's `smooth` and `heading` fields.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Shape {
    /// A curve through the points rather than straight segments.
    pub smooth: bool,
    /// Where the robot faces.
    pub heading: HeadingSpec,
}

impl Shape {
    /// The path through `points` (the waypoints, or a preset's vertices).
    pub fn build(&self, points: &[Vec2]) -> Result<Path, PathError> {
        from_waypoints(points, self.smooth, &self.heading)
    }
}

/// Where the heading reference points, every `every_mm` along a path that
/// turns the robot (none for `hold`, whose heading is the run's start):
/// `[x_mm, y_mm, heading_deg]`, the ends included — what the web UI draws.
pub fn heading_marks(path: &Path, every_mm: f64) -> Vec<[f64; 3]> {
    if !path.heading().steers() || every_mm.is_nan() || every_mm <= 0.0 {
        return Vec::new();
    }
    let len = path.length_mm();
    let n = ((len / every_mm).ceil() as usize).clamp(1, 10_000);
    (0..=n)
        .map(|i| {
            let s = len * i as f64 / n as f64;
            let p = path.point_at(s);
            [p.x, p.y, crate::geometry::wrap_deg_180(path.heading_at(s, 0.0).0.to_degrees())]
        })
        .collect()
}

/// Largest heading or offset accepted, degrees.
const MAX_DEG: f64 = 360.0;

fn bad(msg: String) -> PathError {
    PathError::BadPreset(msg)
}

fn check_deg(field: &str, v: f64) -> Result<f64, PathError> {
    if v.is_finite() && v.abs() <= MAX_DEG {
        Ok(v.to_radians())
    } else {
        Err(bad(format!(
            "`{field}` must be a number of degrees within ±{MAX_DEG}, got {}",
            crate::bound::Shown(v)
        )))
    }
}

/// The path through `waypoints`: a polyline, or with `smooth` the
/// centripetal Catmull-Rom curve through them; faced along as `heading` says.
pub fn from_waypoints(waypoints: &[Vec2], smooth: bool, heading: &HeadingSpec) -> Result<Path, PathError> {
    let (points, at) = if smooth {
        if let Some(i) = waypoints.iter().position(|p| !p.is_finite()) {
            return Err(PathError::NotFinite(i));
        }
        catmull_rom(waypoints)
    } else {
        (waypoints.to_vec(), Vec::new())
    };
    // Arc length of each waypoint: the length up to its sample (or up to
    // it, for a polyline) — a duplicate that `Path::new` drops adds nothing.
    let mut cum = vec![0.0];
    for w in points.windows(2) {
        cum.push(cum[cum.len() - 1] + (w[1] - w[0]).norm());
    }
    let s_of = |i: usize| -> f64 {
        let sample = if smooth { at.get(i).copied().unwrap_or(0) } else { i };
        cum.get(sample).copied().unwrap_or(0.0)
    };
    let path = if smooth { Path::new(points)?.as_curve() } else { Path::new(points)? };
    let profile = match heading {
        HeadingSpec::Waypoints { headings_deg } => {
            if headings_deg.len() != waypoints.len() {
                return Err(bad(format!(
                    "`heading.headings_deg` has {} entries for {} points: give one per point (null where none)",
                    headings_deg.len(),
                    waypoints.len()
                )));
            }
            let mut targets = Vec::new();
            for (i, h) in headings_deg.iter().enumerate() {
                if let Some(h) = h {
                    let heading_rad = check_deg(&format!("heading.headings_deg[{i}]"), *h)?;
                    targets.push(HeadingTarget { s_mm: s_of(i), heading_rad });
                }
            }
            if targets.is_empty() {
                return Err(bad("`heading.headings_deg` needs at least one number".into()));
            }
            HeadingProfile::Targets { targets }
        }
        other => simple(other)?,
    };
    Ok(path.with_heading(profile))
}

/// A generated path faced along as `heading` says (no waypoints to give
/// headings at).
pub fn with_heading(path: Path, heading: &HeadingSpec) -> Result<Path, PathError> {
    Ok(path.with_heading(simple(heading)?))
}

fn simple(heading: &HeadingSpec) -> Result<HeadingProfile, PathError> {
    Ok(match heading {
        HeadingSpec::Hold => HeadingProfile::Hold,
        HeadingSpec::Tangent { offset_deg } => {
            HeadingProfile::Tangent { offset_rad: check_deg("heading.offset_deg", *offset_deg)? }
        }
        HeadingSpec::Waypoints { .. } => {
            return Err(bad("heading mode `waypoints` needs `points`; a preset has no waypoints".into()));
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Vec2> {
        vec![Vec2::ZERO, Vec2::new(200.0, 0.0), Vec2::new(200.0, 200.0), Vec2::new(0.0, 200.0), Vec2::ZERO]
    }

    #[test]
    fn waypoint_headings_sit_at_their_waypoints() {
        let h = HeadingSpec::Waypoints {
            headings_deg: vec![Some(0.0), Some(90.0), Some(180.0), Some(270.0), None],
        };
        let p = from_waypoints(&square(), false, &h).unwrap();
        let (at_corner, rate) = p.heading_at(200.0, 0.0);
        assert!((at_corner.to_degrees() - 90.0).abs() < 1e-9 && (rate.to_degrees() - 0.45).abs() < 1e-9);
        let (end, _) = p.heading_at(800.0, 0.0);
        assert!((end.to_degrees() + 90.0).abs() < 1e-9, "270° is −90°: {}", end.to_degrees());
        let smooth = from_waypoints(&square(), true, &h).unwrap();
        let corner = smooth.vertex_s_mm()[200];
        assert!((smooth.heading_at(corner, 0.0).0.to_degrees() - 90.0).abs() < 1e-9);
    }

    #[test]
    fn bad_headings_are_named() {
        let e = from_waypoints(&square(), false, &HeadingSpec::Waypoints { headings_deg: vec![None; 2] });
        assert!(e.unwrap_err().to_string().contains("2 entries for 5 points"));
        let e = from_waypoints(&square(), false, &HeadingSpec::Waypoints { headings_deg: vec![None; 5] });
        assert!(e.unwrap_err().to_string().contains("at least one number"));
        let e = from_waypoints(&square(), false, &HeadingSpec::Tangent { offset_deg: f64::NAN });
        assert!(e.unwrap_err().to_string().contains("heading.offset_deg"));
        let e: Result<HeadingSpec, _> = serde_json::from_str(r#"{"mode":"spin"}"#);
        assert!(e.unwrap_err().to_string().contains("unknown mode `spin`"));
        let t: HeadingSpec = serde_json::from_str(r#"{"mode":"tangent"}"#).unwrap();
        assert_eq!(t, HeadingSpec::Tangent { offset_deg: 0.0 });
    }
}
