//! The lease table against a fake clock: expiry, fencing, publication deadlines, the attempt
//! cap, quarantine and the counters.

use super::*;
use crate::clock::{Clock, FakeClock};

fn table(n: u64) -> TaskTable {
    let mut t = TaskTable::new(1000, 3);
    for i in 0..n {
        t.insert(TaskId(i), TaskState::Pending, 0);
    }
    t
}

const W1: WorkerId = WorkerId(1);
const W2: WorkerId = WorkerId(2);

/// Distinct tokens, as the coordinator's random source would give.
fn tokens() -> impl FnMut() -> LeaseId {
    let mut n = 0x9e37_79b9_7f4a_7c15u64;
    move || {
        n = n
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        LeaseId(n)
    }
}

#[test]
fn an_expired_lease_is_requeued_and_its_late_completion_refused() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = table(1);
    let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
    assert_eq!(
        t.lease(W2, tok(), clock.now_ms()),
        None,
        "one task, already leased"
    );
    clock.advance(999);
    t.heartbeat(g.task, g.lease, W1, clock.now_ms()).unwrap();
    clock.advance(999);
    assert!(
        t.lease(W2, tok(), clock.now_ms()).is_none(),
        "heartbeat extended it"
    );
    clock.advance(2);
    let g2 = t
        .lease(W2, tok(), clock.now_ms())
        .expect("expired lease requeued");
    assert_eq!(g2.task, g.task);
    assert_ne!(g2.lease, g.lease);
    assert_eq!(t.get(g.task).unwrap().failures, 1);
    let late = t.complete(g.task, g.lease, W1, clock.now_ms());
    assert!(matches!(late, Err(Refusal::Stale { .. })), "{late:?}");
    t.complete(g2.task, g2.lease, W2, clock.now_ms()).unwrap();
    assert!(t.settled());
    // Completing twice is refused too: the task is no longer leased.
    assert!(t.complete(g2.task, g2.lease, W2, clock.now_ms()).is_err());
}

#[test]
fn a_lease_answers_only_to_the_worker_that_took_it() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = table(1);
    let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
    let now = clock.now_ms();
    let not_holder = Err(Refusal::NotHolder {
        task: g.task.0,
        given: g.lease.0,
    });
    assert_eq!(
        t.heartbeat(g.task, g.lease, W2, now).map(|_| ()),
        not_holder
    );
    assert_eq!(t.complete(g.task, g.lease, W2, now), not_holder);
    assert_eq!(
        t.fail(g.task, g.lease, W2, "x", FailKind::HandedBack, now)
            .map(|_| ()),
        not_holder
    );
    assert_eq!(t.begin_publish(g.task, g.lease, W2, now), not_holder);
    // The holder is untouched by all of it.
    assert_eq!(t.get(g.task).unwrap().failures, 0);
    t.complete(g.task, g.lease, W1, now).unwrap();
}

#[test]
fn a_publishing_task_does_not_expire_and_ends_only_with_its_lease() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = table(1);
    let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
    t.begin_publish(g.task, g.lease, W1, clock.now_ms())
        .unwrap();
    assert_eq!(t.counts().running, 1);
    clock.advance(60_000);
    assert!(
        t.expire(clock.now_ms()).is_empty(),
        "publishing is not held by the worker"
    );
    assert!(t.lease(W2, tok(), clock.now_ms()).is_none());
    assert!(t.unpublish(g.task, tok(), "x", FailKind::Task).is_err());
    // A failed publish ends the attempt like a failure report.
    assert_eq!(
        t.unpublish(g.task, g.lease, "store down", FailKind::Environment),
        Ok(FailOutcome::Requeued)
    );
    let g2 = t.lease(W2, tok(), clock.now_ms()).unwrap();
    t.begin_publish(g2.task, g2.lease, W2, clock.now_ms())
        .unwrap();
    t.complete(g2.task, g2.lease, W2, clock.now_ms()).unwrap();
    assert_eq!(
        t.counts(),
        Counts {
            total: 1,
            pending: 0,
            running: 0,
            done: 1,
            quarantined: 0
        }
    );
}

#[test]
fn a_task_that_keeps_failing_is_quarantined_and_the_rest_goes_on() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = table(2);
    for round in 1..=3 {
        let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
        assert_eq!(g.task, TaskId(0));
        let out = t
            .fail(g.task, g.lease, W1, "boom", FailKind::Task, clock.now_ms())
            .unwrap();
        let want = if round < 3 {
            FailOutcome::Requeued
        } else {
            FailOutcome::Quarantined
        };
        assert_eq!(out, want);
    }
    let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
    assert_eq!(
        g.task,
        TaskId(1),
        "the quarantined task is not leased again"
    );
    // A hand-back does not count as a failure, nor does a failure of the worker's machine
    // (disk full), however often it happens.
    t.fail(
        g.task,
        g.lease,
        W1,
        "shutdown",
        FailKind::HandedBack,
        clock.now_ms(),
    )
    .unwrap();
    for _ in 0..10 {
        let g = t.lease(W2, tok(), clock.now_ms()).unwrap();
        assert_eq!(g.task, TaskId(1));
        let out = t
            .fail(
                g.task,
                g.lease,
                W2,
                "no space left",
                FailKind::Environment,
                clock.now_ms(),
            )
            .unwrap();
        assert_eq!(out, FailOutcome::Requeued);
    }
    assert_eq!(t.get(TaskId(1)).unwrap().failures, 0);
    let g = t.lease(W2, tok(), clock.now_ms()).unwrap();
    t.complete(g.task, g.lease, W2, clock.now_ms()).unwrap();
    assert!(t.settled());
    let c = t.counts();
    assert_eq!((c.total, c.done, c.running, c.quarantined), (2, 1, 0, 1));
    // Expiry counts too: a worker that dies on a task every time gets it quarantined.
    let mut t = table(1);
    for _ in 0..3 {
        assert!(t.lease(W1, tok(), clock.now_ms()).is_some());
        clock.advance(1001);
    }
    t.expire(clock.now_ms());
    assert!(matches!(
        t.get(TaskId(0)).unwrap().state,
        TaskState::Quarantined { .. }
    ));
    assert_eq!(t.counts().quarantined, 1);
}

#[test]
fn cancel_stops_leasing_and_refuses_completions() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = table(3);
    let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
    t.cancel();
    assert!(t.lease(W2, tok(), clock.now_ms()).is_none());
    assert!(!t.has_pending());
    assert_eq!(
        t.complete(g.task, g.lease, W1, clock.now_ms()),
        Err(Refusal::Cancelled)
    );
    assert!(t.heartbeat(g.task, g.lease, W1, clock.now_ms()).is_err());
}

#[test]
fn a_huge_lease_length_does_not_wrap_the_deadline() {
    let mut t = TaskTable::new(u64::MAX, 3);
    t.insert(TaskId(0), TaskState::Pending, 0);
    let g = t.lease(W1, LeaseId(7), 5).unwrap();
    assert_eq!(g.deadline_ms, u64::MAX);
    assert!(t.expire(1_000_000).is_empty());
}

#[test]
fn a_publication_past_its_deadline_is_requeued_as_a_failure_and_its_late_end_refused() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = table(1);
    t.set_publish_deadline(5_000);
    let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
    t.begin_publish(g.task, g.lease, W1, clock.now_ms())
        .unwrap();
    clock.advance(4_999);
    assert!(t.expire(clock.now_ms()).is_empty());
    clock.advance(1);
    assert_eq!(
        t.expire(clock.now_ms()),
        vec![(g.task, FailOutcome::Requeued)]
    );
    let task = t.get(g.task).unwrap();
    assert_eq!(task.failures, 1);
    assert!(
        task.last_error.unwrap().contains("publishing"),
        "the reason names the publication"
    );
    // The stalled publication finishing late changes nothing.
    assert!(t.complete(g.task, g.lease, W1, clock.now_ms()).is_err());
    assert!(t.unpublish(g.task, g.lease, "x", FailKind::Task).is_err());
    let g2 = t.lease(W2, tok(), clock.now_ms()).unwrap();
    assert_eq!(g2.task, g.task);
}

#[test]
fn heartbeats_do_not_extend_an_attempt_past_the_cap() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = table(1);
    t.set_attempt_cap(2_500);
    let g = t.lease(W1, tok(), clock.now_ms()).unwrap();
    assert_eq!(g.deadline_ms, 1_000);
    clock.advance(900);
    assert_eq!(t.heartbeat(g.task, g.lease, W1, clock.now_ms()), Ok(1_900));
    clock.advance(900);
    assert_eq!(
        t.heartbeat(g.task, g.lease, W1, clock.now_ms()),
        Ok(2_500),
        "capped"
    );
    clock.advance(699);
    assert!(t.heartbeat(g.task, g.lease, W1, clock.now_ms()).is_ok());
    clock.advance(1);
    assert!(
        t.heartbeat(g.task, g.lease, W1, clock.now_ms()).is_err(),
        "the worker is told to stop"
    );
    let expired = t.expire(clock.now_ms());
    assert_eq!(expired, vec![(g.task, FailOutcome::Requeued)]);
    assert!(t.get(g.task).unwrap().last_error.unwrap().contains("cap"));
}

#[test]
fn leases_are_counted_per_worker_and_released_on_every_ending() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = table(4);
    let a = t.lease(W1, tok(), clock.now_ms()).unwrap();
    let b = t.lease(W1, tok(), clock.now_ms()).unwrap();
    let c = t.lease(W2, tok(), clock.now_ms()).unwrap();
    assert_eq!((t.held_by(W1), t.held_by(W2)), (2, 1));
    t.complete(a.task, a.lease, W1, clock.now_ms()).unwrap();
    t.begin_publish(b.task, b.lease, W1, clock.now_ms())
        .unwrap();
    assert_eq!(
        t.held_by(W1),
        1,
        "a publication is still the worker's attempt"
    );
    t.unpublish(b.task, b.lease, "x", FailKind::Environment)
        .unwrap();
    t.fail(
        c.task,
        c.lease,
        W2,
        "x",
        FailKind::HandedBack,
        clock.now_ms(),
    )
    .unwrap();
    assert_eq!((t.held_by(W1), t.held_by(W2)), (0, 0));
    let d = t.lease(W2, tok(), clock.now_ms()).unwrap();
    clock.advance(1_001);
    t.expire(clock.now_ms());
    assert_eq!(t.held_by(W2), 0);
    assert_eq!(d.task, TaskId(1), "the requeued task comes first");
}

#[test]
fn restored_tasks_in_two_runs_are_counted_per_range_and_leased_in_id_order() {
    let clock = FakeClock::default();
    let mut tok = tokens();
    let mut t = TaskTable::new(1000, 3);
    for i in 1..=5 {
        let state = if i % 2 == 0 {
            TaskState::Done
        } else {
            TaskState::Pending
        };
        t.insert(TaskId(i), state, 0);
    }
    t.insert(
        TaskId(3),
        TaskState::Quarantined {
            error: "poison".into(),
        },
        3,
    );
    let base = 1 << 32;
    for i in 0..3 {
        t.insert(TaskId(base + i), TaskState::Pending, 0);
    }
    let phase1 = t.counts_in(0..base);
    assert_eq!(
        phase1,
        Counts {
            total: 5,
            pending: 2,
            running: 0,
            done: 2,
            quarantined: 1
        }
    );
    assert_eq!(t.counts_in(base..u64::MAX).pending, 3);
    assert_eq!(t.quarantined(), vec![(TaskId(3), "poison".to_string())]);
    let order: Vec<u64> = (0..5)
        .map(|_| t.lease(W1, tok(), clock.now_ms()).unwrap().task.0)
        .collect();
    assert_eq!(order, vec![1, 5, base, base + 1, base + 2]);
    assert!(t.lease(W1, tok(), clock.now_ms()).is_none());
    assert_eq!(t.counts().running, 5);
}
