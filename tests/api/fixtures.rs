//! A server under test: the real router over a real SQLite file in a temp dir.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use grasplab::imaging::DepthImage;
use grasplab::web::{self, AppState, Config};
use serde_json::Value;
use tower::ServiceExt;

/// A router over a fresh data folder (kept alive by `dir`).
pub struct Server {
    pub dir: tempfile::TempDir,
    pub state: AppState,
}

/// A response, read whole.
pub struct Reply {
    pub status: StatusCode,
    pub content_type: String,
    pub headers: axum::http::HeaderMap,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }

    /// Asserts a problem+json answer with this status and returns it.
    pub fn problem(&self, status: u16) -> Value {
        assert_eq!(self.status.as_u16(), status, "{}", String::from_utf8_lossy(&self.body));
        assert_eq!(self.content_type, "application/problem+json");
        let p = self.json();
        assert_eq!(p["status"], status);
        assert!(p["title"].is_string() && p["detail"].as_str().is_some_and(|d| !d.is_empty()), "{p}");
        p
    }
}

pub fn config(dir: &std::path::Path) -> Config {
    Config { data: dir.to_path_buf(), ..Config::default() }
}

impl Server {
    pub fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let state = AppState::open(config(dir.path())).unwrap();
        Server { dir, state }
    }

    pub fn with_config(f: impl FnOnce(&mut Config)) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let mut c = config(dir.path());
        f(&mut c);
        let state = AppState::open(c).unwrap();
        Server { dir, state }
    }

    /// Drops the state and opens the same data folder again, as a restart does.
    pub fn restart(self) -> Self {
        let Server { dir, state } = self;
        drop(state);
        let state = AppState::open(config(dir.path())).unwrap();
        Server { dir, state }
    }

    pub async fn send(&self, req: Request<Body>) -> Reply {
        let res = web::router(self.state.clone()).oneshot(req).await.unwrap();
        let status = res.status();
        let content_type =
            res.headers().get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("").to_string();
        let headers = res.headers().clone();
        let body = axum::body::to_bytes(res.into_body(), usize::MAX).await.unwrap().to_vec();
        Reply { status, content_type, headers, body }
    }

    pub async fn get(&self, uri: &str) -> Reply {
        self.send(Request::get(uri).body(Body::empty()).unwrap()).await
    }

    pub async fn json(&self, method: &str, uri: &str, body: &Value) -> Reply {
        let req = Request::builder()
            .method(method)
            .uri(uri)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(body.to_string()))
            .unwrap();
        self.send(req).await
    }

    pub async fn raw(&self, method: &str, uri: &str, content_type: &str, body: Vec<u8>) -> Reply {
        let req = Request::builder()
            .method(method)
            .uri(uri)
            .header(header::CONTENT_TYPE, content_type)
            .body(Body::from(body))
            .unwrap();
        self.send(req).await
    }

    /// Uploads a scene from multipart parts `(name, bytes)`.
    pub async fn upload(&self, parts: &[(&str, Vec<u8>)]) -> Reply {
        let (ct, body) = multipart(parts);
        self.raw("POST", "/api/scenes", &ct, body).await
    }

    /// Waits (bounded) until the scene's ground truth is no longer pending.
    pub async fn wait_ready(&self, id: i64) -> Value {
        for _ in 0..600 {
            let s = self.get(&format!("/api/scenes/{id}")).await.json();
            if s["ground_truth"] != "pending" {
                return s;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        panic!("ground truth of scene {id} still pending after 30 s");
    }

    pub async fn scene_count(&self) -> usize {
        let list = self.get("/api/scenes").await.json();
        list["folders"].as_array().unwrap().iter().map(|f| f["scenes"].as_array().unwrap().len()).sum()
    }
}

/// A multipart/form-data body.
pub fn multipart(parts: &[(&str, Vec<u8>)]) -> (String, Vec<u8>) {
    let boundary = "grasplab-test-boundary-7d1f";
    let mut body = Vec::new();
    for (name, bytes) in parts {
        body.extend_from_slice(format!("--{boundary}\r\n").as_bytes());
        let filename =
            if ["depth", "ir", "rgb"].contains(name) { format!("; filename=\"{name}.bin\"") } else { String::new() };
        body.extend_from_slice(format!("Content-Disposition: form-data; name=\"{name}\"{filename}\r\n\r\n").as_bytes());
        body.extend_from_slice(bytes);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    (format!("multipart/form-data; boundary={boundary}"), body)
}

/// A 80×60 depth map in millimetres: a floor at 700 mm and an 8 px ridge at 670 mm.
pub fn ridge_depth() -> DepthImage {
    let (w, h) = (80u32, 60u32);
    let mut units = vec![700u16; (w * h) as usize];
    for y in 0..h {
        for x in 34..42 {
            units[(y * w + x) as usize] = 670;
        }
    }
    DepthImage::new(w, h, units, 0.001)
}

pub fn gray8_png(w: u32, h: u32) -> Vec<u8> {
    let img = image::GrayImage::from_fn(w, h, |x, y| image::Luma([((x + y) % 256) as u8]));
    grasplab::imaging::png_gray8(w, h, img.into_raw()).unwrap()
}

pub fn rgb_png(w: u32, h: u32) -> Vec<u8> {
    grasplab::imaging::png_rgb8(image::RgbImage::from_pixel(w, h, image::Rgb([200, 80, 40]))).unwrap()
}

/// Uploads the ridge scene with IR and RGB and waits for its ground truth.
pub async fn ridge_scene(server: &Server) -> Value {
    let d = ridge_depth();
    let r = server
        .upload(&[
            ("depth", d.to_png16().unwrap()),
            ("ir", gray8_png(80, 60)),
            ("rgb", rgb_png(80, 60)),
            ("name", b"ridge".to_vec()),
            ("folder", b"tests".to_vec()),
        ])
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", String::from_utf8_lossy(&r.body));
    let id = r.json()["id"].as_i64().unwrap();
    server.wait_ready(id).await
}
