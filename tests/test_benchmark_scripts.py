"""benchmarks/distill_cost.py (distillation and training re-timed in one run) and benchmarks/precision.py (--precision paired with fp32), on tiny inputs."""

import json
import shutil

import pytest

from conftest import load_repo_script, run_cli


@pytest.mark.slow
def test_distill_cost_times_both_and_keeps_the_experiment_s_own(tmp_path, tiny_policy, tiny_store, capsys):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copytree(tiny_policy, run / "teacher")
    cfg = (run / "teacher" / "train_config.yaml").read_text()
    (run / "teacher" / "train_config.yaml").write_text(cfg.replace(str(tiny_store.parent / "policy"), str(run / "teacher")))
    code, _, err = run_cli(["distill", str(run / "teacher"), "--out", str(run / "student"), "--steps_per_stage", "2",
                            "--start_steps", "4", "--progress", "false"], capsys)
    assert code == 0, err
    (run / "experiment_log.json").write_text(json.dumps({"steps": [
        {"kind": "train", "name": "teacher", "seconds": 100.0}, {"kind": "distill", "name": "student", "seconds": 5.0}]}))
    before = (run / "student" / "policy" / "policy.json").read_text()
    mod = load_repo_script("benchmarks/distill_cost.py")
    out = tmp_path / "cost.json"
    assert mod.main([str(run), "--short", "2", "--long", "6", "--out", str(out)]) == 0
    row = json.loads(out.read_text())["rows"][0]
    assert row["teacher_steps"] == 12 and row["distill_seconds"] > 0 and row["train_seconds_estimated"] > 0
    assert row["cost_fraction"] == pytest.approx(row["distill_seconds"] / row["train_seconds_estimated"])
    assert row["logged"]["cost_fraction"] == pytest.approx(0.05)
    assert (run / "student" / "policy" / "policy.json").read_text() == before    # the run's own student untouched
    with pytest.raises(SystemExit, match="not found"):
        mod.main([str(tmp_path / "nowhere")])


@pytest.mark.slow
def test_precision_benchmark_pairs_each_precision_with_fp32(tmp_path, tiny_policy):
    mod = load_repo_script("benchmarks/precision.py")
    out = tmp_path / "p"
    assert mod.main([f"{tiny_policy}@2", "--names", "p", "--episodes", "2", "--workers", "0", "--out", str(out),
                     "--precisions", "fp32,bf16", "--publish", str(tmp_path / "pub.json")]) == 0
    doc = json.loads((tmp_path / "pub.json").read_text())
    assert [(r["policy"], r["precision"]) for r in doc["rows"]] == [("p", "fp32"), ("p", "bf16")]
    assert "vs_fp32" not in doc["rows"][0] and doc["rows"][1]["vs_fp32"]["episodes"] == 2
    assert json.loads((out / "bf16" / "summary.json").read_text())["policies"][0]["precision"] == "bf16"
    with pytest.raises(SystemExit, match="start with fp32"):
        mod.main([str(tiny_policy), "--out", str(out), "--precisions", "bf16"])
