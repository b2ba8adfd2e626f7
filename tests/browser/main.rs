//! Real-browser tests of the annotator: the real server on a loopback port, headless Debian
//! Chromium through chromedriver, driven with fantoccini and real mouse and key events.
//!
//! `#[ignore]`d in plain `cargo test` (they need `chromium` and `chromium-driver`); `.ci/run`
//! installs both and runs them with `-- --include-ignored`. Screenshots (1280×800) go to
//! `target/screenshots/`.

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use fantoccini::actions::{InputSource, KeyAction, KeyActions, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
use fantoccini::key::Key;
use fantoccini::{Client, ClientBuilder, Locator};
use grasplab::web::{self, AppState, Config};
use serde_json::{Value, json};

/// chromedriver, killed on drop.
struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A running server on a loopback port with one stored scene; returns `(base url, scene id)`.
async fn start_server(dir: &std::path::Path) -> (String, i64, AppState) {
    let state = AppState::open(Config { data: dir.to_path_buf(), ..Config::default() }).unwrap();
    let store = state.store().clone();
    let id = tokio::task::spawn_blocking(move || {
        // A bin-like scene: floor at 700 mm, two 8 px ridges at 670 mm, IR and RGB.
        let (w, h) = (320u32, 240u32);
        let mut units = vec![700u16; (w * h) as usize];
        for y in 40..200 {
            for x in (100..108).chain(200..208) {
                units[(y * w + x) as usize] = 670;
            }
        }
        let depth = grasplab::imaging::DepthImage::new(w, h, units, 0.001);
        let ir = image::GrayImage::from_fn(w, h, |x, y| image::Luma([(60 + (x + y) % 120) as u8]));
        let rgb = image::RgbImage::from_fn(w, h, |x, _| image::Rgb([200, 70 + (x % 50) as u8, 40]));
        let input = grasplab::ingest::SceneInput {
            name: Some("two ridges".into()),
            folder: Some("browser".into()),
            depth: depth.to_png16().unwrap(),
            ir: Some(grasplab::imaging::png_gray8(w, h, ir.into_raw()).unwrap()),
            rgb: Some(grasplab::imaging::png_rgb8(rgb).unwrap()),
            ..Default::default()
        };
        let new = grasplab::ingest::prepare(input, Default::default()).unwrap();
        let id = store.insert_scene(&new).unwrap().id;
        grasplab::ingest::run_ground_truth(&store, id).unwrap();
        id
    })
    .await
    .unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let serving = state.clone();
    tokio::spawn(async move { web::serve(listener, serving, std::future::pending()).await });
    (base, id, state)
}

async fn start_browser(profile: &std::path::Path) -> (Driver, Client) {
    let port = free_port();
    let child = Command::new("chromedriver")
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromedriver (Debian's chromium-driver) must be installed");
    let driver = Driver(child);
    let caps: serde_json::Map<String, Value> = serde_json::from_value(json!({
        "goog:chromeOptions": {
            "binary": "/usr/bin/chromium",
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
                "--window-size=1280,800", format!("--user-data-dir={}", profile.display()),
            ]
        }
    }))
    .unwrap();
    let connector = hyper_util::client::legacy::connect::HttpConnector::new();
    let url = format!("http://127.0.0.1:{port}");
    for _ in 0..100 {
        match ClientBuilder::new(connector.clone()).capabilities(caps.clone()).connect(&url).await {
            Ok(client) => {
                // Size the viewport (not the window) to 1280×800 for the screenshots.
                let chrome = js(
                    &client,
                    "return [window.outerWidth - window.innerWidth, window.outerHeight - window.innerHeight]",
                )
                .await;
                let (dw, dh) = (chrome[0].as_u64().unwrap_or(0) as u32, chrome[1].as_u64().unwrap_or(0) as u32);
                client.set_window_size(1280 + dw, 800 + dh).await.unwrap();
                return (driver, client);
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
    panic!("chromedriver did not start on port {port}");
}

async fn js(c: &Client, script: &str) -> Value {
    c.execute(script, vec![]).await.unwrap_or_else(|e| panic!("{script}: {e}"))
}

/// Waits (bounded) until `script` returns true.
async fn wait_for(c: &Client, script: &str) {
    for _ in 0..100 {
        if js(c, script).await == Value::Bool(true) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("timed out waiting for: {script}");
}

/// Waits until `script` returns true, for at most `secs` seconds (the debug build's inference is slow).
async fn wait_secs(c: &Client, script: &str, secs: u64) {
    let deadline = std::time::Instant::now() + Duration::from_secs(secs);
    while std::time::Instant::now() < deadline {
        if js(c, script).await == Value::Bool(true) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    panic!("timed out after {secs} s waiting for: {script}");
}

async fn labels(c: &Client) -> Vec<Value> {
    js(c, "return window.grasplab.labels()").await.as_array().unwrap().clone()
}

/// Client coordinates of image point `(x, y)` on a view.
async fn client_xy(c: &Client, view: &str, x: f64, y: f64) -> (f64, f64) {
    let p = c
        .execute(
            "return window.grasplab.viewToClient(arguments[0], arguments[1], arguments[2])",
            vec![json!(view), json!(x), json!(y)],
        )
        .await
        .unwrap();
    (p["clientX"].as_f64().unwrap(), p["clientY"].as_f64().unwrap())
}

/// A real drag with the left button, in small steps.
async fn drag(c: &Client, from: (f64, f64), to: (f64, f64), shift: bool) {
    let mut mouse = MouseActions::new("mouse".into())
        .then(PointerAction::MoveTo { duration: None, x: from.0.round(), y: from.1.round() })
        .then(PointerAction::Down { button: MOUSE_BUTTON_LEFT });
    for k in 1..=8 {
        let t = k as f64 / 8.0;
        let (x, y) = (from.0 + (to.0 - from.0) * t, from.1 + (to.1 - from.1) * t);
        mouse =
            mouse.then(PointerAction::MoveTo { duration: Some(Duration::from_millis(20)), x: x.round(), y: y.round() });
    }
    mouse = mouse.then(PointerAction::Up { button: MOUSE_BUTTON_LEFT });
    if shift {
        let shift_key: char = Key::Shift.into();
        let keys = KeyActions::new("keys".into()).then(KeyAction::Down { value: shift_key });
        let mut keys = keys;
        for _ in 0..10 {
            keys = keys.then(KeyAction::Pause { duration: Duration::from_millis(20) });
        }
        let keys = keys.then(KeyAction::Up { value: shift_key });
        let seqs: Vec<fantoccini::actions::ActionSequence> = vec![keys.into(), mouse.into()];
        c.perform_actions(fantoccini::actions::Actions::from(seqs)).await.unwrap();
    } else {
        c.perform_actions(mouse).await.unwrap();
    }
}

async fn press(c: &Client, keys: &[char]) {
    let mut seq = KeyActions::new("keys".into());
    for &k in keys {
        seq = seq.then(KeyAction::Down { value: k });
    }
    for &k in keys.iter().rev() {
        seq = seq.then(KeyAction::Up { value: k });
    }
    c.perform_actions(seq).await.unwrap();
}

async fn screenshot(c: &Client, name: &str) {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("../screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(name), c.screenshot().await.unwrap()).unwrap();
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// The greenest canvas pixel near image point `(x, y)` in each view, as `[r, g, b]`.
async fn view_pixels(c: &Client, x: f64, y: f64) -> Value {
    let script = "const out = {};
        for (const v of ['ir', 'depth', 'rgb', 'gt']) {
          const cv = document.querySelector(`canvas[data-view=\"${v}\"]`);
          const p = window.grasplab.viewToClient(v, arguments[0], arguments[1]);
          const r = cv.getBoundingClientRect();
          const sx = cv.width / r.width, sy = cv.height / r.height;
          const cx = Math.round((p.clientX - r.left) * sx), cy = Math.round((p.clientY - r.top) * sy);
          const d = cv.getContext('2d').getImageData(cx - 2, cy - 2, 5, 5).data;
          // The greenest pixel of the 5x5 neighbourhood: the outline is 2.5 px wide and anti-aliased.
          let best = [0, 0, 0];
          for (let i = 0; i < d.length; i += 4) {
            if (d[i + 1] - Math.max(d[i], d[i + 2]) > best[1] - Math.max(best[0], best[2])) best = [d[i], d[i + 1], d[i + 2]];
          }
          out[v] = best;
        }
        return out;";
    c.execute(script, vec![json!(x), json!(y)]).await.unwrap()
}

#[tokio::test]
#[ignore = "needs chromium and chromium-driver (run by .ci/run)"]
async fn annotate_save_reload_and_survive_a_conflict() {
    let data = tempfile::tempdir().unwrap();
    let profile = tempfile::tempdir().unwrap();
    let (base, id, state) = start_server(data.path()).await;
    let (_driver, c) = start_browser(profile.path()).await;

    c.goto(&format!("{base}/")).await.unwrap();
    let item = c.wait().for_element(Locator::Css(&format!("[data-scene-id=\"{id}\"]"))).await.unwrap();
    item.click().await.unwrap();
    wait_for(&c, &format!("return window.grasplab.scene() !== null && window.grasplab.scene().id === {id}")).await;
    js(&c, &format!("return window.grasplab.selectScene({id})")).await;
    assert_eq!(js(&c, "return window.grasplab.scene()").await, json!({"id": id, "width": 320, "height": 240}));
    assert!(labels(&c).await.is_empty());

    // Add a positive with the toolbar and a negative with the key "2".
    c.find(Locator::Css("[data-action=\"add-positive\"]")).await.unwrap().click().await.unwrap();
    press(&c, &['2']).await;
    let ls = labels(&c).await;
    assert_eq!(ls.len(), 2, "{ls:?}");
    assert_eq!(ls[0]["class"], "positive");
    assert_eq!(ls[1]["class"], "negative");

    // Move the negative off the positive: both start at the view's centre.
    let neg = ls[1].clone();
    let (cx, cy) = (neg["center"][0].as_f64().unwrap(), neg["center"][1].as_f64().unwrap());
    let from = client_xy(&c, "ir", cx, cy).await;
    let to = client_xy(&c, "depth", cx - 80.0, cy + 60.0).await;
    let to_ir = client_xy(&c, "ir", cx - 80.0, cy + 60.0).await;
    // The drag happens on the IR view; `to` on the depth view only checks the views share a transform.
    assert!(to != to_ir);
    drag(&c, from, to_ir, false).await;
    let ls = labels(&c).await;
    let moved = &ls[1];
    assert!(close(moved["center"][0].as_f64().unwrap(), cx - 80.0, 1.5), "{moved}");
    assert!(close(moved["center"][1].as_f64().unwrap(), cy + 60.0, 1.5), "{moved}");
    assert!(close(moved["width"].as_f64().unwrap(), neg["width"].as_f64().unwrap(), 1e-6));

    // Select the positive (click its centre) and resize it by its corner 2; corner 0 stays.
    let pos = ls[0].clone();
    let (pcx, pcy) = (pos["center"][0].as_f64().unwrap(), pos["center"][1].as_f64().unwrap());
    let centre = client_xy(&c, "gt", pcx, pcy).await;
    drag(&c, centre, centre, false).await;
    assert_eq!(js(&c, "return window.grasplab.selected()").await, 0);
    let p2 = (pos["points"][2][0].as_f64().unwrap(), pos["points"][2][1].as_f64().unwrap());
    let corner = client_xy(&c, "gt", p2.0, p2.1).await;
    let corner_to = client_xy(&c, "gt", p2.0 + 10.0, p2.1 + 6.0).await;
    drag(&c, corner, corner_to, false).await;
    let resized = labels(&c).await[0].clone();
    assert!(close(resized["width"].as_f64().unwrap(), pos["width"].as_f64().unwrap() + 10.0, 1.5), "{resized}");
    assert!(close(resized["height"].as_f64().unwrap(), pos["height"].as_f64().unwrap() + 6.0, 1.5), "{resized}");
    assert!(close(resized["points"][0][0].as_f64().unwrap(), pos["points"][0][0].as_f64().unwrap(), 0.5));
    assert!(close(resized["points"][0][1].as_f64().unwrap(), pos["points"][0][1].as_f64().unwrap(), 0.5));

    // Rotate with the knob above the top edge, Shift held: the angle snaps to 15°.
    let r = &resized;
    let (m0, m1) = (
        (r["points"][0][0].as_f64().unwrap() + r["points"][1][0].as_f64().unwrap()) / 2.0,
        (r["points"][0][1].as_f64().unwrap() + r["points"][1][1].as_f64().unwrap()) / 2.0,
    );
    let (rcx, rcy) = (r["center"][0].as_f64().unwrap(), r["center"][1].as_f64().unwrap());
    let mid = client_xy(&c, "rgb", m0, m1).await;
    let ctr = client_xy(&c, "rgb", rcx, rcy).await;
    let n = ((mid.0 - ctr.0), (mid.1 - ctr.1));
    let len = n.0.hypot(n.1);
    let knob = (mid.0 + n.0 / len * 24.0, mid.1 + n.1 / len * 24.0);
    // Swing the knob about the centre by about +40°.
    let a = 40f64.to_radians();
    let (kx, ky) = (knob.0 - ctr.0, knob.1 - ctr.1);
    let knob_to = (ctr.0 + kx * a.cos() - ky * a.sin(), ctr.1 + kx * a.sin() + ky * a.cos());
    drag(&c, knob, knob_to, true).await;
    let rotated = labels(&c).await[0].clone();
    let deg = rotated["angle"].as_f64().unwrap().to_degrees();
    let before = resized["angle"].as_f64().unwrap().to_degrees();
    assert!(close((deg / 15.0).round() * 15.0, deg, 0.01), "snapped to 15°: {deg}");
    assert!(close(deg - before, 45.0, 0.01) || close(deg - before, 30.0, 0.01), "rotated by {}", deg - before);
    assert!(close(rotated["center"][0].as_f64().unwrap(), rcx, 0.5));

    // All four views show the label's outline at the same image point.
    let e = &rotated["points"];
    // A third of the way along edge 1→2: away from the corner and edge handles.
    let (ex, ey) = (
        e[1][0].as_f64().unwrap() + (e[2][0].as_f64().unwrap() - e[1][0].as_f64().unwrap()) / 3.0,
        e[1][1].as_f64().unwrap() + (e[2][1].as_f64().unwrap() - e[1][1].as_f64().unwrap()) / 3.0,
    );
    let px = view_pixels(&c, ex, ey).await;
    for v in ["ir", "depth", "rgb", "gt"] {
        let [r, g, b] = [0, 1, 2].map(|i| px[v][i].as_i64().unwrap());
        assert!(g > 150 && g > r + 60 && g > b + 60, "{v} shows no green outline at the edge: {px}");
    }
    screenshot(&c, "annotator-labels.png").await;

    // Save with the button, then the store holds exactly the page's labels.
    c.find(Locator::Css("[data-action=\"save\"]")).await.unwrap().click().await.unwrap();
    wait_for(&c, "return document.getElementById('save-state').textContent.trim() === 'saved'").await;
    let page_labels = labels(&c).await;
    let (version, stored) = state.store().labels(id).unwrap();
    assert!(version >= 1);
    assert_eq!(stored.len(), 2);
    for ((_, s), p) in stored.iter().zip(&page_labels) {
        assert_eq!(s.class.as_str(), p["class"]);
        for k in 0..4 {
            for d in 0..2 {
                assert!(close(s.rect.points[k][d], p["points"][k][d].as_f64().unwrap(), 1e-6));
            }
        }
    }

    // Reload: the labels come back from the server.
    c.goto(&format!("{base}/#scene={id}")).await.unwrap();
    wait_for(&c, "return !!window.grasplab && window.grasplab.scene() !== null").await;
    js(&c, &format!("return window.grasplab.selectScene({id})")).await;
    wait_for(&c, "return window.grasplab.labels().length === 2").await;
    let reloaded = labels(&c).await;
    for (a, b) in reloaded.iter().zip(&page_labels) {
        assert_eq!(a["class"], b["class"]);
        assert!(close(a["center"][0].as_f64().unwrap(), b["center"][0].as_f64().unwrap(), 1e-6));
    }

    // A second client saves in between: the page's next save gets 409 and keeps its work.
    let v = state.store().labels(id).unwrap().0;
    state.store().replace_labels(id, v, &[]).unwrap();
    c.find(Locator::Css("[data-action=\"add-negative\"]")).await.unwrap().click().await.unwrap();
    press(&c, &[Key::Control.into(), 's']).await;
    wait_for(&c, "return document.getElementById('save-state').textContent.trim() === 'conflict'").await;
    assert_eq!(labels(&c).await.len(), 3, "the page keeps its own labels");
    let banner = c.find(Locator::Id("conflict")).await.unwrap();
    assert!(banner.is_displayed().await.unwrap());
    screenshot(&c, "annotator-conflict.png").await;
    assert!(state.store().labels(id).unwrap().1.is_empty(), "no silent overwrite of the other save");
    c.find(Locator::Css("[data-action=\"conflict-keep\"]")).await.unwrap().click().await.unwrap();
    wait_for(&c, "return document.getElementById('save-state').textContent.trim() === 'saved'").await;
    let (v2, stored) = state.store().labels(id).unwrap();
    assert_eq!(v2, v + 2);
    assert_eq!(stored.len(), 3);

    // Undo and redo with the keyboard.
    press(&c, &[Key::Control.into(), 'z']).await;
    assert_eq!(labels(&c).await.len(), 2);
    press(&c, &[Key::Control.into(), Key::Shift.into(), 'z']).await;
    assert_eq!(labels(&c).await.len(), 3);
    c.close().await.unwrap();
}

#[tokio::test]
#[ignore = "needs chromium and chromium-driver (run by .ci/run)"]
async fn predict_then_accept_a_proposal_and_show_its_live_score() {
    let data = tempfile::tempdir().unwrap();
    let profile = tempfile::tempdir().unwrap();
    // The real models folder and the demo scenes, which render in the background after start, as do the models.
    let config = Config { data: data.path().to_path_buf(), ..Config::default() };
    let state = AppState::open_seeded(config, Some(std::sync::Arc::new(grasplab::demo::Demo))).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let serving = state.clone();
    tokio::spawn(async move { web::serve(listener, serving, std::future::pending()).await });
    let (_driver, c) = start_browser(profile.path()).await;

    c.goto(&format!("{base}/")).await.unwrap();
    wait_secs(&c, "return fetch('/readyz').then((r) => r.status === 200)", 120).await;
    let demo = "fetch('/api/scenes').then((r) => r.json()).then((d) => d.folders.find((f) => f.name === 'demo'))";
    wait_secs(&c, &format!("return {demo}.then((f) => !!f && f.scenes.length > 0)"), 120).await;
    let id = js(&c, &format!("return {demo}.then((f) => f.scenes[0].id)")).await.as_i64().unwrap();
    c.goto(&format!("{base}/")).await.unwrap(); // the tree as it is now
    let item = c.wait().for_element(Locator::Css(&format!("[data-scene-id=\"{id}\"]"))).await.unwrap();
    item.click().await.unwrap();
    wait_for(&c, &format!("return window.grasplab.scene() !== null && window.grasplab.scene().id === {id}")).await;
    js(&c, &format!("return window.grasplab.selectScene({id})")).await;
    // The model list fills in the background; a demo scene has IR, so the default model applies.
    wait_secs(&c, "return window.grasplab.model() === 'grasp-ir-depth'", 30).await;
    let n0 = labels(&c).await.len();

    // Predict: the button is disabled while the request is in flight, then the proposals are drawn.
    let predict = c.find(Locator::Css("[data-action=\"predict\"]")).await.unwrap();
    assert!(predict.is_enabled().await.unwrap());
    predict.click().await.unwrap();
    let busy = js(
        &c,
        "return document.querySelector('[data-action=\"predict\"]').disabled
            || document.getElementById('views').dataset.proposals !== '0'",
    )
    .await;
    assert_eq!(busy, json!(true), "Predict stays disabled while it runs");
    wait_secs(&c, "return !document.querySelector('[data-action=\"predict\"]').disabled", 60).await;
    let status = js(&c, "return document.getElementById('status-text').textContent").await;
    let status = status.as_str().unwrap().to_string();
    let proposals = js(&c, "return window.grasplab.proposals()").await.as_array().unwrap().clone();
    assert!(!proposals.is_empty(), "no proposals drawn: {status}");
    let shown = js(&c, "return document.getElementById('views').dataset.proposals").await;
    assert_eq!(shown, json!(proposals.len().to_string()));
    let prefix = format!("{} grasp{} in ", proposals.len(), if proposals.len() == 1 { "" } else { "s" });
    assert!(status.starts_with(&prefix) && status.contains(" ms (grasp-ir-depth)"), "{status}");

    // Click the best proposal's line, a little off its centre (on the way to a plate): it becomes a label.
    let g = &proposals[0];
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
    let (theta, width_px) = (f(g, "theta"), f(g, "width_px"));
    let at = (f(g, "x") + 0.6 * width_px * theta.cos(), f(g, "y") + 0.6 * width_px * theta.sin());
    let p = client_xy(&c, "depth", at.0, at.1).await;
    drag(&c, p, p, false).await;
    let after = js(&c, "return window.grasplab.proposals()").await.as_array().unwrap().clone();
    let taken: Vec<&Value> = proposals.iter().filter(|q| !after.contains(q)).collect();
    assert_eq!(taken.len(), 1, "one proposal taken: {taken:?}");
    let taken = taken[0].clone();
    let ls = labels(&c).await;
    assert_eq!(ls.len(), n0 + 1, "{ls:?}");
    let label = &ls[n0];
    assert_eq!(label["class"], "positive");
    assert!(close(label["center"][0].as_f64().unwrap(), f(&taken, "x"), 1e-6), "{label} vs {taken}");
    assert!(close(label["center"][1].as_f64().unwrap(), f(&taken, "y"), 1e-6), "{label} vs {taken}");
    assert_eq!(js(&c, "return window.grasplab.selected()").await, json!(n0));

    // The live score of the selected (new) label appears in the info panel.
    wait_secs(
        &c,
        "return /^model: [01]\\.\\d\\d \\(grasp-ir-depth\\)$/.test(document.getElementById('info-score').textContent)",
        60,
    )
    .await;
    screenshot(&c, "predict.png").await;

    // It autosaves like a drawn label, and the server reads the proposal's orientation back from the corners.
    wait_for(&c, "return document.getElementById('save-state').textContent.trim() === 'saved'").await;
    let (_, stored) = state.store().labels(id).unwrap();
    assert_eq!(stored.len(), n0 + 1);
    let rect = &stored[n0].1.rect;
    let d = grasplab::geometry::angle_diff(rect.grasp_orientation(), f(&taken, "theta"));
    assert!(d < 1e-6, "grasp orientation {} vs the proposal's {}", rect.grasp_orientation(), f(&taken, "theta"));
    let (long, short) = (rect.width().max(rect.height()), rect.width().min(rect.height()));
    let w = f(&taken, "width_px");
    assert!(close(long, 2.0 * w, 1e-6) && close(short, w, 1e-6), "{long} × {short} for width_px {w}");

    // One undo step per accepted proposal.
    press(&c, &[Key::Control.into(), 'z']).await;
    assert_eq!(labels(&c).await.len(), n0);
    press(&c, &[Key::Control.into(), Key::Shift.into(), 'z']).await;
    assert_eq!(labels(&c).await.len(), n0 + 1);

    c.find(Locator::Css("[data-action=\"clear-proposals\"]")).await.unwrap().click().await.unwrap();
    assert_eq!(js(&c, "return document.getElementById('views').dataset.proposals").await, json!("0"));
    assert!(js(&c, "return window.grasplab.proposals()").await.as_array().unwrap().is_empty());
    c.close().await.unwrap();
}
