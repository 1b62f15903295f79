"""``dpkit view STORE``: one recorded push-cube demonstration replayed to an MP4 video
with its data-quality scores (:func:`view_episode` says how it replays), drawn with the
video tools of :mod:`dpkit.eval.video`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError
from dpkit.eval.video import Stage, capture, check_options, overlay, pick_frames, write_mp4, write_poster

REPLAY_TOLERANCE_M = 0.005      # replayed cube or EE this far off the recording: set the poses instead
SCORE_LABELS = {"smoothness": "smooth", "coverage": "cover", "diversity": "divers", "error_handling": "errors"}


@dataclass
class ViewConfig:
    """Replay one recorded demonstration to an MP4 video with its data-quality scores."""

    store: str = ""
    out: str = ""                # FILE.mp4 (its poster: FILE.png)
    episode: int = -1            # the store's episode index (default 0)
    worst_by: str = ""           # smoothness | coverage | diversity | error_handling: the lowest-scoring episode
    replay: str = "auto"         # auto (actions, else poses) | actions | poses
    size: int = 256
    every: int = 1               # a frame every N steps (and the last)

    def validate(self) -> None:
        from dpkit.data.quality import SCORES
        if not self.store:
            raise DpkitError("view needs a store: dpkit view DATA.zarr [--episode I | --worst_by SCORE] --out FILE.mp4")
        if not self.out or not self.out.endswith(".mp4"):
            raise DpkitError("view needs --out FILE.mp4")
        if self.worst_by and self.worst_by not in SCORES:
            raise DpkitError(f"--worst_by '{self.worst_by}' is not one of {', '.join(SCORES)}")
        if self.worst_by and self.episode >= 0:
            raise DpkitError("give --episode or --worst_by, not both")
        if self.replay not in ("auto", "actions", "poses"):
            raise DpkitError(f"--replay must be auto, actions or poses, got '{self.replay}'")
        check_options(0, "first", self.size, self.every)


def _replay_actions(env, seed: int, rec: dict, strict: bool) -> tuple[list | None, float]:
    """Reset with the episode's seed and step its recorded actions; the logged states and
    the largest distance of the replayed cube/EE from the recorded ones (None: diverged)."""
    obs, _ = env.reset(seed=seed)
    states, worst = [(capture(env), 0, 0.0)], 0.0
    for t, action in enumerate(rec["action"]):
        worst = max(worst, float(np.linalg.norm(obs["cube_pose"][:2] - rec["cube_pose"][t, :2])),
                    float(np.linalg.norm(obs["ee_pos"][:2] - rec["ee_pos"][t, :2])))
        if worst > REPLAY_TOLERANCE_M and not strict:
            return None, worst
        obs, _, _, _, info = env.step(action)
        states.append((capture(env), int(info["steps"]), float(info["sim_time"])))
    return states, worst


def _replay_poses(env, seed: int | None, rec: dict) -> list:
    """The recorded arm angles (IK from the EE where a store has none) and cube poses, set
    directly: what the recording saw, without physics."""
    from dpkit.envs.robot import ARM_JOINTS, FINGER_JOINTS
    env.reset(seed=seed)
    c, cfg = env.c, env.cfg
    q = env.robot.joints()
    states = []
    for t in range(len(rec["cube_pose"])):
        if "joints" in rec:
            q = rec["joints"][t]
        else:
            q, _ = env.robot.ik.solve([rec["ee_pos"][t, 0], rec["ee_pos"][t, 1], cfg.ee_height], q)
        for j, qj in zip(ARM_JOINTS + FINGER_JOINTS, list(q) + [0.0, 0.0]):
            c.resetJointState(env.robot.uid, j, float(qj), 0.0)
        x, y, yaw = (float(v) for v in rec["cube_pose"][t])
        c.resetBasePositionAndOrientation(env.bodies["cube"], [x, y, cfg.cube_size / 2],
                                          c.getQuaternionFromEuler([0, 0, yaw]))
        states.append((capture(env), t, t * cfg.dt))
    return states


def view_episode(cfg: ViewConfig) -> dict:
    """Replay one demonstration of a push-cube store to ``cfg.out``.

    First by actions: the env is reset with the episode's recorded seed (``meta/seed``,
    which also draws a varied episode's appearance) and steps through its recorded
    actions. Where the replayed cube or EE leaves the recorded path by more than
    ``REPLAY_TOLERANCE_M``, the recorded joint angles and cube poses are set directly
    instead (``poses``: exactly what the recording saw, without physics). For scripted
    recordings the fallback is the rule, not the exception: the store keeps the actions
    as float32, the recorder stepped the env with float64 ones, and that rounding grows
    through the cube's contacts (measured on three ``smooth`` episodes: the cube left the
    recording after 16-33 steps and was 5 mm off after 27-153). Stores without seeds or
    actions go to poses directly. ``--replay actions|poses`` forces one (``actions``
    keeps a diverging replay). The frame and the result say which was shown. Every frame shows
    the episode's four data-quality scores (:mod:`dpkit.data.quality`, over the whole
    store); ``--worst_by SCORE`` picks the episode with the lowest.
    """
    from dataclasses import replace

    from dpkit.config import from_dict
    from dpkit.data.quality import SCORES, score_store
    from dpkit.data.store import EpisodeStore
    from dpkit.envs.config import PushCubeConfig
    from dpkit.envs.push_cube import PushCubeEnv

    cfg.validate()
    store = EpisodeStore.open(cfg.store)
    if not store.attrs.get("env_config") or "cube_pose" not in store.keys:
        raise DpkitError(f"{cfg.store} is not a push-cube recording (no env_config or cube_pose); "
                         "view replays push-cube stores only")
    if store.n_episodes == 0:
        raise DpkitError(f"{cfg.store} has no episodes")
    try:
        rows = score_store(store).episodes
    except DpkitError:
        if cfg.worst_by:
            raise
        rows = None
    if cfg.worst_by:
        i = int(np.argmin([r[cfg.worst_by] for r in rows]))     # the first of equal lowest
    else:
        i = max(cfg.episode, 0)
    if not 0 <= i < store.n_episodes:
        raise DpkitError(f"--episode {i} is not in {cfg.store} (episodes 0..{store.n_episodes - 1})")
    keys = [k for k in ("action", "cube_pose", "ee_pos", "joints") if k in store.keys]
    rec = store.episode(i, keys)
    seed = int(store.meta("seed")[i]) if "seed" in store.meta_keys else None
    success = bool(store.meta("success")[i]) if "success" in store.meta_keys else None
    env_cfg = replace(from_dict(PushCubeConfig, store.attrs["env_config"]), obs=("state",))
    env, stage = PushCubeEnv(env_cfg), Stage()
    try:
        states, mode, error = None, "poses", None
        if cfg.replay != "poses" and seed is not None and "action" in rec:
            states, error = _replay_actions(env, seed, rec, strict=cfg.replay == "actions")
            mode = "actions"
        elif cfg.replay == "actions":
            raise DpkitError(f"{cfg.store} keeps no seed or actions for episode {i}: use --replay poses")
        if states is None:
            states, mode = _replay_poses(env, seed, rec), "poses"
        score = rows[i] if rows else {}
        bottom = "  ".join(f"{SCORE_LABELS[k]} {score[k]:.1f}" for k in SCORES if k in score)
        picks = pick_frames(len(states), cfg.every)
        stage.build(env.cfg)                    # the episode's own config (a varied one's colours)
        frames = []
        for n, j in enumerate(picks):
            state, step, sim_time = states[j]
            top = [f"{Path(cfg.store).name}  episode {i}" + (f"  (worst {cfg.worst_by})" if cfg.worst_by else ""),
                   f"step {step}/{len(rec['cube_pose'])}  t {sim_time:.2f} s  replay: {mode}"]
            if n == len(picks) - 1 and success is not None:
                top.append(("recorded: success", (90, 230, 90)) if success else ("recorded: failure", (255, 90, 90)))
            frames.append(overlay(stage.render(state, cfg.size), top + ([bottom] if bottom else [])))
    finally:
        stage.close()
        env.close()
        store.close()
    path = write_mp4(cfg.out, frames, env_cfg.control_hz / cfg.every)
    poster = write_poster(path.with_suffix(".png"), frames[-1])
    return {"video": str(path), "poster": str(poster), "episode": i, "frames": len(frames), "replay": mode,
            "max_replay_error_m": error, "seed": seed, "scores": {k: score[k] for k in SCORES if k in score}}
