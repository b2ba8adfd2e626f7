//! Grasp poses for training patches (SPEC §5, thesis 3.4.3): a 3-pixel grid over the points
//! inside a label, angles on a π/18 grid, classed by the ±π/12 rule; and the poses a client
//! sends to be scored.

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

/// Why a list of request poses was refused: the JSON path of the offending value and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {detail}")]
pub struct PoseError {
    /// Where, e.g. `poses[3].theta`.
    pub field: String,
    /// What is wrong.
    pub detail: String,
}

/// Parses request poses, a JSON array of `{"x", "y", "theta"}` in image pixels and radians, with
/// at most `max` entries, each finite and centred inside a `width`×`height` image.
pub fn parse_request_poses(text: &str, width: u32, height: u32, max: usize) -> Result<Vec<GraspPose>, PoseError> {
    let err = |field: String, detail: String| PoseError { field, detail };
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| err("poses".into(), format!("not valid JSON: {e}")))?;
    let items = value
        .as_array()
        .ok_or_else(|| err("poses".into(), "must be a JSON array of {\"x\", \"y\", \"theta\"}".into()))?;
    if items.is_empty() {
        return Err(err("poses".into(), "must hold at least one pose".into()));
    }
    if items.len() > max {
        return Err(err("poses".into(), format!("{} poses, more than the limit of {max}", items.len())));
    }
    let mut poses = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let obj = item.as_object().ok_or_else(|| err(format!("poses[{i}]"), "must be an object".into()))?;
        let get = |key: &str, hi: Option<f64>| -> Result<f64, PoseError> {
            let v = obj
                .get(key)
                .and_then(serde_json::Value::as_f64)
                .ok_or_else(|| err(format!("poses[{i}].{key}"), "must be a number".into()))?;
            if !v.is_finite() {
                return Err(err(format!("poses[{i}].{key}"), format!("must be finite, got {v}")));
            }
            if let Some(hi) = hi
                && !(0.0..=hi).contains(&v)
            {
                return Err(err(format!("poses[{i}].{key}"), format!("{v} is outside the image (0 to {hi})")));
            }
            Ok(v)
        };
        let x = get("x", Some(width.saturating_sub(1) as f64))?;
        let y = get("y", Some(height.saturating_sub(1) as f64))?;
        let theta = get("theta", None)?;
        poses.push(GraspPose { x, y, theta });
    }
    Ok(poses)
}

#[cfg(test)]
mod request_tests {
    use super::*;

    #[test]
    fn request_poses_name_the_bad_value() {
        let ok = parse_request_poses(r#"[{"x": 1, "y": 2.5, "theta": 4.0}]"#, 10, 10, 5).unwrap();
        assert_eq!(ok, vec![GraspPose { x: 1.0, y: 2.5, theta: 4.0 }]);
        let field = |t: &str| parse_request_poses(t, 10, 10, 2).unwrap_err().field;
        assert_eq!(field(r#"{"x": 1}"#), "poses");
        assert_eq!(field("[]"), "poses");
        assert_eq!(field(r#"[{"x":1,"y":1,"theta":0},{"x":1,"y":1,"theta":0},{"x":1,"y":1,"theta":0}]"#), "poses");
        assert_eq!(field(r#"[{"x":1,"y":1,"theta":0}, 3]"#), "poses[1]");
        assert_eq!(field(r#"[{"x":1,"y":"a","theta":0}]"#), "poses[0].y");
        assert_eq!(field(r#"[{"x":10,"y":1,"theta":0}]"#), "poses[0].x");
        assert_eq!(field(r#"[{"x":1,"y":1}]"#), "poses[0].theta");
        // JSON has no infinity: an overflowing number is refused by the parser, for the whole list.
        assert_eq!(field(r#"[{"x":1,"y":1,"theta":1e999}]"#), "poses");
        assert_eq!(field("[{"), "poses");
    }
}
