//! A smooth curve through waypoints: centripetal Catmull-Rom, sampled into
//! the polyline the controllers follow (`docs/method.md` §4.7).
//!
//! Centripetal parametrisation (knot spacing √chord) is the Catmull-Rom
//! variant that never forms cusps or self-intersections within a segment,
//! however unevenly the waypoints are spaced — the uniform one loops on a
//! clicked route with one short and one long leg. The curve passes through
//! every waypoint; the ends are extended by reflecting the neighbour.

use crate::geometry::Vec2;

/// Target spacing of the samples, mm: as fine as the preset shapes.
pub const SAMPLE_MM: f64 = 1.0;

/// Most samples of a whole curve: a path's own limit, so that a long
/// route is sampled more coarsely rather than refused.
const MAX_SAMPLES: usize = super::path::MAX_POINTS;

/// Samples the curve through `waypoints` (consecutive duplicates dropped
/// first); returns the samples and the index of each kept waypoint among
/// them. Fewer than three distinct waypoints are returned as they are.
pub fn catmull_rom(waypoints: &[Vec2]) -> (Vec<Vec2>, Vec<usize>) {
    let mut w: Vec<Vec2> = Vec::with_capacity(waypoints.len());
    let mut keep = Vec::with_capacity(waypoints.len());
    for &p in waypoints {
        if w.last().is_none_or(|q: &Vec2| (p - *q).norm() > 1e-9) {
            w.push(p);
        }
        keep.push(w.len() - 1);
    }
    if w.len() < 3 {
        let idx = keep;
        return (w, idx);
    }
    let n = w.len();
    let ext = |i: isize| -> Vec2 {
        if i < 0 {
            w[0].scale(2.0) - w[1]
        } else if i as usize >= n {
            w[n - 1].scale(2.0) - w[n - 2]
        } else {
            w[i as usize]
        }
    };
    let spacing = spacing_within(&w.windows(2).map(|s| (s[1] - s[0]).norm()).collect::<Vec<_>>());
    let mut out = vec![w[0]];
    let mut at = vec![0usize];
    for seg in 0..n - 1 {
        let i = seg as isize;
        let (p0, p1, p2, p3) = (ext(i - 1), ext(i), ext(i + 1), ext(i + 2));
        let steps = (((p2 - p1).norm() / spacing).ceil() as usize).max(1);
        for k in 1..=steps {
            out.push(if k == steps { p2 } else { point(p0, p1, p2, p3, k as f64 / steps as f64) });
        }
        at.push(out.len() - 1);
    }
    (out, keep.into_iter().map(|k| at[k]).collect())
}

/// The finest spacing, from [`SAMPLE_MM`] up, at which the segments of
/// these chord lengths make at most [`MAX_SAMPLES`] samples (each segment
/// at least one): any waypoint count a path may have is sampled, more
/// coarsely when it must be.
fn spacing_within(chords: &[f64]) -> f64 {
    let samples = |s: f64| 1 + chords.iter().map(|c| ((c / s).ceil() as usize).max(1)).sum::<usize>();
    if samples(SAMPLE_MM) <= MAX_SAMPLES {
        return SAMPLE_MM;
    }
    // At the longest chord every segment gets one sample: within the limit
    // for as many waypoints as a path may have.
    let (mut lo, mut hi) = (SAMPLE_MM, chords.iter().copied().fold(SAMPLE_MM, f64::max));
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if samples(mid) <= MAX_SAMPLES { hi = mid } else { lo = mid }
    }
    hi
}

/// The point at fraction `u` of the segment p1 → p2 (Barry–Goldman pyramid).
fn point(p0: Vec2, p1: Vec2, p2: Vec2, p3: Vec2, u: f64) -> Vec2 {
    let knot = |a: Vec2, b: Vec2| (b - a).norm().sqrt().max(1e-9);
    let t0 = 0.0;
    let t1 = t0 + knot(p0, p1);
    let t2 = t1 + knot(p1, p2);
    let t3 = t2 + knot(p2, p3);
    let t = t1 + u * (t2 - t1);
    let lerp =
        |a: Vec2, b: Vec2, ta: f64, tb: f64| a.scale((tb - t) / (tb - ta)) + b.scale((t - ta) / (tb - ta));
    let a1 = lerp(p0, p1, t0, t1);
    let a2 = lerp(p1, p2, t1, t2);
    let a3 = lerp(p2, p3, t2, t3);
    let b1 = lerp(a1, a2, t0, t2);
    let b2 = lerp(a2, a3, t1, t3);
    lerp(b1, b2, t1, t2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_through_every_waypoint_and_stays_fine() {
        let wp = [Vec2::ZERO, Vec2::new(100.0, 0.0), Vec2::new(100.0, 100.0), Vec2::new(0.0, 300.0)];
        let (pts, idx) = catmull_rom(&wp);
        assert_eq!(idx.len(), 4);
        for (w, i) in wp.iter().zip(&idx) {
            assert!((pts[*i] - *w).norm() < 1e-9, "{w:?} at {i}");
        }
        let longest = pts.windows(2).map(|s| (s[1] - s[0]).norm()).fold(0.0, f64::max);
        assert!(longest < 2.0 * SAMPLE_MM, "{longest}");
    }

    #[test]
    fn a_corner_is_rounded_off() {
        let (pts, idx) = catmull_rom(&[Vec2::ZERO, Vec2::new(100.0, 0.0), Vec2::new(100.0, 100.0)]);
        // Largest turn between successive samples: a few degrees, not 90°.
        let turn = pts
            .windows(3)
            .map(|w| (w[1] - w[0]).angle() - (w[2] - w[1]).angle())
            .map(|a| crate::geometry::wrap_rad_pi(a).abs().to_degrees())
            .fold(0.0, f64::max);
        assert!(turn < 5.0, "{turn}°");
        assert_eq!(idx, vec![0, 100, 200]);
    }

    #[test]
    fn a_long_route_is_sampled_within_a_paths_limit() {
        let wp: Vec<Vec2> =
            (0..1000).map(|i| Vec2::new(i as f64 * 1000.0, (i % 2) as f64 * 1000.0)).collect();
        let (pts, idx) = catmull_rom(&wp);
        assert!(pts.len() <= super::super::path::MAX_POINTS, "{}", pts.len());
        assert_eq!(idx.len(), 1000);
        // As many waypoints as a path may have, unevenly spaced: sampled
        // within the limit, every waypoint kept.
        let many: Vec<Vec2> = (0..super::super::path::MAX_POINTS)
            .map(|i| Vec2::new(i as f64 * if i % 3 == 0 { 5.0 } else { 0.5 }, (i % 7) as f64))
            .collect();
        let (pts, idx) = catmull_rom(&many);
        assert!(pts.len() <= MAX_SAMPLES, "{} samples", pts.len());
        assert_eq!(idx.len(), many.len());
        let (pts, _) = catmull_rom(&many[..75_000]);
        assert!(pts.len() <= MAX_SAMPLES, "{} samples", pts.len());
    }

    #[test]
    fn duplicates_and_short_lists() {
        let (pts, idx) = catmull_rom(&[Vec2::ZERO, Vec2::ZERO, Vec2::new(1.0, 0.0)]);
        assert_eq!((pts.len(), idx), (2, vec![0, 0, 1]));
    }
}
