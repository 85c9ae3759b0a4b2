//! A network partition, for real: the coordinator and one worker in separate network namespaces
//! joined by a veth pair (the test creates and removes them). The link is cut while the worker
//! holds a lease; the lease expires and goes to another worker; when the link returns, the
//! first worker's late completion is refused, and the dataset has no duplicate.
//!
//! Needs root and `ip` (iproute2), so it is `#[ignore]`d in the default run:
//! `cargo test --test partition -- --ignored` (`.ci/run` runs it where it can).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use farm_dataset::Manifest;

mod common;
use common::ip;

const TOKEN: &str = "partition-test-token";
const WORKER_TOKEN: &str = "partition-test-token-worker";

struct Netns {
    names: Vec<String>,
}

impl Drop for Netns {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).status();
        }
    }
}

fn in_ns(ns: &str, args: &[&str], log: &Path) -> Child {
    let exe = env!("CARGO_BIN_EXE_farm");
    Command::new("ip")
        .args(["netns", "exec", ns, exe])
        .args(args)
        .env("FARM_OPERATOR_TOKEN", TOKEN)
        .env("FARM_WORKER_TOKEN", WORKER_TOKEN)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap()
}

fn status(ns: &str, endpoint: &str) -> String {
    let o = Command::new("ip")
        .args([
            "netns",
            "exec",
            ns,
            env!("CARGO_BIN_EXE_farm"),
            "status",
            "1",
            "--coordinator",
            endpoint,
        ])
        .env("FARM_OPERATOR_TOKEN", TOKEN)
        .env("FARM_WORKER_TOKEN", WORKER_TOKEN)
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
#[ignore = "needs root and iproute2: cargo test --test partition -- --ignored"]
fn a_partitioned_workers_late_completion_is_refused_and_nothing_is_duplicated() {
    let dir = tempfile::tempdir().unwrap();
    let tag = std::process::id() % 10_000;
    let (nc, nw) = (format!("farmc{tag}"), format!("farmw{tag}"));
    let (vc, vw) = (format!("fvc{tag}"), format!("fvw{tag}"));
    ip(&["netns", "add", &nc]);
    let _guard_c = Netns {
        names: vec![nc.clone()],
    };
    ip(&["netns", "add", &nw]);
    let _guard_w = Netns {
        names: vec![nw.clone()],
    };
    ip(&["link", "add", &vc, "type", "veth", "peer", "name", &vw]);
    ip(&["link", "set", &vc, "netns", &nc]);
    ip(&["link", "set", &vw, "netns", &nw]);
    for (ns, dev, addr) in [(&nc, &vc, "10.77.0.1/24"), (&nw, &vw, "10.77.0.2/24")] {
        ip(&["-n", ns, "addr", "add", addr, "dev", dev]);
        ip(&["-n", ns, "link", "set", dev, "up"]);
        ip(&["-n", ns, "link", "set", "lo", "up"]);
    }
    let out = dir.path().join("ds");
    let job = dir.path().join("job.toml");
    std::fs::write(
        &job,
        format!(
            "out = {:?}\npreset = \"demo\"\nseed = 2\n[shards]\nscenarios_per_shard = 8\n[tasks]\nscenes_per_task = 2\nlease_s = 2.0\nmax_failures = 50\n",
            out.display().to_string()
        ),
    )
    .unwrap();
    let endpoint = "http://10.77.0.1:7070";
    // A non-loopback address: the token is required, exactly as a cluster runs it.
    let mut coord = in_ns(
        &nc,
        &[
            "coordinator",
            "--allow-out",
            "/",
            "--listen",
            "10.77.0.1:7070",
            "--state",
            dir.path().join("state").to_str().unwrap(),
        ],
        &dir.path().join("coordinator.log"),
    );
    let started = Instant::now();
    loop {
        let o = Command::new("ip")
            .args([
                "netns",
                "exec",
                &nc,
                env!("CARGO_BIN_EXE_farm"),
                "submit",
                job.to_str().unwrap(),
                "--coordinator",
                endpoint,
            ])
            .env("FARM_OPERATOR_TOKEN", TOKEN)
            .env("FARM_WORKER_TOKEN", WORKER_TOKEN)
            .output()
            .unwrap();
        if o.status.success() {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // Worker A across the veth link; wait until it holds a lease in phase 2.
    let log_a = dir.path().join("worker-a.log");
    let mut a = in_ns(
        &nw,
        &["worker", "--coordinator", endpoint, "--name", "a"],
        &log_a,
    );
    loop {
        let s = status(&nc, endpoint);
        if s.contains("rendering") && s.contains("1 running") {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no lease: {s}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Cut the link while A holds the lease; B (beside the coordinator) takes over after expiry.
    ip(&["-n", &nw, "link", "set", &vw, "down"]);
    let mut b = in_ns(
        &nc,
        &["worker", "--coordinator", endpoint, "--name", "b"],
        &dir.path().join("worker-b.log"),
    );
    std::thread::sleep(Duration::from_secs(5));
    ip(&["-n", &nw, "link", "set", &vw, "up"]);
    while !out.join("manifest.json").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "job did not finish: {}",
            status(&nc, endpoint)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // Give A's late messages time to arrive, then stop everything.
    std::thread::sleep(Duration::from_secs(2));
    for c in [&mut a, &mut b, &mut coord] {
        let _ = c.kill();
        let _ = c.wait();
    }
    let coord_log = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap();
    assert!(
        coord_log.contains("lease expired"),
        "no expiry seen:\n{coord_log}"
    );
    let a_log = std::fs::read_to_string(&log_a).unwrap();
    assert!(
        // Refused by the coordinator, as its log or the worker's says, or given up by the worker.
        coord_log.contains("completion refused")
            || a_log.contains("completion refused")
            || a_log.contains("lease lost"),
        "the partitioned worker's late completion was neither refused nor abandoned:\n{coord_log}\n{a_log}"
    );
    // No duplicate, nothing lost: the same shards as the single-process reference.
    let reference = common::reference(dir.path(), "demo", 2, 8);
    assert_eq!(
        common::shas(&Manifest::read(&out).unwrap()),
        common::shas(&reference)
    );
}
