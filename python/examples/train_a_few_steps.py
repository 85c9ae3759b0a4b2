"""Open the demo dataset and train a few steps of a model on it, in numpy alone: logistic
regression on per-view channel means of the RGB-D-M tensors, predicting whether deleting the
target keeps the scene stable.

    python python/examples/train_a_few_steps.py out/demo
"""

import sys

import numpy as np

import farm_dataset


def features(sample):
    v = sample["views"]                              # [V, 5, H, W] float32
    mask = v[:, 4:5]                                 # the target's mask
    inside = (v[:, :4] * mask).sum(axis=(2, 3)) / np.maximum(mask.sum(axis=(2, 3)), 1)
    return np.concatenate([v[:, :4].mean(axis=(2, 3)), inside], axis=1).mean(axis=0)


def main(path):
    train = farm_dataset.open(path, split="train", seed=0)
    w, b, lr = np.zeros(8), 0.0, 0.5
    for epoch in range(3):
        train.set_epoch(epoch)                       # a new order every epoch
        losses = []
        for s in train:
            x, y = features(s), float(s["agnostic"]["stable"])
            p = 1 / (1 + np.exp(-(x @ w + b)))
            losses.append(-(y * np.log(p + 1e-9) + (1 - y) * np.log(1 - p + 1e-9)))
            w -= lr * (p - y) * x                    # one SGD step per sample
            b -= lr * (p - y)
        print(f"epoch {epoch}: {len(losses)} samples, mean loss {np.mean(losses):.3f}")
    val = farm_dataset.open(path, split="val")
    right = [((features(s) @ w + b) > 0) == s["agnostic"]["stable"] for s in val]
    print(f"val accuracy {np.mean(right):.2f} on {len(right)} scenarios")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/demo")
