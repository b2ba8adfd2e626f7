//! Inference through tract on the shipped models, on a synthetic 640×480 bin scene.
//!
//! - `multigrasp-exact/640x480`: the default detection method (ground truth on the sensor
//!   depth, robustness, 60 candidates scored on their own patches; target ≤ 300 ms).
//! - `multigrasp/640x480`: `method=thesis`, SPEC §8 in full, 165 patches × 900 poses plus 36 re-evaluated angles
//!   per patch with positives (issue target: ≤ 300 ms p50 on the 2-core development machine).
//! - `classify/900-poses-one-patch`: `scoring::classify` as `POST /classify` runs it, on 900
//!   poses sharing one patch cut from the image (SPEC §5): the trunk once (target: ≤ 5 ms);
//!   `…-whole` the same without scoring the poses as two halves side by side.
//! - `classify-turns{2,4}/…`: the same at 2 and 4 test-time turns (`scoring::classify_turned`:
//!   the patch scored at its quarter turns and the scores averaged), 900 poses and one pose,
//!   beside `classify/1-pose`; `multigrasp-exact-turns4/640x480` the default method so.
//! - `parts/*`: the pieces — patch extraction, trunk, head over 900 poses.
//! - `remote/multigrasp-exact/640x480`: the default method with the network on a second
//!   grasplab in role inference over loopback HTTP (`serve --backend`; each candidate patch one
//!   Open Inference Protocol call with binary tensors), beside `local/…`, the same here (issue
//!   target: the remote adds ≤ 150 ms).
//!
//! Run: `cargo bench --bench inference` (`GRASPLAB_BENCH_MODELS=DIR` benches another models
//! folder); `cargo bench --bench inference -- remote` the remote comparison alone.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use grasplab::classifier::Model;
use grasplab::geometry::GraspPose;
use grasplab::gripper::Gripper;
use grasplab::multigrasp::{self, Method, Options, grid_poses};
use grasplab::patch::Shot;
use grasplab::scoring::{self, patch_for};
use grasplab::synth::{SynthParams, render};

fn bench(c: &mut Criterion) {
    let scene = render(2017, &SynthParams::default());
    let shot = Shot { depth: &scene.depth, ir: Some(&scene.ir), fx: scene.fx, gripper: Gripper::default() };
    // GRASPLAB_BENCH_MODELS points at another models folder, e.g. a re-export to compare.
    let models = std::env::var_os("GRASPLAB_BENCH_MODELS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("models"));
    let grid = grid_poses();
    for name in ["grasp-ir-depth", "grasp-depth"] {
        let model = Model::load(&models.join(format!("{name}.onnx"))).expect("shipped model");
        let mut g = c.benchmark_group(name);
        g.sample_size(20);
        let thesis = Options { method: Method::Thesis, ..Options::default() };
        g.bench_function("multigrasp/640x480", |b| {
            b.iter(|| multigrasp::run(&model, &shot, &thesis).expect("multigrasp"))
        });
        g.bench_function("multigrasp-exact/640x480", |b| {
            b.iter(|| multigrasp::run(&model, &shot, &Options::default()).expect("multigrasp"))
        });
        let turned = Options { turns: Some(4), ..Options::default() };
        g.bench_function("multigrasp-exact-turns4/640x480", |b| {
            b.iter(|| multigrasp::run(&model, &shot, &turned).expect("multigrasp"))
        });
        let crop = shot.crop_at(320.0, 240.0).expect("depth");
        // What `POST /classify` runs for 900 poses that share one patch (one centre, 900 angles):
        // the trunk and the encoding side by side, then the joint part.
        let image_poses: Vec<GraspPose> = (0..900)
            .map(|k| GraspPose { x: 320.0, y: 240.0, theta: k as f64 * std::f64::consts::PI / 900.0 })
            .collect();
        g.bench_function("classify/900-poses-one-patch", |b| {
            b.iter(|| scoring::classify(&model, &shot, &image_poses).expect("classify"))
        });
        for turns in [2, 4] {
            g.bench_function(format!("classify-turns{turns}/900-poses-one-patch"), |b| {
                b.iter(|| scoring::classify_turned(&model, &shot, &image_poses, turns).expect("classify"))
            });
            g.bench_function(format!("classify-turns{turns}/1-pose"), |b| {
                b.iter(|| scoring::classify_turned(&model, &shot, &image_poses[..1], turns).expect("classify"))
            });
        }
        g.bench_function("classify/1-pose", |b| {
            b.iter(|| scoring::classify(&model, &shot, &image_poses[..1]).expect("classify"))
        });
        // The same in one piece (as below SPLIT_POSES poses): the trunk beside the whole
        // encoding, then the joint part over all 900 on one core.
        let patch_poses = scoring::patch_poses(&crop, &image_poses);
        g.bench_function("classify/900-poses-one-patch-whole", |b| {
            b.iter(|| {
                let (features, encoded) = rayon::join(
                    || model.features(&patch_for(&model, &shot, &crop).expect("patch")),
                    || model.encode(&patch_poses),
                );
                model.score_encoded(&features.expect("trunk"), &encoded.expect("encode")).expect("joint")
            })
        });
        g.bench_function("parts/extract-patch", |b| b.iter(|| patch_for(&model, &shot, &crop).expect("patch")));
        let refs = patch_for(&model, &shot, &crop).expect("patch");
        g.bench_function("parts/trunk", |b| b.iter(|| model.features(&refs).expect("trunk")));
        let features = model.features(&refs).expect("trunk");
        g.bench_function("parts/head-900", |b| b.iter(|| model.score_features(&features, &grid).expect("head")));
        let encoded = model.encode(&grid).expect("encode");
        g.bench_function("parts/encode-900", |b| b.iter(|| model.encode(&grid).expect("encode")));
        g.bench_function("parts/joint-900", |b| b.iter(|| model.score_encoded(&features, &encoded).expect("joint")));
        // The same with the grid's encoding built into the plan, as the thesis method runs it per patch.
        let shared = model.encode_shared(&grid).expect("encode");
        g.bench_function("parts/joint-900-shared", |b| {
            b.iter(|| model.score_encoded(&features, &shared).expect("joint"))
        });
        g.bench_function("parts/unsplit-900", |b| b.iter(|| model.score_unsplit(&refs, &grid).expect("unsplit")));
        g.finish();
    }
}

/// The default method with the network here and on a role-inference server over loopback.
fn remote(c: &mut Criterion) {
    let scene = render(2017, &SynthParams::default());
    let shot = Shot { depth: &scene.depth, ir: Some(&scene.ir), fx: scene.fx, gripper: Gripper::default() };
    // The backend is a second process, as deployed (in this one its inference and the client's
    // blocked network calls would share one rayon pool).
    let mut server = std::process::Command::new(env!("CARGO_BIN_EXE_grasplab"))
        .args(["serve", "--role", "inference", "--bind", "127.0.0.1:0"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("grasplab serve");
    let mut line = String::new();
    let stdout = server.stdout.take().expect("stdout");
    std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line).expect("serving line");
    let url = line.trim().trim_start_matches("grasplab serving ").to_string();
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().expect("runtime");
    let backend =
        grasplab::web::backend::Backend::new(&url, Duration::from_secs(30), runtime.handle().clone()).expect("backend");
    let backend: Arc<dyn grasplab::classifier::Remote> = Arc::new(backend);
    let model = grasplab::classifier::Registry::one(None, "grasp-ir-depth").expect("model");
    let far = model.with_remote(backend);
    let mut g = c.benchmark_group("remote");
    g.sample_size(20);
    let opts = Options::default();
    // The first call waits until the backend has loaded its models (503 until then).
    let started = std::time::Instant::now();
    let remote_grasps = loop {
        match multigrasp::run(&far, &shot, &opts) {
            Ok(out) => break out.grasps,
            Err(e) if started.elapsed() < Duration::from_secs(30) => {
                eprintln!("waiting for the backend: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
            Err(e) => panic!("backend: {e}"),
        }
    };
    assert_eq!(multigrasp::run(&model, &shot, &opts).expect("local").grasps, remote_grasps, "remote ≠ local");
    g.bench_function("local/multigrasp-exact/640x480", |b| {
        b.iter(|| multigrasp::run(&model, &shot, &opts).expect("multigrasp"))
    });
    g.bench_function("remote/multigrasp-exact/640x480", |b| {
        b.iter(|| multigrasp::run(&far, &shot, &opts).expect("multigrasp"))
    });
    g.finish();
    let _ = server.kill();
    let _ = server.wait();
}

criterion_group!(benches, bench, remote);
criterion_main!(benches);
