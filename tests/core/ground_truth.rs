//! The fast ground-truth processor equals a plain reference of SPEC §3 pixel for pixel.

use std::f64::consts::PI;

use grasplab::gripper::Gripper;
use grasplab::ground_truth::{self, Params};
use grasplab::imaging::DepthImage;
use proptest::prelude::*;

use crate::scenes::{fill, flat, ridge};

/// SPEC §3 read literally: every pixel, every angle, every integer pixel near the plates.
fn reference_pose(d: &DepthImage, p: &Params, px: i64, py: i64, theta: f64) -> bool {
    let Some(z) = d.metres(px as u32, py as u32) else { return false };
    let g = &p.gripper;
    let dp = p.fx * g.plate_distance / z;
    let wp = p.fx * g.plate_width / z;
    let tp = (p.fx * g.plate_thickness / z).max(1.0);
    let (c, s) = (theta.cos(), theta.sin());
    let r = (dp / 2.0 + tp / 2.0 + wp / 2.0).ceil() as i64 + 2;
    for k in [-1.0, 1.0] {
        for qy in py - r..=py + r {
            for qx in px - r..=px + r {
                let (dx, dy) = ((qx - px) as f64, (qy - py) as f64);
                let along_u = dx * c + dy * s;
                let along_v = -dx * s + dy * c;
                let in_plate = (along_u - k * dp / 2.0).abs() <= tp / 2.0 && along_v.abs() <= wp / 2.0;
                if !in_plate {
                    continue;
                }
                if qx < 0 || qy < 0 || qx >= d.width as i64 || qy >= d.height as i64 {
                    return false;
                }
                if let Some(zq) = d.metres(qx as u32, qy as u32)
                    && zq < z + g.epsilon
                {
                    return false;
                }
            }
        }
    }
    true
}

fn reference_mask(d: &DepthImage, p: &Params) -> Vec<bool> {
    let angles = p.angles();
    let mut m = vec![false; (d.width * d.height) as usize];
    for y in 0..d.height as i64 {
        for x in 0..d.width as i64 {
            m[(y * d.width as i64 + x) as usize] = angles.iter().any(|&t| reference_pose(d, p, x, y, t));
        }
    }
    m
}

fn assert_equal_to_reference(d: &DepthImage, p: &Params) -> usize {
    let fast = ground_truth::compute(d, p, false).unwrap();
    let want = reference_mask(d, p);
    let diff: Vec<(u32, u32)> = (0..want.len())
        .filter(|&i| want[i] != fast.mask[i])
        .map(|i| (i as u32 % d.width, i as u32 / d.width))
        .collect();
    assert!(diff.is_empty(), "{} pixels differ, first {:?}", diff.len(), &diff[..diff.len().min(10)]);
    want.iter().filter(|&&m| m).count()
}

fn params(fx: f64) -> Params {
    Params { fx, ..Params::default() }
}

#[test]
fn ridges_floors_holes_and_borders_equal_the_reference() {
    // A ridge 8 px wide standing 3 cm above the floor, running off both image borders.
    let d = ridge(64, 48, 28, 8, 0.67, 0.70, 0.001);
    let n = assert_equal_to_reference(&d, &params(475.0));
    assert!(n > 0, "a ridge with free space both sides must be graspable");

    // Holes (no reading) beside and inside the ridge, and on the floor.
    let mut d = ridge(64, 48, 20, 10, 0.55, 0.60, 0.0001);
    fill(&mut d, 30, 10, 36, 20, 0.0);
    fill(&mut d, 22, 30, 25, 33, 0.0);
    fill(&mut d, 50, 40, 60, 48, 0.0);
    assert_equal_to_reference(&d, &params(619.87));

    // A block in a corner: the border forbids many poses.
    let mut d = flat(56, 44, 0.8, 0.000125);
    fill(&mut d, 0, 0, 9, 9, 0.75);
    fill(&mut d, 40, 30, 48, 37, 0.76);
    assert_equal_to_reference(&d, &params(475.0));

    // A ridge just below ε high, and one just above, at two depths.
    for (top, floor) in [(0.691, 0.70), (0.689, 0.70), (0.395, 0.41)] {
        let d = ridge(60, 40, 25, 9, top, floor, 0.001);
        assert_equal_to_reference(&d, &params(475.0));
    }
}

#[test]
fn different_grippers_and_angle_steps_equal_the_reference() {
    let mut d = ridge(60, 50, 22, 14, 0.62, 0.66, 0.001);
    fill(&mut d, 5, 5, 15, 12, 0.64);
    let p = Params {
        gripper: Gripper { plate_distance: 0.03, plate_width: 0.01, plate_thickness: 0.002, ..Gripper::default() },
        fx: 500.0,
        angle_step: PI / 24.0,
        ..Params::default()
    };
    assert_equal_to_reference(&d, &p);
}

#[test]
fn flat_image_has_no_graspable_pixel() {
    for scale in [0.001, 0.0001] {
        let d = flat(80, 60, 0.7, scale);
        assert_eq!(ground_truth::compute(&d, &Params::default(), false).unwrap().count(), 0);
    }
    // Empty of readings altogether.
    let d = DepthImage::new(10, 10, vec![0; 100], 0.001);
    assert_eq!(ground_truth::compute(&d, &Params::default(), true).unwrap().count(), 0);
}

#[test]
fn ridge_is_graspable_across_it() {
    // An 8 px wide vertical ridge, 3 cm high: the closing axis across it (θ = 0) is positive
    // at its centre line, the one along it (θ = π/2) is not.
    let d = ridge(80, 60, 34, 8, 0.67, 0.70, 0.001);
    let gt = ground_truth::compute(&d, &Params::default(), true).unwrap();
    let angles = gt.positive_angles(37, 30);
    assert!(angles.contains(&0.0), "{angles:?}");
    assert!(angles.iter().all(|&a| !(0.6..=PI - 0.6).contains(&a)), "{angles:?}");
    assert!(gt.mask[30 * 80 + 37]);
    // The floor far from the ridge is not.
    assert!(!gt.mask[30 * 80 + 5]);
}

#[test]
fn angle_bits_equal_the_reference_pose() {
    let mut d = ridge(50, 40, 18, 11, 0.66, 0.70, 0.001);
    fill(&mut d, 30, 0, 34, 40, 0.0);
    let p = Params::default();
    let gt = ground_truth::compute(&d, &p, true).unwrap();
    let mask_only = ground_truth::compute(&d, &p, false).unwrap();
    assert_eq!(gt.mask, mask_only.mask);
    for y in (0..40).step_by(3) {
        for x in 10..40 {
            let want: Vec<f64> = gt.angles.iter().copied().filter(|&t| reference_pose(&d, &p, x, y, t)).collect();
            assert_eq!(gt.positive_angles(x as u32, y as u32), want, "({x},{y})");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn random_blocks_equal_the_reference(
        floor in 0.5f64..0.9,
        blocks in proptest::collection::vec((0u32..48, 0u32..36, 2u32..20, 2u32..20, 0.0f64..0.06, any::<bool>()), 1..5),
        scale_pick in 0usize..3,
    ) {
        let scale = [0.001, 0.0001, 0.000125][scale_pick];
        let mut d = flat(48, 36, floor, scale);
        for (x, y, w, h, up, hole) in blocks {
            fill(&mut d, x, y, x + w, y + h, if hole { 0.0 } else { floor - up });
        }
        assert_equal_to_reference(&d, &params(475.0));
    }

    #[test]
    fn theta_and_theta_plus_pi_agree(
        x in 10i64..50, y in 10i64..40, theta in 0.0f64..PI, top in 0.6f64..0.69,
    ) {
        let d = ridge(60, 50, 24, 12, top, 0.70, 0.001);
        let p = Params::default();
        prop_assert_eq!(reference_pose(&d, &p, x, y, theta), reference_pose(&d, &p, x, y, theta + PI));
        prop_assert_eq!(
            ground_truth::pose_positive(&d, &p, x as u32, y as u32, theta),
            ground_truth::pose_positive(&d, &p, x as u32, y as u32, theta + PI)
        );
        prop_assert_eq!(
            ground_truth::pose_positive(&d, &p, x as u32, y as u32, theta),
            reference_pose(&d, &p, x, y, theta)
        );
    }
}

/// The real RealSense bin (Apache-2.0, `tests/fixtures/arc-parallel-jaw`).
#[test]
fn real_bin_is_graspable_on_objects_not_on_the_floor() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/arc-parallel-jaw/input-1.depth.png");
    let bytes = std::fs::read(path).expect("the real frame is in the fixtures");
    let d = grasplab::imaging::decode_depth(&bytes, 0.0001, Default::default()).unwrap();
    let p = params(619.87);
    let gt = ground_truth::compute(&d, &p, false).unwrap();
    let count_in = |x0: u32, y0: u32, x1: u32, y1: u32| {
        (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).filter(|&(x, y)| gt.mask[(y * 640 + x) as usize]).count()
    };
    // The whisk's wires and handle, lower left of the bin.
    assert!(count_in(200, 290, 330, 440) > 20, "whisk: {}", count_in(200, 290, 330, 440));
    // Open bin floor, right of the whisk and below the flashlight.
    assert_eq!(count_in(340, 240, 470, 420), 0);
    assert_eq!(count_in(120, 250, 200, 420), 0);
}

/// Smooth terrain in 0.1 mm units: a slope with bumps and a trough, so that nearly every pixel
/// has its own depth unit and the processor's buckets of neighbouring units are exercised.
fn terrain(w: u32, h: u32, scale: f64) -> DepthImage {
    let units = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let bump = 0.025 * (-((x - 20.0).powi(2) + (y - 18.0).powi(2)) / 40.0).exp();
            let ridge = if (x - 44.0).abs() < 3.5 { 0.03 + 0.0004 * y } else { 0.0 };
            let z = 0.70 + 0.0006 * x - 0.0003 * y - bump - ridge;
            (z / scale).round() as u16
        })
        .collect();
    DepthImage::new(w, h, units, scale)
}

#[test]
fn tenth_millimetre_terrain_equals_the_reference() {
    let d = terrain(64, 48, 0.0001);
    let n = assert_equal_to_reference(&d, &params(475.0));
    assert!(n > 20, "the terrain has graspable pixels ({n}), so the check is not void");
    // And every angle, not only the mask.
    let p = params(475.0);
    let fast = ground_truth::compute(&d, &p, true).unwrap();
    for (y, x) in (0..48).step_by(3).flat_map(|y| (0..64).step_by(3).map(move |x| (y, x))) {
        let want: Vec<f64> = p.angles().into_iter().filter(|&t| reference_pose(&d, &p, x, y, t)).collect();
        assert_eq!(fast.positive_angles(x as u32, y as u32), want, "({x}, {y})");
    }
}

/// The real frame in 0.1 mm units: every angle of sampled pixels equals the literal reference.
#[test]
fn real_frame_in_tenth_millimetres_equals_the_reference() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/arc-parallel-jaw/input-0.depth.png");
    let bytes = std::fs::read(path).expect("the real frame is in the fixtures");
    let d = grasplab::imaging::decode_depth(&bytes, 0.0001, Default::default()).unwrap();
    let p = params(619.87);
    let fast = ground_truth::compute(&d, &p, true).unwrap();
    let mask_only = ground_truth::compute(&d, &p, false).unwrap();
    assert_eq!(fast.mask, mask_only.mask);
    let graspable: Vec<usize> = (0..fast.mask.len()).filter(|&i| fast.mask[i]).collect();
    assert!(graspable.len() > 500, "{} graspable pixels", graspable.len());
    // Every 23rd graspable pixel, and a grid of pixels over the bin, graspable or not.
    let grid = (160..440).step_by(11).flat_map(|y| (120..520).step_by(13).map(move |x| y * 640 + x));
    let angles = p.angles();
    for i in graspable.iter().copied().step_by(23).chain(grid) {
        let (x, y) = ((i % 640) as i64, (i / 640) as i64);
        let want: Vec<f64> = angles.iter().copied().filter(|&t| reference_pose(&d, &p, x, y, t)).collect();
        assert_eq!(fast.positive_angles(x as u32, y as u32), want, "({x}, {y})");
    }
}
