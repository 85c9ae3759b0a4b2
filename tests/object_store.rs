//! Object-storage output end to end, against a real S3-compatible server on loopback (moto's
//! `moto_server`, PyPI `moto[server]`, installed by scripts/setup.sh): `farm local` writes a
//! dataset to `s3://…` through two worker processes; the server then holds exactly the shards
//! and the manifest (no temporary or probe object), byte-identical to the same job written to a
//! local directory; the reader streams it back from the URL (`farm inspect` and the trainer's
//! `Loader`); a missing bucket fails the job before any work, naming `out`; a prefix without a
//! manifest reads as an unfinished dataset. The bucket is inspected with boto3, not our client.

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use farm_dataset::{Location, Manifest};
use farm_trainer::{Loader, LoaderConfig};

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

fn farm(args: &[&str], endpoint: &str) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_farm"));
    c.args(args);
    s3_env(&mut c, endpoint).output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn a_job_writes_its_dataset_to_s3_and_the_reader_streams_it_back() {
    let dir = tempfile::tempdir().unwrap();
    let moto = start_moto(&dir.path().join("moto.log"));
    let ep = moto.endpoint.clone();
    boto(&ep, "s3.create_bucket(Bucket='farm')");

    let url = "s3://farm/datasets/smoke";
    let state = dir.path().join("state");
    let o = farm(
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
    let o = farm(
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
    let o = farm(&["inspect", url], &ep);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("verified"), "{}", text(&o));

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
        assert_eq!((&x.label, &x.views), (&y.label, &y.views));
    }

    // A prefix without a manifest is an unfinished dataset, never a partial one.
    let o = farm(&["inspect", "s3://farm/datasets"], &ep);
    assert!(!o.status.success());
    assert!(text(&o).contains("unfinished"), "{}", text(&o));

    // A bucket that does not exist fails the job up front, naming the field.
    let o = farm(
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
    // A malformed URL is refused by the CLI with what was expected.
    let o = farm(
        &["local", "--preset", "smoke", "--out", "s3://Bad_Bucket/x"],
        &ep,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("--out") && text(&o).contains("lowercase"),
        "{}",
        text(&o)
    );
}
