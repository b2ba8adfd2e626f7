//! Real-browser tests of the annotator: the real server on a loopback port, headless Debian
//! Chromium through chromedriver, driven with fantoccini and real mouse and key events.
//!
//! `#[ignore]`d in plain `cargo test` (they need `chromium` and `chromium-driver`); `.ci/run`
//! installs both and runs them with `-- --include-ignored`. Screenshots (1280×800) go to
//! `$TMPDIR/shots/` (`/tmp/shots/` on Linux).

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use fantoccini::actions::{
    InputSource, KeyAction, KeyActions, MOUSE_BUTTON_LEFT, MOUSE_BUTTON_MIDDLE, MouseActions, PointerAction,
};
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

/// A bin-like scene: floor at 700 mm, two 8 px ridges at 670 mm, IR and RGB.
fn ridge_scene(name: &str, folder: &str, w: u32, h: u32) -> grasplab::ingest::SceneInput {
    let mut units = vec![700u16; (w * h) as usize];
    for y in h / 6..h * 5 / 6 {
        for x in (w * 5 / 16..w * 5 / 16 + 8).chain(w * 5 / 8..w * 5 / 8 + 8) {
            units[(y * w + x) as usize] = 670;
        }
    }
    let depth = grasplab::imaging::DepthImage::new(w, h, units, 0.001);
    let ir = image::GrayImage::from_fn(w, h, |x, y| image::Luma([(60 + (x + y) % 120) as u8]));
    let rgb = image::RgbImage::from_fn(w, h, |x, _| image::Rgb([200, 70 + (x % 50) as u8, 40]));
    grasplab::ingest::SceneInput {
        name: Some(name.into()),
        folder: Some(folder.into()),
        depth: depth.to_png16().unwrap(),
        ir: Some(grasplab::imaging::png_gray8(w, h, ir.into_raw()).unwrap()),
        rgb: Some(grasplab::imaging::png_rgb8(rgb).unwrap()),
        ..Default::default()
    }
}

/// A running server on a loopback port with the scenes `(name, folder, width, height)`, ground
/// truth computed; returns `(base url, scene ids, state)`.
async fn start_server_with(dir: &std::path::Path, scenes: &[(&str, &str, u32, u32)]) -> (String, Vec<i64>, AppState) {
    let state = AppState::open(Config { data: dir.to_path_buf(), ..Config::default() }).unwrap();
    let store = state.store().clone();
    let scenes: Vec<(String, String, u32, u32)> =
        scenes.iter().map(|&(n, f, w, h)| (n.to_string(), f.to_string(), w, h)).collect();
    let ids = tokio::task::spawn_blocking(move || {
        let mut ids = vec![];
        for (name, folder, w, h) in &scenes {
            let new = grasplab::ingest::prepare(ridge_scene(name, folder, *w, *h), Default::default()).unwrap();
            let id = store.insert_scene(&new).unwrap().id;
            grasplab::ingest::run_ground_truth(&store, id).unwrap();
            ids.push(id);
        }
        ids
    })
    .await
    .unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let serving = state.clone();
    tokio::spawn(async move { web::serve(listener, serving, std::future::pending()).await });
    (base, ids, state)
}

/// A running server on a loopback port with one stored 320×240 scene; returns `(base url, scene id)`.
async fn start_server(dir: &std::path::Path) -> (String, i64, AppState) {
    let (base, ids, state) = start_server_with(dir, &[("two ridges", "browser", 320, 240)]).await;
    (base, ids[0], state)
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

/// A real drag with the left button, in small steps, Shift held if `shift`.
async fn drag(c: &Client, from: (f64, f64), to: (f64, f64), shift: bool) {
    drag_holding(c, from, to, if shift { Some(Key::Shift.into()) } else { None }).await;
}

/// A real drag with the left button, in small steps, `key` held throughout if given.
async fn drag_holding(c: &Client, from: (f64, f64), to: (f64, f64), key: Option<char>) {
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
    if let Some(shift_key) = key {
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

/// Types `text` key by key (each key down, then up), as a person would.
async fn type_text(c: &Client, text: &str) {
    let mut seq = KeyActions::new("keys".into());
    for k in text.chars() {
        seq = seq.then(KeyAction::Down { value: k }).then(KeyAction::Up { value: k });
    }
    c.perform_actions(seq).await.unwrap();
}

/// Moves the real pointer to client point `at` (a hover), in a few steps from `from`.
async fn hover(c: &Client, from: (f64, f64), at: (f64, f64)) {
    let mut mouse = MouseActions::new("mouse".into());
    for k in 0..=4 {
        let t = k as f64 / 4.0;
        let (x, y) = (from.0 + (at.0 - from.0) * t, from.1 + (at.1 - from.1) * t);
        mouse =
            mouse.then(PointerAction::MoveTo { duration: Some(Duration::from_millis(20)), x: x.round(), y: y.round() });
    }
    c.perform_actions(mouse).await.unwrap();
}

/// The page's text of an element.
async fn text_of(c: &Client, css: &str) -> String {
    c.find(Locator::Css(css)).await.unwrap().text().await.unwrap()
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// A label's long and short sides and grasp θ (perpendicular to the longest edge, SPEC §4), in
/// [0, π), from its API shape.
fn grasp_of(label: &Value) -> (f64, f64, f64) {
    let p = |k: usize, d: usize| num(&label["points"][k][d]);
    let e0 = (p(1, 0) - p(0, 0), p(1, 1) - p(0, 1));
    let e1 = (p(2, 0) - p(1, 0), p(2, 1) - p(1, 1));
    let (l0, l1) = (e0.0.hypot(e0.1), e1.0.hypot(e1.1));
    let long = if l0 >= l1 { e0 } else { e1 };
    let theta = grasplab::geometry::normalize_angle(long.1.atan2(long.0) + std::f64::consts::FRAC_PI_2);
    (l0.max(l1), l0.min(l1), theta)
}

/// Stores a label on scene `id` through the store, as another client would have saved it.
fn store_label(state: &AppState, id: i64, class: grasplab::labels::LabelClass, points: [[f64; 2]; 4]) {
    let scene = state.store().scene(id).unwrap();
    let label = grasplab::labels::validate(class, points, scene.width, scene.height).unwrap();
    let (v, mut old) = state.store().labels(id).unwrap();
    let mut all: Vec<grasplab::labels::Label> = old.drain(..).map(|(_, l)| l).collect();
    all.push(label);
    state.store().replace_labels(id, v, &all).unwrap();
}

/// Waits until the page shows scene `id`, loaded.
async fn wait_scene(c: &Client, id: i64) {
    wait_for(
        c,
        &format!(
            "return window.grasplab.scene() !== null && window.grasplab.scene().id === {id}
                && document.getElementById('status-text').textContent.startsWith('Loaded')"
        ),
    )
    .await;
}

async fn screenshot(c: &Client, name: &str) {
    let dir = std::env::temp_dir().join("shots");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(name), c.screenshot().await.unwrap()).unwrap();
}

/// The IR view's box on the page, `[left, top, width, height]`.
const VIEW_BOX: &str = "const r = document.querySelector('canvas[data-view=\"ir\"]').getBoundingClientRect();
    return [r.left, r.top, r.width, r.height];";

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
    let views_before = js(&c, VIEW_BOX).await;
    let v = state.store().labels(id).unwrap().0;
    state.store().replace_labels(id, v, &[]).unwrap();
    c.find(Locator::Css("[data-action=\"add-negative\"]")).await.unwrap().click().await.unwrap();
    press(&c, &[Key::Control.into(), 's']).await;
    wait_for(&c, "return document.getElementById('save-state').textContent.trim() === 'conflict'").await;
    assert_eq!(labels(&c).await.len(), 3, "the page keeps its own labels");
    let banner = c.find(Locator::Id("conflict")).await.unwrap();
    assert!(banner.is_displayed().await.unwrap());
    // The banner floats over the views: they keep their size and place.
    assert_eq!(js(&c, VIEW_BOX).await, views_before);
    let keep = text_of(&c, "[data-action=\"conflict-keep\"]").await;
    assert!(keep.contains("overwrite"), "“Keep mine” must say it overwrites theirs: {keep:?}");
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

    // Hover a proposal's line, a little off its centre (on the way to a plate): the tip shows
    // its score. Then click it there: it becomes a label.
    // The one scored least like a sure thing (nearest 0.5), so that two equal scores mean something.
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
    let g =
        proposals.iter().min_by(|a, b| (f(a, "score") - 0.5).abs().total_cmp(&(f(b, "score") - 0.5).abs())).unwrap();
    let (theta, width_px) = (f(g, "theta"), f(g, "width_px"));
    let at = (f(g, "x") + 0.6 * width_px * theta.cos(), f(g, "y") + 0.6 * width_px * theta.sin());
    let p = client_xy(&c, "depth", at.0, at.1).await;
    hover(&c, (p.0 - 40.0, p.1 - 30.0), p).await;
    let tip = text_of(&c, "#hover-tip").await;
    let shown_score = tip.strip_prefix("score ").and_then(|t| t.split(' ').next()).unwrap_or_default().to_string();
    assert!(shown_score.len() == 4 && shown_score.parse::<f64>().is_ok(), "hover tip: {tip:?}");
    screenshot(&c, "predict-hover.png").await;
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

    // The live score of the selected (new) label appears in the info panel, and it is the score the
    // hover showed for the proposal: one number for one pose.
    wait_secs(
        &c,
        "return /^model: [01]\\.\\d\\d \\(grasp-ir-depth\\)$/.test(document.getElementById('info-score').textContent)",
        60,
    )
    .await;
    let live = text_of(&c, "#info-score").await;
    assert!(
        (f(&taken, "score") * 100.0).round() / 100.0 == shown_score.parse::<f64>().unwrap(),
        "the tip shows {shown_score}, the proposal says {}",
        f(&taken, "score")
    );
    assert_eq!(live, format!("model: {shown_score} (grasp-ir-depth)"), "hover said {shown_score}");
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

    // Predict again: the grasp just labelled is not proposed again.
    press(&c, &['p']).await;
    wait_secs(&c, "return document.getElementById('views').dataset.proposals !== '0' || /^0 grasps/.test(document.getElementById('status-text').textContent)", 60).await;
    wait_secs(&c, "return !document.querySelector('[data-action=\"predict\"]').disabled", 60).await;
    let again = js(&c, "return window.grasplab.proposals()").await.as_array().unwrap().clone();
    let same = |q: &Value| close(f(q, "x"), f(&taken, "x"), 1e-9) && close(f(q, "y"), f(&taken, "y"), 1e-9);
    assert!(!again.iter().any(same), "the labelled proposal came back: {taken}");

    // Accept all is one step: one Ctrl+Z takes every accepted label back.
    assert!(!again.is_empty(), "Predict found nothing new to accept");
    {
        let n1 = labels(&c).await.len();
        c.find(Locator::Css("[data-action=\"accept-proposals\"]")).await.unwrap().click().await.unwrap();
        assert_eq!(labels(&c).await.len(), n1 + again.len());
        press(&c, &[Key::Control.into(), 'z']).await;
        assert_eq!(labels(&c).await.len(), n1, "one Ctrl+Z undoes Accept all");
        press(&c, &[Key::Control.into(), Key::Shift.into(), 'z']).await;
        assert_eq!(labels(&c).await.len(), n1 + again.len());
    }
    c.close().await.unwrap();
}

/// Issue #15 on 640×480 scenes at 1280×800: a centre drag moves a 16×4 label at the fit zoom and
/// at 190 %; a drag on empty image draws a grasp along the dragged axis with the default plate
/// width; a drag off the image leaves the label inside and the next save succeeds; Enter in the
/// info panel hands the keys back (Ctrl+Z undoes the label edit); Tab cycles labels; the zoom
/// keys; editing marks the scene in progress; next/previous scene, Done & next and the tree's
/// arrows by key; the folder's "n/m done"; the amber ground truth and the favicon.
#[tokio::test]
#[ignore = "needs chromium and chromium-driver (run by .ci/run)"]
async fn grab_draw_clamp_and_walk_scenes_by_key() {
    use grasplab::labels::LabelClass;
    let data = tempfile::tempdir().unwrap();
    let profile = tempfile::tempdir().unwrap();
    let scenes = [("bin-a", "bin", 640, 480), ("bin-b", "bin", 640, 480), ("bin-c", "bin", 640, 480)];
    let (base, ids, state) = start_server_with(data.path(), &scenes).await;
    let (a, b, c3) = (ids[0], ids[1], ids[2]);
    // The demo's positives are 16×4: one of those, axis-aligned, in the middle.
    store_label(&state, a, LabelClass::Positive, [[312.0, 238.0], [328.0, 238.0], [328.0, 242.0], [312.0, 242.0]]);
    let (_driver, c) = start_browser(profile.path()).await;
    c.goto(&format!("{base}/#scene={a}")).await.unwrap();
    wait_scene(&c, a).await;
    assert_eq!(labels(&c).await.len(), 1);
    let fit = num(&js(&c, "return window.grasplab.viewport().scale").await);
    assert!(fit > 0.4 && fit < 1.0, "the fit zoom of a 640×480 scene at 1280×800: {fit}");
    assert_eq!(text_of(&c, "#zoom").await, format!("{}%", (fit * 100.0).round()));

    // 1. A centre drag at the fit zoom moves the 16×4 label (and selects it); its size stays.
    let centre = |l: &Value| (num(&l["center"][0]), num(&l["center"][1]));
    let (x0, y0) = centre(&labels(&c).await[0]);
    let from = client_xy(&c, "ir", x0, y0).await;
    let to = client_xy(&c, "ir", x0 + 30.0, y0 + 20.0).await;
    drag(&c, from, to, false).await;
    let l = labels(&c).await[0].clone();
    let tol = 1.0 / fit + 0.1; // both ends land on whole client pixels
    assert!(close(centre(&l).0, x0 + 30.0, tol) && close(centre(&l).1, y0 + 20.0, tol), "{l}");
    assert!(close(num(&l["width"]), 16.0, 1e-6) && close(num(&l["height"]), 4.0, 1e-6), "resized: {l}");
    assert_eq!(js(&c, "return window.grasplab.selected()").await, json!(0));
    // Editing an unlabeled scene marks it in progress.
    wait_for(&c, "return window.grasplab.status() === 'in_progress'").await;

    // …and at 190 %, where the issue found 37 of 385 grab points moving.
    let (x1, y1) = centre(&l);
    js(&c, &format!("return window.grasplab.zoomTo(1.9, {x1}, {y1})")).await;
    assert_eq!(text_of(&c, "#zoom").await, "190%");
    let from = client_xy(&c, "depth", x1, y1).await;
    let to = client_xy(&c, "depth", x1 - 10.0, y1 + 5.0).await;
    drag(&c, from, to, false).await;
    let l = labels(&c).await[0].clone();
    assert!(close(centre(&l).0, x1 - 10.0, 0.6) && close(centre(&l).1, y1 + 5.0, 0.6), "{l}");
    assert!(close(num(&l["width"]), 16.0, 1e-6) && close(num(&l["height"]), 4.0, 1e-6), "resized: {l}");
    screenshot(&c, "small-label-190.png").await;
    // Alt+drag from its corner handle (just outside the corner) moves it rather than resizing it.
    let (x2, y2) = centre(&l);
    let p2 = (num(&l["points"][2][0]), num(&l["points"][2][1]));
    let on = client_xy(&c, "depth", p2.0, p2.1).await;
    let handle = (on.0 + 3.0, on.1 + 3.0);
    let to = (handle.0 + 19.0, handle.1);
    drag_holding(&c, handle, to, Some(Key::Alt.into())).await;
    let l = labels(&c).await[0].clone();
    assert!(close(num(&l["width"]), 16.0, 1e-6) && close(num(&l["height"]), 4.0, 1e-6), "Alt resized: {l}");
    assert!(close(centre(&l).0, x2 + 10.0, 0.6) && close(centre(&l).1, y2, 0.6), "{l}");

    // Zoom keys: 0 fits, + and − step by 1.25 about the view's middle.
    press(&c, &['0']).await;
    assert!(close(num(&js(&c, "return window.grasplab.viewport().scale").await), fit, 1e-9));
    press(&c, &['+']).await;
    assert!(close(num(&js(&c, "return window.grasplab.viewport().scale").await), fit * 1.25, 1e-9));
    press(&c, &['-']).await;
    assert!(close(num(&js(&c, "return window.grasplab.viewport().scale").await), fit, 1e-9));

    // Space+drag pans (all views) and draws nothing.
    let vp0 = js(&c, "return window.grasplab.viewport()").await;
    let from = client_xy(&c, "ir", 500.0, 400.0).await;
    drag_holding(&c, from, (from.0 + 60.0, from.1 - 40.0), Some(' ')).await;
    let vp1 = js(&c, "return window.grasplab.viewport()").await;
    assert!(close(num(&vp1["tx"]) - num(&vp0["tx"]), 60.0, 1.0), "{vp0} → {vp1}");
    assert!(close(num(&vp1["ty"]) - num(&vp0["ty"]), -40.0, 1.0), "{vp0} → {vp1}");
    assert_eq!(labels(&c).await.len(), 1, "Space+drag drew a label");
    // So does the middle button.
    let mid = MouseActions::new("mouse".into())
        .then(PointerAction::MoveTo { duration: None, x: from.0.round(), y: from.1.round() })
        .then(PointerAction::Down { button: MOUSE_BUTTON_MIDDLE })
        .then(PointerAction::MoveTo {
            duration: Some(Duration::from_millis(60)),
            x: from.0.round() - 30.0,
            y: from.1.round(),
        })
        .then(PointerAction::Up { button: MOUSE_BUTTON_MIDDLE });
    c.perform_actions(mid).await.unwrap();
    let vp2 = js(&c, "return window.grasplab.viewport()").await;
    assert!(close(num(&vp2["tx"]) - num(&vp1["tx"]), -30.0, 1.0), "{vp1} → {vp2}");
    assert_eq!(labels(&c).await.len(), 1, "the middle button drew a label");
    press(&c, &['0']).await;

    // 2. A drag on empty image draws a positive along the dragged closing axis, default plates.
    let (gx, gy, len, dir) = (150.0, 350.0, 20.0f64, 30f64.to_radians());
    let from = client_xy(&c, "ir", gx, gy).await;
    let to = client_xy(&c, "ir", gx + len * dir.cos(), gy + len * dir.sin()).await;
    drag(&c, from, to, false).await;
    let ls = labels(&c).await;
    assert_eq!(ls.len(), 2, "{ls:?}");
    let drawn = &ls[1];
    assert_eq!(drawn["class"], "positive");
    let (long, short, theta) = grasp_of(drawn);
    // The client rounds both ends to whole pixels: ±1/fit px in length, a few degrees in angle.
    assert!(close(short, len, 2.0 / fit), "opening {short}");
    assert!(close(long, 24.0, 1e-6), "plates {long} (the default 24 px)");
    assert!(grasplab::geometry::angle_diff(theta, dir) < 4f64.to_radians(), "θ {} vs 30°", theta.to_degrees());
    assert_eq!(js(&c, "return window.grasplab.selected()").await, json!(1));

    // 3. A drag far off the image: the label stops at the border, and the next save succeeds.
    let (dx, dy) = centre(drawn);
    let from = client_xy(&c, "ir", dx, dy).await;
    let off = client_xy(&c, "ir", -400.0, 900.0).await;
    drag(&c, from, (off.0.max(2.0), off.1.min(795.0)), false).await;
    let moved = labels(&c).await[1].clone();
    let pts: Vec<(f64, f64)> = (0..4).map(|k| (num(&moved["points"][k][0]), num(&moved["points"][k][1]))).collect();
    for &(x, y) in &pts {
        assert!((-0.5..=639.5).contains(&x) && (-0.5..=479.5).contains(&y), "{moved}");
    }
    assert!(close(pts.iter().map(|p| p.0).fold(f64::MAX, f64::min), -0.5, 1e-5), "at the left border: {moved}");
    assert!(close(pts.iter().map(|p| p.1).fold(f64::MIN, f64::max), 479.5, 1e-5), "at the bottom: {moved}");
    wait_secs(&c, "return document.getElementById('save-state').textContent.trim() === 'saved'", 10).await;
    let status = text_of(&c, "#status-text").await;
    assert!(status.starts_with("Saved"), "{status}");
    let (_, stored) = state.store().labels(a).unwrap();
    assert_eq!(stored.len(), 2);
    screenshot(&c, "clamped-and-drawn.png").await;

    // 5. Enter in the panel applies the field and gives the keys back: Ctrl+Z undoes the edit.
    let before = labels(&c).await[1].clone();
    c.find(Locator::Css("#info input[name=\"w\"]")).await.unwrap().click().await.unwrap();
    press(&c, &[Key::Control.into(), 'a']).await;
    type_text(&c, "30").await;
    press(&c, &[Key::Enter.into()]).await;
    assert!(close(num(&labels(&c).await[1]["width"]), 30.0, 1e-6));
    assert_eq!(js(&c, "return document.activeElement === document.body").await, json!(true));
    press(&c, &[Key::Control.into(), 'z']).await;
    let undone = labels(&c).await[1].clone();
    assert!(close(num(&undone["width"]), num(&before["width"]), 1e-9), "{undone} vs {before}");
    let field = js(&c, "return document.querySelector('#info input[name=\"w\"]').value").await;
    assert_eq!(field, json!(format!("{}", (num(&before["width"]) * 10.0).round() / 10.0)));
    // 7. The θ field is the grasp θ in [0°, 180°): 200 means 20.
    c.find(Locator::Css("#info input[name=\"theta\"]")).await.unwrap().click().await.unwrap();
    press(&c, &[Key::Control.into(), 'a']).await;
    type_text(&c, "200").await;
    press(&c, &[Key::Enter.into()]).await;
    let turned = labels(&c).await[1].clone();
    assert!(close(grasp_of(&turned).2.to_degrees(), 20.0, 1e-6), "{turned}");
    assert_eq!(js(&c, "return document.querySelector('#info input[name=\"theta\"]').value").await, json!("20"));
    let api_angle = num(&turned["angle"]);
    assert!((0.0..std::f64::consts::PI).contains(&api_angle), "{turned}");

    // 6. Tab walks the labels (wrapping), Shift+Tab back.
    press(&c, &['\u{E004}']).await;
    assert_eq!(js(&c, "return window.grasplab.selected()").await, json!(0));
    press(&c, &[Key::Shift.into(), '\u{E004}']).await;
    assert_eq!(js(&c, "return window.grasplab.selected()").await, json!(1));

    // 8. The ground truth is amber, not the positives' green; the favicon is served.
    let colours = js(
        &c,
        "const cv = document.querySelector('canvas[data-view=\"gt\"]');
         const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
         let amber = 0, green = 0;
         for (let i = 0; i < d.length; i += 4) {
           if (d[i] > 230 && d[i + 1] > 150 && d[i + 1] < 200 && d[i + 2] < 40) amber++;
           if (d[i] < 30 && d[i + 1] > 225 && d[i + 2] < 30) green++;
         }
         return [amber, green];",
    )
    .await;
    let graspable = state.store().scene(a).unwrap().graspable_pixels.unwrap_or(0);
    if graspable > 0 {
        assert!(colours[0].as_u64().unwrap() > 0, "no amber ground truth: {colours}");
    }
    assert_eq!(colours[1], json!(0), "pure green left in the ground-truth view: {colours}");
    let icon = js(
        &c,
        "return fetch(document.querySelector('link[rel=icon]').href)
            .then((r) => [r.status, r.headers.get('content-type')])",
    )
    .await;
    assert_eq!(icon, json!([200, "image/svg+xml"]));

    // 2. `1` puts a grasp-sized positive at the pointer (over the depth view here).
    let over = client_xy(&c, "depth", 500.0, 100.0).await;
    hover(&c, (over.0 - 20.0, over.1 - 20.0), over).await;
    press(&c, &['1']).await;
    let placed = labels(&c).await[2].clone();
    assert_eq!(placed["class"], "positive");
    assert!(close(centre(&placed).0, 500.0, 1.0 / fit) && close(centre(&placed).1, 100.0, 1.0 / fit), "{placed}");
    assert!(close(num(&placed["width"]), 24.0, 1e-9) && close(num(&placed["height"]), 12.0, 1e-9), "{placed}");

    // 6. Scenes by key: D and Page Down go on, A and Page Up back; Ctrl+Enter marks done and goes
    //    to the next scene not done; the folder header counts done scenes.
    press(&c, &['d']).await;
    wait_scene(&c, b).await;
    press(&c, &['\u{E00E}']).await; // Page Up
    wait_scene(&c, a).await;
    assert_eq!(labels(&c).await.len(), 3, "the clamped label came back from the server");
    press(&c, &[Key::Control.into(), Key::Enter.into()]).await;
    wait_scene(&c, b).await;
    assert_eq!(state.store().scene(a).unwrap().status, grasplab::store::SceneStatus::Done);
    assert_eq!(js(&c, "return document.querySelector('.folder .folder-count').textContent").await, json!("1/3 done"));
    press(&c, &['\u{E00F}']).await; // Page Down
    wait_scene(&c, c3).await;
    press(&c, &['a']).await;
    wait_scene(&c, b).await;
    // The tree: one Tab stop (the open scene); ↓ moves to the next item, Enter opens it.
    let stops =
        js(&c, "return [...document.querySelectorAll('#tree [tabindex=\"0\"]')].map((e) => e.dataset.sceneId)").await;
    assert_eq!(stops, json!([b.to_string()]));
    c.find(Locator::Css(&format!("[data-scene-id=\"{b}\"]"))).await.unwrap().click().await.unwrap();
    press(&c, &['\u{E015}']).await; // Arrow Down
    let focused = js(&c, "return document.activeElement.dataset.sceneId").await;
    assert_eq!(focused, json!(c3.to_string()));
    assert_eq!(labels(&c).await.len(), 0, "an arrow in the tree nudges nothing and opens nothing yet");
    press(&c, &[Key::Enter.into()]).await;
    wait_scene(&c, c3).await;
    screenshot(&c, "scene-keys.png").await;
    c.close().await.unwrap();
}
