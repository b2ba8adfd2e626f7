//! Deployment: the compiled-in models and a models folder over them, role inference, the Open
//! Inference Protocol v2 (JSON and binary tensors, errors), a remote backend (a second grasplab
//! in role inference, then one that is down or answers garbage), and the binary run from a
//! folder that is not the checkout (`multigrasp`, `export-triton`, `serve --role inference`).

use std::io::{Read, Write};
use std::net::{TcpListener as StdListener, TcpStream};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use grasplab::classifier::{Model, Registry};
use grasplab::imaging::png_gray8;
use grasplab::synth::{SynthParams, SynthScene, render};
use grasplab::web::{self, Config, Role};
use serde_json::{Value, json};

use crate::fixtures::{Reply, Server, multipart};

fn scene(w: u32, h: u32) -> SynthScene {
    render(21, &SynthParams { width: w, height: h, ..SynthParams::default() })
}

fn frame_parts(s: &SynthScene) -> Vec<(&'static str, Vec<u8>)> {
    let ir = png_gray8(s.ir.width, s.ir.height, s.ir.to_gray8()).unwrap();
    vec![("depth", s.depth.to_png16().unwrap()), ("ir", ir), ("fx", s.fx.to_string().into_bytes())]
}

async fn loaded(f: impl FnOnce(&mut Config)) -> Server {
    let server = Server::with_config(f);
    server.state.load_models().await.unwrap();
    server
}

fn shipped_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models")
}

/// Copies the shipped `from` model into `dir` as `to`.
fn copy_model(dir: &Path, from: &str, to: &str) {
    for ext in ["onnx", "json"] {
        std::fs::copy(shipped_dir().join(format!("{from}.{ext}")), dir.join(format!("{to}.{ext}"))).unwrap();
    }
}

/// A binary-extension infer request: the JSON header, then each input's bytes.
fn binary_infer(inputs: &[(&str, &str, Vec<usize>, Vec<u8>)], extra: Value) -> (String, Vec<u8>) {
    let described: Vec<Value> = inputs
        .iter()
        .map(|(n, t, s, b)| json!({"name": n, "datatype": t, "shape": s, "parameters": {"binary_data_size": b.len()}}))
        .collect();
    let mut head = json!({"inputs": described});
    if let (Value::Object(h), Value::Object(e)) = (&mut head, extra) {
        h.extend(e);
    }
    let text = head.to_string();
    let mut body = text.clone().into_bytes();
    for (_, _, _, b) in inputs {
        body.extend_from_slice(b);
    }
    (text.len().to_string(), body)
}

async fn post_binary(server: &Server, uri: &str, json_len: &str, body: Vec<u8>) -> Reply {
    let req = Request::post(uri)
        .header("Inference-Header-Content-Length", json_len)
        .header("content-type", "application/octet-stream")
        .body(Body::from(body))
        .unwrap();
    server.send(req).await
}

/// The outputs of a (possibly binary) infer answer, by name: (datatype, shape, values as f64).
fn outputs(r: &Reply) -> std::collections::BTreeMap<String, (String, Vec<u64>, Vec<f64>)> {
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    let json_len =
        r.headers.get("inference-header-content-length").map(|v| v.to_str().unwrap().parse::<usize>().unwrap());
    let (head, mut rest): (Value, &[u8]) = match json_len {
        Some(n) => (serde_json::from_slice(&r.body[..n]).unwrap(), &r.body[n..]),
        None => (r.json(), &[]),
    };
    let mut out = std::collections::BTreeMap::new();
    for o in head["outputs"].as_array().unwrap() {
        let t = o["datatype"].as_str().unwrap().to_string();
        let shape: Vec<u64> = o["shape"].as_array().unwrap().iter().map(|d| d.as_u64().unwrap()).collect();
        let values: Vec<f64> = match o["parameters"]["binary_data_size"].as_u64() {
            Some(n) => {
                let (bytes, tail) = rest.split_at(n as usize);
                rest = tail;
                match t.as_str() {
                    "FP32" => bytes.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap()) as f64).collect(),
                    "FP64" => bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect(),
                    "BOOL" => bytes.iter().map(|&b| b as f64).collect(),
                    other => panic!("datatype {other}"),
                }
            }
            None => o["data"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().or(v.as_bool().map(|b| b as u8 as f64)).unwrap())
                .collect(),
        };
        out.insert(o["name"].as_str().unwrap().to_string(), (t, shape, values));
    }
    assert!(rest.is_empty(), "binary data left over");
    out
}

fn oip_error(r: &Reply, status: u16, needle: &str) {
    assert_eq!(r.status.as_u16(), status, "{}", String::from_utf8_lossy(&r.body));
    let e = r.json()["error"]
        .as_str()
        .unwrap_or_else(|| panic!("no error member: {}", String::from_utf8_lossy(&r.body)))
        .to_string();
    assert!(e.contains(needle), "{needle:?} not in {e:?}");
}

#[tokio::test]
async fn the_compiled_in_models_serve_and_a_folder_adds_and_overrides_by_name() {
    let server = loaded(|_| {}).await;
    let list = server.get("/api/models").await.json();
    let models = list["models"].as_array().unwrap();
    assert_eq!(models.len(), 2);
    assert!(models.iter().all(|m| m["source"] == "embedded" && m["loaded"] == true), "{list}");

    // A folder replaces grasp-depth by name and adds `extra`; reading it again (reload) picks
    // up a model copied in after the start, without a restart.
    let dir = tempfile::tempdir().unwrap();
    copy_model(dir.path(), "grasp-depth", "grasp-depth");
    let path = dir.path().to_path_buf();
    let server = loaded(move |c| c.models = Some(path)).await;
    let list = server.get("/api/models").await.json();
    let source = |list: &Value, name: &str| {
        list["models"].as_array().unwrap().iter().find(|m| m["name"] == name).map(|m| m["source"].clone())
    };
    assert_eq!(source(&list, "grasp-ir-depth"), Some(json!("embedded")));
    let grasp_depth = source(&list, "grasp-depth").unwrap();
    assert!(grasp_depth.as_str().unwrap().ends_with("grasp-depth.onnx"), "{grasp_depth}");
    assert_eq!(source(&list, "extra"), None);
    copy_model(dir.path(), "grasp-depth", "extra");
    let r = server.raw("POST", "/api/models/reload", "application/json", vec![]).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(source(&r.json(), "extra").is_some_and(|s| s.as_str().unwrap().ends_with("extra.onnx")));
    let ready = server.get("/v2/models/extra/ready").await;
    assert_eq!(ready.status, StatusCode::OK);

    // One model on its own (the CLI's way) comes from the folder if there, else compiled in.
    assert!(matches!(Registry::one(None, "grasp-depth").unwrap().source, grasplab::classifier::Source::Embedded));
    let from_dir = Registry::one(Some(dir.path()), "extra").unwrap();
    assert!(matches!(from_dir.source, grasplab::classifier::Source::Path(_)));
    assert!(Registry::one(None, "nope").unwrap_err().to_string().contains("no such model"));
}

#[tokio::test]
async fn role_inference_serves_inference_only_and_keeps_no_data_folder() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("never-made");
    let d = data.clone();
    let server = Server::with_config(move |c| {
        c.role = Role::Inference;
        c.data = d;
    });
    assert_eq!(server.get("/readyz").await.status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(server.get("/v2/health/ready").await.status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(server.get("/v2/health/live").await.status, StatusCode::OK);
    server.state.load_models().await.unwrap();
    let ready = server.get("/readyz").await;
    assert_eq!(ready.status, StatusCode::OK, "{}", String::from_utf8_lossy(&ready.body));
    assert_eq!(server.get("/v2/health/ready").await.json()["ready"], true);
    for uri in ["/", "/api/scenes", "/api/scenes/1", "/static/editor.js"] {
        assert_eq!(server.get(uri).await.status, StatusCode::NOT_FOUND, "{uri}");
    }
    assert_eq!(server.json("POST", "/api/session", &json!({"token": "x"})).await.status, StatusCode::NOT_FOUND);
    let s = scene(160, 120);
    let (ct, body) = multipart(&frame_parts(&s));
    let r = server.raw("POST", "/multigrasp", &ct, body).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(server.get("/metrics").await.status, StatusCode::OK);
    assert!(!data.exists(), "role inference made a data folder");
    let routes = web::routes_of(Role::Inference);
    assert!(routes.iter().all(|e| !e.path.starts_with("/api/scenes")));
    assert!(routes.iter().any(|e| e.path == "/v2/models/{name}/infer"));
}

#[tokio::test]
async fn oip_metadata_health_and_unknown_models() {
    let server = Server::new();
    let meta = server.get("/v2").await.json();
    assert_eq!(meta["name"], "grasplab");
    assert!(meta["extensions"].as_array().unwrap().contains(&json!("binary_tensor_data")));
    oip_error(&server.get("/v2/models/grasp-depth").await, 503, "loading");
    server.state.load_models().await.unwrap();
    let m = server.get("/v2/models/grasp-ir-depth").await.json();
    assert_eq!(m["inputs"][0], json!({"name": "patches", "datatype": "FP32", "shape": [-1, 2, 224, 224]}));
    assert_eq!(m["inputs"][1], json!({"name": "poses", "datatype": "FP32", "shape": [-1, -1, 3]}));
    assert_eq!(m["outputs"][0], json!({"name": "success", "datatype": "FP32", "shape": [-1, -1]}));
    let mg = server.get("/v2/models/multigrasp").await.json();
    let names: Vec<&str> = mg["outputs"].as_array().unwrap().iter().map(|o| o["name"].as_str().unwrap()).collect();
    for want in ["x", "y", "theta", "score", "depth_m", "width_m"] {
        assert!(names.contains(&want), "{want} in {names:?}");
    }
    assert_eq!(server.get("/v2/models/multigrasp/ready").await.status, StatusCode::OK);
    oip_error(&server.get("/v2/models/nope").await, 404, "nope");
    oip_error(&server.get("/v2/models/nope/ready").await, 404, "nope");
    oip_error(&server.json("POST", "/v2/models/nope/infer", &json!({"inputs": []})).await, 404, "nope");
}

#[tokio::test]
async fn oip_networks_answer_the_split_plans_scores_in_json_and_binary() {
    let server = loaded(|_| {}).await;
    let m = Model::embedded(&grasplab::classifier::EMBEDDED[0]).unwrap();
    assert_eq!(m.name, "grasp-depth");
    // Two patches, three poses each.
    let patch_len = m.patch_len();
    let patches: Vec<f32> = (0..2 * patch_len).map(|i| ((i * 7919) % 256) as f32).collect();
    let poses: Vec<f32> = (0..2 * 3).flat_map(|i| [60.0 + 15.0 * i as f32, 100.0, 0.3 * i as f32]).collect();
    let want = m.score_batch(&patches, &poses, 3).unwrap();

    let body = json!({"id": "r1", "inputs": [
        {"name": "patches", "datatype": "FP32", "shape": [2, 1, 224, 224], "data": patches},
        {"name": "poses", "datatype": "FP32", "shape": [2, 3, 3], "data": poses},
    ]});
    let r = server.json("POST", "/v2/models/grasp-depth/infer", &body).await;
    assert_eq!(r.json()["id"], "r1");
    assert_eq!(r.json()["model_name"], "grasp-depth");
    let out = outputs(&r);
    let (t, shape, got) = &out["success"];
    assert_eq!((t.as_str(), shape.as_slice()), ("FP32", [2u64, 3].as_slice()));
    assert_eq!(got, &want.iter().map(|&v| v as f64).collect::<Vec<_>>());

    let le = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let (len, body) = binary_infer(
        &[("patches", "FP32", vec![2, 1, 224, 224], le(&patches)), ("poses", "FP32", vec![2, 3, 3], le(&poses))],
        json!({"parameters": {"binary_data_output": true}}),
    );
    let r = post_binary(&server, "/v2/models/grasp-depth/infer", &len, body).await;
    assert_eq!(r.content_type, "application/octet-stream");
    assert_eq!(outputs(&r)["success"].2, want.iter().map(|&v| v as f64).collect::<Vec<_>>());

    // Bad tensors: 400 naming the input.
    let cases = [
        (
            json!({"name": "patches", "datatype": "FP64", "shape": [1, 1, 224, 224], "data": []}),
            "input patches: datatype FP64",
        ),
        (json!({"name": "patches", "datatype": "FP32", "shape": [1, 2, 224, 224], "data": []}), "input patches"),
        (
            json!({"name": "patches", "datatype": "FP32", "shape": [1, 1, 224, 224], "data": [1.0, 2.0]}),
            "input patches: 2 values",
        ),
        (json!({"name": "bogus", "datatype": "FP32", "shape": [1], "data": [1.0]}), "input bogus"),
    ];
    for (input, needle) in cases {
        let r = server.json("POST", "/v2/models/grasp-depth/infer", &json!({"inputs": [input]})).await;
        oip_error(&r, 400, needle);
    }
    let (len, body) = binary_infer(
        &[
            ("patches", "FP32", vec![1, 1, 224, 224], le(&patches[..patch_len])),
            ("poses", "FP32", vec![1, 2, 3], vec![0; 20]),
        ],
        json!({}),
    );
    oip_error(&post_binary(&server, "/v2/models/grasp-depth/infer", &len, body).await, 400, "input poses: 20 bytes");
    let (len, body) = binary_infer(
        &[
            ("patches", "FP32", vec![1, 1, 224, 224], le(&patches[..patch_len])),
            ("poses", "FP32", vec![2, 1, 3], le(&[0.0; 6])),
        ],
        json!({}),
    );
    oip_error(
        &post_binary(&server, "/v2/models/grasp-depth/infer", &len, body).await,
        400,
        "input poses: shape [2, 1, 3]",
    );
    oip_error(
        &post_binary(&server, "/v2/models/grasp-depth/infer", "999999", b"{}".to_vec()).await,
        400,
        "Inference-Header-Content-Length".to_lowercase().as_str(),
    );
    oip_error(
        &server.raw("POST", "/v2/models/grasp-depth/infer", "application/json", b"{not json".to_vec()).await,
        400,
        "malformed",
    );
}

/// The multipart `/multigrasp` grasps and the OIP `multigrasp` model's tensors are the same
/// numbers.
fn assert_same_grasps(multipart: &Value, tensors: &std::collections::BTreeMap<String, (String, Vec<u64>, Vec<f64>)>) {
    let grasps = multipart["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty());
    assert_eq!(tensors["x"].1, vec![grasps.len() as u64]);
    assert_eq!(tensors["position_m"].1, vec![grasps.len() as u64, 3]);
    for (i, g) in grasps.iter().enumerate() {
        for key in ["x", "y", "theta", "depth_m", "width_px", "width_m"] {
            assert_eq!(g[key].as_f64().unwrap(), tensors[key].2[i], "{key} of grasp {i}");
        }
        assert_eq!(g["score"].as_f64().unwrap() as f32, tensors["score"].2[i] as f32, "score of grasp {i}");
        assert_eq!(g["geometry"]["status"] == "clear", tensors["clear"].2[i] == 1.0);
        for k in 0..3 {
            assert_eq!(g["position_m"][k].as_f64().unwrap(), tensors["position_m"].2[3 * i + k]);
        }
    }
}

#[tokio::test]
async fn oip_multigrasp_on_raw_arrays_equals_the_multipart_answer() {
    let server = loaded(|_| {}).await;
    let s = scene(320, 240);
    let (ct, body) = multipart(&frame_parts(&s));
    let want = server.raw("POST", "/multigrasp", &ct, body).await.json();
    let (w, h) = (s.depth.width as usize, s.depth.height as usize);
    let depth: Vec<u8> = s.depth.units.iter().flat_map(|u| u.to_le_bytes()).collect();
    let ir = s.ir.to_gray8();
    let params = json!({"parameters": {"fx": s.fx, "depth_scale": s.depth.scale, "binary_data_output": true}});
    let (len, body) = binary_infer(
        &[("depth", "UINT16", vec![h, w], depth.clone()), ("ir", "UINT8", vec![h, w], ir.clone())],
        params,
    );
    let r = post_binary(&server, "/v2/models/multigrasp/infer", &len, body).await;
    assert_same_grasps(&want, &outputs(&r));

    // JSON tensors, nested rows, some outputs asked for by name (one of them binary).
    let rows = |v: Vec<u64>| -> Vec<Vec<u64>> { v.chunks(w).map(<[u64]>::to_vec).collect() };
    let body = json!({
        "inputs": [
            {"name": "depth", "datatype": "UINT16", "shape": [h, w], "data": rows(s.depth.units.iter().map(|&u| u as u64).collect())},
            {"name": "ir", "datatype": "UINT8", "shape": [h, w], "data": rows(ir.iter().map(|&u| u as u64).collect())},
        ],
        "parameters": {"fx": s.fx, "depth_scale": s.depth.scale, "top_k": 5, "holes": 0.3},
        "outputs": [{"name": "x"}, {"name": "score", "parameters": {"binary_data": true}}],
    });
    let out = outputs(&server.json("POST", "/v2/models/multigrasp/infer", &body).await);
    assert_eq!(out.keys().collect::<Vec<_>>(), ["score", "x"]);
    assert_eq!(out["x"].2.len(), 5);
    assert_eq!(out["x"].2[0], want["grasps"][0]["x"].as_f64().unwrap());

    // Bad input: 400 naming the input or parameter.
    let bad = |inputs: Value, params: Value| json!({"inputs": inputs, "parameters": params});
    let depth_json = json!({"name": "depth", "datatype": "UINT16", "shape": [2, 2], "data": [700, 700, 700, 700]});
    let cases = [
        (bad(json!([depth_json]), json!({})), "input ir is required"),
        (
            bad(json!([{"name": "depth", "datatype": "FP32", "shape": [2, 2], "data": [1, 2, 3, 4]}]), json!({})),
            "input depth: datatype FP32",
        ),
        (
            bad(json!([{"name": "depth", "datatype": "UINT16", "shape": [4], "data": [1, 2, 3, 4]}]), json!({})),
            "input depth: shape [4]",
        ),
        (
            bad(
                json!([depth_json, {"name": "ir", "datatype": "UINT8", "shape": [2, 3], "data": [1, 2, 3, 4, 5, 6]}]),
                json!({}),
            ),
            "input ir: shape [2, 3]",
        ),
        (bad(json!([depth_json]), json!({"model": "grasp-depth", "fx": -1})), "fx"),
        (bad(json!([depth_json]), json!({"model": "grasp-depth", "top_k": 0})), "top_k"),
        (bad(json!([depth_json]), json!({"model": "grasp-depth", "wobble": 1})), "parameter wobble"),
        (bad(json!([depth_json]), json!({"model": "nope"})), "nope"),
    ];
    for (body, needle) in cases {
        oip_error(&server.json("POST", "/v2/models/multigrasp/infer", &body).await, 400, needle);
    }
    let (len, body) = binary_infer(&[("depth", "UINT16", vec![h, w], depth[..depth.len() - 2].to_vec())], json!({}));
    oip_error(&post_binary(&server, "/v2/models/multigrasp/infer", &len, body).await, 400, "input depth");
}

/// A server whose networks run on `url`.
async fn with_backend(url: String) -> Server {
    loaded(move |c| {
        c.backend = Some(url);
        c.backend_timeout = Duration::from_secs(5);
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_remote_backend_gives_the_local_grasps_and_503_or_502_when_it_fails() {
    // The backend is a second process, as deployed (in one process, its inference and the
    // client's blocked network calls would share one rayon pool).
    let dir = tempfile::tempdir().unwrap();
    let (backend, addr, _) = spawn_inference(dir.path());
    let local = loaded(|_| {}).await;
    let remote = with_backend(format!("http://{addr}")).await;
    let list = remote.get("/api/models").await.json();
    assert!(list["models"].as_array().unwrap().iter().all(|m| m["backend"] == format!("http://{addr}")), "{list}");

    let s = scene(320, 240);
    let (ct, body) = multipart(&frame_parts(&s));
    let want = local.raw("POST", "/multigrasp", &ct, body.clone()).await.json();
    let got = remote.raw("POST", "/multigrasp", &ct, body.clone()).await;
    assert_eq!(got.status, StatusCode::OK, "{}", String::from_utf8_lossy(&got.body));
    assert_eq!(got.json()["grasps"], want["grasps"], "remote and local grasps differ");
    // The networks over OIP through the backend, too.
    let mut thesis = frame_parts(&s);
    thesis.push(("method", b"thesis".to_vec()));
    thesis.push(("stride", b"80".to_vec()));
    let (tct, tbody) = multipart(&thesis);
    let t_want = local.raw("POST", "/multigrasp", &tct, tbody.clone()).await.json();
    let t_got = remote.raw("POST", "/multigrasp", &tct, tbody).await.json();
    assert_eq!(t_got["grasps"], t_want["grasps"]);

    // The backend goes down: 503 problem+json, at once (connection refused), never a panic.
    drop(backend);
    let started = Instant::now();
    let p = remote.raw("POST", "/multigrasp", &ct, body.clone()).await.problem(503);
    assert!(p["detail"].as_str().unwrap().contains("unavailable"), "{p}");
    assert!(started.elapsed() < Duration::from_secs(5));

    // A backend that answers garbage: 502.
    let junk = StdListener::bind("127.0.0.1:0").unwrap();
    let junk_addr = junk.local_addr().unwrap();
    std::thread::spawn(move || {
        for stream in junk.incoming().flatten() {
            let mut stream = stream;
            let mut buf = [0u8; 65536];
            // Read the request head, then answer 200 with a body that is not the protocol's.
            let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
            while stream.read(&mut buf).is_ok_and(|n| n > 0) {}
            let _ = stream.write_all(b"HTTP/1.1 200 OK\r\ncontent-length: 9\r\nconnection: close\r\n\r\nnot json!");
        }
    });
    let garbage = with_backend(format!("http://{junk_addr}")).await;
    let p = garbage.raw("POST", "/multigrasp", &ct, body).await.problem(502);
    assert!(p["detail"].as_str().unwrap().contains("answered badly"), "{p}");
}

fn grasplab_in(dir: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_grasplab"));
    c.current_dir(dir).env_remove("GRASPLAB_MODELS");
    c
}

/// A child process, killed and reaped when dropped (also when a test fails).
struct Running(std::process::Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `grasplab serve --role inference` on a free loopback port, run in `dir`, once ready: the
/// process, its address and how long it took from the start to ready.
fn spawn_inference(dir: &Path) -> (Running, String, Duration) {
    let started = Instant::now();
    let mut child = Running(
        grasplab_in(dir)
            .args(["serve", "--role", "inference", "--bind", "127.0.0.1:0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut line = String::new();
    let mut stdout = std::io::BufReader::new(child.0.stdout.take().unwrap());
    std::io::BufRead::read_line(&mut stdout, &mut line).unwrap();
    let addr = line.trim().trim_start_matches("grasplab serving http://").to_string();
    loop {
        if let Some((200, _)) = http_get(&addr, "/v2/health/ready") {
            return (child, addr, started.elapsed());
        }
        assert!(started.elapsed() < Duration::from_secs(30), "not ready after 30 s");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// One `GET` over a fresh connection: the status and the body.
fn http_get(addr: &str, path: &str) -> Option<(u16, String)> {
    let mut stream = TcpStream::connect(addr).ok()?;
    stream.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(stream, "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").ok()?;
    let mut text = String::new();
    stream.read_to_string(&mut text).ok()?;
    let status = text.split(' ').nth(1)?.parse().ok()?;
    Some((status, text.split("\r\n\r\n").nth(1).unwrap_or("").to_string()))
}

#[test]
fn the_binary_works_from_any_folder() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene(160, 120);
    std::fs::write(dir.path().join("d.png"), s.depth.to_png16().unwrap()).unwrap();
    std::fs::write(dir.path().join("i.png"), png_gray8(s.ir.width, s.ir.height, s.ir.to_gray8()).unwrap()).unwrap();
    let out = grasplab_in(dir.path())
        .args(["multigrasp", "--depth", "d.png", "--ir", "i.png", "--json", "--fx"])
        .arg(s.fx.to_string())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["model"], "grasp-ir-depth");

    // export-triton: NAME/1/model.onnx and NAME/config.pbtxt with the dynamic dimensions.
    let out = grasplab_in(dir.path()).args(["export-triton", "--out", "repo"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for (name, c) in [("grasp-depth", 1), ("grasp-ir-depth", 2)] {
        let onnx = std::fs::read(dir.path().join(format!("repo/{name}/1/model.onnx"))).unwrap();
        assert_eq!(onnx, std::fs::read(shipped_dir().join(format!("{name}.onnx"))).unwrap());
        let config = std::fs::read_to_string(dir.path().join(format!("repo/{name}/config.pbtxt"))).unwrap();
        for want in [
            format!("name: \"{name}\""),
            "platform: \"onnxruntime_onnx\"".into(),
            "max_batch_size: 0".into(),
            format!("dims: [ -1, {c}, 224, 224 ]"),
            "dims: [ -1, -1, 3 ]".into(),
            "name: \"success\"".into(),
            "dims: [ -1, -1 ]".into(),
        ] {
            assert!(config.contains(&want), "{want:?} not in {config}");
        }
    }

    // A backend URL this client cannot call fails the start, in one line.
    let out = grasplab_in(dir.path()).args(["serve", "--role", "inference", "--backend", "ftp://x"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.trim().lines().count() == 1 && err.contains("--backend"), "{err}");

    // serve --role inference from the empty folder: ready with the compiled-in models, no data
    // folder made. The time to ready and the memory at rest are printed (test build).
    let (child, addr, ready) = spawn_inference(dir.path());
    std::thread::sleep(Duration::from_millis(500));
    let status = std::fs::read_to_string(format!("/proc/{}/status", child.0.id())).unwrap_or_default();
    let rss = status.lines().find(|l| l.starts_with("VmRSS")).unwrap_or("VmRSS: ?").to_string();
    eprintln!("serve --role inference: ready after {} ms; at rest {rss}", ready.as_millis());
    let (code, body) = http_get(&addr, "/api/models").unwrap();
    assert_eq!(code, 200);
    assert!(body.contains("\"source\":\"embedded\""), "{body}");
    assert_eq!(http_get(&addr, "/api/scenes").unwrap().0, 404);
    drop(child);
    assert!(!dir.path().join("grasplab-data").exists(), "role inference made a data folder");
}
