//! The coordinator over real gRPC on loopback (port 0): auth, protocol version, garbage
//! requests, health, metrics; and its durable state across a restart.

use std::sync::Arc;

use farm_coordinator::client::{connect, ClientConfig};
use farm_coordinator::clock::{Clock, FakeClock};
use farm_coordinator::core::Coordinator;
use farm_coordinator::server::{start, ServerConfig};
use farm_coordinator::spec::JobSpec;
use farm_schemas::pb::{rpc, PROTOCOL_VERSION};
use farm_worker::task_doc::{run_label, TaskDoc};

fn config(state: &std::path::Path, token: Option<&str>) -> ServerConfig {
    ServerConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        state_dir: state.to_path_buf(),
        token: token.map(String::from),
        tls: None,
        metrics: Some("127.0.0.1:0".parse().unwrap()),
        insecure: false,
    }
}

fn client_cfg(addr: std::net::SocketAddr, token: Option<&str>) -> ClientConfig {
    ClientConfig {
        endpoint: format!("http://{addr}"),
        token: token.map(String::from),
        ca: None,
    }
}

fn job_toml(out: &std::path::Path) -> String {
    format!(
        "out = {:?}\npreset = \"smoke\"\n[tasks]\nscenes_per_task = 2\n",
        out.display().to_string()
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_are_authenticated_validated_and_never_crash_the_server() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(config(&dir.path().join("state"), Some("s3cret")))
        .await
        .unwrap();
    let addr = server.addr;

    // No token, wrong token.
    for token in [None, Some("nope")] {
        let mut c = connect(&client_cfg(addr, token)).await.unwrap();
        let e = c
            .register(rpc::RegisterRequest {
                protocol_version: PROTOCOL_VERSION,
                name: "w".into(),
                threads: 1,
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::Unauthenticated, "{e:?}");
    }
    let mut c = connect(&client_cfg(addr, Some("s3cret"))).await.unwrap();

    // Another protocol version is refused with a message that says so.
    let e = c
        .register(rpc::RegisterRequest {
            protocol_version: PROTOCOL_VERSION + 1,
            name: "old".into(),
            threads: 1,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::FailedPrecondition);
    assert!(e.message().contains("protocol"), "{}", e.message());

    // Garbage: unknown worker, unknown job, a bad spec.
    let e = c
        .lease(rpc::LeaseRequest {
            worker_id: 999,
            wait_ms: 0,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument);
    assert!(e.message().contains("worker"), "{}", e.message());
    let e = c
        .status(rpc::StatusRequest { job_id: 42 })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument);
    for (toml, field) in [
        ("out = 3".to_string(), "out"),
        ("\u{0}\u{1}garbage[[[".to_string(), "<toml>"),
        (
            format!("{}bogus = 1\n", job_toml(&dir.path().join("o"))),
            "bogus",
        ),
    ] {
        let e = c
            .submit(rpc::SubmitRequest {
                spec_toml: toml,
                resume: false,
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert!(e.message().contains(field), "{}", e.message());
    }

    // A real job; a garbage result for a real lease is refused, not committed.
    let out = dir.path().join("out");
    let job = c
        .submit(rpc::SubmitRequest {
            spec_toml: job_toml(&out),
            resume: false,
        })
        .await
        .unwrap()
        .into_inner()
        .job_id;
    let w = c
        .register(rpc::RegisterRequest {
            protocol_version: PROTOCOL_VERSION,
            name: "w".into(),
            threads: 1,
        })
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let mut lease = None;
    for garbage in [
        b"\xff\xfe not json".to_vec(),
        b"{\"outcomes\": []}".to_vec(),
    ] {
        let l = c
            .lease(rpc::LeaseRequest {
                worker_id: w,
                wait_ms: 1000,
            })
            .await
            .unwrap()
            .into_inner()
            .lease
            .expect("a task");
        let r = c
            .complete(rpc::CompleteRequest {
                worker_id: w,
                task_id: l.task_id,
                attempt: l.attempt,
                result: garbage,
            })
            .await
            .unwrap()
            .into_inner();
        assert!(!r.accepted);
        assert!(r.reason.contains("result"), "{}", r.reason);
        lease = Some(l);
    }
    let lease = lease.unwrap();
    // A stale attempt's completion is refused.
    let r = c
        .complete(rpc::CompleteRequest {
            worker_id: w,
            task_id: lease.task_id,
            attempt: lease.attempt,
            result: vec![],
        })
        .await
        .unwrap()
        .into_inner();
    assert!(!r.accepted);
    let st = c
        .status(rpc::StatusRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(st.state, "labelling");
    assert_eq!(st.phases[0].done, 0);

    // Oversized messages are refused.
    let e = c
        .fail(rpc::FailRequest {
            worker_id: w,
            task_id: 1,
            attempt: 1,
            error: "x".repeat(17 << 20),
            handed_back: false,
            environmental: false,
        })
        .await
        .unwrap_err();
    assert_ne!(e.code(), tonic::Code::Ok);
    assert!(
        c.status(rpc::StatusRequest { job_id: job }).await.is_ok(),
        "the server survives"
    );

    // Health and metrics.
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let h = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "farm.coordinator.v1.Coordinator".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        h.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    let m = server.metrics_addr.unwrap();
    let text = tokio::task::spawn_blocking(move || {
        use std::io::{Read, Write};
        let mut s = std::net::TcpStream::connect(m).unwrap();
        s.write_all(b"GET /metrics HTTP/1.1\r\nhost: x\r\n\r\n")
            .unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        out
    })
    .await
    .unwrap();
    assert!(text.contains("farm_leases_total 2"), "{text}");
    assert!(text.contains("farm_completions_refused_total 3"), "{text}");
    assert!(
        text.contains("farm_registrations_refused_total 1"),
        "{text}"
    );
    server.stop().await.unwrap();
}

#[tokio::test]
async fn a_public_address_needs_a_token_unless_insecure() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path(), None);
    cfg.listen = "0.0.0.0:0".parse().unwrap();
    cfg.metrics = None;
    let e = start(cfg.clone()).await.unwrap_err().to_string();
    assert!(
        e.contains("without a token") && e.contains("--insecure"),
        "{e}"
    );
    cfg.insecure = true;
    start(cfg).await.unwrap().stop().await.unwrap();
}

/// Runs a leased label task for real and completes it.
fn complete_label(c: &mut Coordinator, worker: farm_coordinator::tasks::WorkerId) -> (u64, u64) {
    let l = c.lease(worker).unwrap().expect("a label task");
    let TaskDoc::Label {
        generation,
        first,
        count,
    } = serde_json::from_slice(&l.payload).unwrap()
    else {
        panic!("expected a label task");
    };
    let r = run_label(&generation, first, count, 1).unwrap();
    let res = c
        .complete(
            worker,
            l.grant.task,
            l.grant.lease,
            &serde_json::to_vec(&r).unwrap(),
        )
        .unwrap();
    assert_eq!(res, Ok(()));
    (l.grant.task.0, l.grant.lease.0)
}

#[test]
fn a_restarted_coordinator_keeps_committed_tasks_and_refuses_old_leases() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let clock = FakeClock::default();
    let spec = JobSpec::parse("job", &job_toml(&dir.path().join("out"))).unwrap();
    let (job, old_task, old_lease) = {
        let mut c = Coordinator::open(&state, Arc::new(clock.clone())).unwrap();
        let (job, _) = c.submit(spec.clone(), false).unwrap();
        let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
        complete_label(&mut c, w);
        complete_label(&mut c, w);
        let pending = c.lease(w).unwrap().unwrap(); // leased, never completed: the crash
        let st = c.status(job).unwrap();
        assert_eq!((st.phases[0].done, st.phases[0].running), (2, 1));
        (job, pending.grant.task, pending.grant.lease)
    };
    let mut c = Coordinator::open(&state, Arc::new(clock.clone())).unwrap();
    assert_eq!(c.generation(), 2);
    let st = c.status(job).unwrap();
    assert_eq!(st.phases[0].done, 2, "committed tasks survive the restart");
    assert_eq!(st.phases[0].running, 0, "leases do not survive it");
    let w = c.register(PROTOCOL_VERSION, "w2", 1).unwrap();
    let r = c.complete(w, old_task, old_lease, b"{}").unwrap();
    assert!(
        r.is_err(),
        "a lease from before the restart must be refused"
    );
    // Resubmitting the same output without resume is refused; with resume it continues.
    let e = c.submit(spec.clone(), false).unwrap_err().to_string();
    assert!(e.contains("unfinished"), "{e}");
    assert_eq!(c.submit(spec, true).unwrap(), (job, true));
    // Cancel stops leasing.
    assert!(c.cancel(job).unwrap());
    assert!(c.lease(w).unwrap().is_none());
    assert_eq!(clock.now_ms(), 0);
}

#[test]
fn a_shard_digest_measured_outside_the_lock_is_checked_against_the_report_and_the_lease() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let spec = JobSpec::parse("job", &job_toml(&dir.path().join("out"))).unwrap();
    let mut c = Coordinator::open(&dir.path().join("state"), Arc::new(clock.clone())).unwrap();
    c.submit(spec, false).unwrap();
    let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
    // Phase 1 for real; then the first shard lease.
    let shard = loop {
        let l = c.lease(w).unwrap().expect("a task");
        match serde_json::from_slice::<TaskDoc>(&l.payload).unwrap() {
            TaskDoc::Label {
                generation,
                first,
                count,
            } => {
                assert!(
                    c.shard_temp(l.grant.task, l.grant.lease).is_none(),
                    "label tasks have no file"
                );
                let r = run_label(&generation, first, count, 1).unwrap();
                let res = c.complete(
                    w,
                    l.grant.task,
                    l.grant.lease,
                    &serde_json::to_vec(&r).unwrap(),
                );
                assert_eq!(res.unwrap(), Ok(()));
            }
            TaskDoc::Shard { .. } => break l,
        }
    };
    let (task, lease) = (shard.grant.task, shard.grant.lease);
    let (store, rel) = c
        .shard_temp(task, lease)
        .expect("a live shard lease has a file");
    store.write(&rel, b"not a shard".to_vec()).unwrap();
    let digest = farm_coordinator::job::ShardDigest::of(&store, &rel)
        .unwrap()
        .unwrap();
    assert_eq!(digest.bytes, 11);
    // The worker's report disagrees with what is stored: refused, nothing published.
    let report = serde_json::json!({"bytes": 11, "sha256": "00", "scenarios": 1, "positives": 0});
    let r = c
        .complete_with(w, task, lease, report.to_string().as_bytes(), Some(digest))
        .unwrap();
    assert!(r.as_ref().is_err_and(|e| e.contains("sha256")), "{r:?}");
    for split in ["train", "val", "test"] {
        let names = store.list(split).unwrap();
        assert!(
            names.iter().all(|n| n.starts_with('.')),
            "nothing published: {names:?}"
        );
    }
    // The attempt is over: its lease no longer names a file to measure.
    assert!(c.shard_temp(task, lease).is_none());
}

/// Test certificates (100-year validity; `tests/tls/`): a CA and a server certificate for
/// 127.0.0.1 / localhost it signed. The CA key was discarded after signing.
fn tls_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tls")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_works_with_the_ca_and_plain_text_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path(), Some("t"));
    cfg.metrics = None;
    cfg.tls = Some(farm_coordinator::server::TlsFiles {
        cert: tls_dir().join("server.pem"),
        key: tls_dir().join("server.key"),
    });
    let server = start(cfg).await.unwrap();
    let port = server.addr.port();
    let register = rpc::RegisterRequest {
        protocol_version: PROTOCOL_VERSION,
        name: "w".into(),
        threads: 1,
    };
    let mut c = connect(&ClientConfig {
        endpoint: format!("https://127.0.0.1:{port}"),
        token: Some("t".into()),
        ca: Some(tls_dir().join("ca.pem")),
    })
    .await
    .unwrap();
    c.register(register.clone()).await.unwrap();
    // A plain-text client gets no service.
    let plain = connect(&client_cfg(server.addr, Some("t"))).await;
    if let Ok(mut p) = plain {
        assert!(
            p.register(register.clone()).await.is_err(),
            "plain text accepted by a TLS server"
        );
    }
    // A client that does not trust the CA is refused too.
    let untrusted = connect(&ClientConfig {
        endpoint: format!("https://127.0.0.1:{port}"),
        token: Some("t".into()),
        ca: Some(tls_dir().join("server.pem")),
    })
    .await;
    if let Ok(mut u) = untrusted {
        assert!(
            u.register(register).await.is_err(),
            "an untrusted certificate was accepted"
        );
    }
    server.stop().await.unwrap();
}
