//! A coordinator process on a hostile day: an address-space limit (`ulimit -v`) with many large
//! submissions, and a restart under the same limit; descriptors exhausted and idle connections
//! piled on `/metrics`; the series of finished jobs removed from a scrape.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::TcpStream;
use std::path::Path;
use std::time::{Duration, Instant};

mod common;
use common::Coord;

/// A tower-only job of `scenes` scenes (no work runs: these tests submit and look).
fn job(dir: &Path, name: &str, scenes: u64) -> String {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            "out = {:?}\npreset = \"smoke\"\n[generation.tower]\nparams = [3]\nscenes_per_param = {scenes}\n[generation.clutter]\nscenes_per_param = 0\n[generation.jenga]\nscenes_per_param = 0\n",
            dir.join(name).display().to_string()
        ),
    )
    .unwrap();
    p.display().to_string()
}

/// CPU seconds (user + system) a process has used, from /proc.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the command name (which may hold spaces) start after the last ')'.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    ticks / 100.0
}

fn scrape(addr: &str) -> Option<String> {
    common::try_scrape(addr)
}

#[test]
fn under_an_address_space_limit_large_submissions_are_refused_by_the_budget_and_a_restart_fits() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    // 4 GiB of address space, as in a small pod; the default budget is 1.5 GiB.
    let ulimit = Some("ulimit -v 4194304");
    let c = Coord::start(&state, "127.0.0.1:0", &[], &[], ulimit);
    let (mut admitted, mut busy) = (0, 0);
    for k in 0..15 {
        // 3.5 million scenes each: about 460 MiB by the admission estimate.
        let o = c.farm(&["submit", &job(dir.path(), &format!("j{k}"), 3_500_000)]);
        let text = common::text(&o);
        if o.status.success() {
            admitted += 1;
        } else {
            assert!(text.contains("--memory-budget-mib"), "{text}");
            busy += 1;
        }
    }
    assert_eq!((admitted, busy), (3, 12));
    // A job over the coordinator's limits is refused as bad input (exit 2), naming the field.
    let o = c.farm(&["submit", &job(dir.path(), "huge", 20_000_000)]);
    assert_eq!(o.status.code(), Some(2), "{}", common::text(&o));
    assert!(
        common::text(&o).contains("generation"),
        "{}",
        common::text(&o)
    );
    // Still serving.
    let o = c.farm(&["status"]);
    assert!(o.status.success(), "{}", common::text(&o));
    assert_eq!(common::text(&o).matches("labelling").count(), 3);
    c.kill();
    // The restart, under the same limit, rebuilds the three inside the same budget.
    let c = Coord::start(&state, "127.0.0.1:0", &[], &[], ulimit);
    let o = c.farm(&["status"]);
    assert!(o.status.success(), "{}", common::text(&o));
    assert_eq!(common::text(&o).matches("labelling").count(), 3);
    assert!(!c.logged("memory allocation"));
    c.kill();
}

#[test]
fn metrics_stay_cheap_when_descriptors_run_out_and_idle_connections_pile_up() {
    let dir = tempfile::tempdir().unwrap();
    let c = Coord::start(
        &dir.path().join("state"),
        "127.0.0.1:0",
        &[],
        &["--metrics", "127.0.0.1:0"],
        Some("ulimit -n 96"),
    );
    let metrics = c.metrics_addr();
    let grpc = c.endpoint.trim_start_matches("http://").to_string();
    let pid = c.child.id();
    // Idle connections, more than the process has descriptors for, on both listeners.
    let mut idle = Vec::new();
    for k in 0..400 {
        let addr = if k % 2 == 0 { &metrics } else { &grpc };
        // A full backlog drops the SYN: do not wait for the kernel's retries.
        let sa: std::net::SocketAddr = addr.parse().unwrap();
        if let Ok(s) = TcpStream::connect_timeout(&sa, Duration::from_millis(200)) {
            idle.push(s);
        }
    }
    let t0 = Instant::now();
    let before = cpu_s(pid);
    std::thread::sleep(Duration::from_secs(3));
    let used = cpu_s(pid) - before;
    let wall = t0.elapsed().as_secs_f64();
    assert!(
        used < 0.5 * wall,
        "the coordinator used {used:.2} s of CPU in {wall:.2} s with idle connections"
    );
    drop(idle);
    // Once they are gone it serves scrapes again.
    let t0 = Instant::now();
    let text = loop {
        if let Some(t) = scrape(&metrics).filter(|t| t.contains("farm_leases_total")) {
            break t;
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "no scrape served");
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    let o = c.farm(&["status"]);
    assert!(o.status.success(), "{}", common::text(&o));
    c.kill();
}

#[test]
fn a_finished_jobs_series_leave_the_scrape() {
    let dir = tempfile::tempdir().unwrap();
    let c = Coord::start(
        &dir.path().join("state"),
        "127.0.0.1:0",
        &[],
        &["--metrics", "127.0.0.1:0"],
        None,
    );
    let metrics = c.metrics_addr();
    for k in 0..2 {
        let o = c.farm(&["submit", &job(dir.path(), &format!("s{k}"), 20)]);
        assert!(o.status.success(), "{}", common::text(&o));
    }
    let text = scrape(&metrics).unwrap();
    assert!(
        text.contains("farm_tasks{job=\"1\",state=\"pending\"} 5"),
        "{text}"
    );
    assert!(text.contains("farm_tasks{job=\"2\""), "{text}");
    let o = c.farm(&["cancel", "1"]);
    assert!(o.status.success(), "{}", common::text(&o));
    let text = scrape(&metrics).unwrap();
    assert!(!text.contains("farm_tasks{job=\"1\""), "{text}");
    assert!(text.contains("farm_tasks{job=\"2\""), "{text}");
    c.kill();
}
