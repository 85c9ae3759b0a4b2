//! Poison input through real workers (`farm local`, worker processes, gRPC): a scene whose
//! physics blows up is rejected and reported; a scene whose render fails gets its shards
//! quarantined; a scene that crashes the worker process (abort, as a segfault in a native
//! library would) gets its label task quarantined after `max_failures` expired leases while the
//! crashed workers are restarted. Faults are injected with `FARM_FAILPOINTS`
//! (worker/src/failpoint.rs); detection, retry, quarantine and reporting are the real ones.

use std::collections::BTreeSet;
use std::process::Command;

use farm_dataset::Manifest;
use farm_trainer::{Loader, LoaderConfig};

mod common;

// Smoke preset scenes: towers 0–3 (2 and 3 blocks), clutter 4–5, Jenga 6.
const BLOW_UP: u64 = 1;
const ABORT: u64 = 2;
const RENDER: u64 = 4;

#[test]
fn poison_scenes_are_quarantined_and_reported_and_the_rest_of_the_job_completes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let job = dir.path().join("job.toml");
    std::fs::write(
        &job,
        "out = \"unused\"\npreset = \"smoke\"\nseed = 4\n[shards]\nscenarios_per_shard = 4\n\
         [tasks]\nscenes_per_task = 1\nlease_s = 2\nmax_failures = 2\n",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_farm"))
        .args([
            "local",
            "--job",
            job.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--workers", "2"])
        .env(
            "FARM_FAILPOINTS",
            format!("blow_up={BLOW_UP};abort={ABORT};render_error={RENDER}"),
        )
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    // The dataset is published, but the job says it is incomplete: a non-zero exit.
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(text.contains("job incomplete"), "{text}");
    assert!(
        text.contains("quarantined"),
        "the summary reports quarantine: {text}"
    );

    let m = Manifest::read(&out).unwrap();
    // The blown-up scene is a counted rejection of its kind, with its reason.
    let rejected = &m.labelling["kinds"]["tower"]["rejected"]["physics_blow_up"];
    assert_eq!(rejected.as_u64(), Some(1), "{}", m.labelling);
    // The crashing scene's label task and the failing scene's shards are quarantined.
    let label_q: Vec<_> = m
        .quarantined
        .iter()
        .filter(|q| q.starts_with("label task"))
        .collect();
    assert_eq!(label_q.len(), 1, "{:?}", m.quarantined);
    assert!(
        label_q[0].contains(&format!("scenes {ABORT}..{}", ABORT + 1)),
        "{label_q:?}"
    );
    let shard_q: Vec<_> = m
        .quarantined
        .iter()
        .filter(|q| q.starts_with("shard task"))
        .collect();
    assert!(!shard_q.is_empty(), "{:?}", m.quarantined);
    assert!(
        shard_q.iter().all(|q| q.contains("failpoint")),
        "{shard_q:?}"
    );
    for q in &shard_q {
        let path = q
            .split('(')
            .nth(1)
            .and_then(|r| r.split(')').next())
            .unwrap();
        assert!(
            !out.join(path).exists(),
            "a quarantined shard is never published: {path}"
        );
    }

    // Everything else is there, once, and verifies.
    let mut scenes = BTreeSet::new();
    let mut total = 0;
    for split in m.splits.keys() {
        let cfg = LoaderConfig {
            split: split.clone(),
            verify_sha256: true,
            ..LoaderConfig::default()
        };
        let mut seen = BTreeSet::new();
        for s in Loader::open(&out, cfg).unwrap().epoch(0).unwrap() {
            let s = s.unwrap();
            assert!(seen.insert((s.label.scene.0, s.label.target)), "duplicate");
            scenes.insert(s.label.scene.0);
            total += 1;
        }
    }
    assert_eq!(total, m.total_scenarios);
    for poison in [BLOW_UP, ABORT, RENDER] {
        assert!(
            !scenes.contains(&poison),
            "scene {poison} is in the dataset"
        );
    }
    assert!(
        scenes.contains(&6) && scenes.len() >= 3,
        "the healthy scenes made it: {scenes:?}"
    );
    common::final_names_are_valid(&out);

    // The crashes were real: the worker logs show the abort and the restarts happened.
    let logs: String = (0..2)
        .map(|k| {
            std::fs::read_to_string(out.join(format!(".farm/worker-{k}.log"))).unwrap_or_default()
        })
        .collect();
    assert!(logs.contains("failpoint: aborting the process"), "{logs}");
}

#[test]
fn a_malformed_failpoint_setting_stops_the_worker_with_a_message() {
    let o = Command::new(env!("CARGO_BIN_EXE_farm"))
        .args([
            "worker",
            "--coordinator",
            "http://127.0.0.1:9",
            "--give-up-s",
            "1",
        ])
        .env("FARM_FAILPOINTS", "explode=3")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("FARM_FAILPOINTS") && err.contains("unknown fault"),
        "{err}"
    );
}
