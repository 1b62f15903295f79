"""Beyond push-cube: any gymnasium env (tests/generic_env.py) and any dataset (npz, LeRobot)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import run_cli
from dpkit.config import DpkitError, from_dict

ENV = ["--env-id", "DpkitTest/PointReach-v0", "--env-module", "generic_env"]
BOX_ENV = ["--env-id", "DpkitTest/PointReachBox-v0", "--env-module", "generic_env",
           "--gym.obs.pos", "[0:2]", "--gym.obs.goal", "[2:4]"]
# The tiny preset with a narrower U-Net and x0 prediction: learns the toy task in ~1 minute of CPU.
FAST_TRAIN = ["--preset", "tiny", "--policy.unet.down_dims", "16,32", "--policy.unet.step_embed_dim", "16",
              "--policy.diffusion.prediction_type", "sample", "--train.batch_size", "32", "--train.lr", "3e-3",
              "--train.warmup_steps", "5", "--train.val_every", "100000", "--train.ckpt_every", "100000",
              "--progress", "false", "--train.threads", "1"]


def _gym(**kw):
    from dpkit.envs.generic import GymConfig
    return from_dict(GymConfig, {"env_id": "DpkitTest/PointReachBox-v0", "env_module": "generic_env", **kw})


# ---------------------------------------------------------------- the env adapter
def test_box_obs_mapping_actions_and_success_rules():
    from dpkit.envs.generic import GymEnv
    env = GymEnv(_gym(obs={"pos": "[0:2]", "goal": "*[2:4]", "all": "*"},
                      action={"scale": [0.5], "offset": [0.1, 0.0]},
                      success={"key": "distance", "op": "<", "threshold": 5.0}, stop_on_success=False))
    obs, _ = env.reset(seed=3)
    assert set(obs) == {"pos", "goal", "all"}
    np.testing.assert_allclose(np.concatenate([obs["pos"], obs["goal"]]), obs["all"])
    np.testing.assert_allclose(env.to_env_action([4.0, -1.0]), [1.0, -0.5])        # scaled, offset, clipped
    np.testing.assert_allclose(env.to_policy_action([0.6, -0.5]), [1.0, -1.0])
    _, _, terminated, _, info = env.step(np.zeros(2))
    assert info["is_success"] and not terminated           # distance < 5 always; no stop
    env.close()
    env = GymEnv(_gym(success={"source": "terminated"}, max_steps=3, env_kwargs={"tolerance": "0.001"}))
    assert env.env.unwrapped.tolerance == 0.001            # text from the command line, read as a number
    env.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, info = env.step(np.zeros(2))
    assert truncated and not terminated and not info["is_success"]
    env.close()


def test_render_images_and_dict_defaults(tmp_path, capsys):
    from dpkit.data.store import EpisodeStore
    from dpkit.envs.generic import GymConfig, GymEnv
    env = GymEnv(from_dict(GymConfig, {"env_id": "DpkitTest/PointReach-v0", "env_module": "generic_env",
                                       "obs": {"pos": "pos", "goal": "goal", "pixels": "render"},
                                       "image_size": [16, 16]}))
    obs, _ = env.reset(seed=0)
    assert obs["pixels"].shape == (16, 16, 3) and obs["pixels"].dtype == np.uint8
    assert env.image_keys() == ["pixels"]
    env.render_frames = False                               # frames no prediction uses are not rendered
    obs, *_ = env.step(np.zeros(2))
    assert "pixels" not in obs
    env.close()
    out = tmp_path / "img.zarr"
    code, _, err = run_cli(["record-gym", *ENV, "--expert", "generic_env:expert", "--episodes", "2",
                            "--gym.obs.pos", "pos", "--gym.obs.goal", "goal", "--gym.obs.pixels", "render",
                            "--gym.image_size", "16,16", "--out", str(out), "--progress", "false"], capsys)
    assert code == 0, err
    store = EpisodeStore.open(out)
    assert store.array("pixels").shape[1:] == (16, 16, 3)
    assert store.attrs["observation_keys"] == {"lowdim": ["pos", "goal"], "image": ["pixels"]}


def test_bad_env_and_expert_are_one_line_errors(tmp_path, capsys):
    code, _, err = run_cli(["record-gym", "--env-id", "NoSuch/Env-v9", "--expert", "zero",
                            "--out", str(tmp_path / "x.zarr")], capsys)
    assert code == 2 and "cannot make gymnasium env 'NoSuch/Env-v9'" in err and "--env-module" in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["record-gym", *ENV, "--expert", "generic_env:nothing",
                            "--out", str(tmp_path / "y.zarr")], capsys)
    assert code == 2 and "has no 'nothing'" in err
    code, _, err = run_cli(["record-gym", "--env-id", "X-v0", "--env-module", "no_such_module_xyz",
                            "--expert", "zero", "--out", str(tmp_path / "z.zarr")], capsys)
    assert code == 2 and "cannot import env module 'no_such_module_xyz'" in err
    code, _, err = run_cli(["record-gym", *ENV, "--expert", "zero", "--gym.success.op", "~",
                            "--out", str(tmp_path / "w.zarr")], capsys)
    assert code == 2 and "success.op" in err


# ---------------------------------------------------------------- declared keys
def test_store_inputs_from_declared_keys():
    from dpkit.policy.config import PolicyConfig, with_store_inputs
    attrs = {"observation_keys": {"lowdim": ["pos", "goal"], "image": ["cam"]}, "action_key": "act"}
    given = PolicyConfig()
    cfg = with_store_inputs(given, attrs)
    assert cfg.lowdim_keys == ("pos", "goal") and cfg.image_keys == () and cfg.action_key == "act"
    assert given == PolicyConfig()                            # the config given is not changed
    cfg = with_store_inputs(PolicyConfig(obs=("state", "cam")), attrs)
    cfg.validate()
    assert cfg.image_keys == ("cam",) and cfg.obs_keys == ("pos", "goal", "cam")
    with pytest.raises(DpkitError, match="'rgb' is not declared"):
        with_store_inputs(PolicyConfig(obs=("state", "rgb")), attrs)
    cfg = with_store_inputs(PolicyConfig(lowdim_inputs=("goal",)), attrs)     # explicit inputs win
    assert cfg.lowdim_keys == ("goal",)
    cfg = with_store_inputs(PolicyConfig(), {"env_config": {}})              # push-cube store: unchanged
    assert cfg.lowdim_keys == ("ee_pos", "cube_pose") and not cfg.generic


def test_train_config_reads_the_store_declarations(tmp_path):
    from dpkit.data.store import EpisodeStore
    from dpkit.policy.train_config import TrainConfig, resolved
    _toy_store(tmp_path / "a.zarr")
    given = TrainConfig(data=str(tmp_path / "a.zarr"), out=str(tmp_path / "run"))
    given.validate()                                           # pure: reads nothing, changes nothing
    assert given == TrainConfig(data=str(tmp_path / "a.zarr"), out=str(tmp_path / "run"))
    cfg = resolved(given)
    assert cfg.policy.lowdim_keys == ("pos",) and cfg.policy.action_key == "action"
    assert given.policy.lowdim_keys == ("ee_pos", "cube_pose")
    bare = EpisodeStore.create(tmp_path / "bare.zarr", {})     # declares nothing: name the keys
    bare.append_episode({"q": np.zeros((3, 2), np.float32), "u": np.zeros((3, 1), np.float32)})
    cfg = from_dict(TrainConfig, {"data": str(bare.path), "out": str(tmp_path / "r2"),
                                  "policy": {"lowdim_inputs": ["q"], "action_key": "u"}})
    assert cfg.policy.obs_keys == ("q",)


# ---------------------------------------------------------------- end to end
@pytest.mark.slow
def test_record_train_eval_on_a_foreign_env(tmp_path, capsys):
    """Record a scripted expert in the toy env, train on its state, evaluate on the Box
    variant of the env through an observation mapping; beat the zero-action baseline."""
    data = tmp_path / "toy.zarr"
    code, out, err = run_cli(["record-gym", *ENV, "--expert", "generic_env:expert", "--episodes", "60",
                              "--out", str(data), "--progress", "false"], capsys)
    assert code == 0, err
    assert "60/60 successful" in out
    attrs = json.loads((data / "zarr.json").read_text())["attributes"]
    assert "env_config" not in attrs and attrs["action_key"] == "action"   # no push-cube attributes
    code, out, err = run_cli(["record-gym", *ENV, "--expert", "zero", "--episodes", "10",
                              "--out", str(tmp_path / "zero.zarr"), "--progress", "false"], capsys)
    assert code == 0 and "0/10 successful" in out                            # the baseline: 0 %
    run = tmp_path / "run"
    code, out, err = run_cli(["train", "--data", str(data), "--out", str(run), "--train.steps", "80",
                              *FAST_TRAIN], capsys)
    assert code == 0, err
    meta = json.loads((run / "policy" / "policy.json").read_text())
    assert meta["policy_config"]["lowdim_inputs"] == ["goal", "pos"]
    assert meta["gym"]["env_id"] == "DpkitTest/PointReach-v0"
    ev = tmp_path / "eval"
    code, out, err = run_cli(["eval", str(run / "policy"), *BOX_ENV, "--episodes", "16", "--group", "16",
                              "--workers", "0", "--steps", "4", "--progress", "false", "--out", str(ev)], capsys)
    assert code == 0, err
    summary = json.loads((ev / "summary.json").read_text())["policies"][0]
    assert summary["episodes"] == 16
    assert summary["success_rate"] >= 0.5, summary["success_rate"]
    bare = tmp_path / "bare"                   # trained on named keys, env unknown: needs --env-id
    bare.mkdir()
    for f in (run / "policy").iterdir():
        (bare / f.name).write_bytes(f.read_bytes())
    meta.pop("gym")
    (bare / "policy.json").write_text(json.dumps(meta))
    code, _, err = run_cli(["eval", str(bare), "--episodes", "1", "--out", str(tmp_path / "e2")], capsys)
    assert code == 2 and "--env-id" in err
    code, _, err = run_cli(["eval", str(run / "policy"), "--env-id", "DpkitTest/PointReachBox-v0",
                            "--gym.obs", "{}", "--episodes", "1", "--workers", "0", "--out",
                            str(tmp_path / "bad")], capsys)
    assert code == 2 and "has no 'goal'" in err                           # Box obs, no mapping


# ---------------------------------------------------------------- npz import / export
def _toy_store(path, episodes=3, images=False):
    from dpkit.data.store import EpisodeStore
    rng = np.random.default_rng(0)
    store = EpisodeStore.create(path, {"observation_keys": {"lowdim": ["pos"], "image": ["cam"] if images else []},
                                       "action_key": "action", "fps": 10.0})
    for e in range(episodes):
        T = 4 + e
        arrays = {"pos": rng.normal(size=(T, 2)).astype(np.float32),
                  "action": rng.normal(size=(T, 2)).astype(np.float32),
                  "reward": rng.normal(size=T).astype(np.float32)}
        if images:
            arrays["cam"] = rng.integers(0, 255, size=(T, 8, 8, 3), dtype=np.uint8)
        store.append_episode(arrays, {"seed": 100 + e, "return": float(e) / 3})
    return store


def _same_store(a, b):
    assert a.n_episodes == b.n_episodes and a.keys == b.keys
    np.testing.assert_array_equal(a.episode_ends, b.episode_ends)
    for k in a.keys:
        np.testing.assert_array_equal(a.load([k])[k], b.load([k])[k])
    for name in ("seed", "return", "episode_crc"):
        np.testing.assert_array_equal(a.meta(name), b.meta(name))


def test_npz_export_import_round_trip(tmp_path, capsys):
    from dpkit.data.store import EpisodeStore
    src = _toy_store(tmp_path / "a.zarr", images=True)
    code, _, err = run_cli(["export", str(src.path), "--format", "npz", "--out", str(tmp_path / "npz")], capsys)
    assert code == 0, err
    assert len(list((tmp_path / "npz").glob("*.npz"))) == 3
    code, out, err = run_cli(["import", str(tmp_path / "npz"), "--out", str(tmp_path / "b.zarr")], capsys)
    assert code == 0, err
    back = EpisodeStore.open(tmp_path / "b.zarr", verify=True)
    _same_store(src, back)
    assert back.attrs["observation_keys"] == src.attrs["observation_keys"] and back.attrs["fps"] == 10.0
    code, _, err = run_cli(["import", str(tmp_path / "npz"), "--out", str(tmp_path / "b.zarr")], capsys)
    assert code == 2 and "--overwrite" in err


def test_npz_import_guesses_keys_and_refuses_bad_files(tmp_path, capsys):
    from dpkit.data.store import EpisodeStore
    folder = tmp_path / "eps"
    folder.mkdir()
    for e in range(2):
        np.savez(folder / f"ep{e}.npz", obs=np.zeros((5, 3), np.float32), action=np.ones((5, 2), np.float32),
                 image=np.zeros((5, 8, 8, 3), np.uint8), reward=np.zeros(5, np.float32), seed=np.int64(e))
    code, out, err = run_cli(["import", str(folder), "--out", str(tmp_path / "g.zarr")], capsys)
    assert code == 0, err
    store = EpisodeStore.open(tmp_path / "g.zarr")
    assert store.attrs["observation_keys"] == {"lowdim": ["obs"], "image": ["image"]}
    assert store.meta("seed").tolist() == [0, 1]
    np.savez(folder / "ep2.npz", obs=np.zeros((5, 3)), action=np.ones((4, 2)))
    code, _, err = run_cli(["import", str(folder), "--out", str(tmp_path / "h.zarr")], capsys)
    assert code == 2 and "ep2.npz: arrays differ in length" in err
    (folder / "ep2.npz").unlink()
    np.savez(folder / "ep2.npz", obs=np.array([{"a": 1}] * 5, dtype=object), action=np.ones((5, 2)))
    code, _, err = run_cli(["import", str(folder), "--out", str(tmp_path / "i.zarr")], capsys)
    assert code == 2 and "pickled" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["import", str(folder), "--out", str(tmp_path / "j.zarr"), "--lowdim", "nope"],
                           capsys)
    assert code == 2 and "declared key 'nope'" in err


