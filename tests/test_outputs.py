"""Outputs are owned (dpkit.outputs): an existing output is refused without --overwrite,
--overwrite replaces only a dpkit output of the same kind (never the current directory),
and source and output may not overlap."""

import hashlib
import json
import shutil

import numpy as np
import pytest

from conftest import SMALL_POLICY, run_cli
from dpkit.outputs import MARKER, output_kind, write_marker


def _checksums(folder):
    """{relative path: sha256} of every file under ``folder``."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _npz_folder(path, episodes=3):
    path.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for i in range(episodes):
        np.savez(path / f"ep_{i}.npz", obs=rng.normal(size=(6, 3)).astype(np.float32),
                 action=rng.normal(size=(6, 2)).astype(np.float32))
    return path


def _store(tmp_path, capsys):
    src = _npz_folder(tmp_path / "npz")
    store = tmp_path / "s.zarr"
    code, _, err = run_cli(["import", str(src), "--out", str(store)], capsys)
    assert code == 0, err
    return store


def test_import_overwrite_refuses_a_folder_dpkit_did_not_write(tmp_path, capsys):
    src = _npz_folder(tmp_path / "npz")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    before = _checksums(mine)
    code, _, err = run_cli(["import", str(src), "--out", str(mine), "--overwrite"], capsys)
    assert code == 2 and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert _checksums(mine) == before
    code, _, err = run_cli(["import", str(src), "--out", str(mine)], capsys)      # and without it
    assert code == 2 and "--overwrite" in err and _checksums(mine) == before
    # a dpkit store is replaced by --overwrite
    store = tmp_path / "s.zarr"
    assert run_cli(["import", str(src), "--out", str(store)], capsys)[0] == 0
    assert output_kind(store) == "store"
    code, _, err = run_cli(["import", str(src), "--out", str(store)], capsys)
    assert code == 2 and "--overwrite" in err
    code, _, err = run_cli(["import", str(src), "--out", str(store), "--overwrite"], capsys)
    assert code == 0, err


def test_overwrite_never_empties_the_current_directory(tmp_path, capsys, monkeypatch):
    src = _npz_folder(tmp_path / "npz")
    here = tmp_path / "here"
    here.mkdir()
    (here / "notes.txt").write_text("keep me")
    write_marker(here, "export")          # even one that looks like dpkit's own
    before = _checksums(here)
    monkeypatch.chdir(here)
    code, _, err = run_cli(["import", str(src), "--out", ".", "--overwrite"], capsys)
    assert code == 2 and "current directory" in err
    store = _store(tmp_path / "x", capsys)
    code, _, err = run_cli(["export", str(store), "--format", "npz", "--out", ".", "--overwrite"], capsys)
    assert code == 2 and "current directory" in err
    assert _checksums(here) == before


def test_source_and_output_may_not_overlap(tmp_path, capsys):
    store = _store(tmp_path, capsys)
    before = _checksums(store)
    for out in (store, store / "inside", tmp_path):
        code, _, err = run_cli(["export", str(store), "--format", "npz", "--out", str(out), "--overwrite"], capsys)
        assert code == 2 and "overlap" in err, (out, err)
    assert _checksums(store) == before
    src = tmp_path / "npz"
    before = _checksums(src)
    for out in (src, src / "new.zarr"):
        code, _, err = run_cli(["import", str(src), "--out", str(out), "--overwrite"], capsys)
        assert code == 2 and "overlap" in err, (out, err)
    assert _checksums(src) == before
    # an export dpkit wrote is replaced; a store is not an export
    out = tmp_path / "exp"
    assert run_cli(["export", str(store), "--format", "npz", "--out", str(out)], capsys)[0] == 0
    assert output_kind(out) == "export"
    (out / "stale.npz").write_text("old")
    code, _, err = run_cli(["export", str(store), "--format", "npz", "--out", str(out), "--overwrite"], capsys)
    assert code == 0, err
    assert not (out / "stale.npz").exists()
    other = _store(tmp_path / "b", capsys)
    code, _, err = run_cli(["export", str(store), "--format", "npz", "--out", str(other), "--overwrite"], capsys)
    assert code == 2 and "dpkit store output" in err


def _refuse_then_replace(argv, out, kind, capsys):
    """``argv`` (writing ``out``) refuses an existing folder, and an output of another
    kind with --overwrite, and with --overwrite replaces its own kind."""
    out.mkdir()
    (out / "old.txt").write_text("x")
    code, _, err = run_cli([*argv, "--out", str(out)], capsys)
    assert code == 2 and "--overwrite" in err and (out / "old.txt").exists()
    write_marker(out, "eval" if kind != "eval" else "train")
    code, _, err = run_cli([*argv, "--out", str(out), "--overwrite"], capsys)
    assert code == 2 and "replaces only a dpkit" in err and (out / "old.txt").exists()
    write_marker(out, kind)
    code, _, err = run_cli([*argv, "--out", str(out), "--overwrite"], capsys)
    assert code == 0, err
    assert not (out / "old.txt").exists() and output_kind(out) == kind


@pytest.mark.slow
def test_distill_refuses_and_replaces_its_own(tiny_policy, tmp_path, capsys):
    _refuse_then_replace(["distill", str(tiny_policy), "--steps_per_stage", "1", "--start_steps", "2",
                          "--batch_size", "8", "--progress", "false"], tmp_path / "d", "distill", capsys)
    assert (tmp_path / "d" / "policy" / "policy.json").is_file()


def test_score_refuses_and_replaces_its_own(tiny_policy, tmp_path, capsys):
    data = tiny_policy.parent / "state.zarr"
    before = _checksums(data)
    _refuse_then_replace(["score", str(data), "--no-figure"], tmp_path / "s", "score", capsys)
    assert (tmp_path / "s" / "scores.json").is_file()
    code, _, err = run_cli(["score", str(data), "--no-figure", "--out", str(data / "scores")], capsys)
    assert code == 2 and "overlap" in err and _checksums(data) == before


def test_report_refuses_and_replaces_its_own(tmp_path, capsys):
    ev = tmp_path / "ev"
    ev.mkdir()
    pol = {"name": "p", "success_rate": 0.5, "ci95": [0.4, 0.6], "episodes": 10, "successes": 5, "steps": 2,
           "latency_ms": {"mean": 1.0, "median": 1.0, "p95": 1.2}}
    (ev / "summary.json").write_text(json.dumps({"format": "dpkit-eval", "policies": [pol]}))
    _refuse_then_replace(["report", str(ev)], tmp_path / "r", "report", capsys)
    assert (tmp_path / "r" / "report.html").is_file()


def test_train_refuses_an_existing_run_without_resume(tiny_policy, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(tiny_policy, run)
    data = tiny_policy.parent / "state.zarr"
    before = _checksums(run)
    code, _, err = run_cli(["train", "--data", str(data), "--out", str(run), "--train.steps", "2", *SMALL_POLICY],
                           capsys)
    assert code == 2 and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert _checksums(run) == before


def test_train_resume_refuses_a_changed_store(tiny_policy, tmp_path, capsys):
    from dpkit.data.store import EpisodeStore
    run = tmp_path / "run"
    shutil.copytree(tiny_policy, run)
    data = tmp_path / "state.zarr"
    shutil.copytree(tiny_policy.parent / "state.zarr", data)
    store = EpisodeStore.open(data, mode="a")
    store.append_episode(store.episode(0))          # the store changed since the run started
    before = _checksums(run)
    code, _, err = run_cli(["train", "--data", str(data), "--out", str(run), "--resume", str(run),
                            "--train.steps", "14", "--train.ckpt_every", "6", "--train.val_every", "6",
                            *SMALL_POLICY], capsys)
    assert code == 2 and "changed" in err, err
    assert _checksums(run) == before


@pytest.mark.slow
def test_eval_resume_keys_on_the_checkpoint_not_its_name(tiny_policy, tmp_path, capsys):
    from safetensors.torch import load_file, save_file

    from dpkit.eval.config import EvalConfig
    from dpkit.eval.evaluate import evaluate
    from dpkit.policy.checkpoint import weights_crc
    other = tmp_path / "other" / "policy"
    shutil.copytree(tiny_policy / "policy", other)
    weights = other / "policy.safetensors"
    save_file({k: v + 1e-3 if v.is_floating_point() else v for k, v in load_file(weights).items()}, weights)
    meta = json.loads((other / "policy.json").read_text())      # another checkpoint, not a corrupted one:
    meta["weights_crc32"] = weights_crc(load_file(weights))      # its JSON names its own weights
    (other / "policy.json").write_text(json.dumps(meta))

    def run(ckpt):
        evaluate(EvalConfig(checkpoints=[str(ckpt)], out=str(tmp_path / "ev"), names=["p"], episodes=2,
                            steps=[2], group=2, workers=1, progress=False, plots=False))
        return [json.loads(line) for line in (tmp_path / "ev" / "p" / "episodes.jsonl").read_text().splitlines()]

    first = run(tiny_policy)
    capsys.readouterr()
    again = run(tiny_policy)                        # the same checkpoint: nothing is run again
    assert again == first and "run again" not in capsys.readouterr().out
    second = run(other)                             # same name, another checkpoint: run again
    assert second != first and len(second) == 2     # (timings at least differ when run again)
    assert "run again" in capsys.readouterr().out
    fp_a, fp_b = first[0].get("checkpoint_fingerprint"), second[0].get("checkpoint_fingerprint")
    assert fp_a and fp_b and fp_a != fp_b
    assert {r["checkpoint_fingerprint"] for r in first} == {fp_a}
    assert {r["checkpoint_fingerprint"] for r in second} == {fp_b}
    summary = json.loads((tmp_path / "ev" / "p" / "summary.json").read_text())
    assert summary["checkpoint_fingerprint"] == fp_b
    assert output_kind(tmp_path / "ev") == "eval" and (tmp_path / "ev" / MARKER).is_file()
