"""Data-quality scores, figure and filtering on synthetic trajectories of known character."""

import json
import math
import time

import numpy as np
import pytest

from dpkit.config import DpkitError
from dpkit.data.quality import (CoverageConfig, DiversityConfig, Paths, RegionConfig,
                                SmoothnessConfig, belt_masks, coverage, diversity, error_handling,
                                mean_distance_in_rectangle, parse_drop, resample, resolve_regions,
                                score_paths, smoothness, worst)
from dpkit.data.store import EpisodeStore

ENV = {"start_x": [0.28, 0.40], "start_y": [-0.35, 0.35], "target": [0.60, 0.0], "success_radius": 0.02}
REGIONS = resolve_regions(RegionConfig(), ENV)


def line(a, b, n):
    return np.linspace(a, b, n)


def run_cli(argv, capsys):
    from dpkit.cli.main import main
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    out = capsys.readouterr()
    return info.value.code, out.out, out.err


def push_like(rng, n=60):
    """A straight push from a random start-region point to the target."""
    start = np.array([rng.uniform(0.28, 0.40), rng.uniform(-0.35, 0.35)])
    return line(start, [0.6, 0.0], n)


def make_store(path, episodes, with_cube=True, env=ENV, meta=True):
    """A store whose ee_pos and cube_pose follow the given 2-D paths."""
    store = EpisodeStore.create(path, {"env_config": dict(env), "action_mode": "ee_rel",
                                       "strategy_names": ["direct"], "recordings": [{"expert": "test"}]})
    for i, p in enumerate(episodes):
        p = np.asarray(p, dtype=np.float32)
        arrays = {"ee_pos": p, "action": np.zeros_like(p)}
        if with_cube:
            arrays["cube_pose"] = np.concatenate([p + 0.01, np.zeros((len(p), 1), np.float32)], axis=1)
        store.append_episode(arrays, {"seed": 100 + i, "strategy": 0} if meta else None)
    return store


# ---------------------------------------------------------------- smoothness
def test_straight_evenly_spaced_is_100():
    sm = smoothness(Paths.from_list([line([0.2, 0.0], [0.6, 0.1], 50)]))
    assert sm["score"][0] == pytest.approx(100.0, abs=1e-6)
    assert sm["cv"][0] == pytest.approx(0.0, abs=1e-9) and sm["turn_backs"][0] == 0


def test_gentle_curve_scores_near_100():
    t = np.linspace(0, math.pi / 2, 80)
    arc = np.stack([0.3 + 0.2 * np.cos(t), 0.2 * np.sin(t)], axis=1)
    assert smoothness(Paths.from_list([arc]))["score"][0] > 99.0


def test_zigzag_is_low():
    x = np.arange(30) * 0.01
    y = np.where(np.arange(30) % 2 == 0, 0.0, 0.05)          # sharp teeth, ~160 degree turns
    sm = smoothness(Paths.from_list([np.stack([x, y], 1)]))
    assert sm["score"][0] < 20
    assert sm["turn_backs"][0] == 28


def test_overshoot_and_return_is_low():
    # forward 8 steps, back 3, forward 8, back 3, ... evenly spaced: only the turn-backs cost
    pts, x = [0.0], 0.0
    for _ in range(4):
        for _ in range(8):
            x += 0.01
            pts.append(x)
        for _ in range(3):
            x -= 0.01
            pts.append(x)
    p = np.stack([np.array(pts), np.zeros(len(pts))], 1)
    sm = smoothness(Paths.from_list([p]))
    assert sm["cv"][0] == pytest.approx(0.0, abs=1e-9)
    assert sm["turn_backs"][0] == 7
    assert sm["score"][0] == pytest.approx(100 * math.exp(-0.1 * 7), rel=1e-6)
    assert sm["score"][0] < 55


def test_pauses_count_as_unevenness():
    steps = np.tile([0.01, 0.01, 0.0], 20)                  # every third step a pause
    p = np.stack([np.concatenate([[0], np.cumsum(steps)]), np.zeros(61)], 1)
    sm = smoothness(Paths.from_list([p]))
    cv = np.std(steps) / np.mean(steps)
    assert sm["score"][0] == pytest.approx(100 / (1 + cv), rel=1e-6)   # no turn cost across pauses
    assert sm["score"][0] < 65


def test_overshoot_across_a_pause_still_counts():
    p = np.array([[0, 0], [0.01, 0], [0.02, 0], [0.02, 0], [0.01, 0], [0.0, 0]])
    assert smoothness(Paths.from_list([p]))["turn_backs"][0] == 1


def test_uneven_jumps_lower_than_even():
    rng = np.random.default_rng(0)
    even = line([0.2, 0], [0.6, 0], 40)
    jumps = np.stack([np.concatenate([[0.2], 0.2 + np.cumsum(rng.uniform(0.002, 0.03, 39))]), np.zeros(40)], 1)
    sm = smoothness(Paths.from_list([even, jumps]))
    assert sm["score"][0] > sm["score"][1] + 20


def test_static_and_single_point_episodes_are_zero_not_nan():
    sm = smoothness(Paths.from_list([np.zeros((10, 2)), np.array([[0.3, 0.1]]), line([0, 0], [0.1, 0], 5)]))
    assert list(sm["static"]) == [True, True, False]
    assert sm["score"][0] == 0 and sm["score"][1] == 0 and sm["score"][2] == pytest.approx(100)
    assert np.all(np.isfinite(sm["score"]))


def test_episodes_do_not_leak_into_each_other():
    a = line([0.2, 0.0], [0.6, 0.0], 20)
    b = line([0.6, 0.3], [0.2, 0.3], 20)                     # reversal at the boundary must not count
    sm = smoothness(Paths.from_list([a, b]))
    assert np.allclose(sm["score"], 100.0) and list(sm["turn_backs"]) == [0, 0]


def test_smoothness_parameters_are_used():
    pts = np.array([[0, 0], [0.01, 0], [0.0, 0]], dtype=float)
    sm = smoothness(Paths.from_list([pts]), SmoothnessConfig(turn_penalty=1.0))
    assert sm["score"][0] == pytest.approx(100 * math.exp(-1.0))


# ---------------------------------------------------------------- coverage
def test_coverage_spread_beats_bunched_in_a_corner():
    rng = np.random.default_rng(1)
    spread = [push_like(rng) for _ in range(40)]
    corner = [line([0.29 + rng.uniform(0, 0.01), -0.34 + rng.uniform(0, 0.01)], [0.6, 0.0], 60) for _ in range(40)]
    cs = coverage(Paths.from_list(spread), REGIONS)["dataset"]
    cc = coverage(Paths.from_list(corner), REGIONS)["dataset"]
    assert cs > cc + 20
    assert 0 <= cc <= 100 and 0 <= cs <= 100


def test_coverage_matches_the_formula_by_hand():
    cfg = CoverageConfig(grid_spacing=0.06, kernel_sigma=0.03, saturation=2.0)
    regions = resolve_regions(RegionConfig(start_x=(0.0, 0.12), start_y=(0.0, 0.06)), None)
    a = np.array([[0.01, 0.02], [0.05, 0.05], [0.3, 0.3]])
    b = np.array([[0.11, 0.0]])
    res = coverage(Paths.from_list([a, b]), regions, cfg)
    xs, ys = np.array([0.0, 0.06, 0.12]), np.array([0.0, 0.06])
    assert np.allclose(res["xs"], xs) and np.allclose(res["ys"], ys)
    grid = np.array([(x, y) for y in ys for x in xs])

    def cov(points):
        rho = np.array([sum(math.exp(-np.sum((p - g) ** 2) / (2 * 0.03 ** 2)) for p in points) for g in grid])
        return 100 * np.mean(1 - np.exp(-rho / 2.0))

    assert res["score"][0] == pytest.approx(cov(a)) and res["score"][1] == pytest.approx(cov(b))
    assert res["dataset"] == pytest.approx(cov(np.concatenate([a, b])))
    # chunking must not change anything
    assert coverage(Paths.from_list([a, b]), regions, cfg, chunk=2)["dataset"] == pytest.approx(res["dataset"])


def test_coverage_grows_with_data():
    rng = np.random.default_rng(2)
    eps = [push_like(rng) for _ in range(60)]
    few = coverage(Paths.from_list(eps[:3]), REGIONS)["dataset"]
    many = coverage(Paths.from_list(eps), REGIONS)["dataset"]
    assert many > few


# ---------------------------------------------------------------- diversity
def test_identical_trajectories_have_diversity_zero():
    p = line([0.3, 0.1], [0.6, 0.0], 50)
    div = diversity(Paths.from_list([p, p.copy(), p.copy()]), REGIONS)
    assert div["dataset"] == 0.0 and np.all(div["score"] == 0)


def test_diversity_is_speed_invariant_and_measures_distance():
    a = line([0.3, 0.0], [0.6, 0.0], 30)
    slow = np.concatenate([a[:1].repeat(10, 0), line([0.3, 0.0], [0.6, 0.0], 90)])   # pauses, other speed
    b = a + [0.0, 0.05]                                                             # parallel, 5 cm away
    div = diversity(Paths.from_list([a, slow, b]), REGIONS, DiversityConfig(reference=0.1))
    D = div["pairs"]                     # (a, slow), (a, b), (slow, b)
    assert D[0] == pytest.approx(0.0, abs=1e-9)
    assert D[1] == pytest.approx(0.05) and D[2] == pytest.approx(0.05)
    assert div["dataset"] == pytest.approx(100 * (0.1 / 3) / 0.1)


def test_diversity_spread_beats_narrow():
    rng = np.random.default_rng(3)
    spread = [push_like(rng) for _ in range(30)]
    narrow = [line([0.34 + rng.uniform(-0.005, 0.005), 0.0], [0.6, 0.0], 60) for _ in range(30)]
    assert diversity(Paths.from_list(spread), REGIONS)["dataset"] > \
        diversity(Paths.from_list(narrow), REGIONS)["dataset"] + 30


def test_resample_matches_a_plain_loop():
    rng = np.random.default_rng(4)
    eps = [np.cumsum(rng.normal(size=(int(rng.integers(1, 40)), 2)) * 0.01, axis=0) for _ in range(25)]
    eps.append(np.zeros((7, 2)))
    x = resample(Paths.from_list(eps), 16)
    for i, p in enumerate(eps):
        s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        if s[-1] == 0:
            want = np.repeat(p[:1], 16, 0)
        else:
            q = np.linspace(0, s[-1], 16)
            want = np.stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])], 1)
        assert np.allclose(x[i], want, atol=1e-9), i


def test_mean_distance_in_rectangle():
    assert mean_distance_in_rectangle(1, 1) == pytest.approx(0.521405, abs=1e-6)
    assert mean_distance_in_rectangle(0.3, 0) == pytest.approx(0.1)
    rng = np.random.default_rng(0)
    a, b = rng.uniform(size=(2, 200_000, 2)) * [0.12, 0.7]
    assert mean_distance_in_rectangle(0.12, 0.7) == pytest.approx(np.linalg.norm(a - b, axis=1).mean(), rel=0.01)


# ---------------------------------------------------------------- error handling
def test_belts():
    pts = np.array([[0.30, 0.0],      # inside the start region: no belt
                    [0.43, 0.0],      # 3 cm in front of it: start belt
                    [0.50, 0.0],      # 10 cm in front: neither
                    [0.42, 0.37],     # corner, 2.8 cm diagonal: start belt
                    [0.60, 0.01],     # inside the success radius: no belt
                    [0.64, 0.0],      # 4 cm from the target: target belt
                    [0.70, 0.0]])     # 10 cm: neither
    start, target = belt_masks(pts, REGIONS)
    assert list(start) == [False, True, False, True, False, False, False]
    assert list(target) == [False, False, False, False, False, True, False]
    err = error_handling(Paths.from_list([pts[:4], pts[4:]]), REGIONS)
    assert err["score"] == pytest.approx([50.0, 100 / 3])
    assert err["dataset"] == pytest.approx(100 * 3 / 7)


def test_recovery_demonstrations_raise_error_handling():
    rng = np.random.default_rng(5)
    plain = [push_like(rng) for _ in range(20)]
    recovery = []
    for p in plain:
        past = line([0.6, 0.0], [0.65, 0.0], 10)          # pushed past the target ...
        recovery.append(np.concatenate([p, past, past[::-1]]))   # ... and brought back
    assert error_handling(Paths.from_list(recovery), REGIONS)["dataset"] > \
        error_handling(Paths.from_list(plain), REGIONS)["dataset"]


# ---------------------------------------------------------------- together
def test_score_paths_degenerate_inputs_are_finite():
    one = {"ee": Paths.from_list([np.zeros((1, 2))]), "cube": Paths.from_list([np.zeros((1, 2))])}
    res = score_paths(one, REGIONS)
    assert res.dataset["diversity"] == 0.0
    assert all(math.isfinite(v) for v in res.dataset.values())
    assert any("one episode" in n for n in res.details["notes"])
    with pytest.raises(DpkitError, match="no episodes"):
        score_paths({"ee": Paths(np.zeros((0, 2)), []), "cube": Paths(np.zeros((0, 2)), [])}, REGIONS)


def test_scoring_199_episodes_is_fast():
    rng = np.random.default_rng(6)
    eps = [np.cumsum(rng.normal(size=(150, 2)) * 0.005, axis=0) + [0.34, 0.0] for _ in range(199)]
    paths = Paths.from_list(eps)
    t0 = time.perf_counter()
    res = score_paths({"ee": paths, "cube": paths}, REGIONS)
    assert time.perf_counter() - t0 < 3.0
    assert len(res.episodes) == 199


def test_regions_resolution():
    r = resolve_regions(RegionConfig(start_y=(-0.1, 0.1), belt_width=0.03), ENV)
    assert r.start_x == (0.28, 0.40) and r.start_y == (-0.1, 0.1) and r.belt_width == 0.03
    assert r.source == "override+store"
    assert resolve_regions(RegionConfig(), None).source == "default"


# ---------------------------------------------------------------- filtering helpers
def test_parse_drop():
    assert parse_drop("10%", 199) == 20
    assert parse_drop("0.1", 199) == 20
    assert parse_drop("10", 199) == 10
    assert parse_drop("0", 5) == 0
    assert parse_drop("2.5%", 100) == 3
    for bad in ("abc", "1.5", "-1", "150%"):
        with pytest.raises(DpkitError):
            parse_drop(bad, 10)


def test_worst_breaks_ties_by_index():
    assert list(worst(np.array([5.0, 1.0, 1.0, 0.5, 9.0]), 2)) == [1, 3]
    assert list(worst(np.array([2.0, 2.0, 2.0]), 1)) == [0]


# ---------------------------------------------------------------- CLI
def _mixed_store(path, n_good=8, n_bad=4):
    rng = np.random.default_rng(7)
    eps = []
    for i in range(n_good + n_bad):
        p = push_like(rng, 50)
        if i >= n_good:                                       # jerky: jumps, pauses and turn-backs
            p = p.copy()
            p[1::4] += [0.02, 0.0]
            p[2::5] = p[1::5]
        eps.append(p)
    return make_store(path, eps), eps


def test_cli_score_one_store(tmp_path, capsys):
    _mixed_store(tmp_path / "a.zarr")
    code, out, err = run_cli(["score", str(tmp_path / "a.zarr"), "--out", str(tmp_path / "s")], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "s" / "scores.json").read_text())
    assert set(doc["dataset"]) == {"smoothness", "coverage", "diversity", "error_handling"}
    assert len(doc["episodes"]) == 12
    assert {"index", "smoothness", "coverage", "diversity", "error_handling"} <= set(doc["episodes"][0])
    assert all(0 <= v <= 100 for v in doc["dataset"].values())
    assert min(e["smoothness"] for e in doc["episodes"][:8]) > max(e["smoothness"] for e in doc["episodes"][8:])
    assert (tmp_path / "s" / "scores.png").stat().st_size > 10_000
    assert (tmp_path / "s" / "score_config.yaml").exists()
    assert "smoothness" in out


def test_cli_score_several_stores_and_overrides(tmp_path, capsys):
    _mixed_store(tmp_path / "a.zarr")
    _mixed_store(tmp_path / "b.zarr", n_good=2, n_bad=10)
    code, out, err = run_cli(["score", str(tmp_path / "a.zarr"), str(tmp_path / "b.zarr"), "--out",
                              str(tmp_path / "s"), "--regions.belt_width", "0", "--no-figure"], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "s" / "scores.json").read_text())
    assert doc["order"] == ["a", "b"] and set(doc["stores"]) == {"a", "b"}
    assert doc["stores"]["a"]["dataset"]["error_handling"] == 0.0          # no belts, no belt points
    assert doc["stores"]["a"]["dataset"]["smoothness"] > doc["stores"]["b"]["dataset"]["smoothness"]
    assert not (tmp_path / "s" / "scores.png").exists()


@pytest.mark.slow
def test_cli_score_comparison_figure(tmp_path, capsys):
    _mixed_store(tmp_path / "a.zarr")
    _mixed_store(tmp_path / "b.zarr", n_good=2, n_bad=10)
    code, _, err = run_cli(["score", str(tmp_path / "a.zarr"), str(tmp_path / "b.zarr"), "--out",
                            str(tmp_path / "s"), "--names", "good,bad"], capsys)
    assert code == 0, err
    assert (tmp_path / "s" / "scores.png").stat().st_size > 10_000
    assert set(json.loads((tmp_path / "s" / "scores.json").read_text())["stores"]) == {"good", "bad"}


@pytest.mark.parametrize("case", ["empty", "no_cube", "missing", "no_args", "bad_path_option"])
def test_cli_score_bad_input_is_one_line(tmp_path, capsys, case):
    argv = ["score", "--out", str(tmp_path / "s")]
    if case == "empty":
        EpisodeStore.create(tmp_path / "e.zarr", {"env_config": ENV})
        argv.append(str(tmp_path / "e.zarr"))
    elif case == "no_cube":
        make_store(tmp_path / "n.zarr", [line([0.3, 0], [0.6, 0], 20)] * 2, with_cube=False)
        argv.append(str(tmp_path / "n.zarr"))
    elif case == "missing":
        argv.append(str(tmp_path / "nothing.zarr"))
    elif case == "bad_path_option":
        make_store(tmp_path / "a.zarr", [line([0.3, 0], [0.6, 0], 20)] * 2)
        argv += [str(tmp_path / "a.zarr"), "--coverage.path", "joints"]
    code, out, err = run_cli(argv, capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("dpkit score: error:"), err
    assert "Traceback" not in err


def test_cli_score_no_cube_works_on_the_ee_path(tmp_path, capsys):
    make_store(tmp_path / "n.zarr", [line([0.3, 0.1 * i], [0.6, 0], 20) for i in range(3)], with_cube=False)
    code, _, err = run_cli(["score", str(tmp_path / "n.zarr"), "--out", str(tmp_path / "s"), "--no-figure",
                            "--coverage.path", "ee", "--diversity.path", "ee", "--error_handling.path", "ee"],
                           capsys)
    assert code == 0, err


def test_cli_score_one_episode_is_documented_degenerate(tmp_path, capsys):
    make_store(tmp_path / "one.zarr", [line([0.3, 0.1], [0.6, 0], 30)])
    code, out, err = run_cli(["score", str(tmp_path / "one.zarr"), "--out", str(tmp_path / "s")], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "s" / "scores.json").read_text())
    assert doc["dataset"]["diversity"] == 0.0 and "one episode" in out


def test_cli_filter(tmp_path, capsys):
    src, eps = _mixed_store(tmp_path / "a.zarr")
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "a.zarr").rglob("*")}
    code, out, err = run_cli(["filter", str(tmp_path / "a.zarr"), "--drop-worst", "25%", "--by", "smoothness",
                              "--out", str(tmp_path / "f.zarr")], capsys)
    assert code == 0, err
    new = EpisodeStore.open(tmp_path / "f.zarr", verify=True)
    assert new.n_episodes == 9
    kept = new.meta("source_episode").astype(int)
    assert set(range(8)) <= set(kept)                      # three of the four jerky episodes are gone
    assert list(new.meta("seed")) == [100 + i for i in kept]
    for j, i in enumerate(kept):
        assert np.array_equal(new.episode(j)["ee_pos"], np.asarray(eps[i], dtype=np.float32))
    attrs = new.attrs
    assert attrs["env_config"] == ENV and attrs["action_mode"] == "ee_rel"
    assert attrs["recordings"] == [{"expert": "test"}] and attrs["strategy_names"] == ["direct"]
    note = attrs["filtered"][-1]
    assert note["by"] == "smoothness" and len(note["dropped"]) == 3 and note["source_episodes"] == 12
    assert (tmp_path / "f.zarr" / "filter_config.yaml").exists()
    # the source is untouched
    assert EpisodeStore.open(tmp_path / "a.zarr").n_episodes == 12
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "a.zarr").rglob("*")} == before
    # never overwrites
    code, _, err = run_cli(["filter", str(tmp_path / "a.zarr"), "--drop-worst", "1", "--out",
                            str(tmp_path / "f.zarr")], capsys)
    assert code == 2 and "already exists" in err and len(err.strip().splitlines()) == 1
    # --progress false: no bar (an experiment's filter steps passed it on and printed bars anyway)
    code, _, err = run_cli(["filter", str(tmp_path / "a.zarr"), "--drop-worst", "1", "--progress", "false",
                            "--out", str(tmp_path / "g.zarr")], capsys)
    assert code == 0 and "filter:" not in err and "ep/s" not in err, err


@pytest.mark.parametrize("args,msg", [(["--drop-worst", "100%"], "leaving none"),
                                      (["--drop-worst", "lots"], "drop-worst"),
                                      (["--drop-worst", "1", "--by", "beauty"], "--by"),
                                      ([], "--drop-worst")])
def test_cli_filter_bad_input(tmp_path, capsys, args, msg):
    make_store(tmp_path / "a.zarr", [line([0.3, 0], [0.6, 0], 20)] * 3)
    code, _, err = run_cli(["filter", str(tmp_path / "a.zarr"), "--out", str(tmp_path / "f.zarr"), *args], capsys)
    assert code == 2 and msg in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "f.zarr").exists()


def test_cli_filter_drop_start_box(tmp_path, capsys):
    starts = [(0.30, -0.2), (0.30, 0.15), (0.35, 0.25), (0.38, 0.0), (0.32, 0.30)]
    eps = [line(list(s), [0.6, 0.0], 20) for s in starts]
    make_store(tmp_path / "a.zarr", eps)
    code, out, err = run_cli(["filter", str(tmp_path / "a.zarr"), "--drop-start-box", "0.28,0.40,0.10,0.28",
                              "--out", str(tmp_path / "t.zarr")], capsys)
    assert code == 0, err
    new = EpisodeStore.open(tmp_path / "t.zarr")
    assert list(new.meta("source_episode").astype(int)) == [0, 3, 4]     # episodes 1 and 2 start in the box
    note = new.attrs["filtered"][-1]
    assert note["dropped_in_start_box"] == [1, 2] and note["start_box"] == [0.28, 0.40, 0.10, 0.28]
    assert "2 starting in box" in out
    # combined with --drop-worst: the union of both
    code, _, err = run_cli(["filter", str(tmp_path / "a.zarr"), "--drop-start-box", "0.28,0.40,0.10,0.28",
                            "--drop-worst", "1", "--out", str(tmp_path / "u.zarr")], capsys)
    assert code == 0, err
    assert EpisodeStore.open(tmp_path / "u.zarr").n_episodes in (2, 3)
    # a box holding every start is refused in one line
    code, _, err = run_cli(["filter", str(tmp_path / "a.zarr"), "--drop-start-box", "0,1,-1,1",
                            "--out", str(tmp_path / "v.zarr")], capsys)
    assert code == 2 and "leaving none" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["filter", str(tmp_path / "a.zarr"), "--drop-start-box", "0.4,0.3,0,1",
                            "--out", str(tmp_path / "w.zarr")], capsys)
    assert code == 2 and "x_min < x_max" in err
