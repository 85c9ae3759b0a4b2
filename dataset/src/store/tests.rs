//! Tests of `store`.

use super::*;

#[test]
fn locations_parse_and_print_back() {
    for s in [
        "s3://bucket/a/b",
        "gs://my-bucket.x/data",
        "s3://bucket",
        "out/demo",
        "/abs/path",
    ] {
        assert_eq!(Location::parse(s).unwrap().to_string(), s);
    }
    assert_eq!(
        Location::parse("s3://b/p/").unwrap(),
        Location::Object {
            scheme: Scheme::S3,
            bucket: "b".into(),
            prefix: "p".into()
        }
    );
    assert_eq!(
        Location::parse("file:///x/y").unwrap(),
        Location::Local("/x/y".into())
    );
    let l = Location::parse("s3://b/ds").unwrap().join("train/.s.tmp");
    assert_eq!(l.to_string(), "s3://b/ds/train/.s.tmp");
    let (dir, name) = l.split_last().unwrap();
    assert_eq!(
        (dir.to_string().as_str(), name.as_str()),
        ("s3://b/ds/train", ".s.tmp")
    );
}

#[test]
fn bad_locations_say_what_was_expected() {
    for (s, want) in [
        ("", "expected a path"),
        ("http://x/y", "unsupported scheme"),
        ("s3://", "bucket"),
        ("s3://Bucket/x", "lowercase"),
        ("s3://b/a//c", "without empty"),
        ("gs://b/a/../c", "'..'"),
        ("file://rel", "absolute"),
    ] {
        let e = Location::parse(s).unwrap_err().to_string();
        assert!(e.contains(want), "{s}: {e}");
    }
}

#[test]
fn local_store_writes_atomically_lists_renames_and_deletes() {
    let dir = tempfile::tempdir().unwrap();
    let s = Store::local(dir.path());
    assert_eq!(s.size("a/x.bin").unwrap(), None);
    s.write("a/x.bin", b"hello".to_vec()).unwrap();
    assert_eq!(s.size("a/x.bin").unwrap(), Some(5));
    assert_eq!(s.list("a").unwrap(), vec!["x.bin".to_string()]);
    s.rename("a/x.bin", "a/y.bin").unwrap();
    assert_eq!(s.read("a/y.bin").unwrap(), b"hello");
    assert_eq!(
        s.digest("a/y.bin").unwrap(),
        Some((5, crate::integrity::sha256_hex(b"hello")))
    );
    assert_eq!(s.digest("a/none.bin").unwrap(), None);
    s.delete("a/y.bin").unwrap();
    s.delete("a/y.bin").unwrap();
    assert!(s.list("a").unwrap().is_empty());
    assert!(s.list("missing").unwrap().is_empty());
    let e = s.read("a/y.bin").unwrap_err();
    assert!(
        matches!(&e, DatasetError::Io { cause, .. } if cause.kind() == std::io::ErrorKind::NotFound)
    );
}
