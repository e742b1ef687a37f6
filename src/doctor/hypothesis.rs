//! The hypotheses the bring-up weighs: how the wheels may really be wired
//! (a signed permutation) and how a mouse may really be mounted (one of
//! eight axis-aligned corrections).

use crate::geometry::Vec2;

/// A 2×2 matrix, rows first.
pub(crate) type Mat = [[f64; 2]; 2];

/// The eight axis-aligned corrections: four turns, four mirrors.
pub(crate) const D4: [Mat; 8] = [
    [[1.0, 0.0], [0.0, 1.0]],
    [[0.0, -1.0], [1.0, 0.0]],
    [[-1.0, 0.0], [0.0, -1.0]],
    [[0.0, 1.0], [-1.0, 0.0]],
    [[-1.0, 0.0], [0.0, 1.0]],
    [[1.0, 0.0], [0.0, -1.0]],
    [[0.0, 1.0], [1.0, 0.0]],
    [[0.0, -1.0], [-1.0, 0.0]],
];

pub(crate) fn mul(a: &Mat, v: Vec2) -> Vec2 {
    Vec2::new(a[0][0] * v.x + a[0][1] * v.y, a[1][0] * v.x + a[1][1] * v.y)
}

pub(crate) fn transpose(a: &Mat) -> Mat {
    [[a[0][0], a[1][0]], [a[0][1], a[1][1]]]
}

/// A wheel hypothesis: described wheel `j` is really wheel `perm[j]`,
/// turning `sign[j]` times the commanded way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Wiring {
    pub(crate) perm: [usize; 4],
    pub(crate) sign: [f64; 4],
}

impl Wiring {
    pub(crate) fn changes(&self) -> usize {
        (0..4).filter(|&j| self.perm[j] != j || self.sign[j] < 0.0).count()
    }

    pub(crate) fn all() -> Vec<Wiring> {
        let mut perms = Vec::with_capacity(24);
        for a in 0..4 {
            for b in 0..4 {
                for c in 0..4 {
                    let d = 6 - a - b - c;
                    if a != b && a != c && b != c && d < 4 && d != a && d != b && d != c {
                        perms.push([a, b, c, d]);
                    }
                }
            }
        }
        let mut out = Vec::with_capacity(384);
        for perm in perms {
            for bits in 0..16u32 {
                let sign = std::array::from_fn(|j| if bits >> j & 1 == 1 { -1.0 } else { 1.0 });
                out.push(Wiring { perm, sign });
            }
        }
        out
    }
}
