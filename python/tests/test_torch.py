"""farm_dataset.torch against the real torch package (skipped where torch is not installed: it
is too large for CI's venv; see docs/benchmarks.md and the README)."""

import os

import pytest

import farm_dataset

torch = pytest.importorskip("torch")
from farm_dataset.torch import FarmDataset  # noqa: E402

DATA = os.environ["FARM_TEST_DATA"]
BUFFER = 8


def pairs(samples):
    return [(int(s["scene"]), int(s["target"])) for s in samples]


def test_two_dataloader_workers_times_world_two_cover_the_epoch_once():
    orders = []
    for epoch in (0, 1):
        seen = []
        for rank in (0, 1):
            ds = FarmDataset(DATA, seed=3, buffer=BUFFER, rank=rank, world=2)
            ds.set_epoch(epoch)
            loader = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2)
            seen += pairs(loader)
        whole = pairs(farm_dataset.open(DATA, seed=3, buffer=BUFFER).epoch(epoch))
        n = len(whole) // 4 * 4
        assert len(seen) == n and len(set(seen)) == n, "a sample was yielded twice or lost"
        assert set(seen) == set(whole[:n]), "readers 0-3 of 4 are the epoch's first whole rounds"
        orders.append(whole)
    assert orders[0] != orders[1], "set_epoch must reshuffle"


def test_samples_arrive_as_float32_tensors():
    ds = FarmDataset(DATA, seed=0, buffer=BUFFER)
    s = next(iter(torch.utils.data.DataLoader(ds, batch_size=None, num_workers=0)))
    assert isinstance(s["views"], torch.Tensor) and s["views"].dtype == torch.float32
    v, c, h, w = s["views"].shape
    assert c == 5 and s["effect"].shape == (v, h, w)


def test_a_bad_argument_fails_in_the_main_process():
    with pytest.raises(ValueError, match="buffer"):
        FarmDataset(DATA, buffer=0)


def test_a_dataloader_batches_fitted_samples_with_no_resize_of_the_users_own():
    def keep(s):
        return {"views": s["views"], "stable": float(s["agnostic"]["stable"])}

    ds = FarmDataset(DATA, seed=0, buffer=BUFFER, views=3, size=16, transform=keep)
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4, num_workers=2)))
    assert batch["views"].shape == (4, 3, 5, 16, 16)
    with pytest.raises(ValueError, match="size"):
        FarmDataset(DATA, size=(0, 16))
