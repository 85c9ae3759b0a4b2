"""What a PyTorch user's DataLoader delivers: ``FarmDataset`` with 2 workers over a split,
samples cut to 3 views of 64 px, batched by 32 — once by the reader (``views=3, size=64``),
once by the user's own transform (slice the views, ``F.interpolate(mode="area")``), in one run
so the two can be set side by side (docs/benchmarks.md "Training the MVCNN"). Needs torch.

    python python/examples/bench_torch_loader.py DATASET_DIR [--passes 2]
"""

import argparse
import time

import torch
import torch.nn.functional as F

from farm_dataset.torch import FarmDataset


def user_fit(s):
    v = s["views"]
    v = v[torch.arange(3) % v.shape[0]]
    return {"views": F.interpolate(v, size=(64, 64), mode="area"), "scene": s["scene"]}


def reader_fit(s):
    return {"views": s["views"], "scene": s["scene"]}


def rate(ds, passes):
    loader = torch.utils.data.DataLoader(ds, batch_size=32, num_workers=2, persistent_workers=False)
    best = 0.0
    for epoch in range(passes):
        ds.set_epoch(epoch)
        t = time.perf_counter()
        n = 0
        for b in loader:
            assert b["views"].shape[1:] == (3, 5, 64, 64)
            n += b["views"].shape[0]
        best = max(best, n / (time.perf_counter() - t))
    return best


def main():
    p = argparse.ArgumentParser()
    p.add_argument("data")
    p.add_argument("--passes", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(1)
    for name, ds in (
        ("reader (views=3, size=64)", FarmDataset(a.data, buffer=64, verify=False, views=3, size=64, transform=reader_fit)),
        ("user transform (slice + F.interpolate area)", FarmDataset(a.data, buffer=64, verify=False, transform=user_fit)),
    ):
        print(f"{name}: {rate(ds, a.passes):.0f} samples/s")


if __name__ == "__main__":
    main()
