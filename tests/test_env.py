import gymnasium as gym
import numpy as np
import pytest

import dpkit.envs  # noqa: F401  (registers the ids)
from dpkit.config import DpkitError
from dpkit.envs import PUSH_ID, TIME_CRITICAL_ID, PushCubeConfig
from dpkit.envs.push_cube import PushCubeEnv, fold_yaw


def test_reset_obs_and_spaces(env):
    obs, info = env.reset(seed=3)
    assert set(obs) == {"ee_pos", "cube_pose", "joints"}
    assert env.observation_space.contains(obs)
    cx, cy = obs["cube_pose"][:2]
    assert 0.28 <= cx <= 0.40 and -0.35 <= cy <= 0.35
    assert info["steps"] == 0 and not info["is_success"]
    again, _ = env.reset(seed=3)
    assert np.array_equal(again["cube_pose"], obs["cube_pose"])


def test_ik_tracking_error_below_one_mm(env):
    env.reset(seed=0, options={"cube_xy": (0.35, 0.3)})
    for target in [(0.30, -0.20), (0.55, -0.30), (0.65, 0.05)]:
        for _ in range(30):
            env.step(env.ee_target_to_action(np.array(target)))
        err = np.linalg.norm(env.robot.ee_pos() - np.array([*target, env.cfg.ee_height]))
        assert err < 1e-3, (target, err)


def test_success_and_truncation():
    e = PushCubeEnv(PushCubeConfig(max_steps=3, action_mode="ee_abs"))
    try:
        obs, _ = e.reset(seed=0, options={"cube_xy": (0.605, 0.0)})
        _, r, term, trunc, info = e.step(obs["ee_pos"])
        assert term and info["is_success"] and r == 1.0
        obs, _ = e.reset(seed=0, options={"cube_xy": (0.35, 0.0)})
        for _ in range(3):
            _, _, term, trunc, _ = e.step(obs["ee_pos"])
        assert trunc and not term
    finally:
        e.close()


def test_images_seg_colours_and_render_skipping():
    e = PushCubeEnv(PushCubeConfig(obs=("rgb", "seg", "wrist"), image_size=64))
    try:
        obs, _ = e.reset(seed=1, options={"cube_xy": (0.35, 0.0), "cube_yaw": 0.0})
        for key in ("rgb", "seg", "wrist"):
            assert obs[key].shape == (64, 64, 3) and obs[key].dtype == np.uint8
        seg = obs["seg"].reshape(-1, 3)
        colours = {tuple(c) for c in np.unique(seg, axis=0)}
        cube = tuple(int(round(255 * v)) for v in e.cfg.cube_color)
        assert cube in colours                      # the cube keeps its primary colour
        assert len(colours) <= 5                    # background, table, robot, cube, target
        e.render_frames = False
        obs, *_ = e.step(np.zeros(2))
        assert "rgb" not in obs and "seg" not in obs
        assert e.render().shape == (e.cfg.render_size, e.cfg.render_size, 3)
    finally:
        e.close()


def test_action_modes_move_the_arm():
    for mode in ("ee_abs", "ee_rel", "joints"):
        e = PushCubeEnv(PushCubeConfig(action_mode=mode))
        try:
            obs, _ = e.reset(seed=0, options={"cube_xy": (0.35, 0.3)})
            for _ in range(25):
                obs, *_ = e.step(e.ee_target_to_action(np.array([0.3, -0.2])))
            assert np.linalg.norm(obs["ee_pos"] - [0.3, -0.2]) < 0.005, mode
            assert e.action_space.shape == ((7,) if mode == "joints" else (2,))
        finally:
            e.close()


def test_step_limit_scales_with_speed_and_clips_a_long_action(env):
    env.reset(seed=0, options={"cube_xy": (0.35, 0.3)})
    assert env.step_limit == env.cfg.max_ee_step
    ee = env.ee_xy()
    env.speed_scale = 0.5
    try:
        assert env.step_limit == pytest.approx(0.5 * env.cfg.max_ee_step)
        out = env._clip_target(ee + np.array([0.1, 0.0]))        # 10 cm asked: a half step given
        assert np.linalg.norm(out - ee) == pytest.approx(env.step_limit)
    finally:
        env.speed_scale = 1.0


def test_time_critical_clock_charges_latency():
    e = gym.make(TIME_CRITICAL_ID).unwrapped
    try:
        obs, info = e.reset(seed=0, options={"cube_xy": (0.35, 0.3)})
        assert e.cfg.time_limit_s == 5.0 and e.cfg.action_mode == "joints"
        e.step(obs["joints"])
        assert e.sim_time == pytest.approx(0.05)
        done = e.advance(0.2)                   # a 200 ms policy call
        assert e.sim_time == pytest.approx(0.25) and not done
        assert e.advance(10.0)                  # past the 5 s limit
        *_, trunc, info = e.step(obs["joints"])
        assert trunc and not info["is_success"]
    finally:
        e.close()


def test_registered_ids_and_bad_config():
    e = gym.make(PUSH_ID)
    obs, _ = e.reset(seed=0)
    assert "cube_pose" in obs
    e.close()
    with pytest.raises(DpkitError, match="unknown observation mode"):
        PushCubeEnv(PushCubeConfig(obs=("depth",)))
    with pytest.raises(DpkitError, match="unknown action mode"):
        PushCubeEnv(PushCubeConfig(action_mode="torque"))


def test_bad_action_raises(env):
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.array([np.nan, 0.0]))


def test_fold_yaw():
    assert fold_yaw(np.pi / 2) == pytest.approx(0.0)
    assert -np.pi / 4 <= fold_yaw(2.0) < np.pi / 4
