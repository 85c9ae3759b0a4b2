//! The cluster test's harness: one compose project (`docker-compose -p NAME -f
//! deploy/compose.yaml`) with its variables, removed on drop with whatever a killed earlier run
//! left; the dataset check against `farm generate`'s.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use farm_dataset::Manifest;

use crate::common;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

pub fn run(c: &mut Command) -> Output {
    let o = c.output().unwrap_or_else(|e| panic!("{c:?}: {e}"));
    assert!(
        o.status.success(),
        "{c:?}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

pub fn docker(args: &[&str]) -> Output {
    run(Command::new("docker").args(args))
}

/// One compose project: `docker-compose -p NAME -f deploy/compose.yaml` with its variables;
/// on drop, every container, network and volume it made is removed, and the test's images.
pub struct Cluster {
    pub project: String,
    pub env: Vec<(&'static str, String)>,
    pub images: Vec<String>,
    pub metrics: String,
    pub started: Instant,
    pub schedule: Vec<String>,
}

/// Removes what an earlier run of this test left when it was killed outright (its process is
/// gone, so its Drop never ran): containers, networks and volumes of `farmtestPID` projects
/// whose PID no longer exists, and their images.
pub fn remove_stale_projects() {
    let Ok(o) = Command::new("docker")
        .args([
            "ps",
            "-a",
            "--filter",
            "label=com.docker.compose.project",
            "--format",
            "{{.Label \"com.docker.compose.project\"}}",
        ])
        .output()
    else {
        return;
    };
    let mut stale: Vec<String> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|p| {
            let pid = p.strip_prefix("farmtest")?.parse::<u32>().ok()?;
            (!Path::new(&format!("/proc/{pid}")).exists()).then(|| p.to_string())
        })
        .collect();
    stale.sort();
    stale.dedup();
    for p in stale {
        eprintln!("cluster: removing {p}, left by a run that was killed");
        let _ = Command::new("docker-compose")
            .args(["-p", &p, "-f"])
            .arg(root().join("deploy/compose.yaml"))
            .args(["down", "-v", "--remove-orphans", "--timeout", "5"])
            .env("FARM_OPERATOR_TOKEN", "x")
            .env("FARM_WORKER_TOKEN", "y")
            .env("FARM_S3_KEY", "z")
            .output();
        for i in [format!("farm:{p}"), format!("farm-store:{p}")] {
            let _ = Command::new("docker").args(["rmi", "-f", &i]).output();
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let o = self
                .compose()
                .args(["logs", "--no-color", "--tail=60"])
                .output();
            if let Ok(o) = o {
                eprintln!("{}", String::from_utf8_lossy(&o.stdout));
            }
        }
        let _ = self
            .compose()
            .args(["down", "-v", "--remove-orphans", "--timeout", "5"])
            .output();
        // `run --rm` containers a panic left behind.
        if let Ok(o) = Command::new("docker")
            .args(["ps", "-aq", "--filter"])
            .arg(format!("label=com.docker.compose.project={}", self.project))
            .output()
        {
            for id in String::from_utf8_lossy(&o.stdout).split_whitespace() {
                let _ = Command::new("docker").args(["rm", "-f", id]).output();
            }
        }
        for i in &self.images {
            let _ = Command::new("docker").args(["rmi", "-f", i]).output();
        }
    }
}

impl Cluster {
    /// The operator's command line: `docker-compose -p PROJECT -f deploy/compose.yaml`.
    pub fn compose(&self) -> Command {
        let mut c = Command::new("docker-compose");
        c.args(["-p", &self.project, "-f"])
            .arg(root().join("deploy/compose.yaml"));
        for (k, v) in &self.env {
            c.env(k, v);
        }
        c
    }

    /// The name of container `n` of `service`, found by compose's labels (v1 names it
    /// `PROJECT_SERVICE_N`, v2 `PROJECT-SERVICE-N`).
    pub fn container(&self, service: &str, n: u32) -> String {
        let o = docker(&[
            "ps",
            "-a",
            "--filter",
            &format!("label=com.docker.compose.project={}", self.project),
            "--filter",
            &format!("label=com.docker.compose.service={service}"),
            "--filter",
            &format!("label=com.docker.compose.container-number={n}"),
            "--format",
            "{{.Names}}",
        ]);
        let name = String::from_utf8_lossy(&o.stdout).trim().to_string();
        assert!(
            !name.is_empty() && !name.contains('\n'),
            "{service} {n}: {name:?}"
        );
        name
    }

    /// An unlabelled counter of the coordinator's `/metrics` (0 while it does not answer:
    /// counters restart with the coordinator).
    pub fn counter(&self, name: &str) -> u64 {
        common::try_scrape(&self.metrics)
            .and_then(|t| common::metric(&t, name))
            .unwrap_or(0)
    }

    pub fn completions(&self) -> u64 {
        self.counter("farm_completions_total")
    }

    pub fn expired(&self) -> u64 {
        self.counter("farm_leases_expired_total")
    }

    pub fn log(&mut self, what: String) {
        let line = format!("  t={:>5.1}s  {what}", self.started.elapsed().as_secs_f64());
        eprintln!("cluster:{line}");
        self.schedule.push(line);
    }

    /// `docker-compose run --rm farm ARGS`, retried while the coordinator is not up yet.
    pub fn farm(&self, args: &[&str], retry_s: u64) -> String {
        let t0 = Instant::now();
        loop {
            let o = self
                .compose()
                .args(["run", "--rm", "-T", "farm"])
                .args(args)
                .output()
                .unwrap();
            if o.status.success() {
                return String::from_utf8_lossy(&o.stdout).into_owned();
            }
            assert!(
                t0.elapsed() < Duration::from_secs(retry_s),
                "farm {args:?}: {}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            std::thread::sleep(Duration::from_secs(1));
        }
    }
}

/// Waits until `cond` holds, failing after `secs`.
pub fn wait_for(what: &str, secs: u64, mut cond: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "timed out after {secs} s waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// The dataset under `dir` (the store's folder for its prefix) is exactly the reference's:
/// the same shards, byte for byte, the same manifest splits, and no other object.
pub fn check_identical(dir: &Path, reference: &Path) {
    let m = Manifest::read(dir).unwrap();
    let r = Manifest::read(reference).unwrap();
    assert_eq!(m.splits, r.splits, "the same shards, sizes and sha256");
    let mut want: Vec<String> = common::shas(&m).into_iter().map(|(p, _)| p).collect();
    let n = want.len();
    want.sort();
    want.dedup();
    assert_eq!(want.len(), n, "no shard is listed twice");
    assert!(n > 4, "the demo job has shards: {n}");
    for p in &want {
        let got = std::fs::read(dir.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
        assert_eq!(got, std::fs::read(reference.join(p)).unwrap(), "{p}");
    }
    want.push("manifest.json".into());
    want.sort();
    let mut held = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            if e.file_type().unwrap().is_dir() {
                stack.push(e.path());
            } else {
                let rel = e.path().strip_prefix(dir).unwrap().display().to_string();
                held.push(rel);
            }
        }
    }
    held.sort();
    assert_eq!(
        held, want,
        "the store holds the manifest and its shards only (no temporary, no duplicate)"
    );
}
