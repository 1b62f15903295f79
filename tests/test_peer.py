"""The peer comparison's own tools (issue 33), without LeRobot: a record-gym store exported as the
LeRobot dataset LeRobot trains on, the Lunar Lander env and its success rule, and the table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import load_repo_script, run_cli

ROOT = Path(__file__).resolve().parents[1]
ENV = ["--env-id", "DpkitTest/PointReach-v0", "--env-module", "generic_env"]


def test_a_gym_store_exports_with_named_state_and_env_state(tmp_path, capsys):
    store = tmp_path / "toy.zarr"
    code, _, err = run_cli(["record-gym", *ENV, "--expert", "generic_env:expert", "--episodes", "3",
                            "--seed", "0", "--out", str(store)], capsys)
    assert code == 0, err
    out = tmp_path / "toy-lerobot"
    script = str(ROOT / "benchmarks" / "peer" / "export_store.py")
    done = subprocess.run([sys.executable, script, str(store), str(out), "--state", "pos", "--env-state", "goal"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    peer = json.loads((out / "meta" / "peer.json").read_text())
    assert peer["inputs"] == {"observation.state": ["pos"], "observation.environment_state": ["goal"]}
    assert peer["meta"]["gym"]["env_id"] == "DpkitTest/PointReach-v0"
    assert peer["meta"]["policy_config"]["lowdim_inputs"] == ["pos", "goal"]
    assert peer["obs_shapes"] == {"pos": [2], "goal": [2]}
    # what was written reads back (dpkit's own LeRobot v3 reader) as the store's numbers
    back = tmp_path / "back.zarr"
    code, _, err = run_cli(["import", str(out), "--out", str(back), "--format", "lerobot"], capsys)
    assert code == 0, err
    from dpkit.data.store import EpisodeStore
    a, b = EpisodeStore.open(store), EpisodeStore.open(back)
    assert a.n_episodes == b.n_episodes == 3
    for i in range(3):
        ea, eb = a.episode(i, ["pos", "goal", "action"]), b.episode(i, ["observation.state",
                                                                      "observation.environment_state", "action"])
        np.testing.assert_array_equal(eb["observation.state"], ea["pos"])
        np.testing.assert_array_equal(eb["observation.environment_state"], ea["goal"])
        np.testing.assert_array_equal(eb["action"], ea["action"])
    # a gym store without the mapping is refused in one line
    done = subprocess.run([sys.executable, script, str(store), str(tmp_path / "x")], capture_output=True, text=True)
    assert done.returncode != 0 and "needs --state and --env-state" in done.stderr
    assert not (tmp_path / "x").exists()


def test_a_push_cube_store_exports_its_rgb_camera_for_an_image_policy(tmp_path, capsys):
    from dpkit.data.store import EpisodeStore
    from dpkit.envs.config import PushCubeConfig
    from dpkit.record.recorder import RecordConfig, record
    store = tmp_path / "rgb.zarr"
    record(RecordConfig(out=str(store), episodes=2, workers=1, obs=("state", "rgb"),
                        env=PushCubeConfig(image_size=24), progress=False))
    script = str(ROOT / "benchmarks" / "peer" / "export_store.py")
    out = tmp_path / "rgb-lerobot"
    done = subprocess.run([sys.executable, script, str(store), str(out), "--rgb"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    peer = json.loads((out / "meta" / "peer.json").read_text())
    assert peer["inputs"] == {"observation.state": "ee_pos", "observation.image": "rgb"}
    assert peer["meta"]["policy_config"] == {"obs": ["rgb"]}      # dpkit eval renders the camera
    sys.path.insert(0, str(ROOT / "benchmarks" / "peer"))
    try:
        peer_meta = load_repo_script("benchmarks/peer/peer_meta.py")
    finally:
        sys.path.pop(0)
    assert peer_meta.obs_shapes(peer) == {"ee_pos": [2], "rgb": [24, 24, 3]}
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"]["observation.image"]["dtype"] == "image"
    assert "observation.environment_state" not in info["features"]
    back = tmp_path / "back.zarr"
    code, _, err = run_cli(["import", str(out), "--out", str(back), "--format", "lerobot"], capsys)
    assert code == 0, err
    a, b = EpisodeStore.open(store), EpisodeStore.open(back)
    for i in range(2):
        ea, eb = a.episode(i, ["ee_pos", "rgb"]), b.episode(i, ["observation.state", "observation.image"])
        np.testing.assert_array_equal(eb["observation.image"], ea["rgb"])       # PNG: lossless
        np.testing.assert_array_equal(eb["observation.state"], ea["ee_pos"].astype(np.float32))
    # a store without images is refused in one line
    state = tmp_path / "state.zarr"
    record(RecordConfig(out=str(state), episodes=1, workers=1, progress=False))
    done = subprocess.run([sys.executable, script, str(state), str(tmp_path / "x"), "--rgb"],
                          capture_output=True, text=True)
    assert done.returncode != 0 and "has no 'rgb' images" in done.stderr


def test_lunar_lander_success_is_a_good_landing_only():
    pytest.importorskip("Box2D")
    sys.path.insert(0, str(ROOT / "benchmarks" / "peer"))
    try:
        lunar = load_repo_script("benchmarks/peer/lunar_lander.py")
    finally:
        sys.path.pop(0)
    import gymnasium as gym
    env = gym.make(lunar.ENV_ID)
    obs, _ = env.reset(seed=0)
    for _ in range(1000):                          # Gymnasium's heuristic lands: a success at the end only
        obs, reward, terminated, truncated, info = env.step(lunar.expert(obs, env))
        if terminated or truncated:
            break
        assert not info["is_success"]
    assert terminated and info["is_success"] and reward == 100
    obs, _ = env.reset(seed=0)
    for _ in range(1000):                          # no engine: it falls and crashes, never a success
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        assert not info["is_success"]
        if terminated or truncated:
            break
    assert terminated and reward == -100


def _evaluation(folder: Path, name: str, successes: list[bool], returns: list[float]) -> None:
    (folder / name).mkdir(parents=True)
    with open(folder / name / "episodes.jsonl", "w") as f:
        for i, (ok, ret) in enumerate(zip(successes, returns)):
            f.write(json.dumps({"episode": i, "seed": 100 + i, "success": ok, "steps": 10, "return": ret}) + "\n")
    n = len(successes)
    (folder / "summary.json").write_text(json.dumps({"policies": [{
        "name": name, "successes": sum(successes), "episodes": n, "success_rate": sum(successes) / n,
        "train_seconds": 100.0}]}))


def test_peer_table_pairs_episodes_and_pools_returns(tmp_path):
    runs = tmp_path / "peer"
    dp = {0: [True, True, False, True], 1: [True, False, True, True]}
    lr = {0: [False, True, False, False], 1: [True, True, False, False]}
    for s in (0, 1):
        _evaluation(runs / f"ev-dp-s{s}", f"dp-s{s}", dp[s], [250.0 if ok else -50.0 for ok in dp[s]])
        _evaluation(runs / f"ev-lr-s{s}", f"lr-s{s}", lr[s], [240.0 if ok else -100.0 for ok in lr[s]])
        (runs / f"lr-s{s}").mkdir()
        (runs / f"lr-s{s}" / "train_time.json").write_text(json.dumps({"wall_s": 400.0, "steps": 30, "batch": 4}))
    mod = load_repo_script("benchmarks/peer_lerobot.py")
    out = tmp_path / "benchmarks" / "results" / "peer_lerobot_lander.json"
    out.parent.mkdir(parents=True)
    mod.main(["table", str(runs), "--dpkit", str(runs), "--dpkit-variant", "dp", "--store-name", "toy",
              "--out", str(out)])
    d = json.loads(out.read_text())
    assert d["dpkit"]["per_seed"] == {"0": 0.75, "1": 0.75} and d["lerobot"]["pooled"]["successes"] == 3
    assert d["dpkit"]["mean_return"] == pytest.approx((6 * 250 - 2 * 50) / 8)
    assert d["lerobot"]["mean_return"] == pytest.approx((3 * 240 - 5 * 100) / 8)
    p = d["paired_dpkit_vs_lerobot"]
    assert (p["episodes"], p["a_only"], p["b_only"]) == (8, 4, 1)
    assert d["lerobot"]["samples_per_s"]["0"] == pytest.approx(30 * 4 / 400)
    render = load_repo_script("scripts/render_results.py")
    table = render.RENDERERS["peer-lerobot-lander"](tmp_path)
    assert "| mean return |" in table and "| 175 |" in table and "| 28 |" in table
    assert "dpkit alone succeeds in 4, LeRobot alone in 1" in table
