//! Grasp detection (`multigrasp`) and its measures on hand-made depth maps whose answer is
//! known: suppression, explanations, the hole policy, P@k and coverage.

use std::path::Path;

use grasplab::classifier::Model;
use grasplab::evaluate::{DetectionQuality, Reference, score_detection};
use grasplab::geometry::{GraspPose, angle_diff};
use grasplab::gripper::Gripper;
use grasplab::ground_truth;
use grasplab::imaging::DepthImage;
use grasplab::multigrasp::{self, GeometryStatus, HolePolicy, Method, Options};
use grasplab::patch::Shot;

use crate::scenes::{fill, flat};

const FX: f64 = 475.0;

fn depth_model() -> Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/grasp-depth.onnx");
    Model::load(&path).expect("the shipped depth model")
}

/// A floor at 0.70 m with two bars 6 px wide and 4 cm high, `A` at x 40–45 and `B` at x 100–105.
fn two_bars() -> DepthImage {
    let mut d = flat(160, 120, 0.70, 0.001);
    fill(&mut d, 40, 20, 46, 60, 0.66);
    fill(&mut d, 100, 50, 106, 95, 0.66);
    d
}

fn shot(d: &DepthImage) -> Shot<'_> {
    Shot { depth: d, ir: None, fx: FX, gripper: Gripper::default() }
}

fn poses(out: &multigrasp::Outcome) -> Vec<GraspPose> {
    out.grasps.iter().map(|g| GraspPose { x: g.x, y: g.y, theta: g.theta }).collect()
}

#[test]
fn precision_at_k_and_coverage_count_what_is_known() {
    let clean = two_bars();
    let gt = ground_truth::Params { fx: FX, ..Default::default() };
    let mut q = DetectionQuality::default();
    // On bar A across it (correct), then on the open floor (wrong); bar B gets nothing.
    let grasps = [GraspPose::new(42.5, 40.0, 0.0), GraspPose::new(20.0, 100.0, 0.0)];
    let reference = Reference::new(&clean, &gt).unwrap();
    score_detection(&mut q, &reference, &grasps);
    assert_eq!((q.scenes, q.returned, q.correct), (1, 2, 1));
    assert_eq!(q.at_k, [(1, 1), (1, 2), (1, 2)]);
    assert_eq!(q.precision_at(0), 1.0);
    assert_eq!(q.precision_at(1), 0.5);
    assert_eq!(q.covered, (1, 2), "two graspable parts, one with a correct grasp");
    // Along the bar is not a grasp: both plates would land on it.
    let mut along = DetectionQuality::default();
    score_detection(&mut along, &reference, &[GraspPose::new(42.5, 40.0, std::f64::consts::FRAC_PI_2)]);
    assert_eq!(along.correct, 0);
}

#[test]
fn exact_grasps_are_clear_suppressed_and_explained() {
    let d = two_bars();
    let m = depth_model();
    let out = multigrasp::run(&m, &shot(&d), &Options::default()).unwrap();
    assert_eq!(out.method, Method::Exact);
    assert!(!out.grasps.is_empty() && out.grasps.len() <= multigrasp::DEFAULT_TOP_K);
    for g in &out.grasps {
        assert_eq!(g.geometry.status, GeometryStatus::Clear, "{g:?}");
        assert_eq!(g.geometry.holes, Some(0.0));
        assert!((40.0..46.0).contains(&g.x) || (100.0..106.0).contains(&g.x), "on a bar: {g:?}");
    }
    // No two grasps inside the default radius (the plate distance at the better one's depth)
    // unless their angles differ by more than the default 30°.
    for (i, a) in out.grasps.iter().enumerate() {
        for b in &out.grasps[i + 1..] {
            let radius = FX * 0.02 / a.depth_m;
            let apart = (a.x - b.x).hypot(a.y - b.y) >= radius;
            assert!(apart || angle_diff(a.theta, b.theta).to_degrees() > 30.0, "{a:?} and {b:?}");
        }
    }
    // An explicit radius and angle: no two grasps within 30 px at all.
    let wide = Options { nms_px: Some(30.0), nms_deg: Some(90.0), ..Options::default() };
    let out = multigrasp::run(&m, &shot(&d), &wide).unwrap();
    for (i, a) in out.grasps.iter().enumerate() {
        for b in &out.grasps[i + 1..] {
            assert!((a.x - b.x).hypot(a.y - b.y) >= 30.0, "{a:?} and {b:?}");
        }
    }
    assert!(out.grasps.len() >= 2, "one grasp per bar at least: {}", out.grasps.len());
    // top_k bounds the answer.
    let one = multigrasp::run(&m, &shot(&d), &Options { top_k: Some(1), ..Options::default() }).unwrap();
    assert_eq!(one.grasps.len(), 1);
}

#[test]
fn poses_clear_of_the_edge_margin_come_first_and_thin_parts_keep_theirs() {
    // A floor at 0.70 m, a bar 3 px wide (no centre on it has 2 px of bar all round) and one
    // 6 px wide (whose middle has), both 4 cm high.
    let mut d = flat(160, 120, 0.70, 0.001);
    fill(&mut d, 40, 20, 43, 100, 0.66);
    fill(&mut d, 100, 20, 106, 100, 0.66);
    let gt = ground_truth::Params { fx: FX, ..Default::default() };
    // The check itself: 1 px inside the wide bar's edge is positive as SPEC §3 has it, not
    // with a 2 px margin; its middle is both.
    assert!(ground_truth::pose_positive_within(&d, &gt, 101, 60, 0.0, 0));
    assert!(!ground_truth::pose_positive_within(&d, &gt, 101, 60, 0.0, 2));
    assert!(ground_truth::pose_positive_within(&d, &gt, 103, 60, 0.0, 2));
    assert_eq!(
        ground_truth::pose_positive_within(&d, &gt, 103, 60, 0.0, 0),
        ground_truth::pose_positive(&d, &gt, 103, 60, 0.0)
    );

    let m = depth_model();
    let out = multigrasp::run(&m, &shot(&d), &Options::default()).unwrap();
    let clear: Vec<bool> = out
        .grasps
        .iter()
        .map(|g| ground_truth::pose_positive_within(&d, &gt, g.x as u32, g.y as u32, g.theta, 2))
        .collect();
    assert!(clear.first() == Some(&true), "the best grasp clears the margin: {clear:?}");
    assert!(clear.windows(2).all(|w| w[0] >= w[1]), "every grasp clear of the margin comes first: {clear:?}");
    assert!(out.grasps.iter().any(|g| g.x < 43.0), "the thin bar keeps its grasps, after the others");
    // Without a margin the same number of grasps, by robustness alone.
    let plain = multigrasp::run(&m, &shot(&d), &Options { edge_margin: 0, ..Options::default() }).unwrap();
    assert_eq!(plain.grasps.len(), out.grasps.len());
    // Without suppression the second tier does not take a first-tier pose again.
    let unsuppressed = Options { nms_px: Some(0.0), top_k: Some(200), ..Options::default() };
    let all = multigrasp::run(&m, &shot(&d), &unsuppressed).unwrap();
    let mut seen = std::collections::HashSet::new();
    for g in &all.grasps {
        assert!(seen.insert((g.x.to_bits(), g.y.to_bits(), g.theta.to_bits())), "taken twice: {g:?}");
    }
    assert!(all.grasps.len() > out.grasps.len());
    let bad = Options { edge_margin: multigrasp::MAX_EDGE_MARGIN_PX + 1, ..Options::default() };
    assert_eq!(bad.validate(160, 120).unwrap_err().field, "edge_margin");
}

#[test]
fn parts_too_small_for_the_least_area_come_after_the_larger_ones() {
    // A floor at 0.70 m, a bar 6 × 80 px (its graspable centres cover about 900 mm² at 0.66 m)
    // and a speck 3 × 3 px (at most 9 centres, about 17 mm²), both 4 cm high.
    let mut d = flat(160, 120, 0.70, 0.001);
    fill(&mut d, 40, 20, 46, 100, 0.66);
    fill(&mut d, 110, 60, 113, 63, 0.66);
    let on_speck = |g: &multigrasp::Grasp| (105.0..118.0).contains(&g.x);
    let m = depth_model();
    // No edge margin: no centre on the speck has 2 px of it all round, so the margin alone
    // would put its poses last.
    let plain = Options { edge_margin: 0, ..Options::default() };
    let out = multigrasp::run(&m, &shot(&d), &plain).unwrap();
    let speck: Vec<bool> = out.grasps.iter().map(on_speck).collect();
    assert!(speck.iter().any(|&s| s), "the speck keeps its grasps: {speck:?}");
    assert!(!speck[0], "the best grasp is on the bar: {speck:?}");
    assert!(speck.windows(2).all(|w| w[0] <= w[1]), "every grasp on the bar comes first: {speck:?}");
    // Without the least area the speck is a part like the bar: its best grasp is in the first round.
    let same = multigrasp::run(&m, &shot(&d), &Options { min_part_area_mm2: 0.0, ..plain }).unwrap();
    assert_eq!(same.grasps.len(), out.grasps.len());
    assert!(same.grasps.iter().take(2).any(on_speck), "{:?}", same.grasps.iter().map(on_speck).collect::<Vec<_>>());
    for v in [-1.0, f64::NAN, multigrasp::MAX_MIN_PART_AREA_MM2 + 1.0] {
        let bad = Options { min_part_area_mm2: v, ..Options::default() };
        assert_eq!(bad.validate(160, 120).unwrap_err().field, "min_part_area_mm2", "{v}");
    }
}

#[test]
fn position_is_the_pinhole_projection_of_the_centre() {
    let d = two_bars();
    let m = depth_model();
    let opts = Options { cx: Some(70.0), cy: Some(50.0), ..Options::default() };
    let out = multigrasp::run(&m, &shot(&d), &opts).unwrap();
    for g in &out.grasps {
        let z = 0.66;
        assert!((g.depth_m - z).abs() < 1e-9);
        let want = [(g.x - 70.0) * z / FX, (g.y - 50.0) * z / FX, z];
        for (a, b) in g.position_m.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{:?} vs {want:?}", g.position_m);
        }
        assert!((g.closing_axis[0].hypot(g.closing_axis[1]) - 1.0).abs() < 1e-12 && g.closing_axis[2] == 0.0);
    }
    // Without it, the image centre ((W − 1)/2, (H − 1)/2).
    let g = multigrasp::run(&m, &shot(&d), &Options::default()).unwrap().grasps[0];
    assert!((g.position_m[0] - (g.x - 79.5) * g.depth_m / FX).abs() < 1e-12);
}

#[test]
fn the_hole_policy_keeps_plates_off_a_part_that_dropped_out() {
    // Bar A's right side is a tall dark block: the sensor sees no reading there (clean: 0.60 m).
    let mut clean = two_bars();
    fill(&mut clean, 46, 10, 62, 70, 0.60);
    let mut sensor = clean.clone();
    fill(&mut sensor, 46, 10, 62, 70, 0.0);
    let m = depth_model();
    let gt = ground_truth::Params { fx: FX, ..Default::default() };
    let measure = |holes: HolePolicy| {
        let out = multigrasp::run(&m, &shot(&sensor), &Options { holes, ..Options::default() }).unwrap();
        let mut q = DetectionQuality::default();
        score_detection(&mut q, &Reference::new(&clean, &gt).unwrap(), &poses(&out));
        (q, out)
    };
    let (free, free_out) = measure(HolePolicy::Free);
    assert!(free_out.grasps.iter().any(|g| g.x < 50.0), "holes as free space: bar A looks graspable");
    assert!(free.correct < free.returned, "and those grasps collide with the block");
    for policy in [HolePolicy::Unknown, HolePolicy::Share(0.3), Options::default().holes] {
        let (q, out) = measure(policy);
        assert!(!out.grasps.is_empty());
        assert!(out.grasps.iter().all(|g| g.x > 90.0), "{policy:?}: only bar B: {:?}", out.grasps);
        assert_eq!(q.correct, q.returned, "{policy:?}");
    }
    // The explanation says how much of a plate had no reading.
    let g = free_out.grasps.iter().find(|g| g.x < 50.0).unwrap();
    assert!(g.geometry.holes.is_some_and(|h| h > 0.2), "{g:?}");
}

#[test]
fn thesis_method_answers_spec_8_unsuppressed() {
    let d = two_bars();
    let m = depth_model();
    let thesis = Options { method: Method::Thesis, ..Options::default() };
    let out = multigrasp::run(&m, &shot(&d), &thesis).unwrap();
    assert_eq!(out.method, Method::Thesis);
    assert_eq!(out.patches, multigrasp::roi_centres(160, 120, 40, 20).len());
    assert!(out.poses_evaluated >= out.patches * 900);
    for w in out.grasps.windows(2) {
        assert!(w[0].score >= w[1].score, "best first");
    }
    assert!(out.grasps.iter().all(|g| g.score >= 0.5));
}
