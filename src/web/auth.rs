//! Access control: API tokens with scopes, browser sessions with an anti-CSRF token.
//!
//! Tokens come from a TOML file of `[[token]]` tables (`name`, `secret`, `scopes`); clients send
//! `Authorization: Bearer SECRET`. Scopes nest: `infer` may call /classify, /multigrasp and read
//! the model list; `annotate` may also read and write scenes and labels; `admin` may also delete
//! scenes and reload models. The annotator signs in once (`POST /api/session` with a token) and
//! gets an HttpOnly, SameSite=Strict cookie; with the cookie, state-changing requests must carry
//! the session's `X-CSRF-Token`. With no tokens configured every request is let in — allowed only
//! on a loopback address (see [`Config::check_access`](super::Config)).

use std::collections::HashMap;
use std::io::Read as _;
use std::path::Path;
use std::sync::Mutex;

use axum::Json;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::json;

use super::{AppError, AppState};

/// What a credential may do; each scope includes the ones before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scope {
    /// /classify, /multigrasp, the model list.
    Infer,
    /// Also scenes and labels.
    Annotate,
    /// Also deleting scenes and reloading models.
    Admin,
}

/// One configured API token.
#[derive(Clone, Deserialize)]
pub struct Token {
    /// Who holds it (logged; never the secret).
    pub name: String,
    /// The bearer secret.
    pub secret: String,
    /// Its scopes; the highest counts.
    pub scopes: Vec<Scope>,
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The configuration is logged at start: never the secret.
        f.debug_struct("Token")
            .field("name", &self.name)
            .field("secret", &"<redacted>")
            .field("scopes", &self.scopes)
            .finish()
    }
}

impl Token {
    fn scope(&self) -> Option<Scope> {
        self.scopes.iter().copied().max()
    }
}

/// Why a token file was refused.
#[derive(Debug, thiserror::Error)]
pub enum TokenFileError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed or a token is invalid.
    #[error("{path}: {detail}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        detail: String,
    },
}

#[derive(Deserialize)]
struct TokenFile {
    #[serde(default)]
    token: Vec<Token>,
}

/// Reads a token file: `[[token]]` tables with `name`, `secret` (at least 16 characters) and
/// `scopes` (`infer`, `annotate`, `admin`).
pub fn read_tokens(path: &Path) -> Result<Vec<Token>, TokenFileError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| TokenFileError::Read { path: p.clone(), source })?;
    let invalid = |detail: String| TokenFileError::Invalid { path: p.clone(), detail };
    let file: TokenFile = toml::from_str(&text).map_err(|e| invalid(e.to_string()))?;
    if file.token.is_empty() {
        return Err(invalid("no [[token]] table".into()));
    }
    for (i, t) in file.token.iter().enumerate() {
        if t.secret.chars().count() < 16 {
            return Err(invalid(format!("token {i} ({}): the secret must have at least 16 characters", t.name)));
        }
        if t.scopes.is_empty() {
            return Err(invalid(format!("token {i} ({}): no scopes", t.name)));
        }
        if file.token[..i].iter().any(|o| o.secret == t.secret) {
            return Err(invalid(format!("token {i} ({}): the same secret as another token", t.name)));
        }
    }
    Ok(file.token)
}

/// A signed-in browser session.
#[derive(Debug, Clone)]
struct Session {
    name: String,
    scope: Scope,
    csrf: String,
}

/// The tokens and the live sessions.
#[derive(Debug, Default)]
pub struct Access {
    tokens: Vec<Token>,
    sessions: Mutex<HashMap<String, Session>>,
}

/// The session cookie's name.
pub const COOKIE: &str = "grasplab_session";
/// The anti-CSRF header a session's state-changing requests carry.
pub const CSRF_HEADER: &str = "x-csrf-token";

/// Compares secrets in time independent of where they differ.
fn same(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// 128 random bits, hex: session ids and CSRF tokens.
fn random_hex() -> Result<String, AppError> {
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(|e| AppError::internal(format!("no randomness: {e}")))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

impl Access {
    /// Access with these tokens (none: everything is open).
    pub fn new(tokens: Vec<Token>) -> Self {
        Self { tokens, sessions: Mutex::new(HashMap::new()) }
    }

    /// Whether any token is configured.
    pub fn enabled(&self) -> bool {
        !self.tokens.is_empty()
    }

    fn token(&self, secret: &str) -> Option<&Token> {
        // Check every token, so the time does not tell which one matched.
        self.tokens.iter().fold(None, |found, t| if same(&t.secret, secret) { Some(t) } else { found })
    }
}

/// The scope a route needs; `None` for the open ones (health, the page, its assets, signing in).
fn required(method: &Method, path: &str) -> Option<Scope> {
    let open = ["/", "/healthz", "/readyz", "/api/session", "/openapi.json"];
    if open.contains(&path) || path.starts_with("/static/") {
        return None;
    }
    if path == "/classify" || path == "/multigrasp" || (path == "/api/models" && method == Method::GET) {
        return Some(Scope::Infer);
    }
    if path.starts_with("/api/models") || path == "/metrics" {
        return Some(Scope::Admin);
    }
    if method == Method::DELETE {
        return Some(Scope::Admin);
    }
    Some(Scope::Annotate)
}

fn cookie_value<'a>(req: &'a Request, name: &str) -> Option<&'a str> {
    req.headers()
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .find_map(|v| v.split(';').filter_map(|kv| kv.trim().split_once('=')).find(|(k, _)| *k == name).map(|(_, v)| v))
}

fn unauthorized(detail: &str) -> Response {
    let mut res = AppError::new(StatusCode::UNAUTHORIZED, "Unauthorized", detail).into_response();
    res.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer realm=\"grasplab\""));
    res
}

fn forbidden(detail: String) -> Response {
    AppError::new(StatusCode::FORBIDDEN, "Forbidden", detail).into_response()
}

/// The middleware: lets a request through if its credential's scope covers the route.
pub async fn require(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let access = state.access();
    let Some(need) = required(req.method(), req.uri().path()) else { return next.run(req).await };
    if !access.enabled() {
        return next.run(req).await;
    }
    let bearer = req.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
    let (name, scope) = if let Some(auth) = bearer {
        let Some(secret) = auth.strip_prefix("Bearer ") else {
            return unauthorized("the Authorization header must be `Bearer SECRET`");
        };
        match access.token(secret.trim()).and_then(|t| t.scope().map(|s| (t.name.clone(), s))) {
            Some(found) => found,
            None => return unauthorized("unknown API token"),
        }
    } else if let Some(id) = cookie_value(&req, COOKIE) {
        let session = access.sessions.lock().ok().and_then(|s| s.get(id).cloned());
        let Some(session) = session else { return unauthorized("the session has expired; sign in again") };
        let safe = matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
        let csrf = req.headers().get(CSRF_HEADER).and_then(|v| v.to_str().ok());
        if !safe && !csrf.is_some_and(|c| same(c, &session.csrf)) {
            return forbidden(format!(
                "a {} with a session cookie needs the session's {CSRF_HEADER} header",
                req.method()
            ));
        }
        (session.name, session.scope)
    } else {
        return unauthorized("this server needs an API token: send `Authorization: Bearer SECRET`");
    };
    if scope < need {
        let path = req.uri().path().to_string();
        tracing::info!(token = %name, %path, "refused: scope too low");
        return forbidden(format!("token {name:?} has scope {scope:?}; {} {path} needs {need:?}", req.method()));
    }
    next.run(req).await
}

/// Body of `POST /api/session`.
#[derive(Deserialize)]
pub struct SignIn {
    /// An API token's secret.
    token: String,
}

/// `POST /api/session` (`{"token"}`): a browser session with that token's scope. Answers the
/// CSRF token to send as `X-CSRF-Token` and sets the HttpOnly, SameSite=Strict cookie.
pub async fn sign_in(
    State(state): State<AppState>,
    body: Result<Json<SignIn>, axum::extract::rejection::JsonRejection>,
) -> Result<Response, AppError> {
    let Json(req) = body?;
    let access = state.access();
    if !access.enabled() {
        return Ok(Json(json!({"name": null, "scope": "admin", "csrf": null, "open": true})).into_response());
    }
    let Some(token) = access.token(req.token.trim()) else {
        return Ok(unauthorized("unknown API token"));
    };
    let scope = token.scope().unwrap_or(Scope::Infer);
    let (id, csrf) = (random_hex()?, random_hex()?);
    access
        .sessions
        .lock()
        .map_err(|_| AppError::internal("session lock poisoned"))?
        .insert(id.clone(), Session { name: token.name.clone(), scope, csrf: csrf.clone() });
    let cookie = format!("{COOKIE}={id}; HttpOnly; SameSite=Strict; Path=/");
    let mut res = Json(json!({"name": token.name, "scope": scope, "csrf": csrf, "open": false})).into_response();
    res.headers_mut().insert(header::SET_COOKIE, HeaderValue::from_str(&cookie).map_err(AppError::internal)?);
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn routes_need_the_documented_scopes() {
        let g = Method::GET;
        assert_eq!(required(&g, "/healthz"), None);
        assert_eq!(required(&g, "/static/annotator.js"), None);
        assert_eq!(required(&Method::POST, "/classify"), Some(Scope::Infer));
        assert_eq!(required(&g, "/api/models"), Some(Scope::Infer));
        assert_eq!(required(&g, "/api/scenes"), Some(Scope::Annotate));
        assert_eq!(required(&Method::PUT, "/api/scenes/3/labels"), Some(Scope::Annotate));
        assert_eq!(required(&Method::DELETE, "/api/scenes/3"), Some(Scope::Admin));
        assert_eq!(required(&Method::POST, "/api/models/reload"), Some(Scope::Admin));
        assert!(Scope::Admin > Scope::Annotate && Scope::Annotate > Scope::Infer);
    }

    #[test]
    fn token_files_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.toml");
        std::fs::write(&p, "[[token]]\nname = \"cell\"\nsecret = \"0123456789abcdef\"\nscopes = [\"infer\"]\n")
            .unwrap();
        let t = read_tokens(&p).unwrap();
        assert_eq!((t[0].name.as_str(), t[0].scope()), ("cell", Some(Scope::Infer)));
        std::fs::write(&p, "[[token]]\nname = \"x\"\nsecret = \"short\"\nscopes = [\"admin\"]\n").unwrap();
        assert!(read_tokens(&p).unwrap_err().to_string().contains("16"));
        std::fs::write(&p, "[[token]]\nname = \"x\"\nsecret = \"0123456789abcdef\"\nscopes = [\"root\"]\n").unwrap();
        assert!(read_tokens(&p).is_err());
        assert!(same("abc", "abc") && !same("abc", "abd") && !same("abc", "ab"));
    }
}
