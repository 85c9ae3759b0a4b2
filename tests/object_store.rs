//! Object-storage output end to end, against a real S3-compatible server on loopback (moto's
//! `moto_server`, PyPI `moto[server]`, installed by scripts/setup.sh): `farm local` writes a
//! dataset to `s3://…` through two worker processes; the server then holds exactly the shards
//! and the manifest (no temporary or probe object), byte-identical to the same job written to a
//! local directory; the reader streams it back from the URL (`farm inspect` and the trainer's
//! `Loader`); a missing bucket fails the job before any work, naming `out`; a prefix without a
//! manifest reads as an unfinished dataset. The bucket is inspected with boto3, not our client.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use farm_dataset::{Location, Manifest};
use farm_trainer::{Loader, LoaderConfig};

mod common;
use common::text;

const KEY: &str = "testing";

struct Moto {
    child: Child,
    endpoint: String,
}

impl Drop for Moto {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn venv(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(".cache/pyvenv/bin")
        .join(name);
    assert!(
        p.exists(),
        "run `bash scripts/setup.sh` first: it installs {}",
        p.display()
    );
    p
}

fn start_moto(log: &Path) -> Moto {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let log = std::fs::File::create(log).unwrap();
    let child = Command::new(venv("moto_server"))
        .args(["-H", "127.0.0.1", "-p", &port.to_string()])
        .stdin(Stdio::null())
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .unwrap();
    let moto = Moto {
        child,
        endpoint: format!("http://127.0.0.1:{port}"),
    };
    let t0 = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "moto_server did not listen"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    moto
}

/// The standard variables, as an operator would export them.
fn s3_env<'a>(c: &'a mut Command, endpoint: &str) -> &'a mut Command {
    c.env("AWS_ENDPOINT_URL", endpoint)
        .env("AWS_ALLOW_HTTP", "true")
        .env("AWS_ACCESS_KEY_ID", KEY)
        .env("AWS_SECRET_ACCESS_KEY", KEY)
        .env("AWS_REGION", "us-east-1")
}

/// Runs boto3 against the server; returns stdout.
fn boto(endpoint: &str, body: &str) -> String {
    let code = format!(
        "import boto3, json\ns3 = boto3.client('s3', endpoint_url='{endpoint}', \
         aws_access_key_id='{KEY}', aws_secret_access_key='{KEY}', region_name='us-east-1')\n{body}"
    );
    let o = Command::new(venv("python"))
        .args(["-c", &code])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

fn farm_s3(args: &[&str], endpoint: &str) -> Output {
    let mut c = common::farm_cmd();
    c.args(args);
    s3_env(&mut c, endpoint).output().unwrap()
}

#[test]
fn a_job_writes_its_dataset_to_s3_and_the_reader_streams_it_back() {
    let dir = tempfile::tempdir().unwrap();
    let moto = start_moto(&dir.path().join("moto.log"));
    let ep = moto.endpoint.clone();
    boto(&ep, "s3.create_bucket(Bucket='farm')");

    let url = "s3://farm/datasets/smoke";
    let state = dir.path().join("state");
    let o = farm_s3(
        &[
            "local",
            "--preset",
            "smoke",
            "--out",
            url,
            "--workers",
            "2",
            "--state",
            state.to_str().unwrap(),
        ],
        &ep,
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains(url),
        "the summary names the dataset: {}",
        text(&o)
    );

    // The same job on a local directory: object storage changes where bytes go, not what.
    let local = dir.path().join("local");
    let o = farm_s3(
        &[
            "local",
            "--preset",
            "smoke",
            "--out",
            local.to_str().unwrap(),
            "--workers",
            "1",
        ],
        &ep,
    );
    assert!(o.status.success(), "{}", text(&o));
    let m_local = Manifest::read(&local).unwrap();

    // What the server holds, listed by boto3: the manifest and exactly the manifest's shards.
    let listing = boto(
        &ep,
        "r = s3.list_objects_v2(Bucket='farm', Prefix='datasets/smoke/')\n\
         print(json.dumps({o['Key']: o['Size'] for o in r.get('Contents', [])}))",
    );
    let keys: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&listing).unwrap();
    let mut want: Vec<String> = m_local
        .splits
        .values()
        .flat_map(|s| {
            s.shards
                .iter()
                .map(|x| format!("datasets/smoke/{}", x.path))
        })
        .collect();
    want.push("datasets/smoke/manifest.json".into());
    want.sort();
    let got: Vec<String> = keys.keys().cloned().collect();
    assert_eq!(got, want, "no temporary or probe object is left");
    assert!(want.len() > 2, "the smoke job has shards");

    let manifest_json = boto(
        &ep,
        "print(s3.get_object(Bucket='farm', Key='datasets/smoke/manifest.json')['Body'].read().decode())",
    );
    let m_s3: Manifest = serde_json::from_str(&manifest_json).unwrap();
    assert_eq!(m_s3.splits, m_local.splits, "same shards, sizes and sha256");
    for s in m_s3.splits.values() {
        for sh in &s.shards {
            let key = format!("datasets/smoke/{}", sh.path);
            assert_eq!(keys[&key].as_u64(), Some(sh.bytes), "{key}");
        }
    }

    // `farm inspect` verifies every shard straight from the bucket.
    let o = farm_s3(&["inspect", url], &ep);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("verified"), "{}", text(&o));

    // The dataset report is written from the bucket too: a local page with its plots.
    let report = dir.path().join("report");
    let o = farm_s3(
        &[
            "inspect",
            url,
            "--report",
            report.to_str().unwrap(),
            "--gallery",
            "2",
        ],
        &ep,
    );
    assert!(o.status.success(), "{}", text(&o));
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    for png in ["balance.png", "sample-00.png", "sample-01.png"] {
        assert!(html.contains(png), "{png} not in the page");
        assert!(std::fs::read(report.join(png))
            .unwrap()
            .starts_with(b"\x89PNG"));
    }
    assert!(html.contains(url), "the page names its source: {html}");

    // The trainer's loader streams the split from the URL: the same samples as from disk.
    for (k, v) in [
        ("AWS_ENDPOINT_URL", ep.as_str()),
        ("AWS_ALLOW_HTTP", "true"),
        ("AWS_ACCESS_KEY_ID", KEY),
        ("AWS_SECRET_ACCESS_KEY", KEY),
        ("AWS_REGION", "us-east-1"),
    ] {
        // Only this test runs in this binary, and before any client is built.
        std::env::set_var(k, v);
    }
    let cfg = LoaderConfig {
        split: "train".into(),
        seed: 3,
        buffer: 16,
        threads: 2,
        verify_sha256: true,
        ..LoaderConfig::default()
    };
    let remote = Loader::open_at(&Location::parse(url).unwrap(), cfg.clone()).unwrap();
    let disk = Loader::open(&local, cfg).unwrap();
    let a: Vec<_> = remote.epoch(1).unwrap().map(|s| s.unwrap()).collect();
    let b: Vec<_> = disk.epoch(1).unwrap().map(|s| s.unwrap()).collect();
    assert_eq!(a.len() as u64, m_s3.splits["train"].scenarios);
    assert!(!a.is_empty());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            (&x.label, &x.rgbdm, &x.effect),
            (&y.label, &y.rgbdm, &y.effect)
        );
    }

    // A prefix without a manifest is an unfinished dataset, never a partial one.
    let o = farm_s3(&["inspect", "s3://farm/datasets"], &ep);
    assert!(!o.status.success());
    assert!(text(&o).contains("unfinished"), "{}", text(&o));

    // A bucket that does not exist fails the job up front, naming the field.
    let o = farm_s3(
        &[
            "local",
            "--preset",
            "smoke",
            "--out",
            "s3://no-such-bucket/x",
            "--state",
            dir.path().join("state2").to_str().unwrap(),
        ],
        &ep,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("out") && text(&o).contains("s3://no-such-bucket/x"),
        "{}",
        text(&o)
    );
    // A malformed URL is refused by the CLI with what was expected, naming the spec key the
    // flag sets.
    let o = farm_s3(
        &["local", "--preset", "smoke", "--out", "s3://Bad_Bucket/x"],
        &ep,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("<command line>: out:") && text(&o).contains("lowercase"),
        "{}",
        text(&o)
    );
}

/// A loopback TCP proxy that holds each request for `delay` before forwarding it: the first
/// bytes a client sends after the server has answered start a new request (HTTP keep-alive).
/// Every store call through it takes at least `delay`.
fn slow_proxy(upstream: &str, delay: Duration) -> String {
    use std::io::{Read, Write};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let upstream = upstream.trim_start_matches("http://").to_string();
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    std::thread::spawn(move || {
        for client in listener.incoming().flatten() {
            let Ok(server) = TcpStream::connect(&upstream) else {
                continue;
            };
            let answered = Arc::new(AtomicBool::new(true));
            let (mut c_in, mut s_out) = (client.try_clone().unwrap(), server.try_clone().unwrap());
            let a = answered.clone();
            std::thread::spawn(move || {
                let mut buf = vec![0u8; 64 * 1024];
                while let Ok(n) = c_in.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    if a.swap(false, Ordering::SeqCst) {
                        std::thread::sleep(delay);
                    }
                    if s_out.write_all(&buf[..n]).is_err() {
                        break;
                    }
                }
                let _ = s_out.shutdown(std::net::Shutdown::Write);
            });
            let (mut s_in, mut c_out) = (server, client);
            std::thread::spawn(move || {
                let mut buf = vec![0u8; 64 * 1024];
                while let Ok(n) = s_in.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    answered.store(true, Ordering::SeqCst);
                    if c_out.write_all(&buf[..n]).is_err() {
                        break;
                    }
                }
                let _ = c_out.shutdown(std::net::Shutdown::Write);
            });
        }
    });
    format!("http://127.0.0.1:{port}")
}

/// `count` and the count at or under `le` of one RPC's `farm_rpc_seconds` histogram.
fn rpc_histogram(metrics: &str, rpc: &str, le: &str) -> (u64, u64) {
    let value = |l: &str| l.rsplit(' ').next().and_then(|v| v.parse::<u64>().ok());
    let tag = format!("rpc=\"{rpc}\"");
    let mut count = 0;
    let mut under = 0;
    for l in metrics.lines().filter(|l| l.contains(&tag)) {
        if l.starts_with("farm_rpc_seconds_count") {
            count = value(l).unwrap_or(0);
        } else if l.starts_with("farm_rpc_seconds_bucket") && l.contains(&format!("le=\"{le}\"")) {
            under = value(l).unwrap_or(0);
        }
    }
    (count, under)
}

#[test]
fn a_store_slowed_to_two_seconds_a_call_stalls_no_heartbeat_and_expires_no_lease() {
    use std::io::{BufRead, BufReader};
    let dir = tempfile::tempdir().unwrap();
    let moto = start_moto(&dir.path().join("moto.log"));
    boto(&moto.endpoint, "s3.create_bucket(Bucket='slow')");
    let ep = slow_proxy(&moto.endpoint, Duration::from_secs(2));
    let tokens = [
        ("FARM_OPERATOR_TOKEN", "slow-op"),
        ("FARM_WORKER_TOKEN", "slow-wk"),
    ];
    let mut coord = Command::new(env!("CARGO_BIN_EXE_farm"));
    coord
        .args([
            "coordinator",
            "--listen",
            "127.0.0.1:0",
            "--metrics",
            "127.0.0.1:0",
        ])
        .args(["--allow-out", "s3://slow", "--state"])
        .arg(dir.path().join("state"))
        .envs(tokens)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut coord = s3_env(&mut coord, &ep).spawn().unwrap();
    let mut lines = BufReader::new(coord.stderr.take().unwrap())
        .lines()
        .map_while(Result::ok);
    let mut addr = |prefix: &str| {
        lines
            .by_ref()
            .find_map(|l| l.split(prefix).nth(1).map(|a| a.trim().to_string()))
            .unwrap()
    };
    let endpoint = format!("http://{}", addr("listening on "));
    let metrics = addr("metrics on http://").replace("/metrics", "");
    std::thread::spawn(move || lines.for_each(drop));
    let mut children = vec![coord];
    for k in 0..2 {
        let mut w = Command::new(env!("CARGO_BIN_EXE_farm"));
        w.args([
            "worker",
            "--coordinator",
            &endpoint,
            "--name",
            &format!("w{k}"),
        ])
        .envs(tokens)
        .env("TMPDIR", dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
        children.push(s3_env(&mut w, &ep).spawn().unwrap());
    }
    // Leases of 3 s: publishing one shard through this store (a GET, a copy, a delete) takes
    // over 6 s, so a lock held across it would expire every other worker's lease.
    let job = dir.path().join("job.toml");
    std::fs::write(
        &job,
        "out = \"s3://slow/smoke\"\npreset = \"smoke\"\n[shards]\nscenarios_per_shard = 16\n[tasks]\nscenes_per_task = 2\nlease_s = 3.0\n",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_farm"))
        .args(["submit", job.to_str().unwrap(), "--coordinator", &endpoint])
        .envs(tokens)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let o = Command::new(env!("CARGO_BIN_EXE_farm"))
        .args(["status", "1", "--watch", "--coordinator", &endpoint])
        .envs(tokens)
        .output()
        .unwrap();
    let scrape = common::scrape(&metrics);
    for c in &mut children {
        let _ = c.kill();
        let _ = c.wait();
    }
    assert!(o.status.success(), "{}\n{scrape}", text(&o));
    let expired = scrape
        .lines()
        .find_map(|l| l.strip_prefix("farm_leases_expired_total "))
        .unwrap_or("missing");
    assert_eq!(expired, "0", "{scrape}");
    // The store really was slow: completions (each publishing a shard) took over 2.5 s.
    let (complete, fast) = rpc_histogram(&scrape, "complete", "2.5");
    assert!(complete > fast, "no slow publication seen: {scrape}");
    // Heartbeats were not: p99 under 100 ms.
    let (beats, quick) = rpc_histogram(&scrape, "heartbeat", "0.1");
    assert!(beats >= 5, "too few heartbeats to judge: {scrape}");
    assert!(
        quick * 100 >= beats * 99,
        "heartbeat p99 over 100 ms: {quick} of {beats} under it\n{scrape}"
    );
    drop(moto);
}
