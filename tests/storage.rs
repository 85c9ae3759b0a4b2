//! Storage faults, for real: the dataset's output is a small tmpfs that fills up mid-job. Shard
//! attempts fail and are retried; nothing partial is ever under a final name; the failures are
//! recognised as the machine's (ENOSPC), so with `max_failures = 2` nothing is quarantined
//! however long the outage; once the space returns (the tmpfs is grown) the same job finishes
//! with exactly the reference dataset.
//!
//! Needs root (mount), so it is `#[ignore]`d in the default run:
//! `cargo test --test storage -- --ignored`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use farm_dataset::Manifest;

mod common;
use common::final_names_are_valid;

fn mount(args: &[&str]) {
    let o = Command::new("mount")
        .args(args)
        .output()
        .expect("run mount");
    assert!(
        o.status.success(),
        "mount {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

struct Unmount(std::path::PathBuf);

impl Drop for Unmount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
#[ignore = "needs root (mount): cargo test --test storage -- --ignored"]
fn a_full_disk_fails_attempts_publishes_nothing_partial_and_the_job_finishes_when_space_returns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    // The train split's directory is a 3 MiB tmpfs: room for a shard or two of its ≈ 40 MB (the
    // job's state and logs, in `<out>/.farm`, stay on the real disk).
    let train = out.join("train");
    std::fs::create_dir_all(&train).unwrap();
    mount(&[
        "-t",
        "tmpfs",
        "-o",
        "size=3m",
        "tmpfs",
        train.to_str().unwrap(),
    ]);
    let _unmount = Unmount(train.clone());
    let job = dir.path().join("job.toml");
    std::fs::write(
        &job,
        format!(
            "out = {:?}\npreset = \"demo\"\nseed = 2\n[shards]\nscenarios_per_shard = 8\n[tasks]\nscenes_per_task = 2\nmax_failures = 2\n",
            out.display().to_string()
        ),
    )
    .unwrap();
    let coord = Command::new(env!("CARGO_BIN_EXE_farm"))
        .args(["local", "--job", job.to_str().unwrap(), "--workers", "2"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until shard attempts fail for want of space.
    let log = out.join(".farm");
    let started = Instant::now();
    let failing = || {
        std::fs::read_dir(&log)
            .into_iter()
            .flatten()
            .flatten()
            .any(|e| {
                let p = e.path();
                p.extension().is_some_and(|x| x == "log")
                    && std::fs::File::open(&p)
                        .map(|f| {
                            BufReader::new(f)
                                .lines()
                                .map_while(Result::ok)
                                .any(|l| l.contains("task failed"))
                        })
                        .unwrap_or(false)
            })
    };
    while !failing() {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the disk never filled"
        );
        final_names_are_valid(&out);
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!out.join("manifest.json").exists());
    for _ in 0..20 {
        final_names_are_valid(&out);
        std::thread::sleep(Duration::from_millis(100));
    }
    // Space returns.
    mount(&["-o", "remount,size=512m", train.to_str().unwrap()]);
    let o = coord.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{text}");
    final_names_are_valid(&out);
    assert!(
        text.contains("retried without counting"),
        "the coordinator saw environmental failures: {text}"
    );
    let m = Manifest::read(&out).unwrap();
    assert!(m.quarantined.is_empty(), "{:?}", m.quarantined);
    let reference = common::reference(dir.path(), "demo", 2, 8);
    assert_eq!(common::shas(&m), common::shas(&reference));
}
