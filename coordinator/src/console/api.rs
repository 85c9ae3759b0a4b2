//! The console's JSON views, polled by `assets/console.js` to keep a page live without a
//! reload: jobs with their phases, rates and ETAs; one job with its section versions; workers.
//! Strings travel as JSON strings and the script writes them as text; the two section fields
//! are markup the server escaped, as on the page itself.

use std::sync::Arc;

use axum::extract::{Path, State};
use axum::http::HeaderMap;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};

use farm_rpc::view::StatusView;

use super::{job_sections, pages, parse_job, Console};

fn job_json(j: &StatusView) -> Value {
    let over = j.is_over();
    let phases: Vec<Value> = j
        .phases
        .iter()
        .map(|p| {
            let (rate, eta) = pages::rate_and_eta(p, over);
            json!({
                "name": p.name,
                "total": p.total,
                "done": p.done,
                "running": p.running,
                "quarantined": p.quarantined,
                "elapsed_s": p.elapsed_s,
                "rate_per_s": rate,
                "eta_s": eta,
                "eta": eta.map(pages::duration),
            })
        })
        .collect();
    json!({
        "job": j.job,
        "state": j.state.as_str(),
        "over": over,
        "error": j.error,
        "out": j.out,
        "quarantined": j.quarantined,
        "scenarios": j.splits.iter().map(|s| s.scenarios).sum::<u64>(),
        "phases": phases,
    })
}

/// `GET /console/api/jobs`.
pub async fn jobs(State(c): State<Arc<Console>>, headers: HeaderMap) -> Response {
    if let Err(r) = c.gate(&headers, false) {
        return r;
    }
    let (jobs, workers) = match c.lock() {
        Ok(core) => (core.list(), core.worker_count()),
        Err(r) => return r,
    };
    Json(json!({
        "workers": workers,
        "jobs": jobs.iter().map(job_json).collect::<Vec<_>>(),
    }))
    .into_response()
}

/// `GET /console/api/jobs/{id}`: the job, and its label and gallery sections' version (the
/// script refetches the page's sections when it changes) with their markup.
pub async fn job(
    State(c): State<Arc<Console>>,
    headers: HeaderMap,
    Path(id): Path<String>,
) -> Response {
    if let Err(r) = c.gate(&headers, false) {
        return r;
    }
    let id = match parse_job(&id) {
        Ok(id) => id,
        Err(r) => return r,
    };
    match job_sections(&c, id).await {
        Ok(sec) => {
            let mut v = job_json(&sec.detail.status);
            v["sections_version"] = json!(sec.version);
            v["labels_html"] = json!(sec.labels);
            v["gallery_html"] = json!(sec.gallery);
            Json(v).into_response()
        }
        Err(r) => r,
    }
}

/// `GET /console/api/workers`.
pub async fn workers(State(c): State<Arc<Console>>, headers: HeaderMap) -> Response {
    if let Err(r) = c.gate(&headers, false) {
        return r;
    }
    let rows = match c.lock() {
        Ok(core) => core.workers_view(),
        Err(r) => return r,
    };
    let rows: Vec<Value> = rows
        .iter()
        .map(|w| {
            json!({
                "id": w.id, "name": w.name, "threads": w.threads, "leases": w.leases,
                "last_seen_s": w.last_seen_s, "completed": w.completed, "per_minute": w.per_minute,
                "last_lease": w.last_lease.map(|(j, t, ago)| json!({"job": j, "task": t, "s_ago": ago})),
            })
        })
        .collect();
    Json(json!({ "workers": rows })).into_response()
}
