//! The client side of `grasplab serve --backend URL`: the networks run on a remote Open
//! Inference Protocol v2 server (another grasplab in role inference, Triton, KServe), while
//! patches are cut here.
//!
//! Each call is one `POST /v2/models/{name}/infer` with the binary tensor extension (raw
//! little-endian FP32 after the JSON header: no text encoding of 50 000 floats per patch), under
//! a timeout. A backend that cannot be reached or does not answer in time is
//! [`RemoteError::Unavailable`] (503); one that answers anything but the scores asked for is
//! [`RemoteError::BadAnswer`] (502). Nothing it sends can make this side panic.
//!
//! The HTTP client is hyper-util's (already in the dependency tree under axum), not reqwest:
//! one more HTTP stack would cost a download and minutes of build for what 60 lines do here.

use std::time::Duration;

use axum::body::Body;
use axum::http::{Request, Uri, header};
use hyper_util::client::legacy::Client;
use hyper_util::client::legacy::connect::HttpConnector;
use hyper_util::rt::TokioExecutor;
use serde_json::{Value, json};

use super::oip::{BINARY_HEADER, parse_body};
use crate::classifier::{Remote, RemoteError};
use crate::patch::INPUT_SIZE;

/// Largest backend answer read, bytes (scores are 4 bytes a pose; this is far beyond any).
const MAX_ANSWER: usize = 64 * 1024 * 1024;

/// Why a backend URL cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BackendUrlError(String);

/// A remote OIP v2 server that runs the networks.
pub struct Backend {
    base: String,
    client: Client<HttpConnector, Body>,
    runtime: tokio::runtime::Handle,
    timeout: Duration,
}

impl Backend {
    /// A backend at `url` (`http://HOST:PORT`, optionally with a path prefix), each call bounded
    /// by `timeout`. Calls run on `runtime`, from any thread that is not one of its own workers
    /// (inference jobs run on the blocking pool and rayon).
    pub fn new(url: &str, timeout: Duration, runtime: tokio::runtime::Handle) -> Result<Self, BackendUrlError> {
        let base = Self::check_url(url)?;
        let mut connector = HttpConnector::new();
        connector.set_connect_timeout(Some(timeout));
        connector.set_nodelay(true);
        let client = Client::builder(TokioExecutor::new()).build(connector);
        Ok(Self { base, client, runtime, timeout })
    }

    /// The backend's base URL without a trailing slash, if `url` is one this client can call.
    pub fn check_url(url: &str) -> Result<String, BackendUrlError> {
        let base = url.trim_end_matches('/').to_string();
        let uri: Uri = base.parse().map_err(|e| BackendUrlError(format!("not a URL: {e}")))?;
        if uri.scheme_str() != Some("http") || uri.host().is_none() || uri.query().is_some() {
            return Err(BackendUrlError("must be http://HOST:PORT (TLS belongs to the ingress or a sidecar)".into()));
        }
        Ok(base)
    }

    async fn call(
        &self,
        model: &str,
        channels: usize,
        patches: &[f32],
        poses: &[f32],
        n: usize,
    ) -> Result<Vec<f32>, RemoteError> {
        let p = patches.len() / (channels * INPUT_SIZE * INPUT_SIZE).max(1);
        let request_head = json!({
            "inputs": [
                {"name": "patches", "datatype": "FP32", "shape": [p, channels, INPUT_SIZE, INPUT_SIZE],
                 "parameters": {"binary_data_size": patches.len() * 4}},
                {"name": "poses", "datatype": "FP32", "shape": [p, n, 3], "parameters": {"binary_data_size": poses.len() * 4}},
            ],
            "outputs": [{"name": "success", "parameters": {"binary_data": true}}],
        })
        .to_string();
        let mut body = Vec::with_capacity(request_head.len() + 4 * (patches.len() + poses.len()));
        body.extend_from_slice(request_head.as_bytes());
        for v in patches.iter().chain(poses) {
            body.extend_from_slice(&v.to_le_bytes());
        }
        let uri = format!("{}/v2/models/{model}/infer", self.base);
        let req = Request::post(uri.as_str())
            .header(header::CONTENT_TYPE, "application/octet-stream")
            .header(BINARY_HEADER, request_head.len())
            .body(Body::from(body))
            .map_err(|e| RemoteError::Unavailable(format!("{uri}: {e}")))?;
        let exchange = async {
            let res = self.client.request(req).await.map_err(|e| RemoteError::Unavailable(format!("{uri}: {e}")))?;
            let status = res.status();
            let json_len = res.headers().get(BINARY_HEADER).cloned();
            let bytes = axum::body::to_bytes(Body::new(res.into_body()), MAX_ANSWER)
                .await
                .map_err(|e| RemoteError::BadAnswer(format!("{uri}: reading the answer: {e}")))?;
            Ok::<_, RemoteError>((status, json_len, bytes))
        };
        let (status, json_len, bytes) = tokio::time::timeout(self.timeout, exchange).await.map_err(|_| {
            RemoteError::Unavailable(format!("{uri}: no answer within {} s", self.timeout.as_secs_f64()))
        })??;
        if !status.is_success() {
            let said =
                serde_json::from_slice::<Value>(&bytes).ok().and_then(|v| v["error"].as_str().map(str::to_string));
            let detail = format!("{uri}: {status}{}", said.map(|s| format!(": {s}")).unwrap_or_default());
            return Err(if status.as_u16() == 503 || status.as_u16() == 429 {
                RemoteError::Unavailable(detail)
            } else {
                RemoteError::BadAnswer(detail)
            });
        }
        let bad = |what: String| RemoteError::BadAnswer(format!("{uri}: {what}"));
        let json_len =
            json_len.map(|v| v.to_str().ok().and_then(|s| s.trim().parse::<usize>().ok())).map(|v| v.ok_or(()));
        let json_len = json_len.transpose().map_err(|()| bad(format!("a malformed {BINARY_HEADER} header")))?;
        let (head, binary) = parse_body(&bytes, json_len).map_err(bad)?;
        let outputs = head["outputs"].as_array().ok_or_else(|| bad("no outputs".into()))?;
        let mut offset = 0usize;
        for out in outputs {
            let size = out["parameters"]["binary_data_size"].as_u64().map(|s| s as usize);
            if out["name"] != "success" {
                offset += size.unwrap_or(0);
                continue;
            }
            if out["datatype"] != "FP32" {
                return Err(bad(format!("success is {}, not FP32", out["datatype"])));
            }
            let scores = match size {
                Some(size) => {
                    let chunk = offset
                        .checked_add(size)
                        .and_then(|end| binary.get(offset..end))
                        .ok_or_else(|| bad("success's binary data runs past the body".into()))?;
                    if size % 4 != 0 {
                        return Err(bad(format!("success has {size} bytes, not whole FP32s")));
                    }
                    chunk.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
                }
                None => out["data"]
                    .as_array()
                    .ok_or_else(|| bad("success has no data".into()))?
                    .iter()
                    .map(|v| v.as_f64().map(|f| f as f32).ok_or_else(|| bad(format!("success holds {v}"))))
                    .collect::<Result<Vec<f32>, _>>()?,
            };
            if scores.len() != p * n {
                return Err(bad(format!("{} scores for [{p}, {n}] poses", scores.len())));
            }
            return Ok(scores);
        }
        Err(bad("no output named success".into()))
    }
}

impl Remote for Backend {
    fn score_batch(
        &self,
        model: &str,
        channels: usize,
        patches: &[f32],
        poses: &[f32],
        n: usize,
    ) -> Result<Vec<f32>, RemoteError> {
        // Inference jobs run on the blocking pool or rayon, never on a runtime worker, so
        // blocking on the call here is what those threads are for.
        self.runtime.block_on(self.call(model, channels, patches, poses, n))
    }

    fn location(&self) -> String {
        self.base.clone()
    }
}
