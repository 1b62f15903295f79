"""Evaluation: worker-independent results, resume, crashed workers, latency charging."""

import json

import numpy as np
import pytest
import torch

from conftest import load_repo_script, run_cli
from dpkit.eval.config import EvalConfig
from dpkit.eval.evaluate import evaluate
from dpkit.stats import paired_comparison, wilson_interval

KEYS = ("episode", "seed", "success", "steps", "final_dist", "trajectory")


def _episodes(out, name):
    rows = [json.loads(line) for line in (out / name / "episodes.jsonl").read_text().splitlines()]
    return {r["episode"]: {k: r.get(k) for k in KEYS} for r in rows}


def _eval(tiny_policy, out, **kw):
    cfg = EvalConfig(checkpoints=[str(tiny_policy)], out=str(out), episodes=kw.pop("episodes", 4),
                     steps=[2], group=2, progress=False, plots=kw.pop("plots", False), **kw)
    return evaluate(cfg)


@pytest.mark.slow
def test_results_do_not_depend_on_workers(tiny_policy, tmp_path):
    a = _eval(tiny_policy, tmp_path / "w1", workers=1, plots=True)
    b = _eval(tiny_policy, tmp_path / "w2", workers=2)
    name = a["policies"][0]["name"]
    assert _episodes(tmp_path / "w1", name) == _episodes(tmp_path / "w2", name)
    p = a["policies"][0]
    for key in ("success_rate", "ci95", "latency_ms", "latency_batch1_ms", "episode_wall_s", "episode_sim_s",
                "trajectory_steps", "steps_per_second", "parameters", "checkpoint_mb", "train_loss"):
        assert p[key] is not None, key
    assert set(p["latency_ms"]) >= {"mean", "median", "p95"}
    assert p["ci95"] == list(wilson_interval(p["successes"], p["episodes"]))
    assert (tmp_path / "w1" / name / "trajectories.png").stat().st_size > 1000
    assert b["policies"][0]["episodes"] == 4


@pytest.mark.slow
def test_interrupted_evaluation_resumes(tiny_policy, tmp_path):
    out = tmp_path / "r"
    full = _eval(tiny_policy, out, workers=1)
    name = full["policies"][0]["name"]
    before = _episodes(out, name)
    lines = (out / name / "episodes.jsonl").read_text().splitlines()
    (out / name / "episodes.jsonl").write_text("\n".join(lines[:1]) + "\n" + lines[1][:20])  # cut mid-line
    again = _eval(tiny_policy, out, workers=1)
    assert _episodes(out, name) == before
    assert again["policies"][0]["episodes"] == 4
    with pytest.raises(Exception, match="episodes=4"):
        _eval(tiny_policy, out, workers=1, episodes=6)
    with pytest.raises(Exception, match="env_overrides="):       # another env: not the same episodes
        _eval(tiny_policy, out, workers=1, env_overrides={"seg_colors": "class"})


@pytest.mark.slow
def test_crashed_worker_is_replaced_and_marked(tiny_policy, tmp_path):
    s = _eval(tiny_policy, tmp_path / "c", workers=1, crash_episode=2)    # fault injection
    p = s["policies"][0]
    assert p["episodes"] == 4 and p["crashed"] >= 1
    assert (tmp_path / "c" / "crash-injected").is_file()          # the marker stays in --out
    lines = (tmp_path / "c" / p["name"] / "episodes.jsonl").read_text().splitlines()
    eps = {r["episode"]: r for r in map(json.loads, lines)}
    assert sorted(eps) == [0, 1, 2, 3]
    assert eps[2]["crashed"] is True and eps[2]["success"] is False    # the episode it was running
    assert eps[0]["crashed"] is False and eps[1]["crashed"] is False  # finished before the crash


@pytest.mark.slow
def test_time_critical_charges_fixed_latency(tiny_policy, tmp_path):
    s = _eval(tiny_policy, tmp_path / "tc", workers=1, episodes=2, variant="time-critical",
              latency="fixed", fixed_latency_s=0.25)
    name = s["policies"][0]["name"]
    rows = [json.loads(line) for line in (tmp_path / "tc" / name / "episodes.jsonl").read_text().splitlines()]
    for r in rows:
        assert r["sim_time"] >= r["steps"] * 0.05 + r["calls"] * 0.25 - 1e-6
        assert r["sim_time"] <= 5.0 + 0.25 + 1e-6
    assert s["policies"][0]["env"]["time_limit_s"] == 5.0


@pytest.mark.slow
def test_eval_cli_prints_table(tiny_policy, tmp_path, capsys):
    code, out, err = run_cli(["eval", str(tiny_policy), "--episodes", "2", "--steps", "1,2", "--group", "2",
                              "--workers", "1", "--out", str(tmp_path / "cli"), "--progress", "false"], capsys)
    assert code == 0, err
    assert "success" in out and out.count("%") >= 2
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert [p["steps"] for p in summary["policies"]] == [1, 2]
    assert [(p["train_step"], p["train_steps_total"]) for p in summary["policies"]] == [(12, 12)] * 2
    assert "training checkpoint at step" not in out          # a finished training: no warning
    code, _, err = run_cli(["eval", str(tiny_policy), "--episodes", "2", "--env", "mars",
                            "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "unknown env 'mars'" in err


def test_an_unfinished_training_is_named_in_one_warning_line():
    from dpkit.eval.evaluate import unfinished_warning
    line = unfinished_warning("goal-s1", {"step": 3000, "train_steps_total": 15000})
    assert line.startswith("warning: goal-s1 ") and "step 3000 of 15000" in line and "\n" not in line
    for meta in ({"step": 15000, "train_steps_total": 15000}, {}, {"step": 5}, {"step": "3", "train_steps_total": 9}):
        assert unfinished_warning("p", meta) is None, meta


@pytest.mark.slow
def test_eval_with_another_sampler_records_it(tiny_policy, tmp_path, capsys):
    from dpkit.policy.checkpoint import read_meta, sampling_of
    own, _ = sampling_of(read_meta(tiny_policy))
    other = "dpmsolver" if own != "dpmsolver" else "ddpm"
    code, _, err = run_cli(["eval", str(tiny_policy), "--sampler", other, "--episodes", "2", "--steps", "2",
                            "--group", "2", "--workers", "1", "--out", str(tmp_path / "cli"), "--progress", "false",
                            "--plots", "false"], capsys)
    assert code == 0, err
    p = json.loads((tmp_path / "cli" / "summary.json").read_text())["policies"][0]
    assert (p["sampler"], p["steps"]) == (other, 2)
    in_process = _eval(tiny_policy, tmp_path / "w0", workers=0, episodes=2, sampler=other)["policies"][0]
    assert in_process["sampler"] == other
    assert _episodes(tmp_path / "w0", p["name"]) == _episodes(tmp_path / "cli", p["name"])
    default = _eval(tiny_policy, tmp_path / "own", workers=0, episodes=2)["policies"][0]
    assert default["sampler"] == own
    # the other sampler really samples otherwise -- at 3 steps: at 2, DPM-Solver++ of an x0-policy
    # takes two first-order steps, which are DDIM's (the episodes above then differ only by float
    # rounding, which made a comparison of them pass on one CPU and fail on another)
    from dpkit.factory import load_policy
    policy = load_policy(tiny_policy)
    from dpkit.envs.push_cube import PushCubeEnv
    env = PushCubeEnv()
    frame, _ = env.reset(seed=3)
    env.close()
    obs = {k: np.repeat(np.asarray(frame[k], np.float32)[None, None], policy.n_obs_steps, axis=1)
           for k in policy.obs_keys}
    chunks = [policy.predict_chunk(obs, steps=3, generators=[torch.Generator().manual_seed(0)], sampler=s)
              for s in (own, other)]
    assert not np.allclose(chunks[0], chunks[1])
    with pytest.raises(Exception, match="sampler="):        # other samples: not the same episodes
        _eval(tiny_policy, tmp_path / "cli", workers=0, episodes=2)
    code, _, err = run_cli(["eval", str(tiny_policy), "--sampler", "nope", "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "unknown sampler 'nope'" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("n", [1, 7, 50, 1000])
def test_wilson_interval_ends_are_exact(n):
    """0/n starts at exactly 0 and n/n ends at exactly 1 (a rounding of ~1e-17 below the
    rate once broke the report's error bars), and the interval always holds the rate."""
    assert wilson_interval(0, n)[0] == 0.0
    assert wilson_interval(n, n)[1] == 1.0
    for s in range(0, n + 1, max(1, n // 10)):
        lo, hi = wilson_interval(s, n)
        assert 0.0 <= lo <= s / n <= hi <= 1.0


def test_paired_comparison_counts_discordant_episodes_and_gives_the_exact_mcnemar_p():
    a = {i: i < 5 for i in range(10)}                     # wins 0-4
    b = {i: 3 <= i < 8 for i in range(10)}                # wins 3-7
    r = paired_comparison(a, b)
    assert (r["a_only"], r["b_only"], r["both"], r["episodes"]) == (3, 3, 2, 10) and r["p_value"] == 1.0
    r = paired_comparison({i: False for i in range(5)}, {i: True for i in range(5)})
    assert r["b_only"] == 5 and abs(r["p_value"] - 2 / 32) < 1e-12          # 2 * 0.5**5
    big = paired_comparison({i: i < 46 for i in range(67)}, {i: i >= 46 for i in range(67)})
    assert abs(big["p_value"] - 0.003065) < 1e-5                            # 46 vs 21 discordant
    with pytest.raises(ValueError, match="not shared"):
        paired_comparison({0: True, 1: False}, {0: True, 2: False})
    many = paired_comparison({i: i < 1500 for i in range(3000)}, {i: i >= 1500 for i in range(3000)})
    assert many["p_value"] == 1.0                                          # 3000 discordant: no overflow


def _write_eval(folder, episodes, max_steps=None):
    folder.mkdir(parents=True)
    (folder / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in episodes))
    if max_steps is not None:
        (folder.parent / "eval_config.yaml").write_text(f"env_overrides:\n  max_steps: {max_steps}\n")


def test_pool_benchmark_counts_distinct_episodes_and_refuses_overlap(tmp_path):
    mod = load_repo_script("benchmarks/pool.py")

    def ep(i, seed, success, steps=240, dist=0.3, end_x=0.5):
        return {"episode": i, "seed": seed, "success": success, "steps": steps, "final_dist": dist,
                "start": [0.3, 0.0], "end": [end_x, 0.0]}

    a = [ep(0, 10, True, 50, 0.01), ep(1, 11, False, 240, 0.04), ep(2, 12, False, 240, 0.30, 0.2)]
    b = [ep(0, 20, True, 60, 0.01), ep(1, 21, False, 100, 0.10, 0.25), ep(2, 22, True, 70, 0.01)]
    _write_eval(tmp_path / "ra" / "p", a)
    _write_eval(tmp_path / "rb" / "p", b, max_steps=100)     # this run's limit: 100 steps
    mod.main([str(tmp_path / "ra" / "p"), str(tmp_path / "rb" / "p"), "--out", str(tmp_path / "pool.json")])
    r = json.loads((tmp_path / "pool.json").read_text())
    assert (r["episodes"], r["successes"], r["failures"]) == (6, 3, 3)
    assert r["ci95"] == pytest.approx(list(wilson_interval(3, 6)))
    assert r["failures_ran_out_of_steps"] == 3        # 240 of 240 twice, 100 of 100 once
    assert r["failures_within_5cm"] == pytest.approx(1 / 3)
    assert r["failures_median_final_dist_m"] == pytest.approx(0.10)
    assert r["failures_end_below_start_region"] == pytest.approx(2 / 3)    # x < 0.28: 0.2 and 0.25
    _write_eval(tmp_path / "rc" / "p", a[:2])         # the first episodes of run a again
    with pytest.raises(SystemExit, match="is in both"):
        mod.main([str(tmp_path / "ra" / "p"), str(tmp_path / "rc" / "p")])
    with pytest.raises(SystemExit, match="not found"):
        mod.main([str(tmp_path / "missing")])


def test_paired_benchmark_compares_shared_episodes_only_when_asked(tmp_path):
    mod = load_repo_script("benchmarks/paired.py")
    long = [{"episode": i, "seed": 100 + i, "success": w} for i, w in enumerate([1, 1, 1, 0, 1, 1])]
    short = [{"episode": i, "seed": 100 + i, "success": w} for i, w in enumerate([0, 1, 0, 0])]
    _write_eval(tmp_path / "a" / "p", long)
    _write_eval(tmp_path / "b" / "p", short)
    with pytest.raises(SystemExit, match="differ in their episodes"):
        mod.main([str(tmp_path / "a" / "p"), str(tmp_path / "b" / "p")])
    mod.main([str(tmp_path / "a" / "p"), str(tmp_path / "b" / "p"), "--shared", "--out", str(tmp_path / "r.json")])
    r = json.loads((tmp_path / "r.json").read_text())
    assert (r["episodes"], r["a_successes"], r["b_successes"]) == (4, 3, 1)    # the 5th and 6th left out
    assert (r["a_only"], r["b_only"], r["both"]) == (2, 0, 1) and r["left_out"] == {"a": 2, "b": 0}
    _write_eval(tmp_path / "c" / "p", [{"episode": 0, "seed": 999, "success": True}])
    with pytest.raises(SystemExit, match="share no episode"):
        mod.main([str(tmp_path / "a" / "p"), str(tmp_path / "c" / "p"), "--shared"])


def test_distill_table_checks_goals_against_the_teacher_on_the_same_episodes(tmp_path):
    mod = load_repo_script("benchmarks/distill_table.py")

    def write(name, steps, wins, distillation=None, seed0=100):
        eps = [{"episode": i, "seed": seed0 + i, "success": bool(w)} for i, w in enumerate(wins)]
        _write_eval(tmp_path / "run" / name, eps)
        n, k = len(wins), sum(wins)
        summary = {"name": name, "steps": steps, "episodes": n, "successes": k, "success_rate": k / n,
                   "ci95": list(wilson_interval(k, n)), "latency_ms": {"median": 20.0},
                   "latency_batch1_ms": {"median": 5.0}, "distillation": distillation}
        (tmp_path / "run" / name / "summary.json").write_text(json.dumps(summary))
        return str(tmp_path / "run" / name)

    teacher = write("teacher-K10", 10, [1] * 8 + [0] * 2)                       # 80 %
    k2 = write("student-K2", 2, [1] * 7 + [0] * 3,                              # 70 % = 87.5 % of it
               {"method": "progressive", "seconds": 50.0, "teacher_train_seconds": 200.0})
    k1 = write("student-K1", 1, [0] + [1] * 7 + [0, 1],                         # 80 %: one lost, one won
               {"method": "progressive", "seconds": 60.0, "teacher_train_seconds": 200.0})
    raw = write("teacher-K1", 1, [0] * 10)
    r = mod.main([teacher, k2, k1, raw, "--out", str(tmp_path / "t.json")])
    assert r == json.loads((tmp_path / "t.json").read_text())
    rows = {row["name"]: row for row in r["rows"]}
    assert rows["student-K2"]["of_reference"] == pytest.approx(0.875) and rows["student-K2"]["goal_met"] is False
    assert rows["student-K1"]["goal_met"] is True and rows["student-K1"]["goal"] == 0.90
    assert (rows["student-K1"]["won_by_row_only"], rows["student-K1"]["won_by_reference_only"]) == (1, 1)
    assert rows["student-K2"]["distill_share_of_teacher_training"] == pytest.approx(0.25)
    assert "goal" not in rows["teacher-K1"]                                     # undistilled: no goal
    assert rows["teacher-K1"]["won_by_reference_only"] == 8
    r = mod.main([teacher, k2, "--goal", "2=0.85"])
    assert r["rows"][1]["goal_met"] is True
    with pytest.raises(SystemExit, match="want K=FRACTION"):
        mod.main([teacher, k2, "--goal", "2:0.9"])
    other = write("other-seed", 2, [1] * 10, seed0=500)                        # other episodes
    with pytest.raises(SystemExit, match="same --episodes and --seed"):
        mod.main([teacher, other])


def test_seeds_shift_joins_a_one_seed_run_with_later_seeds(tmp_path):
    shift = load_repo_script("benchmarks/shift.py")
    mod = load_repo_script("benchmarks/seeds_shift.py")

    def eps(wins):
        return [{"episode": i, "seed": 100 + i, "success": w} for i, w in enumerate(wins)]

    # seed 0: an earlier run whose names carry no seed token (and a one-seed extra policy)
    _write_eval(tmp_path / "a" / "plain" / "rgb-k10", eps([1, 1, 1, 1, 0, 0]))
    _write_eval(tmp_path / "a" / "plain" / "seg-k10", eps([1, 1, 1, 0, 0, 0]))
    _write_eval(tmp_path / "a" / "plain" / "rgb-varied-k10", eps([1, 0, 0, 0, 0, 0]))
    _write_eval(tmp_path / "a" / "light" / "rgb-k10", eps([1, 0, 0, 0, 0, 0]))     # lost 3
    _write_eval(tmp_path / "a" / "light" / "seg-k10", eps([1, 1, 1, 0, 0, 0]))
    _write_eval(tmp_path / "a" / "light" / "rgb-varied-k10", eps([1, 0, 0, 0, 0, 0]))
    for s, (rp, rl, sp, sl) in {1: ([1, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1], [1, 1, 1, 1, 0, 0], [1, 1, 1, 1, 0, 0]),
                                2: ([1, 1, 1, 1, 1, 0], [1, 1, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0])}.items():
        _write_eval(tmp_path / "b" / "plain" / f"rgb-seed-{s}-k10", eps(rp))
        _write_eval(tmp_path / "b" / "light" / f"rgb-seed-{s}-k10", eps(rl))
        _write_eval(tmp_path / "b" / "plain" / f"seg-seed-{s}-k10", eps(sp))
        _write_eval(tmp_path / "b" / "light" / f"seg-seed-{s}-k10", eps(sl))
    for run in "ab":
        shift.main([str(tmp_path / run / "plain"), str(tmp_path / run / "light"), "--out", str(tmp_path / f"{run}.json")])
    a, b = str(tmp_path / "a.json"), str(tmp_path / "b.json")
    with pytest.raises(SystemExit, match="no seed-<s> token"):
        mod.main([a, b])
    r = mod.main([f"{a}:seed-0", b, "--out", str(tmp_path / "s.json")])
    assert json.loads((tmp_path / "s.json").read_text()) == json.loads(json.dumps(r))
    assert set(r["groups"]) == {"rgb-k10", "seg-k10"} and r["one_seed_only"] == ["rgb-varied-k10"]
    rgb = r["groups"]["rgb-k10"]
    assert rgb["seeds"] == [0, 1, 2]
    assert [p["successes"] for p in rgb["light"]["per_seed"]] == [1, 1, 2]
    assert rgb["plain"]["success_mean"] == pytest.approx((4 + 2 + 5) / 18)
    assert rgb["plain"]["successes"] == 11 and rgb["plain"]["episodes"] == 18
    # drop from plain pooled over seeds: seed 0 lost 3, seed 1 lost 2 won 1, seed 2 lost 3
    assert rgb["light"]["vs_reference_pooled"] == {"lost": 8, "won": 1, "p_value": pytest.approx(2 * 10 / 512)}
    d = r["between_groups"]["light: seg-k10 - rgb-k10"]
    assert d["difference_per_seed"] == pytest.approx([2 / 6, 3 / 6, 0.0])
    assert (d["rgb-k10_only"], d["seg-k10_only"]) == (0 + 1 + 0, 2 + 4 + 0)      # seeds 0, 1, 2
    with pytest.raises(SystemExit, match="appears twice"):
        mod.main([f"{a}:seed-1", b])
    _write_eval(tmp_path / "a" / "dark" / "rgb-k10", eps([0] * 6))                # a condition only seed 0 has
    _write_eval(tmp_path / "a" / "dark" / "seg-k10", eps([0] * 6))
    _write_eval(tmp_path / "a" / "dark" / "rgb-varied-k10", eps([0] * 6))
    shift.main([str(tmp_path / "a" / "plain"), str(tmp_path / "a" / "dark"), str(tmp_path / "a" / "light"),
                "--out", str(tmp_path / "a3.json")])
    r3 = mod.main([f"{tmp_path / 'a3.json'}:seed-0", b])
    assert r3["conditions"] == ["plain", "light"] and r3["conditions_not_in_every_file"] == ["dark"]
    assert r3["groups"] == r["groups"]
    shift.main([str(tmp_path / "b" / "light"), str(tmp_path / "b" / "plain"), "--out", str(tmp_path / "brev.json")])
    with pytest.raises(SystemExit, match="reference condition"):
        mod.main([f"{a}:seed-0", str(tmp_path / "brev.json")])
    with pytest.raises(SystemExit, match="not a file"):
        mod.main([str(tmp_path / "missing.json"), b])


def test_shift_benchmark_pairs_each_policy_with_its_plain_episodes(tmp_path):
    mod = load_repo_script("benchmarks/shift.py")

    def eps(wins):
        return [{"episode": i, "seed": 100 + i, "success": w} for i, w in enumerate(wins)]

    _write_eval(tmp_path / "plain" / "rgb-k10", eps([1, 1, 1, 1, 0, 0]))
    _write_eval(tmp_path / "plain" / "seg-k10", eps([1, 1, 1, 0, 0, 0]))
    _write_eval(tmp_path / "colour" / "rgb-k10", eps([0, 0, 0, 0, 0, 1]))    # lost 4, won 1
    _write_eval(tmp_path / "colour" / "seg-k10", eps([1, 1, 1, 0, 0, 0]))
    mod.main([str(tmp_path / "plain"), str(tmp_path / "colour"), "--out", str(tmp_path / "s.json")])
    r = json.loads((tmp_path / "s.json").read_text())
    rgb = r["policies"]["rgb-k10"]
    assert rgb["plain"]["successes"] == 4 and "vs_reference" not in rgb["plain"]
    assert rgb["colour"]["ci95"] == pytest.approx(list(wilson_interval(1, 6)))
    v = rgb["colour"]["vs_reference"]
    assert (v["a_only"], v["b_only"], v["both"]) == (4, 1, 0)
    assert v["p_value"] == pytest.approx(2 * 6 / 32)          # 2 * P(X <= 1), X ~ Bin(5, 1/2)
    assert r["policies"]["seg-k10"]["colour"]["vs_reference"]["p_value"] == 1.0
    assert r["between_policies"]["colour: rgb-k10 vs seg-k10"]["b_only"] == 3
    alone = mod.compare([tmp_path / "plain"])                  # the plain run alone: only policy vs policy
    assert alone["conditions"] == ["plain"] and "vs_reference" not in alone["policies"]["rgb-k10"]["plain"]
    assert alone["between_policies"]["plain: rgb-k10 vs seg-k10"]["a_only"] == 1
    _write_eval(tmp_path / "other" / "rgb-k10", [{"episode": 0, "seed": 999, "success": True}])
    with pytest.raises(SystemExit, match="differ in their episodes"):
        mod.main([str(tmp_path / "plain"), str(tmp_path / "other")])
    with pytest.raises(SystemExit, match="not a folder"):
        mod.main([str(tmp_path / "plain"), str(tmp_path / "missing")])


def test_samples_executes_the_medoid_of_the_rows_own_draws(tiny_policy):
    from dpkit.config import DpkitError
    from dpkit.factory import load_policy
    policy = load_policy(tiny_policy)
    rng = np.random.default_rng(0)
    obs = {"ee_pos": rng.uniform(0.3, 0.5, (2, 2, 2)).astype(np.float32),
           "cube_pose": rng.uniform(-0.2, 0.5, (2, 2, 3)).astype(np.float32)}
    plain = policy.predict_chunk(obs, steps=3, generators=[torch.Generator().manual_seed(s) for s in (4, 5)])
    n = 5
    # the n candidates of each row: its own generator drawn n times in turn, as set_samples does
    rows = {k: np.repeat(v, n, axis=0) for k, v in obs.items()}
    repeated = [g for s in (4, 5) for g in [torch.Generator().manual_seed(s)] * n]
    cands = policy.predict_chunk(rows, steps=3, generators=repeated)
    chosen = policy.set_samples(n).predict_chunk(obs, steps=3,
                                                 generators=[torch.Generator().manual_seed(s) for s in (4, 5)])
    assert policy.last_info["samples"] == n and chosen.shape == plain.shape
    norm = policy.normalizer.normalize(policy.cfg.action_key, torch.as_tensor(cands)).numpy().reshape(2, n, 16, -1)
    lo = policy.n_obs_steps - 1
    medoids = []
    for row in range(2):
        w = norm[row, :, lo:lo + policy.n_action_steps].reshape(n, -1)
        medoids.append(int(np.linalg.norm(w[:, None] - w[None], axis=-1).sum(1).argmin()))
        np.testing.assert_allclose(chosen[row], cands[row * n + medoids[-1]], atol=1e-5)
    assert medoids != [0, 0]            # on these seeds a later draw wins somewhere: not the plain chunk
    np.testing.assert_allclose(cands[::n], plain, atol=1e-6)   # the first draw of a row is the plain one
    np.testing.assert_allclose(policy.set_samples(1).predict_chunk(
        obs, steps=3, generators=[torch.Generator().manual_seed(s) for s in (4, 5)]), plain)
    for bad in (0, 65):
        with pytest.raises(DpkitError, match="samples must be in"):
            policy.set_samples(bad)
    with pytest.raises(DpkitError, match="--samples applies to checkpoints"):
        EvalConfig(remote=["127.0.0.1:5555"], out="x", samples=3).validate()


@pytest.mark.slow
def test_eval_with_samples_records_them_and_refuses_to_mix(tiny_policy, tmp_path):
    p = _eval(tiny_policy, tmp_path / "s3", workers=0, episodes=2, samples=3)["policies"][0]
    assert p["samples"] == 3
    with pytest.raises(Exception, match="samples=3"):
        _eval(tiny_policy, tmp_path / "s3", workers=0, episodes=2)
