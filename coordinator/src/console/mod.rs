//! The console: server-rendered pages over the coordinator's state, on the `/metrics`
//! listener (`/console`) and on `--console ADDR`. Thin handlers: authorise ([`auth`]), read a
//! view under the state lock, render ([`pages`]) outside it. A finished job's dataset is read
//! once, bounded, on a blocking thread ([`published`]); a running job's label statistics are
//! counted from its committed labels and cached per committed task. Every response carries
//! `no-store`, `nosniff`, a same-origin content security policy and no framing.

pub mod auth;
pub mod http;
pub mod pages;
pub mod published;
mod sections;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use axum::extract::{DefaultBodyLimit, Form, Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::{get, post};
use axum::Router;
use farm_report::labels::Section;

use crate::clock::Clock;
use crate::core::Coordinator;
use crate::ids::JobId;
use crate::metrics::Metrics;
use crate::tokens::Tokens;
use auth::{Access, Sessions, COOKIE};
use sections::{job_sections, Reading};

const CONSOLE_JS: &str = include_str!("assets/console.js");
const CONSOLE_CSS: &str = include_str!("assets/console.css");
/// Quarantined tasks the jobs page lists, over every running job.
const MAX_QUARANTINE_LISTED: usize = 50;
/// Largest request body read (the login form).
const MAX_BODY_BYTES: usize = 4096;
/// The console's state beside the coordinator's.
pub struct Console {
    core: Arc<Mutex<Coordinator>>,
    metrics: Arc<Metrics>,
    clock: Arc<dyn Clock>,
    tokens: Tokens,
    sessions: Mutex<Sessions>,
    /// Running jobs: (label tasks committed, the section drawn then).
    labels: Mutex<BTreeMap<u64, (usize, Arc<Section>)>>,
    /// Jobs that are over: their published dataset.
    published: Mutex<BTreeMap<u64, Reading>>,
    /// Held by the one dataset read at a time: however many job pages are opened at once,
    /// the console holds at most one read's shards (`published::MAX_READ_BYTES`).
    reading: Mutex<()>,
}

impl Console {
    /// A console over `core`; tokens as the gRPC service has them.
    pub fn new(
        core: Arc<Mutex<Coordinator>>,
        metrics: Arc<Metrics>,
        clock: Arc<dyn Clock>,
        tokens: Tokens,
    ) -> Arc<Self> {
        let now = clock.now_ms();
        Arc::new(Console {
            core,
            metrics,
            clock,
            tokens,
            sessions: Mutex::new(Sessions::new(now)),
            labels: Mutex::new(BTreeMap::new()),
            published: Mutex::new(BTreeMap::new()),
            reading: Mutex::new(()),
        })
    }

    fn needs_login(&self) -> bool {
        self.tokens.operator.is_some()
    }

    /// Who is asking: a bearer header first, then the session cookie.
    fn access(&self, headers: &HeaderMap) -> Access {
        if !self.needs_login() {
            return Access::Operator;
        }
        if let Some(bearer) = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
        {
            return self.tokens.classify(bearer);
        }
        let Some(sid) = headers
            .get_all(header::COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .find_map(|h| auth::cookie(h, COOKIE))
        else {
            return Access::Missing;
        };
        let now = self.clock.now_ms();
        match self.sessions.lock() {
            Ok(s) if s.is_live(sid, now) => Access::Operator,
            _ => Access::Wrong,
        }
    }

    /// `Ok` for the operator; otherwise the response a page (a redirect to the login form) or
    /// an API call (401 / 403) gets, counted as a refusal.
    fn gate(&self, headers: &HeaderMap, page: bool) -> Result<(), Response> {
        let a = self.access(headers);
        if a == Access::Operator {
            return Ok(());
        }
        self.metrics.refuse("console", a.reason());
        let bearer = headers.contains_key(header::AUTHORIZATION);
        Err(match (a, page && !bearer) {
            (Access::Worker, _) => (
                StatusCode::FORBIDDEN,
                "the worker token does not open the console; use the operator token\n",
            )
                .into_response(),
            (_, true) => Redirect::to("/console/login").into_response(),
            _ => (StatusCode::UNAUTHORIZED, "operator token needed\n").into_response(),
        })
    }

    fn lock(&self) -> Result<std::sync::MutexGuard<'_, Coordinator>, Response> {
        self.core.lock().map_err(|_| {
            (
                StatusCode::SERVICE_UNAVAILABLE,
                "coordinator state poisoned\n",
            )
                .into_response()
        })
    }
}

/// Headers every console and metrics response carries.
async fn harden(mut r: Response) -> Response {
    let h = r.headers_mut();
    let set = |h: &mut HeaderMap, k: header::HeaderName, v: &'static str| {
        h.insert(k, HeaderValue::from_static(v));
    };
    set(h, header::CACHE_CONTROL, "no-store");
    set(h, header::X_CONTENT_TYPE_OPTIONS, "nosniff");
    set(h, header::X_FRAME_OPTIONS, "DENY");
    set(h, header::REFERRER_POLICY, "no-referrer");
    set(
        h,
        header::CONTENT_SECURITY_POLICY,
        "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'",
    );
    set(h, header::CONNECTION, "close");
    r
}

fn html(body: String) -> Response {
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], body).into_response()
}

fn png(bytes: Vec<u8>) -> Response {
    ([(header::CONTENT_TYPE, "image/png")], bytes).into_response()
}

fn not_found(what: &str) -> Response {
    (StatusCode::NOT_FOUND, format!("{what}\n")).into_response()
}

/// The HTTP router: `/metrics` always, the console when `console` is given.
pub fn router(metrics: Arc<Metrics>, console: Option<Arc<Console>>) -> Router {
    let mut r = Router::new().route(
        "/metrics",
        get(move || {
            let metrics = metrics.clone();
            async move {
                match metrics.encode() {
                    Ok(text) => (
                        [(
                            header::CONTENT_TYPE,
                            "application/openmetrics-text; version=1.0.0; charset=utf-8",
                        )],
                        text,
                    )
                        .into_response(),
                    Err(e) => {
                        tracing::error!(error = %e, "metrics could not be encoded");
                        (
                            StatusCode::INTERNAL_SERVER_ERROR,
                            "metrics could not be encoded\n",
                        )
                            .into_response()
                    }
                }
            }
        }),
    );
    if let Some(c) = console {
        let pages = Router::new()
            // An operator who types the host's address lands on the console.
            .route("/", get(|| async { Redirect::to("/console") }))
            .route("/console", get(jobs_page))
            .route("/console/", get(jobs_page))
            .route("/console/login", get(login_form).post(login))
            .route("/console/logout", post(logout))
            .route("/console/workers", get(workers_page))
            .route("/console/jobs/{id}", get(job_page))
            .route("/console/jobs/{id}/plot/{version}/{name}", get(plot))
            .route("/console/jobs/{id}/gallery/{index}", get(gallery_png))
            .route("/console/api/jobs", get(api::jobs))
            .route("/console/api/jobs/{id}", get(api::job))
            .route("/console/api/workers", get(api::workers))
            .route(
                "/console/assets/console.js",
                get(|| async {
                    (
                        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
                        CONSOLE_JS,
                    )
                }),
            )
            .route(
                "/console/assets/console.css",
                get(|| async {
                    (
                        [(header::CONTENT_TYPE, "text/css; charset=utf-8")],
                        CONSOLE_CSS,
                    )
                }),
            )
            .with_state(c);
        r = r.merge(pages);
    }
    r.fallback(|| async { not_found("not found: try /metrics or /console") })
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::map_response(harden))
}

async fn jobs_page(State(c): State<Arc<Console>>, headers: HeaderMap) -> Response {
    if let Err(r) = c.gate(&headers, true) {
        return r;
    }
    let (jobs, quarantined, workers) = match c.lock() {
        Ok(core) => (
            core.list(),
            core.quarantined_running(MAX_QUARANTINE_LISTED),
            core.worker_count(),
        ),
        Err(r) => return r,
    };
    let refusals = c.metrics.refusal_totals();
    html(pages::layout(
        "jobs",
        &pages::jobs_page(&jobs, &quarantined, &refusals, workers),
        c.needs_login(),
    ))
}

async fn workers_page(State(c): State<Arc<Console>>, headers: HeaderMap) -> Response {
    if let Err(r) = c.gate(&headers, true) {
        return r;
    }
    let rows = match c.lock() {
        Ok(core) => core.workers_view(),
        Err(r) => return r,
    };
    html(pages::layout(
        "workers",
        &pages::workers_page(&rows),
        c.needs_login(),
    ))
}

async fn login_form(State(c): State<Arc<Console>>) -> Response {
    if !c.needs_login() {
        return Redirect::to("/console").into_response();
    }
    html(pages::layout("log in", &pages::login_page(""), false))
}

#[derive(serde::Deserialize)]
struct LoginForm {
    token: String,
}

async fn login(State(c): State<Arc<Console>>, Form(f): Form<LoginForm>) -> Response {
    let now = c.clock.now_ms();
    let refused = |status: StatusCode, reason: &str, message: &str| {
        c.metrics.refuse("console", reason);
        (
            status,
            html(pages::layout("log in", &pages::login_page(message), false)),
        )
            .into_response()
    };
    let admitted = c
        .sessions
        .lock()
        .map(|mut s| s.admit_attempt(now))
        .unwrap_or(false);
    if !admitted {
        return refused(
            StatusCode::TOO_MANY_REQUESTS,
            "rate",
            "Too many attempts: wait a few seconds.",
        );
    }
    match c.tokens.classify(f.token.trim()) {
        Access::Operator => {}
        Access::Worker => {
            return refused(
                StatusCode::FORBIDDEN,
                "wrong_role",
                "That is the worker token: the console opens with the operator token.",
            )
        }
        _ => return refused(StatusCode::UNAUTHORIZED, "wrong_token", "Wrong token."),
    }
    let sid = match c
        .sessions
        .lock()
        .map_err(|_| ())
        .and_then(|mut s| s.open(now).map_err(|_| ()))
    {
        Ok(sid) => sid,
        Err(()) => {
            return (StatusCode::SERVICE_UNAVAILABLE, "cannot open a session\n").into_response()
        }
    };
    let cookie = format!(
        "{COOKIE}={sid}; HttpOnly; SameSite=Strict; Path=/console; Max-Age={}",
        auth::SESSION_MS / 1000
    );
    let mut r = Redirect::to("/console").into_response();
    if let Ok(v) = HeaderValue::from_str(&cookie) {
        r.headers_mut().insert(header::SET_COOKIE, v);
    }
    r
}

async fn logout(State(c): State<Arc<Console>>, headers: HeaderMap) -> Response {
    if let Some(sid) = headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .find_map(|h| auth::cookie(h, COOKIE))
    {
        if let Ok(mut s) = c.sessions.lock() {
            s.close(sid);
        }
    }
    let mut r = Redirect::to("/console/login").into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        HeaderValue::from_static(
            "farm_console=; HttpOnly; SameSite=Strict; Path=/console; Max-Age=0",
        ),
    );
    r
}

fn parse_job(id: &str) -> Result<JobId, Response> {
    id.parse::<u64>().map(JobId).map_err(|_| {
        (
            StatusCode::BAD_REQUEST,
            format!(
                "job id: expected a number, got {:?}\n",
                id.chars().take(40).collect::<String>()
            ),
        )
            .into_response()
    })
}

async fn job_page(
    State(c): State<Arc<Console>>,
    headers: HeaderMap,
    Path(id): Path<String>,
) -> Response {
    if let Err(r) = c.gate(&headers, true) {
        return r;
    }
    let id = match parse_job(&id) {
        Ok(id) => id,
        Err(r) => return r,
    };
    match job_sections(&c, id).await {
        Ok(sec) => html(pages::layout(
            &format!("job {}", id.0),
            &pages::job_page(&sec.detail, &sec.labels, &sec.gallery),
            c.needs_login(),
        )),
        Err(r) => r,
    }
}

async fn plot(
    State(c): State<Arc<Console>>,
    headers: HeaderMap,
    Path((id, version, name)): Path<(String, String, String)>,
) -> Response {
    if let Err(r) = c.gate(&headers, false) {
        return r;
    }
    let id = match parse_job(&id) {
        Ok(id) => id.0,
        Err(r) => return r,
    };
    let find = |s: &Section| {
        s.images
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| b.clone())
    };
    let image = if version == "p" {
        c.published.lock().ok().and_then(|m| match m.get(&id) {
            Some(Reading::Ready(_, s)) => find(s),
            _ => None,
        })
    } else {
        c.labels
            .lock()
            .ok()
            .and_then(|m| m.get(&id).and_then(|(_, s)| find(s)))
    };
    image.map_or_else(|| not_found("no such plot"), png)
}

async fn gallery_png(
    State(c): State<Arc<Console>>,
    headers: HeaderMap,
    Path((id, index)): Path<(String, String)>,
) -> Response {
    if let Err(r) = c.gate(&headers, false) {
        return r;
    }
    let (Ok(id), Ok(index)) = (id.parse::<u64>(), index.parse::<usize>()) else {
        return (
            StatusCode::BAD_REQUEST,
            "expected /console/jobs/JOB/gallery/INDEX\n",
        )
            .into_response();
    };
    let item = c.published.lock().ok().and_then(|m| match m.get(&id) {
        Some(Reading::Ready(p, _)) => p.gallery.get(index).map(|g| g.png.clone()),
        _ => None,
    });
    item.map_or_else(|| not_found("no such sample"), png)
}

pub mod api;
