//! The output probe at admission: a job's output is created, read and written once before
//! the job is accepted, so bad credentials, a missing bucket or a finished dataset fail the
//! submission and not the first shard.

use farm_dataset::{DatasetError, Store};
use farm_plan::ResolvedSpec;

use crate::error::{CoordError, Result};

fn spec_err(field: &str, message: String) -> CoordError {
    CoordError::Spec {
        path: "<spec>".into(),
        field: field.into(),
        message,
    }
}

/// Checks the output can be written (creates it) and holds no finished dataset. For object
/// storage this is a real round trip (a probe object written and deleted), so bad
/// credentials, a missing bucket or an unreachable endpoint fail the submission, not the
/// first shard.
pub fn check_output(spec: &ResolvedSpec) -> Result<()> {
    let out = &spec.out;
    let bad = |m: String| spec_err("out", format!("{out}: {m}"));
    if let Some(dir) = out.as_local() {
        std::fs::create_dir_all(dir).map_err(|e| bad(format!("cannot create: {e}")))?;
    }
    let store = Store::open(out).map_err(|e| bad(e.to_string()))?;
    let reason = |e: DatasetError| match e {
        DatasetError::Io { cause, .. } => cause.to_string(),
        DatasetError::Remote { message, .. } => message,
        other => other.to_string(),
    };
    if store
        .size(farm_dataset::MANIFEST_NAME)
        .map_err(|e| bad(format!("cannot be read: {}", reason(e))))?
        .is_some()
    {
        return Err(bad("already holds a finished dataset".into()));
    }
    let probe = ".farm-write-probe";
    store
        .write(probe, Vec::new())
        .map_err(|e| bad(format!("not writable: {}", reason(e))))?;
    let _ = store.delete(probe);
    // Object stores have no folders; a local output gets its split folders for the workers.
    if let Some(dir) = out.as_local() {
        for split in farm_plan::split::Split::ALL {
            let d = dir.join(split.as_str());
            std::fs::create_dir_all(&d)
                .map_err(|e| bad(format!("cannot create {}: {e}", d.display())))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use farm_dataset::Location;

    #[test]
    fn an_unwritable_output_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a-file");
        std::fs::write(&file, b"").unwrap();
        let s = ResolvedSpec::preset("smoke", &Location::Local(file.join("sub"))).unwrap();
        let e = check_output(&s).unwrap_err().to_string();
        assert!(e.contains("out") && e.contains("cannot create"), "{e}");
        let s = ResolvedSpec::preset("smoke", &Location::Local(dir.path().join("ok"))).unwrap();
        check_output(&s).unwrap();
    }
}
