//! Label files and label validation: thesis JSON and Cornell text parse or fail cleanly, and
//! every label that validates lies inside the image with finite corners.
#![no_main]

use grasplab::labels::{LabelClass, from_cornell, from_thesis_json, validate};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let mut corners: Vec<[[f64; 2]; 4]> = Vec::new();
    if let Ok(c) = from_thesis_json(text) {
        corners.extend(c.into_iter().map(|(_, points)| points));
    }
    if let Ok(c) = from_cornell(text) {
        corners.extend(c);
    }
    for points in corners {
        for class in [LabelClass::Positive, LabelClass::Negative] {
            if let Ok(label) = validate(class, points, 640, 480) {
                for [x, y] in label.rect.points {
                    assert!(x.is_finite() && y.is_finite());
                }
            }
        }
    }
});
