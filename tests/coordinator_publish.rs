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
    let (l, tmp) = label_phase(&mut c, w).expect("a shard task");
    let TaskDoc::Shard { task, .. } = &l.doc else {
        unreachable!()
    };
    let scenarios = task.scenarios();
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
    // While it is being published the worker's lease length does not matter: the
    // publication runs on its own deadline.
    clock.advance(farm_coordinator::tasks::PUBLISH_DEADLINE_MS - 1);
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

/// Runs phase 1 of `c`'s only job for real; returns the first shard lease, if the job has one.
fn label_phase(
    c: &mut Coordinator,
    w: farm_coordinator::ids::WorkerId,
) -> Option<(farm_coordinator::core::LeaseOut, Location)> {
    loop {
        let l = c.lease(w).unwrap()?;
        match l.doc.clone() {
            TaskDoc::Label {
                generation,
                first,
                count,
            } => {
                let r = run_label(&generation, first, count, 1).unwrap();
                let res = c
                    .complete(
                        w,
                        l.job,
                        l.grant.task,
                        l.grant.lease,
                        Ok(TaskResult::Label(r)),
                    )
                    .unwrap();
                assert!(matches!(res, Completion::Committed));
            }
            TaskDoc::Shard { tmp, .. } => return Some((l, tmp)),
        }
    }
}

#[test]
fn a_shard_temporary_that_links_to_a_system_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let spec = JobSpec::parse_resolved("job", &job_toml(&dir.path().join("out"))).unwrap();
    let mut c = open(&dir.path().join("state"), &clock);
    c.submit(spec, false, 1).unwrap();
    let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
    let (l, tmp) = label_phase(&mut c, w).expect("a shard task");
    let TaskDoc::Shard { task, .. } = &l.doc else {
        unreachable!()
    };
    // The "shard" is a link to a file outside, reported with that file's true size and hash.
    let secret = dir.path().join("secret");
    std::fs::write(&secret, b"root:x:0:0").unwrap();
    std::os::unix::fs::symlink(&secret, tmp.as_local().unwrap()).unwrap();
    let report = TaskResult::Shard(ShardResult {
        bytes: 10,
        sha256: farm_dataset::sha256_hex(b"root:x:0:0"),
        scenarios: task.scenarios() as u64,
        positives: 0,
    });
    let r = c
        .complete(w, l.job, l.grant.task, l.grant.lease, Ok(report))
        .unwrap();
    let Completion::Publish(p) = r else {
        panic!("{r:?}");
    };
    let done = farm_coordinator::effects::run(farm_coordinator::effects::Effect::PublishShard(*p));
    let refused = c.apply(done).unwrap();
    assert!(
        refused
            .as_ref()
            .is_some_and(|e| e.contains("symbolic link")),
        "{refused:?}"
    );
    assert!(!dir.path().join("out").join(&task.path).exists());
}

#[test]
fn an_output_swapped_for_a_link_after_admission_receives_nothing_outside_the_root() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let root = dir.path().join("root");
    let outside = dir.path().join("outside");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::create_dir_all(&outside).unwrap();
    let out = root.join("out");
    let text = format!("labels_only = true\n{}", job_toml(&out));
    let spec = JobSpec::parse_resolved("job", &text).unwrap();
    let roots = AllowedRoots::new(&[Location::Local(root.clone())]).unwrap();
    let mut c = Coordinator::open(
        &dir.path().join("state"),
        Arc::new(clock.clone()),
        Limits::default(),
        roots,
    )
    .unwrap();
    let (job, _) = c.submit(spec, false, 1).unwrap();
    // Admitted; then the output directory is swapped for a link leading outside the root.
    std::fs::rename(&out, dir.path().join("moved")).unwrap();
    std::os::unix::fs::symlink(&outside, &out).unwrap();
    let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
    assert!(label_phase(&mut c, w).is_none(), "a physics-only job");
    c.run_effects_inline().unwrap();
    for name in ["labels.jsonl", "manifest.json"] {
        assert!(
            !outside.join(name).exists(),
            "{name} written outside the root"
        );
    }
    let s = c.status(job).unwrap();
    assert_ne!(s.state, farm_rpc::view::JobStateName::Finished, "{s:?}");
}
