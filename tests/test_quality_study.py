"""The quality study's statistics (issue 31 item 4): rank correlation of each data-quality
score with success, its bootstrap interval and permutation p-value, from results files."""

import json

import numpy as np
import pytest

from dpkit.config import DpkitError
from dpkit.data.quality.study import load, rho_rows, scatter, study


def _results(path, seed, rates, scores, n=100):
    rng = np.random.default_rng(seed)
    pols = []
    for name, r in rates.items():
        k = int(round(r * n))
        ep = np.array([1] * k + [0] * (n - k))
        rng.shuffle(ep)
        pols.append({"name": name, "successes": k, "episodes": n, "episode_success": "".join(map(str, ep))})
    doc = {"vars": {"seed": seed}, "scores": {"scores": scores}, "evaluations": {"k10": {"policies": pols}}}
    path.write_text(json.dumps(doc))
    return path


def _scores(k=8):
    # smoothness orders the stores as their success does; coverage is the reverse; diversity constant
    return {f"s{i}": {"episodes": 100 - i, "smoothness": 10.0 * i, "coverage": 100.0 - 5 * i, "diversity": 50.0,
                      "error_handling": float((i * 37) % 11)} for i in range(k)}


def test_rho_rows_is_spearman_with_ties_and_nan_for_a_constant():
    from scipy.stats import spearmanr
    rng = np.random.default_rng(1)
    x, y = rng.integers(0, 4, size=(20, 9)).astype(float), rng.normal(size=(20, 9))
    want = [spearmanr(a, b).statistic for a, b in zip(x, y)]
    assert np.allclose(rho_rows(x, y), want)
    assert np.isnan(rho_rows(np.ones(5), np.arange(5.0))[0])


def test_study_finds_a_predictive_score_and_not_a_constant_one(tmp_path):
    scores = _scores()
    rates = {f"s{i}": 0.1 + 0.1 * i for i in range(8)}
    files = [_results(tmp_path / f"r{s}.json", s, {k: v + 0.02 * s for k, v in rates.items()}, scores)
             for s in (0, 1)]
    res = study(load(files), draws=2000)
    c = res["correlations"]
    assert c["smoothness"]["rho"] == pytest.approx(1.0) and c["coverage"]["rho"] == pytest.approx(-1.0)
    assert c["smoothness"]["p_permutation"] < 0.01 and c["smoothness"]["ci95"][0] > 0.5
    assert c["episodes"]["rho"] == pytest.approx(-1.0)
    assert c["diversity"]["rho"] is None and c["diversity"]["ci95"] is None
    assert abs(c["error_handling"]["rho"]) < 0.9 and c["error_handling"]["ci95"][0] < c["error_handling"]["rho"]
    row = next(r for r in res["stores"] if r["store"] == "s3")
    assert row["success_by_seed"] == pytest.approx([0.4, 0.42]) and row["pooled"]["successes"] == 82
    assert study(load(files), draws=2000) == res                              # seeded: the same every time
    assert scatter(res, tmp_path / "fig.png").stat().st_size > 10_000


def test_load_refuses_files_that_do_not_fit_together(tmp_path):
    scores = _scores(3)
    rates = {"s0": 0.5, "s1": 0.6, "s2": 0.7}
    a = _results(tmp_path / "a.json", 0, rates, scores)
    with pytest.raises(DpkitError, match="two results files of one training seed"):
        load([a, _results(tmp_path / "b.json", 0, rates, scores)])
    with pytest.raises(DpkitError, match="scores differently"):
        load([a, _results(tmp_path / "c.json", 1, rates, {**scores, "s0": {**scores["s0"], "smoothness": 1.0}})])
    with pytest.raises(DpkitError, match="not in every results file"):
        load([a, _results(tmp_path / "d.json", 2, {"s0": 0.5, "s1": 0.6}, scores)])
    with pytest.raises(DpkitError, match="no store of that name"):
        load([_results(tmp_path / "e.json", 3, {"zz": 0.5}, scores)])
    (tmp_path / "f.json").write_text(json.dumps({"evaluations": {}}))
    with pytest.raises(DpkitError, match="quality-study results file is needed"):
        load([tmp_path / "f.json"])


def test_the_benchmark_writes_the_study_and_the_start_split(tmp_path, capsys):
    import importlib.util
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("qvs", root / "benchmarks" / "quality_vs_success.py")
    qvs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(qvs)
    scores = _scores(3)
    rates = {"s0": 0.5, "s1": 0.6, "s2": 0.7}
    files, runs = [], []
    for seed in (0, 1):
        files.append(str(_results(tmp_path / f"r{seed}.json", seed, rates, scores, n=4)))
        run = tmp_path / f"run{seed}"
        for name in rates:
            (run / "k10" / name).mkdir(parents=True)
            lines = [json.dumps({"success": i % 2 == 0, "start": [0.3, y]}) for i, y in enumerate((0.2, 0.0, 0.3, -0.1))]
            (run / "k10" / name / "episodes.jsonl").write_text("\n".join(lines) + "\n")
        runs.append(str(run))
    out = tmp_path / "q.json"
    args = [*files, "--out", str(out), "--figure", "", "--draws", "200"]
    assert qvs.main(args + ["--split-y", "0.1"]) == 2                           # no run folders
    assert "one --runs folder per results file" in capsys.readouterr().err
    assert qvs.main(args + ["--runs", *runs, "--split-y", "0.1"]) == 0
    d = json.loads(out.read_text())
    assert d["start_split"]["stores"]["s1"] == {"from_y": [4, 4], "below_y": [0, 4]}    # 2 seeds x 2 episodes each
    assert d["inputs"] == files and d["command"].startswith("python benchmarks/quality_vs_success.py")
    assert qvs.main([files[0], files[0], "--out", str(out), "--figure", ""]) == 2    # one seed twice
