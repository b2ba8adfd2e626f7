//! Labels: versioned round trip, 409 on stale versions, 422 naming the label, import/export.

use axum::http::StatusCode;
use serde_json::{Value, json};

use crate::fixtures::*;

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Value {
    json!([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
}

#[tokio::test]
async fn labels_round_trip_with_versions() {
    let server = Server::new();
    let id = ridge_scene(&server).await["id"].as_i64().unwrap();
    let uri = format!("/api/scenes/{id}/labels");
    let empty = server.get(&uri).await.json();
    assert_eq!(empty, json!({"version": 0, "labels": []}));

    let body = json!({"version": 0, "labels": [
        {"class": "positive", "points": rect(30.0, 20.0, 44.0, 40.0)},
        {"class": "negative", "points": [[5.5, 5.0], [15.0, 5.0], [15.0, 12.0], [5.5, 12.0]]},
    ]});
    let saved = server.json("PUT", &uri, &body).await;
    assert_eq!(saved.status, StatusCode::OK, "{}", String::from_utf8_lossy(&saved.body));
    let saved = saved.json();
    assert_eq!(saved["version"], 1);
    let got = server.get(&uri).await.json();
    assert_eq!(got, saved);
    let l0 = &got["labels"][0];
    assert_eq!(l0["class"], "positive");
    assert_eq!(l0["points"], rect(30.0, 20.0, 44.0, 40.0));
    assert_eq!(l0["center"], json!([37.0, 30.0]));
    assert_eq!(l0["width"], 14.0);
    assert_eq!(l0["height"], 20.0);
    assert!(l0["id"].is_i64());
    assert_eq!(got["labels"][1]["points"][0], json!([5.5, 5.0]));
    assert_eq!(server.get(&format!("/api/scenes/{id}")).await.json()["label_count"], 2);

    // Replacing is atomic and bumps the version.
    let v2 = server
        .json(
            "PUT",
            &uri,
            &json!({"version": 1, "labels": [{"class": "negative", "points": rect(1.0, 1.0, 9.0, 9.0)}]}),
        )
        .await
        .json();
    assert_eq!(v2["version"], 2);
    assert_eq!(v2["labels"].as_array().unwrap().len(), 1);
}

/// A label's `angle` is the direction of its v0→v1 edge as a line, in [0, π) like every angle
/// the API reports (README, SPEC §2): an edge pointing left and a little up (atan2 ≈ −π) reads
/// as nearly 0, one pointing straight up (atan2 = −π/2) as π/2; the corners keep their order.
#[tokio::test]
async fn label_angle_is_reported_in_zero_to_pi() {
    use std::f64::consts::{FRAC_PI_2, PI};
    let server = Server::new();
    let id = ridge_scene(&server).await["id"].as_i64().unwrap();
    let uri = format!("/api/scenes/{id}/labels");
    // v0→v1 = (−30, −0.3): atan2 gives −π + 0.01; the rectangle is 10 px tall.
    let (e, len) = ([-30.0f64, -0.3f64], 30.0f64.hypot(0.3));
    let n = [-e[1] / len * 10.0, e[0] / len * 10.0];
    let p0 = [50.0, 30.0];
    let p1 = [p0[0] + e[0], p0[1] + e[1]];
    let left = json!([p0, p1, [p1[0] + n[0], p1[1] + n[1]], [p0[0] + n[0], p0[1] + n[1]]]);
    let up = json!([[60.0, 40.0], [60.0, 20.0], [70.0, 20.0], [70.0, 40.0]]);
    let body = json!({"version": 0, "labels": [
        {"class": "positive", "points": left},
        {"class": "negative", "points": up},
    ]});
    let saved = server.json("PUT", &uri, &body).await;
    assert_eq!(saved.status, StatusCode::OK, "{}", String::from_utf8_lossy(&saved.body));
    let got = server.get(&uri).await.json();
    let angle = |i: usize| got["labels"][i]["angle"].as_f64().unwrap();
    assert!((angle(0) - (0.3f64 / 30.0).atan()).abs() < 1e-9, "{}", angle(0));
    assert!((angle(1) - FRAC_PI_2).abs() < 1e-9, "{}", angle(1));
    for l in got["labels"].as_array().unwrap() {
        let a = l["angle"].as_f64().unwrap();
        assert!((0.0..PI).contains(&a), "{l}");
    }
    assert_eq!(got["labels"][0]["points"], left, "the corner order is kept");
}

#[tokio::test]
async fn stale_version_is_a_conflict_and_changes_nothing() {
    let server = Server::new();
    let id = ridge_scene(&server).await["id"].as_i64().unwrap();
    let uri = format!("/api/scenes/{id}/labels");
    let first = json!({"version": 0, "labels": [{"class": "positive", "points": rect(30.0, 20.0, 44.0, 40.0)}]});
    assert_eq!(server.json("PUT", &uri, &first).await.status, StatusCode::OK);
    // A second annotator still holding version 0.
    let theirs = json!({"version": 0, "labels": []});
    let p = server.json("PUT", &uri, &theirs).await.problem(409);
    assert_eq!(p["current_version"], 1);
    let now = server.get(&uri).await.json();
    assert_eq!(now["version"], 1);
    assert_eq!(now["labels"].as_array().unwrap().len(), 1);
}

#[tokio::test]
async fn bad_labels_name_their_index() {
    let server = Server::new();
    let id = ridge_scene(&server).await["id"].as_i64().unwrap();
    let uri = format!("/api/scenes/{id}/labels");
    let good = json!({"class": "positive", "points": rect(30.0, 20.0, 44.0, 40.0)});
    let cases = [
        (json!({"class": "maybe", "points": rect(1.0, 1.0, 5.0, 5.0)}), "class"),
        (json!({"class": "negative", "points": [[1, 1], [5, 1], [5, 5]]}), "3 corners"),
        (json!({"class": "negative", "points": [[1, 1], [9, 1], [5, 5], [1, 5]]}), "rectangle"),
        (json!({"class": "negative", "points": rect(70.0, 50.0, 90.0, 59.0)}), "outside"),
        (json!({"class": "negative", "points": [[1, 1], [5, "x"], [5, 5], [1, 5]]}), "non-numeric"),
        (json!({"points": rect(1.0, 1.0, 5.0, 5.0)}), "class is missing"),
    ];
    for (bad, needle) in cases {
        let body = json!({"version": 0, "labels": [good.clone(), bad]});
        let p = server.json("PUT", &uri, &body).await.problem(422);
        assert_eq!(p["label_index"], 1, "{p}");
        assert!(p["detail"].as_str().unwrap().contains(needle), "{needle}: {p}");
    }
    server.json("PUT", &uri, &json!({"labels": []})).await.problem(422);
    server.raw("PUT", &uri, "application/json", b"{not json".to_vec()).await.problem(400);
    server.json("PUT", "/api/scenes/4242/labels", &json!({"version": 0, "labels": []})).await.problem(404);
    // Nothing was stored by any of that.
    assert_eq!(server.get(&uri).await.json(), json!({"version": 0, "labels": []}));
}

#[tokio::test]
async fn thesis_and_cornell_import_export() {
    let server = Server::new();
    let id = ridge_scene(&server).await["id"].as_i64().unwrap();
    let uri = format!("/api/scenes/{id}/labels");
    let thesis = r#"[{"points": [[30,20],[44,20],[44,40],[30,40]], "color": "green"},
                     {"points": [[2,2],[10,2],[10,8],[2,8]], "color": "red"}]"#;
    let r = server.raw("POST", &format!("{uri}/import?format=thesis"), "application/json", thesis.into()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(r.json()["imported"], 2);
    assert_eq!(r.json()["version"], 1);
    let cneg = "50 10\n60 10\n60 20\n50 20\nNaN 1\n2 2\n3 3\n4 4\n";
    let r = server.raw("POST", &format!("{uri}/import?format=cornell&class=negative"), "text/plain", cneg.into()).await;
    assert_eq!(r.json()["imported"], 1, "NaN rectangles are skipped");
    assert_eq!(r.json()["labels"].as_array().unwrap().len(), 3);

    let exported = server.get(&format!("{uri}?format=thesis")).await;
    let entries: Value = serde_json::from_slice(&exported.body).unwrap();
    assert_eq!(entries.as_array().unwrap().len(), 3);
    assert_eq!(entries[0]["color"], "green");
    assert_eq!(entries[2]["points"], rect(50.0, 10.0, 60.0, 20.0));
    let cpos = String::from_utf8(server.get(&format!("{uri}?format=cornell")).await.body).unwrap();
    assert_eq!(cpos.lines().count(), 4);
    assert!(cpos.starts_with("30.000000 20.000000\n"));
    let cneg_out = String::from_utf8(server.get(&format!("{uri}?format=cornell&class=negative")).await.body).unwrap();
    assert_eq!(cneg_out.lines().count(), 8);

    let p = server
        .raw("POST", &format!("{uri}/import?format=thesis"), "application/json", b"[{\"points\": 3}]".to_vec())
        .await
        .problem(422);
    assert_eq!(p["field"], "body");
    let outside = r#"[{"points": [[70,50],[95,50],[95,59],[70,59]], "color": "red"}]"#;
    let p = server
        .raw("POST", &format!("{uri}/import?format=thesis"), "application/json", outside.into())
        .await
        .problem(422);
    assert_eq!(p["label_index"], 0);
    server.get(&format!("{uri}?format=xml")).await.problem(422);
    assert_eq!(server.get(&uri).await.json()["version"], 2);
}
