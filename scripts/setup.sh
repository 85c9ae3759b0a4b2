#!/usr/bin/env bash
# Idempotent set-up of what the farm needs beyond the Rust toolchain. Safe to run repeatedly.
# Today the physics stage needs nothing native; the rendering stage adds OSMesa/EGL and the
# MuJoCo library here.
set -euo pipefail
if ! command -v cargo >/dev/null 2>&1; then
  echo "error: cargo not found; install the Rust toolchain (https://rustup.rs) and re-run" >&2
  exit 1
fi
if ! command -v cc >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq build-essential >/dev/null
  else
    echo "error: no C compiler (cc); install build-essential and re-run" >&2
    exit 1
  fi
fi
