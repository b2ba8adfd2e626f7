//! Access control: API tokens with scopes, browser sessions with an anti-CSRF token.
//!
//! Tokens come from a TOML file of `[[token]]` tables (`name`, `secret`, `scopes`); clients send
//! `Authorization: Bearer SECRET`. Scopes nest: `infer` may call /classify, /multigrasp and read
//! the model list; `annotate` may also read and write scenes and labels; `admin` may also delete
//! scenes, reload models and read /metrics. Which route needs which scope is said once, in the
//! route table of [`router`](super::router): each scope's routes sit behind [`guard`]'s route
//! layer. The annotator signs in once (`POST /api/session` with a token) and
//! gets an HttpOnly, SameSite=Strict cookie; with the cookie, state-changing requests must carry
//! the session's `X-CSRF-Token`. With no tokens configured every request is let in — allowed only
//! on a loopback address (see [`Config::check_access`](super::Config)).

use std::collections::HashMap;
use std::io::Read as _;
use std::path::Path;
use std::sync::Mutex;

use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::{Json, Router};
use serde::Deserialize;

pub use super::wire::Scope;
use super::wire::{Session, SignIn};
use super::{AppError, AppState};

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
struct SessionState {
    name: String,
    scope: Scope,
    csrf: String,
}

/// The tokens and the live sessions.
#[derive(Debug, Default)]
pub struct Access {
    tokens: Vec<Token>,
    sessions: Mutex<HashMap<String, SessionState>>,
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

/// Who sent the request (the token's or the session's name, and its scope), or the 401/403 that
/// refuses it: no or an unknown credential, or a session's change without its CSRF token.
fn credential(access: &Access, req: &Request) -> Result<(String, Scope), Response> {
    let bearer = req.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
    if let Some(auth) = bearer {
        let Some(secret) = auth.strip_prefix("Bearer ") else {
            return Err(unauthorized("the Authorization header must be `Bearer SECRET`"));
        };
        return access
            .token(secret.trim())
            .and_then(|t| t.scope().map(|s| (t.name.clone(), s)))
            .ok_or_else(|| unauthorized("unknown API token"));
    }
    let Some(id) = cookie_value(req, COOKIE) else {
        return Err(unauthorized("this server needs an API token: send `Authorization: Bearer SECRET`"));
    };
    let session = access.sessions.lock().ok().and_then(|s| s.get(id).cloned());
    let Some(session) = session else { return Err(unauthorized("the session has expired; sign in again")) };
    let safe = matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    let csrf = req.headers().get(CSRF_HEADER).and_then(|v| v.to_str().ok());
    if !safe && !csrf.is_some_and(|c| same(c, &session.csrf)) {
        return Err(forbidden(format!(
            "a {} with a session cookie needs the session's {CSRF_HEADER} header",
            req.method()
        )));
    }
    Ok((session.name, session.scope))
}

/// Lets a request through if the server is open or its credential's scope covers `need`;
/// otherwise the 401 or 403 to answer.
fn check(access: &Access, need: Scope, req: &Request) -> Result<(), Response> {
    if !access.enabled() {
        return Ok(());
    }
    let (name, scope) = credential(access, req)?;
    if scope < need {
        let path = req.uri().path();
        tracing::info!(token = %name, %path, "refused: scope too low");
        return Err(forbidden(format!("token {name:?} has scope {scope:?}; {} {path} needs {need:?}", req.method())));
    }
    Ok(())
}

/// The middleware of one scope's routes: the request goes on if its credential covers `need`.
async fn require(State((state, need)): State<(AppState, Scope)>, req: Request, next: Next) -> Response {
    match check(state.access(), need, &req) {
        Ok(()) => next.run(req).await,
        Err(refused) => refused,
    }
}

/// Puts every route of `routes` behind `need`. A route layer: it runs once a route has matched
/// (before the handler's extractors), so requests the router does not serve reach the fallbacks
/// below instead.
pub(super) fn guard(routes: Router<AppState>, state: &AppState, need: Scope) -> Router<AppState> {
    routes.route_layer(axum::middleware::from_fn_with_state((state.clone(), need), require))
}

/// What a request the router does not serve (an unknown path, or a guarded path with another
/// method) needs before it is told so: any valid credential. Strangers get the 401 that every
/// guarded route answers them, and learn nothing about which paths exist.
const UNSERVED: Scope = Scope::Infer;

/// The router's fallback: 404 problem+json, behind [`UNSERVED`].
pub(super) async fn no_route(State(state): State<AppState>, req: Request) -> Response {
    match check(state.access(), UNSERVED, &req) {
        Ok(()) => AppError::not_found("no such route").into_response(),
        Err(refused) => refused,
    }
}

/// A guarded path's answer to a method it does not have: an empty 405 (axum adds `Allow`),
/// behind [`UNSERVED`].
pub(super) async fn no_method(State(state): State<AppState>, req: Request) -> Response {
    match check(state.access(), UNSERVED, &req) {
        Ok(()) => StatusCode::METHOD_NOT_ALLOWED.into_response(),
        Err(refused) => refused,
    }
}

/// `POST /api/session` ([`SignIn`]): a browser session with that token's scope. Answers the
/// [`Session`] with the CSRF token to send as `X-CSRF-Token` and sets the HttpOnly,
/// SameSite=Strict cookie.
pub async fn sign_in(
    State(state): State<AppState>,
    body: Result<Json<SignIn>, axum::extract::rejection::JsonRejection>,
) -> Result<Response, AppError> {
    let Json(req) = body?;
    let access = state.access();
    if !access.enabled() {
        let open = Session { csrf: None, name: None, open: true, scope: Scope::Admin };
        return Ok(Json(open).into_response());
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
        .insert(id.clone(), SessionState { name: token.name.clone(), scope, csrf: csrf.clone() });
    let cookie = format!("{COOKIE}={id}; HttpOnly; SameSite=Strict; Path=/");
    let answer = Session { csrf: Some(csrf), name: Some(token.name.clone()), open: false, scope };
    let mut res = Json(answer).into_response();
    res.headers_mut().insert(header::SET_COOKIE, HeaderValue::from_str(&cookie).map_err(AppError::internal)?);
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scope of the route serving `method path` (a template, as the router declares it).
    fn scope_of(method: Method, path: &str) -> Option<Scope> {
        let all = crate::web::routes();
        let e = all.iter().find(|e| e.method == method && e.path == path);
        e.unwrap_or_else(|| panic!("no route {method} {path}")).scope
    }

    #[test]
    fn routes_need_the_documented_scopes() {
        let g = Method::GET;
        assert_eq!(scope_of(g.clone(), "/healthz"), None);
        assert_eq!(scope_of(g.clone(), "/static/{file}"), None);
        assert_eq!(scope_of(Method::POST, "/api/session"), None);
        assert_eq!(scope_of(Method::POST, "/classify"), Some(Scope::Infer));
        assert_eq!(scope_of(Method::POST, "/multigrasp"), Some(Scope::Infer));
        assert_eq!(scope_of(g.clone(), "/api/models"), Some(Scope::Infer));
        assert_eq!(scope_of(g.clone(), "/api/scenes"), Some(Scope::Annotate));
        assert_eq!(scope_of(Method::PUT, "/api/scenes/{id}/labels"), Some(Scope::Annotate));
        assert_eq!(scope_of(Method::POST, "/api/scenes/{id}/classify"), Some(Scope::Annotate));
        assert_eq!(scope_of(Method::DELETE, "/api/scenes/{id}"), Some(Scope::Admin));
        assert_eq!(scope_of(Method::POST, "/api/models/reload"), Some(Scope::Admin));
        assert_eq!(scope_of(g, "/metrics"), Some(Scope::Admin));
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
