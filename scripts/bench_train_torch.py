#!/usr/bin/env python3
"""The shipped `small` MVCNN in PyTorch beside `farm bench train`, in one run on one machine.

Outside the product: PyTorch is installed for this measurement only, in a venv of its own
(`python3 -m venv /tmp/torchvenv && /tmp/torchvenv/bin/pip install torch numpy`, about 5 GB).

    /tmp/torchvenv/bin/python scripts/bench_train_torch.py --farm target/release/farm --rounds 3

Each round times PyTorch's training step and forward pass, then runs `farm bench train` with
the same batch, views, side, threads and steps as a child process (each `--farm` binary in
turn), so the two share the machine's state; it prints every round and the median ratios.
The network is docs/benchmarks.md "Training the MVCNN"'s: a 2×2 space-to-depth, four 3×3
convolutions (16-32-64-64) each with batch normalisation, ReLU and 2×2 max pooling, max over
views, 256 hidden units with dropout 0.5, one logit, BCE on logits, AdamW (lr 1e-4, no decay).
"""

import argparse
import json
import statistics
import subprocess
import time

import torch
from torch import nn


class Small(nn.Module):
    def __init__(self, side: int, outputs: int = 1, hidden: int = 256):
        super().__init__()
        layers = [nn.PixelUnshuffle(2)]
        for cin, cout in [(20, 16), (16, 32), (32, 64), (64, 64)]:
            layers += [
                nn.Conv2d(cin, cout, 3, padding=1),
                nn.BatchNorm2d(cout),
                nn.ReLU(inplace=True),
                nn.MaxPool2d(2),
            ]
        self.features = nn.Sequential(*layers)
        flat = 64 * (side // 32) ** 2
        self.fc = nn.Linear(flat, hidden)
        self.drop = nn.Dropout(0.5)
        self.head = nn.Linear(hidden, outputs)

    def forward(self, x):
        b, v, c, h, w = x.shape
        f = self.features(x.reshape(b * v, c, h, w)).flatten(1)
        f = f.reshape(b, v, -1).amax(1)
        return self.head(self.drop(torch.relu(self.fc(f))))


def bench_torch(batch, views, side, steps):
    torch.manual_seed(0)
    model = Small(side)
    x = torch.rand(batch, views, 5, side, side)
    y = torch.zeros(batch, 1)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=0.0)
    loss_fn = nn.BCEWithLogitsLoss()
    model.eval()
    with torch.inference_mode():
        torch.sigmoid(model(x))
        t = time.perf_counter()
        for _ in range(steps):
            torch.sigmoid(model(x)).tolist()
        forward = steps * batch / (time.perf_counter() - t)
    model.train()

    def step():
        opt.zero_grad(set_to_none=True)
        loss = loss_fn(model(x), y)
        loss.backward()
        opt.step()
        return loss.item()

    step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    train = steps * batch / (time.perf_counter() - t)
    return {"forward_per_s": forward, "train_per_s": train}


def bench_farm(binary, batch, views, side, steps, threads, extra):
    env = {"RAYON_NUM_THREADS": str(threads), "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [binary, "bench", "train", "--model", "small", "--batch", str(batch), "--views",
         str(views), "--side", str(side), "--steps", str(steps), *extra],
        check=True, capture_output=True, text=True, env=env,
    ).stdout
    return json.loads(out[out.index("{"):])


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--farm", action="append", required=True,
                   help="a farm binary (repeat to compare several builds)")
    p.add_argument("--farm-args", default="", help="extra `farm bench train` arguments")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--views", type=int, default=3)
    p.add_argument("--side", type=int, default=64)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    rows = []
    for r in range(a.rounds):
        t = bench_torch(a.batch, a.views, a.side, a.steps)
        row = {"round": r, "torch": t}
        for i, binary in enumerate(a.farm):
            f = bench_farm(binary, a.batch, a.views, a.side, a.steps, a.threads,
                           a.farm_args.split())
            row[f"farm{i}"] = f
        rows.append(row)
        print(json.dumps(row), flush=True)
    print(f"torch {torch.__version__}, {a.threads} threads, batch {a.batch} x {a.views} views "
          f"of {a.side} px, {a.steps} steps, {a.rounds} rounds")
    for i, binary in enumerate(a.farm):
        for key in ("train_per_s", "forward_per_s"):
            ratios = [row[f"farm{i}"][key] / row["torch"][key] for row in rows]
            farm = [row[f"farm{i}"][key] for row in rows]
            tor = [row["torch"][key] for row in rows]
            print(f"{binary} {key}: farm {min(farm):.0f}-{max(farm):.0f}, torch "
                  f"{min(tor):.0f}-{max(tor):.0f}, farm/torch median "
                  f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f})")


if __name__ == "__main__":
    main()
