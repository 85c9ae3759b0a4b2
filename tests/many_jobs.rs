//! One coordinator, many jobs, as an operator runs it: `farm coordinator` with two tokens and
//! an allowed output root, three real `farm worker` processes, four jobs submitted back to back
//! with `farm submit` (two presets, four seeds), one of them cancelled half-way. Each finished
//! dataset must be byte-identical to the same job run alone, with nothing quarantined and no
//! lease expired.
//!
//! The interleaving that used to corrupt a job is forced, not waited for: a `delay` failpoint
//! holds job 1's first label task for seconds, so job 2's first task completes while job 1's
//! is still leased — under protocol 1 both leases had the same id, and job 1 took job 2's
//! result as its own.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};
use std::time::{Duration, Instant};

use farm_dataset::Manifest;

mod common;
use common::{final_names_are_valid, scrape, shas, text};

const OPERATOR: &str = "many-jobs-operator";
const WORKER: &str = "many-jobs-worker";

/// The four jobs: (seed, preset, extra TOML). Small tasks so every job has several of each.
const JOBS: [(u64, &str, &str); 4] = [
    (11, "smoke", ""),
    (22, "smoke", ""),
    (33, "demo", "[generation]\ntower = { params = [2, 3], scenes_per_param = 2 }\nclutter = { params = [3], scenes_per_param = 2 }\njenga = { params = [5], scenes_per_param = 2 }\n"),
    (44, "demo", ""),
];

fn write_job(dir: &Path, k: usize, out: &Path) -> PathBuf {
    let (seed, preset, extra) = JOBS[k];
    let body = format!(
        "preset = \"{preset}\"\nseed = {seed}\n[shards]\nscenarios_per_shard = 4\n[tasks]\nscenes_per_task = 2\n{extra}"
    );
    common::job_toml(dir, &format!("job-{k}"), out, &body)
}

/// Reads `prefix ADDR` from a child's stderr.
fn read_addr(lines: &mut impl Iterator<Item = String>, prefix: &str) -> String {
    for line in lines.by_ref() {
        if let Some(rest) = line.split(prefix).nth(1) {
            return rest.trim().trim_end_matches("/metrics").to_string();
        }
    }
    panic!("no `{prefix}` line");
}

fn metric(text: &str, name: &str) -> u64 {
    common::metric(text, name).unwrap_or(0)
}

fn status(endpoint: &str, job: Option<u64>) -> Output {
    common::status_with(endpoint, job, OPERATOR, WORKER)
}

fn state_of(endpoint: &str, job: u64) -> String {
    let t = text(&status(endpoint, Some(job)));
    t.split_once(": ")
        .and_then(|(_, r)| r.split_whitespace().next())
        .unwrap_or_default()
        .to_string()
}

struct Kill(Vec<Child>);

impl Drop for Kill {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[test]
fn jobs_submitted_together_each_equal_the_job_run_alone_and_a_cancel_touches_only_its_job() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    std::fs::create_dir_all(&root).unwrap();

    // Each job alone, as the reference.
    let mut refs = Vec::new();
    for k in 0..3 {
        let out = root.join(format!("alone-{k}"));
        let job = write_job(dir.path(), k, &out);
        let o = common::farm_with_tokens(OPERATOR, WORKER)
            .args(["local", "--job", job.to_str().unwrap(), "--workers", "2"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        refs.push(Manifest::read(&out).unwrap());
    }

    let mut coord = common::farm_with_tokens(OPERATOR, WORKER)
        .args([
            "coordinator",
            "--listen",
            "127.0.0.1:0",
            "--metrics",
            "127.0.0.1:0",
        ])
        .args(["--allow-out", root.to_str().unwrap(), "--state"])
        .arg(dir.path().join("state"))
        .env("RUST_LOG", "warn")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(coord.stderr.take().unwrap())
        .lines()
        .map_while(Result::ok);
    let endpoint = format!("http://{}", read_addr(&mut lines, "listening on "));
    let metrics = read_addr(&mut lines, "metrics on ");
    // Keep draining the coordinator's log so it never blocks on a full pipe.
    std::thread::spawn(move || lines.for_each(drop));
    let mut children = Kill(vec![coord]);

    // An output outside the allowed root is refused naming `out`, before any work.
    let evil = write_job(dir.path(), 0, &dir.path().join("outside"));
    let o = common::farm_with_tokens(OPERATOR, WORKER)
        .args(["submit", evil.to_str().unwrap(), "--coordinator", &endpoint])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("out") && text(&o).contains("outside"),
        "{}",
        text(&o)
    );
    // A job too large for this coordinator is refused by it, naming the field, and it keeps
    // serving (the spec itself parses: the bound is the coordinator's, not the file's).
    let huge = dir.path().join("huge.toml");
    std::fs::write(
        &huge,
        format!(
            "out = {:?}\npreset = \"smoke\"\n[generation]\ntower = {{ params = [1], scenes_per_param = 4000000000 }}\n",
            root.join("huge").display().to_string()
        ),
    )
    .unwrap();
    let o = common::farm_with_tokens(OPERATOR, WORKER)
        .args(["submit", huge.to_str().unwrap(), "--coordinator", &endpoint])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("generation") && text(&o).contains("scenes asked for"),
        "{}",
        text(&o)
    );
    // A worker's token cannot submit.
    let o = common::farm_with_tokens(OPERATOR, WORKER)
        .env("FARM_OPERATOR_TOKEN", WORKER)
        .args(["submit", evil.to_str().unwrap(), "--coordinator", &endpoint])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(text(&o).contains("operator token"), "{}", text(&o));

    for k in 0..3 {
        children.0.push(
            common::farm_with_tokens(OPERATOR, WORKER)
                .args([
                    "worker",
                    "--coordinator",
                    &endpoint,
                    "--name",
                    &format!("w{k}"),
                ])
                // Job 1's first label task (scenes 0..2 of seed 11) waits 4 s before it runs.
                .env("FARM_FAILPOINTS", "delay=11/0/4000")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        );
    }
    let outs: Vec<PathBuf> = (0..4).map(|k| root.join(format!("together-{k}"))).collect();
    for (k, out) in outs.iter().enumerate() {
        let job = write_job(dir.path(), k, out);
        let o = common::farm_with_tokens(OPERATOR, WORKER)
            .args(["submit", job.to_str().unwrap(), "--coordinator", &endpoint])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        assert!(
            text(&o).contains(&format!("job {} submitted", k + 1)),
            "{}",
            text(&o)
        );
    }

    // Cancel job 4 half-way: once some of its label tasks are done.
    let started = Instant::now();
    loop {
        let t = text(&status(&endpoint, Some(4)));
        let done: u64 = t
            .lines()
            .find(|l| l.trim_start().starts_with("label"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|d| d.split('/').next())
            .and_then(|d| d.parse().ok())
            .unwrap_or(0);
        if done >= 1 {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(120), "{t}");
        std::thread::sleep(Duration::from_millis(100));
    }
    let o = common::farm_with_tokens(OPERATOR, WORKER)
        .args(["cancel", "4", "--coordinator", &endpoint])
        .output()
        .unwrap();
    assert!(text(&o).contains("job 4 cancelled"), "{}", text(&o));

    // The others finish, each `farm status --watch` exiting 0.
    for job in 1..=3u64 {
        let o = common::farm_with_tokens(OPERATOR, WORKER)
            .args([
                "status",
                &job.to_string(),
                "--watch",
                "--coordinator",
                &endpoint,
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "job {job}: {}", text(&o));
        assert_eq!(state_of(&endpoint, job), "finished");
    }
    assert_eq!(state_of(&endpoint, 4), "cancelled");
    let o = common::farm_with_tokens(OPERATOR, WORKER)
        .args(["status", "4", "--watch", "--coordinator", &endpoint])
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "a cancelled job's watch fails: {}",
        text(&o)
    );
    let list = text(&status(&endpoint, None));
    for (job, state) in [
        (1, "finished"),
        (2, "finished"),
        (3, "finished"),
        (4, "cancelled"),
    ] {
        assert!(
            list.lines()
                .any(|l| l.contains(&format!("job {job:>4}")) && l.contains(state)),
            "{list}"
        );
    }

    for k in 0..3 {
        let m = Manifest::read(&outs[k]).unwrap();
        assert!(
            m.quarantined.is_empty(),
            "job {}: {:?}",
            k + 1,
            m.quarantined
        );
        assert_eq!(
            shas(&m),
            shas(&refs[k]),
            "job {} differs from the same job run alone",
            k + 1
        );
        assert_eq!(m.total_scenarios, refs[k].total_scenarios);
        final_names_are_valid(&outs[k]);
    }
    assert!(
        Manifest::read(&outs[3]).is_err(),
        "a cancelled job publishes no manifest"
    );
    let m = scrape(&metrics);
    assert_eq!(metric(&m, "farm_leases_expired_total"), 0, "{m}");
    assert_eq!(metric(&m, "farm_tasks_quarantined_total"), 0, "{m}");
    assert!(metric(&m, "farm_completions_total") > 20, "{m}");
}
