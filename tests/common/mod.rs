//! Helpers shared by the process-level tests: the single-process reference dataset, shard
//! checksums, and the "nothing invalid under a final name" check.
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(dead_code)] // each test binary uses a subset

use std::path::Path;
use std::process::Command;

use farm_dataset::Manifest;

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
