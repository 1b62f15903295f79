"""Store safety (issue 30): one writer at a time (the write lock), resumed recordings
continue the attempt index, hostile keys are refused, training checks the data first."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import SMALL_POLICY, run_cli
from dpkit.config import DpkitError
from dpkit.data.integrity import check_before_training
from dpkit.data.lock import LOCK
from dpkit.data.store import EpisodeStore

RECORD = [sys.executable, "-m", "dpkit", "record", "--workers", "1", "--progress", "false"]


def _wait_for(cond, timeout=60.0, proc=None):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return True
        if proc is not None and proc.poll() is not None:
            return cond()
        time.sleep(0.05)
    return False


def _popen(cmd):
    # SIGINT at its default in the child: a suite run as a shell background job ignores it
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _n_episodes(path) -> int:
    try:
        return EpisodeStore.open(path).n_episodes
    except DpkitError:              # not there yet
        return 0


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _state_store(path, episodes=3, T=20, zeros=False):
    store = EpisodeStore.create(path, {"observation_keys": {"lowdim": ["pos"], "image": []},
                                       "action_key": "action"})
    rng = np.random.default_rng(0)
    for e in range(episodes):
        arrays = {"pos": rng.normal(size=(T + e, 2)).astype(np.float32),
                  "action": rng.normal(size=(T + e, 2)).astype(np.float32)}
        if zeros:
            arrays["reward"] = np.zeros(T + e, np.float32)     # all fill value: no chunk file
        store.append_episode(arrays, {"seed": e})
    store.close()
    return store


# ---------------------------------------------------------------- 1. the write lock
@pytest.mark.slow
def test_concurrent_record_second_refused(tmp_path, capsys):
    # the first writer asks for far more episodes than it gets time for, so it is still
    # writing when the second tries however fast the machine (4 episodes once ended first);
    # Ctrl-C then ends it the way a user would
    out = tmp_path / "same.zarr"
    first = _popen(RECORD + ["--out", str(out), "--episodes", "500"])
    try:
        assert _wait_for(lambda: (out / LOCK).is_file(), proc=first), first.communicate()
        second = subprocess.run(RECORD + ["--out", str(out), "--episodes", "1"], capture_output=True,
                                text=True, timeout=120)
        assert first.poll() is None, "the first writer ended before the second tried"
        assert second.returncode == 2, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and f"pid {first.pid}" in lines[0], second.stderr
        assert _wait_for(lambda: _n_episodes(out) >= 1, proc=first)
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    assert not (out / LOCK).exists()                       # released by the first writer's end
    code, _, err = run_cli(["info", str(out), "--verify"], capsys)
    assert code == 0, err
    assert 1 <= EpisodeStore.open(out).n_episodes < 500


def test_stale_lock_taken_over_with_a_note(tmp_path, capsys):
    path = tmp_path / "s.zarr"
    _state_store(path, episodes=1)
    pid = _dead_pid()
    (path / LOCK).write_text(json.dumps({"pid": pid, "host": os.uname().nodename, "started": "then"}))
    store = EpisodeStore.open(path, mode="a")
    err = capsys.readouterr().err
    assert "stale" in err and f"pid {pid}" in err
    assert json.loads((path / LOCK).read_text())["pid"] == os.getpid()
    store.close()
    assert not (path / LOCK).exists()


def test_live_lock_refused_in_process_and_released_on_errors(tmp_path):
    path = tmp_path / "s.zarr"
    _state_store(path, episodes=1)
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (path / LOCK).write_text(json.dumps({"pid": other.pid, "host": os.uname().nodename, "started": "now"}))
        with pytest.raises(DpkitError, match=f"pid {other.pid}") as info:
            EpisodeStore.open(path, mode="a")
        assert "\n" not in str(info.value)
        (path / LOCK).unlink()
    finally:
        other.kill()
        other.wait()
    # an exception inside the writer releases the lock
    with pytest.raises(DpkitError):
        with EpisodeStore.open(path, mode="a") as store:
            assert (path / LOCK).is_file()
            store.append_episode({"pos": np.zeros((3, 2), np.float32)})   # lacks 'action'
    assert not (path / LOCK).exists()


@pytest.mark.slow
def test_ctrl_c_releases_the_lock(tmp_path):
    out = tmp_path / "c.zarr"
    proc = _popen(RECORD + ["--out", str(out), "--episodes", "500"])
    try:
        assert _wait_for(lambda: _n_episodes(out) >= 1, proc=proc)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / LOCK).exists()
    assert EpisodeStore.open(out, verify=True).n_episodes >= 1


# ---------------------------------------------------------------- 2. resumed recordings
@pytest.mark.slow
def test_record_after_kill9_repeats_no_seed(tmp_path, capsys):
    from dpkit.record.recorder import RecordConfig, record
    out = tmp_path / "r.zarr"
    record(RecordConfig(out=str(out), episodes=3, workers=1, progress=False))
    proc = subprocess.Popen(RECORD + ["--out", str(out), "--episodes", "500"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert _wait_for(lambda: _n_episodes(out) >= 5, proc=proc)
    finally:
        proc.kill()                                         # SIGKILL: no clean end, no session logged
        proc.wait()
    assert (out / LOCK).is_file()                           # left behind: stale now
    killed = EpisodeStore.open(out).n_episodes
    capsys.readouterr()
    record(RecordConfig(out=str(out), episodes=2, workers=1, progress=False))
    assert "stale" in capsys.readouterr().err
    store = EpisodeStore.open(out, verify=True)
    assert store.n_episodes == killed + 2
    seeds = store.meta("seed").tolist()
    assert len(set(seeds)) == len(seeds), seeds
    attempts = store.meta("attempt").tolist()
    assert len(set(attempts)) == len(attempts) and attempts == sorted(attempts), attempts


# ---------------------------------------------------------------- 3. key names
@pytest.mark.parametrize("key", ["", "a/b", "..", ".hidden", "zarr.json", "__x", "a\\b"])
def test_append_episode_refuses_hostile_keys(tmp_path, key):
    store = EpisodeStore.create(tmp_path / "k.zarr", {})
    with pytest.raises(DpkitError) as info:
        store.append_episode({key: np.zeros((3, 2), np.float32)})
    assert "cannot be a store key" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(DpkitError, match="cannot be a store key"):
        store.append_episode({"ok": np.zeros((3, 2), np.float32)}, {key: 1})
    assert store.n_episodes == 0 and store.keys == []


def test_append_episode_needs_the_declared_keys(tmp_path):
    store = EpisodeStore.create(tmp_path / "d.zarr", {"observation_keys": {"lowdim": ["pos"], "image": []},
                                                      "action_key": "act"})
    with pytest.raises(DpkitError, match="declared key 'act'"):
        store.append_episode({"pos": np.zeros((3, 2), np.float32), "action": np.zeros((3, 2), np.float32)})
    assert store.n_episodes == 0


# ---------------------------------------------------------------- 4. training checks the data
def test_train_refuses_a_deleted_chunk(tmp_path, capsys):
    path = tmp_path / "t.zarr"
    _state_store(path, episodes=3)
    chunk = path / "data" / "action" / "c" / "0" / "0"
    assert chunk.is_file()
    chunk.unlink()
    EpisodeStore.open(path)                                 # opening alone does not notice (zeros)
    code, _, err = run_cli(["train", "--data", str(path), "--out", str(tmp_path / "p"),
                            "--train.steps", "2", *SMALL_POLICY], capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "checksum" in lines[0] and "data/action chunk c/0/0 is missing" in lines[0], err
    assert not (tmp_path / "p" / "policy").exists()


def test_training_check_passes_a_never_written_zero_chunk_and_catches_a_changed_value(tmp_path):
    path = tmp_path / "z.zarr"
    _state_store(path, episodes=2, zeros=True)
    assert not (path / "data" / "reward" / "c").exists() or not any((path / "data" / "reward" / "c").rglob("*[0-9]"))
    store = EpisodeStore.open(path)
    check_before_training(store, store.load(["pos", "action"]))      # zeros never written: fine
    loaded = store.load(["pos", "action"])
    loaded["pos"][5, 0] += 1.0                                       # what a bit flip that decodes gives
    with pytest.raises(DpkitError, match="episode 0 fails its checksum"):
        check_before_training(store, loaded)
