"""Asynchronous execution and real-time chunking (dpkit.policy.base, dpkit.policy.guidance)."""

import numpy as np
import pytest
import torch

from dpkit.policy.base import Policy


class Counting(Policy):
    """Chunk c of a call holds actions [call index, position] (B, 16, 2): which action an env
    executes says which call and which position of its chunk it came from."""

    supports_guidance = True

    def __init__(self):
        self.obs_keys = ("ee_pos",)
        self.calls = 0
        self.guides = []
        self.reset()

    def predict_chunk(self, obs_batch, steps=None, generators=None, guide=None):
        self.calls += 1
        self.guides.append(guide)
        b = len(obs_batch["ee_pos"])
        pos = np.arange(self.horizon, dtype=np.float32)
        chunk = np.stack([np.full(self.horizon, self.calls, np.float32), pos], axis=-1)
        self.last_info = {"nfe": 10}
        return np.repeat(chunk[None], b, axis=0)


def _run(policy, n_steps, latency_s):
    policy.reset(1, [0])
    obs = {"ee_pos": np.zeros((1, 3), np.float32)}
    acts, waits = [], []
    for _ in range(n_steps):
        a = policy.act(obs, latency=lambda call: latency_s)
        acts.append(tuple(int(v) for v in a[0]))
        waits.append(policy.waits.get(0, 0.0))
    return acts, waits


def test_sync_holds_for_every_call_and_executes_positions_1_to_8():
    p = Counting()
    acts, waits = _run(p, 16, 0.12)
    assert acts[:8] == [(1, j) for j in range(1, 9)] and acts[8:] == [(2, j) for j in range(1, 9)]
    assert waits == [0.12] + [0.0] * 7 + [0.12] + [0.0] * 7


def test_async_keeps_moving_and_skips_the_stale_actions():
    p = Counting()
    p.execution, p.control_dt = "async", 0.05
    acts, waits = _run(p, 20, 0.12)                 # 0.12 s = 3 control steps (ceil 2.4)
    assert waits[0] == pytest.approx(0.12) and sum(waits[1:]) == 0.0     # only the first call holds
    assert acts[:5] == [(1, j) for j in range(1, 6)]
    # Call 2 starts when 3 actions are left (1,6), (1,7), (1,8); they run during it; its own
    # actions 1..3 are stale and skipped: execution goes on at its position 4.
    assert acts[5:8] == [(1, 6), (1, 7), (1, 8)]
    assert acts[8:13] == [(2, 4), (2, 5), (2, 6), (2, 7), (2, 8)][:5]
    assert p.calls == 4                  # at steps 0, 5, 10, 15: five fresh actions per call


def test_async_and_rtc_without_latency_execute_what_sync_does():
    # d = 0: nothing runs during a call, so nothing is stale (the time-critical Table 5.5's
    # check of the same on 100 episodes: docs/results.md)
    runs = {}
    for mode in ("sync", "async", "rtc"):
        p = Counting()
        p.execution, p.control_dt = mode, 0.05
        runs[mode] = _run(p, 40, 0.0)
    assert runs["async"] == runs["sync"] == runs["rtc"]
    assert runs["sync"][0][:9] == [(1, j) for j in range(1, 9)] + [(2, 1)]


def test_reanchor_corrects_the_first_fresh_action_by_planned_minus_executed():
    plain, fixed = Counting(), Counting()
    for p in (plain, fixed):
        p.execution, p.control_dt = "async", 0.05
    fixed.reanchor = True
    a_plain, _ = _run(plain, 14, 0.12)
    a_fixed, _ = _run(fixed, 14, 0.12)
    # call 2 planned (2,1) + (2,2) + (2,3) = (6, 6) for the steps of the call; (1,6) + (1,7) + (1,8)
    # = (3, 21) ran instead: its first fresh action (2,4) becomes (2,4) + (3, -15)
    assert a_plain[8] == (2, 4) and a_fixed[8] == (5, -11)
    assert a_fixed[:8] == a_plain[:8] and a_fixed[9:13] == a_plain[9:13]   # nothing else changes
    sync = Counting()
    sync.reanchor = True                                # sync has no seam: nothing to correct
    assert _run(sync, 16, 0.12)[0] == _run(Counting(), 16, 0.12)[0]


def test_carry_seam_spreads_what_the_step_limit_would_clip():
    from dpkit.policy.base import carry_seam
    acts = [np.array([0.02, 0.0]), np.array([0.02, 0.0]), np.array([0.02, 0.0])]
    same = [a.copy() for a in acts]
    carry_seam(same, np.array([0.03, 0.0]), None)          # no limit: all on the first action
    np.testing.assert_allclose(same[0], [0.05, 0.0]) and np.testing.assert_allclose(same[1], [0.02, 0.0])
    carry_seam(acts, np.array([0.03, 0.0]), 0.03)           # limit 0.03: 0.05 -> 0.03 + 0.02 carried
    np.testing.assert_allclose(np.stack(acts), [[0.03, 0.0], [0.03, 0.0], [0.03, 0.0]])
    assert np.isclose(sum(a[0] for a in acts), 0.06 + 0.03)  # the whole correction kept
    small = [np.array([0.01, 0.0]), np.array([0.01, 0.0])]
    carry_seam(small, np.array([0.0, -0.01]), 0.03)          # fits: as without a limit
    np.testing.assert_allclose(np.stack(small), [[0.01, -0.01], [0.01, 0.0]])
    last = [np.array([0.03, 0.0])]
    carry_seam(last, np.array([0.03, 0.0]), 0.03)            # nowhere to carry: the last takes it
    np.testing.assert_allclose(last[0], [0.06, 0.0])


def _spread_run(policy, seam_limit):
    """14 async actions of ``policy`` with the seam correction and ``seam_limit``, 0.12 s a call."""
    policy.execution, policy.control_dt, policy.reanchor, policy.seam_limit = "async", 0.05, True, seam_limit
    policy.reset(1, [0])
    obs = {"ee_pos": np.zeros((1, 3), np.float32)}
    return [policy.act(obs, latency=lambda call: 0.12)[0] for _ in range(14)]


def test_seam_limit_spreads_the_correction_over_the_fresh_actions():
    acts = _spread_run(Counting(), 10.0)
    # correction (3, -15) on (2,4) gives (5, -11), norm 12.1 > 10: scaled to 10, the rest carried
    first = np.array([5.0, -11.0]) * (10.0 / np.hypot(5.0, 11.0))
    np.testing.assert_allclose(acts[8], first, rtol=1e-5)
    np.testing.assert_allclose(acts[9], np.array([5.0, -11.0]) - first + np.array([2.0, 5.0]), rtol=1e-5)
    np.testing.assert_allclose(acts[10], [2, 6])


class Slowed(Counting):
    """Counting at half speed: an adaptive policy's call that halves the env's step limit."""

    def predict_chunk(self, obs_batch, steps=None, generators=None, guide=None):
        out = super().predict_chunk(obs_batch, steps, generators, guide)
        self.last_info = {"nfe": 10, "speed": [0.5] * len(out)}
        return out


def test_seam_limit_follows_the_speed_the_call_chose():
    # seam_limit 20 at speed 0.5 is the limit 10 of the test above: the same actions
    acts = _spread_run(Slowed(), 20.0)
    first = np.array([5.0, -11.0]) * (10.0 / np.hypot(5.0, 11.0))
    np.testing.assert_allclose(acts[8], first, rtol=1e-5)
    np.testing.assert_allclose(acts[9], np.array([5.0, -11.0]) - first + np.array([2.0, 5.0]), rtol=1e-5)


def test_async_holds_only_for_what_the_queue_cannot_cover():
    p = Counting()
    p.execution, p.control_dt = "async", 0.05
    acts, waits = _run(p, 40, 1.0)        # 20 control steps: longer than the 15 actions a chunk has left
    assert waits[0] == pytest.approx(1.0)
    held = [w for w in waits[1:] if w > 0]
    # the queued actions (14 of them, 0.7 s) cover part of each later call; the robot holds the rest
    assert held and all(w == pytest.approx(0.3) for w in held)
    assert all(1 <= a[1] <= 15 for a in acts)


def test_rtc_hands_the_committed_actions_to_the_sampler():
    p = Counting()
    p.execution, p.control_dt = "rtc", 0.05
    _run(p, 6, 0.12)
    assert p.guides[0]["weights"].sum() == 0          # nothing committed before the first chunk
    g = p.guides[1]                                   # asked with (1,6), (1,7), (1,8) queued
    w, t = g["weights"][0], g["targets"][0]
    assert list(w[1:4]) == [1.0, 1.0, 1.0]
    assert t[1:4].tolist() == [[1, 6], [1, 7], [1, 8]]
    assert t[4].tolist() == [1, 9] and 0 < w[4] < 1 and w[4] >= w[5] >= w[-1]   # the old plan, soft
    assert np.isnan(t[0]).all() and w[0] == 0
    assert g["finish"] == "none"                     # the finished chunk left as the network made it


def test_guided_sampling_follows_the_targets_and_is_a_no_op_at_zero_weight(tiny_policy, env):
    from dpkit.factory import load_policy
    policy = load_policy(tiny_policy)
    o, _ = env.reset(seed=0)
    obs = {k: np.stack([o[k]] * policy.n_obs_steps)[None] for k in policy.obs_keys}
    gens = lambda: [torch.Generator().manual_seed(3)]           # noqa: E731
    free = policy.predict_chunk(obs, steps=4, generators=gens())
    targets = np.full((1, 16, policy.action_dim), 0.01, np.float32)
    zero = policy.predict_chunk(obs, steps=4, generators=gens(),
                                guide={"targets": targets, "weights": np.zeros((1, 16), np.float32)})
    np.testing.assert_array_equal(free, zero)
    ones = np.ones((1, 16), np.float32)
    for sampler in ("ddim", "ddim_grid", "consistency", "ddpm"):
        # every sampler hands its finished chunk to the guide ("committed": set to the targets) ...
        full = policy.predict_chunk(obs, steps=2, generators=gens(), sampler=sampler,
                                    guide={"targets": targets, "weights": ones, "finish": "committed"})
        np.testing.assert_allclose(full, targets, atol=1e-5)
        # ... and by default leaves it as the network made it from the pulled samples
        own = policy.predict_chunk(obs, steps=2, generators=gens(), sampler=sampler,
                                   guide={"targets": targets, "weights": ones})
        plain = policy.predict_chunk(obs, steps=2, generators=gens(), sampler=sampler)
        assert not np.allclose(own, targets, atol=1e-5) and not np.array_equal(own, plain)


@pytest.mark.slow
def test_eval_async_and_rtc_run_and_hold_less_than_sync(tiny_policy, tmp_path, capsys):
    import json
    from conftest import run_cli
    held = {}
    for mode in ("sync", "async", "rtc"):
        code, _, err = run_cli(["eval", str(tiny_policy), "--env", "time-critical", "--latency", "profile",
                                "--latency_profile", "rtx3080-seed", "--episodes", "2", "--workers", "0",
                                "--execution", mode, "--out", str(tmp_path / mode), "--progress", "false",
                                "--plots", "false"], capsys)
        assert code == 0, err
        pol = json.loads((tmp_path / mode / "summary.json").read_text())["policies"][0]
        assert pol["execution"] == mode
        assert pol["reanchor"] is (mode != "sync")             # relative EE actions: the seam corrected
        assert pol["seam_spread"] is (mode != "sync")          # spread past the step limit by default
        assert pol["sim_latency_ms"]["mean"] > 0               # every call charged by the profile
        held[mode] = pol["held_s"]
    assert held["async"] < held["sync"] and held["rtc"] < held["sync"]
    code, _, err = run_cli(["eval", str(tiny_policy), "--episodes", "1", "--execution", "later",
                            "--out", str(tmp_path / "bad")], capsys)
    assert code == 2 and "unknown execution 'later'" in err
    code, _, err = run_cli(["eval", str(tiny_policy), "--episodes", "1", "--execution", "rtc", "--rtc_finish", "half",
                            "--out", str(tmp_path / "bad2")], capsys)
    assert code == 2 and "unknown rtc_finish 'half'" in err


@pytest.mark.slow
def test_seam_clipping_benchmark_and_spread_mode_run(tiny_policy, tmp_path):
    import json
    import dpkit.policy.base as base
    from conftest import load_repo_script
    plain = base.carry_seam
    clip = load_repo_script("benchmarks/seam_clipping.py")
    res = clip.main([str(tiny_policy), "--steps", "2", "--episodes", "2", "--out", str(tmp_path / "clip")])
    row = res["rows"][0]
    assert base.carry_seam is plain                      # the watcher is taken off again
    assert row["calls_corrected"] > 0 and 0.0 <= row["clipped_fraction"] <= 1.0
    assert row["correction_m_p90"] >= row["correction_m_p50"] >= 0.0
    assert json.loads((tmp_path / "clip" / "seam_clipping.json").read_text())["max_ee_step_m"] == 0.03
    modes = load_repo_script("benchmarks/execution_modes.py")
    out = modes.main([str(tiny_policy) + "@2", "--episodes", "2", "--workers", "0", "--modes", "async,async-one",
                      "--out", str(tmp_path / "modes")])
    assert [r["execution"] for r in out["rows"]] == ["async", "async-one"]
    pol = json.loads((tmp_path / "modes" / "policy-k2-async" / "summary.json").read_text())["policies"][0]
    assert pol["seam_spread"] is True and pol["reanchor"] is True
    one = json.loads((tmp_path / "modes" / "policy-k2-async-one" / "summary.json").read_text())["policies"][0]
    assert one["seam_spread"] is False and one["reanchor"] is True


def test_resuming_ignores_only_the_options_that_cannot_change_the_episodes(tmp_path):
    from dpkit.config import DpkitError, save_config
    from dpkit.eval.config import EvalConfig
    from dpkit.eval.evaluate import _check_resumable
    saved = tmp_path / "eval_config.yaml"

    def cfg(**kw):
        return EvalConfig(checkpoints=["c"], out=str(tmp_path), **kw)

    save_config(cfg(execution="sync", seam_spread=False), saved)   # a sync run from before the new default
    _check_resumable(saved, cfg(execution="sync"))                 # sync has no seam: it resumes
    with pytest.raises(DpkitError, match="execution=sync"):
        _check_resumable(saved, cfg(execution="async"))
    save_config(cfg(execution="async", seam_spread=False), saved)
    with pytest.raises(DpkitError, match="seam_spread=False"):     # the spread acts under async: refused
        _check_resumable(saved, cfg(execution="async"))
    save_config(cfg(execution="async", reanchor=False, seam_spread=False), saved)
    _check_resumable(saved, cfg(execution="async", reanchor=False))  # nothing to spread without the correction
    save_config(cfg(execution="rtc", rtc_finish="committed"), saved)
    with pytest.raises(DpkitError, match="rtc_finish=committed"):
        _check_resumable(saved, cfg(execution="rtc"))
