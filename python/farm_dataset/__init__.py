"""Read farm datasets from Python with the Rust loader's guarantees.

The order of every epoch (seeded, the same for any number of readers), the exact partition of
it across ranks, mid-epoch resume, the SHA-256 and CRC checks and the RGB-D-M tensors all come
from the Rust ``farm-trainer`` loader, compiled into ``farm_dataset._native``; this package only
turns its samples into dictionaries of numpy arrays and plain Python values.

>>> import farm_dataset
>>> ds = farm_dataset.open("out/demo", split="train", seed=0)
>>> for sample in ds:
...     sample["views"].shape   # (V, 5, H, W) float32: R, G, B in [0, 1], depth (m), target mask
...     sample["agnostic"]["stable"]

A PyTorch ``IterableDataset`` is in :mod:`farm_dataset.torch`.
"""

from __future__ import annotations

import json
from typing import Any, Dict, Iterator, Optional, Tuple, Union

from ._native import Epoch as _Epoch
from ._native import FarmError
from ._native import Loader as _Loader

__all__ = ["open", "Dataset", "FarmError"]


def _sample(item, split: str) -> Dict[str, Any]:
    label_json, views, effect, shard, index, global_position = item
    label = json.loads(label_json)
    skill = label.get("skill")
    return {
        "scene": label["scene"],
        "target": label["target"],
        "kind": label["key"]["kind"],
        "param": label["key"]["param"],
        "num_blocks": label["num_blocks"],
        "agnostic": label["agnostic"],
        "directions": skill["directions"] if skill else None,
        "extraction": label.get("extraction"),
        "cross_check": label.get("cross_check"),
        "split": split,
        "views": views,
        "effect": effect,
        "shard": shard,
        "index": index,
        "global_position": global_position,
    }


class Dataset:
    """One split of a dataset as one rank of ``world`` sees it. Iterating it streams the current
    epoch (``set_epoch``); ``state()`` says where the last iterator stands and ``resume(state)``
    streams exactly the rest."""

    def __init__(self, loader: _Loader, split: str):
        self._loader = loader
        self._split = split
        self._epoch = 0
        self._current: Optional[_Epoch] = None

    def __len__(self) -> int:
        """Samples this rank yields per epoch."""
        return self._loader.per_rank()

    @property
    def total(self) -> int:
        """Scenarios in the split (over every rank)."""
        return self._loader.total()

    @property
    def extraction_model(self) -> str:
        """The extraction model behind the directional labels."""
        return self._loader.extraction_model()

    def set_epoch(self, epoch: int) -> None:
        """The epoch the next iteration streams (each epoch has its own order)."""
        if epoch < 0:
            raise ValueError(f"epoch: expected a non-negative integer, got {epoch}")
        self._epoch = int(epoch)

    def _run(self, it: _Epoch) -> Iterator[Dict[str, Any]]:
        # The iterator is the current one from the moment it is made, so state() right after
        # epoch() or resume() says "nothing consumed yet".
        self._current = it
        split = self._split
        return (_sample(item, split) for item in it)

    def __iter__(self) -> Iterator[Dict[str, Any]]:
        return self._run(self._loader.epoch(self._epoch))

    def epoch(self, epoch: int) -> Iterator[Dict[str, Any]]:
        """Streams epoch ``epoch`` from its start."""
        return self._run(self._loader.epoch(int(epoch)))

    def state(self) -> Dict[str, Any]:
        """Where the last iterator stands (after the samples it yielded), as a small dict that
        survives JSON."""
        if self._current is None:
            raise ValueError("state: nothing has been read yet")
        return json.loads(self._current.state_json())

    def resume(self, state: Dict[str, Any]) -> Iterator[Dict[str, Any]]:
        """Streams the rest of the epoch ``state`` was taken in: exactly the samples not yet
        yielded, in the same order."""
        self._epoch = int(state.get("epoch", 0))
        return self._run(self._loader.resume(json.dumps(state)))

    def summary(self) -> Dict[str, Any]:
        """The manifest: splits with their shards and counts, labelling statistics, versions."""
        return json.loads(self._loader.manifest_json())


def open(  # noqa: A001 - the package's verb, as in `farm_dataset.open(...)`
    path_or_url: str,
    split: str = "train",
    seed: int = 0,
    rank: int = 0,
    world: int = 1,
    buffer: int = 256,
    verify: bool = True,
    threads: int = 1,
    views: Optional[int] = None,
    size: Union[None, int, Tuple[int, int]] = None,
    cache_mib: int = 0,
) -> Dataset:
    """Opens ``split`` of the dataset at a directory or an ``s3://`` / ``gs://`` prefix.

    ``seed`` fixes every epoch's order; ``rank`` of ``world`` readers gets its exact share of
    it; ``buffer`` is the shuffle window in scenarios (rounded up to whole shards); ``verify``
    checks each shard's SHA-256 against the manifest (CRCs are always checked); ``threads``
    load shards in parallel. ``views`` yields that many views per sample (the first cameras,
    or every camera repeated in order: a repeat changes no max over views) and ``size``
    (``side`` or ``(height, width)``) resizes every view by area averaging (masks become
    covered fractions, instance ids the nearest pixel), both in the reader's own thread, so
    samples of a mixed dataset stack. ``cache_mib`` keeps up to that many MiB of decoded shards
    in memory across this ``Dataset``'s epochs (one reader, ``world`` 1), so a split that fits is
    read and decoded once. Bad arguments raise ``ValueError`` naming them; an
    unfinished or damaged dataset raises :class:`FarmError` naming the file."""
    for name, value in (("seed", seed), ("rank", rank), ("world", world), ("buffer", buffer), ("threads", threads), ("cache_mib", cache_mib)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{name}: expected a non-negative integer, got {value!r}")
    if views is not None and (isinstance(views, bool) or not isinstance(views, int) or views < 1):
        raise ValueError(f"views: expected a positive integer or None, got {views!r}")
    if isinstance(size, int) and not isinstance(size, bool):
        size = (size, size)
    if size is not None and not (
        isinstance(size, tuple)
        and len(size) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in size)
    ):
        raise ValueError(f"size: expected a side or (height, width) of positive integers, got {size!r}")
    if not isinstance(path_or_url, str):
        path_or_url = str(path_or_url)
    loader = _Loader(path_or_url, split, seed, rank, world, buffer, bool(verify), threads, views, size, cache_mib)
    return Dataset(loader, split)
