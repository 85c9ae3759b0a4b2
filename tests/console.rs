//! The web console against a real `farm coordinator` and `farm worker` processes on loopback,
//! driven by headless Chromium through chromedriver: the login (the operator token opens it,
//! a wrong or the worker token does not, the cookie is HttpOnly and no page holds the token),
//! a running job's progress advancing without a reload, a finished job's label statistics and
//! gallery decoded in the browser, and every spec string escaped (an output directory named
//! `<script>…`). Beside it, the same rules over plain HTTP (bearer tokens, bounded requests),
//! and the bounded read of a published dataset. Screenshots go to
//! `$CARGO_TARGET_TMPDIR/console/`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

mod common;
use common::webdriver::Browser;
use common::{Coord, TOKEN, WORKER_TOKEN};

/// What an output directory named by a careless (or hostile) operator looks like.
const EVIL: &str = "<script>window.__pwned=1</script>";

/// A smoke job writing to `out`, with `tasks` as its `[tasks]` table's body.
fn job_file(dir: &Path, name: &str, out: &Path, tasks: &str) -> PathBuf {
    let body = format!(
        "preset = \"smoke\"\nseed = 5\n[shards]\nscenarios_per_shard = 8\n[tasks]\n{tasks}\n"
    );
    common::job_toml(dir, name, out, &body)
}

fn console_addr(c: &Coord) -> String {
    assert!(
        c.wait_for_log("console on http://", 10),
        "no console address logged"
    );
    let log = c.log.lock().unwrap();
    log.iter()
        .rev()
        .find_map(|l| l.strip_prefix("console on http://"))
        .unwrap()
        .trim_end_matches("/console")
        .trim()
        .to_string()
}

/// One raw HTTP request; returns (status, headers and body as text).
fn http(addr: &str, request: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    (status, text)
}

fn get(addr: &str, path: &str, auth: Option<&str>) -> (u16, String) {
    let auth = auth.map_or(String::new(), |t| format!("authorization: Bearer {t}\r\n"));
    http(
        addr,
        &format!("GET {path} HTTP/1.1\r\nhost: x\r\n{auth}\r\n"),
    )
}

fn shots() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("console");
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn the_console_in_a_browser_logs_in_shows_live_progress_and_a_decoded_gallery() {
    let dir = tempfile::tempdir().unwrap();
    let c = Coord::start(
        &dir.path().join("state"),
        "127.0.0.1:0",
        &[],
        &["--console", "127.0.0.1:0"],
        None,
    );
    let addr = console_addr(&c);
    let base = format!("http://{addr}");
    let out = dir.path().join(EVIL);
    // One scene per label task: seven tasks, so progress moves in visible steps.
    let o = c.farm(&[
        "submit",
        job_file(dir.path(), "job-1", &out, "scenes_per_task = 1")
            .to_str()
            .unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::text(&o));

    let b = Browser::start();
    // Not logged in: the console sends the browser to its login form.
    b.goto(&format!("{base}/console"));
    assert!(b.url().ends_with("/console/login"), "{}", b.url());
    b.type_into("#token", "not-the-token");
    b.click("#login");
    b.wait_until(
        "return !!document.getElementById('login-error')",
        10,
        "a wrong token is refused on the page",
    );
    assert!(
        b.find("#jobs").is_none(),
        "no jobs page behind a wrong token"
    );
    b.screenshot(&shots().join("wrong-token.png"));
    b.type_into("#token", WORKER_TOKEN);
    b.click("#login");
    b.wait_until(
        "var e = document.getElementById('login-error'); return !!e && e.textContent.indexOf('worker token') >= 0",
        10,
        "the worker token is refused",
    );
    b.type_into("#token", TOKEN);
    b.click("#login");
    b.wait_until(
        "return !!document.getElementById('jobs')",
        10,
        "the operator token opens the jobs page",
    );
    assert_eq!(
        b.eval("return document.cookie").as_str(),
        Some(""),
        "the session cookie is HttpOnly: no script sees it"
    );
    let src = b.source();
    assert!(
        !src.contains(TOKEN) && !b.url().contains(TOKEN),
        "a token in a page or URL"
    );
    assert!(src.contains("&lt;script&gt;window.__pwned=1&lt;/script&gt;"));
    assert_eq!(
        b.eval("return window.__pwned === undefined").as_bool(),
        Some(true)
    );
    assert_eq!(
        b.eval("return document.scripts.length").as_i64(),
        Some(1),
        "only the console's own script"
    );

    // No worker yet: nothing done. Then one starts, and the bar moves without a reload.
    let progress =
        "var p = document.querySelector('progress[data-phase=\"label\"]'); return p ? p.value : -1";
    b.eval("window.__marker = 42; return true");
    assert_eq!(b.eval(progress).as_f64(), Some(0.0));
    // The worker holds the task of scene 6 for a while, so the job is seen mid-labelling.
    let mut worker = common::farm_with_tokens(TOKEN, WORKER_TOKEN)
        .args([
            "worker",
            "--coordinator",
            &c.endpoint,
            "--name",
            "w-<b>1</b>",
        ])
        .args(["--give-up-s", "60"])
        .env("FARM_FAILPOINTS", "delay=5/6/6000")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    b.wait_until(
        "var p = document.querySelector('progress[data-phase=\"label\"]'); return !!p && p.value > 0",
        120,
        "the label progress advances",
    );
    assert_eq!(
        b.eval("return window.__marker").as_i64(),
        Some(42),
        "the page updated in place, it was not reloaded"
    );
    // A second job submitted while the page is open gets its row without a reload.
    let out2 = dir.path().join("second");
    let o = c.farm(&[
        "submit",
        job_file(dir.path(), "job-4", &out2, "scenes_per_task = 4")
            .to_str()
            .unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::text(&o));
    b.wait_until(
        "return !!document.querySelector('#jobs a[href=\"/console/jobs/2\"]') && !!document.querySelector('progress[data-job=\"2\"][data-phase=\"label\"]')",
        10,
        "the second job's row appears",
    );
    assert_eq!(b.eval("return window.__marker").as_i64(), Some(42));
    b.screenshot(&shots().join("jobs-running.png"));

    // Mid-labelling, the job page counts the labels committed so far and plots them.
    b.goto(&format!("{base}/console/jobs/1"));
    b.wait_until(
        "return document.body.textContent.indexOf('Labels so far') >= 0",
        10,
        "a running job's labels so far",
    );
    b.wait_until(
        "var i = document.querySelector('img[src*=\"balance.png\"]'); return !!i && i.complete && i.naturalWidth > 0",
        10,
        "the running job's label balance plot decodes",
    );
    b.screenshot(&shots().join("job-running.png"));

    // The workers page lists the worker, its name escaped.
    b.goto(&format!("{base}/console/workers"));
    b.wait_until(
        "var t = document.getElementById('workers'); return !!t && t.rows.length > 1 && t.textContent.indexOf('w-<b>1</b>') >= 0",
        10,
        "the worker is listed by its name, as text",
    );

    // Finished: the job page reads the published shards and the gallery decodes.
    common::wait_for_manifest(&out, 300, || {
        String::from_utf8_lossy(&c.farm(&["status", "1"]).stdout).into_owned()
    });
    b.goto(&format!("{base}/console/jobs/1"));
    b.wait_until(
        "var i = document.querySelectorAll('img.sample'); return i.length > 0 && Array.prototype.every.call(i, function (x) { return x.complete && x.naturalWidth > 0; })",
        60,
        "the gallery's images decode",
    );
    b.wait_until(
        "var i = document.querySelector('img[src*=\"balance.png\"]'); return !!i && i.complete && i.naturalWidth > 0",
        10,
        "the label balance plot decodes",
    );
    let text = b
        .eval("return document.body.textContent")
        .as_str()
        .unwrap()
        .to_string();
    assert!(text.contains("finished"), "{text}");
    assert!(
        text.contains("Label balance") && text.contains("Gallery"),
        "{text}"
    );
    assert_eq!(
        b.eval("return window.__pwned === undefined").as_bool(),
        Some(true)
    );
    b.screenshot(&shots().join("job-finished.png"));
    b.eval("document.getElementById('gallery').scrollIntoView(); return true");
    b.screenshot(&shots().join("job-gallery.png"));

    // Logging out ends the session.
    b.click(".logout button");
    b.wait_until(
        "return !!document.getElementById('token')",
        10,
        "back at the login form",
    );
    b.goto(&format!("{base}/console"));
    assert!(b.url().ends_with("/console/login"));
    let _ = worker.kill();
    let _ = worker.wait();
    c.kill();
}

#[test]
fn the_console_over_http_keeps_the_api_rules_and_bounds_requests() {
    let dir = tempfile::tempdir().unwrap();
    let c = Coord::start(
        &dir.path().join("state"),
        "127.0.0.1:0",
        &[],
        &["--console", "127.0.0.1:0", "--metrics", "127.0.0.1:0"],
        None,
    );
    let addr = console_addr(&c);
    let (s, body) = get(&addr, "/console/api/jobs", None);
    assert_eq!(s, 401, "{body}");
    let (s, _) = get(&addr, "/console/api/jobs", Some("wrong"));
    assert_eq!(s, 401);
    let (s, body) = get(&addr, "/console/api/jobs", Some(WORKER_TOKEN));
    assert_eq!(s, 403, "the worker token opens nothing: {body}");
    let (s, body) = get(&addr, "/console/api/jobs", Some(TOKEN));
    assert_eq!(s, 200, "{body}");
    assert!(body.contains("\"jobs\":[]"), "{body}");
    for h in [
        "content-security-policy",
        "x-content-type-options: nosniff",
        "cache-control: no-store",
    ] {
        assert!(body.to_ascii_lowercase().contains(h), "{h} missing: {body}");
    }
    // The host's root is the console.
    let (s, body) = get(&addr, "/", None);
    assert!(
        s == 303 && body.to_ascii_lowercase().contains("location: /console\r\n"),
        "{s}: {body}"
    );
    // A page without a session goes to the login form; a forged cookie is not a session.
    let (s, body) = get(&addr, "/console", None);
    assert_eq!(s, 303, "{body}");
    let (s, _) = http(&addr, "GET /console HTTP/1.1\r\nhost: x\r\ncookie: farm_console=0123456789abcdef0123456789abcdef\r\n\r\n");
    assert_eq!(s, 303);
    // Logging in sets an HttpOnly, SameSite cookie whose value is not the token.
    let form = format!("token={TOKEN}");
    let (s, resp) = http(&addr, &format!("POST /console/login HTTP/1.1\r\nhost: x\r\ncontent-type: application/x-www-form-urlencoded\r\ncontent-length: {}\r\n\r\n{form}", form.len()));
    assert_eq!(s, 303, "{resp}");
    let cookie = resp
        .lines()
        .find_map(|l| l.strip_prefix("set-cookie: "))
        .expect("a session cookie");
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );
    assert!(!cookie.contains(TOKEN), "{cookie}");
    let sid = cookie.split(';').next().unwrap();
    let (s, page) = http(
        &addr,
        &format!("GET /console HTTP/1.1\r\nhost: x\r\ncookie: {sid}\r\n\r\n"),
    );
    assert_eq!(s, 200);
    assert!(page.contains("<h1>Jobs</h1>") && !page.contains(TOKEN));
    // Bounded: a login body over 4 KiB, a request head over 8 KiB, a job id that is not one.
    let big = "x".repeat(64 << 10);
    let (s, _) = http(&addr, &format!("POST /console/login HTTP/1.1\r\nhost: x\r\ncontent-type: application/x-www-form-urlencoded\r\ncontent-length: {}\r\n\r\ntoken={big}", big.len() + 6));
    assert_eq!(s, 413);
    let (s, _) = http(
        &addr,
        &format!("GET /console HTTP/1.1\r\nhost: x\r\nx-junk: {big}\r\n\r\n"),
    );
    assert_eq!(s, 431);
    let (s, _) = get(&addr, "/console/api/jobs/%3Cscript%3E", Some(TOKEN));
    assert_eq!(s, 400);
    let (s, _) = get(&addr, "/console/api/jobs/99", Some(TOKEN));
    assert_eq!(s, 404);
    // Refusals are counted where operators look; the console is on the metrics port too.
    let metrics = c.metrics_addr();
    let scrape = common::scrape(&metrics);
    assert!(scrape.contains("rpc=\"console\""), "{scrape}");
    let (s, _) = get(&metrics, "/console/api/workers", Some(TOKEN));
    assert_eq!(s, 200);

    // A scene whose render fails: its shard task is quarantined at the first failure, and
    // the job's page says which task and why, running or over.
    let out = dir.path().join("poisoned");
    let spec = job_file(dir.path(), "poisoned", &out, "max_failures = 1");
    let o = c.farm(&["submit", spec.to_str().unwrap()]);
    assert!(o.status.success(), "{}", common::text(&o));
    let mut worker = common::farm_with_tokens(TOKEN, WORKER_TOKEN)
        .args(["worker", "--coordinator", &c.endpoint, "--give-up-s", "60"])
        .env("FARM_FAILPOINTS", "render_error=0")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    common::wait_for_manifest(&out, 300, || {
        String::from_utf8_lossy(&c.farm(&["status", "1"]).stdout).into_owned()
    });
    let t0 = std::time::Instant::now();
    let page = loop {
        let (s, page) = get(&addr, "/console/jobs/1", Some(TOKEN));
        assert_eq!(s, 200, "{page}");
        if page.contains("rendering scene 0 failed") || t0.elapsed() > Duration::from_secs(30) {
            break page;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(page.contains("incomplete"), "{page}");
    assert!(page.contains("Quarantined tasks"), "{page}");
    assert!(
        page.contains("rendering scene 0 failed"),
        "the reason is shown: {page}"
    );
    let (_, jobs) = get(&addr, "/console/api/jobs", Some(TOKEN));
    assert!(jobs.contains("\"state\":\"incomplete\""), "{jobs}");
    let _ = worker.kill();
    let _ = worker.wait();
    c.kill();
}

#[test]
fn a_published_dataset_is_read_within_the_byte_bound() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("data");
    let o = common::farm(&[
        "generate",
        "--preset",
        "smoke",
        "--seed",
        "3",
        "--scenarios-per-shard",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let m = farm_dataset::Manifest::read(&out).unwrap();
    let shards: Vec<u64> = m
        .splits
        .values()
        .flat_map(|s| s.shards.iter().map(|x| x.bytes))
        .collect();
    let total: u64 = m.splits.values().map(|s| s.scenarios).sum();
    let loc = farm_dataset::Location::parse(out.to_str().unwrap()).unwrap();
    use farm_coordinator::console::published::{read, GALLERY_SAMPLES};
    let all = read(&loc, 1, u64::MAX).unwrap();
    assert_eq!(all.shards_read, shards.len());
    assert_eq!(all.scenarios_read, total);
    assert_eq!(all.labels.scenarios(), total);
    assert_eq!(all.gallery.len(), GALLERY_SAMPLES.min(total as usize));
    assert!(all.gallery.iter().all(|g| g.png.starts_with(b"\x89PNG")));
    // A budget of the two smallest shards reads at most those bytes.
    let mut sorted = shards.clone();
    sorted.sort();
    let budget = sorted[0] + sorted[1];
    let some = read(&loc, 1, budget).unwrap();
    assert!(some.bytes_read <= budget, "{} > {budget}", some.bytes_read);
    assert!(
        some.shards_read >= 1 && some.shards_read < shards.len(),
        "{}",
        some.shards_read
    );
    assert!(some.scenarios_read < total);
    // A damaged shard is an error naming it, not a panic.
    let first = &m.splits.values().next().unwrap().shards[0];
    let path = out.join(&first.path);
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&path, bytes).unwrap();
    let e = read(&loc, 1, u64::MAX).unwrap_err();
    assert!(e.contains(&first.path), "{e}");
}
