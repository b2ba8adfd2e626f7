//! Planar grasp poses, rotated rectangles and angles modulo π (SPEC §2, §4).

use std::f64::consts::PI;

/// Normalises an angle into `[0, π)`: a parallel-jaw grasp at θ equals one at θ+π (SPEC §2).
pub fn normalize_angle(theta: f64) -> f64 {
    let a = theta.rem_euclid(PI);
    // rem_euclid can return exactly π for tiny negative inputs through rounding.
    if a >= PI { 0.0 } else { a }
}

/// The smallest absolute difference between two angles modulo π, in `[0, π/2]`.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = normalize_angle(a - b);
    d.min(PI - d)
}

/// The circular mean of angles modulo π, in `[0, π)`, by the doubled-angle method (SPEC §2).
///
/// Returns `None` for an empty input or when the doubled vectors cancel out
/// (e.g. 0 and π/2), where no mean direction exists.
pub fn circular_mean(angles: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (mut s, mut c, mut n) = (0.0, 0.0, 0usize);
    for a in angles {
        s += (2.0 * a).sin();
        c += (2.0 * a).cos();
        n += 1;
    }
    if n == 0 || (s * s + c * c).sqrt() < 1e-9 * n as f64 {
        return None;
    }
    Some(normalize_angle(s.atan2(c) / 2.0))
}

/// A planar grasp: the gripper centre in pixels and the closing-axis angle (SPEC §2).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GraspPose {
    /// Centre x in pixels (right).
    pub x: f64,
    /// Centre y in pixels (down).
    pub y: f64,
    /// Closing-axis direction in radians, `u = (cos θ, sin θ)`; θ grows clockwise on screen.
    pub theta: f64,
}

impl GraspPose {
    /// A pose with its angle normalised into `[0, π)`.
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta: normalize_angle(theta) }
    }
}

/// A rotated rectangle given by its four corners in order (SPEC §4).
///
/// Corner order is kept: in the Cornell format the first edge (v0→v1) is a gripper plate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotatedRect {
    /// The corners `v0..v3` in order around the rectangle.
    pub points: [[f64; 2]; 4],
}

/// Why four points do not make a rectangle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RectError {
    /// A coordinate is NaN or infinite.
    #[error("corner {0} is not a finite point")]
    NotFinite(usize),
    /// An edge is (nearly) zero length.
    #[error("edge {0} has zero length")]
    Degenerate(usize),
    /// The shape is not a rectangle within the tolerance.
    #[error("the corners do not form a rectangle ({0})")]
    NotRectangle(String),
}

impl RotatedRect {
    /// Builds a rectangle from a centre, width (v0→v1 edge), height (v1→v2 edge) and the
    /// angle of the v0→v1 edge in radians.
    pub fn from_center(cx: f64, cy: f64, width: f64, height: f64, angle: f64) -> Self {
        let (c, s) = (angle.cos(), angle.sin());
        let (hw, hh) = (width / 2.0, height / 2.0);
        // Own frame: x along the width edge, y along the height edge (screen y down).
        let local = [[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]];
        let points = local.map(|[lx, ly]| [cx + lx * c - ly * s, cy + lx * s + ly * c]);
        Self { points }
    }

    /// Checks that the points are finite and form a rectangle: opposite edges equal and
    /// adjacent edges perpendicular, both within `tol` (relative to the longest edge).
    pub fn validated(points: [[f64; 2]; 4], tol: f64) -> Result<Self, RectError> {
        for (i, p) in points.iter().enumerate() {
            if !p[0].is_finite() || !p[1].is_finite() {
                return Err(RectError::NotFinite(i));
            }
        }
        let r = Self { points };
        let e: Vec<(f64, f64)> = (0..4).map(|i| r.edge(i)).collect();
        let len: Vec<f64> = e.iter().map(|(x, y)| x.hypot(*y)).collect();
        let scale = len.iter().cloned().fold(0.0, f64::max);
        for (i, l) in len.iter().enumerate() {
            if *l < 1e-6 || *l < 1e-3 * scale {
                return Err(RectError::Degenerate(i));
            }
        }
        if (len[0] - len[2]).abs() > tol * scale || (len[1] - len[3]).abs() > tol * scale {
            return Err(RectError::NotRectangle(format!(
                "opposite edges differ: {:.2}/{:.2} and {:.2}/{:.2} px",
                len[0], len[2], len[1], len[3]
            )));
        }
        for i in 0..4 {
            let j = (i + 1) % 4;
            let cos = (e[i].0 * e[j].0 + e[i].1 * e[j].1) / (len[i] * len[j]);
            if cos.abs() > tol {
                return Err(RectError::NotRectangle(format!(
                    "corner {j} is not a right angle ({:.1}°)",
                    cos.clamp(-1.0, 1.0).acos().to_degrees()
                )));
            }
        }
        Ok(r)
    }

    /// Edge `i` as the vector from corner `i` to corner `i+1`.
    fn edge(&self, i: usize) -> (f64, f64) {
        let a = self.points[i];
        let b = self.points[(i + 1) % 4];
        (b[0] - a[0], b[1] - a[1])
    }

    /// The centre (mean of the corners).
    pub fn center(&self) -> [f64; 2] {
        let sx: f64 = self.points.iter().map(|p| p[0]).sum();
        let sy: f64 = self.points.iter().map(|p| p[1]).sum();
        [sx / 4.0, sy / 4.0]
    }

    /// Length of the v0→v1 edge (the gripper plate edge in the Cornell format).
    pub fn width(&self) -> f64 {
        let (x, y) = self.edge(0);
        x.hypot(y)
    }

    /// Length of the v1→v2 edge.
    pub fn height(&self) -> f64 {
        let (x, y) = self.edge(1);
        x.hypot(y)
    }

    /// Direction of the v0→v1 edge in radians, in `(−π, π]`.
    pub fn angle(&self) -> f64 {
        let (x, y) = self.edge(0);
        y.atan2(x)
    }

    /// The ground-truth grasp orientation: perpendicular to the longest edge, in `[0, π)` (SPEC §4).
    pub fn grasp_orientation(&self) -> f64 {
        let (ex, ey) = if self.width() >= self.height() { self.edge(0) } else { self.edge(1) };
        normalize_angle(ey.atan2(ex) + PI / 2.0)
    }

    /// Whether the point lies inside the rectangle (or on its boundary).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let mut sign = 0.0f64;
        for i in 0..4 {
            let a = self.points[i];
            let (ex, ey) = self.edge(i);
            let cross = ex * (y - a[1]) - ey * (x - a[0]);
            if cross.abs() < 1e-12 {
                continue;
            }
            if sign == 0.0 {
                sign = cross.signum();
            } else if cross.signum() != sign {
                return false;
            }
        }
        true
    }

    /// The axis-aligned bounding box `(min_x, min_y, max_x, max_y)`.
    pub fn bounds(&self) -> (f64, f64, f64, f64) {
        let mut b = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in &self.points {
            b.0 = b.0.min(p[0]);
            b.1 = b.1.min(p[1]);
            b.2 = b.2.max(p[0]);
            b.3 = b.3.max(p[1]);
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_wrap_modulo_pi() {
        assert!((normalize_angle(-0.1) - (PI - 0.1)).abs() < 1e-12);
        assert!((normalize_angle(PI + 0.2) - 0.2).abs() < 1e-12);
        assert!((angle_diff(0.05, PI - 0.05) - 0.1).abs() < 1e-12);
        assert!((angle_diff(0.0, PI / 2.0) - PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn circular_mean_handles_the_wrap() {
        // The plain average of 0.1 and π−0.1 would be π/2, the wrong answer.
        let m = circular_mean([0.1, PI - 0.1]).unwrap();
        assert!(angle_diff(m, 0.0) < 1e-9, "{m}");
        let m = circular_mean([0.4, 0.6]).unwrap();
        assert!((m - 0.5).abs() < 1e-9);
        assert!(circular_mean([0.0, PI / 2.0]).is_none());
        assert!(circular_mean([]).is_none());
    }

    #[test]
    fn rect_round_trip_and_orientation() {
        let r = RotatedRect::from_center(50.0, 40.0, 30.0, 10.0, 0.3);
        assert!((r.width() - 30.0).abs() < 1e-9);
        assert!((r.height() - 10.0).abs() < 1e-9);
        assert!((r.angle() - 0.3).abs() < 1e-9);
        let c = r.center();
        assert!((c[0] - 50.0).abs() < 1e-9 && (c[1] - 40.0).abs() < 1e-9);
        assert!(angle_diff(r.grasp_orientation(), 0.3 + PI / 2.0) < 1e-9);
        assert!(r.contains(50.0, 40.0));
        assert!(!r.contains(80.0, 40.0));
        assert!(RotatedRect::validated(r.points, 0.02).is_ok());
        let mut bad = r.points;
        bad[2][0] += 5.0;
        assert!(matches!(RotatedRect::validated(bad, 0.02), Err(RectError::NotRectangle(_))));
        bad[1][0] = f64::NAN;
        assert_eq!(RotatedRect::validated(bad, 0.02), Err(RectError::NotFinite(1)));
    }
}
