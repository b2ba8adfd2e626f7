//! The HTTP layer on arbitrary bodies: the multipart upload parser (POST /api/scenes) and label
//! JSON (PUT /api/scenes/1/labels), through the real router over a real SQLite file. Every answer
//! is a success or a 4xx problem, never a 5xx or a panic.
#![no_main]

use std::sync::OnceLock;

use axum::body::Body;
use axum::http::{Request, header};
use grasplab::web::{self, AppState, Config};
use libfuzzer_sys::fuzz_target;
use tower::ServiceExt;

struct Fixture {
    rt: tokio::runtime::Runtime,
    state: AppState,
    _dir: tempfile::TempDir,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let config = Config { data: dir.path().to_path_buf(), max_body: 1 << 20, ..Config::default() };
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
        let state = AppState::open(config).expect("store");
        // One scene for the label saves to hit.
        let depth = grasplab::imaging::DepthImage::new(64, 48, vec![700; 64 * 48], 0.001);
        let scene = grasplab::ingest::SceneInput { depth: depth.to_png16().expect("png"), ..Default::default() };
        let new = grasplab::ingest::prepare(scene, grasplab::imaging::Limits::default()).expect("scene");
        state.store().insert_scene(&new).expect("insert");
        Fixture { rt, state, _dir: dir }
    })
}

fuzz_target!(|data: &[u8]| {
    let f = fixture();
    let Some((&kind, body)) = data.split_first() else { return };
    let req = if kind % 2 == 0 {
        Request::post("/api/scenes").header(header::CONTENT_TYPE, "multipart/form-data; boundary=X")
    } else {
        Request::put("/api/scenes/1/labels").header(header::CONTENT_TYPE, "application/json")
    };
    let req = req.body(Body::from(body.to_vec())).expect("request");
    let status = f.rt.block_on(async { web::router(f.state.clone()).oneshot(req).await.expect("infallible").status() });
    assert!(!status.is_server_error(), "{status} for {:?}", String::from_utf8_lossy(body));
});
