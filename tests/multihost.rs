//! The cluster layout on one machine: the coordinator and two workers in three network
//! namespaces, each with its own address, started with exactly the arguments and environment
//! variables `deploy/k8s` gives them (read from the manifests; only file paths are moved into a
//! temporary directory). `farm-coordinator` resolves through each namespace's own /etc/hosts,
//! as the Service name does in a cluster.
//!
//! Needs root and `ip` (iproute2), so it is `#[ignore]`d in the default run:
//! `cargo test --test multihost -- --ignored` (`.ci/run` runs it where it can).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use farm_dataset::Manifest;

mod common;
use common::ip;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

struct Cleanup(Vec<String>);

impl Drop for Cleanup {
    fn drop(&mut self) {
        for n in &self.0 {
            let _ = Command::new("ip").args(["netns", "del", n]).status();
            let _ = std::fs::remove_dir_all(format!("/etc/netns/{n}"));
        }
    }
}

/// The first container's `args` and literal `env` values of a manifest.
fn container(path: &str) -> (Vec<String>, BTreeMap<String, String>) {
    let text = std::fs::read_to_string(root().join(path)).unwrap();
    let mut args = Vec::new();
    let mut env = BTreeMap::new();
    let mut section = "";
    let mut pending_name: Option<String> = None;
    for line in text.lines() {
        let t = line.trim();
        if t == "args:" {
            section = "args";
            continue;
        }
        if t == "env:" {
            section = "env";
            continue;
        }
        if t.starts_with('#') {
            continue; // a YAML comment inside a list
        }
        match section {
            "args" => match t.strip_prefix("- ") {
                Some(a) => args.push(a.trim_matches('"').to_string()),
                None => section = "",
            },
            "env" => {
                if let Some(n) = t.strip_prefix("- name: ") {
                    pending_name = Some(n.to_string());
                } else if let Some(v) = t.strip_prefix("value: ") {
                    if let Some(n) = pending_name.take() {
                        env.insert(n, v.trim_matches('"').to_string());
                    }
                } else if t.starts_with("valueFrom:")
                    || t.starts_with("secretKeyRef:")
                    || t.starts_with("name:")
                    || t.starts_with("key:")
                {
                    if let Some(n) = pending_name.take() {
                        env.insert(n, "<secret>".into());
                    }
                } else if !t.is_empty() && !line.starts_with("            ") {
                    section = "";
                }
            }
            _ => {}
        }
    }
    (args, env)
}

fn spawn(
    ns: &str,
    args: &[String],
    env: &BTreeMap<String, String>,
    token: &str,
    log: &Path,
) -> Child {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns, env!("CARGO_BIN_EXE_farm")])
        .args(args);
    for (k, v) in env {
        c.env(k, if v == "<secret>" { token } else { v });
    }
    c.stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap()
}

#[test]
#[ignore = "needs root and iproute2: cargo test --test multihost -- --ignored"]
fn coordinator_and_workers_on_their_own_addresses_as_the_manifests_run_them() {
    let dir = tempfile::tempdir().unwrap();
    let tmp = dir.path();
    let tag = std::process::id() % 10_000;
    let (nc, n1, n2) = (
        format!("fmc{tag}"),
        format!("fm1{tag}"),
        format!("fm2{tag}"),
    );
    let _cleanup = Cleanup(vec![nc.clone(), n1.clone(), n2.clone()]);
    for n in [&nc, &n1, &n2] {
        ip(&["netns", "add", n]);
        ip(&["-n", n, "link", "set", "lo", "up"]);
    }
    for (k, w) in [(1, &n1), (2, &n2)] {
        let (a, b) = (format!("fmc{k}{tag}"), format!("fmw{k}{tag}"));
        ip(&["link", "add", &a, "type", "veth", "peer", "name", &b]);
        ip(&["link", "set", &a, "netns", &nc]);
        ip(&["link", "set", &b, "netns", w]);
        ip(&[
            "-n",
            &nc,
            "addr",
            "add",
            &format!("10.78.{k}.1/24"),
            "dev",
            &a,
        ]);
        ip(&[
            "-n",
            w,
            "addr",
            "add",
            &format!("10.78.{k}.2/24"),
            "dev",
            &b,
        ]);
        ip(&["-n", &nc, "link", "set", &a, "up"]);
        ip(&["-n", w, "link", "set", &b, "up"]);
        // The Service name, resolved by the namespace's own hosts file (ip netns exec mounts it).
        std::fs::create_dir_all(format!("/etc/netns/{w}")).unwrap();
        std::fs::write(
            format!("/etc/netns/{w}/hosts"),
            format!("10.78.{k}.1 farm-coordinator\n127.0.0.1 localhost\n"),
        )
        .unwrap();
    }
    std::fs::create_dir_all(format!("/etc/netns/{nc}")).unwrap();
    std::fs::write(
        format!("/etc/netns/{nc}/hosts"),
        "127.0.0.1 farm-coordinator localhost\n",
    )
    .unwrap();

    let (operator, token) = ("multihost-operator-token", "multihost-worker-token");
    let token_dir = tmp.join("token");
    std::fs::create_dir_all(&token_dir).unwrap();
    std::fs::write(token_dir.join("operator"), operator).unwrap();
    std::fs::write(token_dir.join("worker"), token).unwrap();
    let data = tmp.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let moved = |a: &str| -> String {
        a.replace("/var/lib/farm/state", tmp.join("state").to_str().unwrap())
            .replace("/etc/farm/token", token_dir.to_str().unwrap())
            .replace(
                "--allow-out=/data",
                &format!("--allow-out={}", data.display()),
            )
            .replace(
                "/etc/farm/job/job.toml",
                tmp.join("job.toml").to_str().unwrap(),
            )
    };
    // The job: small, on the "shared volume".
    let out = data.join("datasets/smoke");
    std::fs::write(
        tmp.join("job.toml"),
        format!("out = {:?}\npreset = \"smoke\"\nseed = 4\n[shards]\nscenarios_per_shard = 4\n[tasks]\nscenes_per_task = 2\n", out.display().to_string()),
    )
    .unwrap();

    let (cargs, cenv) = container("deploy/k8s/base/coordinator-statefulset.yaml");
    assert_eq!(
        cargs.first().map(String::as_str),
        Some("coordinator"),
        "{cargs:?}"
    );
    assert!(
        cargs.iter().any(|a| a == "--listen=0.0.0.0:7070"),
        "{cargs:?}"
    );
    let cargs: Vec<String> = cargs.iter().map(|a| moved(a)).collect();
    let mut coord = spawn(&nc, &cargs, &cenv, token, &tmp.join("coordinator.log"));

    let (sargs, senv) = container("deploy/k8s/base/submit-job.yaml");
    let sargs: Vec<String> = sargs.iter().map(|a| moved(a)).collect();
    let started = Instant::now();
    loop {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &n1, env!("CARGO_BIN_EXE_farm")])
            .args(&sargs);
        for (k, v) in &senv {
            c.env(k, if v == "<secret>" { operator } else { v });
        }
        let o = c.output().unwrap();
        if o.status.success() {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "submit: {}\ncoordinator: {}",
            String::from_utf8_lossy(&o.stderr),
            std::fs::read_to_string(tmp.join("coordinator.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(300));
    }

    let (wargs, wenv) = container("deploy/k8s/base/worker-deployment.yaml");
    assert!(
        wargs
            .iter()
            .any(|a| a == "--coordinator=http://farm-coordinator:7070"),
        "{wargs:?}"
    );
    assert_eq!(
        wenv.get("FARM_WORKER_TOKEN").map(String::as_str),
        Some("<secret>"),
        "{wenv:?}"
    );
    let mut workers: Vec<Child> = [&n1, &n2]
        .iter()
        .enumerate()
        .map(|(k, ns)| {
            spawn(
                ns,
                &wargs,
                &wenv,
                token,
                &tmp.join(format!("worker{k}.log")),
            )
        })
        .collect();
    while !out.join("manifest.json").exists() {
        assert!(
            started.elapsed() < Duration::from_secs(180),
            "job did not finish"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    for c in workers.iter_mut().chain(std::iter::once(&mut coord)) {
        let _ = c.kill();
        let _ = c.wait();
    }
    // Both workers did work, each over its own link.
    for k in 0..2 {
        let log = std::fs::read_to_string(tmp.join(format!("worker{k}.log"))).unwrap();
        assert!(
            log.contains("task completed"),
            "worker {k} did nothing:\n{log}"
        );
    }
    let m = Manifest::read(&out).unwrap();
    let reference = common::reference(tmp, "smoke", 4, 4);
    assert_eq!(common::shas(&m), common::shas(&reference));
}
