//! Access control, observability and backups: who gets in where (and who doesn't), request ids,
//! /metrics, and an online backup that restores.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use grasplab::web::Config;
use grasplab::web::auth::{Scope, Token};
use serde_json::json;

use crate::fixtures::{Reply, Server, ridge_depth};

const INFER: &str = "infer-secret-0123456789";
const ANNOTATE: &str = "annotate-secret-0123456789";
const ADMIN: &str = "admin-secret-0123456789";

fn tokens() -> Vec<Token> {
    [("cell", INFER, Scope::Infer), ("anna", ANNOTATE, Scope::Annotate), ("root", ADMIN, Scope::Admin)]
        .into_iter()
        .map(|(name, secret, scope)| Token { name: name.into(), secret: secret.into(), scopes: vec![scope] })
        .collect()
}

async fn call(server: &Server, method: &str, uri: &str, auth: Option<&str>, extra: &[(&str, &str)]) -> Reply {
    let mut b = Request::builder().method(method).uri(uri);
    if let Some(secret) = auth {
        b = b.header(header::AUTHORIZATION, format!("Bearer {secret}"));
    }
    for (k, v) in extra {
        b = b.header(*k, *v);
    }
    let body = if method == "PUT" { json!({"status": "done"}).to_string() } else { String::new() };
    server.send(b.header(header::CONTENT_TYPE, "application/json").body(Body::from(body)).unwrap()).await
}

#[tokio::test]
async fn each_scope_reaches_its_routes_and_no_further() {
    let server = Server::with_config(|c| c.tokens = tokens());
    server.state.load_models().await.unwrap();
    let (ct, body) = crate::fixtures::multipart(&[("depth", ridge_depth().to_png16().unwrap())]);
    let upload = Request::post("/api/scenes")
        .header(header::CONTENT_TYPE, ct)
        .header(header::AUTHORIZATION, format!("Bearer {ANNOTATE}"))
        .body(Body::from(body))
        .unwrap();
    let r = server.send(upload).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", String::from_utf8_lossy(&r.body));
    let id = r.json()["id"].as_i64().unwrap();
    // Open to all: health, readiness, the page.
    for uri in ["/healthz", "/readyz", "/", "/static/annotator.js", "/v2", "/v2/health/live", "/v2/health/ready"] {
        assert_eq!(call(&server, "GET", uri, None, &[]).await.status, StatusCode::OK, "{uri}");
    }
    // No or a wrong credential: 401 problem+json with a Bearer challenge.
    for auth in [None, Some("wrong-secret-0123456789")] {
        let r = call(&server, "GET", "/api/scenes", auth, &[]).await;
        r.problem(401);
        assert!(r.headers.get(header::WWW_AUTHENTICATE).is_some());
    }
    let r = call(&server, "GET", "/api/scenes", None, &[("authorization", "Basic abc")]).await;
    r.problem(401);

    let scene = format!("/api/scenes/{id}");
    let status = format!("/api/scenes/{id}/status");
    // (method, uri, lowest scope that may)
    let rules = [
        ("GET", "/api/models", Scope::Infer),
        ("GET", "/v2/models/multigrasp", Scope::Infer),
        ("GET", "/api/scenes", Scope::Annotate),
        ("GET", scene.as_str(), Scope::Annotate),
        ("PUT", status.as_str(), Scope::Annotate),
        ("GET", "/metrics", Scope::Admin),
        ("POST", "/api/models/reload", Scope::Admin),
    ];
    for (method, uri, need) in rules {
        for (secret, scope) in [(INFER, Scope::Infer), (ANNOTATE, Scope::Annotate), (ADMIN, Scope::Admin)] {
            let r = call(&server, method, uri, Some(secret), &[]).await;
            if scope >= need {
                assert!(r.status.is_success(), "{scope:?} {method} {uri}: {}", String::from_utf8_lossy(&r.body));
            } else {
                let p = r.problem(403);
                assert!(p["detail"].as_str().unwrap().contains(&format!("{need:?}")), "{p}");
            }
        }
    }
    // Inference endpoints: infer gets past access control (422: no images sent), nobody else without a token.
    let r = call(&server, "POST", "/classify", Some(INFER), &[]).await;
    assert_ne!(r.status, StatusCode::FORBIDDEN);
    assert_ne!(r.status, StatusCode::UNAUTHORIZED);
    call(&server, "POST", "/classify", None, &[]).await.problem(401);
    // Deleting takes admin.
    call(&server, "DELETE", &scene, Some(ANNOTATE), &[]).await.problem(403);
    assert_eq!(call(&server, "DELETE", &scene, Some(ADMIN), &[]).await.status, StatusCode::NO_CONTENT);
}

#[tokio::test]
async fn browser_sessions_need_the_csrf_header_to_change_things() {
    let server = Server::with_config(|c| c.tokens = tokens());
    let r = server.json("POST", "/api/session", &json!({"token": "nope-nope-nope-nope"})).await;
    r.problem(401);
    let r = server.json("POST", "/api/session", &json!({"token": ANNOTATE})).await;
    assert_eq!(r.status, StatusCode::OK);
    let cookie_header = r.headers.get(header::SET_COOKIE).unwrap().to_str().unwrap().to_string();
    assert!(cookie_header.contains("HttpOnly") && cookie_header.contains("SameSite=Strict"), "{cookie_header}");
    let cookie = cookie_header.split(';').next().unwrap().to_string();
    let csrf = r.json()["csrf"].as_str().unwrap().to_string();
    assert_eq!(r.json()["scope"], "annotate");

    // Reads with the cookie alone.
    assert_eq!(call(&server, "GET", "/api/scenes", None, &[("cookie", &cookie)]).await.status, StatusCode::OK);
    // A change without the CSRF header (what a cross-site form could send) is refused.
    let (ct, body) = crate::fixtures::multipart(&[("depth", ridge_depth().to_png16().unwrap())]);
    let upload = |extra: Vec<(&'static str, String)>| {
        let mut b =
            Request::post("/api/scenes").header(header::CONTENT_TYPE, ct.clone()).header("cookie", cookie.clone());
        for (k, v) in extra {
            b = b.header(k, v);
        }
        b.body(Body::from(body.clone())).unwrap()
    };
    server.send(upload(vec![])).await.problem(403);
    server.send(upload(vec![("x-csrf-token", "0".repeat(32))])).await.problem(403);
    assert_eq!(server.send(upload(vec![("x-csrf-token", csrf.clone())])).await.status, StatusCode::CREATED);
    // The session carries its token's scope: no deleting.
    let r = call(&server, "DELETE", "/api/scenes/1", None, &[("cookie", &cookie), ("x-csrf-token", &csrf)]).await;
    r.problem(403);
    // An unknown session is a 401.
    call(&server, "GET", "/api/scenes", None, &[("cookie", "grasplab_session=feed")]).await.problem(401);
}

#[test]
fn an_open_server_may_only_listen_on_loopback() {
    let open = Config { bind: "0.0.0.0:8080".parse().unwrap(), ..Config::default() };
    let e = open.check_access().unwrap_err().to_string();
    assert!(e.contains("--tokens"), "{e}");
    assert!(Config::default().check_access().is_ok());
    let v6 = Config { bind: "[::1]:8080".parse().unwrap(), ..Config::default() };
    assert!(v6.check_access().is_ok());
    let guarded = Config { bind: "0.0.0.0:8080".parse().unwrap(), tokens: tokens(), ..Config::default() };
    assert!(guarded.check_access().is_ok());
}

#[tokio::test]
async fn every_response_has_a_request_id_and_metrics_count_requests() {
    let server = Server::new();
    let a = server.get("/healthz").await;
    let b = server.get("/api/scenes/999").await;
    let (ia, ib) = (a.headers.get("x-request-id").unwrap(), b.headers.get("x-request-id").unwrap());
    assert_ne!(ia, ib);
    let r = call(&server, "GET", "/healthz", None, &[("x-request-id", "robot-7-cycle-42")]).await;
    assert_eq!(r.headers.get("x-request-id").unwrap(), "robot-7-cycle-42");
    server.state.load_models().await.unwrap();
    let text = String::from_utf8(server.get("/metrics").await.body).unwrap();
    assert!(
        text.contains(r#"grasplab_http_request_duration_seconds_count{method="GET",route="/healthz",status="200"} 2"#),
        "{text}"
    );
    assert!(text.contains(r#"route="/api/scenes/{id}",status="404"}"#), "{text}");
    assert!(text.contains("grasplab_models_loaded 2"), "{text}");
    assert!(text.contains("grasplab_inference_queue_depth 0"));
}

#[tokio::test]
async fn an_online_backup_restores_every_label() {
    let server = Server::new();
    let scene = crate::fixtures::ridge_scene(&server).await;
    let id = scene["id"].as_i64().unwrap();
    let labels =
        json!({"version": 0, "labels": [{"class": "positive", "points": [[30, 20], [46, 20], [46, 28], [30, 28]]}]});
    assert_eq!(server.json("PUT", &format!("/api/scenes/{id}/labels"), &labels).await.status, StatusCode::OK);
    // The server is still running (its connection open, WAL in use) while the backup is taken.
    let out = tempfile::tempdir().unwrap();
    let file = out.path().join("backup.sqlite");
    grasplab::store::backup(server.dir.path(), &file).unwrap();
    assert!(grasplab::store::backup(server.dir.path(), &file).is_err(), "never overwrites");
    // Restore into a fresh data folder and serve from it.
    let restored = tempfile::tempdir().unwrap();
    std::fs::copy(&file, restored.path().join("grasplab.sqlite")).unwrap();
    let store = grasplab::store::Store::open_dir(restored.path()).unwrap();
    assert_eq!(store.integrity_check().unwrap(), Ok(()));
    let (version, got) = store.labels(id).unwrap();
    assert_eq!(version, 1);
    assert_eq!(got.len(), 1);
    assert!(store.image(id, grasplab::store::ImageKind::Ir).unwrap().is_some());
}

#[tokio::test]
async fn every_guarded_route_refuses_strangers_and_lower_scopes() {
    let server = Server::with_config(|c| c.tokens = tokens());
    let secrets = [(INFER, Scope::Infer), (ANNOTATE, Scope::Annotate), (ADMIN, Scope::Admin)];
    for e in grasplab::web::routes() {
        let uri = e.path.replace("{id}", "1").replace("{file}", "ir.png");
        let method = e.method.as_str();
        let stranger = call(&server, method, &uri, None, &[]).await;
        let Some(need) = e.scope else {
            assert_ne!(stranger.status, StatusCode::UNAUTHORIZED, "{method} {uri} is public");
            continue;
        };
        stranger.problem(401);
        assert!(stranger.headers.get(header::WWW_AUTHENTICATE).is_some(), "{method} {uri}");
        for (secret, scope) in secrets {
            let r = call(&server, method, &uri, Some(secret), &[]).await;
            if scope < need {
                let p = r.problem(403);
                assert!(p["detail"].as_str().unwrap().contains(&format!("{need:?}")), "{p}");
            } else {
                assert_ne!(r.status, StatusCode::FORBIDDEN, "{scope:?} {method} {uri}");
                assert_ne!(r.status, StatusCode::UNAUTHORIZED, "{scope:?} {method} {uri}");
            }
        }
    }
}

#[tokio::test]
async fn requests_the_router_does_not_serve_need_a_credential_too() {
    let server = Server::with_config(|c| c.tokens = tokens());
    // An unknown path, and a guarded path with a method it does not have: strangers get the 401
    // every guarded route gives them.
    call(&server, "GET", "/wp-admin/x.php", None, &[]).await.problem(401);
    call(&server, "PATCH", "/api/scenes", None, &[]).await.problem(401);
    // With a credential, what is (not) there.
    let p = call(&server, "GET", "/wp-admin/x.php", Some(INFER), &[]).await.problem(404);
    assert_eq!(p["detail"], "no such route");
    assert_eq!(call(&server, "PATCH", "/api/scenes", Some(ANNOTATE), &[]).await.status, StatusCode::METHOD_NOT_ALLOWED);
    // A public path with another method stays open.
    assert_eq!(call(&server, "POST", "/healthz", None, &[]).await.status, StatusCode::METHOD_NOT_ALLOWED);
}

#[tokio::test]
async fn metrics_label_requests_by_the_route_they_matched() {
    let server = Server::new();
    server.get("/api/scenes/abc").await.problem(400);
    server.get("/api/scenes/7/labels").await.problem(404);
    server.get("/wp-admin/x.php").await.problem(404);
    server.get("/static/../../etc/passwd").await.problem(404);
    assert_eq!(server.raw("POST", "/healthz", "text/plain", vec![]).await.status, StatusCode::METHOD_NOT_ALLOWED);
    let text = String::from_utf8(server.get("/metrics").await.body).unwrap();
    let count = |route: &str, status: u16| {
        let key = format!(
            "grasplab_http_request_duration_seconds_count{{method=\"{}\",route=\"{route}\",status=\"{status}\"}}",
            if status == 405 { "POST" } else { "GET" }
        );
        text.lines().find_map(|l| l.strip_prefix(&key)).map(|n| n.trim().to_string())
    };
    assert_eq!(count("/api/scenes/{id}", 400).as_deref(), Some("1"), "{text}");
    assert_eq!(count("/api/scenes/{id}/labels", 404).as_deref(), Some("1"), "{text}");
    assert_eq!(count("unmatched", 404).as_deref(), Some("2"), "{text}");
    assert_eq!(count("/healthz", 405).as_deref(), Some("1"), "{text}");
    // Only templates of the route table (and `unmatched`) are labels.
    let templates: Vec<&str> = grasplab::web::routes().iter().map(|e| e.path).collect();
    for line in text.lines().filter(|l| l.starts_with("grasplab_http_request_duration_seconds_count")) {
        let route = line.split("route=\"").nth(1).and_then(|r| r.split('"').next()).unwrap();
        assert!(route == "unmatched" || templates.contains(&route), "{line}");
    }
}
