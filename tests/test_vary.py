"""Variations at evaluation time and in recordings; several training seeds and their spread."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import SMALL_POLICY, load_repo_script, run_cli
from dpkit.config import DpkitError
from dpkit.data.store import EpisodeStore
from dpkit.envs import PushCubeConfig
from dpkit.envs.push_cube import PushCubeEnv
from dpkit.envs.vary import describe, draw, parse
from dpkit.eval.seeds import expand, seed_groups, split_name
from dpkit.stats import wilson_interval
from dpkit.record.recorder import RecordConfig, record

# The observation after reset(seed=7) and three steps, computed before variations existed
# (commit 1f200a6): the default task must stay bit-identical.
GOLDEN_SHA256 = "6b898bc8024bf2ef501d3ccd458bddc88e5e49d656e07cfa14ecf767693448fc"
GOLDEN_CUBE_POSE = [0.35501036047935486, 0.27804994583129883, 0.43304070830345154]
GOLDEN_EE = [0.24485991895198822, 0.04394130781292915]


def _golden_obs(cfg: PushCubeConfig) -> dict:
    env = PushCubeEnv(cfg)
    try:
        obs, _ = env.reset(seed=7)
        for a in ([0.25, 0.05], [0.3, 0.1], [0.32, 0.12]):
            obs, *_ = env.step(np.array(a))
        return obs
    finally:
        env.close()


def _sha(obs: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(obs):
        h.update(k.encode())
        h.update(np.ascontiguousarray(obs[k]).tobytes())
    return h.hexdigest()


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file() and p.name != "record_config.yaml"):
        h.update(str(f.relative_to(path)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


# ------------------------------------------------------------------ parsing
def test_parse_sets_keys_later_items_win_and_bad_specs_are_one_line(tmp_path, capsys):
    rules = parse(["colour-shift", "light=random", "cube_size=0.045:0.05", "cube_color=0.1/0.2/0.9"])
    assert set(rules) == {"cube_color", "table_color", "light_direction", "light_intensity", "cube_size"}
    assert describe(["cube_color=0.1/0.2/0.9"]) == {"cube_color": [0.1, 0.2, 0.9]}
    assert describe(["cube_size=0.045:0.05"]) == {"cube_size": {"uniform": [0.045, 0.05]}}
    assert describe(["color-shift"]) == describe(["colour-shift"])
    assert parse([]) == {} and parse(["none"]) == {}
    assert set(parse(["all"])) >= {"cube_size", "cube_mass", "camera", "distractor", "light_direction"}
    for bad, needle in [("sparkle", "unknown variation set 'sparkle'"), ("cube_size=big", "expected 1 numbers"),
                        ("cube_size=0.3", "must lie in"), ("cube_size=0.06:0.04", "above high"),
                        ("cube_color=1/2", "expected 3 numbers"), ("wobble=random", "unknown key 'wobble'"),
                        ("light=dim", "only takes 'random'"), ("distractor=maybe", "distractor=random")]:
        with pytest.raises(DpkitError, match=needle):
            PushCubeConfig(vary=(bad,)).validate()
    store = tmp_path / "s.zarr"
    code, _, err = run_cli(["record", "--out", str(store), "--episodes", "1", "--vary", "cube_size=huge"], capsys)
    assert code == 2 and "vary: cube_size=huge" in err and len(err.strip().splitlines()) == 1
    assert not store.exists()
    code, _, err = run_cli(["eval", "no-such-ckpt", "--out", str(tmp_path / "ev"), "--vary", "neon"], capsys)
    assert code == 2 and "unknown variation set 'neon'" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ default = today's task
def test_default_env_is_bit_identical_to_the_plain_task():
    # The golden values were taken with absolute EE targets (the default before issue 27).
    cfg = PushCubeConfig(obs=("rgb", "seg", "wrist"), image_size=48, action_mode="ee_abs")
    obs = _golden_obs(cfg)
    assert obs["cube_pose"].tolist() == GOLDEN_CUBE_POSE and obs["ee_pos"].tolist() == GOLDEN_EE
    assert _sha(obs) == GOLDEN_SHA256
    explicit = PushCubeConfig(obs=("rgb", "seg", "wrist"), image_size=48, action_mode="ee_abs", vary=("none",),
                              light_direction=None,
                              light_intensity=1.0, distractor=False, cube_size=0.05,
                              cube_color=(0.85, 0.1, 0.1))
    assert _sha(_golden_obs(explicit)) == GOLDEN_SHA256


# ------------------------------------------------------------------ seeded draws
def test_draws_depend_only_on_the_episode_seed():
    base = PushCubeConfig()
    spec = ["all"]
    assert draw(spec, 11, base) == draw(spec, 11, base)
    assert draw(spec, 11, base) != draw(spec, 12, base)
    # Each key has its own generator: adding other keys does not change its draw.
    assert draw(["cube_color=random"], 5, base)["cube_color"] == draw(spec, 5, base)["cube_color"]
    # An env's episode does not depend on the episodes it ran before (workers reuse envs).
    cfg = PushCubeConfig(obs=("seg",), image_size=32, vary=("colour-shift", "cube-size", "distractor"))
    a, b = PushCubeEnv(cfg), PushCubeEnv(cfg)
    try:
        for s in (3, 4):
            a.reset(seed=s)
        oa, _ = a.reset(seed=9)
        ob, _ = b.reset(seed=9)
        assert a.variation == b.variation and a.variation
        assert all(np.array_equal(oa[k], ob[k]) for k in oa)
        assert a.cfg.cube_size == a.variation["cube_size"] and a.base_cfg.cube_size == 0.05
    finally:
        a.close()
        b.close()


def test_varied_size_colour_light_and_distractor_change_the_sim():
    blue = (0.1, 0.2, 0.9)
    cfg = PushCubeConfig(obs=("rgb", "seg"), image_size=64,
                         vary=("cube_size=0.06", "cube_color=0.1/0.2/0.9", "distractor=on"))
    env = PushCubeEnv(cfg)
    plain = PushCubeEnv(PushCubeConfig(obs=("rgb", "seg"), image_size=64))
    try:
        obs, _ = env.reset(seed=1, options={"cube_xy": (0.35, 0.0), "cube_yaw": 0.0})
        lo, hi = env.c.getAABB(env.bodies["cube"])
        assert np.allclose(np.subtract(hi, lo), 0.06, atol=2e-3)       # AABB carries a small margin
        seg = {tuple(c) for c in obs["seg"].reshape(-1, 3)}
        cube_seg = tuple(int(round(255 * v)) for v in blue)
        assert cube_seg in seg                                          # seg keeps the new colour
        assert tuple(int(round(255 * v)) for v in cfg.distractor_color) in seg
        mask = np.all(obs["seg"] == cube_seg, axis=-1)
        assert mask.sum() > 3
        rgb = obs["rgb"][mask].astype(float).mean(axis=0)
        assert rgb[2] > rgb[0] + 40                                     # the cube is blue in RGB too
        p_obs, _ = plain.reset(seed=1, options={"cube_xy": (0.35, 0.0), "cube_yaw": 0.0})
        red_seg = tuple(int(round(255 * v)) for v in plain.cfg.cube_color)
        assert mask.sum() > np.all(p_obs["seg"] == red_seg, axis=-1).sum()  # a larger cube covers more pixels
    finally:
        env.close()
        plain.close()
    dim = PushCubeEnv(PushCubeConfig(obs=("rgb", "seg"), image_size=64, vary=("light_intensity=0.5",)))
    try:
        d_obs, _ = dim.reset(seed=1, options={"cube_xy": (0.35, 0.0), "cube_yaw": 0.0})
        assert d_obs["rgb"].mean() < 0.7 * p_obs["rgb"].mean()
        assert np.array_equal(d_obs["seg"], p_obs["seg"])            # light never changes segmentation
    finally:
        dim.close()


# ------------------------------------------------------------------ recording
@pytest.mark.slow
def test_record_vary_stores_the_spec_and_does_not_depend_on_workers(tmp_path):
    spec = ("cube-size", "colour-shift")
    a, b = tmp_path / "a.zarr", tmp_path / "b.zarr"
    record(RecordConfig(out=str(a), episodes=2, seed=3, workers=1, vary=spec, progress=False))
    record(RecordConfig(out=str(b), episodes=2, seed=3, workers=2, vary=spec, progress=False))
    assert _digest(a) == _digest(b)
    attrs = EpisodeStore.open(a).attrs
    assert attrs["env_config"]["vary"] == list(spec)
    assert attrs["vary"] == describe(spec) and attrs["recordings"][0]["vary"] == list(spec)
    assert "cube-size" in (a / "record_config.yaml").read_text()
    plain = tmp_path / "plain.zarr"
    record(RecordConfig(out=str(plain), episodes=1, workers=1, progress=False))
    assert _digest(plain) != _digest(a)
    with pytest.raises(DpkitError, match="differs in vary"):          # one store, one condition
        record(RecordConfig(out=str(plain), episodes=1, workers=1, vary=spec, progress=False))
    # A store written before the new env fields existed still takes appends.
    meta = json.loads((plain / "zarr.json").read_text())
    for key in ("vary", "light_intensity", "light_direction", "distractor"):
        meta["attributes"]["env_config"].pop(key)
    (plain / "zarr.json").write_text(json.dumps(meta))
    record(RecordConfig(out=str(plain), episodes=1, workers=1, progress=False))
    assert EpisodeStore.open(plain).n_episodes == 2


# ------------------------------------------------------------------ seeds
@pytest.mark.slow
def test_train_seeds_one_run_each_and_eval_groups_them(tmp_path, capsys):
    store = tmp_path / "d.zarr"
    record(RecordConfig(out=str(store), episodes=2, workers=1, progress=False))
    out = tmp_path / "rgb"
    code, text, err = run_cli(["train", "--data", str(store), "--out", str(out), "--seeds", "0,1",
                               "--train.steps", "2", "--train.ckpt_every", "2", *SMALL_POLICY], capsys)
    assert code == 0, err
    for s in (0, 1):
        run = out / f"seed-{s}"
        assert (run / "policy" / "policy.json").is_file()
        assert f"seed: {s}" in (run / "train_config.yaml").read_text()
    assert "trained 2 seeds" in text
    from dpkit.provenance import versions            # every result keeps the install it was made with
    assert versions()["numpy"] == np.__version__
    assert EpisodeStore.open(store).attrs["recordings"][0]["versions"] == versions()
    assert json.loads((out / "seed-0" / "policy" / "policy.json").read_text())["versions"] == versions()
    w0 = (out / "seed-0" / "policy" / "policy.safetensors").read_bytes()
    assert w0 != (out / "seed-1" / "policy" / "policy.safetensors").read_bytes()
    code, _, err = run_cli(["train", "--data", str(store), "--out", str(out), "--seeds", "1,1"], capsys)
    assert code == 2 and "distinct" in err
    assert expand([f"{out}@2"]) == [f"{out / 'seed-0'}@2", f"{out / 'seed-1'}@2"]
    # Resuming the multi-seed run resumes every seed (both are done here).
    code, text, err = run_cli(["train", "--resume", str(out)], capsys)
    assert code == 0, err
    assert "seed 0: 2 steps" in text and "seed 1: 2 steps" in text
    from dpkit.eval.evaluate import EvalConfig, evaluate
    ev = tmp_path / "ev"
    doc = evaluate(EvalConfig(checkpoints=[str(out)], out=str(ev), episodes=2, steps=[2], group=2, workers=0,
                              vary=["cube-small"], env_overrides={"max_steps": 24}, progress=False, plots=False))
    names = [p["name"] for p in doc["policies"]]
    assert names == ["rgb-seed-0-k2", "rgb-seed-1-k2"]
    assert doc["policies"][0]["vary"] == ["cube-small"] and doc["policies"][0]["train_vary"] == []
    assert json.loads((ev / "rgb-seed-0-k2" / "summary.json").read_text())["versions"] == versions()
    (group,) = doc["seed_groups"]
    assert group["name"] == "rgb-k2" and group["seeds"] == [0, 1] and group["episodes"] == 4
    rows = [json.loads(x) for x in (ev / names[0] / "episodes.jsonl").read_text().splitlines()]
    assert all(0.04 <= r["variation"]["cube_size"] <= 0.045 for r in rows)


def _summary(path, policies):
    path.mkdir(parents=True)
    pols = []
    for name, succ in policies:
        rate = succ / 100
        pols.append({"name": name, "success_rate": rate, "successes": succ, "episodes": 100,
                     "ci95": list(wilson_interval(succ, 100)), "steps": 10, "vary": ["colour-shift"],
                     "train_vary": [], "latency_ms": {"mean": 5.0, "median": 5.0, "p95": 6.0}})
    (path / "summary.json").write_text(json.dumps({"format": "dpkit-eval", "policies": pols}))


def test_seed_spread_in_summary_and_report(tmp_path):
    assert split_name("rgb-seed-2-k10") == ("rgb-k10", 2) and split_name("rgbseed-2") is None
    pols = [{"name": f"rgb-seed-{s}", "success_rate": r / 100, "successes": r, "episodes": 100}
            for s, r in ((0, 60), (1, 70), (2, 80))] + [{"name": "seg", "success_rate": 0.5, "successes": 50,
                                                          "episodes": 100}]
    (g,) = seed_groups(pols)
    assert g["name"] == "rgb" and g["n"] == 3 and g["seeds"] == [0, 1, 2]
    assert g["success_mean"] == pytest.approx(0.7) and g["success_std"] == pytest.approx(0.1)
    assert g["pooled_ci95"] == pytest.approx(list(wilson_interval(210, 300)))
    half = 4.302653 * 0.1 / np.sqrt(3)                      # t(0.975, 2)
    assert g["seed_ci95"] == pytest.approx([0.7 - half, min(1.0, 0.7 + half)], abs=1e-5)
    from dpkit.report.report import ReportConfig, write_report
    _summary(tmp_path / "a", [("rgb-seed-0", 60), ("rgb-seed-1", 70), ("rgb-seed-2", 80), ("seg", 50)])
    r = write_report(ReportConfig(results=[str(tmp_path / "a")], out=str(tmp_path / "rep")))
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| Across training seeds: mean ± sd [%] | 70.0 ± 10.0 (n=3) | 70.0 ± 10.0 (n=3) | 70.0 ± 10.0 (n=3) | – |" in md
    assert "| Variations (evaluation) | colour-shift |" in md
    assert "## Across training seeds" in md and "| rgb | 0, 1, 2 | 70.0 ± 10.0 | 60.0–80.0 |" in md
    assert "id=\"seeds\"" in (tmp_path / "rep" / "report.html").read_text()
    assert r["seed_groups"][0]["n"] == 3
    assert r["figures"] >= 2 and "![Across training seeds" in md and "](seeds.png)" in md
    assert (tmp_path / "rep" / "seeds.png").stat().st_size > 0


# ------------------------------------------------------------------ recipes
@pytest.mark.parametrize("recipe, sizes", [("gen-colour-shift.yaml", ("small", "full")),
                                           ("gen-colour-shift-3seed.yaml", ("small", "full")),
                                           ("gen-cube-size.yaml", ("small", "full", "state"))])
def test_generalisation_recipes_check_at_every_size(recipe, sizes, capsys):
    from dpkit.experiment import ExperimentConfig, Runner
    path = Path(__file__).resolve().parents[1] / "experiments" / recipe
    for size in sizes:
        log = Runner(ExperimentConfig(recipe=str(path), size=size, dry_run=True)).run()
        kinds = [s["kind"] for s in log["steps"]]
        assert kinds[0] == "record" and "eval" in kinds and kinds[-1] == "report"
        trains = [s["config"] for s in log["steps"] if s["kind"] == "train"]
        assert trains and all(list(t.seeds) == [0, 1, 2] for t in trains)
        assert any(s["config"].vary for s in log["steps"] if s["kind"] == "eval")


@pytest.mark.slow
def test_vary_frames_script_shows_the_same_start_under_another_appearance(tmp_path):
    mod = load_repo_script("scripts/vary_frames.py")
    seeds = [7, 8]
    plain, shifted, lit = (mod.first_frames(v, seeds) for v in ((), ("colour-shift",), ("lighting",)))
    for (rgb, seg), (rgb_c, seg_c), (rgb_l, seg_l) in zip(plain, shifted, lit):
        assert rgb.shape == (96, 96, 3) and not np.array_equal(rgb, rgb_c) and not np.array_equal(rgb, rgb_l)
        np.testing.assert_array_equal(seg, seg_l)      # light never changes a segmentation pixel
        assert not np.array_equal(seg, seg_c)          # a new cube/table colour does
    out = tmp_path / "frames.png"
    mod.main(["--episodes", "1", "--sets", "none,lighting", "--out", str(out)])
    assert out.stat().st_size > 1000


def test_class_seg_colours_ignore_the_drawn_appearance():
    def first(**kw):
        env = PushCubeEnv(PushCubeConfig(obs=("state", "rgb", "seg"), **kw))
        try:
            obs, _ = env.reset(seed=11)
            return obs["rgb"], obs["seg"]
        finally:
            env.close()

    rgb, seg = first()
    rgb_o, seg_o = first(vary=("colour-shift", "lighting"))
    rgb_c, seg_c = first(vary=("colour-shift", "lighting"), seg_colors="class")
    assert not np.array_equal(seg, seg_o)                  # object colours follow the drawn colours
    np.testing.assert_array_equal(seg, seg_c)              # class colours: the plain task's image
    np.testing.assert_array_equal(rgb_o, rgb_c)            # RGB is the same either way
    assert not np.array_equal(rgb, rgb_c)
    with pytest.raises(DpkitError, match="unknown seg_colors 'labels'"):
        PushCubeConfig(seg_colors="labels").validate()
