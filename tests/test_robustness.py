"""Reliability (issue 30): every failure is one line and exit 2 (``--debug`` for the
traceback), Ctrl-C and closed pipes are quiet, bad numbers and broken checkpoints are
refused at the source, NaN/inf never passes silently, summary.json is strict JSON,
huge episode counts are bounded, and fault injection is an explicit eval option."""

import inspect
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import SMALL_POLICY, run_cli
from dpkit.config import DpkitError
from dpkit.data.store import EpisodeStore


def _one_line(err: str) -> str:
    """The single stderr line of a failed command (no traceback)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _state_store(path, episodes=3, recordings=()):
    """A tiny declared store: 2-d 'pos' inputs and 2-d actions."""
    store = EpisodeStore.create(path, {"observation_keys": {"lowdim": ["pos"], "image": []},
                                       "action_key": "action", "fps": 10.0, "recordings": list(recordings)})
    rng = np.random.default_rng(0)
    for e in range(episodes):
        T = 20 + e
        store.append_episode({"pos": rng.normal(size=(T, 2)).astype(np.float32),
                              "action": rng.normal(size=(T, 2)).astype(np.float32)}, {"seed": e})
    return store


def _checkpoint_copy(tiny_policy, tmp_path):
    from dpkit.policy.checkpoint import resolve
    ck = tmp_path / "ck"
    shutil.copytree(resolve(tiny_policy), ck)
    return ck


def _edit_weights(ck, edit):
    from safetensors.torch import load_file, save_file
    f = ck / "policy.safetensors"
    state = load_file(str(f))
    key = next(k for k, v in state.items() if v.is_floating_point() and v.ndim == 2)
    state[key] = edit(state[key])
    save_file(state, str(f))


# ------------------------------------------------------------ 1. the CLI's last line of defence
def test_unexpected_exception_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    import dpkit.cli.info as info

    def boom(cfg):
        raise ZeroDivisionError("float division by zero\nsecond line")
    monkeypatch.setattr(info, "run", boom)
    code, out, err = run_cli(["info", str(tmp_path)], capsys)
    assert code == 2
    assert _one_line(err) == ("dpkit info: error: ZeroDivisionError: float division by zero "
                              "(run with --debug for the traceback)")


def test_debug_anywhere_shows_the_traceback(tmp_path, monkeypatch):
    import dpkit.cli.info as info
    from dpkit.cli.main import main

    def boom(cfg):
        raise ZeroDivisionError("boom")
    monkeypatch.setattr(info, "run", boom)
    with pytest.raises(ZeroDivisionError, match="boom"):
        main(["info", str(tmp_path), "--debug"])
    monkeypatch.undo()
    with pytest.raises(DpkitError, match="not a dpkit store"):       # input errors too
        main(["--debug", "info", str(tmp_path / "nothing")])


def test_ctrl_c_says_finished_work_is_kept(tmp_path, capsys, monkeypatch):
    import dpkit.cli.info as info

    def interrupted(cfg):
        raise KeyboardInterrupt
    monkeypatch.setattr(info, "run", interrupted)
    code, out, err = run_cli(["info", str(tmp_path)], capsys)
    assert code == 130
    line = _one_line(err)
    assert "interrupted" in line and "finished work is kept" in line


def test_info_into_head_has_no_broken_pipe_traceback(tmp_path):
    # 5000 recording lines (~0.5 MB): far more than a pipe holds, so the writer meets the
    # closed pipe after `head` has gone
    recs = [{"expert": "smooth", "seed": i, "successes": 1, "attempts": 1, "kept": 1} for i in range(5000)]
    store = _state_store(tmp_path / "s.zarr", episodes=1, recordings=recs)
    cmd = f"'{sys.executable}' -m dpkit info '{store.path}' | head -1"
    r = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=60,
                       cwd=Path(__file__).parents[1])
    assert r.stdout.count("\n") == 1 and "1 episodes" in r.stdout
    assert r.stderr == "", r.stderr


# ------------------------------------------------------------ 2. refused at the source, in one line
def test_checkpoint_of_the_wrong_shape_is_one_line(tiny_policy, tmp_path, capsys):
    from dpkit.policy.diffusion_policy import load_diffusion_policy
    ck = _checkpoint_copy(tiny_policy, tmp_path)
    _edit_weights(ck, lambda t: torch.zeros(t.shape[0] + 1, t.shape[1]))
    with pytest.raises(DpkitError, match="weights do not match its config.*has shape"):
        load_diffusion_policy(ck)
    code, out, err = run_cli(["eval", str(ck), "--episodes", "1", "--workers", "0", "--progress", "false",
                              "--plots", "false", "--out", str(tmp_path / "ev")], capsys)
    assert code == 2 and "has shape" in _one_line(err) and "--debug" not in err


@pytest.mark.parametrize("flag,value,says", [
    ("--train.lr", "nan", "train.lr must be a finite number"),
    ("--train.lr", "-0.001", "train.lr must be positive"),
    ("--train.lr", "1e999", "train.lr must be a finite number"),
    ("--train.threads", "-2", "train.threads must be 0 or more"),
    ("--train.batch_size", "0", "train.batch_size must be positive"),
    ("--train.val_every", "0", "train.val_every must be positive"),
    ("--train.weight_decay", "-1", "train.weight_decay must be 0 or more"),
    ("--train.betas", "0.9,1.5", "train.betas must be two numbers in [0, 1)"),
    ("--train.val_fraction", "1", "train.val_fraction must be in [0, 1)"),
])
def test_bad_training_numbers_are_one_line(tmp_path, capsys, flag, value, says):
    store = _state_store(tmp_path / "s.zarr")
    out = tmp_path / "run"
    code, _, err = run_cli(["train", "--data", str(store.path), "--out", str(out), flag, value,
                            "--train.steps", "2", *SMALL_POLICY], capsys)
    assert code == 2 and says in _one_line(err), err
    assert not out.exists()                    # refused before anything was written


def test_train_validation_is_pure():
    from dpkit.policy.train_config import TrainConfig
    cfg = TrainConfig(data="/nonexistent/store.zarr", out="/nonexistent/run")    # no file is read
    before = repr(cfg)
    cfg.validate()
    assert repr(cfg) == before
    cfg.train.lr = float("nan")
    with pytest.raises(DpkitError, match="train.lr"):
        cfg.validate()


def test_eval_out_that_is_a_file_is_one_line(tiny_policy, tmp_path, capsys):
    f = tmp_path / "results.txt"
    f.write_text("mine")
    code, _, err = run_cli(["eval", str(tiny_policy), "--episodes", "1", "--workers", "0",
                            "--progress", "false", "--out", str(f)], capsys)
    assert code == 2 and "is a file" in _one_line(err) and "--debug" not in err
    assert f.read_text() == "mine"


def test_npz_key_named_zarr_json_is_refused(tmp_path, capsys):
    src = tmp_path / "npz"
    src.mkdir()
    np.savez(src / "ep0.npz", **{"zarr.json": np.zeros((4, 2), np.float32), "action": np.zeros((4, 2), np.float32)})
    code, _, err = run_cli(["import", str(src), "--out", str(tmp_path / "s.zarr")], capsys)
    assert code == 2 and "'zarr.json' cannot be a store key" in _one_line(err)
    assert not (tmp_path / "s.zarr").exists()


def test_normaliser_of_the_wrong_length_is_refused():
    from dpkit.policy.normalizer import Normalizer
    norm = Normalizer({"pos": {"min": [0.0], "max": [1.0]}})           # one value, data has three
    with pytest.raises(DpkitError, match="1 values per step but the data has 3"):
        norm.normalize("pos", torch.zeros(4, 3))
    with pytest.raises(DpkitError, match="1 values per step but the data has 3"):
        norm.unnormalize("pos", torch.zeros(4, 3))
    with pytest.raises(DpkitError, match="2 minima but 3 maxima"):
        Normalizer({"pos": {"min": [0.0, 0.0], "max": [1.0, 1.0, 1.0]}})
    ok = Normalizer({"pos": {"min": [0.0, 0.0, 0.0], "max": [2.0, 2.0, 2.0]}})
    assert torch.equal(ok.normalize("pos", torch.ones(4, 3)), torch.zeros(4, 3))


# ------------------------------------------------------------ 3. summary.json is strict JSON
def _strict(path):
    def refuse(constant):
        raise AssertionError(f"{path}: bare {constant} is not JSON")
    return json.loads(Path(path).read_text(), parse_constant=refuse)


def test_summary_json_has_null_not_nan(tiny_policy, tmp_path):
    from dpkit.eval.config import EvalConfig
    from dpkit.eval.evaluate import evaluate
    out = tmp_path / "ev"
    evaluate(EvalConfig(checkpoints=[str(tiny_policy)], out=str(out), episodes=1, steps=[2], group=1,
                        workers=0, progress=False, plots=False, env_overrides={"max_steps": 16}))
    doc = _strict(out / "summary.json")
    (p,) = doc["policies"]
    assert p["successes"] == 0 and p["trajectory_steps_success"] is None     # no success: no mean
    assert _strict(out / p["name"] / "summary.json")["trajectory_steps_success"] is None
    from dpkit.eval.summary import json_text
    assert json.loads(json_text({"a": [1.0, math.inf, {"b": -math.inf}], "c": (math.nan,)})) == \
        {"a": [1.0, None, {"b": None}], "c": [None]}


# ------------------------------------------------------------ 4. NaN/inf guards
def test_nan_loss_stops_training_naming_the_step(tmp_path, capsys, monkeypatch):
    from dpkit.policy.train import Trainer
    real, calls = Trainer._loss, []

    def loss(self, *a):
        calls.append(1)
        value = real(self, *a)
        return value * float("nan") if len(calls) >= 2 else value
    monkeypatch.setattr(Trainer, "_loss", loss)
    store = _state_store(tmp_path / "s.zarr")
    code, _, err = run_cli(["train", "--data", str(store.path), "--out", str(tmp_path / "run"),
                            "--train.steps", "4", "--train.ckpt_every", "1", "--train.val_every", "4",
                            "--train.threads", "1", *SMALL_POLICY], capsys)
    assert code == 2
    assert "training diverged: the loss is nan at step 2" in _one_line(err)
    lines = (tmp_path / "run" / "losses.jsonl").read_text().splitlines()
    assert [json.loads(x)["step"] for x in lines] == [1]          # the NaN step is not logged


def test_distill_refuses_a_nan_student(tiny_policy, tmp_path, capsys, monkeypatch):
    import copy
    import dpkit.distill.run as run

    def diverged(teacher, batches, per_epoch, cfg, log=print, on_stage=None):
        student = copy.deepcopy(teacher.model)
        with torch.no_grad():
            next(student.parameters()).fill_(float("nan"))
        return student, [{"loss": float("nan")}]
    monkeypatch.setattr(run, "distill_model", diverged)
    out = tmp_path / "student"
    code, _, err = run_cli(["distill", str(tiny_policy), "--out", str(out)], capsys)
    assert code == 2 and "weights hold NaN or inf" in _one_line(err)
    assert not (out / "policy").exists()


def test_checkpoint_with_nan_weights_is_refused(tiny_policy, tmp_path, capsys):
    from dpkit.policy.diffusion_policy import load_diffusion_policy
    ck = _checkpoint_copy(tiny_policy, tmp_path)
    _edit_weights(ck, lambda t: torch.full_like(t, float("inf")))
    with pytest.raises(DpkitError, match="weights hold NaN or inf"):
        load_diffusion_policy(ck)
    code, _, err = run_cli(["eval", str(ck), "--episodes", "1", "--workers", "0", "--progress", "false",
                            "--plots", "false", "--out", str(tmp_path / "ev")], capsys)
    assert code == 2 and "NaN or inf" in _one_line(err)             # not a 0 % success rate
    assert not (tmp_path / "ev" / "summary.json").exists()


# ------------------------------------------------------------ 5. huge episode counts
def test_huge_episode_count_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "r.zarr"
    code, _, err = run_cli(["record", "--out", str(out), "--episodes", "99999999999999999999999",
                            "--progress", "false"], capsys)
    assert code == 2 and "record in several runs" in _one_line(err)
    assert not out.exists()


def test_recording_jobs_are_made_lazily(monkeypatch):
    import dpkit.record.recorder as recorder
    monkeypatch.setattr(recorder, "JOBS_AT_ONCE", 3)
    monkeypatch.setattr(recorder, "_worker_run", lambda job: job)
    cfg = recorder.RecordConfig(out="unused.zarr", seed=5)
    results = recorder._attempts(None, cfg, 7, 10**15)       # a list of 10^15 jobs would never fit
    got = [next(results) for _ in range(5)]
    assert [job[2] for job in got] == [7, 8, 9, 10, 11]
    assert [job[1] for job in got] == [recorder.episode_seed(5, i) for i in range(7, 12)]


# ------------------------------------------------------------ 6. fault injection is an option
def test_crash_injection_is_an_eval_option_not_an_env_variable():
    import dpkit.eval.evaluate
    import dpkit.eval.workers
    from dpkit.eval.config import EvalConfig
    assert EvalConfig().crash_episode == -1                     # off unless a test asks
    for mod in (dpkit.eval.workers, dpkit.eval.evaluate):
        assert "DPKIT_TEST_CRASH" not in inspect.getsource(mod)
    with pytest.raises(DpkitError, match="crash_episode"):
        EvalConfig(checkpoints=["x"], out="y", crash_episode=-5).validate()
