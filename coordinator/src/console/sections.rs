//! A job page's two live sections, labels and gallery, and what they cost: a running job's
//! label count is redrawn only when a label task commits; a finished job's published dataset
//! is read once, bounded, on a blocking thread. Both caches hold at most [`MAX_CACHED_JOBS`]
//! jobs.

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use farm_report::labels::Section;

use super::published::{self, Published};
use super::{not_found, Console};
use crate::core::views::JobDetail;
use crate::ids::JobId;

/// Jobs whose label sections or published datasets are kept; past it the lowest job ids go.
pub const MAX_CACHED_JOBS: usize = 32;

/// A finished job's published dataset, as far as the console got reading it.
#[derive(Debug, Clone)]
pub(super) enum Reading {
    Busy,
    /// What was read, and its label section drawn once (plots under `/plot/p/`).
    Ready(Arc<Published>, Arc<Section>),
    Failed(String),
}

pub(super) fn bounded_insert<V>(map: &mut BTreeMap<u64, V>, k: u64, v: V) {
    map.insert(k, v);
    while map.len() > MAX_CACHED_JOBS {
        map.pop_first();
    }
}

const READING: &str = "<h2>Labels</h2>\n<p>Reading the published dataset…</p>\n";

/// A job page's sections: the detail, the label and gallery markup (escaped), and the
/// version the script compares to know when to redraw them.
pub(super) struct Sections {
    pub detail: JobDetail,
    pub labels: String,
    pub gallery: String,
    pub version: String,
}

/// A job's label and gallery markup and the version the script compares to know when to
/// redraw: the committed label tasks while it runs, the read once it is over.
pub(super) async fn job_sections(c: &Arc<Console>, id: JobId) -> Result<Sections, Response> {
    let made = |detail, labels: String, gallery: String, version: &str| Sections {
        detail,
        labels,
        gallery,
        version: version.to_string(),
    };
    let detail = c
        .lock()?
        .job_detail(id, false)
        .map_err(|e| not_found(&e.to_string()))?;
    let job = id.0;
    if !detail.status.is_over() {
        let cached = c
            .labels
            .lock()
            .ok()
            .and_then(|m| m.get(&job).cloned())
            .filter(|(k, _)| *k == detail.labels_committed);
        let (key, section) = match cached {
            Some(hit) => hit,
            None => {
                let fresh = c
                    .lock()?
                    .job_detail(id, true)
                    .map_err(|e| not_found(&e.to_string()))?;
                let stats = fresh.labels.unwrap_or_default();
                let key = fresh.labels_committed;
                let section = if stats.scenarios() == 0 {
                    Section {
                        html: "<h2>Labels</h2>\n<p>No label task committed yet.</p>\n".into(),
                        images: Vec::new(),
                    }
                } else {
                    let mut s = stats
                        .section(&format!("/console/jobs/{job}/plot/{key}/"))
                        .map_err(|e| {
                            (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response()
                        })?;
                    s.html = format!(
                        "<h2>Labels so far</h2>\n<p>{} scenarios from {key} committed label tasks{}.</p>\n{}",
                        stats.scenarios(),
                        if detail.status.splits.is_empty() { "; split once labelling ends" } else { "" },
                        s.html
                    );
                    s
                };
                let entry = (key, Arc::new(section));
                if let Ok(mut m) = c.labels.lock() {
                    bounded_insert(&mut m, job, entry.clone());
                }
                entry
            }
        };
        let gallery = "<h2>Gallery</h2>\n<p>The gallery shows samples of the published shards once the job is over.</p>\n".to_string();
        return Ok(made(
            detail,
            section.html.clone(),
            gallery,
            &format!("l{key}"),
        ));
    }
    if detail.status.splits.is_empty() {
        let none =
            "<p>No dataset was published (the job ended before its manifest).</p>\n".to_string();
        return Ok(made(detail, none, String::new(), "none"));
    }
    let state = c.published.lock().ok().and_then(|m| m.get(&job).cloned());
    match state {
        Some(Reading::Ready(p, s)) => {
            let labels = format!(
                "{}<h2>Labels</h2>\n{}{}",
                published::quarantine_html(&p),
                published::labels_note(&p),
                s.html
            );
            Ok(made(
                detail,
                labels,
                published::gallery_html(job, &p),
                "ready",
            ))
        }
        Some(Reading::Failed(e)) => {
            let msg = format!(
                "<h2>Labels</h2>\n<p class=\"error\">The published dataset could not be read: {}</p>\n",
                farm_report::html::escape(&e)
            );
            Ok(made(detail, msg, String::new(), "failed"))
        }
        Some(Reading::Busy) => Ok(made(detail, READING.into(), String::new(), "busy")),
        None => {
            start_reading(c, id, &detail.status.out);
            Ok(made(detail, READING.into(), String::new(), "busy"))
        }
    }
}

/// Reads a finished job's dataset on a blocking thread, once.
fn start_reading(c: &Arc<Console>, id: JobId, out: &str) {
    let Ok(mut m) = c.published.lock() else {
        return;
    };
    if m.contains_key(&id.0) {
        return;
    }
    bounded_insert(&mut m, id.0, Reading::Busy);
    drop(m);
    let c = c.clone();
    let out = out.to_string();
    tokio::task::spawn_blocking(move || {
        // A poisoned guard only means an earlier read panicked; reading again is still safe.
        let _one_at_a_time = c.reading.lock().unwrap_or_else(|e| e.into_inner());
        let result = farm_dataset::Location::parse(&out)
            .map_err(|e| e.to_string())
            .and_then(|loc| published::read(&loc, id.0, published::MAX_READ_BYTES));
        let state = match result.and_then(|p| {
            let s = published::labels_section(&p, &format!("/console/jobs/{}/plot/p/", id.0))?;
            Ok((p, s))
        }) {
            Ok((p, s)) => Reading::Ready(Arc::new(p), Arc::new(s)),
            Err(e) => {
                tracing::warn!(job = id.0, error = %e, "console could not read the published dataset");
                Reading::Failed(e)
            }
        };
        if let Ok(mut m) = c.published.lock() {
            bounded_insert(&mut m, id.0, state);
        }
    });
}
