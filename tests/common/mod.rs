//! Helpers shared by the process-level tests: running the `farm` binary, the single-process
//! reference dataset, shard checksums, and the "nothing invalid under a final name" check.
//! Every test binary's helpers live here; a test file defines only what is its own.
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(dead_code)] // each test binary uses a subset

use std::path::Path;
use std::process::{Command, Output};

use farm_dataset::Manifest;

pub mod webdriver;

/// Writes `dir/<name>.toml`: a job file whose `out` is `out` and whose other lines are `body`.
pub fn job_toml(dir: &Path, name: &str, out: &Path, body: &str) -> std::path::PathBuf {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, format!("out = {:?}\n{body}", out.display().to_string())).unwrap();
    p
}

/// The `farm` binary cargo built for these tests, with no fail points inherited.
pub fn farm_cmd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_farm"));
    c.env_remove("FARM_FAILPOINTS")
        .env_remove("FARM_COORD_FAILPOINTS");
    c
}

/// [`farm_cmd`] holding an operator and a worker token, as a cluster test's processes do.
pub fn farm_with_tokens(operator: &str, worker: &str) -> Command {
    let mut c = farm_cmd();
    c.env("FARM_OPERATOR_TOKEN", operator)
        .env("FARM_WORKER_TOKEN", worker);
    c
}

/// Runs `farm ARGS` to completion.
pub fn farm(args: &[&str]) -> Output {
    farm_cmd().args(args).output().expect("run farm")
}

/// Runs `farm ARGS` and fails the test unless it succeeds.
pub fn farm_ok(args: &[&str]) -> Output {
    let o = farm(args);
    assert!(
        o.status.success(),
        "farm {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// A run's standard output then standard error.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A run's standard error.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The dataset `farm generate` makes of `preset` with `seed` and `per_shard` scenarios per
/// shard: what a job with the same spec must reproduce byte for byte.
pub fn reference(dir: &Path, preset: &str, seed: u64, per_shard: u32) -> Manifest {
    let out = dir.join("reference");
    let o = Command::new(env!("CARGO_BIN_EXE_farm"))
        .args(["generate", "--preset", preset, "--seed", &seed.to_string()])
        .args(["--scenarios-per-shard", &per_shard.to_string(), "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    Manifest::read(&out).unwrap()
}

/// (path, sha256) of every shard, in manifest order.
pub fn shas(m: &Manifest) -> Vec<(String, String)> {
    m.splits
        .values()
        .flat_map(|s| s.shards.iter().map(|x| (x.path.clone(), x.sha256.clone())))
        .collect()
}

/// Every file under a final shard name is a complete, valid shard.
pub fn final_names_are_valid(out: &Path) {
    for split in ["train", "val", "test"] {
        for e in std::fs::read_dir(out.join(split))
            .into_iter()
            .flatten()
            .flatten()
        {
            let name = e.file_name().to_string_lossy().into_owned();
            if !name.starts_with('.') {
                farm_dataset::read_shard(&e.path()).unwrap_or_else(|err| panic!("{name}: {err}"));
            }
        }
    }
}

/// Runs `ip ARGS` (iproute2), failing the test with its message.
pub fn ip(args: &[&str]) {
    let o = Command::new("ip")
        .args(args)
        .output()
        .expect("run ip (iproute2)");
    assert!(
        o.status.success(),
        "ip {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The text of a `/metrics` endpoint (`host:port`, or `http://host:port[/metrics]`), or `None`
/// while it does not answer (2 s to connect, 10 s to read).
pub fn try_scrape(addr: &str) -> Option<String> {
    use std::io::{Read, Write};
    use std::time::Duration;
    let addr = addr
        .trim_start_matches("http://")
        .trim_end_matches("/metrics");
    let sa: std::net::SocketAddr = addr.parse().ok()?;
    let mut s = std::net::TcpStream::connect_timeout(&sa, Duration::from_secs(2)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    s.write_all(b"GET /metrics HTTP/1.1\r\nhost: x\r\n\r\n")
        .ok()?;
    let mut out = String::new();
    s.read_to_string(&mut out).ok()?;
    Some(out)
}

/// [`try_scrape`], failing the test when the endpoint does not answer.
pub fn scrape(addr: &str) -> String {
    try_scrape(addr).unwrap_or_else(|| panic!("no answer from {addr}/metrics"))
}

/// The value of an unlabelled series `name` in a scrape's text.
pub fn metric(text: &str, name: &str) -> Option<u64> {
    text.lines()
        .find_map(|l| l.strip_prefix(&format!("{name} "))?.trim().parse().ok())
}

/// `farm status [JOB] --coordinator ENDPOINT` with the given operator and worker tokens.
pub fn status_with(endpoint: &str, job: Option<u64>, operator: &str, worker: &str) -> Output {
    let mut c = farm_with_tokens(operator, worker);
    c.arg("status");
    if let Some(j) = job {
        c.arg(j.to_string());
    }
    c.args(["--coordinator", endpoint]).output().unwrap()
}

/// `farm submit JOB --coordinator ENDPOINT` with the given tokens, failing the test unless it
/// is accepted.
pub fn submit_with(endpoint: &str, job: &Path, operator: &str, worker: &str) {
    let o = farm_with_tokens(operator, worker)
        .args(["submit", job.to_str().unwrap(), "--coordinator", endpoint])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A `farm coordinator` child process (tokens `operator` / `worker`, every output allowed),
/// with its log kept for [`Coord::wait_for_log`].
pub struct Coord {
    /// The process.
    pub child: std::process::Child,
    /// `http://host:port`.
    pub endpoint: String,
    /// Its log lines so far.
    pub log: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

impl Coord {
    /// Starts one on `listen` (`127.0.0.1:0` for any port) with extra environment and flags;
    /// `shell_prefix` runs it under `sh -c "PREFIX; exec farm …"` (e.g. a `ulimit`).
    pub fn start(
        state: &Path,
        listen: &str,
        env: &[(&str, &str)],
        flags: &[&str],
        shell_prefix: Option<&str>,
    ) -> Coord {
        use std::io::{BufRead, BufReader};
        let args: Vec<String> = [
            "coordinator",
            "--allow-out",
            "/",
            "--listen",
            listen,
            "--state",
            state.to_str().unwrap(),
        ]
        .iter()
        .chain(flags)
        .map(|s| s.to_string())
        .collect();
        let mut cmd = match shell_prefix {
            Some(prefix) => {
                let mut c = Command::new("sh");
                let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
                c.arg("-c").arg(format!(
                    "{prefix}; exec '{}' {}",
                    env!("CARGO_BIN_EXE_farm"),
                    quoted.join(" ")
                ));
                c.env_remove("FARM_FAILPOINTS")
                    .env_remove("FARM_COORD_FAILPOINTS");
                c
            }
            None => {
                let mut c = farm_cmd();
                c.args(&args);
                c
            }
        };
        cmd.env("FARM_OPERATOR_TOKEN", TOKEN)
            .env("FARM_WORKER_TOKEN", WORKER_TOKEN);
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd
            .stderr(std::process::Stdio::piped())
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let addr = loop {
            let line = lines.next().expect("coordinator exited").unwrap();
            if let Some(a) = line.strip_prefix("coordinator listening on ") {
                break a.trim().to_string();
            }
        };
        let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let keep = log.clone();
        // Keep draining its log so it never blocks on a full pipe.
        std::thread::spawn(move || {
            for l in lines.map_while(Result::ok) {
                keep.lock().unwrap().push(l);
            }
        });
        Coord {
            child,
            endpoint: format!("http://{addr}"),
            log,
        }
    }

    /// Waits up to `secs` for a log line containing `needle`.
    pub fn wait_for_log(&self, needle: &str, secs: u64) -> bool {
        let t0 = std::time::Instant::now();
        while t0.elapsed() < std::time::Duration::from_secs(secs) {
            if self.log.lock().unwrap().iter().any(|l| l.contains(needle)) {
                return true;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        false
    }

    /// The `/metrics` address (`host:port`) of one started with `--metrics`.
    pub fn metrics_addr(&self) -> String {
        assert!(
            self.wait_for_log("metrics on http://", 10),
            "no metrics address logged"
        );
        let log = self.log.lock().unwrap();
        let line = log
            .iter()
            .find(|l| l.contains("metrics on http://"))
            .unwrap();
        line.trim_start_matches("metrics on http://")
            .trim_end_matches("/metrics")
            .trim()
            .to_string()
    }

    /// True when some log line contains `needle`.
    pub fn logged(&self, needle: &str) -> bool {
        self.log.lock().unwrap().iter().any(|l| l.contains(needle))
    }

    /// Runs `farm ARGS --coordinator ENDPOINT` with the operator's token.
    pub fn farm(&self, args: &[&str]) -> Output {
        farm_with_tokens(TOKEN, WORKER_TOKEN)
            .args(args)
            .args(["--coordinator", &self.endpoint])
            .output()
            .unwrap()
    }

    /// A `farm worker` on this coordinator.
    pub fn worker(&self, name: &str) -> std::process::Child {
        farm_with_tokens(TOKEN, WORKER_TOKEN)
            .args(["worker", "--coordinator", &self.endpoint, "--name", name])
            .args(["--give-up-s", "60"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    }

    /// SIGKILL and reap.
    pub fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The operator token of [`Coord`].
pub const TOKEN: &str = "cluster-test-token";
/// The worker token of [`Coord`].
pub const WORKER_TOKEN: &str = "cluster-test-token-worker";

/// Waits up to `secs` for `out/manifest.json`, panicking with `what()` when it does not come.
pub fn wait_for_manifest(out: &Path, secs: u64, what: impl Fn() -> String) {
    let t0 = std::time::Instant::now();
    while !out.join("manifest.json").exists() {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(secs),
            "no manifest after {secs} s: {}",
            what()
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}
