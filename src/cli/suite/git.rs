//! What git says of the checkout a suite runs in: its commit and whether it has uncommitted
//! changes, with their digest.

use std::path::{Path, PathBuf};
use std::process::Command;

use sha2::{Digest, Sha256};

/// Paths whose changes do not change what a suite measures: the results documents themselves
/// and prose (`farm suite render` rewrites both between runs of a whole set).
const OUTPUTS: [&str; 2] = [":(top,exclude)results", ":(top,exclude,glob)**/*.md"];

/// The checkout a suite ran in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(in crate::cli) struct Tree {
    /// `HEAD`'s 12-digit name, `-dirty` appended when there are changes; `unknown` outside a
    /// checkout.
    pub(super) commit: String,
    /// Tracked changes and untracked files, outputs excepted.
    pub(super) changed: Vec<String>,
    /// The sha256 of those changes (the diff against `HEAD`, then each untracked file's path
    /// and bytes); `None` on a clean tree.
    pub(super) diff_sha256: Option<String>,
}

fn git(dir: &Path, args: &[&str]) -> Option<Vec<u8>> {
    let o = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()?;
    o.status.success().then_some(o.stdout)
}

fn top(dir: &Path) -> Option<PathBuf> {
    let out = git(dir, &["rev-parse", "--show-toplevel"])?;
    let s = String::from_utf8(out).ok()?;
    Some(PathBuf::from(s.trim_end()))
}

/// The checkout that holds `dir`, with its state now.
pub(super) fn tree(dir: &Path) -> Tree {
    let unknown = Tree {
        commit: "unknown".into(),
        changed: Vec::new(),
        diff_sha256: None,
    };
    let Some(top) = top(dir) else {
        return unknown;
    };
    let Some(head) = git(&top, &["rev-parse", "--short=12", "HEAD"]) else {
        return unknown;
    };
    let head = String::from_utf8_lossy(&head).trim().to_string();
    let mut status = vec![
        "status",
        "--porcelain=v1",
        "-z",
        "--untracked-files=all",
        "--",
    ];
    status.extend(OUTPUTS);
    let Some(listing) = git(&top, &status) else {
        return unknown;
    };
    let mut changed = Vec::new();
    let mut untracked = Vec::new();
    // `XY PATH`, NUL-terminated; a rename's entry is followed by its old path.
    let mut entries = listing.split(|&b| b == 0);
    while let Some(e) = entries.next() {
        if e.len() < 4 {
            continue;
        }
        let path = String::from_utf8_lossy(&e[3..]).to_string();
        if e.starts_with(b"??") {
            untracked.push(path.clone());
        }
        if matches!(e[0], b'R' | b'C') || matches!(e[1], b'R' | b'C') {
            entries.next();
        }
        changed.push(path);
    }
    if changed.is_empty() {
        return Tree {
            commit: head,
            changed,
            diff_sha256: None,
        };
    }
    let mut h = Sha256::new();
    let mut diff = vec!["diff", "--binary", "HEAD", "--"];
    diff.extend(OUTPUTS);
    // Should the diff fail, the status listing stands in: still a digest that moves with
    // the changed set, never the empty digest of a clean tree.
    h.update(git(&top, &diff).unwrap_or_else(|| listing.clone()));
    untracked.sort();
    for p in &untracked {
        h.update(p.as_bytes());
        h.update([0]);
        // A path that cannot be read as a file (a nested repository) is hashed by name.
        h.update(std::fs::read(top.join(p)).unwrap_or_default());
    }
    Tree {
        commit: format!("{head}-dirty"),
        changed,
        diff_sha256: Some(hex(&h.finalize())),
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
