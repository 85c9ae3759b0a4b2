#!/usr/bin/env bash
# Idempotent: the CUDA compiler candle's `--features cuda` build needs, from PyPI wheels (NVIDIA's
# nvcc, NVVM, runtime headers and CCCL, CUDA 13.5; ≈ 350 MB unpacked) into .cache/cuda, for a
# machine without the toolkit. Prints the PATH line to use; no driver is installed (a GPU
# machine has one). Not part of scripts/setup.sh: CPU machines never need it.
#
#   eval "$(bash scripts/cuda_toolkit.sh)"
#   CUDARC_CUDA_VERSION=13040 CUDA_COMPUTE_CAP=90 cargo build --release --features cuda
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
dir="$root/.cache/cuda"
CUDA_WHEELS="nvidia-cuda-nvcc==13.5.37 nvidia-nvvm==13.5.79 nvidia-cuda-runtime nvidia-cuda-cccl nvidia-cuda-crt"
bin="$dir/nvidia/cu13/bin"
if [ ! -x "$bin/nvcc" ]; then
  echo "cuda_toolkit: installing $CUDA_WHEELS into $dir" >&2
  py="$(command -v python3)"
  # shellcheck disable=SC2086
  "$py" -m pip install --quiet --disable-pip-version-check --no-deps --target "$dir" $CUDA_WHEELS >&2 \
    || { echo "cuda_toolkit: error: pip could not install the CUDA wheels from PyPI" >&2; exit 1; }
fi
"$bin/nvcc" --version >&2
echo "export PATH=\"$bin:\$PATH\" CUDA_ROOT=\"$dir/nvidia/cu13\" CUDA_PATH=\"$dir/nvidia/cu13\""
