//! The coordinator over real gRPC on loopback (port 0): auth, protocol version, garbage
//! requests, health, metrics; and its durable state across a restart.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;

use farm_coordinator::clock::{Clock, FakeClock};
use farm_coordinator::core::{Completion, Coordinator, Limits};
use farm_coordinator::roots::AllowedRoots;
use farm_coordinator::server::{start, ServerConfig, Tokens};
use farm_dataset::Location;
use farm_plan::task_doc::{LabelResult, TaskDoc, TaskResult};
use farm_plan::JobSpec;
use farm_plan::SceneOutcome;
use farm_rpc::client::{connect, ClientConfig};
use farm_rpc::view::JobStateName;
use farm_schemas::pb::{rpc, PROTOCOL_VERSION};

/// A loopback coordinator with metrics whose jobs may write under `state`'s parent; with
/// `token`, the operator token is `token` and the worker token `token-worker`.
fn config(state: &std::path::Path, token: Option<&str>) -> ServerConfig {
    let root = state.parent().unwrap().to_path_buf();
    let mut cfg = ServerConfig::local(state.to_path_buf(), vec![Location::Local(root)]);
    cfg.metrics = Some("127.0.0.1:0".parse().unwrap());
    if let Some(t) = token {
        cfg.tokens = Tokens::new(t.into(), format!("{t}-worker")).unwrap();
    }
    cfg
}

fn open(state: &std::path::Path, clock: &FakeClock) -> Coordinator {
    let roots =
        AllowedRoots::new(&[Location::Local(state.parent().unwrap().to_path_buf())]).unwrap();
    Coordinator::open(state, Arc::new(clock.clone()), Limits::default(), roots).unwrap()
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
    let mut op = connect(&client_cfg(addr, Some("s3cret"))).await.unwrap();
    let mut c = connect(&client_cfg(addr, Some("s3cret-worker")))
        .await
        .unwrap();
    // Each token does its own part only.
    let e = c
        .submit(rpc::SubmitRequest {
            spec_toml: job_toml(&dir.path().join("w")),
            resume: false,
            priority: 1,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::PermissionDenied, "{e:?}");
    for e in [
        c.cancel(rpc::CancelRequest { job_id: 1 })
            .await
            .unwrap_err(),
        op.register(rpc::RegisterRequest {
            protocol_version: PROTOCOL_VERSION,
            name: "w".into(),
            threads: 1,
        })
        .await
        .unwrap_err(),
        op.lease(rpc::LeaseRequest {
            worker_id: 1,
            wait_ms: 0,
        })
        .await
        .unwrap_err(),
    ] {
        assert_eq!(e.code(), tonic::Code::PermissionDenied, "{e:?}");
    }

    // A worker of the previous protocol (8: its settings and label messages have another shape) is
    // refused with a message that names both versions, before it can lease anything it would
    // misread.
    assert_eq!(PROTOCOL_VERSION, 9);
    let e = c
        .register(rpc::RegisterRequest {
            protocol_version: 8,
            name: "old".into(),
            threads: 1,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::FailedPrecondition);
    assert!(
        e.message().contains("protocol 8") && e.message().contains("speaks 9"),
        "{}",
        e.message()
    );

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
    let e = op
        .status(rpc::StatusRequest { job_id: 42 })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument);
    for (toml, field) in [
        ("out = 3".to_string(), "out"),
        ("\u{0}\u{1}garbage[[[".to_string(), "<toml>"),
        // Admission: a spec that would not fit in memory, a lease born expired, an output
        // outside the allowed roots — each refused naming its field, the server unharmed.
        (
            format!(
                "{}[generation]\ntower = {{ params = [1], scenes_per_param = 4000000000 }}\n",
                job_toml(&dir.path().join("huge"))
            ),
            "generation",
        ),
        (
            job_toml(&dir.path().join("l")).replace("scenes_per_task = 2", "lease_s = 1e30"),
            "tasks.lease_s",
        ),
        (job_toml(std::path::Path::new("/etc/farm-evil")), "out"),
        (job_toml(&dir.path().join("../escape")), "out"),
        (
            format!("{}bogus = 1\n", job_toml(&dir.path().join("o"))),
            "bogus",
        ),
    ] {
        let e = op
            .submit(rpc::SubmitRequest {
                spec_toml: toml,
                resume: false,
                priority: 1,
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert!(e.message().contains(field), "{}", e.message());
    }

    // A real job; a garbage result for a real lease is refused, not committed.
    assert!(!dir.path().join("huge").join("train").exists());
    let out = dir.path().join("out");
    let job = op
        .submit(rpc::SubmitRequest {
            spec_toml: job_toml(&out),
            resume: false,
            priority: 1,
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
    // No result, a label result without the task's scenes, a shard result for a label task.
    for garbage in [
        None,
        Some(rpc::complete_request::Result::Label(
            rpc::LabelResult::default(),
        )),
        Some(rpc::complete_request::Result::Shard(
            rpc::ShardResult::default(),
        )),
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
                job_id: l.job_id,
                task_id: l.task_id,
                lease_id: l.lease_id,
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
            job_id: lease.job_id,
            task_id: lease.task_id,
            lease_id: lease.lease_id,
            result: None,
        })
        .await
        .unwrap()
        .into_inner();
    assert!(!r.accepted);
    let st = op
        .status(rpc::StatusRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(st.state(), rpc::JobState::Labelling);
    assert_eq!(st.phases[0].done, 0);

    // Oversized messages are refused.
    let e = c
        .fail(rpc::FailRequest {
            worker_id: w,
            job_id: job,
            task_id: 1,
            lease_id: 1,
            error: "x".repeat(17 << 20),
            handed_back: false,
            environmental: false,
        })
        .await
        .unwrap_err();
    assert_ne!(e.code(), tonic::Code::Ok);
    assert!(
        op.status(rpc::StatusRequest { job_id: job }).await.is_ok(),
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
    assert!(text.contains("farm_leases_total 3"), "{text}");
    for line in [
        "farm_requests_refused_total{rpc=\"complete\",reason=\"bad_result\"} 3",
        "farm_requests_refused_total{rpc=\"complete\",reason=\"stale\"} 1",
        "farm_requests_refused_total{rpc=\"register\",reason=\"protocol_version\"} 1",
        "farm_requests_refused_total{rpc=\"submit\",reason=\"wrong_role\"} 1",
        "farm_requests_refused_total{rpc=\"auth\",reason=\"wrong_token\"} 1",
    ] {
        assert!(text.contains(line), "{line}: {text}");
    }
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
        e.contains("without tokens") && e.contains("--insecure"),
        "{e}"
    );
    // Empty or shared tokens are refused, and so is a public metrics address.
    assert!(Tokens::new(String::new(), "w".into()).is_err());
    assert!(Tokens::new("same".into(), "same".into()).is_err());
    let mut public_metrics = config(&dir.path().join("s2"), Some("t"));
    public_metrics.metrics = Some("0.0.0.0:0".parse().unwrap());
    let e = start(public_metrics).await.unwrap_err().to_string();
    assert!(e.contains("--metrics-public"), "{e}");
    cfg.insecure = true;
    start(cfg).await.unwrap().stop().await.unwrap();
}

/// A valid label result for a label task document: every scene of its range, rejected (the
/// coordinator's tests need no physics).
fn rejected(doc: &TaskDoc) -> LabelResult {
    let TaskDoc::Label {
        generation,
        first,
        count,
    } = doc.clone()
    else {
        panic!("expected a label task");
    };
    let outcomes = generation
        .scenes()
        .into_iter()
        .skip(first as usize)
        .take(count as usize)
        .map(|s| match s {
            farm_plan::SceneSource::Generated(id, key) => SceneOutcome::Rejected {
                id,
                key,
                reason: farm_schemas::RejectReason::Drifted { max_drift_m: 1.0 },
            },
            farm_plan::SceneSource::Explicit(_) => unreachable!("presets generate scenes"),
        })
        .collect();
    LabelResult { outcomes }
}

/// Completes a leased label task with a valid result.
fn complete_label(c: &mut Coordinator, worker: farm_coordinator::tasks::WorkerId) -> (u64, u64) {
    let l = c.lease(worker).unwrap().expect("a label task");
    let r = rejected(&l.doc);
    let res = c
        .complete(
            worker,
            l.job,
            l.grant.task,
            l.grant.lease,
            Ok(TaskResult::Label(r)),
        )
        .unwrap();
    assert!(matches!(res, Completion::Committed), "{res:?}");
    (l.grant.task.0, l.grant.lease.0)
}

#[test]
fn a_restarted_coordinator_keeps_committed_tasks_and_refuses_old_leases() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let clock = FakeClock::default();
    let spec = JobSpec::parse_resolved("job", &job_toml(&dir.path().join("out"))).unwrap();
    let (job, old_task, old_lease, old_doc) = {
        let mut c = open(&state, &clock);
        let (job, _) = c.submit(spec.clone(), false, 1).unwrap();
        let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
        complete_label(&mut c, w);
        complete_label(&mut c, w);
        let pending = c.lease(w).unwrap().unwrap(); // leased, never completed: the crash
        let st = c.status(job).unwrap();
        assert_eq!((st.phases[0].done, st.phases[0].running), (2, 1));
        (job, pending.grant.task, pending.grant.lease, pending.doc)
    };
    let mut c = open(&state, &clock);
    assert_eq!(c.generation(), 2);
    let st = c.status(job).unwrap();
    assert_eq!(st.phases[0].done, 2, "committed tasks survive the restart");
    assert_eq!(st.phases[0].running, 0, "leases do not survive it");
    let w = c.register(PROTOCOL_VERSION, "w2", 1).unwrap();
    // A result that would be accepted from a live lease: refused only because its lease
    // did not survive the restart.
    let valid = Ok(TaskResult::Label(rejected(&old_doc)));
    let r = c.complete(w, job, old_task, old_lease, valid).unwrap();
    assert!(
        matches!(&r, Completion::Refused(m) if !m.contains("result")),
        "a lease from before the restart must be refused by its fencing: {r:?}"
    );
    // The same result on a fresh lease of that task is committed.
    let fresh = c.lease(w).unwrap().expect("the task again");
    assert_eq!(fresh.grant.task, old_task);
    let r = c
        .complete(
            w,
            job,
            fresh.grant.task,
            fresh.grant.lease,
            Ok(TaskResult::Label(rejected(&fresh.doc))),
        )
        .unwrap();
    assert!(matches!(r, Completion::Committed), "{r:?}");
    // Resubmitting the same output without resume is refused; with resume it continues.
    let e = c.submit(spec.clone(), false, 1).unwrap_err().to_string();
    assert!(e.contains("unfinished"), "{e}");
    assert_eq!(c.submit(spec, true, 1).unwrap(), (job, true));
    // Cancel stops leasing.
    assert!(c.cancel(job).unwrap());
    assert!(c.lease(w).unwrap().is_none());
    assert_eq!(clock.now_ms(), 0);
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
    let token = Some("t-worker".to_string());
    let register = rpc::RegisterRequest {
        protocol_version: PROTOCOL_VERSION,
        name: "w".into(),
        threads: 1,
    };
    let mut c = connect(&ClientConfig {
        endpoint: format!("https://127.0.0.1:{port}"),
        token: token.clone(),
        ca: Some(tls_dir().join("ca.pem")),
    })
    .await
    .unwrap();
    c.register(register.clone()).await.unwrap();
    // A plain-text client gets no service.
    let plain = connect(&client_cfg(server.addr, Some("t-worker"))).await;
    if let Ok(mut p) = plain {
        assert!(
            p.register(register.clone()).await.is_err(),
            "plain text accepted by a TLS server"
        );
    }
    // A client that does not trust the CA is refused too.
    let untrusted = connect(&ClientConfig {
        endpoint: format!("https://127.0.0.1:{port}"),
        token: token.clone(),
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

fn register(w: &str) -> rpc::RegisterRequest {
    rpc::RegisterRequest {
        protocol_version: PROTOCOL_VERSION,
        name: w.into(),
        threads: 1,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lease_is_refused_to_other_workers_and_other_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(config(&dir.path().join("state"), Some("op")))
        .await
        .unwrap();
    let mut op = connect(&client_cfg(server.addr, Some("op"))).await.unwrap();
    let mut c = connect(&client_cfg(server.addr, Some("op-worker")))
        .await
        .unwrap();
    let mut jobs = Vec::new();
    for name in ["a", "b"] {
        jobs.push(
            op.submit(rpc::SubmitRequest {
                spec_toml: job_toml(&dir.path().join(name)),
                resume: false,
                priority: 1,
            })
            .await
            .unwrap()
            .into_inner()
            .job_id,
        );
    }
    let w1 = c
        .register(register("w1"))
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let w2 = c
        .register(register("w2"))
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let lease = |w| rpc::LeaseRequest {
        worker_id: w,
        wait_ms: 1000,
    };
    let l1 = c
        .lease(lease(w1))
        .await
        .unwrap()
        .into_inner()
        .lease
        .unwrap();
    let l2 = c
        .lease(lease(w2))
        .await
        .unwrap()
        .into_inner()
        .lease
        .unwrap();
    // Fair share: the second lease goes to the other job.
    assert_ne!(l1.job_id, l2.job_id);
    assert_ne!(l1.lease_id, l2.lease_id);
    let other_job = if l1.job_id == jobs[0] {
        jobs[1]
    } else {
        jobs[0]
    };
    let hb = |w, job, l: &rpc::Lease| rpc::HeartbeatRequest {
        worker_id: w,
        job_id: job,
        task_id: l.task_id,
        lease_id: l.lease_id,
    };
    // w2 presenting w1's lease, and w1 presenting it for the other job: refused every way.
    for (w, job) in [(w2, l1.job_id), (w1, other_job)] {
        let h = c.heartbeat(hb(w, job, &l1)).await.unwrap().into_inner();
        assert!(!h.keep_going);
        let r = c
            .complete(rpc::CompleteRequest {
                worker_id: w,
                job_id: job,
                task_id: l1.task_id,
                lease_id: l1.lease_id,
                result: Some(rpc::complete_request::Result::Label(
                    rpc::LabelResult::default(),
                )),
            })
            .await
            .unwrap()
            .into_inner();
        assert!(!r.accepted, "{r:?}");
        c.fail(rpc::FailRequest {
            worker_id: w,
            job_id: job,
            task_id: l1.task_id,
            lease_id: l1.lease_id,
            error: "forged".into(),
            handed_back: false,
            environmental: false,
        })
        .await
        .unwrap();
    }
    // A guessed lease id for w1's task: refused too.
    let guessed = rpc::Lease {
        lease_id: l1.lease_id ^ 1,
        ..l1.clone()
    };
    assert!(
        !c.heartbeat(hb(w1, l1.job_id, &guessed))
            .await
            .unwrap()
            .into_inner()
            .keep_going
    );
    // The holder is untouched: still leased, no failure counted.
    let h = c
        .heartbeat(hb(w1, l1.job_id, &l1))
        .await
        .unwrap()
        .into_inner();
    assert!(h.keep_going);
    let st = op
        .status(rpc::StatusRequest { job_id: l1.job_id })
        .await
        .unwrap()
        .into_inner();
    assert_eq!((st.phases[0].running, st.quarantined), (1, 0));
    let m = &server.metrics;
    for rpc in ["heartbeat", "complete", "fail"] {
        assert_eq!(m.refusals(rpc, "not_holder"), 1, "{rpc}");
        assert!(m.refusals(rpc, "stale") >= 1, "{rpc}");
    }
    let jobs_listed = op
        .list_jobs(rpc::ListJobsRequest {})
        .await
        .unwrap()
        .into_inner()
        .jobs;
    assert_eq!(jobs_listed.len(), 2);
    server.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unbuildable_job_fails_at_start_up_and_the_others_run() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    {
        let clock = FakeClock::default();
        let mut c = open(&state, &clock);
        let spec = JobSpec::parse_resolved("job", &job_toml(&dir.path().join("good"))).unwrap();
        c.submit(spec, false, 1).unwrap();
    }
    // A row a newer or damaged coordinator left: it no longer parses.
    farm_coordinator::state_db::Store::open(&state)
        .unwrap()
        .insert_job("out = \"x\"\n[generation]\nbogus = 1\n", "x", 1)
        .unwrap();
    let server = start(config(&state, Some("op"))).await.unwrap();
    let mut op = connect(&client_cfg(server.addr, Some("op"))).await.unwrap();
    let bad = op
        .status(rpc::StatusRequest { job_id: 2 })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(bad.state(), rpc::JobState::Failed);
    assert!(bad.error.contains("cannot be resumed"), "{}", bad.error);
    let good = op
        .status(rpc::StatusRequest { job_id: 1 })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(good.state(), rpc::JobState::Labelling);
    let mut c = connect(&client_cfg(server.addr, Some("op-worker")))
        .await
        .unwrap();
    let w = c
        .register(register("w"))
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let l = c
        .lease(rpc::LeaseRequest {
            worker_id: w,
            wait_ms: 1000,
        })
        .await
        .unwrap()
        .into_inner()
        .lease
        .expect("the good job is leased");
    assert_eq!(l.job_id, 1);
    server.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_poisoned_state_turns_health_not_serving() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(config(&dir.path().join("state"), None))
        .await
        .unwrap();
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{}", server.addr))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let check = |service: &str| tonic_health::pb::HealthCheckRequest {
        service: service.into(),
    };
    let serving = tonic_health::pb::health_check_response::ServingStatus::Serving as i32;
    let h = health
        .check(check("farm.coordinator.v1.Coordinator"))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(h.status, serving);
    // A panic while holding the state lock (a bug in a handler) poisons it.
    let core = server.core.clone();
    let _ = std::thread::spawn(move || {
        let _guard = core.lock().unwrap();
        panic!("a handler bug");
    })
    .join();
    let started = std::time::Instant::now();
    loop {
        let s = health
            .check(check("farm.coordinator.v1.Coordinator"))
            .await
            .unwrap()
            .into_inner()
            .status;
        let overall = health.check(check("")).await.unwrap().into_inner().status;
        if s != serving && overall != serving {
            break;
        }
        assert!(
            started.elapsed() < std::time::Duration::from_secs(10),
            "health still SERVING with a poisoned state"
        );
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
}

#[test]
fn an_unreadable_row_fails_its_job_alone_and_a_failed_job_resumes_with_its_committed_tasks() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let clock = FakeClock::default();
    let spec_a = JobSpec::parse_resolved("a", &job_toml(&dir.path().join("a"))).unwrap();
    let spec_b = JobSpec::parse_resolved("b", &job_toml(&dir.path().join("b"))).unwrap();
    let (a, b) = {
        let mut c = open(&state, &clock);
        let (a, _) = c.submit(spec_a.clone(), false, 1).unwrap();
        let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
        complete_label(&mut c, w);
        let (b, _) = c.submit(spec_b.clone(), false, 1).unwrap();
        (a, b)
    };
    // Another build (or a hand edit) left a state this one does not know.
    rusqlite::Connection::open(state.join("coordinator.sqlite"))
        .unwrap()
        .execute(
            "UPDATE jobs SET state = 'paused' WHERE id = ?1",
            [a.0 as i64],
        )
        .unwrap();
    let mut c = open(&state, &clock);
    let sa = c.status(a).unwrap();
    assert_eq!(sa.state, JobStateName::Failed);
    assert!(sa.error.contains("paused"), "{}", sa.error);
    // The other job is served as before.
    assert_eq!(c.status(b).unwrap().state, JobStateName::Labelling);
    let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
    let l = c.lease(w).unwrap().expect("job b's task");
    assert_eq!(l.job, b);
    // Resuming the failed job continues it, its committed task kept, instead of starting a
    // second job over the same output.
    assert_eq!(c.submit(spec_a.clone(), true, 1).unwrap(), (a, true));
    let sa = c.status(a).unwrap();
    assert_eq!((sa.state, sa.phases[0].done), (JobStateName::Labelling, 1));
    let e = c.submit(spec_a, false, 1).unwrap_err().to_string();
    assert!(e.contains("unfinished"), "{e}");
    // And it stays resumed across a restart.
    drop(c);
    let c = open(&state, &clock);
    assert_eq!(c.status(a).unwrap().state, JobStateName::Labelling);
}
