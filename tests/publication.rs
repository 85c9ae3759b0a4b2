//! A shard's publication outlives the RPC that asked for it, and a coordinator killed around a
//! commit or in the middle of a publication restarts into the same dataset. Real processes:
//! the coordinator is stalled or aborted with `FARM_COORD_FAILPOINTS`
//! (coordinator/src/failpoint.rs); workers are real `farm worker`s or, to drop a Complete on
//! purpose, a worker written here over the real gRPC client.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use farm_dataset::Manifest;
use farm_plan::task_doc::{TaskDoc, TaskResult};
use farm_rpc::client::{connect, ClientConfig};
use farm_schemas::pb::{rpc, PROTOCOL_VERSION};

mod common;
use common::{final_names_are_valid, shas, wait_for_manifest, Coord};

const FAILPOINTS: &str = "FARM_COORD_FAILPOINTS";

fn job_file(dir: &Path, out: &Path) -> PathBuf {
    common::job_toml(
        dir,
        "job",
        out,
        "preset = \"smoke\"\nseed = 3\n[shards]\nscenarios_per_shard = 8\n[tasks]\nscenes_per_task = 2\nlease_s = 2.0\nmax_failures = 50\n",
    )
}

fn reference(dir: &Path) -> Manifest {
    common::reference(dir, "smoke", 3, 8)
}

fn submit(c: &Coord, job: &Path) {
    let o = c.farm(&["submit", job.to_str().unwrap()]);
    assert!(o.status.success(), "{}", common::text(&o));
}

fn status(c: &Coord) -> String {
    common::text(&c.farm(&["status", "1"]))
}

#[test]
fn a_worker_killed_while_its_shard_is_published_leaves_a_job_that_finishes_identical() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let c = Coord::start(
        &dir.path().join("state"),
        "127.0.0.1:0",
        &[(FAILPOINTS, "publish_delay=3000")],
        &[],
        None,
    );
    submit(&c, &job_file(dir.path(), &out));
    let mut w0 = c.worker("w0");
    assert!(
        c.wait_for_log("failpoint: delaying a publication", 240),
        "no shard was published: {}",
        status(&c)
    );
    w0.kill().unwrap(); // SIGKILL, while the coordinator holds its Complete
    w0.wait().unwrap();
    let mut w1 = c.worker("w1");
    // Far inside the publication deadline (10 min): the dead worker's publication was applied,
    // not left "running" until the deadline freed it.
    wait_for_manifest(&out, 240, || status(&c));
    let _ = w1.kill();
    let _ = w1.wait();
    assert!(
        !c.logged("publishing the result did not finish"),
        "a publication hung until its deadline"
    );
    c.kill();
    assert_eq!(
        shas(&Manifest::read(&out).unwrap()),
        shas(&reference(dir.path()))
    );
    final_names_are_valid(&out);
}

/// Runs a task document here, as `farm worker` would.
fn run(doc: &TaskDoc, renderer: &mut Option<farm_worker::render::Renderer>) -> TaskResult {
    match doc {
        TaskDoc::Label {
            generation,
            first,
            count,
        } => TaskResult::Label(
            farm_worker::task_run::run_label(generation, *first, *count, 2).unwrap(),
        ),
        TaskDoc::Shard {
            generation,
            render,
            tmp,
            task,
        } => {
            let r = renderer
                .get_or_insert_with(|| farm_worker::render::Renderer::new(render.clone()).unwrap());
            TaskResult::Shard(farm_worker::task_run::run_shard(generation, r, tmp, task).unwrap())
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_complete_whose_client_gives_up_mid_publication_is_still_published() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let c = Coord::start(
        &dir.path().join("state"),
        "127.0.0.1:0",
        &[(FAILPOINTS, "publish_delay=1500")],
        &[],
        None,
    );
    submit(&c, &job_file(dir.path(), &out));
    let mut client = connect(&ClientConfig {
        endpoint: c.endpoint.clone(),
        token: Some(common::WORKER_TOKEN.into()),
        ca: None,
    })
    .await
    .unwrap();
    let worker_id = client
        .register(rpc::RegisterRequest {
            protocol_version: PROTOCOL_VERSION,
            name: "dropper".into(),
            threads: 2,
        })
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let mut renderer = None;
    let (mut dropped, mut shard_runs) = (0, 0);
    let t0 = Instant::now();
    while !out.join("manifest.json").exists() {
        assert!(t0.elapsed() < Duration::from_secs(300), "{}", status(&c));
        let lease = client
            .lease(rpc::LeaseRequest {
                worker_id,
                wait_ms: 500,
            })
            .await
            .unwrap()
            .into_inner()
            .lease;
        let Some(l) = lease else { continue };
        let doc = farm_rpc::wire::task_from_pb(l.task.as_ref()).unwrap();
        let is_shard = matches!(doc, TaskDoc::Shard { .. });
        let result = tokio::task::block_in_place(|| run(&doc, &mut renderer));
        let mut req = tonic::Request::new(rpc::CompleteRequest {
            worker_id,
            job_id: l.job_id,
            task_id: l.task_id,
            lease_id: l.lease_id,
            result: Some(farm_rpc::wire::result_to_pb(&result)),
        });
        if is_shard {
            shard_runs += 1;
        }
        if is_shard && dropped == 0 {
            // Gives up long before the (stalled) publication ends: the call is dropped.
            req.set_timeout(Duration::from_millis(200));
            let e = client.complete(req).await.unwrap_err();
            assert!(
                matches!(
                    e.code(),
                    tonic::Code::DeadlineExceeded | tonic::Code::Cancelled
                ),
                "{e:?}"
            );
            dropped += 1;
        } else {
            let r = client.complete(req).await.unwrap().into_inner();
            assert!(r.accepted, "{}", r.reason);
        }
    }
    let m = Manifest::read(&out).unwrap();
    let shards = shas(&m).len();
    c.kill();
    assert_eq!(dropped, 1);
    // Every shard ran once: the dropped Complete was published, not expired and leased again.
    assert_eq!(shard_runs, shards, "shard tasks run vs shards published");
    assert_eq!(shas(&m), shas(&reference(dir.path())));
    final_names_are_valid(&out);
}

#[test]
fn a_coordinator_killed_around_a_commit_or_mid_publication_restarts_into_the_same_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let want = shas(&reference(dir.path()));
    for (k, point) in [
        "abort_before_commit=6",
        "abort_after_commit=3",
        "abort_in_publish",
    ]
    .into_iter()
    .enumerate()
    {
        let case = dir.path().join(format!("case{k}"));
        let out = case.join("ds");
        let state = case.join("state");
        // A fixed port, so the worker finds the restarted coordinator where it left it.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let listen = format!("127.0.0.1:{port}");
        let mut c = Coord::start(&state, &listen, &[(FAILPOINTS, point)], &[], None);
        std::fs::create_dir_all(&case).unwrap();
        submit(&c, &job_file(&case, &out));
        let mut w = c.worker("w");
        let t0 = Instant::now();
        let code = loop {
            if let Some(s) = c.child.try_wait().unwrap() {
                break s;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(240),
                "{point}: the coordinator never reached its failpoint"
            );
            std::thread::sleep(Duration::from_millis(50));
        };
        assert!(!code.success(), "{point}: aborted, not exited");
        assert!(
            !out.join("manifest.json").exists(),
            "{point}: aborted before the end"
        );
        let c2 = Coord::start(&state, &listen, &[], &[], None);
        wait_for_manifest(&out, 240, || status(&c2));
        let _ = w.kill();
        let _ = w.wait();
        c2.kill();
        c.child.wait().ok();
        assert_eq!(
            shas(&Manifest::read(&out).unwrap()),
            want,
            "{point}: the restarted job differs from the reference"
        );
        final_names_are_valid(&out);
    }
}
