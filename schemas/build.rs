//! Compiles `proto/` with protox (pure Rust, no system protoc) into Rust types and a
//! FileDescriptorSet that shards embed so any MCAP reader can decode them.
#![allow(clippy::expect_used, clippy::unwrap_used)] // a build script fails by panicking

use std::path::PathBuf;

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../proto");
    let files = [
        "farm/v1/scenario.proto",
        "foxglove/RawImage.proto",
        "foxglove/SceneUpdate.proto",
    ];
    for f in &files {
        println!("cargo:rerun-if-changed={}", root.join(f).display());
    }
    let fds = match protox::compile(files, [&root]) {
        Ok(fds) => fds,
        Err(e) => {
            eprintln!("error: cannot compile proto/: {e:?}");
            std::process::exit(1);
        }
    };
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let bytes = prost::Message::encode_to_vec(&fds);
    std::fs::write(out.join("descriptor_set.bin"), bytes).expect("write descriptor set");
    prost_build::Config::new()
        .compile_fds(fds)
        .expect("generate Rust code from the descriptor set");
    rpc(&root);
}

/// The coordinator service, compiled apart so shards embed only the data schemas.
#[cfg(feature = "rpc")]
fn rpc(root: &std::path::Path) {
    let file = "farm/coordinator/v1/coordinator.proto";
    println!("cargo:rerun-if-changed={}", root.join(file).display());
    let fds = match protox::compile([file], [root]) {
        Ok(fds) => fds,
        Err(e) => {
            eprintln!("error: cannot compile {file}: {e:?}");
            std::process::exit(1);
        }
    };
    // The farm.v1 messages it imports are the ones `pb::farm` already holds.
    tonic_prost_build::configure()
        .extern_path(".farm.v1", "crate::pb::farm")
        .compile_fds(fds)
        .expect("generate the gRPC service from the descriptor set");
}

#[cfg(not(feature = "rpc"))]
fn rpc(_: &std::path::Path) {}
