/**
 * The annotator's JSON API client: `api` (problem+json errors as `ApiError`, one sign-in with an API token on a
 * 401, the CSRF token on every state-changing request) and `loadImage` for the scene images.
 */

/**
 * A failed request: `status` (0 for a network failure), the problem+json body (`title`, `detail`, …) and
 * `retryAfter`, the seconds of a 503's `Retry-After` header (null without one).
 */
export class ApiError extends Error {
  constructor(status, problem, retryAfter = null) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
    this.retryAfter = retryAfter;
  }
}

/** The session's anti-CSRF token, once signed in on a server with API tokens (kept for the tab's life). */
let csrfToken = sessionStorage.getItem('grasplab.csrf');

/**
 * Signs in with an API token (asked for once) so the browser gets its HttpOnly session cookie; the
 * CSRF token it answers goes with every state-changing request. Resolves false if the user gives none.
 */
async function signIn(reason) {
  const token = window.prompt(`${reason}\n\nThis server needs an API token (annotate or admin scope):`);
  if (!token) return false;
  const res = await fetch('/api/session', {
    method: 'POST',
    headers: { 'Content-Type': 'application/json', Accept: 'application/json' },
    body: JSON.stringify({ token }),
  });
  if (!res.ok) return signIn('That token was not accepted.');
  const data = await res.json();
  csrfToken = data.csrf;
  if (csrfToken) sessionStorage.setItem('grasplab.csrf', csrfToken);
  return true;
}

/**
 * Sends a JSON request and returns the parsed body; throws `ApiError` on any failure. A 401 asks for
 * an API token once and retries.
 * @param {string} method
 * @param {string} path
 * @param {object} [body]
 */
export async function api(method, path, body, retried = false) {
  const init = { method, headers: { Accept: 'application/json' }, cache: 'no-store' };
  if (body !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  if (csrfToken && method !== 'GET') init.headers['X-CSRF-Token'] = csrfToken;
  let res;
  try {
    res = await fetch(path, init);
  } catch (err) {
    throw new ApiError(0, { title: 'Network error', detail: `Cannot reach the server (${err.message}).` });
  }
  if (res.status === 401 && !retried && (await signIn('Sign in to grasplab.'))) {
    return api(method, path, body, true);
  }
  const text = await res.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = null; // an error page that is not JSON: fall back to its text below
  }
  if (!res.ok) {
    const problem = data && typeof data === 'object' ? data : { title: res.statusText, detail: text.slice(0, 200) };
    const retry = Number.parseInt(res.headers.get('Retry-After') ?? '', 10);
    throw new ApiError(
      res.status,
      { ...problem, detail: problem.detail || problem.title || `HTTP ${res.status}` },
      Number.isFinite(retry) ? retry : null,
    );
  }
  return data;
}

/** Loads an image; rejects when it does not decode (404, 409, …). */
export function loadImage(url) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => reject(new Error(`cannot load ${url}`));
    img.src = url;
  });
}
