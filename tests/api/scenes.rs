//! Scenes: upload → ground truth, images, tree, status, delete, bad input, restart.

use axum::http::StatusCode;
use serde_json::json;

use crate::fixtures::*;

#[tokio::test]
async fn upload_computes_ground_truth_equal_to_the_cli() {
    let server = Server::new();
    let d = ridge_depth();
    let r = server.upload(&[("depth", d.to_png16().unwrap()), ("name", b"ridge".to_vec())]).await;
    assert_eq!(r.status, StatusCode::CREATED);
    let scene = r.json();
    assert_eq!(scene["width"], 80);
    assert_eq!(scene["height"], 60);
    assert_eq!(scene["depth_scale"], 0.001);
    assert_eq!(scene["fx"], 475.0);
    assert_eq!(scene["channels"], json!(["depth"]));
    assert_eq!(scene["status"], "unlabeled");
    assert_eq!(scene["label_count"], 0);
    assert!(scene["ground_truth"] == "pending" || scene["ground_truth"] == "ready");
    let id = scene["id"].as_i64().unwrap();
    let ready = server.wait_ready(id).await;
    assert_eq!(ready["ground_truth"], "ready");

    // The CLI on the same file.
    let tmp = tempfile::tempdir().unwrap();
    let (depth, mask) = (tmp.path().join("d.png"), tmp.path().join("m.png"));
    std::fs::write(&depth, d.to_png16().unwrap()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_grasplab"))
        .args(["gt", "--depth"])
        .arg(&depth)
        .arg("--mask")
        .arg(&mask)
        .output()
        .unwrap();
    assert!(out.status.success());
    let cli_mask = image::open(&mask).unwrap().to_luma8();

    let served = server.get(&format!("/api/scenes/{id}/mask.png")).await;
    assert_eq!(served.status, StatusCode::OK);
    assert_eq!(served.content_type, "image/png");
    let served_mask = image::load_from_memory(&served.body).unwrap().to_luma8();
    assert_eq!(served_mask, cli_mask);
    assert!(served_mask.pixels().any(|p| p.0 == [255]));
    assert_eq!(
        ready["graspable_pixels"].as_i64().unwrap() as usize,
        served_mask.pixels().filter(|p| p.0 == [255]).count()
    );

    let gt = image::load_from_memory(&server.get(&format!("/api/scenes/{id}/gt.png")).await.body).unwrap().to_rgb8();
    assert_eq!(gt.get_pixel(37, 30).0, [0, 255, 0]);
    let raw = server.get(&format!("/api/scenes/{id}/depth.raw.png")).await;
    let raw = grasplab::imaging::decode_depth(&raw.body, 0.001, Default::default()).unwrap();
    assert_eq!(raw.units, d.units);
    let grey = image::load_from_memory(&server.get(&format!("/api/scenes/{id}/depth.png")).await.body).unwrap();
    assert!(matches!(grey, image::DynamicImage::ImageLuma8(_)));
    // Missing channels are a clear 404.
    server.get(&format!("/api/scenes/{id}/ir.png")).await.problem(404);
    server.get(&format!("/api/scenes/{id}/rgb.png")).await.problem(404);
}

#[tokio::test]
async fn tree_status_and_delete() {
    let server = Server::new();
    let a = ridge_scene(&server).await;
    let b = server.upload(&[("depth", ridge_depth().to_png16().unwrap()), ("folder", b"other".to_vec())]).await.json();
    assert_eq!(a["channels"], json!(["depth", "ir", "rgb"]));
    let tree = server.get("/api/scenes").await.json();
    let folders: Vec<&str> = tree["folders"].as_array().unwrap().iter().map(|f| f["name"].as_str().unwrap()).collect();
    assert_eq!(folders, ["other", "tests"]);
    let ir = server.get(&format!("/api/scenes/{}/ir.png", a["id"])).await;
    assert_eq!(ir.status, StatusCode::OK);
    let rgb = image::load_from_memory(&server.get(&format!("/api/scenes/{}/rgb.png", a["id"])).await.body).unwrap();
    assert_eq!(rgb.to_rgb8().get_pixel(3, 3).0, [200, 80, 40]);

    let s = server.json("PUT", &format!("/api/scenes/{}/status", a["id"]), &json!({"status": "done"})).await;
    assert_eq!(s.status, StatusCode::OK);
    assert_eq!(s.json()["status"], "done");
    server.json("PUT", &format!("/api/scenes/{}/status", a["id"]), &json!({"status": "finished"})).await.problem(422);

    let del = server
        .send(axum::http::Request::delete(format!("/api/scenes/{}", b["id"])).body(axum::body::Body::empty()).unwrap())
        .await;
    assert_eq!(del.status, StatusCode::NO_CONTENT);
    server.get(&format!("/api/scenes/{}", b["id"])).await.problem(404);
    server.get(&format!("/api/scenes/{}/depth.png", b["id"])).await.problem(404);
    assert_eq!(server.scene_count().await, 1);
}

#[tokio::test]
async fn bad_uploads_get_problems_and_store_nothing() {
    let server = Server::with_config(|c| c.max_body = 200_000);
    let depth = ridge_depth().to_png16().unwrap();
    let mut corrupt = depth.clone();
    corrupt.truncate(depth.len() / 2);

    let p = server.upload(&[("depth", b"definitely not a png".to_vec())]).await.problem(422);
    assert_eq!(p["field"], "depth");
    let p = server.upload(&[("depth", corrupt)]).await.problem(422);
    assert_eq!(p["field"], "depth");
    let p = server.upload(&[("depth", gray8_png(80, 60))]).await.problem(422);
    assert!(p["detail"].as_str().unwrap().contains("8-bit"), "{p}");
    let p = server.upload(&[("depth", depth.clone()), ("ir", gray8_png(40, 30))]).await.problem(422);
    assert_eq!(p["field"], "ir");
    assert!(p["detail"].as_str().unwrap().contains("40×30"), "{p}");
    let p = server.upload(&[("depth", depth.clone()), ("rgb", b"GIF89a".to_vec())]).await.problem(422);
    assert_eq!(p["field"], "rgb");
    let p = server.upload(&[("ir", gray8_png(80, 60))]).await.problem(422);
    assert_eq!(p["field"], "depth");
    let p = server.upload(&[("depth", depth.clone()), ("fx", b"fast".to_vec())]).await.problem(422);
    assert_eq!(p["field"], "fx");
    let p = server.upload(&[("depth", depth.clone()), ("depth_scale", b"-1".to_vec())]).await.problem(422);
    assert_eq!(p["field"], "depth_scale");
    server.upload(&[("depth", vec![0u8; 300_000])]).await.problem(413);
    server.raw("POST", "/api/scenes", "multipart/form-data; boundary=x", b"garbage".to_vec()).await.problem(400);
    server.get("/api/scenes/999").await.problem(404);
    server.get("/api/scenes/abc").await.problem(400);
    server.get("/api/nothing-here").await.problem(404);
    assert_eq!(server.scene_count().await, 0);

    // The server keeps serving.
    assert_eq!(server.upload(&[("depth", depth)]).await.status, StatusCode::CREATED);
    assert_eq!(server.scene_count().await, 1);
}

#[tokio::test]
async fn npy_depth_uploads() {
    let server = Server::new();
    let d = ridge_depth();
    let metres: Vec<u8> = d.units.iter().flat_map(|&u| (u as f32 / 1000.0).to_le_bytes()).collect();
    let npy = grasplab::imaging::npy_bytes("<f4", &[60, 80], &metres);
    let r = server.upload(&[("depth", npy)]).await;
    assert_eq!(r.status, StatusCode::CREATED);
    let id = r.json()["id"].as_i64().unwrap();
    assert!(server.wait_ready(id).await["graspable_pixels"].as_i64().unwrap() > 0);
}

#[tokio::test]
async fn restart_keeps_everything() {
    let server = Server::new();
    let scene = ridge_scene(&server).await;
    let id = scene["id"].as_i64().unwrap();
    let labels =
        json!({"version": 0, "labels": [{"class": "positive", "points": [[30, 25], [44, 25], [44, 35], [30, 35]]}]});
    assert_eq!(server.json("PUT", &format!("/api/scenes/{id}/labels"), &labels).await.status, StatusCode::OK);
    let before_mask = server.get(&format!("/api/scenes/{id}/mask.png")).await.body;

    let server = server.restart();
    let after = server.get(&format!("/api/scenes/{id}")).await.json();
    assert_eq!(after["label_count"], 1);
    assert_eq!(after["label_version"], 1);
    assert_eq!(after["ground_truth"], "ready");
    assert_eq!(after["channels"], scene["channels"]);
    assert_eq!(server.get(&format!("/api/scenes/{id}/mask.png")).await.body, before_mask);
    // Ready once the models folder is loaded again (`serve` starts that at once).
    server.state.load_models().await.unwrap();
    let ready = server.get("/readyz").await;
    assert_eq!(ready.status, StatusCode::OK);
    assert_eq!(ready.json()["schema_version"], 1);
    assert_eq!(server.get("/healthz").await.status, StatusCode::OK);
}

#[tokio::test]
async fn pending_ground_truth_resumes_after_restart() {
    // A scene stored without its ground truth (the server died first) is computed on start.
    let dir = tempfile::tempdir().unwrap();
    let store = grasplab::store::Store::open_dir(dir.path()).unwrap();
    let input = grasplab::ingest::SceneInput { depth: ridge_depth().to_png16().unwrap(), ..Default::default() };
    let new = grasplab::ingest::prepare(input, Default::default()).unwrap();
    let id = store.insert_scene(&new).unwrap().id;
    drop(store);
    let state = grasplab::web::AppState::open(config(dir.path())).unwrap();
    assert_eq!(state.resume_pending().await.unwrap(), 1);
    let server = Server { dir, state };
    assert_eq!(server.wait_ready(id).await["ground_truth"], "ready");
}

#[tokio::test]
async fn annotator_page_and_assets_are_served() {
    let server = Server::new();
    let page = server.get("/").await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(page.content_type.starts_with("text/html"));
    let html = String::from_utf8(page.body).unwrap();
    for hook in [
        "data-view=\"ir\"",
        "data-view=\"gt\"",
        "data-action=\"add-positive\"",
        "data-action=\"undo\"",
        env!("CARGO_PKG_VERSION"),
    ] {
        assert!(html.contains(hook), "page lacks {hook}");
    }
    let js = server.get("/static/editor.js").await;
    assert!(js.content_type.starts_with("text/javascript"));
    assert!(String::from_utf8(js.body).unwrap().contains("export"));
    server.get("/static/nope.js").await.problem(404);
}
