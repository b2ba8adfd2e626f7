//! Live responses of every endpoint checked against `/openapi.json`: status documented for the
//! path and method, content type documented, and the JSON body valid against the schema.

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

    // The validator itself catches a wrong body.
    let wrong = json!({"model": "m", "scores": [{"x": 1}]});
    assert!(check(&doc, &json!({"$ref": "#/components/schemas/Scores"}), &wrong, "body").is_err());
}
