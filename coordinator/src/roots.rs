//! Where jobs may write: the output roots a coordinator was started with (`--allow-out`). A
//! job's `out` arrives over the network; it is normalised (made absolute, `.` and `..` resolved,
//! symbolic links of the part that exists followed) and must fall under one of the roots, or
//! the submission is refused naming `out`.

use std::path::{Component, Path, PathBuf};

use farm_dataset::Location;

use crate::error::{CoordError, Result};

/// The allowed output roots.
#[derive(Debug, Clone, Default)]
pub struct AllowedRoots {
    roots: Vec<Location>,
}

impl AllowedRoots {
    /// Roots as given on the command line (local ones normalised against the current
    /// directory now, so a later `chdir` changes nothing).
    pub fn new(roots: &[Location]) -> Result<Self> {
        let cwd = std::env::current_dir()
            .map_err(|e| CoordError::Server(format!("current directory: {e}")))?;
        Ok(AllowedRoots {
            roots: roots.iter().map(|r| normalise(r, &cwd)).collect(),
        })
    }

    /// True when no root was given (every submission is refused).
    pub fn is_empty(&self) -> bool {
        self.roots.is_empty()
    }

    /// `out` normalised, when it falls under a root.
    pub fn admit(&self, out: &Location) -> Result<Location> {
        let cwd = std::env::current_dir()
            .map_err(|e| CoordError::Server(format!("current directory: {e}")))?;
        let norm = normalise(out, &cwd);
        if self.roots.iter().any(|r| under(&norm, r)) {
            return Ok(norm);
        }
        let shown: Vec<String> = self.roots.iter().map(|r| r.to_string()).collect();
        Err(CoordError::Spec {
            path: "<request>".into(),
            field: "out".into(),
            message: if shown.is_empty() {
                format!("{out}: this coordinator accepts no output (start it with --allow-out DIR|s3://bucket/prefix)")
            } else {
                format!(
                    "{out} (as {norm}) is outside the allowed output roots: {}",
                    shown.join(", ")
                )
            },
        })
    }
}

impl AllowedRoots {
    /// The allowed root an admitted local `out` lies under, as a [`Confined`] output (`None`
    /// for object storage, or an output under no root).
    pub fn confine(&self, out: &Location) -> Option<crate::confined::Confined> {
        let Location::Local(o) = out else {
            return None;
        };
        self.roots.iter().find_map(|r| match r {
            Location::Local(root) if o.starts_with(root) => crate::confined::Confined::new(root, o),
            _ => None,
        })
    }
}

/// A local path made absolute with `.`/`..` resolved lexically, then the longest existing
/// prefix replaced by its canonical form (so a symbolic link cannot lead out of a root).
fn normalise_path(p: &Path, cwd: &Path) -> PathBuf {
    let abs = if p.is_absolute() {
        p.to_path_buf()
    } else {
        cwd.join(p)
    };
    let mut lexical = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                lexical.pop();
            }
            Component::CurDir => {}
            other => lexical.push(other.as_os_str()),
        }
    }
    let mut existing = lexical.clone();
    let mut rest = Vec::new();
    loop {
        if let Ok(canon) = std::fs::canonicalize(&existing) {
            let mut out = canon;
            for part in rest.iter().rev() {
                out.push(part);
            }
            return out;
        }
        match (
            existing.file_name().map(|n| n.to_os_string()),
            existing.parent(),
        ) {
            (Some(name), Some(parent)) => {
                rest.push(name);
                existing = parent.to_path_buf();
            }
            _ => return lexical,
        }
    }
}

fn normalise(l: &Location, cwd: &Path) -> Location {
    match l {
        Location::Local(p) => Location::Local(normalise_path(p, cwd)),
        other => other.clone(),
    }
}

/// True when `out` is `root` or below it (whole path components / key segments only).
fn under(out: &Location, root: &Location) -> bool {
    match (out, root) {
        (Location::Local(o), Location::Local(r)) => o.starts_with(r),
        (
            Location::Object {
                scheme: s1,
                bucket: b1,
                prefix: p1,
            },
            Location::Object {
                scheme: s2,
                bucket: b2,
                prefix: p2,
            },
        ) => {
            s1 == s2
                && b1 == b2
                && (p2.is_empty()
                    || p1 == p2
                    || p1
                        .strip_prefix(p2.as_str())
                        .is_some_and(|r| r.starts_with('/')))
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loc(s: &str) -> Location {
        Location::parse(s).unwrap()
    }

    #[test]
    fn outputs_must_fall_under_a_root_after_normalisation() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("data");
        std::fs::create_dir_all(&root).unwrap();
        let outside = dir.path().join("elsewhere");
        std::fs::create_dir_all(&outside).unwrap();
        std::os::unix::fs::symlink(&outside, root.join("link")).unwrap();
        let roots =
            AllowedRoots::new(&[Location::Local(root.clone()), loc("s3://bucket/datasets")])
                .unwrap();
        let ok = |p: &Path| roots.admit(&Location::Local(p.to_path_buf()));
        assert!(ok(&root.join("job-1")).is_ok());
        assert!(ok(&root.join("a/b/../c")).is_ok());
        assert!(ok(&root).is_ok());
        for bad in [
            root.join("../elsewhere"),
            root.join("link/job"),
            dir.path().join("data-evil"),
            PathBuf::from("/etc"),
        ] {
            let e = ok(&bad).unwrap_err().to_string();
            assert!(e.contains("out") && e.contains("outside"), "{bad:?}: {e}");
        }
        assert!(roots.admit(&loc("s3://bucket/datasets/j1")).is_ok());
        assert!(roots.admit(&loc("s3://bucket/datasets")).is_ok());
        for bad in [
            "s3://bucket/datasets-evil/x",
            "s3://other/datasets/x",
            "gs://bucket/datasets/x",
            "s3://bucket/x",
        ] {
            assert!(roots.admit(&loc(bad)).is_err(), "{bad}");
        }
        let none = AllowedRoots::new(&[]).unwrap();
        let e = none.admit(&Location::Local(root)).unwrap_err().to_string();
        assert!(e.contains("--allow-out"), "{e}");
    }
}
