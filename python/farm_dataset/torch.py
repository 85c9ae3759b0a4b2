"""A PyTorch ``IterableDataset`` over a farm dataset.

Each DataLoader worker of each rank opens its own reader as one sub-partition of the epoch:
reader ``rank * num_workers + worker_id`` of ``world * num_workers``. The Rust loader cuts the
epoch's global order into exactly that many disjoint shares, so DDP × ``num_workers`` yields
every sample once per epoch (the ``total % (world * num_workers)`` samples past the last whole
round are left out of that epoch, as in Rust; the order, and so which ones, changes per epoch).
Call ``set_epoch(n)`` before each epoch, as with ``DistributedSampler``.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Iterator, Optional, Tuple, Union

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from . import open as _open

__all__ = ["FarmDataset", "reader_rank"]


def reader_rank(rank: Optional[int] = None, world: Optional[int] = None) -> tuple:
    """(reader, readers) for this process: the distributed rank and world (given, or from
    ``torch.distributed`` when it is initialised, else 0 of 1) composed with the DataLoader
    worker this code runs in."""
    if rank is None or world is None:
        dist = torch.distributed
        if dist.is_available() and dist.is_initialized():
            rank, world = dist.get_rank(), dist.get_world_size()
        else:
            rank, world = 0, 1
    info = get_worker_info()
    if info is None:
        return rank, world
    return rank * info.num_workers + info.id, world * info.num_workers


def _to_torch(sample: Dict[str, Any]) -> Dict[str, Any]:
    out = dict(sample)
    # from_numpy shares the array's memory: no copy of the tensors.
    out["views"] = torch.from_numpy(np.ascontiguousarray(sample["views"]))
    out["effect"] = torch.from_numpy(np.ascontiguousarray(sample["effect"]))
    return out


class FarmDataset(IterableDataset):
    """Streams one split; samples are dicts with ``views`` ``[V, 5, H, W]`` and ``effect``
    ``[V, H, W]`` as float32 tensors and the labels as Python values (see
    :func:`farm_dataset.open`). ``views`` and ``size`` fit every sample to ``views`` views of
    ``size`` px in the reader (so a ``DataLoader`` stacks a mixed dataset with no resize of
    the user's own); ``transform`` maps each sample before it is yielded."""

    def __init__(
        self,
        path_or_url: str,
        split: str = "train",
        seed: int = 0,
        buffer: int = 256,
        verify: bool = True,
        threads: int = 1,
        rank: Optional[int] = None,
        world: Optional[int] = None,
        transform: Optional[Callable[[Dict[str, Any]], Any]] = None,
        views: Optional[int] = None,
        size: Union[None, int, Tuple[int, int]] = None,
    ):
        super().__init__()
        self.path_or_url = str(path_or_url)
        self.split = split
        self.seed = seed
        self.buffer = buffer
        self.verify = verify
        self.threads = threads
        self.rank = rank
        self.world = world
        self.transform = transform
        self.views = views
        self.size = size
        self.epoch = 0
        # Opened once here so that bad arguments and unfinished datasets fail in the main
        # process, before any worker starts.
        _open(self.path_or_url, split=split, seed=seed, buffer=buffer, verify=False, threads=1,
              views=views, size=size)

    def set_epoch(self, epoch: int) -> None:
        """The epoch the next iteration streams; each has its own order."""
        self.epoch = int(epoch)

    def __iter__(self) -> Iterator[Any]:
        reader, readers = reader_rank(self.rank, self.world)
        ds = _open(
            self.path_or_url,
            split=self.split,
            seed=self.seed,
            rank=reader,
            world=readers,
            buffer=self.buffer,
            verify=self.verify,
            threads=self.threads,
            views=self.views,
            size=self.size,
        )
        for sample in ds.epoch(self.epoch):
            s = _to_torch(sample)
            yield self.transform(s) if self.transform else s
