//! Request poses: any text gives poses inside the image with finite values, or an error naming a
//! field; never a panic.
#![no_main]

use grasplab::poses::parse_request_poses;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    match parse_request_poses(text, 640, 480, 10_000) {
        Ok(poses) => {
            assert!(!poses.is_empty() && poses.len() <= 10_000);
            for p in poses {
                assert!(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite());
                assert!((0.0..=639.0).contains(&p.x) && (0.0..=479.0).contains(&p.y));
            }
        }
        Err(e) => assert!(e.field.starts_with("poses")),
    }
});
