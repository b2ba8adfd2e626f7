//! The classifier and multigrasp on the shipped models, through tract: the split (trunk once,
//! head per pose batch) equals the unsplit ONNX graph, sharing the trunk equals scoring one pose
//! at a time, and image-level scoring equals scoring the SPEC §5 patch directly.

use std::path::Path;

use grasplab::classifier::{Model, PatchPose, Registry};
use grasplab::geometry::GraspPose;
use grasplab::gripper::Gripper;
use grasplab::multigrasp::{self, Method, Options, Params};
use grasplab::patch::Shot;
use grasplab::rng::Rng;
use grasplab::scoring::{classify, classify_turned, patch_for, patch_poses, quarter_turn};
use grasplab::synth::{SynthParams, render};

fn model(name: &str) -> Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models").join(format!("{name}.onnx"));
    Model::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn random_patch(rng: &mut Rng, channels: usize) -> Vec<f32> {
    // Smooth blobs rather than white noise, so the scores spread over (0, 1).
    (0..channels)
        .flat_map(|c| {
            let (ax, ay) = (rng.range(0.01, 0.06), rng.range(0.01, 0.06));
            (0..224 * 224)
                .map(|i| {
                    let (x, y) = ((i % 224) as f64, (i / 224) as f64);
                    (127.5 + 127.5 * (ax * x + c as f64).sin() * (ay * y).cos()).round() as f32
                })
                .collect::<Vec<f32>>()
        })
        .collect()
}

fn random_poses(rng: &mut Rng, n: usize) -> Vec<PatchPose> {
    (0..n)
        .map(|_| {
            (rng.range(0.0, 223.0) as f32, rng.range(0.0, 223.0) as f32, rng.range(0.0, std::f64::consts::PI) as f32)
        })
        .collect()
}

#[test]
fn split_plans_equal_the_unsplit_graph_and_one_pose_at_a_time() {
    let mut rng = Rng::new(11);
    for name in ["grasp-ir-depth", "grasp-depth"] {
        let m = model(name);
        // 300: the symbolic plans; 36, 450 and 900: the fixed-size ones (FIXED_POSE_COUNTS).
        for n in [300, 36, 450, 900] {
            let refs = random_patch(&mut rng, m.channels.len());
            let poses = random_poses(&mut rng, n);
            let shared = m.score(&refs, &poses).unwrap();
            let unsplit = m.score_unsplit(&refs, &poses).unwrap();
            assert_eq!(shared.len(), n);
            // The poses built into a joint plan of their own, as multigrasp's grid is, twice: the
            // second call takes the kept plan.
            let features = m.features(&refs).unwrap();
            for _ in 0..2 {
                let baked = m.score_encoded(&features, &m.encode_shared(&poses).unwrap()).unwrap();
                for (i, (a, b)) in baked.iter().zip(&unsplit).enumerate() {
                    assert!((a - b).abs() < 1e-4, "{name} pose {i}: baked {a} vs unsplit {b}");
                }
            }
            let spread = shared.iter().fold(0f32, |a, &s| a.max(s)) - shared.iter().fold(1f32, |a, &s| a.min(s));
            assert!(spread > 1e-3, "{name}: scores do not vary, the check would be void");
            for (i, (a, b)) in shared.iter().zip(&unsplit).enumerate() {
                assert!((a - b).abs() < 1e-4, "{name} pose {i}: split {a} vs unsplit {b}");
            }
            // The naive path: every pose on its own, the trunk re-run each time.
            for i in (0..n).step_by(37) {
                let one = m.score_unsplit(&refs, &poses[i..=i]).unwrap()[0];
                assert!((one - shared[i]).abs() < 1e-4, "{name} pose {i}: alone {one} vs batched {}", shared[i]);
            }
        }
    }
}

#[test]
fn image_poses_score_as_their_spec_patch_does() {
    let scene = render(5, &SynthParams { width: 320, height: 240, ..SynthParams::default() });
    let frame = Shot { depth: &scene.depth, ir: Some(&scene.ir), fx: scene.fx, gripper: Gripper::default() };
    let m = model("grasp-ir-depth");
    let mut rng = Rng::new(3);
    let mut poses: Vec<GraspPose> = (0..40)
        .map(|_| GraspPose::new(rng.range(0.0, 319.0), rng.range(0.0, 239.0), rng.range(0.0, std::f64::consts::PI)))
        .collect();
    // Several angles at one centre share a patch.
    poses.extend((0..6).map(|k| GraspPose::new(160.0, 120.0, k as f64 * 0.5)));
    let scores = classify(&m, &frame, &poses).unwrap();
    for (p, &s) in poses.iter().zip(&scores) {
        let crop = frame.crop_at(p.x, p.y).unwrap();
        let refs = patch_for(&m, &frame, &crop).unwrap();
        let (u, v) = crop.to_patch(p.x, p.y);
        let direct = m.score_unsplit(&refs, &[(u as f32, v as f32, p.theta as f32)]).unwrap()[0];
        assert!((s - direct).abs() < 1e-4, "pose {p:?}: served {s} vs direct {direct}");
    }
    // Many poses on one patch are encoded and scored in two halves side by side (SPLIT_POSES):
    // the same scores, in the poses' order (900 and an odd 301, at two centres).
    let many: Vec<GraspPose> = (0..900)
        .map(|k| GraspPose::new(160.0, 120.0, k as f64 * 0.0035))
        .chain((0..301).map(|k| GraspPose::new(100.0, 80.0, k as f64 * 0.01)))
        .collect();
    const { assert!(301 >= grasplab::scoring::SPLIT_POSES) };
    let scores = classify(&m, &frame, &many).unwrap();
    for (part, at) in [(&many[..900], 0), (&many[900..], 900)] {
        let crop = frame.crop_at(part[0].x, part[0].y).unwrap();
        let refs = patch_for(&m, &frame, &crop).unwrap();
        let direct = m.score_unsplit(&refs, &grasplab::scoring::patch_poses(&crop, part)).unwrap();
        for (k, d) in direct.iter().enumerate() {
            assert!((scores[at + k] - d).abs() < 1e-4, "pose {}: served {} vs direct {d}", at + k, scores[at + k]);
        }
    }
    // A depth-only frame cannot feed the IR model.
    let no_ir = Shot { ir: None, ..frame };
    assert!(classify(&m, &no_ir, &poses[..1]).unwrap_err().to_string().contains("ir"));
}

#[test]
fn turned_scores_are_the_mean_over_the_patchs_quarter_turns() {
    let scene = render(5, &SynthParams { width: 320, height: 240, ..SynthParams::default() });
    let frame = Shot { depth: &scene.depth, ir: Some(&scene.ir), fx: scene.fx, gripper: Gripper::default() };
    let m = model("grasp-ir-depth");
    assert_eq!(m.turns, 1, "the shipped card scores the patch as cut");
    let poses: Vec<GraspPose> =
        (0..12).map(|k| GraspPose::new(60.0 + 17.0 * k as f64, 120.0, 0.26 * k as f64)).collect();
    let plain = classify(&m, &frame, &poses).unwrap();
    assert_eq!(plain, classify_turned(&m, &frame, &poses, 1).unwrap());
    let mut moved = 0;
    for (turns, ks) in [(2, vec![0, 2]), (4, vec![0, 1, 2, 3])] {
        let scores = classify_turned(&m, &frame, &poses, turns).unwrap();
        for ((p, &s), &s1) in poses.iter().zip(&scores).zip(&plain) {
            let crop = frame.crop_at(p.x, p.y).unwrap();
            let refs = patch_for(&m, &frame, &crop).unwrap();
            let local = patch_poses(&crop, [p]);
            let mean = ks
                .iter()
                .map(|&k| {
                    let (tp, tq) = quarter_turn(&refs, &local, k);
                    m.score_unsplit(&tp, &tq).unwrap()[0]
                })
                .sum::<f32>()
                / ks.len() as f32;
            assert!((s - mean).abs() < 1e-4, "{turns} turns, pose {p:?}: served {s} vs mean {mean}");
            moved += usize::from((s - s1).abs() > 1e-3);
        }
    }
    assert!(moved > 0, "turning never changed a score: the check would be void");

    // A card's test_time_turns sets the model's default; anything but 1, 2 or 4 is refused.
    let dir = tempfile::tempdir().unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    std::fs::copy(shipped.join("grasp-ir-depth.onnx"), dir.path().join("grasp-ir-depth.onnx")).unwrap();
    let mut card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(shipped.join("grasp-ir-depth.json")).unwrap()).unwrap();
    for (turns, ok) in [(4, true), (3, false)] {
        card["test_time_turns"] = turns.into();
        std::fs::write(dir.path().join("grasp-ir-depth.json"), card.to_string()).unwrap();
        match Model::load(&dir.path().join("grasp-ir-depth.onnx")) {
            Ok(turned) => {
                assert!(ok, "test_time_turns {turns} was taken");
                assert_eq!(turned.turns, 4);
                assert_eq!(classify(&turned, &frame, &poses).unwrap(), classify_turned(&m, &frame, &poses, 4).unwrap());
            }
            Err(e) => {
                assert!(!ok, "{e}");
                assert!(e.to_string().contains("test_time_turns"), "{e}");
            }
        }
    }
}

#[test]
fn multigrasp_reports_grasps_from_the_grid() {
    let scene = render(9, &SynthParams::default());
    let frame = Shot { depth: &scene.depth, ir: Some(&scene.ir), fx: scene.fx, gripper: Gripper::default() };
    let m = model("grasp-ir-depth");
    let thesis = |params: Params| Options { method: Method::Thesis, params, ..Options::default() };
    let out = multigrasp::run(&m, &frame, &thesis(Params::default())).unwrap();
    assert_eq!(out.patches, 165);
    assert!(out.poses_evaluated >= 165 * 900);
    assert_eq!((out.poses_evaluated - 165 * 900) % 36, 0, "36 re-evaluated angles per patch with positives");
    assert!(out.poses_evaluated - 165 * 900 >= 36 * out.grasps.len());
    assert!(!out.grasps.is_empty(), "a bin full of parts has grasps");
    for w in out.grasps.windows(2) {
        assert!(w[0].score >= w[1].score, "best first");
    }
    for g in &out.grasps {
        assert!((0.0..std::f64::consts::PI).contains(&g.theta));
        assert!(g.x >= 0.0 && g.x <= 639.0 && g.y >= 0.0 && g.y <= 479.0);
        assert!(g.depth_m > 0.3 && g.depth_m < 2.0, "{g:?}");
        assert!((g.width_px - frame.fx * 0.02 / g.depth_m).abs() < 1e-9 && g.width_m == 0.02);
        assert!(g.score >= 0.5, "only grasps that reach the threshold are reported, {g:?}");
    }
    // A higher threshold never finds more grasps.
    let strict = multigrasp::run(&m, &frame, &thesis(Params { threshold: 0.9, ..Params::default() })).unwrap();
    assert!(strict.grasps.len() <= out.grasps.len());
}

#[test]
fn a_bad_model_file_is_reported_and_the_others_load() {
    let dir = tempfile::tempdir().unwrap();
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    for ext in ["onnx", "json"] {
        std::fs::copy(models.join(format!("grasp-depth.{ext}")), dir.path().join(format!("grasp-depth.{ext}")))
            .unwrap();
    }
    std::fs::write(dir.path().join("broken.onnx"), b"not an onnx file").unwrap();
    std::fs::write(dir.path().join("broken.json"), br#"{"channels": ["depth"]}"#).unwrap();
    let reg = Registry::load_dir(dir.path());
    assert!(reg.models["grasp-depth"].is_ok());
    assert!(reg.models["broken"].as_ref().is_err());
}

#[test]
fn the_multigrasp_quality_check_accepts_exact_labels_and_rejects_the_floor() {
    use grasplab::ground_truth::graspable_near;
    use grasplab::labels::LabelClass;
    let scene = render(4, &SynthParams::default());
    let params = grasplab::ground_truth::Params { fx: scene.fx, ..Default::default() };
    let positives: Vec<_> = scene.labels.iter().filter(|l| l.class == LabelClass::Positive).collect();
    assert!(positives.len() >= 3);
    let ok = positives
        .iter()
        .filter(|l| {
            let [x, y] = l.rect.center();
            graspable_near(&scene.clean_depth, &params, x, y, l.rect.grasp_orientation(), 2.0, 10.0)
        })
        .count();
    assert!(ok as f64 >= 0.8 * positives.len() as f64, "{ok} of {} exact positive labels pass", positives.len());
    // The bin's open floor is never graspable.
    let floor =
        (0..20).filter(|i| graspable_near(&scene.clean_depth, &params, 100.0 + *i as f64, 460.0, 0.3, 2.0, 10.0));
    assert!(floor.count() < 20);
}
