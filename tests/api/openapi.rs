//! `/openapi.json` held to the server: its paths and methods are exactly the routes the router
//! serves, and live responses of every endpoint match it (status documented for the path and
//! method, content type documented, and the JSON body valid against the schema).

use std::collections::BTreeSet;

use axum::http::StatusCode;
use serde_json::{Value, json};

use crate::fixtures::{Reply, Server, multipart, ridge_scene};

/// Resolves `$ref`s within the document.
fn resolve<'a>(doc: &'a Value, schema: &'a Value) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let path = r.trim_start_matches("#/");
            path.split('/').fold(doc, |v, k| &v[k])
        }
        None => schema,
    }
}

/// The subset of JSON Schema the document uses: type (one or a list), enum, required,
/// properties, items, $ref. Returns where the value breaks the schema.
fn check(doc: &Value, schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    let s = resolve(doc, schema);
    if let Some(options) = s.get("enum").and_then(Value::as_array) {
        return if options.contains(v) { Ok(()) } else { Err(format!("{at}: {v} not in {options:?}")) };
    }
    let types: Vec<&str> = match s.get("type") {
        Some(Value::String(t)) => vec![t.as_str()],
        Some(Value::Array(ts)) => ts.iter().filter_map(Value::as_str).collect(),
        _ => vec![],
    };
    if !types.is_empty() {
        let ok = types.iter().any(|t| match *t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "integer" => v.is_i64() || v.is_u64(),
            "number" => v.is_number(),
            "boolean" => v.is_boolean(),
            "null" => v.is_null(),
            _ => false,
        });
        if !ok {
            return Err(format!("{at}: {v} is not {types:?}"));
        }
    }
    if let Some(obj) = v.as_object() {
        for r in s.get("required").and_then(Value::as_array).into_iter().flatten() {
            let k = r.as_str().unwrap_or("");
            if !obj.contains_key(k) {
                return Err(format!("{at}: missing {k}"));
            }
        }
        if let Some(props) = s.get("properties").and_then(Value::as_object) {
            for (k, sub) in props {
                if let Some(x) = obj.get(k) {
                    check(doc, sub, x, &format!("{at}.{k}"))?;
                }
            }
        }
    }
    if let (Some(items), Some(arr)) = (s.get("items"), v.as_array()) {
        for (i, x) in arr.iter().enumerate() {
            check(doc, items, x, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

/// Checks one live reply against the document's entry for `path` (the template) and `method`.
fn conforms(doc: &Value, method: &str, path: &str, r: &Reply) {
    let op = &doc["paths"][path][method];
    assert!(op.is_object(), "{method} {path} is not documented");
    let status = r.status.as_u16().to_string();
    let resp = &op["responses"][&status];
    assert!(resp.is_object(), "{method} {path}: status {status} not documented: {}", String::from_utf8_lossy(&r.body));
    if r.status == StatusCode::NO_CONTENT {
        return;
    }
    let ct = r.content_type.split(';').next().unwrap_or("").trim();
    let media = &resp["content"][ct];
    assert!(media.is_object(), "{method} {path} {status}: content type {ct:?} not documented");
    if ct.ends_with("json") {
        check(doc, &media["schema"], &r.json(), "body").unwrap_or_else(|e| panic!("{method} {path} {status}: {e}"));
    }
}

#[tokio::test]
async fn live_responses_match_the_openapi_document() {
    let server = Server::new();
    let doc = server.get("/openapi.json").await.json();
    assert_eq!(doc["openapi"], "3.1.0");
    conforms(&doc, "get", "/readyz", &server.get("/readyz").await);
    server.state.load_models().await.unwrap();
    conforms(&doc, "get", "/readyz", &server.get("/readyz").await);
    conforms(&doc, "get", "/healthz", &server.get("/healthz").await);
    conforms(&doc, "get", "/metrics", &server.get("/metrics").await);
    conforms(&doc, "get", "/openapi.json", &server.get("/openapi.json").await);
    conforms(&doc, "post", "/api/session", &server.json("POST", "/api/session", &json!({"token": "x"})).await);

    let scene = ridge_scene(&server).await;
    let id = scene["id"].as_i64().unwrap();
    conforms(&doc, "get", "/api/scenes", &server.get("/api/scenes").await);
    conforms(&doc, "get", "/api/scenes/{id}", &server.get(&format!("/api/scenes/{id}")).await);
    conforms(&doc, "get", "/api/scenes/{id}", &server.get("/api/scenes/999").await);
    conforms(&doc, "get", "/api/scenes/{id}/{file}", &server.get(&format!("/api/scenes/{id}/ir.png")).await);
    let labels =
        json!({"version": 0, "labels": [{"class": "positive", "points": [[30, 20], [46, 20], [46, 28], [30, 28]]}]});
    let put = server.json("PUT", &format!("/api/scenes/{id}/labels"), &labels).await;
    conforms(&doc, "put", "/api/scenes/{id}/labels", &put);
    conforms(
        &doc,
        "put",
        "/api/scenes/{id}/labels",
        &server.json("PUT", &format!("/api/scenes/{id}/labels"), &labels).await,
    );
    conforms(&doc, "get", "/api/scenes/{id}/labels", &server.get(&format!("/api/scenes/{id}/labels")).await);
    let status = server.json("PUT", &format!("/api/scenes/{id}/status"), &json!({"status": "done"})).await;
    conforms(&doc, "put", "/api/scenes/{id}/status", &status);
    conforms(&doc, "get", "/api/models", &server.get("/api/models").await);

    let poses = json!({"poses": [{"x": 40, "y": 30, "theta": 0.0}], "model": "grasp-depth"});
    conforms(
        &doc,
        "post",
        "/api/scenes/{id}/classify",
        &server.json("POST", &format!("/api/scenes/{id}/classify"), &poses).await,
    );
    let mg = server.json("POST", &format!("/api/scenes/{id}/multigrasp"), &json!({"model": "grasp-depth"})).await;
    conforms(&doc, "post", "/api/scenes/{id}/multigrasp", &mg);

    let depth = crate::fixtures::ridge_depth().to_png16().unwrap();
    let parts = [
        ("depth", depth.clone()),
        ("model", b"grasp-depth".to_vec()),
        ("poses", br#"[{"x": 40, "y": 30, "theta": 1}]"#.to_vec()),
    ];
    let (ct, body) = multipart(&parts);
    conforms(&doc, "post", "/classify", &server.raw("POST", "/classify", &ct, body).await);
    let (ct, body) = multipart(&parts[..1]);
    conforms(&doc, "post", "/classify", &server.raw("POST", "/classify", &ct, body).await);
    let (ct, body) = multipart(&parts[..2]);
    conforms(&doc, "post", "/multigrasp", &server.raw("POST", "/multigrasp", &ct, body.clone()).await);
    conforms(&doc, "post", "/multigrasp", &server.raw("POST", "/multigrasp?format=png", &ct, body).await);
    conforms(
        &doc,
        "post",
        "/api/models/reload",
        &server.raw("POST", "/api/models/reload", "application/json", vec![]).await,
    );
    conforms(
        &doc,
        "delete",
        "/api/scenes/{id}",
        &server.raw("DELETE", &format!("/api/scenes/{id}"), "application/json", vec![]).await,
    );

    // The Open Inference Protocol's routes.
    for path in ["/v2", "/v2/health/live", "/v2/health/ready"] {
        conforms(&doc, "get", path, &server.get(path).await);
    }
    for name in ["grasp-depth", "multigrasp", "nope"] {
        conforms(&doc, "get", "/v2/models/{name}", &server.get(&format!("/v2/models/{name}")).await);
        conforms(&doc, "get", "/v2/models/{name}/ready", &server.get(&format!("/v2/models/{name}/ready")).await);
    }
    let infer = json!({"inputs": [
        {"name": "patches", "datatype": "FP32", "shape": [1, 1, 224, 224], "data": vec![0.0; 224 * 224]},
        {"name": "poses", "datatype": "FP32", "shape": [1, 1, 3], "data": [100.0, 100.0, 0.5]},
    ]});
    conforms(
        &doc,
        "post",
        "/v2/models/{name}/infer",
        &server.json("POST", "/v2/models/grasp-depth/infer", &infer).await,
    );
    let bad = json!({"inputs": [{"name": "patches", "datatype": "FP32", "shape": [1], "data": [0.0]}]});
    conforms(&doc, "post", "/v2/models/{name}/infer", &server.json("POST", "/v2/models/grasp-depth/infer", &bad).await);

    // The validator itself catches a wrong body.
    let wrong = json!({"model": "m", "scores": [{"x": 1}]});
    assert!(check(&doc, &json!({"$ref": "#/components/schemas/Scores"}), &wrong, "body").is_err());
}

/// A request for `e`'s path with its parameters filled in.
fn probe(e: &grasplab::web::Endpoint) -> axum::http::Request<axum::body::Body> {
    let uri = e.path.replace("{id}", "424242").replace("{file}", "ir.png");
    axum::http::Request::builder().method(e.method.clone()).uri(uri).body(axum::body::Body::empty()).unwrap()
}

#[tokio::test]
async fn the_document_lists_exactly_the_routes_the_router_serves() {
    let server = Server::new();
    let doc = server.get("/openapi.json").await.json();
    let verbs = ["get", "put", "post", "delete", "patch", "head", "options", "trace"];
    let documented: BTreeSet<(String, String)> = doc["paths"]
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(path, item)| {
            let ops = item.as_object().unwrap().keys().filter(|k| verbs.contains(&k.as_str()));
            ops.map(move |m| (m.clone(), path.clone()))
        })
        .collect();
    let routes = grasplab::web::routes();
    let served: BTreeSet<(String, String)> =
        routes.iter().map(|e| (e.method.as_str().to_lowercase(), e.path.to_string())).collect();
    assert_eq!(served.len(), routes.len(), "a route is declared twice");
    let undocumented: Vec<_> = served.difference(&documented).collect();
    assert!(undocumented.is_empty(), "served but not in /openapi.json: {undocumented:?}");
    let unserved: Vec<_> = documented.difference(&served).collect();
    assert!(unserved.is_empty(), "in /openapi.json but not served: {unserved:?}");

    // The list is what the router serves: each route, filled in, reaches a handler — not the
    // fallback's 404 nor another method's 405.
    for e in &routes {
        let r = server.send(probe(e)).await;
        assert_ne!(r.status, StatusCode::METHOD_NOT_ALLOWED, "{} {}", e.method, e.path);
        if r.status == StatusCode::NOT_FOUND {
            assert_ne!(r.json()["detail"], "no such route", "{} {}", e.method, e.path);
        }
    }
    // The annotator's page and files, documented with the API.
    conforms(&doc, "get", "/", &server.get("/").await);
    for file in ["editor.js", "annotator.css", "nope.js"] {
        conforms(&doc, "get", "/static/{file}", &server.get(&format!("/static/{file}")).await);
    }
    // What the fallback and a missing method answer, for the probe above to tell them apart.
    assert_eq!(server.get("/api/no/such/route").await.problem(404)["detail"], "no such route");
    let other = server.raw("PATCH", "/api/scenes", "application/json", vec![]).await;
    assert_eq!(other.status, StatusCode::METHOD_NOT_ALLOWED);
    assert!(other.headers.get(axum::http::header::ALLOW).is_some());
}

#[tokio::test]
async fn answers_read_back_as_the_wire_types() {
    use grasplab::web::wire;
    let server = Server::new();
    server.state.load_models().await.unwrap();
    let id = ridge_scene(&server).await["id"].as_i64().unwrap();
    let uri = format!("/api/scenes/{id}/labels");
    let put = wire::LabelsPut {
        version: 0,
        labels: vec![wire::LabelInput {
            class: grasplab::labels::LabelClass::Positive,
            points: [[30.0, 20.0], [46.0, 20.0], [46.0, 28.0], [30.0, 28.0]],
        }],
    };
    let saved = server.json("PUT", &uri, &serde_json::to_value(&put).unwrap()).await;
    assert_eq!(saved.status, StatusCode::OK, "{}", String::from_utf8_lossy(&saved.body));
    let saved: grasplab::labels::LabelJson = serde_json::from_value(saved.json()["labels"][0].clone()).unwrap();
    assert_eq!((saved.class, saved.points), (put.labels[0].class, put.labels[0].points));

    let poses = json!({"poses": [{"x": 40, "y": 30, "theta": 0.0}], "model": "grasp-depth"});
    let r = server.json("POST", &format!("/api/scenes/{id}/classify"), &poses).await;
    let scores: wire::Scores = serde_json::from_slice(&r.body).unwrap();
    assert_eq!((scores.model.as_str(), scores.scores.len()), ("grasp-depth", 1));
    // The typed answer writes back the very bytes the server sent.
    assert_eq!(serde_json::to_vec(&scores).unwrap(), r.body);

    let r = server.json("POST", &format!("/api/scenes/{id}/multigrasp"), &json!({"model": "grasp-depth"})).await;
    let mg: wire::Multigrasp = serde_json::from_slice(&r.body).unwrap();
    assert_eq!(mg.model, "grasp-depth");
    assert!(mg.timings_ms.decode.is_some() && mg.timings_ms.total.is_some(), "{mg:?}");
    assert_eq!(serde_json::to_vec(&mg).unwrap(), r.body);
}
