import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dpkit.config import DpkitError
from dpkit.data.store import JOURNAL, EpisodeStore


def _episode(T, seed=0):
    rng = np.random.default_rng(seed)
    return {"state": rng.normal(size=(T, 4)).astype(np.float32),
            "rgb": rng.integers(0, 255, size=(T, 8, 8, 3), dtype=np.uint8)}


def _store(path, lengths=(5, 3, 7)):
    s = EpisodeStore.create(path, {"env_config": {}})
    for i, T in enumerate(lengths):
        s.append_episode(_episode(T, i), {"seed": i})
    return s


def test_append_and_read_back(tmp_path):
    s = _store(tmp_path / "a.zarr")
    r = EpisodeStore.open(tmp_path / "a.zarr", verify=True)
    assert r.n_episodes == 3 and r.n_steps == 15
    assert list(r.episode_ends) == [5, 8, 15]
    assert np.array_equal(r.episode(1)["state"], _episode(3, 1)["state"])
    assert list(r.meta("seed")) == [0, 1, 2]
    assert r.attrs["schema_version"] == 1
    del s


def test_nan_is_refused_and_detected(tmp_path):
    s = _store(tmp_path / "a.zarr")
    bad = _episode(4)
    bad["state"][2, 1] = np.nan
    with pytest.raises(DpkitError, match="NaN"):
        s.append_episode(bad)
    s.array("state")[9] = np.array([0, np.inf, 0, 0], dtype=np.float32)
    with pytest.raises(DpkitError, match=r"data/state has NaN/inf at index 9"):
        EpisodeStore.open(tmp_path / "a.zarr")


def test_schema_version_and_broken_metadata(tmp_path):
    path = tmp_path / "a.zarr"
    _store(path)
    meta = json.loads((path / "zarr.json").read_text())
    meta["attributes"]["schema_version"] = 99
    (path / "zarr.json").write_text(json.dumps(meta))
    with pytest.raises(DpkitError, match="schema version 99"):
        EpisodeStore.open(path)
    (path / "zarr.json").write_text("{not json")
    with pytest.raises(DpkitError, match="cannot read store"):
        EpisodeStore.open(path)
    with pytest.raises(DpkitError, match="not a dpkit store"):
        EpisodeStore.open(tmp_path / "missing.zarr")


def test_corrupted_chunk_fails_verification(tmp_path):
    path = tmp_path / "a.zarr"
    _store(path)
    chunk = next((path / "data" / "rgb" / "c").rglob("*"))
    while chunk.is_dir():
        chunk = next(chunk.iterdir())
    chunk.unlink()                         # a lost chunk reads back as zeros
    EpisodeStore.open(path)                # shapes still agree...
    with pytest.raises(DpkitError, match="checksum|cannot read"):
        EpisodeStore.open(path, verify=True)   # ...but the checksums do not


def test_inconsistent_episode_ends(tmp_path):
    path = tmp_path / "a.zarr"
    s = _store(path)
    s.group["meta/episode_ends"][2] = 6
    with pytest.raises(DpkitError, match="not strictly increasing|rows but episode_ends"):
        EpisodeStore.open(path)


def test_interrupted_append_rolls_back(tmp_path):
    path = tmp_path / "a.zarr"
    s = _store(path)
    # Simulate a crash half-way through an append: journal written, arrays grown.
    (path / JOURNAL).write_text(json.dumps({"steps": 15, "episodes": 3}))
    s.array("state").resize((19, 4))
    s.array("state")[15:19] = 1.0
    r = EpisodeStore.open(path)              # readers ignore the unfinished tail
    assert r.n_episodes == 3 and r.n_steps == 15
    a = EpisodeStore.open(path, mode="a")    # writers roll it back
    assert not (path / JOURNAL).exists() and a.array("state").shape[0] == 15
    a.append_episode(_episode(2))
    assert EpisodeStore.open(path, verify=True).n_episodes == 4


def test_mismatched_episode_keys(tmp_path):
    s = _store(tmp_path / "a.zarr")
    with pytest.raises(DpkitError, match="differ"):
        s.append_episode({"state": np.zeros((3, 4), np.float32)})


@pytest.mark.slow
def test_sigkill_during_recording_keeps_completed_episodes(tmp_path):
    path = tmp_path / "rec.zarr"
    code = ("from dpkit.record.recorder import RecordConfig, record\n"
            f"record(RecordConfig(out={str(path)!r}, episodes=500, workers=1, progress=False))\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            time.sleep(0.2)
            try:
                if EpisodeStore.open(path).n_episodes >= 3:
                    break
            except DpkitError:
                pass
        time.sleep(0.13)                     # land somewhere inside an episode
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    store = EpisodeStore.open(path, verify=True)
    n = store.n_episodes
    assert n >= 3
    for i in range(n):
        assert store.lengths()[i] > 0
    appended = EpisodeStore.open(path, mode="a")
    appended.append_episode({k: np.asarray(v) for k, v in store.episode(0).items()})
    assert EpisodeStore.open(path, verify=True).n_episodes == n + 1
