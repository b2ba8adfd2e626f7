//! Grasp labels: rotated rectangles with a class, and their exchange formats (SPEC §4).

use serde::{Deserialize, Serialize};

use crate::geometry::{RectError, RotatedRect, normalize_angle};

/// Relative tolerance for "four points form a rectangle" (edges and right angles).
pub const RECT_TOLERANCE: f64 = 0.05;

/// A label's class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LabelClass {
    /// A graspable place (green in the thesis's tool).
    Positive,
    /// A place the gripper must not take (red).
    Negative,
}

impl LabelClass {
    /// The name used in the API and in SQLite.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Positive => "positive",
            Self::Negative => "negative",
        }
    }

    /// Parses `positive`/`negative`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "positive" => Some(Self::Positive),
            "negative" => Some(Self::Negative),
            _ => None,
        }
    }

    /// The thesis's colour name.
    pub fn color(self) -> &'static str {
        match self {
            Self::Positive => "green",
            Self::Negative => "red",
        }
    }
}

/// A label: a rotated rectangle (corner order kept) and a class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Label {
    /// Positive or negative.
    pub class: LabelClass,
    /// The rectangle.
    pub rect: RotatedRect,
}

/// The API's view of a label, with derived centre, size and angle (SPEC §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelJson {
    /// Stored id (absent on input).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<i64>,
    /// `positive` or `negative`.
    pub class: LabelClass,
    /// The four corners in order.
    pub points: [[f64; 2]; 4],
    /// Centre (mean of the corners).
    #[serde(default)]
    pub center: [f64; 2],
    /// Length of the v0→v1 edge.
    #[serde(default)]
    pub width: f64,
    /// Length of the v1→v2 edge.
    #[serde(default)]
    pub height: f64,
    /// Direction of the v0→v1 edge as a line, radians in `[0, π)` (SPEC §2's convention for
    /// every reported angle; the corners keep the edge's sense).
    #[serde(default)]
    pub angle: f64,
}

impl Label {
    /// The API view, with `id` if stored.
    pub fn to_json(&self, id: Option<i64>) -> LabelJson {
        LabelJson {
            id,
            class: self.class,
            points: self.rect.points,
            center: self.rect.center(),
            width: self.rect.width(),
            height: self.rect.height(),
            angle: normalize_angle(self.rect.angle()),
        }
    }
}

/// Why a label is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LabelError {
    /// Not a rectangle.
    #[error(transparent)]
    Rect(#[from] RectError),
    /// A corner outside the image.
    #[error("corner {corner} ({x:.1}, {y:.1}) is outside the {width}×{height} image")]
    Outside {
        /// Corner index.
        corner: usize,
        /// Its x.
        x: f64,
        /// Its y.
        y: f64,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// A malformed exchange file.
    #[error("line {line}: {detail}")]
    Format {
        /// 1-based line (or entry) number.
        line: usize,
        /// What is wrong.
        detail: String,
    },
}

/// Validates a label against an image size: four finite corners forming a rectangle
/// within [`RECT_TOLERANCE`], all inside `[−0.5, w−0.5] × [−0.5, h−0.5]` (pixel centres at
/// integers, SPEC §1).
pub fn validate(class: LabelClass, points: [[f64; 2]; 4], width: u32, height: u32) -> Result<Label, LabelError> {
    let rect = RotatedRect::validated(points, RECT_TOLERANCE)?;
    for (corner, p) in points.iter().enumerate() {
        if p[0] < -0.5 || p[1] < -0.5 || p[0] > width as f64 - 0.5 || p[1] > height as f64 - 0.5 {
            return Err(LabelError::Outside { corner, x: p[0], y: p[1], width, height });
        }
    }
    Ok(Label { class, rect })
}

/// A class with four corners, parsed but not yet validated against an image.
pub type Corners = (LabelClass, [[f64; 2]; 4]);

/// One entry of the thesis's JSON: `{points: [[x,y]×4], color: "green"|"red"}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ThesisEntry {
    /// The corners.
    pub points: [[f64; 2]; 4],
    /// `green` (positive) or `red` (negative).
    pub color: String,
}

/// Exports labels as the thesis's JSON array.
pub fn to_thesis_json(labels: &[Label]) -> String {
    let entries: Vec<ThesisEntry> =
        labels.iter().map(|l| ThesisEntry { points: l.rect.points, color: l.class.color().into() }).collect();
    serde_json::to_string_pretty(&entries).unwrap_or_else(|_| "[]".into())
}

/// Parses the thesis's JSON array into `(class, points)` pairs (not yet validated
/// against an image).
pub fn from_thesis_json(text: &str) -> Result<Vec<Corners>, LabelError> {
    let entries: Vec<ThesisEntry> =
        serde_json::from_str(text).map_err(|e| LabelError::Format { line: e.line(), detail: e.to_string() })?;
    entries
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            let class = match e.color.as_str() {
                "green" => LabelClass::Positive,
                "red" => LabelClass::Negative,
                c => {
                    return Err(LabelError::Format {
                        line: i + 1,
                        detail: format!("entry {i}: color {c:?} is neither \"green\" nor \"red\""),
                    });
                }
            };
            Ok((class, e.points))
        })
        .collect()
}

/// Exports the labels of one class in the Cornell format: 4 lines of `x y` per rectangle.
pub fn to_cornell(labels: &[Label], class: LabelClass) -> String {
    let mut out = String::new();
    for l in labels.iter().filter(|l| l.class == class) {
        for p in &l.rect.points {
            out.push_str(&format!("{:.6} {:.6}\n", p[0], p[1]));
        }
    }
    out
}

/// Parses a Cornell `cpos`/`cneg` file: 4 lines of `x y` per rectangle; rectangles with a
/// NaN corner are skipped (SPEC §4).
pub fn from_cornell(text: &str) -> Result<Vec<[[f64; 2]; 4]>, LabelError> {
    let lines: Vec<(usize, &str)> =
        text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty()).collect();
    if !lines.len().is_multiple_of(4) {
        let line = lines.last().map_or(0, |l| l.0);
        return Err(LabelError::Format { line, detail: format!("{} point lines is not a multiple of 4", lines.len()) });
    }
    let mut rects = Vec::new();
    for chunk in lines.chunks(4) {
        let mut pts = [[0.0; 2]; 4];
        let mut has_nan = false;
        for (k, (line, l)) in chunk.iter().enumerate() {
            let nums: Vec<&str> = l.split_whitespace().collect();
            let parse = |s: &str| {
                s.parse::<f64>()
                    .map_err(|_| LabelError::Format { line: *line, detail: format!("{s:?} is not a number") })
            };
            if nums.len() != 2 {
                return Err(LabelError::Format { line: *line, detail: "expected two numbers `x y`".into() });
            }
            pts[k] = [parse(nums[0])?, parse(nums[1])?];
            has_nan |= pts[k][0].is_nan() || pts[k][1].is_nan();
        }
        if !has_nan {
            rects.push(pts);
        }
    }
    Ok(rects)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_and_cornell_round_trip() {
        let a = Label { class: LabelClass::Positive, rect: RotatedRect::from_center(30.0, 20.0, 20.0, 8.0, 0.4) };
        let b = Label { class: LabelClass::Negative, rect: RotatedRect::from_center(50.0, 40.0, 10.0, 10.0, 0.0) };
        let parsed = from_thesis_json(&to_thesis_json(&[a, b])).unwrap();
        assert_eq!(parsed, vec![(a.class, a.rect.points), (b.class, b.rect.points)]);
        let pos = from_cornell(&to_cornell(&[a, b], LabelClass::Positive)).unwrap();
        assert_eq!(pos.len(), 1);
        for (p, q) in pos[0].iter().zip(a.rect.points.iter()) {
            assert!((p[0] - q[0]).abs() < 1e-5 && (p[1] - q[1]).abs() < 1e-5);
        }
        let with_nan = "1 2\n3 4\nNaN 5\n6 7\n1 1\n5 1\n5 3\n1 3\n";
        assert_eq!(from_cornell(with_nan).unwrap(), vec![[[1.0, 1.0], [5.0, 1.0], [5.0, 3.0], [1.0, 3.0]]]);
        assert!(matches!(from_cornell("1 2\n3\n4 4\n5 5\n"), Err(LabelError::Format { line: 2, .. })));
        assert!(from_thesis_json(r#"[{"points":[[0,0],[1,0],[1,1],[0,1]],"color":"blue"}]"#).is_err());
    }

    #[test]
    fn validation_names_the_problem() {
        let r = RotatedRect::from_center(10.0, 10.0, 8.0, 4.0, 0.2);
        assert!(validate(LabelClass::Positive, r.points, 20, 20).is_ok());
        let e = validate(LabelClass::Positive, r.points, 12, 12).unwrap_err();
        assert!(matches!(e, LabelError::Outside { .. }), "{e}");
    }
}
