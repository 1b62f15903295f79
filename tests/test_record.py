import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from dpkit.data.store import EpisodeStore
from dpkit.envs import PushCubeConfig
from dpkit.record.grid import GridExpert
from dpkit.record.recorder import RecordConfig, record, run_expert_episode
from dpkit.seeding import episode_seed
from dpkit.record.smooth import SmoothExpert


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(path)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@pytest.mark.slow
def test_same_seed_same_store_whatever_the_workers(tmp_path):
    a, b = tmp_path / "a.zarr", tmp_path / "b.zarr"
    record(RecordConfig(out=str(a), episodes=4, seed=7, workers=1, progress=False))
    record(RecordConfig(out=str(b), episodes=4, seed=7, workers=2, progress=False))
    for p in (a, b):
        (p / "record_config.yaml").unlink()
    assert _digest(a) == _digest(b)


def test_append_continues_attempts_and_keep_failed(tmp_path):
    path = tmp_path / "s.zarr"
    cfg = RecordConfig(out=str(path), episodes=2, seed=1, workers=1, env=PushCubeConfig(max_steps=30),
                       progress=False)
    cfg.keep_failed = True
    s1 = record(cfg)          # 30 steps are too few: failures kept
    assert s1["attempts"] == 2 and s1["kept"] == 2
    s2 = record(cfg)
    store = EpisodeStore.open(path)
    assert store.n_episodes == 4 and store.attrs["attempts"] == 4
    seeds = store.meta("seed").tolist()
    assert seeds == [episode_seed(1, i) for i in range(4)]    # appended attempts continue the sequence
    assert s2["episodes_in_store"] == 4


def test_experts_succeed_and_store_keys(env):
    for name in ("smooth", "grid"):
        arrays, facts = run_expert_episode(env, name, seed=episode_seed(0, 0))
        assert facts["success"], name
        assert set(arrays) >= {"ee_pos", "cube_pose", "joints", "action", "ee_target"}
        assert len(arrays["action"]) == facts["steps"]


def test_jitter_shakes_the_targets_reproducibly_and_the_smoothness_score_sees_it(env, tmp_path):
    from dpkit.data.quality import QualityConfig, score_store
    seed = episode_seed(0, 0)
    calm, _ = run_expert_episode(env, "smooth", seed=seed)
    shaken, facts = run_expert_episode(env, "smooth", seed=seed, jitter=0.004)
    again, _ = run_expert_episode(env, "smooth", seed=seed, jitter=0.004)
    assert np.array_equal(shaken["ee_target"], again["ee_target"])            # seeded
    first = np.abs(shaken["ee_target"][0] - calm["ee_target"][0])     # the same state: only the shake differs
    assert (first > 0).all() and (first < 5 * 0.004).all(), first
    scores = {}
    for jitter in (0.0, 0.006):
        path = tmp_path / f"j{jitter}.zarr"
        record(RecordConfig(out=str(path), episodes=3, workers=1, jitter=jitter, progress=False))
        store = EpisodeStore.open(path)
        assert store.attrs["recordings"][-1]["jitter"] == jitter
        scores[jitter] = score_store(str(path), QualityConfig()).dataset["smoothness"]
    assert scores[0.006] < scores[0.0] - 5, scores


def test_jitter_out_of_range_is_one_line(tmp_path, capsys):
    code, _, err = run_cli(["record", "--out", str(tmp_path / "x.zarr"), "--jitter", "0.5"], capsys)
    assert code == 2 and "--jitter 0.5" in err and len(err.strip().splitlines()) == 1


def test_both_push_strategies_are_chosen():
    cfg = PushCubeConfig()
    for cls in (SmoothExpert, GridExpert):
        seen = set()
        for i in range(40):
            rng = np.random.default_rng(i)
            y = rng.uniform(0.1, 0.35) * rng.choice([-1, 1])
            ex = cls(cfg, rng)
            ex.reset({"ee_pos": np.array([0.2, 0.0]), "cube_pose": np.array([0.33, y, 0.0])})
            seen.add(ex.strategy)
        assert {"forward_sideways", "sideways_forward"} <= seen, cls


def test_cli_record_and_info_json(tmp_path, capsys):
    path = tmp_path / "c.zarr"
    code, out, err = run_cli(["record", "--out", str(path), "--episodes", "2", "--workers", "1"], capsys)
    assert code == 0 and "successful" in out
    code, out, _ = run_cli(["info", str(path), "--json"], capsys)
    info = json.loads(out)
    assert code == 0 and info["episodes"] == 2 and info["steps"] > 0
    assert (path / "record_config.yaml").is_file()


@pytest.mark.parametrize("argv,needle", [
    (["--obs", "state,depth"], "unknown observation mode 'depth'"),
    (["--env.action_mode", "torque"], "unknown action mode 'torque'"),
    (["--expert", "wizard"], "unknown expert 'wizard'"),
    (["--episodes", "lots"], "expected an integer"),
])
def test_cli_bad_input_is_one_line_and_store_unchanged(tmp_path, capsys, argv, needle):
    path = tmp_path / "s.zarr"
    run_cli(["record", "--out", str(path), "--episodes", "1", "--workers", "1"], capsys)
    before = _digest(path)
    code, out, err = run_cli(["record", "--out", str(path), *argv], capsys)
    assert code == 2 and needle in err
    assert len(err.strip().splitlines()) == 1
    assert _digest(path) == before


def test_cli_refuses_bad_stores(tmp_path, capsys):
    path = tmp_path / "s.zarr"
    run_cli(["record", "--out", str(path), "--episodes", "1", "--workers", "1"], capsys)
    meta = json.loads((path / "zarr.json").read_text())
    meta["attributes"]["schema_version"] = 0
    (path / "zarr.json").write_text(json.dumps(meta))
    before = _digest(path)
    for cmd in (["info", str(path)], ["record", "--out", str(path), "--episodes", "1"]):
        code, _, err = run_cli(cmd, capsys)
        assert code == 2 and "schema version 0" in err and len(err.strip().splitlines()) == 1
    assert _digest(path) == before
    store2 = tmp_path / "nan.zarr"
    run_cli(["record", "--out", str(store2), "--episodes", "1", "--workers", "1"], capsys)
    s = EpisodeStore.open(store2, mode="a")
    s.array("ee_pos")[3] = np.array([np.nan, 0.0], dtype=np.float32)
    before = _digest(store2)
    code, _, err = run_cli(["info", str(store2)], capsys)
    assert code == 2 and "data/ee_pos has NaN/inf at index 3" in err
    code, _, err = run_cli(["record", "--out", str(store2), "--episodes", "1"], capsys)
    assert code == 2 and _digest(store2) == before
    (store2 / "data" / "ee_pos" / "zarr.json").write_text("garbage")
    code, _, err = run_cli(["info", str(store2)], capsys)
    assert code == 2 and "cannot read" in err and len(err.strip().splitlines()) == 1


def test_even_starts_spread_over_the_region_where_random_ones_may_thin_a_band():
    from dpkit.record.starts import even_start
    region = ((0.28, 0.40), (-0.35, 0.35))
    pts = np.array([even_start(0, i, *region) for i in range(199)])
    assert (pts[:, 0] >= 0.28).all() and (pts[:, 0] <= 0.40).all() and (pts[:, 1] >= -0.35).all()
    assert np.array_equal(pts, [even_start(0, i, *region) for i in range(199)])             # seeded
    assert not np.allclose(pts, [even_start(1, i, *region) for i in range(199)])            # another seed, another set
    for axis, (lo, hi) in enumerate(region):                  # 7 bands along each axis: each within 3 of its share
        counts = np.histogram(pts[:, axis], bins=7, range=(lo, hi))[0]
        assert np.abs(counts - 199 / 7).max() <= 3, (axis, counts)
    grid = np.histogram2d(pts[:, 0], pts[:, 1], bins=(3, 7), range=region)[0]            # and jointly: no thin cell
    assert grid.min() >= 0.75 * 199 / 21, grid


def test_an_even_recording_starts_each_attempt_at_its_point_and_logs_it(tmp_path):
    from dpkit.record.starts import even_start
    path = tmp_path / "even.zarr"
    cfg = RecordConfig(out=str(path), episodes=3, seed=4, workers=1, starts="even", keep_failed=True,
                       env=PushCubeConfig(max_steps=5), progress=False)
    record(cfg)
    record(cfg)                                                  # appending continues the sequence
    store = EpisodeStore.open(path)
    for i in range(6):
        first = store.episode(i)["cube_pose"][0]
        assert np.allclose(first[:2], even_start(4, i, cfg.env.start_x, cfg.env.start_y), atol=1e-4), i
    assert [r["starts"] for r in store.attrs["recordings"]] == ["even", "even"]


def test_unknown_starts_and_even_teleop_are_one_line(tmp_path, capsys):
    code, _, err = run_cli(["record", "--out", str(tmp_path / "x.zarr"), "--starts", "sobol"], capsys)
    assert code == 2 and "unknown --starts 'sobol'" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["record", "--out", str(tmp_path / "y.zarr"), "--starts", "even",
                            "--expert", "teleop-mouse"], capsys)
    assert code == 2 and "teleop" in err and len(err.strip().splitlines()) == 1
