#!/usr/bin/env bash
# Training from real shards against synthetic batches (docs/benchmarks.md "Training the MVCNN"):
# for each round and each given farm binary, `farm train` on a dataset (4 epochs, rate =
# training scenarios / train_seconds, validation excluded), then `farm bench train` of the same
# binary over as many steps as the real run took (STEPS, default 272: 4 epochs of jenga-240's
# 2 170 training scenarios in batches of 32), so both time the same work over a like stretch of
# a noisy machine; prints both rates and their ratio, then the median ratio. Usage:
#   farm generate --job examples/jenga-240.toml
#   ROUNDS=5 [TRAIN_ARGS="--cache-mib 0"] bash scripts/bench_real_shards.sh out/jenga-240 target/release/farm [other-farm ...]
set -euo pipefail
data=$1
shift
rounds=${ROUNDS:-5}
steps=${STEPS:-272}
ratios=()
run=$(mktemp -d)
trap 'rm -rf "$run"' EXIT
for r in $(seq "$rounds"); do
  for bin in "$@"; do
    rm -rf "$run/r"
    "$bin" train --data "$data" --out "$run/r" --task agnostic --epochs 4 --batch 32 ${TRAIN_ARGS:-} >/dev/null 2>&1
    real=$(python3 -c "
import json, sys
i = json.load(open('$run/r/config.json'))
rows = open('$run/r/metrics.csv').read().splitlines()[1:]
n = sum(int(l.split(',')[1]) for l in rows)
print(round(n / i['train_seconds'], 1))")
    syn=$(RAYON_NUM_THREADS=2 "$bin" bench train --model small --batch 32 --views 3 --side 64 --steps "$steps" 2>/dev/null \
      | python3 -c "import json, sys; print(round(json.load(sys.stdin)['train_per_s'], 1))")
    ratio=$(python3 -c "print(round($real / $syn, 3))")
    ratios+=("$bin:$ratio")
    echo "round $r  $bin  real $real/s  synthetic $syn/s  ratio $ratio"
  done
done
for bin in "$@"; do
  printf '%s\n' "${ratios[@]}" | python3 -c "
import statistics, sys
r = [float(l.rsplit(':', 1)[1]) for l in sys.stdin if l.rsplit(':', 1)[0] == '$bin']
print('$bin  median ratio', round(statistics.median(r), 3), 'of', len(r), 'rounds')"
done
