//! The multi-host test: deploy/compose.yaml's cluster — the coordinator on its state volume,
//! three workers and the s3s-fs object store, each its own container with its own address on
//! the private network — run with the commands docs/operators.md gives, through a job during
//! which one worker is killed, one paused past its lease, one cut off the network and rejoined,
//! and the coordinator restarted on its volume. The dataset the store holds is byte-identical
//! to `farm generate` of the same spec, with exactly the manifest's shards and nothing else;
//! the same job with no faults is timed beside it.
//!
//! The images are built by deploy/image.sh from this build's `farm` (`--binary`) and from
//! s3s-fs (`scripts/setup.sh --cluster`). Needs root and a Docker daemon, so it is `#[ignore]`d
//! in the default run: `cargo test --test cluster -- --ignored --nocapture` (`.ci/run` runs it
//! where Docker answers).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;
use std::time::{Duration, Instant};

use farm_dataset::Manifest;

mod common;
#[path = "cluster/harness.rs"]
mod harness;
use harness::{
    check_identical, docker, free_port, remove_stale_projects, root, run, wait_for, Cluster,
};

#[test]
#[ignore = "needs root and docker: cargo test --test cluster -- --ignored --nocapture"]
fn a_job_survives_node_loss_a_pause_a_partition_and_a_coordinator_restart() {
    let dir = tempfile::tempdir().unwrap();
    let tmp = dir.path();
    remove_stale_projects();
    let project = format!("farmtest{}", std::process::id());
    let (image, store_image) = (format!("farm:{project}"), format!("farm-store:{project}"));

    // The jobs folder: the operators' demo job as it is, and the same job to another prefix.
    let job = std::fs::read_to_string(root().join("deploy/jobs/demo.toml")).unwrap();
    let jobs = tmp.join("jobs");
    std::fs::create_dir_all(&jobs).unwrap();
    std::fs::write(jobs.join("demo.toml"), &job).unwrap();
    std::fs::write(
        jobs.join("demo-nofault.toml"),
        job.replace("s3://farm-datasets/demo", "s3://farm-datasets/demo-nofault"),
    )
    .unwrap();
    // The store's folder, on the host so the test reads what the store wrote; the store runs
    // as the image's user.
    let s3 = tmp.join("s3");
    std::fs::create_dir_all(s3.join("farm-datasets")).unwrap();
    run(Command::new("chown").args(["-R", "10001:10001"]).arg(&s3));
    let metrics_port = free_port();
    let env = vec![
        ("FARM_IMAGE", image.clone()),
        ("FARM_STORE_IMAGE", store_image.clone()),
        ("FARM_OPERATOR_TOKEN", "cluster-test-operator-token".into()),
        ("FARM_WORKER_TOKEN", "cluster-test-worker-token".into()),
        ("FARM_S3_KEY", "cluster-test-store-key".into()),
        ("FARM_S3_DATA", s3.display().to_string()),
        ("FARM_JOBS", jobs.display().to_string()),
        ("FARM_GRPC_PORT", free_port().to_string()),
        ("FARM_CONSOLE_PORT", free_port().to_string()),
        ("FARM_METRICS_PORT", metrics_port.to_string()),
        ("FARM_S3_PORT", free_port().to_string()),
    ];
    // From here on, whatever fails, the guard removes the images and anything started.
    let mut c = Cluster {
        project,
        env,
        images: vec![image.clone(), store_image.clone()],
        metrics: format!("127.0.0.1:{metrics_port}"),
        started: Instant::now(),
        schedule: Vec::new(),
    };

    // The images, as docs/operators.md builds them, from this build's binary.
    let t0 = Instant::now();
    run(Command::new("bash")
        .arg(root().join("scripts/setup.sh"))
        .arg("--cluster"));
    run(Command::new("bash")
        .arg(root().join("deploy/image.sh"))
        .args(["--binary", env!("CARGO_BIN_EXE_farm"), "--tag", &image]));
    run(Command::new("bash")
        .arg(root().join("deploy/image.sh"))
        .args(["--store", "--tag", &store_image]));
    eprintln!(
        "cluster: images built in {:.0} s",
        t0.elapsed().as_secs_f64()
    );
    // The image runs as its non-root user, finds MuJoCo through the binary's rpath, labels,
    // and renders with OSMesa.
    let whoami = docker(&["run", "--rm", "--entrypoint", "id", &image, "-u"]);
    assert_eq!(String::from_utf8_lossy(&whoami.stdout).trim(), "10001");
    let version = docker(&["run", "--rm", &image, "--version"]);
    assert!(String::from_utf8_lossy(&version.stdout).starts_with("farm "));
    let label = docker(&[
        "run", "--rm", &image, "label", "--preset", "smoke", "--out", "/tmp/l",
    ]);
    assert!(
        common::text(&label).contains("scenarios in"),
        "{}",
        common::text(&label)
    );
    let render = docker(&[
        "run",
        "--rm",
        &image,
        "render",
        "--preset",
        "smoke",
        "--towers",
        "1",
        "--clutter",
        "0",
        "--jenga",
        "0",
        "--out",
        "/tmp/r",
    ]);
    assert!(
        common::text(&render).contains("RGB frames"),
        "{}",
        common::text(&render)
    );

    // The reference: `farm generate` of the job's spec on this host (its `out` moved to a
    // folder), before the cluster runs, so its CPU does not slow the job being timed.
    let reference = tmp.join("reference");
    run(common::farm_cmd()
        .arg("generate")
        .arg("--job")
        .arg(root().join("deploy/jobs/demo.toml"))
        .arg("--out")
        .arg(&reference));

    run(c.compose().args(["up", "-d", "--scale", "worker=3"]));
    // Every service on its own address of the private network.
    let net = format!("{}_farm", c.project);
    let (coord, w1, w2, w3) = (
        c.container("farm-coordinator", 1),
        c.container("worker", 1),
        c.container("worker", 2),
        c.container("worker", 3),
    );
    let mut addrs = Vec::new();
    for name in [&coord, &c.container("s3", 1), &w1, &w2, &w3] {
        let o = docker(&[
            "inspect",
            "--format",
            &format!("{{{{(index .NetworkSettings.Networks \"{net}\").IPAddress}}}}"),
            name,
        ]);
        let ip = String::from_utf8_lossy(&o.stdout).trim().to_string();
        assert!(ip.parse::<std::net::Ipv4Addr>().is_ok(), "{name}: {ip:?}");
        eprintln!("cluster: {name} at {ip}");
        addrs.push(ip);
    }
    let mut unique = addrs.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), addrs.len(), "{addrs:?}");
    wait_for("the coordinator's metrics", 60, || {
        common::try_scrape(&c.metrics).is_some()
    });

    // The job with faults. They overlap, so the job cannot outrun them on a fast machine:
    // with one worker dead, one paused and one cut off, nothing runs for 9 s, and the
    // coordinator restarts as soon as the other two are back, with most of the job to do.
    let done = s3.join("farm-datasets/demo/manifest.json");
    c.started = Instant::now();
    let out = c.farm(&["submit", "/jobs/demo.toml"], 60);
    assert!(out.contains("submitted"), "{out}");
    c.log(format!("submitted /jobs/demo.toml: {}", out.trim()));
    let lease = Duration::from_secs(3);
    assert!(job.contains("lease_s = 3.0"), "{job}");

    wait_for("a completion", 300, || c.completions() >= 1);
    docker(&["kill", &w1]);
    let n = c.completions();
    c.log(format!("docker kill {w1} (after {n} completions)"));
    let expired = c.expired();
    docker(&["pause", &w2]);
    c.log(format!("docker pause {w2}"));
    docker(&["network", "disconnect", &net, &w3]);
    c.log(format!("docker network disconnect {net} {w3}"));
    std::thread::sleep(lease * 3);
    let stalled = c.completions();
    docker(&["unpause", &w2]);
    c.log(format!(
        "docker unpause {w2} after {} s",
        (lease * 3).as_secs()
    ));
    docker(&["network", "connect", &net, &w3]);
    let e = c.expired().saturating_sub(expired);
    c.log(format!(
        "docker network connect {net} {w3} ({e} leases expired meanwhile, {} completions)",
        stalled.saturating_sub(n)
    ));
    assert!(
        !done.exists(),
        "the job finished before the coordinator restart: make it longer"
    );
    let n = c.completions();
    docker(&["restart", &coord]);
    c.log(format!("docker restart {coord} (after {n} completions)"));
    // An operator drains a worker: SIGTERM, its lease handed back, a clean exit.
    wait_for("2 completions after the restart", 300, || {
        c.completions() >= 2
    });
    assert!(
        !done.exists(),
        "the job finished before the drain: make it longer"
    );
    docker(&["stop", &w2]);
    let code = docker(&["inspect", "--format", "{{.State.ExitCode}}", &w2]);
    assert_eq!(
        String::from_utf8_lossy(&code.stdout).trim(),
        "0",
        "a drained worker exits 0"
    );
    let back = c.counter("farm_leases_handed_back_total");
    c.log(format!(
        "docker stop {w2}: drained, exit 0 ({back} leases handed back)"
    ));

    wait_for("the manifest", 900, || done.exists());
    let faulted = c.started.elapsed();
    c.log("manifest published".into());
    // The restart was real: a second coordinator process served the end of the job from the
    // state on its volume.
    let logs = common::text(&docker(&["logs", &coord]));
    assert_eq!(
        logs.matches("coordinator listening on").count(),
        2,
        "{logs}"
    );
    assert!(logs.contains("resumed job"), "{logs}");
    let status = c.farm(&["status"], 30);
    assert!(status.contains("finished"), "{status}");
    check_identical(&s3.join("farm-datasets/demo"), &reference);
    // Read back over the S3 protocol by the reader, every shard's digest verified.
    let inspect = c.farm(&["inspect", "s3://farm-datasets/demo"], 30);
    assert!(inspect.contains("verified"), "{inspect}");

    // The same job with no faults, on the whole cluster again (the killed and the drained
    // worker started again).
    run(c.compose().args(["up", "-d", "--scale", "worker=3"]));
    let running = docker(&[
        "ps",
        "--filter",
        &format!("label=com.docker.compose.project={}", c.project),
        "--filter",
        "label=com.docker.compose.service=worker",
        "--format",
        "{{.Names}}",
    ]);
    assert_eq!(
        String::from_utf8_lossy(&running.stdout).lines().count(),
        3,
        "three workers again"
    );
    let clean = s3.join("farm-datasets/demo-nofault/manifest.json");
    let t0 = Instant::now();
    c.farm(&["submit", "/jobs/demo-nofault.toml"], 60);
    wait_for("the no-fault manifest", 900, || clean.exists());
    let plain = t0.elapsed();
    check_identical(&s3.join("farm-datasets/demo-nofault"), &reference);

    eprintln!("cluster: fault schedule (the job with faults):");
    for l in &c.schedule {
        eprintln!("cluster:{l}");
    }
    eprintln!(
        "cluster: both byte-identical to `farm generate --job deploy/jobs/demo.toml`: \
         {} files each, no temporary, no duplicate or missing shard",
        common::shas(&Manifest::read(&reference).unwrap()).len() + 1
    );
    eprintln!(
        "cluster: the job took {:.1} s with the faults, {:.1} s without ({:.2}x)",
        faulted.as_secs_f64(),
        plain.as_secs_f64(),
        faulted.as_secs_f64() / plain.as_secs_f64()
    );
}
