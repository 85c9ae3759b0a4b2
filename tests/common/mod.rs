//! Helpers shared by the process-level tests: running the `farm` binary, the single-process
//! reference dataset, shard checksums, and the "nothing invalid under a final name" check.
//! Every test binary's helpers live here; a test file defines only what is its own.
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(dead_code)] // each test binary uses a subset

use std::path::Path;
use std::process::{Command, Output};

use farm_dataset::Manifest;

/// The `farm` binary cargo built for these tests, with no fail points inherited.
pub fn farm_cmd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_farm"));
    c.env_remove("FARM_FAILPOINTS");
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

/// The text of a `/metrics` endpoint (`host:port`, or `http://host:port[/metrics]`).
pub fn scrape(addr: &str) -> String {
    use std::io::{Read, Write};
    let addr = addr
        .trim_start_matches("http://")
        .trim_end_matches("/metrics");
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.write_all(b"GET /metrics HTTP/1.1\r\nhost: x\r\n\r\n")
        .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    out
}
