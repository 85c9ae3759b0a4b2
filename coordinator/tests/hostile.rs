//! The coordinator against a careless or hostile day, offline with a fake clock and real
//! SQLite: memory admitted against a budget (and again at restart), outputs and limits
//! re-checked at restart, compute bounds, registration floods, a greedy worker, priorities,
//! and a publication that never finishes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::sync::Arc;

use farm_coordinator::clock::FakeClock;
use farm_coordinator::core::{Coordinator, Limits, REGISTER_BURST, WORKER_FORGET_MS};
use farm_coordinator::error::CoordError;
use farm_coordinator::ids::JobId;
use farm_coordinator::job::Job;
use farm_coordinator::roots::AllowedRoots;
use farm_dataset::Location;
use farm_plan::{JobSpec, ResolvedSpec};
use farm_rpc::view::JobStateName;
use farm_schemas::pb::PROTOCOL_VERSION;

fn open_with(state: &Path, clock: &FakeClock, limits: Limits, root: &Path) -> Coordinator {
    let roots = AllowedRoots::new(&[Location::Local(root.to_path_buf())]).unwrap();
    Coordinator::open(state, Arc::new(clock.clone()), limits, roots).unwrap()
}

/// A tower-only job of `scenes` scenes writing to `out`.
fn spec(out: &Path, scenes: u32, extra: &str) -> ResolvedSpec {
    JobSpec::parse_resolved(
        "job.toml",
        &format!(
            "out = {:?}\npreset = \"smoke\"\n[generation.tower]\nparams = [3]\nscenes_per_param = {scenes}\n[generation.clutter]\nscenes_per_param = 0\n[generation.jenga]\nscenes_per_param = 0\n{extra}",
            out.display().to_string()
        ),
    )
    .unwrap()
}

#[test]
fn running_jobs_are_admitted_against_the_memory_budget_and_again_after_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let state = dir.path().join("state");
    let a = spec(&dir.path().join("a"), 10_000, "");
    let per_job = Job::memory_estimate(&a);
    let limits = Limits {
        memory_budget: per_job * 5 / 2,
        ..Limits::default()
    };
    let mut c = open_with(&state, &clock, limits.clone(), dir.path());
    let (ja, _) = c.submit(a, false, 1).unwrap();
    c.submit(spec(&dir.path().join("b"), 10_000, ""), false, 1)
        .unwrap();
    // A third does not fit beside them: busy, naming the budget, until one ends.
    let e = c
        .submit(spec(&dir.path().join("c"), 10_000, ""), false, 1)
        .unwrap_err();
    assert!(matches!(e, CoordError::Busy(_)), "{e:?}");
    assert!(e.to_string().contains("--memory-budget-mib"), "{e}");
    // A job larger than the whole budget is bad input, whatever runs.
    let e = c
        .submit(spec(&dir.path().join("d"), 30_000, ""), false, 1)
        .unwrap_err();
    assert!(
        matches!(e, CoordError::Spec { ref field, .. } if field == "generation"),
        "{e:?}"
    );
    c.cancel(ja).unwrap();
    let (jc, _) = c
        .submit(spec(&dir.path().join("c"), 10_000, ""), false, 1)
        .unwrap();
    assert!(c.committed_memory() <= limits.memory_budget);
    drop(c);

    // Restarted with room for one job only: the oldest running one is resumed, the other is
    // failed with the reason (and can be resumed once there is room), inside the budget.
    let narrow = Limits {
        memory_budget: per_job * 3 / 2,
        ..Limits::default()
    };
    let c = open_with(&state, &clock, narrow.clone(), dir.path());
    assert!(c.committed_memory() <= narrow.memory_budget);
    let running: Vec<_> = c.list().into_iter().filter(|v| !v.is_over()).collect();
    assert_eq!(running.len(), 1, "{running:?}");
    let failed = c.status(jc).unwrap();
    assert_eq!(failed.state, JobStateName::Failed);
    assert!(
        failed.error.contains("--memory-budget-mib"),
        "{}",
        failed.error
    );
    drop(c);
    let mut c = open_with(&state, &clock, limits, dir.path());
    let (id, resumed) = c
        .submit(spec(&dir.path().join("c"), 10_000, ""), true, 1)
        .unwrap();
    assert_eq!((id, resumed), (jc, true));
    assert_eq!(c.status(jc).unwrap().state, JobStateName::Labelling);
}

#[test]
fn a_restart_with_narrower_roots_or_limits_fails_the_jobs_now_outside_them() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let state = dir.path().join("state");
    let (inside, outside) = (dir.path().join("kept"), dir.path().join("gone"));
    std::fs::create_dir_all(&inside).unwrap();
    std::fs::create_dir_all(&outside).unwrap();
    let mut c = open_with(&state, &clock, Limits::default(), dir.path());
    let (kept, _) = c
        .submit(spec(&inside.join("out"), 20, ""), false, 1)
        .unwrap();
    let (gone, _) = c
        .submit(spec(&outside.join("out"), 20, ""), false, 1)
        .unwrap();
    let (big, _) = c
        .submit(spec(&inside.join("big"), 400, ""), false, 1)
        .unwrap();
    drop(c);
    let limits = Limits {
        max_scenes_per_job: 100,
        ..Limits::default()
    };
    let c = open_with(&state, &clock, limits, &inside);
    assert_eq!(c.status(kept).unwrap().state, JobStateName::Labelling);
    let g = c.status(gone).unwrap();
    assert_eq!(g.state, JobStateName::Failed);
    assert!(
        g.error.contains("outside the allowed output roots"),
        "{}",
        g.error
    );
    let b = c.status(big).unwrap();
    assert_eq!(b.state, JobStateName::Failed);
    assert!(b.error.contains("at most 100"), "{}", b.error);
}

#[test]
fn compute_beyond_the_documented_ranges_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    for (extra, field) in [
        ("[generation.physics]\ndt_s = 1e-9\n", "physics.dt_s"),
        (
            "[generation.label]\nagnostic_duration_s = 1e9\n",
            "label.deletion.duration_s",
        ),
        (
            "[generation.physics]\nsettle_max_s = 1e6\n",
            "physics.settle_max_s",
        ),
    ] {
        let text = format!(
            "out = {:?}\npreset = \"smoke\"\n{extra}",
            out.display().to_string()
        );
        let e = JobSpec::parse_resolved("job.toml", &text)
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{extra}: {e}");
    }
    // Every factor in range, together past the per-task cost limit: refused at submit.
    let clock = FakeClock::default();
    let mut c = open_with(
        &dir.path().join("state"),
        &clock,
        Limits::default(),
        dir.path(),
    );
    let heavy = JobSpec::parse_resolved(
        "job.toml",
        &format!(
            "out = {:?}\npreset = \"thesis\"\n[tasks]\nscenes_per_task = 10000\n[generation.physics]\ndt_s = 0.001\n",
            out.display().to_string()
        ),
    )
    .unwrap();
    let e = c.submit(heavy, false, 1).unwrap_err().to_string();
    assert!(
        e.contains("tasks.scenes_per_task") && e.contains("block-steps"),
        "{e}"
    );
}

#[test]
fn an_attempt_that_heartbeats_past_the_cap_is_failed_and_retried() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let limits = Limits {
        max_attempt_ms: 5_000,
        ..Limits::default()
    };
    let mut c = open_with(&dir.path().join("state"), &clock, limits, dir.path());
    let (job, _) = c
        .submit(
            spec(&dir.path().join("o"), 2, "[tasks]\nscenes_per_task = 2\n"),
            false,
            1,
        )
        .unwrap();
    let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
    let l = c.lease(w).unwrap().unwrap();
    let mut beats = 0;
    while c
        .heartbeat(w, l.job, l.grant.task, l.grant.lease)
        .unwrap()
        .is_some()
    {
        beats += 1;
        assert!(beats < 100, "heartbeats extended the attempt for ever");
        clock.advance(1_000);
    }
    assert_eq!(beats, 5, "heartbeats kept it alive up to the cap only");
    c.tick().unwrap();
    let again = c.lease(w).unwrap().expect("the task is leasable again");
    assert_eq!(again.grant.task, l.grant.task);
    assert_ne!(again.grant.lease, l.grant.lease);
    assert_eq!(c.metrics.expired.get(), 1);
    assert_eq!(c.status(job).unwrap().state, JobStateName::Labelling);
}

#[test]
fn a_registration_flood_is_rate_limited_and_idle_registrations_expire() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let limits = Limits {
        max_workers: 1_000,
        ..Limits::default()
    };
    let mut c = open_with(&dir.path().join("state"), &clock, limits, dir.path());
    let mut admitted = 0;
    let mut refused = 0;
    // 10 000 registrations within one second of fake time.
    for i in 0..10_000u64 {
        if i % 1000 == 0 {
            clock.advance(100);
        }
        match c.register(PROTOCOL_VERSION, "flood", 1) {
            Ok(_) => admitted += 1,
            Err(CoordError::Busy(m)) => {
                refused += 1;
                assert!(m.contains("per second"), "{m}");
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert!(
        admitted <= REGISTER_BURST as usize + 64 + 1,
        "{admitted} registrations got in"
    );
    assert_eq!(admitted + refused, 10_000);
    // A real worker a moment later gets in, and keeps its place by calling.
    clock.advance(1_000);
    let real = c.register(PROTOCOL_VERSION, "real", 4).unwrap();
    assert!(c.worker_count() < 1_000);
    // The flood's registrations never call again: forgotten after a minute; the real one
    // (which polls for leases) stays.
    for _ in 0..7 {
        clock.advance(WORKER_FORGET_MS / 6);
        c.lease(real).unwrap();
        c.tick().unwrap();
    }
    assert_eq!(c.worker_count(), 1);
    assert!(c.lease(real).is_ok());
    // The worker limit holds when the rate allows: with a limit of 3, the fourth waits.
    let mut c = open_with(
        &dir.path().join("state2"),
        &clock,
        Limits {
            max_workers: 3,
            ..Limits::default()
        },
        dir.path(),
    );
    for _ in 0..3 {
        c.register(PROTOCOL_VERSION, "w", 1).unwrap();
    }
    let e = c.register(PROTOCOL_VERSION, "w", 1).unwrap_err();
    assert!(e.to_string().contains("limit is 3"), "{e}");
}

#[test]
fn a_greedy_worker_is_capped_and_another_still_gets_work() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let mut c = open_with(
        &dir.path().join("state"),
        &clock,
        Limits::default(),
        dir.path(),
    );
    for k in 0..3 {
        c.submit(
            spec(
                &dir.path().join(format!("o{k}")),
                20,
                "[tasks]\nscenes_per_task = 1\n",
            ),
            false,
            1,
        )
        .unwrap();
    }
    let greedy = c.register(PROTOCOL_VERSION, "greedy", 1).unwrap();
    let honest = c.register(PROTOCOL_VERSION, "honest", 1).unwrap();
    let mut held = Vec::new();
    let e = loop {
        match c.lease(greedy) {
            Ok(Some(l)) => held.push(l),
            Ok(None) => panic!("ran out of tasks before the cap"),
            Err(e) => break e,
        }
    };
    assert_eq!(held.len(), 2, "twice its one thread");
    assert!(
        matches!(e, CoordError::Busy(_)) && e.to_string().contains("cap is 2"),
        "{e}"
    );
    // It keeps its leases alive with heartbeats, and the other worker still gets work.
    for _ in 0..5 {
        clock.advance(30_000);
        for l in &held {
            c.heartbeat(greedy, l.job, l.grant.task, l.grant.lease)
                .unwrap();
        }
        let l = c
            .lease(honest)
            .unwrap()
            .expect("work for the honest worker");
        c.fail(
            honest,
            l.job,
            l.grant.task,
            l.grant.lease,
            "handed back",
            farm_coordinator::tasks::FailKind::HandedBack,
        )
        .unwrap();
    }
    // An operator's explicit cap overrides the default.
    let mut c = open_with(
        &dir.path().join("state2"),
        &clock,
        Limits {
            max_leases_per_worker: 5,
            ..Limits::default()
        },
        dir.path(),
    );
    c.submit(
        spec(&dir.path().join("p"), 20, "[tasks]\nscenes_per_task = 1\n"),
        false,
        1,
    )
    .unwrap();
    let w = c.register(PROTOCOL_VERSION, "w", 1).unwrap();
    let n = (0..10)
        .take_while(|_| matches!(c.lease(w), Ok(Some(_))))
        .count();
    assert_eq!(n, 5);
}

#[test]
fn priority_two_to_one_gives_about_two_leases_to_one() {
    let dir = tempfile::tempdir().unwrap();
    let clock = FakeClock::default();
    let limits = Limits {
        max_leases_per_worker: 10_000,
        ..Limits::default()
    };
    let mut c = open_with(&dir.path().join("state"), &clock, limits, dir.path());
    let per = "[tasks]\nscenes_per_task = 1\n";
    let (high, _) = c
        .submit(spec(&dir.path().join("h"), 2_000, per), false, 2)
        .unwrap();
    let (low, _) = c
        .submit(spec(&dir.path().join("l"), 2_000, per), false, 1)
        .unwrap();
    let w = c.register(PROTOCOL_VERSION, "w", 64).unwrap();
    let mut got = std::collections::BTreeMap::<JobId, u32>::new();
    for _ in 0..900 {
        let l = c.lease(w).unwrap().unwrap();
        *got.entry(l.job).or_default() += 1;
    }
    let (h, l) = (got[&high], got[&low]);
    assert_eq!(h + l, 900);
    let ratio = f64::from(h) / f64::from(l);
    assert!((1.9..=2.1).contains(&ratio), "{h}:{l}");
    // Equal priorities share equally.
    let mut c = open_with(
        &dir.path().join("state2"),
        &clock,
        Limits {
            max_leases_per_worker: 10_000,
            ..Limits::default()
        },
        dir.path(),
    );
    let (a, _) = c
        .submit(spec(&dir.path().join("a"), 500, per), false, 3)
        .unwrap();
    let (b, _) = c
        .submit(spec(&dir.path().join("b"), 500, per), false, 3)
        .unwrap();
    let w = c.register(PROTOCOL_VERSION, "w", 64).unwrap();
    let mut got = std::collections::BTreeMap::<JobId, u32>::new();
    for _ in 0..300 {
        *got.entry(c.lease(w).unwrap().unwrap().job).or_default() += 1;
    }
    assert_eq!((got[&a], got[&b]), (150, 150));
}
