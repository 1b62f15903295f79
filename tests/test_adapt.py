"""Adaptive inference: criticality from coverage, steps/speed per call, logged in evaluation."""

import json
import time

import numpy as np
import pytest

from conftest import load_repo_script, run_cli
from dpkit.adapt.adaptive import AdaptiveConfig, AdaptivePolicy
from dpkit.adapt.criticality import CriticalityEstimator
from dpkit.data.store import EpisodeStore
from dpkit.factory import load_policy


def _line_store(tmp_path):
    """Demonstrations with the cube only on the line y = 0, x in [0.3, 0.6]."""
    s = EpisodeStore.create(tmp_path / "line.zarr", {"env_config": {}})
    rng = np.random.default_rng(0)
    for e in range(6):
        x = np.linspace(0.3, 0.6, 50)
        cube = np.stack([x, 0.002 * rng.normal(size=50), np.zeros(50)], 1).astype(np.float32)
        ee = (cube[:, :2] - [0.04, 0.0]).astype(np.float32)
        s.append_episode({"cube_pose": cube, "ee_pos": ee})
    return s


def test_criticality_is_low_on_the_data_and_high_off_it(tmp_path):
    est = CriticalityEstimator.fit(_line_store(tmp_path))
    on = est(np.array([[0.45, 0.0]]), np.array([[0.41, 0.0]]))
    off = est(np.array([[0.45, 0.3]]), np.array([[0.41, 0.3]]))
    assert on[0] < 0.2 and off[0] == 1.0
    t = time.perf_counter()
    for _ in range(200):
        est(np.array([[0.45, 0.1]]), np.array([[0.41, 0.1]]))
    assert (time.perf_counter() - t) / 200 < 2e-3          # cheap at run time
    est.save(tmp_path)
    again = CriticalityEstimator.load(tmp_path)
    assert np.allclose(again(np.array([[0.45, 0.3]]), np.array([[0.41, 0.3]])), off)


@pytest.mark.slow
def test_adaptive_policy_maps_criticality_to_steps_and_speed(tiny_policy, tmp_path):
    base = load_policy(tiny_policy)
    est = CriticalityEstimator.fit(_line_store(tmp_path))
    pol = AdaptivePolicy(base, AdaptiveConfig(base_steps=1, max_steps=5, min_speed=0.5), estimator=est)
    obs = {"ee_pos": np.array([[[0.41, 0.0]] * 2, [[0.41, 0.3]] * 2], np.float32),
           "cube_pose": np.array([[[0.45, 0.0, 0.0]] * 2, [[0.45, 0.3, 0.0]] * 2], np.float32)}
    chunk = pol.predict_chunk(obs)
    assert chunk.shape == (2, 16, 2)
    info = pol.last_info
    assert info["steps"][0] == 1 and info["steps"][1] == 5
    assert info["speed"][0] == pytest.approx(1.0, abs=0.1) and info["speed"][1] == pytest.approx(0.5)
    assert info["nfe"] == [1, 5]
    conf = AdaptivePolicy(base, AdaptiveConfig(source="confidence", base_steps=1, max_steps=3, probes=2))
    conf.predict_chunk(obs)
    assert all(1 <= k <= 3 for k in conf.last_info["steps"]) and conf.last_info["nfe"][0] >= 2


@pytest.mark.slow
def test_adapt_cli_and_eval_log_every_call(tiny_policy, tmp_path, capsys):
    out = tmp_path / "adaptive"
    code, text, err = run_cli(["adapt", str(tiny_policy), "--out", str(out), "--adaptive.max_steps", "3",
                               "--adaptive.min_speed", "0.6"], capsys)
    assert code == 0, err
    code, text, err = run_cli(["eval", str(out), "--episodes", "2", "--group", "2", "--workers", "1",
                               "--out", str(tmp_path / "ev"), "--progress", "false"], capsys)
    assert code == 0, err
    summary = json.loads((tmp_path / "ev" / "summary.json").read_text())
    name = summary["policies"][0]["name"]
    rows = [json.loads(r) for r in (tmp_path / "ev" / name / "episodes.jsonl").read_text().splitlines()]
    log = rows[0]["call_log"]
    assert len(log) == rows[0]["calls"] and {"steps", "criticality", "speed"} <= set(log[0])
    assert 1.0 <= summary["policies"][0]["nfe_per_call"] <= 3.0


def test_adaptive_benchmark_splits_by_start_box(tmp_path, capsys):
    bench = load_repo_script("benchmarks/adaptive.py")
    folder = tmp_path / "ev" / "ad"
    folder.mkdir(parents=True)
    eps = [  # two in the box (one success), two outside (both successes)
        {"success": True, "start": [0.30, 0.20], "nfe": 6, "calls": 2,
         "call_log": [{"steps": 2, "criticality": 0.0, "speed": 1.0}, {"steps": 4, "criticality": 1.0, "speed": 0.5}]},
        {"success": False, "start": [0.35, 0.25], "nfe": 8, "calls": 2,
         "call_log": [{"steps": 4, "criticality": 1.0, "speed": 0.5}, {"steps": 4, "criticality": 1.0, "speed": 0.5}]},
        {"success": True, "start": [0.30, -0.20], "nfe": 4, "calls": 2, "call_log": [{"steps": 2}, {"steps": 2}]},
        {"success": True, "start": [0.39, 0.00], "nfe": 4, "calls": 2},
    ]
    (folder / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in eps))
    out = tmp_path / "r.json"
    assert bench.main([str(folder), "--box", "0.28,0.40,0.12,0.30", "--out", str(out)]) == 0
    row = json.loads(out.read_text())["policies"][0]
    assert row["all"]["successes"] == 3 and row["nfe_per_call"] == pytest.approx(22 / 8)
    assert (row["in_box"]["n"], row["in_box"]["successes"]) == (2, 1)
    assert (row["outside_box"]["n"], row["outside_box"]["successes"]) == (2, 2)
    assert row["criticality_mean"] == {"success": 0.5, "failure": 1.0}
    assert row["calls_per_k"] == {"2": 1, "4": 3} and row["mean_speed"] == pytest.approx(0.625)
    assert "gap 50.0 %" in capsys.readouterr().out
