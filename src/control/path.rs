//! Reference paths: polylines in world millimetres, and the generators for
//! the paper's experiments (`docs/method.md` §5).

use serde::{Deserialize, Serialize};

use super::steering::{HeadingProfile, TANGENT_WINDOW_MM};
use crate::bound::Shown;
use crate::geometry::Vec2;

/// Most points a path may have.
pub const MAX_POINTS: usize = 100_000;

/// Why a path was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// No points at all.
    #[error("a path needs at least one point")]
    Empty,
    /// More than [`MAX_POINTS`].
    #[error("a path may have at most {MAX_POINTS} points, this one has {0}")]
    TooLong(usize),
    /// A coordinate is NaN or infinite.
    #[error("point {0} has a coordinate that is not a finite number")]
    NotFinite(usize),
    /// A preset parameter is out of range.
    #[error("{0}")]
    BadPreset(String),
}

/// A polyline with its cumulative arc length. A path of one point (all
/// the given points coincide) is a target to drive to: its length is zero
/// and its end is its start.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    points: Vec<Vec2>,
    cum_mm: Vec<f64>,
    /// Bounding boxes of runs of [`CHUNK`] segments, for nearest-point search.
    chunks: Vec<(Vec2, Vec2)>,
    /// Where the robot faces along it.
    heading: HeadingProfile,
    /// Sampled from a smooth curve through waypoints (the API's `smooth`).
    curve: bool,
}

/// Segments per bounding box: the nearest-point search skips whole chunks
/// that cannot beat the best distance so far, which makes a query on the
/// 720-vertex shapes about twenty times cheaper than a plain scan.
const CHUNK: usize = 16;

/// The point of a path nearest to a query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Distance to the path, mm.
    pub distance_mm: f64,
    /// Arc length of the nearest point, mm.
    pub s_mm: f64,
    /// The nearest point.
    pub point: Vec2,
}

impl Path {
    /// A path through `points`; consecutive duplicates are dropped.
    pub fn new(points: Vec<Vec2>) -> Result<Path, PathError> {
        if points.len() > MAX_POINTS {
            return Err(PathError::TooLong(points.len()));
        }
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(PathError::NotFinite(i));
        }
        let mut pts: Vec<Vec2> = Vec::with_capacity(points.len());
        for p in points {
            if pts.last().is_none_or(|q| (p - *q).norm() > 1e-9) {
                pts.push(p);
            }
        }
        if pts.is_empty() {
            return Err(PathError::Empty);
        }
        let mut cum = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        cum.push(0.0);
        for w in pts.windows(2) {
            s += (w[1] - w[0]).norm();
            cum.push(s);
        }
        let chunks = pts
            .windows(2)
            .collect::<Vec<_>>()
            .chunks(CHUNK)
            .map(|segs| {
                let mut lo = segs[0][0];
                let mut hi = segs[0][0];
                for p in segs.iter().flat_map(|s| s.iter()) {
                    lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
                    hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
                }
                (lo, hi)
            })
            .collect();
        Ok(Path { points: pts, cum_mm: cum, chunks, heading: HeadingProfile::Hold, curve: false })
    }

    /// The same path, faced along as `heading` says.
    pub fn with_heading(mut self, heading: HeadingProfile) -> Self {
        self.heading = heading;
        self
    }

    /// The same path, marked as sampled from a smooth curve.
    pub fn as_curve(mut self) -> Self {
        self.curve = true;
        self
    }

    /// Whether it was sampled from a smooth curve through waypoints (its
    /// speed should follow the curvature: `ReferenceKind::Auto`).
    pub fn is_curve(&self) -> bool {
        self.curve
    }

    /// Where the robot faces along the path.
    pub fn heading(&self) -> &HeadingProfile {
        &self.heading
    }

    /// The heading reference at arc length `s_mm` and its change per mm,
    /// rad/mm, for a run that started facing `start_rad`.
    pub fn heading_at(&self, s_mm: f64, start_rad: f64) -> (f64, f64) {
        self.heading.at(s_mm, |s| self.direction_at(s), start_rad)
    }

    /// Arc length of each vertex, mm.
    pub fn vertex_s_mm(&self) -> &[f64] {
        &self.cum_mm
    }

    /// Direction of travel at `s_mm`, smoothed over ±[`TANGENT_WINDOW_MM`]
    /// (a polyline's own tangent steps at every vertex).
    pub fn direction_at(&self, s_mm: f64) -> Vec2 {
        let w = TANGENT_WINDOW_MM;
        let d = self.point_at(s_mm + w) - self.point_at(s_mm - w);
        if d.norm() > 1e-9 { d.scale(1.0 / d.norm()) } else { self.tangent_at(s_mm) }
    }

    /// The vertices.
    pub fn points(&self) -> &[Vec2] {
        &self.points
    }

    /// Total length, mm.
    pub fn length_mm(&self) -> f64 {
        *self.cum_mm.last().unwrap_or(&0.0)
    }

    /// First point.
    pub fn start(&self) -> Vec2 {
        self.points[0]
    }

    /// Last point.
    pub fn end(&self) -> Vec2 {
        *self.points.last().unwrap_or(&self.points[0])
    }

    /// Whether the path is a single point.
    pub fn is_point(&self) -> bool {
        self.points.len() == 1
    }

    fn segment_at(&self, s_mm: f64) -> usize {
        let i = self.cum_mm.partition_point(|&c| c <= s_mm);
        i.saturating_sub(1).min(self.points.len().saturating_sub(2))
    }

    /// The point at arc length `s_mm` (clamped to the path).
    pub fn point_at(&self, s_mm: f64) -> Vec2 {
        if self.is_point() {
            return self.points[0];
        }
        let s = s_mm.clamp(0.0, self.length_mm());
        let i = self.segment_at(s);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let len = self.cum_mm[i + 1] - self.cum_mm[i];
        a + (b - a).scale((s - self.cum_mm[i]) / len)
    }

    /// Unit tangent at arc length `s_mm` (world +y for a point).
    pub fn tangent_at(&self, s_mm: f64) -> Vec2 {
        if self.is_point() {
            return Vec2::new(0.0, 1.0);
        }
        let i = self.segment_at(s_mm.clamp(0.0, self.length_mm()));
        let d = self.points[i + 1] - self.points[i];
        d.scale(1.0 / d.norm())
    }

    /// Nearest point over segments `first..last` (indices of segment starts),
    /// improving on `best`.
    fn nearest_in(&self, p: Vec2, first: usize, last: usize, best: &mut (f64, usize, f64)) {
        for i in first..last {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let ab = b - a;
            let len2 = ab.dot(ab);
            let t = ((p - a).dot(ab) / len2).clamp(0.0, 1.0);
            let d = p - (a + ab.scale(t));
            let d2 = d.dot(d);
            if d2 < best.0 {
                *best = (d2, i, t);
            }
        }
    }

    fn finish(&self, best: (f64, usize, f64)) -> Nearest {
        if self.is_point() {
            return Nearest { distance_mm: best.0.sqrt(), s_mm: 0.0, point: self.points[0] };
        }
        let (d2, i, t) = best;
        let (a, b) = (self.points[i], self.points[i + 1]);
        Nearest {
            distance_mm: d2.sqrt(),
            s_mm: self.cum_mm[i] + t * (self.cum_mm[i + 1] - self.cum_mm[i]),
            point: a + (b - a).scale(t),
        }
    }

    /// Nearest point of the whole path: the cross-track error of a tracker at `p`.
    pub fn nearest(&self, p: Vec2) -> Nearest {
        if self.is_point() {
            let d = p - self.points[0];
            return self.finish((d.dot(d), 0, 0.0));
        }
        let n_seg = self.points.len() - 1;
        let box_d2 = |&(lo, hi): &(Vec2, Vec2)| {
            let dx = (lo.x - p.x).max(0.0).max(p.x - hi.x);
            let dy = (lo.y - p.y).max(0.0).max(p.y - hi.y);
            dx * dx + dy * dy
        };
        // Start from the most promising chunk, then visit only chunks that can beat it.
        let (start, _) = self
            .chunks
            .iter()
            .map(box_d2)
            .enumerate()
            .fold((0, f64::INFINITY), |acc, (i, d)| if d < acc.1 { (i, d) } else { acc });
        let mut best = (f64::INFINITY, 0, 0.0);
        let range = |c: usize| (c * CHUNK, ((c + 1) * CHUNK).min(n_seg));
        let (a, b) = range(start);
        self.nearest_in(p, a, b, &mut best);
        for (c, bx) in self.chunks.iter().enumerate() {
            if c != start && box_d2(bx) < best.0 {
                let (a, b) = range(c);
                self.nearest_in(p, a, b, &mut best);
            }
        }
        self.finish(best)
    }

    /// Nearest point within `window_mm` of arc length around `s_hint_mm`:
    /// for following progress along a path that crosses itself (the 8, the ∞)
    /// without jumping to the other branch at the crossing.
    pub fn nearest_around(&self, p: Vec2, s_hint_mm: f64, window_mm: f64) -> Nearest {
        if self.is_point() {
            return self.nearest(p);
        }
        let first = self.segment_at((s_hint_mm - window_mm).max(0.0));
        let last = (self.segment_at(s_hint_mm + window_mm) + 1).min(self.points.len() - 1);
        let mut best = (f64::INFINITY, first, 0.0);
        self.nearest_in(p, first, last.max(first + 1), &mut best);
        self.finish(best)
    }
}

/// A generated path (the API's `preset`), every shape starting at the origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Preset {
    /// A straight line from the origin. `alpha0_deg` is measured as the paper's
    /// α: the start as seen from the end, so the line runs toward α0 + 180°
    /// (α0 = 0° drives in −x, 90° in −y, 270° in +y).
    Line {
        /// The paper's α0, degrees, within ±360.
        #[schema(minimum = -360.0, maximum = 360.0)]
        alpha0_deg: f64,
        /// Length, mm (default 300).
        #[serde(default = "default_line_length")]
        #[schema(exclusive_minimum = 0.0, maximum = 100000.0, default = 300.0)]
        length_mm: f64,
    },
    /// An "8": a vertical lemniscate of Gerono, `size_mm` tall and half as
    /// wide, crossing itself at the origin.
    Eight {
        /// Height, mm (default 200).
        #[serde(default = "default_size")]
        #[schema(exclusive_minimum = 0.0, maximum = 100000.0, default = 200.0)]
        size_mm: f64,
    },
    /// An "∞": a horizontal lemniscate of Gerono, `size_mm` wide and half as tall.
    Infinity {
        /// Width, mm (default 200).
        #[serde(default = "default_size")]
        #[schema(exclusive_minimum = 0.0, maximum = 100000.0, default = 200.0)]
        size_mm: f64,
    },
    /// A circle through the origin, clockwise, centred at (radius, 0).
    Circle {
        /// Radius, mm (default 100).
        #[serde(default = "default_radius")]
        #[schema(exclusive_minimum = 0.0, maximum = 100000.0, default = 100.0)]
        radius_mm: f64,
    },
}

/// By hand, so that an error names the field (see [`crate::tagged`]).
impl<'de> Deserialize<'de> for Preset {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Line {
            alpha0_deg: f64,
            #[serde(default = "default_line_length")]
            length_mm: f64,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Shape {
            #[serde(default = "default_size")]
            size_mm: f64,
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Circle {
            #[serde(default = "default_radius")]
            radius_mm: f64,
        }
        use crate::tagged::{fields, split, unknown};
        let (kind, rest) = split(d, "kind")?;
        Ok(match kind.as_str() {
            "line" => {
                let Line { alpha0_deg, length_mm } = fields(rest)?;
                Preset::Line { alpha0_deg, length_mm }
            }
            "eight" => Preset::Eight { size_mm: fields::<Shape, _>(rest)?.size_mm },
            "infinity" => Preset::Infinity { size_mm: fields::<Shape, _>(rest)?.size_mm },
            "circle" => Preset::Circle { radius_mm: fields::<Circle, _>(rest)?.radius_mm },
            other => return Err(unknown("kind", other, &["line", "eight", "infinity", "circle"])),
        })
    }
}

fn default_line_length() -> f64 {
    300.0
}
fn default_size() -> f64 {
    200.0
}
fn default_radius() -> f64 {
    100.0
}

/// Vertices per closed curve: about 1 mm apart on the default shapes.
const CURVE_POINTS: usize = 720;

impl Preset {
    /// Builds the polyline.
    pub fn build(&self) -> Result<Path, PathError> {
        let check = |name: &str, v: f64, max: f64| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(v)
            } else {
                Err(PathError::BadPreset(format!("{name} must be a number in (0, {max}], got {}", Shown(v))))
            }
        };
        let curve = |f: &dyn Fn(f64) -> Vec2| {
            (0..=CURVE_POINTS).map(|i| f(std::f64::consts::TAU * i as f64 / CURVE_POINTS as f64)).collect()
        };
        let pts: Vec<Vec2> = match *self {
            Preset::Line { alpha0_deg, length_mm } => {
                let l = check("length_mm", length_mm, 100_000.0)?;
                if !(alpha0_deg.is_finite() && alpha0_deg.abs() <= 360.0) {
                    return Err(PathError::BadPreset(format!(
                        "alpha0_deg must be a number of degrees within ±360, got {}",
                        Shown(alpha0_deg)
                    )));
                }
                let dir = Vec2::from_angle((alpha0_deg + 180.0).to_radians());
                vec![Vec2::ZERO, dir.scale(l)]
            }
            Preset::Eight { size_mm } => {
                let h = check("size_mm", size_mm, 100_000.0)? / 2.0;
                curve(&|t| Vec2::new(0.5 * h * (2.0 * t).sin(), h * t.sin()))
            }
            Preset::Infinity { size_mm } => {
                let w = check("size_mm", size_mm, 100_000.0)? / 2.0;
                curve(&|t| Vec2::new(w * t.sin(), 0.5 * w * (2.0 * t).sin()))
            }
            Preset::Circle { radius_mm } => {
                let r = check("radius_mm", radius_mm, 100_000.0)?;
                curve(&|t| Vec2::new(r - r * t.cos(), r * t.sin()))
            }
        };
        Path::new(pts)
    }
}

/// The paper's straight-path angles: 0°, 5.625°, …, 84.375° and 180°, …, 264.375°.
pub fn paper_line_angles() -> Vec<f64> {
    (0..16).map(|i| i as f64 * 5.625).chain((0..16).map(|i| 180.0 + i as f64 * 5.625)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_direction_follows_the_papers_alpha() {
        let p = Preset::Line { alpha0_deg: 0.0, length_mm: 300.0 }.build().unwrap();
        assert!((p.end() - Vec2::new(-300.0, 0.0)).norm() < 1e-9);
        let p = Preset::Line { alpha0_deg: 270.0, length_mm: 300.0 }.build().unwrap();
        assert!((p.end() - Vec2::new(0.0, 300.0)).norm() < 1e-9);
        assert_eq!(paper_line_angles().len(), 32);
    }

    #[test]
    fn shapes_start_at_the_origin_and_span_their_size() {
        for preset in [Preset::Eight { size_mm: 200.0 }, Preset::Infinity { size_mm: 200.0 }] {
            let p = preset.build().unwrap();
            assert!(p.start().norm() < 1e-9 && p.end().norm() < 1e-9);
            let span_x = p.points().iter().map(|q| q.x).fold(f64::MIN, f64::max)
                - p.points().iter().map(|q| q.x).fold(f64::MAX, f64::min);
            let span_y = p.points().iter().map(|q| q.y).fold(f64::MIN, f64::max)
                - p.points().iter().map(|q| q.y).fold(f64::MAX, f64::min);
            assert!((span_x.max(span_y) - 200.0).abs() < 0.1, "{preset:?}: {span_x} × {span_y}");
        }
        let c = Preset::Circle { radius_mm: 50.0 }.build().unwrap();
        assert!((c.length_mm() - std::f64::consts::TAU * 50.0).abs() < 0.1);
    }

    #[test]
    fn nearest_and_arc_length() {
        let p = Path::new(vec![Vec2::ZERO, Vec2::new(10.0, 0.0), Vec2::new(10.0, 10.0)]).unwrap();
        assert_eq!(p.length_mm(), 20.0);
        assert_eq!(p.point_at(15.0), Vec2::new(10.0, 5.0));
        let n = p.nearest(Vec2::new(13.0, 4.0));
        assert!((n.distance_mm - 3.0).abs() < 1e-12 && (n.s_mm - 14.0).abs() < 1e-12);
        assert_eq!(p.tangent_at(12.0), Vec2::new(0.0, 1.0));
    }

    #[test]
    fn chunked_search_agrees_with_a_plain_scan() {
        let p = Preset::Eight { size_mm: 200.0 }.build().unwrap();
        let mut rng = 0x1234_5678u64;
        for _ in 0..2000 {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let q = Vec2::new(
                (rng >> 40) as f64 / 65536.0 * 300.0 - 150.0,
                (rng >> 16 & 0xFFFFFF) as f64 / 16777216.0 * 300.0 - 150.0,
            );
            let fast = p.nearest(q);
            let plain = p
                .points()
                .windows(2)
                .map(|w| {
                    let ab = w[1] - w[0];
                    let t = ((q - w[0]).dot(ab) / ab.dot(ab)).clamp(0.0, 1.0);
                    (q - (w[0] + ab.scale(t))).norm()
                })
                .fold(f64::INFINITY, f64::min);
            assert!((fast.distance_mm - plain).abs() < 1e-9, "at {q:?}: {} vs {plain}", fast.distance_mm);
        }
    }

    #[test]
    fn a_path_of_one_point_is_a_target() {
        let p = Path::new(vec![Vec2::new(5.0, 5.0), Vec2::new(5.0, 5.0)]).unwrap();
        assert!(p.is_point());
        assert_eq!((p.length_mm(), p.start(), p.end()), (0.0, Vec2::new(5.0, 5.0), Vec2::new(5.0, 5.0)));
        let n = p.nearest(Vec2::new(8.0, 9.0));
        assert_eq!((n.distance_mm, n.s_mm, n.point), (5.0, 0.0, Vec2::new(5.0, 5.0)));
        assert_eq!(p.nearest_around(Vec2::new(8.0, 9.0), 3.0, 40.0), n);
        assert_eq!(p.point_at(10.0), Vec2::new(5.0, 5.0));
        assert!(p.tangent_at(0.0).is_finite());
    }

    #[test]
    fn bad_input_is_refused_with_a_reason() {
        assert_eq!(Path::new(vec![]), Err(PathError::Empty));
        assert_eq!(Path::new(vec![Vec2::ZERO, Vec2::new(f64::NAN, 0.0)]), Err(PathError::NotFinite(1)));
        assert!(matches!(Preset::Circle { radius_mm: -1.0 }.build(), Err(PathError::BadPreset(_))));
        let preset: Preset = serde_json::from_str(r#"{"kind":"line","alpha0_deg":45}"#).unwrap();
        assert_eq!(preset, Preset::Line { alpha0_deg: 45.0, length_mm: 300.0 });
    }
}
