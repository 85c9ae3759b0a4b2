//! Links the MuJoCo library that `scripts/setup.sh` puts in `.cache/mujoco/lib`, or stops the
//! build with a message that says how to install it (instead of a linker error). mujoco-rs's
//! own library search is switched off through `DOCS_RS` in `.cargo/config.toml`.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let dir = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.cache/mujoco/lib"));
    let lib = dir.join("libmujoco.so");
    println!("cargo:rerun-if-changed={}", lib.display());
    if !lib.exists() {
        eprintln!(
            "\nerror: the MuJoCo 3.17.0 library is not installed ({} is missing).\n\
             Install it with:  bash scripts/setup.sh\n\
             (it takes libmujoco.so.3.17.0 from the PyPI wheel mujoco==3.17.0 into .cache/mujoco/lib,\n\
             and installs OSMesa and Mesa EGL from Debian)\n",
            lib.display()
        );
        std::process::exit(1);
    }
    println!("cargo:rustc-link-search=native={}", dir.display());
    println!("cargo:rustc-link-lib=dylib=mujoco");
}
