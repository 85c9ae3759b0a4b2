"""farm_dataset against the Rust loader: run by python/tests/pytest.rs, which builds the
extension, a smoke dataset (FARM_TEST_DATA) and the Rust loader's own output for it
(FARM_TEST_EXPECTED)."""

import hashlib
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import farm_dataset

DATA = os.environ["FARM_TEST_DATA"]
EXPECTED = json.loads(Path(os.environ["FARM_TEST_EXPECTED"]).read_text())
TMP = Path(os.environ["FARM_TEST_TMP"])
BUFFER = EXPECTED["buffer"]


def test_the_package_under_test_is_this_builds_copy():
    # The venv also has a development install (scripts/setup.sh); PYTHONPATH must win over it.
    assert Path(farm_dataset.__file__).resolve().is_relative_to(TMP.resolve())


def test_the_readme_training_example_runs(capsys):
    text = Path(os.environ["FARM_TEST_README"]).read_text()
    blocks = [b.split("\n", 1)[1] for b in text.split("```python")[1:]]
    block = next(b.split("```")[0] for b in blocks if "train.set_epoch(epoch)" in b)
    exec(compile(block.replace('"out/demo"', repr(DATA)), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert out.startswith("val accuracy "), out
    assert 0.0 <= float(out.split()[-1]) <= 1.0


def pairs(samples):
    return [[s["scene"], s["target"]] for s in samples]


@pytest.mark.parametrize("case", EXPECTED["orders"], ids=lambda c: f"seed{c['seed']}-world{c['world']}-rank{c['rank']}-epoch{c['epoch']}")
def test_the_order_is_the_rust_loaders(case):
    ds = farm_dataset.open(DATA, seed=case["seed"], rank=case["rank"], world=case["world"], buffer=BUFFER)
    assert pairs(ds.epoch(case["epoch"])) == case["order"]
    ds.set_epoch(case["epoch"])
    assert pairs(ds) == case["order"], "iterating after set_epoch gives the same epoch"


def test_ranks_partition_the_epoch_exactly():
    for seed in (0, 7):
        whole = next(c for c in EXPECTED["orders"] if c["seed"] == seed and c["world"] == 1 and c["epoch"] == 0)["order"]
        shares = [c["order"] for c in EXPECTED["orders"] if c["seed"] == seed and c["world"] == 3 and c["epoch"] == 0]
        merged = [p for share in shares for p in share]
        per_rank = len(whole) // 3
        assert all(len(s) == per_rank for s in shares)
        assert sorted(map(tuple, merged)) == sorted(map(tuple, whole[: 3 * per_rank]))


def test_tensors_are_the_rust_loaders_bit_for_bit():
    ds = farm_dataset.open(DATA, seed=0, buffer=BUFFER)
    got = list(ds.epoch(0))
    assert len(got) == len(EXPECTED["tensors"])
    for s, want in zip(got, EXPECTED["tensors"]):
        assert [s["scene"], s["target"]] == [want["scene"], want["target"]]
        views, effect = s["views"], s["effect"]
        assert views.dtype == np.float32 and views.ndim == 4 and views.shape[1] == 5
        assert effect.shape == (views.shape[0], views.shape[2], views.shape[3])
        assert hashlib.sha256(views.astype("<f4").tobytes()).hexdigest() == want["views"]
        assert hashlib.sha256(effect.astype("<f4").tobytes()).hexdigest() == want["effect"]
        # The target mask channel is binary and marks the target somewhere.
        assert set(np.unique(views[:, 4])) <= {0.0, 1.0}
        assert s["split"] == "train" and isinstance(s["agnostic"]["stable"], bool)


def test_resume_mid_epoch_gives_exactly_the_rest():
    ds = farm_dataset.open(DATA, seed=7, buffer=BUFFER)
    whole = pairs(ds.epoch(1))
    for k in (0, 1, len(whole) // 2, len(whole) - 1):
        it = ds.epoch(1)
        head = [next(it) for _ in range(k)]
        state = ds.state()
        assert state["consumed"] == k and state["epoch"] == 1
        # The state survives a round trip through JSON (a checkpoint file).
        again = farm_dataset.open(DATA, seed=7, buffer=BUFFER)
        rest = pairs(again.resume(json.loads(json.dumps(state))))
        assert pairs(head) + rest == whole


def test_a_state_from_another_setting_is_refused():
    ds = farm_dataset.open(DATA, seed=7, buffer=BUFFER)
    it = ds.epoch(0)
    next(it)
    state = ds.state()
    other = farm_dataset.open(DATA, seed=8, buffer=BUFFER)
    with pytest.raises(ValueError, match="state.seed"):
        list(other.resume(state))


def test_the_summary_is_the_manifest():
    m = farm_dataset.open(DATA).summary()
    assert set(m["splits"]) == {"train", "val", "test"}
    assert m["total_scenarios"] == sum(s["scenarios"] for s in m["splits"].values())
    assert farm_dataset.open(DATA).extraction_model == m["extraction_model"]


def test_bad_arguments_name_themselves():
    for kwargs, name in (({"world": 0}, "world"), ({"rank": 3, "world": 3}, "rank"), ({"buffer": 0}, "buffer"), ({"seed": -1}, "seed"), ({"threads": 0}, "threads")):
        with pytest.raises(ValueError, match=name):
            farm_dataset.open(DATA, **kwargs)


def test_an_unfinished_dataset_is_refused_by_name():
    half = TMP / "unfinished"
    shutil.copytree(DATA, half)
    (half / "manifest.json").unlink()
    with pytest.raises(farm_dataset.FarmError, match="unfinished"):
        farm_dataset.open(str(half))


def test_a_flipped_byte_names_the_shard_and_yields_nothing_from_it():
    bad = TMP / "flipped"
    shutil.copytree(DATA, bad)
    shard = sorted((bad / "train").glob("shard-*.mcap"))[1]
    raw = bytearray(shard.read_bytes())
    raw[len(raw) // 2] ^= 0x40
    shard.write_bytes(bytes(raw))
    name = f"train/{shard.name}"
    for verify in (True, False):  # the manifest's SHA-256, or the shard's own CRCs
        seen = []
        with pytest.raises(farm_dataset.FarmError, match=shard.name):
            for s in farm_dataset.open(str(bad), buffer=BUFFER, verify=verify):
                seen.append(s["shard"])
        assert name not in seen, f"verify={verify}: a sample from the damaged shard was yielded"


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_reads_an_s3_bucket_like_a_directory():
    boto3 = pytest.importorskip("boto3")
    port = _free_port()
    server = subprocess.Popen(
        [str(Path(sys.executable).parent / "moto_server"), "-H", "127.0.0.1", "-p", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        endpoint = f"http://127.0.0.1:{port}"
        env = {
            "AWS_ACCESS_KEY_ID": "test",
            "AWS_SECRET_ACCESS_KEY": "test",
            "AWS_REGION": "us-east-1",
            "AWS_ENDPOINT_URL": endpoint,
            "AWS_ALLOW_HTTP": "true",
        }
        os.environ.update(env)
        s3 = boto3.client("s3", endpoint_url=endpoint, region_name="us-east-1", aws_access_key_id="test", aws_secret_access_key="test")
        for _ in range(100):
            try:
                s3.create_bucket(Bucket="farm")
                break
            except Exception:
                time.sleep(0.1)
        for f in Path(DATA).rglob("*"):
            if f.is_file():
                s3.upload_file(str(f), "farm", f"sets/smoke/{f.relative_to(DATA)}")
        want = pairs(farm_dataset.open(DATA, seed=7, rank=1, world=3, buffer=BUFFER).epoch(1))
        got = pairs(farm_dataset.open("s3://farm/sets/smoke", seed=7, rank=1, world=3, buffer=BUFFER).epoch(1))
        assert got == want
    finally:
        server.kill()
        server.wait()


def test_views_and_size_fit_every_sample_so_a_mixed_dataset_stacks():
    plain = list(farm_dataset.open(DATA, buffer=BUFFER).epoch(0))
    fitted = list(farm_dataset.open(DATA, buffer=BUFFER, views=5, size=(8, 12)).epoch(0))
    assert pairs(fitted) == pairs(plain), "fitting changes no order"
    for p, f in zip(plain, fitted):
        assert f["views"].shape == (5, 5, 8, 12) and f["views"].dtype == np.float32
        assert f["effect"].shape == (5, 8, 12)
        v = p["views"].shape[0]
        # Views beyond the cameras repeat them in order; area averaging keeps each plane's mean.
        for k in range(5):
            src = p["views"][k % v]
            assert np.allclose(f["views"][k].mean(axis=(1, 2)), src.mean(axis=(1, 2)), atol=1e-3)
    batch = np.stack([f["views"] for f in fitted])
    assert batch.shape == (len(fitted), 5, 5, 8, 12)
    two = next(iter(farm_dataset.open(DATA, buffer=BUFFER, views=2, size=16)))
    assert two["views"].shape == (2, 5, 16, 16)
    assert np.array_equal(two["views"][0], next(iter(farm_dataset.open(DATA, buffer=BUFFER, size=16)))["views"][0])


@pytest.mark.parametrize("kwargs,name", [({"views": 0}, "views"), ({"views": True}, "views"), ({"size": (0, 4)}, "size"), ({"size": "64"}, "size"), ({"size": (10_000, 64)}, "size")])
def test_bad_view_counts_and_sizes_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        farm_dataset.open(DATA, **kwargs)


def test_a_cached_dataset_decodes_its_shards_once():
    copy = TMP / "cached-copy"
    shutil.copytree(DATA, copy)
    ds = farm_dataset.open(str(copy), seed=3, buffer=BUFFER, cache_mib=1024)
    plain = farm_dataset.open(DATA, seed=3, buffer=BUFFER)
    assert pairs(ds.epoch(0)) == pairs(plain.epoch(0))
    manifest = json.loads((copy / "manifest.json").read_text())
    for shard in manifest["splits"]["train"]["shards"]:
        (copy / shard["path"]).unlink()
    # Every shard is gone: the cached Dataset still streams the next epoch, in its own order.
    assert pairs(ds.epoch(1)) == pairs(plain.epoch(1))
    with pytest.raises(farm_dataset.FarmError):
        list(farm_dataset.open(str(copy), seed=3, buffer=BUFFER).epoch(1))
    with pytest.raises(ValueError, match="cache_mib"):
        farm_dataset.open(DATA, cache_mib=-1)
