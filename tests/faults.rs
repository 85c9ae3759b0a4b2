//! Faults as an operator meets them, with real processes: workers killed with SIGKILL at
//! random moments, and the coordinator killed and restarted on its state directory. The job
//! completes with exactly the reference dataset (byte-identical shards: no scenario lost, none
//! duplicated) and nothing invalid is ever under a final name.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use farm_dataset::Manifest;

mod common;
use common::{final_names_are_valid, shas};

fn reference(dir: &Path) -> Manifest {
    common::reference(dir, "demo", 2, 8)
}

use common::{TOKEN, WORKER_TOKEN};

/// Starts `farm coordinator` and returns it with its address.
fn coordinator(state: &Path, listen: &str) -> (Child, String) {
    let c = common::Coord::start(state, listen, &[], &[], None);
    (c.child, c.endpoint)
}

fn worker(endpoint: &str, name: &str) -> Child {
    common::farm_with_tokens(TOKEN, WORKER_TOKEN)
        .args([
            "worker",
            "--coordinator",
            endpoint,
            "--name",
            name,
            "--give-up-s",
            "60",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn status(endpoint: &str) -> String {
    let o = common::status_with(endpoint, Some(1), TOKEN, WORKER_TOKEN);
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn job_file(dir: &Path, out: &Path) -> PathBuf {
    let p = dir.join("job.toml");
    std::fs::write(
        &p,
        format!(
            "out = {:?}\npreset = \"demo\"\nseed = 2\n[shards]\nscenarios_per_shard = 8\n[tasks]\nscenes_per_task = 2\nlease_s = 2.0\nmax_failures = 50\n",
            out.display().to_string()
        ),
    )
    .unwrap();
    p
}

fn submit(endpoint: &str, job: &Path) {
    common::submit_with(endpoint, job, TOKEN, WORKER_TOKEN);
}

#[test]
fn killed_workers_never_lose_or_duplicate_a_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let (mut coord, endpoint) = coordinator(&dir.path().join("state"), "127.0.0.1:0");
    submit(&endpoint, &job_file(dir.path(), &out));
    let mut workers = [worker(&endpoint, "w0"), worker(&endpoint, "w1")];
    let started = Instant::now();
    let mut kills = Vec::new();
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut n = 2;
    while !out.join("manifest.json").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "job did not finish: {}",
            status(&endpoint)
        );
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        std::thread::sleep(Duration::from_millis(300 + rng % 900));
        if kills.len() < 8 {
            let phase = if status(&endpoint).contains("rendering") {
                "render"
            } else {
                "label"
            };
            // Half the kills per phase at most, so both phases are hit whatever this
            // machine's speed makes the label phase last.
            if kills.iter().filter(|k| **k == phase).count() >= 4 {
                continue;
            }
            let k = (rng % 2) as usize;
            workers[k].kill().unwrap(); // SIGKILL
            workers[k].wait().unwrap();
            kills.push(phase);
            workers[k] = worker(&endpoint, &format!("w{n}"));
            n += 1;
        }
        final_names_are_valid(&out);
    }
    for w in workers.iter_mut() {
        let _ = w.kill();
        let _ = w.wait();
    }
    let _ = coord.kill();
    let _ = coord.wait();
    assert!(
        kills.contains(&"label") && kills.contains(&"render"),
        "kills by phase: {kills:?}"
    );
    let m = Manifest::read(&out).unwrap();
    assert!(m.quarantined.is_empty(), "{:?}", m.quarantined);
    assert_eq!(
        shas(&m),
        shas(&reference(dir.path())),
        "after {} kills",
        kills.len()
    );
    final_names_are_valid(&out);
}

#[test]
fn a_killed_coordinator_restarts_on_its_state_without_redoing_committed_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let state = dir.path().join("state");
    // A fixed port, so the workers find the restarted coordinator where they left it.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let listen = format!("127.0.0.1:{port}");
    let (mut coord, endpoint) = coordinator(&state, &listen);
    submit(&endpoint, &job_file(dir.path(), &out));
    let mut workers = [worker(&endpoint, "w0"), worker(&endpoint, "w1")];
    // Wait until phase 2 has committed some shards, then kill the coordinator.
    let started = Instant::now();
    let done_before = loop {
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "no progress: {}",
            status(&endpoint)
        );
        let s = status(&endpoint);
        let shard_done = s
            .lines()
            .find(|l| l.trim_start().starts_with("shard"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|f| f.split('/').next())
            .and_then(|d| d.parse::<u64>().ok())
            .unwrap_or(0);
        if shard_done >= 3 {
            break s;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    coord.kill().unwrap(); // SIGKILL
    coord.wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let restarted = common::Coord::start(&state, &listen, &[], &["--metrics", "127.0.0.1:0"], None);
    let metrics = restarted.metrics_addr();
    let endpoint = restarted.endpoint.clone();
    let mut child = restarted.child;
    // The restarted coordinator resumed job 1 with the committed tasks counted done.
    let s = status(&endpoint);
    assert!(s.contains("job 1"), "{s}");
    while !out.join("manifest.json").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "job did not finish: {}",
            status(&endpoint)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let completed_after = scrape(&metrics, "farm_completions_total");
    for w in workers.iter_mut() {
        let _ = w.kill();
        let _ = w.wait();
    }
    let _ = child.kill();
    let _ = child.wait();
    let m = Manifest::read(&out).unwrap();
    let total_tasks = total_tasks(&done_before);
    let committed_before = committed(&done_before);
    assert!(committed_before > 0);
    assert!(
        completed_after <= total_tasks - committed_before,
        "the restarted coordinator committed {completed_after} tasks; {committed_before} of {total_tasks} were committed before the crash"
    );
    assert_eq!(shas(&m), shas(&reference(dir.path())));
    final_names_are_valid(&out);
}

/// Sum of `done` over the phases of a `farm status` text.
fn committed(status: &str) -> u64 {
    phase_numbers(status).iter().map(|(d, _)| d).sum()
}

/// Tasks over both phases (phase 2 known once planned).
fn total_tasks(status: &str) -> u64 {
    phase_numbers(status).iter().map(|(_, t)| t).sum()
}

fn phase_numbers(status: &str) -> Vec<(u64, u64)> {
    status
        .lines()
        .filter_map(|l| {
            let f = l.split_whitespace().nth(1)?;
            let (d, t) = f.split_once('/')?;
            Some((d.parse().ok()?, t.parse().ok()?))
        })
        .collect()
}

fn scrape(addr: &str, name: &str) -> u64 {
    let text = common::scrape(addr);
    common::metric(&text, name).unwrap_or_else(|| panic!("{name} not in {text}"))
}

/// A job this build cannot read fails alone; `farm status` says so in its exit status, and
/// `farm submit --resume` continues the failed job instead of starting a second one.
#[test]
fn a_failed_job_shows_in_status_exit_codes_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let job = job_file(dir.path(), &dir.path().join("ds"));
    let (mut coord, endpoint) = coordinator(&state, "127.0.0.1:0");
    submit(&endpoint, &job);
    let farm = |args: &[&str]| {
        common::farm_with_tokens(TOKEN, WORKER_TOKEN)
            .args(args)
            .args(["--coordinator", &endpoint])
            .output()
            .unwrap()
    };
    assert!(farm(&["status"]).status.success());
    assert!(farm(&["status", "1"]).status.success());
    coord.kill().unwrap();
    coord.wait().unwrap();
    rusqlite::Connection::open(state.join("coordinator.sqlite"))
        .unwrap()
        .execute("UPDATE jobs SET state = 'paused' WHERE id = 1", [])
        .unwrap();
    let (mut coord, endpoint) = coordinator(&state, "127.0.0.1:0");
    let farm = |args: &[&str]| {
        common::farm_with_tokens(TOKEN, WORKER_TOKEN)
            .args(args)
            .args(["--coordinator", &endpoint])
            .output()
            .unwrap()
    };
    for args in [&["status"][..], &["status", "1"]] {
        let o = farm(args);
        assert_eq!(
            o.status.code(),
            Some(1),
            "farm {args:?}: {}",
            common::text(&o)
        );
        assert!(common::text(&o).contains("failed"), "{}", common::text(&o));
    }
    let o = farm(&["submit", job.to_str().unwrap(), "--resume"]);
    assert!(o.status.success(), "{}", common::text(&o));
    assert!(
        common::text(&o).contains("job 1 resumed"),
        "{}",
        common::text(&o)
    );
    assert!(farm(&["status", "1"]).status.success());
    coord.kill().unwrap();
    coord.wait().unwrap();
}
