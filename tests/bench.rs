//! `farm bench` runs the lab's harnesses from the product binary: each stage here runs small
//! and reports what docs/benchmarks.md records (this checks the harness works, not its speed).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{farm_ok, text};

fn report(args: &[&str]) -> serde_json::Value {
    let o = farm_ok(args);
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}\n{}", text(&o)))
}

#[test]
fn farm_bench_runs_the_lab_harnesses() {
    let physics = report(&[
        "bench",
        "physics",
        "--scenes",
        "1",
        "--targets",
        "1",
        "--json",
    ]);
    assert_eq!(physics["jenga_scenes"], 1, "{physics}");
    assert!(
        physics["deletion_per_s"].as_f64().unwrap() > 0.0,
        "{physics}"
    );
    let coordinator = report(&[
        "bench",
        "coordinator",
        "--sim-workers",
        "4",
        "--connections",
        "2",
        "--tasks",
        "40",
    ]);
    assert_eq!(coordinator["round_trips"], 40, "{coordinator}");
    assert!(coordinator["round_trips_per_s"].as_f64().unwrap() > 0.0);
}
