"""Failure modes of push-cube episodes (dpkit.eval.failures): each mode from a path made
to show it, the counts in an evaluation's summary, the figure."""

import json

import numpy as np
import pytest

from dpkit.envs.config import PushCubeConfig
from dpkit.eval.failures import MODES, classify, failure_modes, plot_failures

TARGET = (0.60, 0.0)


def line(a, b, n):
    return np.linspace(a, b, n).round(4).tolist()


def record(cube, ee=None, success=False, **kw):
    r = {"success": success, "trajectory": cube, "start": cube[0], "end": cube[-1], "crashed": False}
    if ee is not None:
        r["ee_trajectory"] = ee
    r.update(kw)
    return r


def stop_at(a, b, n_move, n_still):
    return line(a, b, n_move) + [list(b)] * n_still


CASES = {
    "untouched": record([[0.30, 0.10]] * 100 + [[0.302, 0.10]] * 5),
    "near miss": record(line((0.30, 0.10), (0.63, 0.0), 100)),
    "overshot": record(line((0.30, 0.0), (0.58, 0.0), 60) + line((0.58, 0.0), (0.58, 0.2), 60)),
    "left the cube": record(stop_at((0.30, 0.2), (0.40, 0.2), 50, 60),
                            ee=line((0.25, 0.2), (0.37, 0.2), 50) + line((0.37, 0.2), (0.30, -0.2), 60)),
    "stuck at the cube": record(stop_at((0.30, 0.2), (0.40, 0.2), 50, 60),
                                ee=line((0.25, 0.2), (0.365, 0.2), 50) + [[0.365, 0.2]] * 60),
    "still pushing": record(line((0.30, 0.3), (0.40, 0.3), 110)),
    "crashed": {"success": False, "crashed": True, "trajectory": []},
}


@pytest.mark.parametrize("mode", sorted(CASES))
def test_each_mode_is_recognised(mode):
    assert classify(CASES[mode], TARGET) == mode


def test_successes_and_unlogged_paths_get_no_mode():
    assert classify(record(line((0.3, 0.0), (0.6, 0.0), 50), success=True), TARGET) is None
    assert classify({"success": False, "trajectory": []}, TARGET) is None
    # an older record without the arm's path: a stopped cube counts as "stuck at the cube"
    old = dict(CASES["left the cube"])
    del old["ee_trajectory"]
    assert classify(old, TARGET) == "stuck at the cube"


def test_counts_add_up_and_unlogged_evaluations_give_none():
    recs = list(CASES.values()) + [record(line((0.3, 0.0), (0.6, 0.0), 50), success=True)]
    got = failure_modes(recs, TARGET)
    assert got["counts"] == {m: 1 for m in MODES}
    assert got["failures"] == len(CASES) and got["episodes"] == len(CASES) + 1 and got["unclassified"] == 0
    assert failure_modes([{"success": False}, {"success": True}], TARGET) is None
    assert failure_modes([{"success": True}], TARGET)["failures"] == 0


def test_figure_is_written(tmp_path):
    env = PushCubeConfig()
    rng = np.random.default_rng(0)
    recs = []
    for i in range(40):
        start = [float(rng.uniform(*env.start_x)), float(rng.uniform(*env.start_y))]
        end = list(TARGET) if i % 3 else [start[0] + 0.05, start[1]]
        recs.append(record(line(start, end, 80), success=bool(i % 3)))
    path = plot_failures(recs, env, "t", tmp_path / "f" / "failures.png")
    assert path.is_file() and path.stat().st_size > 10_000
    assert plot_failures([{"success": False}], env, "t", tmp_path / "g.png") is None


def test_an_evaluation_writes_failure_modes_and_the_figure(tiny_policy, tmp_path, capsys):
    """A real evaluation of a barely trained policy: its summary counts every failure in
    one mode, its episodes log the arm's path, and the figure lies beside the trajectories."""
    from conftest import run_cli

    code, _, err = run_cli(["eval", str(tiny_policy), "--steps", "2", "--episodes", "4", "--seed", "3",
                            "--workers", "1", "--progress", "false", "--names", "p", "--out", str(tmp_path / "ev"),
                            "--env_overrides.max_steps", "30"], capsys)
    assert code == 0, err
    summ = json.loads((tmp_path / "ev" / "p" / "summary.json").read_text())
    modes = summ["failure_modes"]
    assert modes["episodes"] == 4 and modes["unclassified"] == 0
    assert sum(modes["counts"].values()) == modes["failures"] == 4 - summ["successes"]
    ep = json.loads((tmp_path / "ev" / "p" / "episodes.jsonl").read_text().splitlines()[0])
    assert len(ep["ee_trajectory"]) == len(ep["trajectory"]) and "start_yaw" in ep
    if modes["failures"]:
        assert (tmp_path / "ev" / "p" / "failures.png").is_file()


def test_the_failure_benchmark_pools_evaluations_and_splits_by_start(tmp_path):
    from conftest import load_repo_script
    bench = load_repo_script("benchmarks/failures.py")
    evals = []
    for k, cases in enumerate((["near miss", "overshot"], ["still pushing"])):
        d = tmp_path / f"ev{k}"
        (d / "p").mkdir(parents=True)
        recs = [dict(CASES[m], episode=i, seed=i, steps=240, final_dist=0.1, cube_path=0.3)
                for i, m in enumerate(cases)]
        recs.append(dict(record(line((0.3, -0.3), (0.6, 0.0), 50), success=True), episode=9, seed=9, steps=50,
                         final_dist=0.01, cube_path=0.4))
        (d / "p" / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
        (d / "summary.json").write_text(json.dumps({"policies": [{"name": "p"}]}))
        evals.append(str(d))
    doc = bench.main(evals + ["--out", str(tmp_path / "r.json"), "--figure", str(tmp_path / "f.png")])
    assert doc["pooled"]["counts"]["near miss"] == doc["pooled"]["counts"]["still pushing"] == 1
    assert doc["pooled"]["failures"] == 3 and doc["pooled"]["episodes"] == 5
    assert [v["failures"] for v in doc["per_policy"].values()] == [2, 1]
    band = doc["by_start_y"]["[-0.35, -0.20)"]
    assert band["episodes"] == 2 and band["success_rate"] == 1.0 and band["steps_success"] == 50
    assert json.loads((tmp_path / "r.json").read_text())["pooled"]["failures"] == 3
    assert (tmp_path / "f.png").is_file()
