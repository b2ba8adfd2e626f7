//! The OpenAPI 3.1 description of the HTTP API, served at `GET /openapi.json`.
//!
//! Written out here by hand as one document; the bodies it describes are the types of
//! [`wire`](super::wire). `tests/api/openapi.rs` holds it to the server: its paths and methods
//! must be exactly those of [`routes`](super::routes) (what the router serves), and live
//! responses of every endpoint must match it, so it cannot drift from what the server answers.

use axum::Json;
use serde_json::{Value, json};

fn problem_responses(statuses: &[&str]) -> serde_json::Map<String, Value> {
    statuses
        .iter()
        .map(|s| {
            (
                s.to_string(),
                json!({"description": "problem", "content": {"application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}}}),
            )
        })
        .collect()
}

fn op(summary: &str, ok_status: &str, ok: Value, errors: &[&str], extra: Value) -> Value {
    let mut responses = problem_responses(errors);
    responses.insert(ok_status.to_string(), ok);
    let mut extra = extra;
    if let Some(Value::Object(more)) = extra.as_object_mut().and_then(|e| e.remove("responses")) {
        responses.extend(more);
    }
    let mut o = json!({"summary": summary, "responses": responses});
    if let (Value::Object(m), Value::Object(e)) = (&mut o, extra) {
        m.extend(e);
    }
    o
}

fn json_body(schema: &str) -> Value {
    json!({"description": "ok", "content": {"application/json": {"schema": {"$ref": format!("#/components/schemas/{schema}")}}}})
}

fn json_request(schema: Value) -> Value {
    json!({"requestBody": {"required": true, "content": {"application/json": {"schema": schema}}}})
}

fn multipart_request(fields: &[(&str, &str)], required: &[&str]) -> Value {
    let props: serde_json::Map<String, Value> = fields
        .iter()
        .map(|(name, kind)| {
            let s = match *kind {
                "binary" => json!({"type": "string", "contentMediaType": "application/octet-stream"}),
                "number" => json!({"type": "number"}),
                "boolean" => json!({"type": "boolean"}),
                _ => json!({"type": "string"}),
            };
            (name.to_string(), s)
        })
        .collect();
    json!({"requestBody": {"required": true, "content": {"multipart/form-data": {"schema": {"type": "object", "properties": props, "required": required}}}}})
}

fn id_param() -> Value {
    json!({"parameters": [{"name": "id", "in": "path", "required": true, "schema": {"type": "integer"}}]})
}

fn merge(a: Value, b: Value) -> Value {
    match (a, b) {
        (Value::Object(mut x), Value::Object(y)) => {
            x.extend(y);
            Value::Object(x)
        }
        (a, _) => a,
    }
}

/// The app API's part of the document.
fn app_document() -> Value {
    let png = json!({"description": "PNG image", "content": {"image/png": {"schema": {"type": "string", "contentMediaType": "image/png"}}}});
    let text = json!({"description": "text", "content": {"text/plain": {"schema": {"type": "string"}}}});
    let frame =
        [("depth", "binary"), ("ir", "binary"), ("model", "string"), ("depth_scale", "number"), ("fx", "number")];
    let mut classify_fields = frame.to_vec();
    classify_fields.extend([("poses", "string"), ("turns", "integer")]);
    let mut mg_fields = frame.to_vec();
    mg_fields.extend([
        ("method", "string"),
        ("top_k", "integer"),
        ("nms_px", "number"),
        ("nms_deg", "number"),
        ("holes", "string"),
        ("cx", "number"),
        ("cy", "number"),
        ("threshold", "number"),
        ("stride", "number"),
        ("padding", "number"),
        ("reevaluate", "boolean"),
        ("turns", "integer"),
        ("edge_margin", "integer"),
        ("min_part_area_mm2", "number"),
    ]);
    let mg_query = json!({"parameters": [{"name": "format", "in": "query", "required": false, "schema": {"enum": ["json", "png"]}}]});
    let mg_ok = json!({"description": "grasps, or with ?format=png the drawn image", "content": {
        "application/json": {"schema": {"$ref": "#/components/schemas/Multigrasp"}},
        "image/png": {"schema": {"type": "string", "contentMediaType": "image/png"}}}});
    json!({
        "openapi": "3.1.0",
        "info": {"title": "grasplab", "version": env!("CARGO_PKG_VERSION"),
                 "description": "Grasp labelling and classification over IR-depth images. Pixels: origin at the top-left pixel centre, x right, y down; theta: closing-axis direction in radians, [0, pi). Errors are application/problem+json."},
        "components": {
            "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer"}},
            "schemas": {
                "Problem": {"type": "object", "required": ["type", "title", "status", "detail"], "properties": {
                    "type": {"type": "string"}, "title": {"type": "string"}, "status": {"type": "integer"},
                    "detail": {"type": "string"}, "field": {"type": "string"}, "label_index": {"type": "integer"},
                    "current_version": {"type": "integer"}, "retry_after_s": {"type": "integer"}}},
                "Scene": {"type": "object", "required": ["id", "name", "folder", "width", "height", "depth_scale", "fx", "channels", "ground_truth", "label_count", "label_version", "status"], "properties": {
                    "id": {"type": "integer"}, "name": {"type": "string"}, "folder": {"type": "string"},
                    "width": {"type": "integer"}, "height": {"type": "integer"}, "depth_scale": {"type": "number"},
                    "fx": {"type": "number"}, "channels": {"type": "array", "items": {"type": "string"}},
                    "ground_truth": {"enum": ["pending", "ready", "failed"]}, "ground_truth_error": {"type": "string"},
                    "graspable_pixels": {"type": "integer"}, "label_count": {"type": "integer"},
                    "label_version": {"type": "integer"}, "status": {"enum": ["unlabeled", "in_progress", "done"]}}},
                "SceneTree": {"type": "object", "required": ["folders"], "properties": {"folders": {"type": "array", "items": {
                    "type": "object", "required": ["name", "scenes"], "properties": {"name": {"type": "string"},
                    "scenes": {"type": "array", "items": {"$ref": "#/components/schemas/Scene"}}}}}}},
                "Label": {"type": "object", "required": ["class", "points"], "properties": {
                    "id": {"type": "integer"}, "class": {"enum": ["positive", "negative"]},
                    "points": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
                    "center": {"type": "array", "items": {"type": "number"}}, "width": {"type": "number"},
                    "height": {"type": "number"}, "angle": {"type": "number"}}},
                "LabelSet": {"type": "object", "required": ["version", "labels"], "properties": {
                    "version": {"type": "integer"}, "labels": {"type": "array", "items": {"$ref": "#/components/schemas/Label"}}}},
                "Pose": {"type": "object", "required": ["x", "y", "theta"], "properties": {
                    "x": {"type": "number"}, "y": {"type": "number"}, "theta": {"type": "number"}}},
                "Scores": {"type": "object", "required": ["model", "scores"], "properties": {"model": {"type": "string"},
                    "scores": {"type": "array", "items": {"type": "object", "required": ["x", "y", "theta", "score"], "properties": {
                        "x": {"type": "number"}, "y": {"type": "number"}, "theta": {"type": "number"}, "score": {"type": "number"}}}}}},
                "Grasp": {"type": "object", "required": ["x", "y", "theta", "score", "depth_m", "width_px", "width_m", "geometry", "position_m", "closing_axis"], "properties": {
                    "x": {"type": "number"}, "y": {"type": "number"}, "theta": {"type": "number"},
                    "score": {"type": "number", "description": "the network's success probability; method exact: what /classify gives for this pose"},
                    "depth_m": {"type": "number", "description": "depth at the grasp centre, metres"},
                    "width_px": {"type": "number", "description": "plate centre distance in pixels"},
                    "width_m": {"type": "number", "description": "plate centre distance in metres"},
                    "geometry": {"type": "object", "required": ["status", "holes"], "properties": {
                        "status": {"enum": ["clear", "blocked"], "description": "the exact check (docs/spec.md §3) on the sensor depth with the request's hole policy"},
                        "holes": {"type": ["number", "null"], "description": "share of plate pixels without a reading"}}},
                    "position_m": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3, "description": "[X, Y, Z] in the camera frame, metres"},
                    "closing_axis": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3, "description": "unit vector in the camera frame"}}},
                "Multigrasp": {"type": "object", "required": ["model", "method", "grasps", "patches", "poses_evaluated", "timings_ms"], "properties": {
                    "model": {"type": "string"}, "method": {"enum": ["exact", "thesis"]},
                    "grasps": {"type": "array", "items": {"$ref": "#/components/schemas/Grasp"}},
                    "patches": {"type": "integer"}, "poses_evaluated": {"type": "integer"},
                    "timings_ms": {"type": "object", "required": ["decode", "inference", "total"], "properties": {
                        "decode": {"type": "number"}, "inference": {"type": "number"}, "total": {"type": "number"}}}}},
                "Models": {"type": "object", "required": ["default", "models"], "properties": {"default": {"type": "string"},
                    "models": {"type": "array", "items": {"type": "object", "required": ["name", "loaded"], "properties": {
                        "name": {"type": "string"}, "loaded": {"type": "boolean"}, "channels": {"type": "array", "items": {"type": "string"}},
                        "card": {"type": "object"}, "error": {"type": "string"}}}}}},
                "Ready": {"type": "object", "required": ["ready", "schema_version", "models_loaded", "models"], "properties": {
                    "ready": {"type": "boolean"}, "schema_version": {"type": "integer"}, "models_loaded": {"type": "boolean"},
                    "models": {"type": "object"}}},
                "OipError": {"type": "object", "required": ["error"], "properties": {"error": {"type": "string"}},
                    "description": "the Open Inference Protocol's error body"},
                "OipTensor": {"type": "object", "required": ["name", "datatype", "shape"], "properties": {
                    "name": {"type": "string"}, "datatype": {"type": "string"}, "shape": {"type": "array", "items": {"type": "integer"}},
                    "parameters": {"type": "object"}, "data": {"type": "array"}}},
                "OipModel": {"type": "object", "required": ["name", "versions", "platform", "inputs", "outputs"], "properties": {
                    "name": {"type": "string"}, "versions": {"type": "array", "items": {"type": "string"}}, "platform": {"type": "string"},
                    "inputs": {"type": "array", "items": {"$ref": "#/components/schemas/OipTensor"}},
                    "outputs": {"type": "array", "items": {"$ref": "#/components/schemas/OipTensor"}}, "parameters": {"type": "object"}}},
                "OipInferResponse": {"type": "object", "required": ["model_name", "outputs"], "properties": {
                    "model_name": {"type": "string"}, "model_version": {"type": "string"}, "id": {"type": "string"}, "parameters": {"type": "object"},
                    "outputs": {"type": "array", "items": {"$ref": "#/components/schemas/OipTensor"}}}},
                "Session": {"type": "object", "required": ["scope", "open"], "properties": {"name": {"type": ["string", "null"]},
                    "scope": {"enum": ["infer", "annotate", "admin"]}, "csrf": {"type": ["string", "null"]}, "open": {"type": "boolean"}}}
            }
        },
        "security": [{"bearer": []}, {}],
        "paths": {
            "/": {"get": op("the annotator's page", "200", json!({"description": "HTML page", "content": {"text/html": {"schema": {"type": "string"}}}}), &[], json!({}))},
            "/static/{file}": {"get": op("the annotator's scripts and styles: annotator.js, editor.js, annotator.css", "200",
                json!({"description": "JavaScript or CSS", "content": {"text/javascript": {"schema": {"type": "string"}}, "text/css": {"schema": {"type": "string"}}}}), &["404"],
                json!({"parameters": [{"name": "file", "in": "path", "required": true, "schema": {"type": "string"}}]}))},
            "/healthz": {"get": op("alive", "200", text.clone(), &[], json!({}))},
            "/readyz": {"get": op("ready: schema current and models loaded", "200", json_body("Ready"), &[], json!({"responses": {"503": json_body("Ready")}}))},
            "/metrics": {"get": op("Prometheus metrics", "200", text, &["401", "403"], json!({}))},
            "/openapi.json": {"get": op("this document", "200", json!({"description": "OpenAPI 3.1", "content": {"application/json": {"schema": {"type": "object"}}}}), &[], json!({}))},
            "/api/session": {"post": op("sign in with a token: a session cookie and its CSRF token", "200", json_body("Session"), &["400", "401", "415", "422"],
                json_request(json!({"type": "object", "required": ["token"], "properties": {"token": {"type": "string"}}})))},
            "/api/scenes": {
                "get": op("the scene tree", "200", json_body("SceneTree"), &["401", "403"], json!({})),
                "post": op("upload a scene", "201", json_body("Scene"), &["400", "401", "403", "413", "422"],
                    multipart_request(&[("depth", "binary"), ("ir", "binary"), ("rgb", "binary"), ("name", "string"), ("folder", "string"), ("depth_scale", "number"), ("fx", "number")], &["depth"]))},
            "/api/scenes/{id}": {
                "get": op("one scene", "200", json_body("Scene"), &["400", "401", "403", "404"], id_param()),
                "delete": op("delete a scene", "204", json!({"description": "deleted"}), &["400", "401", "403", "404"], id_param())},
            "/api/scenes/{id}/status": {"put": op("set the annotation status", "200", json_body("Scene"), &["400", "401", "403", "404", "422"],
                merge(id_param(), json_request(json!({"type": "object", "required": ["status"], "properties": {"status": {"enum": ["unlabeled", "in_progress", "done"]}}}))))},
            "/api/scenes/{id}/labels": {
                "get": op("the labels (?format=thesis|cornell for files)", "200", json_body("LabelSet"), &["400", "401", "403", "404"], id_param()),
                "put": op("replace the labels (compare-and-swap on version)", "200", json_body("LabelSet"), &["400", "401", "403", "404", "409", "422"],
                    merge(id_param(), json_request(json!({"$ref": "#/components/schemas/LabelSet"}))))},
            "/api/scenes/{id}/labels/import": {"post": op("append labels from a thesis JSON or Cornell file", "200", json_body("LabelSet"), &["400", "401", "403", "404", "422"], id_param())},
            "/api/scenes/{id}/{file}": {"get": op("an image: ir.png, depth.png, rgb.png, gt.png, mask.png, depth.raw.png", "200", png, &["400", "401", "403", "404", "409"],
                json!({"parameters": [{"name": "id", "in": "path", "required": true, "schema": {"type": "integer"}}, {"name": "file", "in": "path", "required": true, "schema": {"type": "string"}}]}))},
            "/api/scenes/{id}/classify": {"post": op("score poses on a stored scene", "200", json_body("Scores"), &["400", "401", "403", "404", "422", "503"],
                merge(id_param(), json_request(json!({"type": "object", "required": ["poses"], "properties": {"poses": {"type": "array", "items": {"$ref": "#/components/schemas/Pose"}}, "model": {"type": "string"}, "turns": {"enum": [1, 2, 4]}}}))))},
            "/api/scenes/{id}/multigrasp": {"post": op("multigrasp on a stored scene", "200", json_body("Multigrasp"), &["400", "401", "403", "404", "422", "503"], id_param())},
            "/api/models": {"get": op("the models with their cards", "200", json_body("Models"), &["401", "403", "503"], json!({}))},
            "/api/models/reload": {"post": op("load models/ again", "200", json_body("Models"), &["401", "403"], json!({}))},
            "/classify": {"post": op("score poses (image pixels, radians) on an image pair", "200", json_body("Scores"), &["400", "401", "403", "413", "422", "503"],
                multipart_request(&classify_fields, &["depth", "poses"]))},
            "/multigrasp": {"post": op("grasps all over an image pair, best first (SPEC §8–§9)", "200", mg_ok, &["400", "401", "403", "413", "422", "503"],
                merge(mg_query, multipart_request(&mg_fields, &["depth"])))}
        }
    })
}

/// The Open Inference Protocol's paths (a separate value: one `json!` for the whole document
/// would pass the macro's recursion limit).
fn oip_paths() -> Value {
    let infer_ok = json!({"description": "outputs", "content": {
        "application/json": {"schema": {"$ref": "#/components/schemas/OipInferResponse"}},
        "application/octet-stream": {"schema": {"type": "string", "description": "JSON header (Inference-Header-Content-Length bytes), then the binary outputs"}}}});
    let inputs = json!({"type": "object", "required": ["inputs"], "properties": {"inputs": {"type": "array", "items": {"$ref": "#/components/schemas/OipTensor"}}}});
    let infer_body = json!({"requestBody": {"required": true, "content": {
        "application/json": {"schema": inputs}, "application/octet-stream": {"schema": {"type": "string"}}}}});
    let object = |required: &str| json!({"description": "ok", "content": {"application/json": {"schema": {"type": "object", "required": [required]}}}});
    let ready = json!({"responses": {"503": {"description": "not ready", "content": {"application/json": {"schema": {"type": "object", "required": ["ready"]}}}}}});
    let model_ready = json!({"description": "ready", "content": {"application/json": {"schema": {"type": "object", "required": ["name", "ready"]}}}});
    json!({
        "/v2": {"get": op("Open Inference Protocol v2: server metadata", "200", object("extensions"), &[], json!({}))},
        "/v2/health/live": {"get": op("OIP v2: alive", "200", object("live"), &[], json!({}))},
        "/v2/health/ready": {"get": op("OIP v2: ready (models loaded)", "200", object("ready"), &[], ready)},
        "/v2/models/{name}": {"get": oip_op("OIP v2: a model's inputs and outputs", json_body("OipModel"), &["401", "403", "404", "503"], name_param())},
        "/v2/models/{name}/ready": {"get": oip_op("OIP v2: whether a model serves", model_ready, &["401", "403", "404", "503"], name_param())},
        "/v2/models/{name}/infer": {"post": oip_op(
            "OIP v2: inference (JSON tensors, or the binary tensor data extension with Inference-Header-Content-Length)",
            infer_ok, &["400", "401", "403", "404", "413", "502", "503"], merge(name_param(), infer_body))},
    })
}

/// An Open Inference Protocol operation: its errors are `{"error"}` bodies, except the access
/// checks' problem+json (401, 403).
fn oip_op(summary: &str, ok: Value, errors: &[&str], extra: Value) -> Value {
    let (problems, oip): (Vec<&str>, Vec<&str>) = errors.iter().copied().partition(|s| ["401", "403"].contains(s));
    let mut o = op(summary, "200", ok, &problems, extra);
    for s in oip {
        o["responses"][s] = json!({"description": "error", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/OipError"}}}});
    }
    o
}

fn name_param() -> Value {
    json!({"parameters": [{"name": "name", "in": "path", "required": true, "schema": {"type": "string"}}]})
}

/// The document: the app API and the Open Inference Protocol.
pub fn document() -> Value {
    let mut doc = app_document();
    if let (Some(paths), Value::Object(more)) = (doc["paths"].as_object_mut(), oip_paths()) {
        paths.extend(more);
    }
    doc
}

/// `GET /openapi.json`.
pub async fn serve() -> Json<Value> {
    Json(document())
}
