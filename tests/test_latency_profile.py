"""Latency profiles: a call costs a + b * NFE (+ c per extra row) of simulated time."""

import json

import pytest

from conftest import run_cli
from dpkit.config import DpkitError
from dpkit.eval.latency import charge, fit_profile, load_profile


def test_seed_profile_reproduces_the_seed_call_times():
    prof = load_profile("rtx3080-seed")
    assert charge(prof, 10) == pytest.approx(0.154) and charge(prof, 2) == pytest.approx(0.053)
    assert charge(prof, 1) == pytest.approx(0.053 - 0.012625)


def test_fit_recovers_a_line_and_refuses_one_step_count(tmp_path):
    samples = [(k, 1, 0.004 + 0.0025 * k) for k in (1, 2, 4, 10)]
    prof = fit_profile(samples, "x", "test")
    assert prof["a_s"] == pytest.approx(0.004) and prof["b_s"] == pytest.approx(0.0025) and prof["c_s"] == 0
    with pytest.raises(DpkitError, match="two or more step counts"):
        fit_profile([(2, 1, 0.1), (2, 1, 0.2)], "x", "test")
    path = tmp_path / "p.json"
    path.write_text(json.dumps(prof))
    assert load_profile(str(path))["b_s"] == pytest.approx(0.0025)
    path.write_text(json.dumps({"a_s": -1, "b_s": 0}))
    with pytest.raises(DpkitError, match="non-negative"):
        load_profile(str(path))
    with pytest.raises(DpkitError, match="unknown latency profile"):
        load_profile("no-such-gpu")


def test_dpkit_profile_measures_and_saves_a_profile_eval_reads(tiny_policy, tmp_path, capsys):
    out = tmp_path / "here.json"
    code, stdout, err = run_cli(["profile", str(tiny_policy), "--steps", "1,4", "--runs", "2", "--name", "here",
                                 "--out", str(out)], capsys)
    assert code == 0, err
    assert "K=  4 (NFE 4)" in stdout and f"wrote {out}" in stdout
    prof = load_profile(str(out))
    assert prof["name"] == "here" and prof["a_s"] >= 0 and prof["b_s"] >= 0
    saved = json.loads(out.read_text())
    assert [s[0] for s in saved["samples"]] == [1, 4] and all(s[2] > 0 for s in saved["samples"])
    code, _, err = run_cli(["profile", str(tiny_policy), "--steps", "2", "--out", str(tmp_path / "x.json")], capsys)
    assert code == 2 and "two or more step counts" in err


@pytest.mark.slow
def test_profile_latency_charges_each_call_its_own_steps(tiny_policy, tmp_path, capsys):
    """Every call of a K-step policy costs a + b K: the episode's simulated time is its
    control steps plus calls * (a + b K), so K = 4 loses more time than K = 1."""
    prof = tmp_path / "slow-gpu.json"
    prof.write_text(json.dumps({"name": "slow", "a_s": 0.1, "b_s": 0.05, "c_s": 0.0}))
    sims = {}
    for k in (1, 4):
        out = tmp_path / f"k{k}"
        code, _, err = run_cli(["eval", str(tiny_policy), "--steps", str(k), "--episodes", "1", "--workers", "0",
                                "--latency", "profile", "--latency_profile", str(prof), "--out", str(out),
                                "--progress", "false", "--plots", "false"], capsys)
        assert code == 0, err
        ep = json.loads(next(out.glob("*/episodes.jsonl")).read_text().splitlines()[0])
        summary = json.loads((out / "summary.json").read_text())["policies"][0]
        assert summary["env"]["latency"] == "profile" and summary["env"]["latency_profile"] == str(prof)
        if not ep["success"]:
            assert ep["sim_time"] == pytest.approx(ep["steps"] / 20 + ep["calls"] * (0.1 + 0.05 * k), abs=1e-6)
        sims[k] = ep["sim_time"] - ep["steps"] / 20
    assert sims[4] > sims[1]
    code, _, err = run_cli(["eval", str(tiny_policy), "--latency", "profile", "--latency_profile", "nope",
                            "--out", str(tmp_path / "bad")], capsys)
    assert code == 2 and "unknown latency profile 'nope'" in err
