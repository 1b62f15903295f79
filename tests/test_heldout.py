"""Evaluation episodes on the starts of the policy's demonstrations (dpkit.eval.heldout)."""

import json
import shutil

from dpkit.data.store import EpisodeStore
from dpkit.eval.config import EvalConfig
from dpkit.eval.evaluate import evaluate
from dpkit.eval.heldout import heldout_summary, training_seeds, warning
from dpkit.policy.checkpoint import read_meta
from dpkit.seeding import episode_seed


def _records(seeds, successes):
    return [{"episode": i, "seed": s, "success": ok} for i, (s, ok) in enumerate(zip(seeds, successes))]


def test_summary_splits_the_episodes_on_training_starts():
    meta = {"dataset": {"episode_seeds": [11, 12, 13, -1]}}
    s = heldout_summary(_records([11, 12, 99, 98, 97], [True, False, True, False, False]), meta)
    assert s["known"] and s["source"] == "policy.json"
    assert s["on_training_starts"] == 2 and s["on_training_starts_successes"] == 1
    assert s["heldout_episodes"] == 3 and s["heldout_successes"] == 1
    assert abs(s["heldout_success_rate"] - 1 / 3) < 1e-12
    assert s["heldout_ci95"][0] < 1 / 3 < s["heldout_ci95"][1]
    line = warning("teacher", 0, s)
    assert "2 of the 5 episodes" in line and "33.3 %" in line
    assert warning("teacher", 0, heldout_summary(_records([1, 2], [True, True]), meta)) is None


def test_unknown_without_seeds_or_store(tmp_path):
    s = heldout_summary(_records([1], [True]), {"dataset": {"path": str(tmp_path / "gone.zarr")}})
    assert s == {"known": False, "why": "no episode seeds in policy.json and its store is not found"}
    assert warning("p", 0, s) is None
    # an imported store keeps none: policy.json holds [] (or only -1), which is unknown, not "none seen"
    for kept in ([], [-1, -1]):
        s = heldout_summary(_records([1], [True]), {"dataset": {"episode_seeds": kept}})
        assert s == {"known": False, "why": "the policy's store keeps no episode seeds"}


def test_training_writes_the_store_seeds_and_eval_reports_the_overlap(tiny_policy, tmp_path, capsys):
    store = EpisodeStore.open(tiny_policy.parent / "state.zarr")
    seeds = store.episode_seeds()
    assert seeds == [episode_seed(0, i) for i in range(3)]        # dpkit record --seed 0: attempts 0, 1, 2
    meta = read_meta(tiny_policy / "policy")
    assert meta["dataset"]["episode_seeds"] == seeds
    # the recording's seed: the first three of four episodes start on the demonstrations' starts
    res = evaluate(EvalConfig(checkpoints=[str(tiny_policy)], out=str(tmp_path / "same"), episodes=4, steps=[2],
                              group=2, seed=0, workers=1, progress=False, plots=False))
    t = res["policies"][0]["training_starts"]
    assert (t["on_training_starts"], t["heldout_episodes"]) == (3, 1)
    assert "3 of the 4 episodes (evaluation --seed 0)" in capsys.readouterr().out
    # another seed: none
    res = evaluate(EvalConfig(checkpoints=[str(tiny_policy)], out=str(tmp_path / "other"), episodes=2, steps=[2],
                              group=2, seed=1000, workers=1, progress=False, plots=False))
    t = res["policies"][0]["training_starts"]
    assert (t["on_training_starts"], t["heldout_episodes"]) == (0, 2)
    assert "warning" not in capsys.readouterr().out


def test_older_checkpoint_falls_back_to_its_store(tiny_policy, tmp_path):
    ckpt = tmp_path / "old"
    shutil.copytree(tiny_policy / "policy", ckpt)
    meta = json.loads((ckpt / "policy.json").read_text())
    del meta["dataset"]["episode_seeds"]                      # as written before the seeds were kept
    seeds, source = training_seeds(meta)
    assert source == "store" and seeds == {episode_seed(0, i) for i in range(3)}
    meta["dataset"]["fingerprint"] = "0" * 16                # the store changed since
    seeds, why = training_seeds(meta)
    assert seeds is None and "changed" in why


def test_report_says_when_episodes_were_not_held_out():
    from dpkit.report.report import summary
    base = {"episodes": 10, "successes": 5, "success_rate": 0.5, "ci95": [0.24, 0.76], "latency_ms": None}
    clean = summary([{**base, "name": "a", "training_starts": {"known": True, "on_training_starts": 0}}])
    assert "Held out?" not in dict(clean)
    leaky = {"known": True, "on_training_starts": 4, "heldout_episodes": 6, "heldout_success_rate": 1 / 3}
    answer = dict(summary([{**base, "name": "a", "training_starts": leaky}]))["Held out?"]
    assert "a: 4 of 10 episodes, 33.3 % on the other 6" in answer
