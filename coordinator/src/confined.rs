//! A job's local output as the coordinator writes it: every file it reads, renames, writes or
//! deletes is reached from the allowed root's directory handle, one path component at a time,
//! with `O_NOFOLLOW` — so a directory swapped for a symbolic link after admission (or a link
//! planted anywhere below the root) makes the operation fail instead of leading outside, and a
//! shard temporary that is not a regular file is refused. Object-store outputs have no links
//! and go through `farm_dataset::Store` as before.

use std::ffi::CString;
use std::fs::File;
use std::io::Read;
use std::os::fd::{AsRawFd, FromRawFd};
use std::os::unix::ffi::OsStrExt;
use std::path::{Component, Path, PathBuf};

use farm_dataset::DatasetError;

use crate::error::{CoordError, Result};

/// A job's output directory, `rel` below the allowed `root`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Confined {
    root: PathBuf,
    rel: PathBuf,
}

fn io_err(path: String, cause: std::io::Error) -> CoordError {
    CoordError::Dataset(DatasetError::Io { path, cause })
}

/// Opens `name` (one component) under the directory `dir` without following a link there.
fn open_at(dir: &File, name: &std::ffi::OsStr, flags: libc::c_int) -> std::io::Result<File> {
    let c = CString::new(name.as_bytes())
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "nul in a name"))?;
    // SAFETY: `dir` is an open descriptor for the call's duration and `c` a valid C string;
    // the returned descriptor is owned by the File built from it, and by nothing else.
    let fd = unsafe {
        libc::openat(
            dir.as_raw_fd(),
            c.as_ptr(),
            flags | libc::O_NOFOLLOW | libc::O_CLOEXEC,
            0o644 as libc::c_uint,
        )
    };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `fd` was just returned by openat and is owned by no one else.
    Ok(unsafe { File::from_raw_fd(fd) })
}

/// (device, inode) of an open file: which directory a walk reached, whatever its name.
fn identity(f: &File) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    f.metadata().ok().map(|m| (m.dev(), m.ino()))
}

impl Confined {
    /// `out` below `root` (both absolute, `out` normalised at admission).
    pub fn new(root: &Path, out: &Path) -> Option<Self> {
        let rel = out.strip_prefix(root).ok()?;
        rel.components()
            .all(|c| matches!(c, Component::Normal(_)))
            .then(|| Confined {
                root: root.to_path_buf(),
                rel: rel.to_path_buf(),
            })
    }

    fn shown(&self, rel: &str) -> String {
        self.root.join(&self.rel).join(rel).display().to_string()
    }

    /// The directory holding `rel` (relative to the output), opened component by component
    /// from the root without following links; and `rel`'s last component.
    fn parent(&self, rel: &str) -> Result<(File, std::ffi::OsString)> {
        let rel_path = Path::new(rel);
        let mut parts: Vec<&std::ffi::OsStr> = Vec::new();
        for c in self.rel.components().chain(rel_path.components()) {
            match c {
                Component::Normal(p) => parts.push(p),
                _ => {
                    return Err(io_err(
                        self.shown(rel),
                        std::io::Error::new(
                            std::io::ErrorKind::InvalidInput,
                            "expected a plain relative path",
                        ),
                    ))
                }
            }
        }
        let Some(name) = parts.pop() else {
            return Err(io_err(
                self.shown(rel),
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "empty path"),
            ));
        };
        let mut dir =
            File::open(&self.root).map_err(|e| io_err(self.root.display().to_string(), e))?;
        for p in parts {
            dir = open_at(&dir, p, libc::O_RDONLY | libc::O_DIRECTORY).map_err(|e| {
                io_err(
                    self.shown(rel),
                    std::io::Error::new(
                        e.kind(),
                        format!("{e} (opening {:?} without following links)", p),
                    ),
                )
            })?;
        }
        Ok((dir, name.to_os_string()))
    }

    /// The path of `name` inside the opened `dir`, through `/proc/self/fd`: the kernel resolves
    /// the directory from the descriptor, never again from its name.
    fn in_dir(dir: &File, name: &std::ffi::OsStr) -> PathBuf {
        PathBuf::from(format!("/proc/self/fd/{}", dir.as_raw_fd())).join(name)
    }

    /// Size and hex SHA-256 of a regular file, or `None` when there is none; anything else (a
    /// link, a device, a directory) is refused.
    pub fn digest(&self, rel: &str) -> Result<Option<(u64, String)>> {
        let (dir, name) = self.parent(rel)?;
        let mut f = match open_at(&dir, &name, libc::O_RDONLY | libc::O_NONBLOCK) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) if e.raw_os_error() == Some(libc::ELOOP) => {
                return Err(CoordError::request(
                    "result",
                    format!("{}: a symbolic link, not a shard file", self.shown(rel)),
                ))
            }
            Err(e) => return Err(io_err(self.shown(rel), e)),
        };
        let meta = f.metadata().map_err(|e| io_err(self.shown(rel), e))?;
        if !meta.file_type().is_file() {
            return Err(CoordError::request(
                "result",
                format!("{}: not a regular file", self.shown(rel)),
            ));
        }
        let mut bytes = Vec::with_capacity(meta.len() as usize);
        f.read_to_end(&mut bytes)
            .map_err(|e| io_err(self.shown(rel), e))?;
        Ok(Some((
            bytes.len() as u64,
            farm_dataset::integrity::sha256_hex(&bytes),
        )))
    }

    /// Renames `from` over `to` (the same directory) durably: the file's bytes, its new name.
    pub fn rename(&self, from: &str, to: &str) -> Result<()> {
        let (dir, a) = self.parent(from)?;
        let (dir_b, b) = self.parent(to)?;
        if identity(&dir) != identity(&dir_b) {
            return Err(io_err(
                self.shown(to),
                std::io::Error::other("a publication renames within one directory"),
            ));
        }
        let f = open_at(&dir, &a, libc::O_RDONLY).map_err(|e| io_err(self.shown(from), e))?;
        f.sync_all().map_err(|e| io_err(self.shown(from), e))?;
        std::fs::rename(Self::in_dir(&dir, &a), Self::in_dir(&dir, &b))
            .map_err(|e| io_err(self.shown(to), e))?;
        dir.sync_all().map_err(|e| io_err(self.shown(to), e))
    }

    /// Writes `rel` atomically (a temporary beside it, fsync, rename, directory fsync).
    pub fn write(&self, rel: &str, bytes: &[u8]) -> Result<()> {
        let (dir, name) = self.parent(rel)?;
        farm_dataset::atomic::write(&Self::in_dir(&dir, &name), bytes)
            .map_err(|e| io_err(self.shown(rel), e))
    }

    /// Names in the directory `rel` (none when it does not exist).
    pub fn list(&self, rel: &str) -> Result<Vec<String>> {
        let (parent, name) = self.parent(rel)?;
        let dir = match open_at(&parent, &name, libc::O_RDONLY | libc::O_DIRECTORY) {
            Ok(d) => d,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(io_err(self.shown(rel), e)),
        };
        let path = PathBuf::from(format!("/proc/self/fd/{}", dir.as_raw_fd()));
        let mut names = Vec::new();
        for e in std::fs::read_dir(&path).map_err(|e| io_err(self.shown(rel), e))? {
            let e = e.map_err(|e| io_err(self.shown(rel), e))?;
            names.push(e.file_name().to_string_lossy().into_owned());
        }
        names.sort();
        Ok(names)
    }

    /// Removes the file `rel` (a link is removed itself, never followed).
    pub fn delete(&self, rel: &str) -> Result<()> {
        let (dir, name) = self.parent(rel)?;
        std::fs::remove_file(Self::in_dir(&dir, &name)).map_err(|e| io_err(self.shown(rel), e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_swapped_for_a_link_after_admission_leads_nowhere() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("root");
        let outside = dir.path().join("outside");
        std::fs::create_dir_all(root.join("job/train")).unwrap();
        std::fs::create_dir_all(outside.join("train")).unwrap();
        let c = Confined::new(&root, &root.join("job")).unwrap();
        c.write("manifest.json", b"{}").unwrap();
        assert_eq!(
            std::fs::read(root.join("job/manifest.json")).unwrap(),
            b"{}"
        );
        std::fs::write(root.join("job/train/.a.tmp"), b"shard").unwrap();
        assert_eq!(c.digest("train/.a.tmp").unwrap().unwrap().0, 5);
        c.rename("train/.a.tmp", "train/a.mcap").unwrap();
        assert_eq!(c.list("train").unwrap(), vec!["a.mcap".to_string()]);
        // The job directory becomes a link to a directory outside the root.
        std::fs::rename(root.join("job"), dir.path().join("moved")).unwrap();
        std::os::unix::fs::symlink(&outside, root.join("job")).unwrap();
        assert!(c.write("manifest.json", b"{}").is_err());
        assert!(c.write("labels.jsonl", b"x").is_err());
        std::fs::write(outside.join("train/.b.tmp"), b"x").unwrap();
        assert!(c.rename("train/.b.tmp", "train/b.mcap").is_err());
        assert!(c.delete("train/.b.tmp").is_err());
        assert!(c.list("train").is_err());
        assert!(!outside.join("manifest.json").exists());
        assert!(!outside.join("labels.jsonl").exists());
        assert!(outside.join("train/.b.tmp").exists());
    }

    #[test]
    fn a_temporary_that_is_not_a_regular_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("root");
        std::fs::create_dir_all(root.join("job/train")).unwrap();
        let secret = dir.path().join("secret");
        std::fs::write(&secret, b"system file").unwrap();
        std::os::unix::fs::symlink(&secret, root.join("job/train/.s.tmp")).unwrap();
        let c = Confined::new(&root, &root.join("job")).unwrap();
        let e = c.digest("train/.s.tmp").unwrap_err().to_string();
        assert!(e.contains("symbolic link"), "{e}");
        std::fs::create_dir(root.join("job/train/.d.tmp")).unwrap();
        let e = c.digest("train/.d.tmp").unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        assert_eq!(c.digest("train/.none.tmp").unwrap(), None);
        assert!(Confined::new(&root, Path::new("/etc")).is_none());
    }
}
