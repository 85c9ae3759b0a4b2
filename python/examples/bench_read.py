"""Read throughput from Python: samples/s and MB/s of tensors over one split, with the same
settings as `farm bench read` (shuffle window 64, one loading thread, SHA-256 not checked), so
the two figures can be set side by side from one run (docs/benchmarks.md).

    python python/examples/bench_read.py DATASET_DIR [--split train] [--passes 2]
"""

import argparse
import json
import time

import farm_dataset


def main():
    p = argparse.ArgumentParser()
    p.add_argument("data")
    p.add_argument("--split", default="train")
    p.add_argument("--buffer", type=int, default=64)
    p.add_argument("--passes", type=int, default=2)
    a = p.parse_args()
    ds = farm_dataset.open(a.data, split=a.split, buffer=a.buffer, verify=False, threads=1)
    best = None
    for epoch in range(a.passes):
        t = time.perf_counter()
        n = nbytes = 0
        for s in ds.epoch(epoch):
            nbytes += s["views"].nbytes + s["effect"].nbytes
            n += 1
        dt = time.perf_counter() - t
        r = {"samples": n, "samples_per_s": n / dt, "tensor_mbps": nbytes / 1e6 / dt}
        if best is None or r["samples_per_s"] > best["samples_per_s"]:
            best = r
    print(json.dumps(best, indent=2))


if __name__ == "__main__":
    main()
