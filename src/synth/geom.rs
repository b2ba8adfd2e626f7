//! Small vector and plane geometry shared by the stages: 3-vectors for shading, the overlap
//! test for box footprints and label rectangles, and the pixels under a rectangle.

use crate::geometry::RotatedRect;

/// `v` scaled to unit length (a zero vector stays finite).
pub(super) fn norm3(v: [f64; 3]) -> [f64; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-12);
    [v[0] / l, v[1] / l, v[2] / l]
}

/// The dot product of two 3-vectors.
pub(super) fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Separating-axis test for two convex quadrilaterals (touching does not count).
pub(super) fn quads_overlap(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
    for poly in [a, b] {
        for i in 0..4 {
            let p = poly[i];
            let q = poly[(i + 1) % 4];
            let axis = [-(q[1] - p[1]), q[0] - p[0]];
            let proj = |pts: &[[f64; 2]; 4]| {
                pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    let d = v[0] * axis[0] + v[1] * axis[1];
                    (lo.min(d), hi.max(d))
                })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            let tol = 1e-9 * (axis[0].abs() + axis[1].abs());
            if a1 <= b0 + tol || b1 <= a0 + tol {
                return false;
            }
        }
    }
    true
}

/// Integer pixels within `margin` of a rectangle (their centres).
pub(super) fn rect_pixels(rect: &RotatedRect, margin: f64, w: u32, h: u32) -> Vec<(u32, u32)> {
    let c = rect.center();
    let ang = rect.angle();
    let (hw, hh) = (rect.width() / 2.0 + margin, rect.height() / 2.0 + margin);
    let (x0, y0, x1, y1) = rect.bounds();
    let xa = (x0 - margin).floor().max(0.0) as u32;
    let ya = (y0 - margin).floor().max(0.0) as u32;
    let xb = ((x1 + margin).ceil().max(0.0) as u32).min(w - 1);
    let yb = ((y1 + margin).ceil().max(0.0) as u32).min(h - 1);
    let (co, si) = (ang.cos(), ang.sin());
    let mut out = Vec::new();
    for y in ya..=yb {
        for x in xa..=xb {
            let (dx, dy) = (x as f64 - c[0], y as f64 - c[1]);
            let (lx, ly) = (dx * co + dy * si, -dx * si + dy * co);
            if lx.abs() <= hw && ly.abs() <= hh {
                out.push((x, y));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quads_overlap_sat() {
        let a = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]];
        let b = [[1.0, 0.5], [3.0, 0.5], [3.0, 2.0], [1.0, 2.0]];
        let c = [[2.0, 0.0], [3.0, 0.0], [3.0, 1.0], [2.0, 1.0]];
        assert!(quads_overlap(&a, &b));
        assert!(!quads_overlap(&a, &c));
    }
}
