//! ARCHITECTURE.md stays true: every path it names exists, and every module under a crate's
//! `src/` is named in it (a new module is documented in the same change that adds it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Backticked words of the page that look like repository paths.
fn named_paths(text: &str) -> BTreeSet<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|w| {
            !w.contains(' ') && !w.contains("://") && !w.starts_with('/') && w.contains('/')
        })
        .filter(|w| {
            let first = w.split('/').next().unwrap_or("");
            root().join(first).is_dir() || w.ends_with(".rs")
        })
        .map(str::to_string)
        .collect()
}

fn modules(dir: &Path, out: &mut Vec<String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            modules(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let rel = path.strip_prefix(root()).unwrap().display().to_string();
            out.push(rel);
        }
    }
}

#[test]
fn every_path_architecture_names_exists() {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let named = named_paths(&text);
    assert!(named.len() > 50, "only {} paths found", named.len());
    let missing: Vec<&String> = named
        .iter()
        .filter(|p| !root().join(p.trim_end_matches('/')).exists())
        .collect();
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names missing paths: {missing:?}"
    );
}

#[test]
fn every_module_is_named_in_architecture() {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let named = named_paths(&text);
    let mut all = Vec::new();
    for krate in [
        "src",
        "schemas",
        "dataset",
        "plan",
        "rpc",
        "worker",
        "agent",
        "coordinator",
        "trainer",
        "python",
        "lab",
    ] {
        let src = if krate == "src" {
            root().join("src")
        } else {
            root().join(krate).join("src")
        };
        modules(&src, &mut all);
    }
    assert!(all.len() > 80, "only {} modules found", all.len());
    let unnamed: Vec<&String> = all
        .iter()
        .filter(|m| !m.ends_with("/lib.rs") && !named.contains(*m))
        .collect();
    assert!(
        unnamed.is_empty(),
        "modules ARCHITECTURE.md does not name: {unnamed:?}"
    );
}
