//! Inference over HTTP: `/classify`, `/multigrasp`, their stored-scene forms, the model list,
//! readiness, bad input and overload — on the shipped models through tract.

use axum::http::StatusCode;
use grasplab::classifier::Model;
use grasplab::geometry::GraspPose;
use grasplab::gripper::Gripper;
use grasplab::imaging::{IrImage, png_gray8};
use grasplab::multigrasp::{self, Method, Options};
use grasplab::patch::Shot;
use grasplab::scoring::{classify_turned, patch_for};
use grasplab::synth::{SynthParams, SynthScene, render};
use serde_json::{Value, json};

use crate::fixtures::{Server, multipart};

fn scene(w: u32, h: u32) -> SynthScene {
    render(21, &SynthParams { width: w, height: h, ..SynthParams::default() })
}

fn ir_png(ir: &IrImage) -> Vec<u8> {
    png_gray8(ir.width, ir.height, ir.to_gray8()).unwrap()
}

fn frame_parts(s: &SynthScene) -> Vec<(&'static str, Vec<u8>)> {
    vec![("depth", s.depth.to_png16().unwrap()), ("ir", ir_png(&s.ir)), ("fx", s.fx.to_string().into_bytes())]
}

async fn post(server: &Server, uri: &str, parts: &[(&str, Vec<u8>)]) -> crate::fixtures::Reply {
    let (ct, body) = multipart(parts);
    server.raw("POST", uri, &ct, body).await
}

async fn loaded(f: impl FnOnce(&mut grasplab::web::Config)) -> Server {
    let server = Server::with_config(f);
    server.state.load_models().await.unwrap();
    server
}

fn shipped(name: &str) -> Model {
    Model::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("models/{name}.onnx"))).unwrap()
}

#[tokio::test]
async fn readiness_and_the_model_list() {
    let server = Server::new();
    let r = server.get("/readyz").await;
    assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "not ready before the models are loaded");
    assert_eq!(r.json()["models_loaded"], false);
    server.get("/api/models").await.problem(503);
    server.state.load_models().await.unwrap();
    let r = server.get("/readyz").await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.json()["models"]["grasp-ir-depth"], "loaded");
    let list = server.get("/api/models").await.json();
    let names: Vec<&str> = list["models"].as_array().unwrap().iter().map(|m| m["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["grasp-depth", "grasp-ir-depth"]);
    let ir_depth = &list["models"][1];
    assert_eq!(ir_depth["channels"], json!(["ir", "depth"]));
    assert_eq!(ir_depth["card"]["input_size"], 224);
    let r = server.raw("POST", "/api/models/reload", "application/json", Vec::new()).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.json()["models"].as_array().unwrap().len(), 2);
}

#[tokio::test]
async fn a_broken_model_is_reported_and_the_others_serve() {
    let models = tempfile::tempdir().unwrap();
    let shipped_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    for ext in ["onnx", "json"] {
        std::fs::copy(shipped_dir.join(format!("grasp-depth.{ext}")), models.path().join(format!("grasp-depth.{ext}")))
            .unwrap();
    }
    std::fs::write(models.path().join("grasp-ir-depth.onnx"), b"truncated").unwrap();
    std::fs::copy(shipped_dir.join("grasp-ir-depth.json"), models.path().join("grasp-ir-depth.json")).unwrap();
    let dir = models.path().to_path_buf();
    let server = loaded(move |c| c.models = Some(dir)).await;
    let ready = server.get("/readyz").await.json();
    assert!(ready["models"]["grasp-ir-depth"]["error"].as_str().is_some_and(|e| !e.is_empty()), "{ready}");
    assert_eq!(ready["models"]["grasp-depth"], "loaded");
    let list = server.get("/api/models").await.json();
    assert_eq!(list["models"][1]["loaded"], false);

    let s = scene(160, 120);
    let poses = json!([{"x": 80, "y": 60, "theta": 0.5}]).to_string().into_bytes();
    let mut parts = frame_parts(&s);
    parts.push(("poses", poses.clone()));
    let p = post(&server, "/classify", &parts).await.problem(422);
    assert_eq!(p["field"], "model");
    assert!(p["detail"].as_str().unwrap().contains("failed to load"), "{p}");
    parts.push(("model", b"grasp-depth".to_vec()));
    let r = post(&server, "/classify", &parts).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
}

#[tokio::test]
async fn classify_scores_equal_the_onnx_on_the_spec_patch() {
    let server = loaded(|_| {}).await;
    let s = scene(320, 240);
    let poses: Vec<GraspPose> = (0..30)
        .map(|i| GraspPose { x: 10.0 + 10.0 * i as f64, y: 20.0 + 7.0 * i as f64, theta: 0.1 * i as f64 })
        .collect();
    let body: Vec<Value> = poses.iter().map(|p| json!({"x": p.x, "y": p.y, "theta": p.theta})).collect();
    let mut parts = frame_parts(&s);
    parts.push(("poses", Value::from(body).to_string().into_bytes()));
    let r = post(&server, "/classify", &parts).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    let v = r.json();
    assert_eq!(v["model"], "grasp-ir-depth");
    let scores = v["scores"].as_array().unwrap();
    assert_eq!(scores.len(), 30);
    let m = shipped("grasp-ir-depth");
    let frame = Shot { depth: &s.depth, ir: Some(&s.ir), fx: s.fx, gripper: Gripper::default() };
    for (p, got) in poses.iter().zip(scores) {
        assert_eq!(got["x"].as_f64().unwrap(), p.x);
        let crop = frame.crop_at(p.x, p.y).unwrap();
        let refs = patch_for(&m, &frame, &crop).unwrap();
        let (u, v) = crop.to_patch(p.x, p.y);
        let direct = m.score_unsplit(&refs, &[(u as f32, v as f32, p.theta as f32)]).unwrap()[0] as f64;
        let served = got["score"].as_f64().unwrap();
        assert!((served - direct).abs() < 1e-4, "{p:?}: served {served}, ONNX {direct}");
    }

    // The same poses on the stored scene give the same scores.
    let up = server
        .upload(&[("depth", s.depth.to_png16().unwrap()), ("ir", ir_png(&s.ir)), ("fx", s.fx.to_string().into_bytes())])
        .await;
    let id = up.json()["id"].as_i64().unwrap();
    let body: Vec<Value> = poses.iter().map(|p| json!({"x": p.x, "y": p.y, "theta": p.theta})).collect();
    let r = server.json("POST", &format!("/api/scenes/{id}/classify"), &json!({"poses": body.clone()})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    let stored = r.json();
    for (a, b) in stored["scores"].as_array().unwrap().iter().zip(scores) {
        assert!((a["score"].as_f64().unwrap() - b["score"].as_f64().unwrap()).abs() < 1e-6);
    }

    // With test-time turns, both forms give the library's turned scores.
    let turned = classify_turned(&m, &frame, &poses, 4).unwrap();
    parts.push(("turns", b"4".to_vec()));
    let r = post(&server, "/classify", &parts).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    let r2 = server.json("POST", &format!("/api/scenes/{id}/classify"), &json!({"poses": body, "turns": 4})).await;
    assert_eq!(r2.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r2.body));
    let mut moved = 0;
    for v in [r.json(), r2.json()] {
        for ((got, &want), plain) in v["scores"].as_array().unwrap().iter().zip(&turned).zip(scores) {
            let got = got["score"].as_f64().unwrap();
            assert!((got - want as f64).abs() < 1e-5, "served {got}, library {want}");
            moved += usize::from((got - plain["score"].as_f64().unwrap()).abs() > 1e-3);
        }
    }
    assert!(moved > 0, "turns changed no score");
}

#[tokio::test]
async fn multigrasp_answers_json_and_png() {
    let server = loaded(|_| {}).await;
    let s = scene(640, 480);
    let m = shipped("grasp-ir-depth");
    let frame = Shot { depth: &s.depth, ir: Some(&s.ir), fx: s.fx, gripper: Gripper::default() };

    // method=thesis is SPEC §8 exactly: the library's thesis answer, grasp for grasp.
    let mut parts = frame_parts(&s);
    parts.push(("method", b"thesis".to_vec()));
    let r = post(&server, "/multigrasp", &parts).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    let v = r.json();
    assert_eq!((v["method"].as_str(), v["patches"].as_u64()), (Some("thesis"), Some(165)));
    assert!(v["poses_evaluated"].as_u64().unwrap() >= 165 * 900);
    for key in ["decode", "inference", "total"] {
        assert!(v["timings_ms"][key].as_f64().is_some_and(|t| t >= 0.0), "{key}");
    }
    let thesis = Options { method: Method::Thesis, ..Options::default() };
    let want = multigrasp::run(&m, &frame, &thesis).unwrap();
    let got = v["grasps"].as_array().unwrap();
    assert_eq!(got.len(), want.grasps.len());
    assert!(!got.is_empty());
    for (g, w) in got.iter().zip(&want.grasps) {
        assert!((g["x"].as_f64().unwrap() - w.x).abs() < 1e-9 && (g["theta"].as_f64().unwrap() - w.theta).abs() < 1e-9);
        assert!((g["score"].as_f64().unwrap() - w.score as f64).abs() < 1e-6);
        for key in ["depth_m", "width_px", "width_m"] {
            assert!(g[key].as_f64().is_some_and(|x| x > 0.0), "{key} in {g}");
        }
    }

    // The default method: best first, at most 20, each score what /classify says of the pose.
    let r = post(&server, "/multigrasp", &frame_parts(&s)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    let v = r.json();
    assert_eq!(v["method"], "exact");
    let got = v["grasps"].as_array().unwrap().clone();
    assert!(!got.is_empty() && got.len() <= 20, "{} grasps", got.len());
    let want = multigrasp::run(&m, &frame, &Options::default()).unwrap();
    assert_eq!(got.len(), want.grasps.len());
    for (g, w) in got.iter().zip(&want.grasps) {
        assert_eq!((g["x"].as_f64().unwrap(), g["y"].as_f64().unwrap()), (w.x, w.y));
        assert_eq!(g["geometry"]["status"], "clear", "the exact method proposes only clear poses: {g}");
        assert_eq!(g["position_m"][2].as_f64().unwrap(), w.depth_m);
    }
    let poses: Vec<Value> = got.iter().map(|g| json!({"x": g["x"], "y": g["y"], "theta": g["theta"]})).collect();
    let mut parts = frame_parts(&s);
    parts.push(("poses", Value::from(poses).to_string().into_bytes()));
    let scores = post(&server, "/classify", &parts).await.json();
    for (g, c) in got.iter().zip(scores["scores"].as_array().unwrap()) {
        assert_eq!(g["score"], c["score"], "one score per pose: {g} vs {c}");
    }
    // With test-time turns, too: each grasp's score is /classify's at the same turns.
    let mut parts = frame_parts(&s);
    parts.push(("turns", b"2".to_vec()));
    let turned = post(&server, "/multigrasp", &parts).await;
    assert_eq!(turned.status, StatusCode::OK, "{}", String::from_utf8_lossy(&turned.body));
    let turned = turned.json()["grasps"].as_array().unwrap().clone();
    assert!(!turned.is_empty());
    let poses: Vec<Value> = turned.iter().map(|g| json!({"x": g["x"], "y": g["y"], "theta": g["theta"]})).collect();
    parts.retain(|(n, _)| *n != "turns");
    parts.extend([("poses", Value::from(poses).to_string().into_bytes()), ("turns", b"2".to_vec())]);
    let scores = post(&server, "/classify", &parts).await.json();
    for (g, c) in turned.iter().zip(scores["scores"].as_array().unwrap()) {
        assert_eq!(g["score"], c["score"], "turned: {g} vs {c}");
    }
    // The edge margin and the least part area reach the library as asked.
    let mut parts = frame_parts(&s);
    parts.extend([("edge_margin", b"0".to_vec()), ("min_part_area_mm2", b"0".to_vec())]);
    let plain = post(&server, "/multigrasp", &parts).await;
    assert_eq!(plain.status, StatusCode::OK, "{}", String::from_utf8_lossy(&plain.body));
    let plain = plain.json()["grasps"].as_array().unwrap().clone();
    let opts = Options { edge_margin: 0, min_part_area_mm2: 0.0, ..Options::default() };
    let by_both = multigrasp::run(&m, &frame, &opts).unwrap();
    let xy = |g: &Value| (g["x"].as_f64().unwrap(), g["y"].as_f64().unwrap());
    let asked: Vec<(f64, f64)> = by_both.grasps.iter().map(|w| (w.x, w.y)).collect();
    assert_eq!(plain.iter().map(xy).collect::<Vec<_>>(), asked);
    assert_ne!(asked, got.iter().map(xy).collect::<Vec<_>>(), "on this frame both change the answer");

    let r = post(&server, "/multigrasp?format=png", &frame_parts(&s)).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.content_type, "image/png");
    let img = image::load_from_memory(&r.body).unwrap();
    assert_eq!((img.width(), img.height()), (640, 480));

    // Stored scene: the annotator's predict.
    let up = server.upload(&frame_parts(&s)).await;
    let id = up.json()["id"].as_i64().unwrap();
    let r = server.json("POST", &format!("/api/scenes/{id}/multigrasp"), &json!({})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(r.json()["grasps"].as_array().unwrap().len(), want.grasps.len());
    // A threshold bounds the exact method's scores.
    let r = server.json("POST", &format!("/api/scenes/{id}/multigrasp"), &json!({"threshold": 0.5})).await;
    let strict = r.json()["grasps"].as_array().unwrap().clone();
    assert!(strict.iter().all(|g| g["score"].as_f64().unwrap() >= 0.5));
    // Every grasp of the default answer that reaches 0.5 is kept (the bound applies after
    // suppression); grasps beyond the default's 20 may fill the places of those it drops.
    for w in want.grasps.iter().filter(|g| g.score >= 0.5) {
        assert!(strict.iter().any(|g| g["x"].as_f64() == Some(w.x) && g["y"].as_f64() == Some(w.y)), "{w:?}");
    }
    assert!(strict.len() <= 20);
}

#[tokio::test]
async fn bad_inference_input_names_the_field() {
    let server = loaded(|c| c.max_poses = 3).await;
    let s = scene(160, 120);
    let good_poses = json!([{"x": 80, "y": 60, "theta": 0.5}]).to_string().into_bytes();
    let with = |extra: &[(&'static str, Vec<u8>)], drop: &[&str]| {
        let mut p: Vec<(&str, Vec<u8>)> = frame_parts(&s).into_iter().filter(|(n, _)| !drop.contains(n)).collect();
        p.extend(extra.iter().cloned());
        p
    };
    type Parts = Vec<(&'static str, Vec<u8>)>;
    let cases: Vec<(Parts, &str)> = vec![
        (with(&[("poses", good_poses.clone())], &["depth"]), "depth"),
        (with(&[("poses", good_poses.clone())], &["ir"]), "ir"),
        (with(&[("poses", good_poses.clone())], &["ir"]).into_iter().chain([("ir", vec![1, 2, 3])]).collect(), "ir"),
        (
            with(&[("poses", good_poses.clone())], &["ir"])
                .into_iter()
                .chain([("ir", png_gray8(80, 60, vec![0; 4800]).unwrap())])
                .collect(),
            "ir",
        ),
        (with(&[], &[]), "poses"),
        (with(&[("poses", b"[{\"x\": 1".to_vec())], &[]), "poses"),
        (with(&[("poses", br#"[{"x": "NaN", "y": 1, "theta": 0}]"#.to_vec())], &[]), "poses[0].x"),
        (with(&[("poses", br#"[{"x": 1, "y": 500, "theta": 0}]"#.to_vec())], &[]), "poses[0].y"),
        (
            with(&[("poses", Value::from(vec![json!({"x": 1, "y": 1, "theta": 0}); 4]).to_string().into_bytes())], &[]),
            "poses",
        ),
        (with(&[("poses", good_poses.clone()), ("model", b"grasp-rgb".to_vec())], &[]), "model"),
        (with(&[("poses", good_poses.clone()), ("fx", b"-3".to_vec())], &["fx"]), "fx"),
        (with(&[("poses", good_poses.clone()), ("colour", b"red".to_vec())], &[]), "multipart"),
        (with(&[("poses", good_poses.clone()), ("turns", b"3".to_vec())], &[]), "turns"),
        (with(&[("poses", good_poses.clone()), ("turns", b"two".to_vec())], &[]), "turns"),
    ];
    for (parts, field) in cases {
        let p = post(&server, "/classify", &parts).await.problem(422);
        assert_eq!(p["field"], field, "{p}");
    }
    for (extra, field) in [
        (("threshold", b"1.5".to_vec()), "threshold"),
        (("stride", b"0".to_vec()), "stride"),
        (("padding", b"2.5".to_vec()), "padding"),
        (("reevaluate", b"maybe".to_vec()), "reevaluate"),
        (("method", b"dense".to_vec()), "method"),
        (("top_k", b"0".to_vec()), "top_k"),
        (("top_k", b"1001".to_vec()), "top_k"),
        (("top_k", b"2.5".to_vec()), "top_k"),
        (("nms_px", b"-1".to_vec()), "nms_px"),
        (("nms_deg", b"inf".to_vec()), "nms_deg"),
        (("holes", b"sometimes".to_vec()), "holes"),
        (("holes", b"1.5".to_vec()), "holes"),
        (("cx", b"160".to_vec()), "cx"),
        (("cy", b"-0.5".to_vec()), "cy"),
        (("turns", b"8".to_vec()), "turns"),
        (("edge_margin", b"9".to_vec()), "edge_margin"),
        (("edge_margin", b"1.5".to_vec()), "edge_margin"),
        (("min_part_area_mm2", b"-1".to_vec()), "min_part_area_mm2"),
        (("min_part_area_mm2", b"1e9".to_vec()), "min_part_area_mm2"),
    ] {
        let p = post(&server, "/multigrasp", &with(&[extra], &[])).await.problem(422);
        assert_eq!(p["field"], field, "{p}");
    }
    // The thesis method scores its grid unturned (SPEC §8).
    let thesis_turned = with(&[("method", b"thesis".to_vec()), ("turns", b"4".to_vec())], &[]);
    let p = post(&server, "/multigrasp", &thesis_turned).await.problem(422);
    assert_eq!(p["field"], "turns", "{p}");
    assert!(p["detail"].as_str().unwrap().contains("thesis"), "{p}");
    let p = post(&server, "/multigrasp?format=gif", &frame_parts(&s)).await.problem(422);
    assert_eq!(p["field"], "format");
    server.json("POST", "/api/scenes/999/classify", &json!({"poses": []})).await.problem(404);
    // Still serving.
    let r = post(&server, "/classify", &with(&[("poses", good_poses)], &[])).await;
    assert_eq!(r.status, StatusCode::OK);
}

#[tokio::test]
async fn overload_is_refused_with_retry_after() {
    let server = loaded(|c| {
        c.workers = 1;
        c.queue = 0;
    })
    .await;
    let s = scene(640, 480);
    let (ct, body) = multipart(&frame_parts(&s));
    let (a, b) = tokio::join!(
        server.raw("POST", "/multigrasp", &ct, body.clone()),
        server.raw("POST", "/multigrasp", &ct, body.clone())
    );
    let mut statuses = [a.status.as_u16(), b.status.as_u16()];
    statuses.sort();
    assert_eq!(statuses, [200, 503]);
    let refused = if a.status.as_u16() == 503 { &a } else { &b };
    let p = refused.problem(503);
    assert_eq!(p["retry_after_s"], 1);
    assert_eq!(refused.headers.get("retry-after").unwrap(), "1");
    assert_eq!(server.state.queue_depth(), 0);
    // Once the first is done, the next gets in.
    assert_eq!(server.raw("POST", "/multigrasp", &ct, body).await.status, StatusCode::OK);
}
