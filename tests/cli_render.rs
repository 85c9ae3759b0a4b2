//! `farm render` as a user runs it: real MuJoCo renders in child processes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::farm;

fn render(dir: &std::path::Path, backend: &str) -> Vec<(String, Vec<u8>)> {
    let o = farm(&[
        "render",
        "--preset",
        "smoke",
        "--limit",
        "3",
        "--backend",
        backend,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

#[test]
fn osmesa_and_egl_render_identical_sheets() {
    let dir = tempfile::tempdir().unwrap();
    let osmesa = render(&dir.path().join("osmesa"), "osmesa");
    let egl = render(&dir.path().join("egl"), "egl");
    assert!(!osmesa.is_empty());
    let pngs: Vec<_> = osmesa.iter().filter(|(n, _)| n.ends_with(".png")).collect();
    assert!(!pngs.is_empty() && pngs.iter().all(|(_, b)| b.starts_with(b"\x89PNG")));
    let (_, json) = osmesa.iter().find(|(n, _)| n.ends_with(".json")).unwrap();
    let meta: serde_json::Value = serde_json::from_slice(json).unwrap();
    assert!(meta["randomization"]["block_rgba"].is_array(), "{meta}");
    assert!(meta["cameras"][0]["intrinsics"]["fx"].is_number(), "{meta}");
    assert!(
        meta["scenario"]["agnostic"]["stable"].is_boolean(),
        "{meta}"
    );
    assert_eq!(osmesa.len(), egl.len());
    for (a, b) in osmesa.iter().zip(&egl) {
        assert_eq!(a.0, b.0);
        assert!(a.1 == b.1, "{} differs between OSMesa and EGL", a.0);
    }
}

#[test]
fn bad_render_options_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    for (args, needle) in [
        (vec!["--views", "0"], "render.views"),
        (vec!["--size", "0"], "render.width"),
        (vec!["--size", "5000"], "render.width"),
        (vec!["--backend", "vulkan"], "possible values: osmesa, egl"),
    ] {
        let mut all = vec!["render", "--preset", "smoke", "--limit", "1", "--out", out];
        all.extend(args);
        let o = farm(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{all:?}: {err}");
        assert!(err.contains(needle), "{all:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
