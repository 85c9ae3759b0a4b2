#!/usr/bin/env bash
# Training from real shards against synthetic batches (docs/benchmarks.md "Training the MVCNN"):
# for each round and each given farm binary, `farm train` on a dataset (4 epochs, rate =
# training scenarios / train_seconds, validation excluded), then `farm bench train` of the same
# binary; prints both rates and their ratio. Usage:
#   farm generate --job examples/jenga-240.toml
#   ROUNDS=5 bash scripts/bench_real_shards.sh out/jenga-240 target/release/farm [other-farm ...]
set -euo pipefail
data=$1
shift
rounds=${ROUNDS:-5}
run=$(mktemp -d)
trap 'rm -rf "$run"' EXIT
for r in $(seq "$rounds"); do
  for bin in "$@"; do
    rm -rf "$run/r"
    "$bin" train --data "$data" --out "$run/r" --task agnostic --epochs 4 --batch 32 >/dev/null 2>&1
    real=$(python3 -c "
import json, sys
i = json.load(open('$run/r/config.json'))
rows = open('$run/r/metrics.csv').read().splitlines()[1:]
n = sum(int(l.split(',')[1]) for l in rows)
print(round(n / i['train_seconds'], 1))")
    syn=$(RAYON_NUM_THREADS=2 "$bin" bench train --model small --batch 32 --views 3 --side 64 --steps 60 2>/dev/null \
      | python3 -c "import json, sys; print(round(json.load(sys.stdin)['train_per_s'], 1))")
    echo "round $r  $bin  real $real/s  synthetic $syn/s  ratio $(python3 -c "print(round($real / $syn, 3))")"
  done
done
