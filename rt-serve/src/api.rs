//! The HTTP JSON API under `/api/v1`, the console's files at `/`, and the guard every
//! request passes: token, `Host` check, content type.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::body::{Body, Bytes};
use axum::extract::{Path, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::{json, Value};

use crate::auth::{self, TicketKind, Tickets};
use crate::runs::{Runs, StartPlan};
use crate::{validate, Config};

/// What every handler shares.
pub struct AppState {
    /// The service's configuration.
    pub cfg: Config,
    /// The runs.
    pub runs: Arc<Runs>,
    /// Tickets for the browser's WebSocket and links.
    pub tickets: Tickets,
    /// One permit per live client.
    pub live: Arc<tokio::sync::Semaphore>,
    doctor: Mutex<Option<(Instant, Value)>>,
}

impl AppState {
    /// The state of a service with `cfg` (its root canonical).
    pub fn new(cfg: Config) -> Arc<Self> {
        let runs = Arc::new(Runs::new(cfg.root.clone(), cfg.exe.clone()));
        let live = Arc::new(tokio::sync::Semaphore::new(cfg.limits.live_clients));
        Arc::new(AppState {
            cfg,
            runs,
            tickets: Tickets::default(),
            live,
            doctor: Mutex::new(None),
        })
    }
}

/// An API failure: a status and one line, as `{"error": "..."}` (with more fields for some).
#[derive(Debug)]
pub struct ApiError {
    /// The HTTP status.
    pub status: StatusCode,
    /// One line.
    pub message: String,
    /// Further fields of the answer (`"running"` for a 409).
    pub extra: Option<(&'static str, Value)>,
}

impl ApiError {
    /// An error with `status` and the first line of `message`.
    pub fn new(status: u16, message: impl Into<String>) -> Self {
        let message: String = message.into();
        ApiError {
            status: StatusCode::from_u16(status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR),
            message: message.lines().next().unwrap_or("").to_string(),
            extra: None,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut body = json!({ "error": self.message });
        if let Some((k, v)) = self.extra {
            body[k] = v;
        }
        (self.status, Json(body)).into_response()
    }
}

impl From<crate::control::ControlError> for ApiError {
    fn from(e: crate::control::ControlError) -> Self {
        ApiError::new(e.code, e.message)
    }
}

type ApiResult = Result<Response, ApiError>;

/// The service's router: the console, the API, and the guard around both.
pub fn router(state: Arc<AppState>) -> Router {
    let api = Router::new()
        .route("/health", get(health))
        .route("/target", get(target))
        .route("/runs", get(list_runs).post(start_run))
        .route("/runfiles", get(run_files))
        .route("/runs/{id}", get(get_run))
        .route("/runs/{id}/stop", post(stop_run))
        .route("/runs/{id}/parameters", post(set_parameters))
        .route("/runs/{id}/files/{name}", get(get_file))
        .route("/runs/{id}/archive", get(archive))
        .route("/runs/{id}/live", get(crate::live::live))
        .route("/tickets", post(new_ticket))
        .route("/view/{ticket}/{name}", get(view_file))
        .route("/bundles", post(crate::bundle::upload))
        .fallback(|| async { ApiError::new(404, "no such endpoint") });
    Router::new()
        .route("/", get(crate::console::index))
        .route("/console.js", get(crate::console::script))
        .route("/console.css", get(crate::console::style))
        .nest("/api/v1", api)
        .fallback(|| async { ApiError::new(404, "no such page") })
        .layer(axum::middleware::from_fn_with_state(state.clone(), guard))
        .with_state(state)
}

/// Marks a request whose `Authorization` header carried the token (or that needs none).
#[derive(Clone, Copy)]
pub struct Authed;

/// The guard: the `Host` check without a token, the token on the API, the content type of
/// state-changing requests.
async fn guard(State(st): State<Arc<AppState>>, mut req: Request, next: Next) -> Response {
    let path = req.uri().path().to_string();
    let headers = req.headers();
    match &st.cfg.token {
        None => {
            // Without a token the service listens on loopback only; a page of another
            // site that a browser resolves to 127.0.0.1 (DNS rebinding) still sends its
            // own name in Host.
            let host = headers
                .get(header::HOST)
                .and_then(|h| h.to_str().ok())
                .unwrap_or("");
            let name = host.rsplit_once(':').map_or(host, |(n, p)| {
                if p.bytes().all(|b| b.is_ascii_digit()) {
                    n
                } else {
                    host
                }
            });
            if !matches!(name, "127.0.0.1" | "localhost" | "[::1]") && !name.starts_with("127.") {
                return ApiError::new(
                    403,
                    "Host is not a loopback name: without --token-file the service answers only to 127.0.0.1, localhost and [::1]",
                )
                .into_response();
            }
            req.extensions_mut().insert(Authed);
        }
        Some(token) => {
            let given = headers
                .get(header::AUTHORIZATION)
                .and_then(|h| h.to_str().ok())
                .and_then(auth::bearer);
            if given.is_some_and(|g| auth::token_matches(token, g)) {
                req.extensions_mut().insert(Authed);
            } else {
                let open = !path.starts_with("/api/")
                    || path == "/api/v1/health"
                    || path.starts_with("/api/v1/view/")
                    || (path.ends_with("/live") && req.method() == Method::GET);
                if !open {
                    let why = if given.is_some() {
                        "wrong token"
                    } else {
                        "missing token: send Authorization: Bearer TOKEN"
                    };
                    return ApiError::new(401, why).into_response();
                }
            }
        }
    }
    if req.method() == Method::POST {
        let wanted = if path == "/api/v1/bundles" {
            "application/gzip"
        } else {
            "application/json"
        };
        let ct = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|h| h.to_str().ok())
            .unwrap_or("");
        let base = ct.split(';').next().unwrap_or("").trim();
        if !base.eq_ignore_ascii_case(wanted) {
            return ApiError::new(415, format!("Content-Type must be {wanted}")).into_response();
        }
    }
    let mut resp = next.run(req).await;
    let h = resp.headers_mut();
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    h.insert(
        "x-content-type-options",
        HeaderValue::from_static("nosniff"),
    );
    h.insert("x-frame-options", HeaderValue::from_static("DENY"));
    resp
}

/// Reads a request body of at most `limit` bytes within the body timeout.
pub async fn read_body(st: &AppState, body: Body, limit: usize) -> Result<Bytes, ApiError> {
    let read = axum::body::to_bytes(body, limit);
    match tokio::time::timeout(st.cfg.limits.body_timeout, read).await {
        Err(_) => Err(ApiError::new(
            408,
            "the request body did not arrive in time",
        )),
        Ok(Err(e)) => {
            let too_big = std::error::Error::source(&e)
                .is_some_and(|s| s.to_string().contains("length limit"))
                || e.to_string().contains("length limit");
            if too_big {
                Err(ApiError::new(
                    413,
                    format!("request body over {limit} bytes"),
                ))
            } else {
                Err(ApiError::new(400, format!("request body: {e}")))
            }
        }
        Ok(Ok(b)) => Ok(b),
    }
}

fn ok_json(status: StatusCode, v: Value) -> ApiResult {
    Ok((status, Json(v)).into_response())
}

async fn health() -> ApiResult {
    ok_json(
        StatusCode::OK,
        json!({"ok": true, "version": env!("CARGO_PKG_VERSION")}),
    )
}

async fn target(State(st): State<Arc<AppState>>) -> ApiResult {
    let (host, kernel) = crate::os::uname();
    let doctor = doctor(&st).await;
    let current = st.runs.current().map(
        |c| json!({"id": c.id, "run_file": c.run_file, "started_at": c.started_at, "pid": crate::os::run_pid(c.pgid)}),
    );
    ok_json(
        StatusCode::OK,
        json!({
            "version": env!("CARGO_PKG_VERSION"),
            "host": host,
            "kernel": kernel,
            "cpus": crate::os::online_cpus(),
            "service_cpus": crate::os::current_affinity(),
            "service_policy": if crate::os::current_policy() == 0 { "other" } else { "not other" },
            "allow_upload": st.cfg.allow_upload,
            "tls": st.cfg.tls.is_some(),
            "doctor": doctor,
            "run": current,
        }),
    )
}

/// `rt-runner doctor --json`, run at most every 30 s.
async fn doctor(st: &Arc<AppState>) -> Value {
    if let Some((at, v)) = st.doctor.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
        if at.elapsed() < Duration::from_secs(30) {
            return v.clone();
        }
    }
    let exe = st.cfg.exe.clone();
    let got = tokio::task::spawn_blocking(move || {
        std::process::Command::new(exe)
            .args(["doctor", "--json"])
            .stdin(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .output()
    });
    let v = match tokio::time::timeout(Duration::from_secs(20), got).await {
        Ok(Ok(Ok(out))) => serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| json!({"error": format!("doctor --json: {e}")})),
        Ok(Ok(Err(e))) => json!({"error": format!("doctor --json: {e}")}),
        _ => json!({"error": "doctor --json did not finish within 20 s"}),
    };
    *st.doctor.lock().unwrap_or_else(|p| p.into_inner()) = Some((Instant::now(), v.clone()));
    v
}

async fn list_runs(State(st): State<Arc<AppState>>) -> ApiResult {
    let runs = st.runs.list().await;
    ok_json(StatusCode::OK, json!({ "runs": runs }))
}

/// Run files under the root (`*.toml`, three folders deep, outside `runs/`, `bundles/`,
/// `target/` and hidden folders), for the console's start form.
async fn run_files(State(st): State<Arc<AppState>>) -> ApiResult {
    let root = st.cfg.root.clone();
    let files = tokio::task::spawn_blocking(move || {
        let mut out = Vec::new();
        walk(&root, &root, 0, &mut out);
        out.sort();
        out
    })
    .await
    .unwrap_or_default();
    ok_json(StatusCode::OK, json!({ "run_files": files }))
}

fn walk(root: &std::path::Path, dir: &std::path::Path, depth: usize, out: &mut Vec<String>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.filter_map(Result::ok) {
        let name = e.file_name().to_string_lossy().into_owned();
        let Ok(ft) = e.file_type() else { continue };
        if name.starts_with('.') || out.len() >= 500 {
            continue;
        }
        if ft.is_dir()
            && depth < 3
            && !(depth == 0 && matches!(name.as_str(), "runs" | "bundles" | "target"))
        {
            walk(root, &e.path(), depth + 1, out);
        } else if ft.is_file() && name.ends_with(".toml") && name != "Cargo.toml" {
            if let Ok(rel) = e.path().strip_prefix(root) {
                out.push(rel.to_string_lossy().into_owned());
            }
        }
    }
}

async fn start_run(State(st): State<Arc<AppState>>, req: Request) -> ApiResult {
    let body = read_body(&st, req.into_body(), st.cfg.limits.body_bytes).await?;
    let r = validate::start_request(&body).map_err(|e| ApiError::new(400, e))?;
    let (file, shown) = match (&r.run_file, &r.bundle) {
        (Some(f), _) => {
            let p = crate::paths::confine(&st.cfg.root, f)
                .map_err(|e| ApiError::new(404, format!("run_file {e}")))?;
            if !p.is_file() {
                return Err(ApiError::new(404, format!("run_file {f}: not a file")));
            }
            (p, f.clone())
        }
        (None, Some(b)) => {
            crate::bundle::run_file_of(&st.cfg.root, b).map_err(|e| ApiError::new(404, e))?
        }
        (None, None) => {
            return Err(ApiError::new(
                400,
                "give one of \"run_file\" and \"bundle\"",
            ))
        }
    };
    let plan = StartPlan {
        file,
        shown,
        steps: r.steps,
        period_us: r.period_us,
    };
    match st.runs.start(plan).await {
        Ok(id) => ok_json(StatusCode::CREATED, json!({ "id": id })),
        Err(e) => {
            let key = if e.code == 409 { "running" } else { "id" };
            Err(ApiError {
                extra: e.id.map(|id| (key, Value::String(id))),
                ..ApiError::new(e.code, e.message)
            })
        }
    }
}

fn check_id(id: &str) -> Result<(), ApiError> {
    crate::paths::check_name("run", id).map_err(|e| ApiError::new(400, e))
}

async fn get_run(State(st): State<Arc<AppState>>, Path(id): Path<String>) -> ApiResult {
    check_id(&id)?;
    if let Some(c) = st.runs.current_if(&id) {
        match crate::control::status(&c.socket).await {
            Ok(mut live) => {
                if let Some(o) = live.as_object_mut() {
                    o.remove("ok");
                }
                return ok_json(
                    StatusCode::OK,
                    json!({"id": id, "status": "running", "run_file": c.run_file, "started_at": c.started_at, "live": live}),
                );
            }
            Err(e) => {
                // Ending (its socket is gone) or hung: wait a little for its end.
                let mut ended = c.ended.clone();
                let done =
                    tokio::time::timeout(Duration::from_secs(1), ended.wait_for(|e| e.is_some()))
                        .await;
                if done.is_err() {
                    return ok_json(
                        StatusCode::OK,
                        json!({"id": id, "status": "running", "run_file": c.run_file, "started_at": c.started_at, "live": Value::Null, "error": e.message}),
                    );
                }
            }
        }
    }
    let dir = st.runs.runs_dir().join(&id);
    if !dir.is_dir() {
        return Err(ApiError::new(404, format!("run {id}: no such run")));
    }
    let summary = crate::runs::describe_folder(&id, &dir);
    let report: Value = std::fs::read(dir.join("report.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or(Value::Null);
    ok_json(
        StatusCode::OK,
        json!({"id": id, "status": summary["status"], "stop_reason": summary["stop_reason"], "report": report}),
    )
}

async fn stop_run(State(st): State<Arc<AppState>>, Path(id): Path<String>) -> ApiResult {
    check_id(&id)?;
    st.runs.stop(&id).await?;
    ok_json(StatusCode::OK, json!({"ok": true, "id": id}))
}

async fn set_parameters(
    State(st): State<Arc<AppState>>,
    Path(id): Path<String>,
    req: Request,
) -> ApiResult {
    check_id(&id)?;
    let body = read_body(&st, req.into_body(), st.cfg.limits.body_bytes).await?;
    let changes = validate::parameter_changes(&body).map_err(|e| ApiError::new(400, e))?;
    let c = st
        .runs
        .current_if(&id)
        .ok_or_else(|| ApiError::new(409, format!("run {id} is not running")))?;
    let answer =
        crate::control::request(&c.socket, &json!({"op": "set", "changes": changes})).await?;
    ok_json(
        StatusCode::OK,
        json!({"step": answer.get("step").cloned().unwrap_or(Value::Null)}),
    )
}

/// The folder of run `id`, canonical.
fn run_dir(st: &AppState, id: &str) -> Result<std::path::PathBuf, ApiError> {
    check_id(id)?;
    let dir = st.runs.runs_dir().join(id);
    std::fs::canonicalize(&dir).map_err(|_| ApiError::new(404, format!("run {id}: no such run")))
}

async fn get_file(
    State(st): State<Arc<AppState>>,
    Path((id, name)): Path<(String, String)>,
) -> ApiResult {
    let dir = run_dir(&st, &id)?;
    serve_file(&dir, &name)
}

async fn view_file(
    State(st): State<Arc<AppState>>,
    Path((ticket, name)): Path<(String, String)>,
) -> ApiResult {
    let id = st
        .tickets
        .view_run(&ticket)
        .ok_or_else(|| ApiError::new(401, "no such ticket, or it expired"))?;
    let dir = run_dir(&st, &id)?;
    serve_file(&dir, &name)
}

fn serve_file(dir: &std::path::Path, name: &str) -> ApiResult {
    crate::paths::check_name("file", name).map_err(|e| ApiError::new(400, e))?;
    let path = crate::paths::confine(dir, name).map_err(|e| {
        if e.contains("leads out") {
            ApiError::new(403, format!("file {e}"))
        } else {
            ApiError::new(404, format!("file {name}: no such file"))
        }
    })?;
    if !path.is_file() {
        return Err(ApiError::new(404, format!("file {name}: not a file")));
    }
    let ct = match name.rsplit('.').next().unwrap_or("") {
        "html" => "text/html; charset=utf-8",
        "json" => "application/json",
        "svg" => "image/svg+xml",
        "csv" | "log" | "txt" => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    };
    let len = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let body = crate::http::stream_blocking(move |w| {
        let mut f = std::fs::File::open(&path)?;
        std::io::copy(&mut f, w)?;
        Ok(())
    });
    let mut resp = Response::new(body);
    resp.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(ct));
    resp.headers_mut()
        .insert(header::CONTENT_LENGTH, HeaderValue::from(len));
    // A report is shown, never run with the service's origin's rights beyond its own.
    resp.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static("default-src 'none'; img-src 'self'; style-src 'unsafe-inline'"),
    );
    Ok(resp)
}

async fn archive(State(st): State<Arc<AppState>>, Path(id): Path<String>) -> ApiResult {
    let dir = run_dir(&st, &id)?;
    if st.runs.current_if(&id).is_some() {
        return Err(ApiError::new(
            409,
            format!("run {id} is running: fetch it when it has ended"),
        ));
    }
    let name = id.clone();
    let body = crate::http::stream_blocking(move |w| {
        let gz = flate2::write::GzEncoder::new(w, flate2::Compression::fast());
        let mut tar = tar::Builder::new(gz);
        tar.follow_symlinks(false);
        tar.mode(tar::HeaderMode::Deterministic);
        tar.append_dir_all(&name, &dir)?;
        tar.into_inner()?.finish()?;
        Ok(())
    });
    let mut resp = Response::new(body);
    resp.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/gzip"),
    );
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{id}.tar.gz\"")) {
        resp.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(resp)
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TicketRequest {
    kind: String,
    run: String,
}

async fn new_ticket(
    State(st): State<Arc<AppState>>,
    headers: HeaderMap,
    req: Request,
) -> ApiResult {
    let _ = headers;
    let body = read_body(&st, req.into_body(), st.cfg.limits.body_bytes).await?;
    let t: TicketRequest = serde_json::from_slice(&body)
        .map_err(|e| ApiError::new(400, format!("request body: {e}")))?;
    check_id(&t.run)?;
    let kind = match t.kind.as_str() {
        "live" => TicketKind::Live,
        "view" => TicketKind::View,
        k => {
            return Err(ApiError::new(
                400,
                format!("kind {k:?}: expected \"live\" or \"view\""),
            ))
        }
    };
    let (ticket, expires_in_s) = st.tickets.issue(kind, &t.run);
    ok_json(
        StatusCode::OK,
        json!({"ticket": ticket, "expires_in_s": expires_in_s}),
    )
}
