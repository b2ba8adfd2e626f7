//! Grasp poses for training patches (SPEC §5, thesis 3.4.3): a 3-pixel grid over the points
//! inside a label, angles on a π/18 grid, classed by the ±π/12 rule.

use std::f64::consts::PI;

use crate::geometry::{GraspPose, RotatedRect, angle_diff};
use crate::patch::INPUT_SIZE;

/// Grid step of pose positions, in patch pixels.
pub const GRID_STEP: f64 = 3.0;
/// Angle grid step.
pub const ANGLE_STEP: f64 = PI / 18.0;
/// A pose of a positive label is positive iff its angle is within this of the label's
/// ground-truth orientation (mod π).
pub const TOLERANCE: f64 = PI / 12.0;

/// Whether a pose at angle `theta` inside a label of this class and orientation is positive.
pub fn pose_class(positive: bool, orientation: f64, theta: f64) -> bool {
    // A hair of slack so that angles exactly at the tolerance count, whatever the rounding.
    positive && angle_diff(theta, orientation) <= TOLERANCE + 1e-12
}

/// Every pose of a label given in patch coordinates: grid points inside the label and the
/// patch, times the 18 angles, each with its class.
pub fn label_poses(rect: &RotatedRect, positive: bool) -> Vec<(GraspPose, bool)> {
    let orientation = rect.grasp_orientation();
    let (x0, y0, x1, y1) = rect.bounds();
    let last = (INPUT_SIZE - 1) as f64;
    let first = |lo: f64| (lo.max(0.0) / GRID_STEP).ceil() as i64;
    let mut out = Vec::new();
    for j in first(y0)..=((y1.min(last) / GRID_STEP).floor() as i64) {
        for i in first(x0)..=((x1.min(last) / GRID_STEP).floor() as i64) {
            let (x, y) = (i as f64 * GRID_STEP, j as f64 * GRID_STEP);
            if !rect.contains(x, y) {
                continue;
            }
            for k in 0..18 {
                let theta = k as f64 * ANGLE_STEP;
                out.push((GraspPose { x, y, theta }, pose_class(positive, orientation, theta)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_follow_the_tolerance_rule() {
        // Longest edge along y: orientation 0 (closing axis along x).
        let r = RotatedRect::from_center(100.0, 100.0, 12.0, 30.0, 0.0);
        assert!(angle_diff(r.grasp_orientation(), 0.0) < 1e-9);
        let poses = label_poses(&r, true);
        assert!(!poses.is_empty());
        for (p, positive) in &poses {
            assert!(r.contains(p.x, p.y));
            assert_eq!(p.x % 3.0, 0.0);
            assert_eq!(*positive, angle_diff(p.theta, 0.0) <= TOLERANCE + 1e-12);
        }
        let per_point: usize = poses.iter().filter(|(p, _)| p.x == 99.0 && p.y == 99.0).filter(|(_, c)| *c).count();
        assert_eq!(per_point, 3, "0°, 10° and 170° are within 15° of 0°");
        assert!(label_poses(&r, false).iter().all(|(_, c)| !c));
        // Near π: 170° counts as 10° away from 0°.
        assert!(pose_class(true, 0.05, PI - 0.1));
        assert!(!pose_class(true, 0.0, PI / 6.0));
    }

    #[test]
    fn poses_stay_inside_the_patch() {
        let r = RotatedRect::from_center(5.0, 220.0, 40.0, 20.0, 0.3);
        for (p, _) in label_poses(&r, true) {
            assert!(p.x >= 0.0 && p.y >= 0.0 && p.x <= 223.0 && p.y <= 223.0);
        }
    }
}
