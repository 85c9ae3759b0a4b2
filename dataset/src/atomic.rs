//! Whole-file replacement that survives a crash or a power cut: the one way every farm writer
//! (label JSONL, contact sheets, shards, manifests, trainer runs and checkpoints, the local store)
//! puts a file under its final name.
//!
//! The bytes go to a hidden temporary beside the destination, then the file is flushed and
//! fsynced, renamed over the destination, and the directory is fsynced. A reader — or the same
//! program after `kill -9` — finds at the destination either the old complete file, the new
//! complete file, or nothing; never a prefix. A temporary left by a killed writer is a hidden
//! `.NAME.tmp-PID-N` file that no reader opens.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes temporaries of one process, so two writers of the same name never share one.
static NEXT: AtomicU64 = AtomicU64::new(0);

/// A file being written; it appears at its destination only on [`AtomicFile::commit`].
/// Dropped uncommitted (an error path), its temporary is removed and the destination untouched.
#[derive(Debug)]
pub struct AtomicFile {
    file: Option<BufWriter<File>>,
    tmp: PathBuf,
    dest: PathBuf,
}

/// A fresh temporary name beside `dest` (whose parent directories are created).
fn temp_beside(dest: &Path) -> std::io::Result<PathBuf> {
    let name = dest.file_name().ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{}: expected a file name", dest.display()),
        )
    })?;
    if let Some(parent) = dest.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(
        ".tmp-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    Ok(dest.with_file_name(tmp_name))
}

impl AtomicFile {
    /// Starts writing `dest`, creating its parent directories.
    pub fn create(dest: &Path) -> std::io::Result<Self> {
        let tmp = temp_beside(dest)?;
        let file = File::create(&tmp)?;
        Ok(AtomicFile {
            file: Some(BufWriter::new(file)),
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    /// Where the file will appear.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Flushes, fsyncs, renames over the destination and fsyncs its directory; returns the
    /// file's length.
    pub fn commit(mut self) -> std::io::Result<u64> {
        let Some(buf) = self.file.take() else {
            return Err(std::io::Error::other("atomic file already committed"));
        };
        let file = buf.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        let len = file.metadata()?.len();
        drop(file);
        if let Err(e) = std::fs::rename(&self.tmp, &self.dest) {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(e);
        }
        sync_dir_of(&self.dest)?;
        Ok(len)
    }

    fn inner(&mut self) -> std::io::Result<&mut BufWriter<File>> {
        self.file
            .as_mut()
            .ok_or_else(|| std::io::Error::other("atomic file already committed"))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner()?.write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.inner()?.write_all(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner()?.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner()?.seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            // Best effort on an error path: the destination was never touched, and a temporary
            // that survives is hidden and ignored by every reader.
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Replaces `dest` with `bytes`, atomically and durably.
pub fn write(dest: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = AtomicFile::create(dest)?;
    f.write_all(bytes)?;
    f.commit().map(|_| ())
}

/// Replaces `dest` with what `write` puts at the path it is given, for libraries that only
/// write to a path (safetensors): the same temporary, fsync, rename and directory fsync.
pub fn write_via(
    dest: &Path,
    write: impl FnOnce(&Path) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = temp_beside(dest)?;
    let done = write(&tmp).and_then(|()| rename(&tmp, dest));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

/// Renames `from` over `to` durably: the file's bytes, then its new name, reach the disk before
/// this returns (a caller commits "published" right after and must not find a hole after a power
/// cut).
pub fn rename(from: &Path, to: &Path) -> std::io::Result<()> {
    File::open(from)?.sync_all()?;
    std::fs::rename(from, to)?;
    sync_dir_of(to)
}

/// fsync of the directory holding `path`, so a rename into it is durable.
fn sync_dir_of(path: &Path) -> std::io::Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => File::open(dir)?.sync_all(),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn replaces_the_destination_only_on_commit() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("sub/a.json");
        write(&dest, b"old").unwrap();
        let mut f = AtomicFile::create(&dest).unwrap();
        f.write_all(b"new, longer").unwrap();
        f.flush().unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"old");
        assert_eq!(f.commit().unwrap(), 11);
        assert_eq!(std::fs::read(&dest).unwrap(), b"new, longer");
        assert_eq!(entries(&dir.path().join("sub")), ["a.json"]);
    }

    #[test]
    fn an_abandoned_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("a.bin");
        write(&dest, b"old").unwrap();
        {
            let mut f = AtomicFile::create(&dest).unwrap();
            f.write_all(&[7; 100_000]).unwrap();
        }
        assert_eq!(std::fs::read(&dest).unwrap(), b"old");
        assert_eq!(entries(dir.path()), ["a.bin"]);
    }

    #[test]
    fn write_via_publishes_what_the_library_wrote_and_nothing_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("m.safetensors");
        write_via(&dest, |p| std::fs::write(p, b"weights")).unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"weights");
        let e = write_via(&dest, |p| {
            std::fs::write(p, b"half")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "disk full");
        assert_eq!(std::fs::read(&dest).unwrap(), b"weights");
        assert_eq!(entries(dir.path()), ["m.safetensors"]);
    }

    #[test]
    fn seeks_like_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("s.bin");
        let mut f = AtomicFile::create(&dest).unwrap();
        f.write_all(b"hello world").unwrap();
        f.seek(SeekFrom::Start(0)).unwrap();
        f.write_all(b"J").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"Jello world");
    }

    #[test]
    fn a_path_without_a_file_name_is_refused() {
        let e = AtomicFile::create(Path::new("/")).unwrap_err();
        assert!(e.to_string().contains("expected a file name"), "{e}");
    }
}
