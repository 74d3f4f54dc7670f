//! `GET /api/v1/runs/{id}/live`: a WebSocket of the run's frames.
//!
//! Each client gets its own subscription on the run's control socket (the run writes
//! frames without ever blocking its logger and counts what a slow reader lost). Between the
//! socket and the WebSocket, the service queues at most `--max-client-queue-bytes` per
//! client; a frame that does not fit is dropped, and the next frame's `lost_frames` counts
//! it too.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use axum::Extension;
use serde_json::{json, Value};

use crate::api::{ApiError, AppState, Authed};

/// The subprotocol the service answers with; a client may offer `bearer.TOKEN` beside it.
pub const PROTOCOL: &str = "rt-runner.v1";

/// The WebSocket handler.
pub async fn live(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
    Query(q): Query<HashMap<String, String>>,
    authed: Option<Extension<Authed>>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Response {
    match open(st, id, q, authed.is_some(), headers, ws).await {
        Ok(r) => r,
        Err(e) => e.into_response(),
    }
}

async fn open(
    st: Arc<AppState>,
    id: String,
    q: HashMap<String, String>,
    authed: bool,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    crate::paths::check_name("run", &id).map_err(|e| ApiError::new(400, e))?;
    if !authed {
        let token = st.cfg.token.as_deref().unwrap_or("");
        let by_ticket = q
            .get("ticket")
            .is_some_and(|t| st.tickets.take_live(t, &id));
        let by_protocol = headers
            .get_all(header::SEC_WEBSOCKET_PROTOCOL)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .filter_map(|p| p.trim().strip_prefix("bearer."))
            .any(|t| crate::auth::token_matches(token, t));
        if !by_ticket && !by_protocol {
            return Err(ApiError::new(
                401,
                "missing token: send Authorization: Bearer TOKEN, the subprotocol bearer.TOKEN, or ?ticket= from POST /api/v1/tickets",
            ));
        }
    }
    let ws = ws.map_err(|e| ApiError::new(400, format!("not a WebSocket request: {e}")))?;
    let c = st
        .runs
        .current_if(&id)
        .ok_or_else(|| ApiError::new(409, format!("run {id} is not running")))?;
    let permit = st.live.clone().try_acquire_owned().map_err(|_| {
        ApiError::new(
            503,
            format!(
                "too many live clients: at most {} (--max-live-clients)",
                st.cfg.limits.live_clients
            ),
        )
    })?;
    let columns = crate::validate::columns(q.get("columns").map(String::as_str).unwrap_or(""))
        .map_err(|e| ApiError::new(400, e))?;
    let max_fps = match q.get("max_fps") {
        None => 30,
        Some(s) => s
            .parse::<u32>()
            .ok()
            .filter(|n| (1..=30).contains(n))
            .ok_or_else(|| ApiError::new(400, format!("max_fps {s:?}: must be 1 to 30")))?,
    };
    let mut sub = json!({"op": "subscribe", "max_fps": max_fps});
    if !columns.is_empty() {
        sub["columns"] = json!(columns);
    }
    let (answer, lines) =
        crate::control::open(&c.socket, &sub, std::time::Duration::from_secs(5)).await?;
    let limit = st.cfg.limits.client_queue_bytes;
    let first = json!({"type": "subscribed", "id": id, "columns": answer.get("columns").cloned().unwrap_or(Value::Null)});
    Ok(ws
        .protocols([PROTOCOL])
        .max_message_size(64 * 1024)
        .on_upgrade(move |socket| async move {
            let _permit = permit;
            pump(socket, lines, first, limit).await;
        }))
}

async fn pump(mut socket: WebSocket, mut lines: crate::control::Lines, first: Value, limit: usize) {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<(String, bool)>();
    let queued = Arc::new(AtomicUsize::new(0));
    let q2 = queued.clone();
    let reader = tokio::spawn(async move {
        let mut dropped: u64 = 0;
        let first = first.to_string();
        q2.fetch_add(first.len(), Ordering::Relaxed);
        let _ = tx.send((first, false));
        loop {
            let v = match lines.next().await {
                Ok(Some(v)) => v,
                _ => {
                    let _ = tx.send((
                        json!({"type": "end", "stop_reason": Value::Null}).to_string(),
                        true,
                    ));
                    return;
                }
            };
            let end = v.get("type").and_then(Value::as_str) == Some("end");
            let mut v = v;
            if dropped > 0 && v.get("type").and_then(Value::as_str) == Some("frame") {
                let lost = v.get("lost_frames").and_then(Value::as_u64).unwrap_or(0);
                v["lost_frames"] = json!(lost + dropped);
            }
            let text = v.to_string();
            if !end && q2.load(Ordering::Relaxed).saturating_add(text.len()) > limit {
                dropped += 1;
                continue;
            }
            dropped = 0;
            q2.fetch_add(text.len(), Ordering::Relaxed);
            if tx.send((text, end)).is_err() || end {
                return;
            }
        }
    });
    loop {
        tokio::select! {
            item = rx.recv() => {
                let Some((text, end)) = item else { break };
                let n = text.len();
                let sent = socket.send(Message::Text(text.into())).await;
                queued.fetch_sub(n, Ordering::Relaxed);
                if sent.is_err() || end {
                    break;
                }
            }
            incoming = socket.recv() => {
                match incoming {
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                    _ => {}
                }
            }
        }
    }
    reader.abort();
    let _ = socket.send(Message::Close(None)).await;
}
