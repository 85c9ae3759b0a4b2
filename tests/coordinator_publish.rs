//! The coordinator's shard publication with real label results (Rapier, from `farm-worker`):
//! the file an attempt left is checked outside the state lock against the worker's report,
//! refused when it does not match, and nothing is published; the task cannot expire while it
//! is being checked.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;

use farm_coordinator::clock::FakeClock;
use farm_coordinator::core::{Completion, Coordinator, Limits};
use farm_coordinator::roots::AllowedRoots;
use farm_dataset::Location;
use farm_plan::task_doc::{ShardResult, TaskDoc, TaskResult};
use farm_plan::JobSpec;
use farm_schemas::pb::PROTOCOL_VERSION;
use farm_worker::task_run::run_label;

fn job_toml(out: &std::path::Path) -> String {
    format!(
        "out = {:?}\npreset = \"smoke\"\n[tasks]\nscenes_per_task = 2\n",
        out.display().to_string()
    )
}

fn open(state: &std::path::Path, clock: &FakeClock) -> Coordinator {
    let roots =
        AllowedRoots::new(&[Location::Local(state.parent().unwrap().to_path_buf())]).unwrap();
    Coordinator::open(state, Arc::new(clock.clone()), Limits::default(), roots).unwrap()
}

#[test]
fn a_shard_is_checked_outside_the_lock_against_the_report_and_the_lease() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let spec = JobSpec::parse_resolved("job", &job_toml(&dir.path().join("out"))).unwrap();
    let mut c = open(&dir.path().join("state"), &clock);
    c.submit(spec, false, 1).unwrap();
    let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
    // Phase 1 for real; then the first shard lease.
    let shard = loop {
        let l = c.lease(w).unwrap().expect("a task");
        match l.doc.clone() {
            TaskDoc::Label {
                generation,
                first,
                count,
            } => {
                let r = run_label(&generation, first, count, 1).unwrap();
                let res = c.complete(
                    w,
                    l.job,
                    l.grant.task,
                    l.grant.lease,
                    Ok(TaskResult::Label(r)),
                );
                assert!(matches!(res.unwrap(), Completion::Committed));
            }
            TaskDoc::Shard { tmp, task, .. } => break (l, tmp, task.scenarios()),
        }
    };
    let (l, tmp, scenarios) = shard;
    let (parent, name) = tmp.split_last().unwrap();
    let store = farm_dataset::Store::open(&parent).unwrap();
    store.write(&name, b"not a shard".to_vec()).unwrap();
    // The worker's report disagrees with what is stored: refused, nothing published.
    let report = TaskResult::Shard(ShardResult {
        bytes: 11,
        sha256: "0".repeat(64),
        scenarios: scenarios as u64,
        positives: 0,
    });
    let other = c.register(PROTOCOL_VERSION, "other", 1).unwrap();
    // Another worker presenting this lease gets nothing published either.
    let r = c
        .complete(
            other,
            l.job,
            l.grant.task,
            l.grant.lease,
            Ok(report.clone()),
        )
        .unwrap();
    assert!(
        matches!(&r, Completion::Refused(m) if m.contains("another worker")),
        "{r:?}"
    );
    let r = c
        .complete(w, l.job, l.grant.task, l.grant.lease, Ok(report))
        .unwrap();
    let Completion::Publish(r) = r else {
        panic!("{r:?}");
    };
    // While it is being published the lease cannot expire.
    clock.advance(3_600_000);
    c.tick().unwrap();
    let done = farm_coordinator::effects::run(farm_coordinator::effects::Effect::PublishShard(*r));
    let refused = c.apply(done).unwrap();
    assert!(
        refused.as_ref().is_some_and(|e| e.contains("sha256")),
        "{refused:?}"
    );
    let root = farm_dataset::Store::open(&Location::Local(dir.path().join("out"))).unwrap();
    for split in ["train", "val", "test"] {
        let names = root.list(split).unwrap();
        assert!(
            names.iter().all(|n| n.starts_with('.')),
            "nothing published: {names:?}"
        );
    }
}
