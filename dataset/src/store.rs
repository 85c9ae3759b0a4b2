//! Where a dataset lives: a local directory or an object-store prefix (`s3://bucket/prefix`,
//! `gs://bucket/prefix`), and the few blocking operations the farm needs on it — whole-file
//! reads and writes, size, rename, delete, a one-level listing.
//!
//! Publishing keeps one rule on both: a final name only ever holds a complete file. Locally that
//! is temporary + fsync + rename(2). On object storage a PUT and a server-side copy are atomic (a
//! reader sees no object, the old one or the whole new one), so temporary key + copy + delete
//! gives the same rule; listings are strongly consistent on S3 and GCS.
//!
//! Credentials and endpoints come from the standard environment variables (`AWS_*` for S3:
//! `AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_REGION`, `AWS_ENDPOINT_URL`,
//! `AWS_ALLOW_HTTP`; `GOOGLE_*` for GCS: `GOOGLE_SERVICE_ACCOUNT`, ...), as the clouds' own tools
//! read them. The calls run on one small shared tokio runtime and are waited for on the calling
//! thread, so they work from plain threads and from inside another runtime alike.

use std::fmt;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use object_store::path::Path as Key;
use object_store::{ObjectStore, ObjectStoreExt, PutPayload};

use crate::atomic;
use crate::error::{DatasetError, Result};

/// An object-store flavour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scheme {
    /// Amazon S3 and S3-compatible servers (MinIO, Ceph, moto).
    S3,
    /// Google Cloud Storage.
    Gs,
}

impl Scheme {
    fn as_str(self) -> &'static str {
        match self {
            Scheme::S3 => "s3",
            Scheme::Gs => "gs",
        }
    }
}

/// A dataset root, or a file under one: parsed, not opened.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Location {
    /// A local (or mounted) path.
    Local(PathBuf),
    /// A key prefix in a bucket (no leading or trailing `/`; empty for the bucket's root).
    Object {
        /// S3 or GCS.
        scheme: Scheme,
        /// The bucket.
        bucket: String,
        /// The key prefix.
        prefix: String,
    },
}

impl Location {
    /// Parses `s3://bucket/prefix`, `gs://bucket/prefix`, `file:///path` or a plain path.
    pub fn parse(s: &str) -> Result<Location> {
        let bad = |message: String| DatasetError::Location {
            location: s.to_string(),
            message,
        };
        let Some((scheme, rest)) = s.split_once("://") else {
            if s.is_empty() {
                return Err(bad("expected a path or an s3:// / gs:// URL".into()));
            }
            return Ok(Location::Local(PathBuf::from(s)));
        };
        let scheme = match scheme {
            "s3" => Scheme::S3,
            "gs" => Scheme::Gs,
            "file" if rest.starts_with('/') => return Ok(Location::Local(PathBuf::from(rest))),
            "file" => return Err(bad("expected file:///absolute/path".into())),
            other => {
                return Err(bad(format!(
                    "unsupported scheme {other:?}: expected a local path, s3://bucket/prefix or gs://bucket/prefix"
                )))
            }
        };
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        let bucket_ok = !bucket.is_empty()
            && bucket.len() <= 222
            && bucket
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || "-._".contains(c));
        if !bucket_ok {
            return Err(bad(format!(
                "bucket {bucket:?}: expected lowercase letters, digits, '-', '.' or '_'"
            )));
        }
        let prefix = prefix.trim_end_matches('/');
        if !prefix.is_empty() {
            check_key(prefix).map_err(bad)?;
        }
        Ok(Location::Object {
            scheme,
            bucket: bucket.to_string(),
            prefix: prefix.to_string(),
        })
    }

    /// The local path, when it is one.
    pub fn as_local(&self) -> Option<&Path> {
        match self {
            Location::Local(p) => Some(p),
            Location::Object { .. } => None,
        }
    }

    /// A file or folder under this one (`rel` uses `/`).
    pub fn join(&self, rel: &str) -> Location {
        match self {
            Location::Local(p) => Location::Local(p.join(rel)),
            Location::Object {
                scheme,
                bucket,
                prefix,
            } => Location::Object {
                scheme: *scheme,
                bucket: bucket.clone(),
                prefix: join_key(prefix, rel),
            },
        }
    }

    /// The folder holding this file, and the file's name.
    pub fn split_last(&self) -> Option<(Location, String)> {
        match self {
            Location::Local(p) => {
                let name = p.file_name()?.to_string_lossy().into_owned();
                let parent = p.parent().unwrap_or(Path::new("")).to_path_buf();
                Some((Location::Local(parent), name))
            }
            Location::Object {
                scheme,
                bucket,
                prefix,
            } => {
                if prefix.is_empty() {
                    return None;
                }
                let (dir, name) = prefix.rsplit_once('/').unwrap_or(("", prefix));
                Some((
                    Location::Object {
                        scheme: *scheme,
                        bucket: bucket.clone(),
                        prefix: dir.to_string(),
                    },
                    name.to_string(),
                ))
            }
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Local(p) => write!(f, "{}", p.display()),
            Location::Object {
                scheme,
                bucket,
                prefix,
            } if prefix.is_empty() => write!(f, "{}://{bucket}", scheme.as_str()),
            Location::Object {
                scheme,
                bucket,
                prefix,
            } => write!(f, "{}://{bucket}/{prefix}", scheme.as_str()),
        }
    }
}

impl serde::Serialize for Location {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for Location {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Location::parse(&s).map_err(serde::de::Error::custom)
    }
}

impl std::str::FromStr for Location {
    type Err = DatasetError;
    fn from_str(s: &str) -> Result<Self> {
        Location::parse(s)
    }
}

/// Key segments must be plain names: no empty, `.` or `..` parts (they would not round-trip
/// through every store, and `..` would leave the dataset).
fn check_key(key: &str) -> std::result::Result<(), String> {
    for part in key.split('/') {
        if part.is_empty() || part == "." || part == ".." {
            return Err(format!(
                "key {key:?}: expected '/'-separated names without empty, '.' or '..' parts"
            ));
        }
    }
    Ok(())
}

fn join_key(prefix: &str, rel: &str) -> String {
    let rel = rel.trim_matches('/');
    match (prefix.is_empty(), rel.is_empty()) {
        (_, true) => prefix.to_string(),
        (true, false) => rel.to_string(),
        (false, false) => format!("{prefix}/{rel}"),
    }
}

#[derive(Debug, Clone)]
enum Backend {
    Local(PathBuf),
    Object {
        store: Arc<dyn ObjectStore>,
        prefix: String,
    },
}

/// An opened dataset root; cheap to clone (one connection pool per open).
#[derive(Debug, Clone)]
pub struct Store {
    root: Location,
    backend: Backend,
}

impl Store {
    /// A local directory.
    pub fn local(dir: &Path) -> Store {
        Store {
            root: Location::Local(dir.to_path_buf()),
            backend: Backend::Local(dir.to_path_buf()),
        }
    }

    /// Opens a root; an object store is configured from the environment (no request is made).
    pub fn open(root: &Location) -> Result<Store> {
        let backend = match root {
            Location::Local(p) => Backend::Local(p.clone()),
            Location::Object {
                scheme,
                bucket,
                prefix,
            } => {
                install_crypto_provider();
                let bad = |e: object_store::Error| DatasetError::Location {
                    location: root.to_string(),
                    message: format!("cannot configure the client: {e}"),
                };
                let store: Arc<dyn ObjectStore> = match scheme {
                    Scheme::S3 => Arc::new(
                        object_store::aws::AmazonS3Builder::from_env()
                            .with_bucket_name(bucket)
                            .build()
                            .map_err(bad)?,
                    ),
                    Scheme::Gs => Arc::new(
                        object_store::gcp::GoogleCloudStorageBuilder::from_env()
                            .with_bucket_name(bucket)
                            .build()
                            .map_err(bad)?,
                    ),
                };
                Backend::Object {
                    store,
                    prefix: prefix.clone(),
                }
            }
        };
        Ok(Store {
            root: root.clone(),
            backend,
        })
    }

    /// Parses and opens.
    pub fn open_str(root: &str) -> Result<Store> {
        Store::open(&Location::parse(root)?)
    }

    /// The root.
    pub fn location(&self) -> &Location {
        &self.root
    }

    /// The local directory, when it is one.
    pub fn as_local(&self) -> Option<&Path> {
        self.root.as_local()
    }

    /// How a file under the root is named in messages.
    pub fn shown(&self, rel: &str) -> String {
        self.root.join(rel).to_string()
    }

    fn key(prefix: &str, rel: &str) -> Key {
        Key::from(join_key(prefix, rel))
    }

    /// A failed object-store call: `NotFound` stays an `Io` error of that kind (callers treat a
    /// missing file alike everywhere); anything else, after the client's own retries, is the
    /// store's (network, throttling, credentials) and says so.
    fn remote_err(&self, rel: &str, e: object_store::Error) -> DatasetError {
        match e {
            e @ object_store::Error::NotFound { .. } => self.io_err(rel, object_err(e)),
            e => DatasetError::Remote {
                path: self.shown(rel),
                message: e.to_string(),
            },
        }
    }

    fn io_err(&self, rel: &str, cause: std::io::Error) -> DatasetError {
        DatasetError::Io {
            path: self.shown(rel),
            cause,
        }
    }

    /// The whole file; a missing one is an `Io` error of kind `NotFound`.
    pub fn read(&self, rel: &str) -> Result<Vec<u8>> {
        match &self.backend {
            Backend::Local(dir) => std::fs::read(dir.join(rel)).map_err(|e| self.io_err(rel, e)),
            Backend::Object { store, prefix } => {
                let (store, key) = (store.clone(), Self::key(prefix, rel));
                let r = block(async move {
                    let got = store.get(&key).await?;
                    got.bytes().await
                });
                r.map(|b| b.to_vec()).map_err(|e| self.remote_err(rel, e))
            }
        }
    }

    /// Its size, or `None` when there is no such file.
    pub fn size(&self, rel: &str) -> Result<Option<u64>> {
        let r = match &self.backend {
            Backend::Local(dir) => std::fs::metadata(dir.join(rel)).map(|m| m.len()),
            Backend::Object { store, prefix } => {
                let (store, key) = (store.clone(), Self::key(prefix, rel));
                block(async move { store.head(&key).await })
                    .map(|m| m.size)
                    .map_err(object_err)
            }
        };
        match r {
            Ok(n) => Ok(Some(n)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(self.io_err(rel, e)),
        }
    }

    /// Writes a whole file so that its name only ever holds all of it (see the module note).
    pub fn write(&self, rel: &str, bytes: Vec<u8>) -> Result<()> {
        match &self.backend {
            Backend::Local(dir) => {
                atomic::write(&dir.join(rel), &bytes).map_err(|e| self.io_err(rel, e))
            }
            Backend::Object { store, prefix } => {
                let (store, key) = (store.clone(), Self::key(prefix, rel));
                block(async move { store.put(&key, PutPayload::from(bytes)).await })
                    .map(|_| ())
                    .map_err(|e| self.remote_err(rel, e))
            }
        }
    }

    /// Copies a local file in as `rel` (atomically, as [`Store::write`]).
    pub fn upload(&self, file: &Path, rel: &str) -> Result<()> {
        // Shards are cut well below S3's 5 GiB single-PUT limit and are read whole by every
        // reader anyway, so one PUT of the file's bytes is the simple, atomic choice.
        let bytes = std::fs::read(file).map_err(|cause| DatasetError::Io {
            path: file.display().to_string(),
            cause,
        })?;
        self.write(rel, bytes)
    }

    /// Renames `from` to `to` (replacing it): rename(2), or a server-side copy and a delete.
    pub fn rename(&self, from: &str, to: &str) -> Result<()> {
        match &self.backend {
            Backend::Local(dir) => {
                atomic::rename(&dir.join(from), &dir.join(to)).map_err(|e| self.io_err(to, e))
            }
            Backend::Object { store, prefix } => {
                let (store, a, b) = (
                    store.clone(),
                    Self::key(prefix, from),
                    Self::key(prefix, to),
                );
                block(async move { store.rename(&a, &b).await }).map_err(|e| self.remote_err(to, e))
            }
        }
    }

    /// Deletes a file; one already gone is fine.
    pub fn delete(&self, rel: &str) -> Result<()> {
        let r = match &self.backend {
            Backend::Local(dir) => std::fs::remove_file(dir.join(rel)),
            Backend::Object { store, prefix } => {
                let (store, key) = (store.clone(), Self::key(prefix, rel));
                block(async move { store.delete(&key).await }).map_err(object_err)
            }
        };
        match r {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(self.io_err(rel, e)),
            _ => Ok(()),
        }
    }

    /// Names of the files directly under folder `rel` (none when it does not exist).
    pub fn list(&self, rel: &str) -> Result<Vec<String>> {
        match &self.backend {
            Backend::Local(dir) => {
                let mut names = Vec::new();
                let entries = match std::fs::read_dir(dir.join(rel)) {
                    Ok(e) => e,
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(names),
                    Err(e) => return Err(self.io_err(rel, e)),
                };
                for e in entries {
                    let e = e.map_err(|e| self.io_err(rel, e))?;
                    if e.file_type().is_ok_and(|t| t.is_file()) {
                        names.push(e.file_name().to_string_lossy().into_owned());
                    }
                }
                names.sort();
                Ok(names)
            }
            Backend::Object { store, prefix } => {
                let (store, key) = (store.clone(), Self::key(prefix, rel));
                let listed = block(async move { store.list_with_delimiter(Some(&key)).await })
                    .map_err(|e| self.remote_err(rel, e))?;
                let mut names: Vec<String> = listed
                    .objects
                    .iter()
                    .filter_map(|o| o.location.filename().map(str::to_string))
                    .collect();
                names.sort();
                Ok(names)
            }
        }
    }

    /// Size and hex SHA-256 of a file, or `None` when there is none: a local file is streamed,
    /// an object fetched once (its length is the size, so no separate HEAD).
    pub fn digest(&self, rel: &str) -> Result<Option<(u64, String)>> {
        let missing = |e: &DatasetError| matches!(e, DatasetError::Io { cause, .. } if cause.kind() == std::io::ErrorKind::NotFound);
        let r = match &self.backend {
            Backend::Local(dir) => self.size(rel).and_then(|n| match n {
                Some(n) => crate::integrity::sha256_file(&dir.join(rel)).map(|h| Some((n, h))),
                None => Ok(None),
            }),
            Backend::Object { .. } => self
                .read(rel)
                .map(|b| Some((b.len() as u64, crate::integrity::sha256_hex(&b)))),
        };
        match r {
            Err(e) if missing(&e) => Ok(None),
            other => other,
        }
    }
}

fn object_err(e: object_store::Error) -> std::io::Error {
    std::io::Error::from(e)
}

/// reqwest is built without a bundled TLS provider (the workspace already carries `ring`
/// through tonic); make it the process default once.
fn install_crypto_provider() {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        // Err means another part of the process installed one first: that one is used.
        // ring lacks the post-quantum key exchanges (hence the deprecation); it is what tonic
        // uses here already, and avoids building aws-lc's C sources on every machine.
        #[allow(deprecated)]
        let provider = rustls::crypto::ring::default_provider();
        let _ = provider.install_default();
    });
}

/// The runtime object-store calls run on: two threads, created on first use.
fn runtime() -> std::io::Result<&'static tokio::runtime::Runtime> {
    static RT: OnceLock<std::result::Result<tokio::runtime::Runtime, String>> = OnceLock::new();
    RT.get_or_init(|| {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("farm-store")
            .enable_all()
            .build()
            .map_err(|e| e.to_string())
    })
    .as_ref()
    .map_err(|e| std::io::Error::other(format!("cannot start the storage runtime: {e}")))
}

/// Runs a storage future to completion from any thread, inside a runtime or not: spawned on the
/// storage runtime, waited for on a channel (a plain `block_on` panics inside another runtime).
fn block<T, F>(fut: F) -> object_store::Result<T>
where
    T: Send + 'static,
    F: Future<Output = object_store::Result<T>> + Send + 'static,
{
    let generic = |m: String| object_store::Error::Generic {
        store: "farm",
        source: m.into(),
    };
    let rt = runtime().map_err(|e| generic(e.to_string()))?;
    let (tx, rx) = std::sync::mpsc::sync_channel(1);
    rt.spawn(async move {
        let _ = tx.send(fut.await);
    });
    rx.recv()
        .map_err(|_| generic("the storage runtime dropped a request".into()))?
}

#[cfg(test)]
mod tests;
