//! The console's pages as server-rendered HTML, from plain views: the jobs page (state,
//! progress bars per phase, throughput, ETA, quarantined tasks, refusals), the workers page and
//! a job's page (its settings, quarantined tasks with their reasons, label statistics and the
//! gallery). Every string a job spec, a worker or a dataset supplied goes through
//! [`escape`]; no page ever holds a token. The one script (`assets/console.js`) keeps the
//! numbers live by polling the JSON views of `api`.

use std::fmt::Write as _;

use farm_report::html::escape;
use farm_rpc::view::{PhaseView, StatusView};

use crate::core::views::{JobDetail, WorkerRow, MAX_QUARANTINE_SHOWN};

/// Tasks per second of a phase so far, and the seconds left at that rate (`None` when not
/// started, over, or nothing done yet).
pub fn rate_and_eta(p: &PhaseView, over: bool) -> (f64, Option<f64>) {
    let rate = if p.elapsed_s > 0.0 {
        p.done as f64 / p.elapsed_s
    } else {
        0.0
    };
    let left = p.total.saturating_sub(p.done + p.quarantined);
    let eta = (!over && rate > 0.0 && left > 0).then(|| left as f64 / rate);
    (rate, eta)
}

/// Seconds as `1 h 02 min`, `3 min 05 s` or `12 s`.
pub fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=59 => format!("{s} s"),
        60..=3599 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

/// A page: the shared head (stylesheet, script), the navigation and `body`.
pub fn layout(title: &str, body: &str, authenticated: bool) -> String {
    let logout = if authenticated {
        "<form method=\"post\" action=\"/console/logout\" class=\"logout\"><button type=\"submit\">log out</button></form>"
    } else {
        ""
    };
    format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>{title} · farm</title><link rel=\"stylesheet\" href=\"/console/assets/console.css\">\
         <script src=\"/console/assets/console.js\" defer></script></head><body>\n\
         <nav><b>farm</b> <a href=\"/console\">jobs</a> <a href=\"/console/workers\">workers</a>{logout}</nav>\n\
         <main>\n{body}</main></body></html>\n",
        title = escape(title),
    )
}

/// One phase's progress bar with its counts, rate and ETA; `data-*` names what the script
/// updates.
fn phase_cells(job: u64, p: &PhaseView, over: bool) -> String {
    let (rate, eta) = rate_and_eta(p, over);
    let name = escape(&p.name);
    format!(
        "<td><progress data-job=\"{job}\" data-phase=\"{name}\" max=\"{total}\" value=\"{done}\"></progress> \
         <span data-job=\"{job}\" data-phase-text=\"{name}\">{done} / {total}{run}{quar}</span></td>\
         <td data-job=\"{job}\" data-phase-rate=\"{name}\">{rate:.2}/s</td>\
         <td data-job=\"{job}\" data-phase-eta=\"{name}\">{eta}</td>",
        total = p.total.max(1),
        done = p.done,
        run = if p.running > 0 {
            format!(", {} running", p.running)
        } else {
            String::new()
        },
        quar = if p.quarantined > 0 {
            format!(", {} quarantined", p.quarantined)
        } else {
            String::new()
        },
        eta = eta.map_or("—".to_string(), duration),
    )
}

/// The jobs page; `quarantined` lists running jobs' quarantined tasks with their reasons.
pub fn jobs_page(
    jobs: &[StatusView],
    quarantined: &[(u64, u64, String)],
    refusals: &[(String, String, u64)],
    workers: usize,
) -> String {
    let mut b = String::new();
    let running = jobs.iter().filter(|j| !j.is_over()).count();
    let _ = writeln!(
        b,
        "<h1>Jobs</h1>\n<p><span id=\"summary\">{running} running, {} listed, {workers} workers registered</span></p>",
        jobs.len()
    );
    b.push_str(
        "<table id=\"jobs\"><tr><th>job</th><th>state</th><th>output</th><th>label tasks</th><th>rate</th><th>ETA</th>\
         <th>shard tasks</th><th>rate</th><th>ETA</th><th>quarantined</th><th>scenarios</th></tr>\n",
    );
    for j in jobs.iter().rev() {
        let over = j.is_over();
        let state = j.state.as_str();
        let _ = write!(
            b,
            "<tr><td><a href=\"/console/jobs/{id}\">{id}</a></td><td class=\"state {state}\" data-job=\"{id}\" data-state>{state}</td><td class=\"out\">{out}</td>",
            id = j.job,
            out = escape(&j.out),
        );
        for name in ["label", "shard"] {
            match j.phases.iter().find(|p| p.name == name) {
                Some(p) => b.push_str(&phase_cells(j.job, p, over)),
                None => b.push_str("<td>—</td><td></td><td></td>"),
            }
        }
        let scenarios: u64 = j.splits.iter().map(|s| s.scenarios).sum();
        let _ = writeln!(
            b,
            "<td data-job=\"{id}\" data-quarantined>{}</td><td data-job=\"{id}\" data-scenarios>{}</td></tr>",
            j.quarantined,
            if j.splits.is_empty() {
                "—".to_string()
            } else {
                scenarios.to_string()
            },
            id = j.job,
        );
    }
    b.push_str("</table>\n");
    if !quarantined.is_empty() {
        b.push_str("<h2>Quarantined tasks of running jobs</h2>\n<table id=\"quarantined\"><tr><th>job</th><th>task</th><th>last error</th></tr>\n");
        for (job, task, e) in quarantined {
            let _ = writeln!(
                b,
                "<tr><td><a href=\"/console/jobs/{job}\">{job}</a></td><td>{task}</td><td class=\"out\">{}</td></tr>",
                escape(e)
            );
        }
        b.push_str("</table>\n");
    }
    b.push_str("<h2>Refused requests</h2>\n");
    if refusals.is_empty() {
        b.push_str("<p>None since the coordinator started.</p>\n");
    } else {
        b.push_str("<table><tr><th>request</th><th>reason</th><th>count</th></tr>\n");
        for (rpc, reason, n) in refusals {
            let _ = writeln!(
                b,
                "<tr><td>{}</td><td>{}</td><td>{n}</td></tr>",
                escape(rpc),
                escape(reason)
            );
        }
        b.push_str("</table>\n");
    }
    b
}

/// The workers page.
pub fn workers_page(rows: &[WorkerRow]) -> String {
    let mut b = String::new();
    let _ = writeln!(
        b,
        "<h1>Workers</h1>\n<p>{} registered (the most recently heard from first).</p>",
        rows.len()
    );
    b.push_str(
        "<table id=\"workers\"><tr><th>name</th><th>id</th><th>threads</th><th>leases</th><th>last lease</th>\
         <th>last heard</th><th>completed</th><th>per minute</th></tr>\n",
    );
    for w in rows {
        let last = w.last_lease.map_or("—".to_string(), |(job, task, ago)| {
            format!(
                "<a href=\"/console/jobs/{job}\">job {job}</a> task {task}, {} ago",
                duration(ago)
            )
        });
        let _ = writeln!(
            b,
            "<tr><td>{}</td><td><code>{}</code></td><td>{}</td><td>{}</td><td>{last}</td><td>{} ago</td><td>{}</td><td>{:.1}</td></tr>",
            escape(&w.name),
            escape(&w.id),
            w.threads,
            w.leases,
            duration(w.last_seen_s),
            w.completed,
            w.per_minute
        );
    }
    b.push_str("</table>\n");
    b
}

/// A job's page around its label section (`labels`: already escaped markup) and its gallery
/// (`gallery`: already escaped markup, or a sentence saying why there is none yet).
pub fn job_page(d: &JobDetail, labels: &str, gallery: &str) -> String {
    let j = &d.status;
    let over = j.is_over();
    let mut b = String::new();
    let state = j.state.as_str();
    let _ = writeln!(
        b,
        "<h1>Job {id} <span class=\"state {state}\" data-job=\"{id}\" data-state>{state}</span></h1>\n\
         <p class=\"out\">{out}</p>",
        id = j.job,
        out = escape(&j.out)
    );
    if !j.error.is_empty() {
        let _ = writeln!(b, "<p class=\"error\">{}</p>", escape(&j.error));
    }
    if d.scenes > 0 {
        let _ = writeln!(
            b,
            "<p>{} scenes, seed {}, priority {}{}.</p>",
            d.scenes,
            d.seed,
            j.priority,
            if d.labels_only { ", labels only" } else { "" }
        );
    }
    b.push_str("<table id=\"phases\"><tr><th>phase</th><th>progress</th><th>rate</th><th>ETA</th><th>elapsed</th></tr>\n");
    for p in &j.phases {
        let _ = writeln!(
            b,
            "<tr><td>{}</td>{}<td>{}</td></tr>",
            escape(&p.name),
            phase_cells(j.job, p, over),
            duration(p.elapsed_s)
        );
    }
    b.push_str("</table>\n");
    if !j.splits.is_empty() {
        b.push_str("<h2>Published</h2>\n<table><tr><th>split</th><th>scenes</th><th>scenarios</th><th>stable</th><th>shards</th><th>MiB</th></tr>\n");
        for s in &j.splits {
            let _ = writeln!(
                b,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.1} %</td><td>{}</td><td>{:.1}</td></tr>",
                escape(&s.name),
                s.scenes,
                s.scenarios,
                100.0 * s.positives as f64 / s.scenarios.max(1) as f64,
                s.shards,
                s.bytes as f64 / (1 << 20) as f64
            );
        }
        b.push_str("</table>\n");
    }
    // Once over, the job's tables are dropped: the manifest's list is shown with the labels.
    if j.quarantined > 0 && !over {
        let _ = writeln!(
            b,
            "<h2>Quarantined tasks</h2>\n<p>{} quarantined{}.</p>",
            j.quarantined,
            if j.quarantined as usize > MAX_QUARANTINE_SHOWN {
                format!("; the first {MAX_QUARANTINE_SHOWN} shown")
            } else {
                String::new()
            }
        );
        if !d.quarantined.is_empty() {
            b.push_str("<table id=\"quarantined\"><tr><th>task</th><th>last error</th></tr>\n");
            for (t, e) in &d.quarantined {
                let _ = writeln!(b, "<tr><td>{t}</td><td>{}</td></tr>", escape(e));
            }
            b.push_str("</table>\n");
        }
    }
    let _ = writeln!(
        b,
        "<section id=\"labels\" data-job=\"{}\" data-live=\"{}\">\n{labels}</section>\n<section id=\"gallery\">\n{gallery}</section>",
        j.job,
        !over
    );
    b
}

/// The login page; `message` is one of the console's own sentences.
pub fn login_page(message: &str) -> String {
    let msg = if message.is_empty() {
        String::new()
    } else {
        format!(
            "<p class=\"error\" id=\"login-error\">{}</p>",
            escape(message)
        )
    };
    format!(
        "<h1>Log in</h1>\n{msg}<form method=\"post\" action=\"/console/login\">\
         <label>operator token <input type=\"password\" name=\"token\" id=\"token\" autocomplete=\"current-password\" required></label> \
         <button type=\"submit\" id=\"login\">log in</button></form>\n\
         <p>The operator token is the one <code>farm submit</code> uses. The worker token does not open the console.</p>\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use farm_rpc::view::JobStateName;

    fn status(out: &str) -> StatusView {
        StatusView {
            job: 3,
            state: JobStateName::Labelling,
            error: "<img src=x onerror=alert(1)>".into(),
            phases: vec![PhaseView {
                name: "label".into(),
                total: 10,
                done: 4,
                running: 2,
                quarantined: 0,
                elapsed_s: 8.0,
            }],
            workers: 1,
            out: out.into(),
            splits: Vec::new(),
            priority: 1,
            quarantined: 1,
        }
    }

    #[test]
    fn every_supplied_string_is_escaped() {
        let out = "/data/<script>alert(1)</script>";
        let d = JobDetail {
            status: status(out),
            quarantined: vec![(7, "worker said <b>no</b>".into())],
            seed: 1,
            scenes: 2,
            labels_only: false,
            labels_committed: 0,
            labels: None,
        };
        let page = job_page(&d, "", "");
        assert!(!page.contains("<script>"), "{page}");
        assert!(!page.contains("<img src=x"), "{page}");
        assert!(!page.contains("<b>no</b>"));
        assert!(page.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
        let jobs = jobs_page(
            &[status(out)],
            &[(3, 9, "<i>render failed</i>".into())],
            &[("submit".into(), "<x>".into(), 2)],
            1,
        );
        assert!(
            !jobs.contains("<script>") && !jobs.contains("<x>") && !jobs.contains("<i>"),
            "{jobs}"
        );
        assert!(jobs.contains("&lt;i&gt;render failed&lt;/i&gt;"), "{jobs}");
        let w = workers_page(&[WorkerRow {
            id: "00".into(),
            name: "<script>w</script>".into(),
            threads: 1,
            leases: 0,
            last_seen_s: 1.0,
            completed: 0,
            per_minute: 0.0,
            last_lease: None,
        }]);
        assert!(!w.contains("<script>"));
    }

    #[test]
    fn rate_and_eta_follow_the_counts() {
        let p = &status("x").phases[0];
        let (rate, eta) = rate_and_eta(p, false);
        assert!((rate - 0.5).abs() < 1e-12);
        assert_eq!(eta, Some(12.0));
        assert_eq!(rate_and_eta(p, true).1, None, "no ETA once over");
        assert_eq!(duration(3725.0), "1 h 02 min");
        assert_eq!(duration(65.0), "1 min 05 s");
    }
}
