#!/usr/bin/env bash
# The first thing to run on a GPU machine (docs/evaluation.md "On a GPU"): builds farm with
# CUDA, times the MVCNN on the GPU beside the CPU, and trains a short run on the GPU.
#
#   bash scripts/gpu_check.sh            # after scripts/setup.sh
#
# Needs the NVIDIA driver (nvidia-smi); candle compiles its CUDA kernels at build time with nvcc,
# taken from PATH or else installed from PyPI by scripts/cuda_toolkit.sh. Exits 2 naming what is
# missing.
set -euo pipefail
cd "$(dirname "$0")/.."
missing() { echo "gpu_check: $1" >&2; exit 2; }
command -v nvidia-smi > /dev/null || missing "nvidia-smi not found: no NVIDIA driver on this machine"
nvidia-smi -L || missing "nvidia-smi lists no GPU"
if ! command -v nvcc > /dev/null; then
  eval "$(bash scripts/cuda_toolkit.sh)" || missing "nvcc not found and scripts/cuda_toolkit.sh could not install it"
fi
# The kernels' target: the first GPU's compute capability (e.g. 9.0 → 90).
cap=$(nvidia-smi --query-gpu=compute_cap --format=csv,noheader | head -1 | tr -d .)
# cudarc 0.19.10 knows CUDA up to 13.4; a newer nvcc builds against 13.4's driver API.
CUDARC_CUDA_VERSION="${CUDARC_CUDA_VERSION:-13040}" CUDA_COMPUTE_CAP="${CUDA_COMPUTE_CAP:-$cap}" \
  cargo build --release --features cuda
farm=target/release/farm
echo "== the small model, 64 px: GPU, then CPU"
"$farm" bench train --device cuda --model small --batch 32 --views 3 --side 64 --steps 20
"$farm" bench train --device cpu --model small --batch 32 --views 3 --side 64 --steps 20
echo "== the AlexNet-sized model, 224 px (suites/table-5-1-jenga-224.toml's network)"
"$farm" bench train --device cuda --model alexnet --batch 32 --views 3 --side 224 --steps 10
echo "== a short training run on the GPU"
out=$(mktemp -d)
"$farm" generate --preset smoke --out "$out/data"
"$farm" train --device cuda --data "$out/data" --out "$out/run" --task agnostic --epochs 2
echo "gpu_check: ok ($out)"
