"""Videos of episodes: ``dpkit eval --videos N`` and ``dpkit view`` (docs/evaluation.md).

An evaluation films the first N episodes of each policy (``--videos_of first``) or
its first N failures (``--videos_of failures``) into ``OUT/<policy>/videos/``:
``episode-XXXX.mp4`` (H.264 through PyAV, ``size`` x ``size`` pixels, from the
overview camera :meth:`dpkit.envs.scene.Cameras.video`) and ``episode-XXXX.png``, its
last frame, as the poster (and ``episode-XXXX.json``: frames, render and encoding
seconds). Each frame carries the step, the simulated time and the
denoising steps K of the chunk being executed; the last one says whether the episode
succeeded.

The rollout (:func:`dpkit.eval.rollout.run_group`) calls the hook :class:`EpisodeVideos`:
``wants(episode)`` at the start of a group, ``frame(slot, env, info, calls)`` after
every env step of a filmed episode, ``finish(slot, result)`` when it ends. During the
episode the hook only logs the arm's joint angles and the cube's pose (tens of
microseconds a step); the frames are rendered once the group's filmed episodes have
ended, from those poses, on a private pybullet client (:class:`Stage`, the episode's
scene with a low-poly arm), and only for the episodes kept. So an episode that is not
filmed runs exactly as fast as without videos, and a filmed one that is dropped (a
success with ``failures``) costs only its pose log. Rendering holds up the group it
happens in (lockstep), so the wall times in that group's records include it. With
``failures`` the failure is only known at the end, so every episode of a group is
logged while fewer than N failure videos exist; of a group's failures the lowest
episode indices are filmed, and after the evaluation the folder keeps the N lowest
(several workers can each film one before they see the other's).

``dpkit view STORE`` replays one recorded demonstration (:func:`view_episode`).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError

VIDEOS_OF = ("first", "failures")
FONT_SIZE = 11


@dataclass
class VideoSpec:
    """What one policy's worker films (picklable: it travels with each group's task)."""

    dir: str                     # OUT/<policy>/videos
    n: int                       # episodes to film
    of: str = "first"            # first | failures
    size: int = 256              # pixels, square, even (H.264 in yuv420p)
    every: int = 1               # a frame every ``every`` control steps (and always the last)
    fps: float = 20.0            # frames per second of the file (control_hz / every: real time)
    label: str = ""              # the policy's name, on every frame
    steps: int | None = None     # K shown while no call of the episode has said its own


def video_spec(cfg, entry, env_cfg) -> VideoSpec | None:
    """The :class:`VideoSpec` of one evaluated policy (``cfg``: an EvalConfig), or None
    without ``--videos``."""
    if not getattr(cfg, "videos", 0):
        return None
    from dpkit.envs.config import PushCubeConfig
    if not isinstance(env_cfg, PushCubeConfig):
        raise DpkitError("--videos films the push-cube task only, not a gymnasium env")
    every = max(1, int(getattr(cfg, "video_every", 1)))
    return VideoSpec(dir=str(Path(cfg.out) / entry.name / "videos"), n=int(cfg.videos), of=cfg.videos_of,
                     size=int(getattr(cfg, "video_size", 256)), every=every,
                     fps=float(env_cfg.control_hz) / every, label=entry.name,
                     steps=entry.steps or (entry.meta.get("policy_config") or {}).get("diffusion", {}).get(
                         "inference_steps"))


def check_options(videos: int, of: str, size: int = 256, every: int = 1) -> None:
    """One-line errors for bad video options (EvalConfig.validate calls it)."""
    if videos < 0:
        raise DpkitError(f"--videos must be 0 (off) or a number of episodes, got {videos}")
    if of not in VIDEOS_OF:
        raise DpkitError(f"--videos_of must be one of {', '.join(VIDEOS_OF)}, got '{of}'")
    if size < 32 or size % 2:
        raise DpkitError(f"--video_size must be even and at least 32, got {size}")
    if every < 1:
        raise DpkitError(f"--video_every must be at least 1, got {every}")


# ---------------------------------------------------------------- poses, frames, files
def capture(env) -> tuple:
    """The arm's joint angles (fingers included) and the cube's pose: all a frame shows
    that moves."""
    from dpkit.envs.robot import ARM_JOINTS, FINGER_JOINTS
    c = env.c
    q = tuple(s[0] for s in c.getJointStates(env.robot.uid, ARM_JOINTS + FINGER_JOINTS))
    pos, orn = c.getBasePositionAndOrientation(env.bodies["cube"])
    return q, tuple(pos), tuple(orn)


LOW_POLY = True      # render the arm with its collision meshes (3.5k triangles, not 100k): about half the time


def _low_poly_urdf() -> str:
    """The Panda's URDF with its collision meshes as visuals, written once per machine
    (absolute mesh paths, so it can live in the temp folder)."""
    import hashlib
    import re
    import tempfile

    from dpkit.envs._bullet import pybullet_data
    from dpkit.envs.robot import URDF
    root = Path(pybullet_data.getDataPath()) / URDF
    text = re.sub(r"<visual>.*?</visual>", lambda m: m.group(0).replace("meshes/visual/", "meshes/collision/"),
                  root.read_text(), flags=re.S)
    text = text.replace("package://meshes/", f"{root.parent}/meshes/")
    path = Path(tempfile.gettempdir()) / f"dpkit-panda-video-{hashlib.sha1(text.encode()).hexdigest()[:10]}.urdf"
    if not path.is_file():
        tmp = path.with_name(f"{path.name}.{os.getpid()}.part")
        tmp.write_text(text)
        os.replace(tmp, path)
    return str(path)


class Stage:
    """A private DIRECT client where video frames are rendered: the episode's scene
    (``build_scene`` with its config: colours, cube size, light, distractor) and the arm,
    posed from logged states (:func:`capture`) without physics. Rendering here rather than
    in the env leaves the env alone, and the low-poly arm (``LOW_POLY``) halves the
    TinyRenderer's time per frame."""

    def __init__(self):
        from dpkit.envs._bullet import connect
        self.c = connect()
        self.cfg = None

    def build(self, cfg) -> None:
        from dpkit.envs.robot import URDF
        from dpkit.envs.scene import Cameras, build_scene
        c = self.c
        c.resetSimulation()
        self.bodies = build_scene(c, cfg)
        self.arm = c.loadURDF(_low_poly_urdf() if LOW_POLY else URDF, [0, 0, 0], useFixedBase=True)
        self.cameras = Cameras(c, cfg, self.bodies, self.arm)
        self.cfg = cfg

    def render(self, state: tuple, size: int) -> np.ndarray:
        """The overview camera's picture (:meth:`dpkit.envs.scene.Cameras.video`) of ``state``."""
        from dpkit.envs.robot import ARM_JOINTS, FINGER_JOINTS
        q, pos, orn = state
        c = self.c
        for j, qj in zip(ARM_JOINTS + FINGER_JOINTS, q):
            c.resetJointState(self.arm, j, float(qj), 0.0)
        c.resetBasePositionAndOrientation(self.bodies["cube"], list(pos), list(orn))
        return self.cameras.video(size)

    def close(self) -> None:
        from dpkit.envs._bullet import p
        try:
            self.c.disconnect()
        except p.error:
            pass


_FONT = None


def _font():
    global _FONT
    if _FONT is None:
        from PIL import ImageFont
        try:
            _FONT = ImageFont.load_default(size=FONT_SIZE)      # Pillow >= 10.1 with FreeType
        except (TypeError, OSError, ImportError):
            _FONT = ImageFont.load_default()                     # the built-in bitmap font
    return _FONT


def overlay(rgb: np.ndarray, top: list, bottom: list = ()) -> np.ndarray:
    """``rgb`` with the ``top`` lines on a darkened band at the top and the ``bottom``
    ones on a band at the bottom; a line is a text or (text, RGB colour), white by
    default (PIL, which matplotlib brings). A browser's controls cover the bottom band of
    a paused video, so what its poster must show goes on top."""
    from PIL import Image, ImageDraw
    img = np.array(rgb, dtype=np.uint8, copy=True)
    top = [(x, (255, 255, 255)) if isinstance(x, str) else x for x in top]
    bottom = [(x, (255, 255, 255)) if isinstance(x, str) else x for x in bottom]
    step = FONT_SIZE + 3
    if top:
        band = img[:step * len(top) + 4]
        band[:] = (band * 0.45).astype(np.uint8)
    if bottom:
        band = img[-(step * len(bottom) + 6):]
        band[:] = (band * 0.35).astype(np.uint8)
    pic = Image.fromarray(img)
    draw = ImageDraw.Draw(pic)
    font = _font()
    for k, (text, color) in enumerate(top):
        draw.text((4, 2 + k * step), text, fill=tuple(color), font=font)
    for k, (text, color) in enumerate(bottom):
        draw.text((4, img.shape[0] - step * (len(bottom) - k) - 3), text, fill=tuple(color), font=font)
    return np.asarray(pic)


def write_mp4(path: str | Path, frames: list[np.ndarray], fps: float) -> Path:
    """H.264 (yuv420p, web-playable, ``+faststart``) of RGB ``frames``; written to a
    hidden part file and renamed, so a file named ``*.mp4`` is always complete."""
    import av
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.part")
    h, w = frames[0].shape[:2]
    container = av.open(str(tmp), mode="w", format="mp4", options={"movflags": "+faststart"})
    try:
        stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.options = {"crf": "23", "preset": "veryfast", "threads": "1"}
        for f in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")))
        container.mux(stream.encode(None))
    finally:
        container.close()
    os.replace(tmp, path)
    return path


def write_poster(path: str | Path, frame: np.ndarray) -> Path:
    from PIL import Image
    Image.fromarray(frame).save(path)
    return Path(path)


def read_frames(path: str | Path) -> list[np.ndarray]:
    """Decode a video back to RGB frames (tests, checks)."""
    import av
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def videos_in(folder: str | Path) -> list[Path]:
    """The finished episode videos of a folder, by episode."""
    folder = Path(folder)
    return sorted(folder.glob("episode-*.mp4")) if folder.is_dir() else []


def prune(folder: str | Path, n: int) -> list[Path]:
    """Keep the ``n`` lowest-numbered videos (posters, facts) of ``folder``; return the kept."""
    files = videos_in(folder)
    for f in files[n:]:
        for suffix in (".mp4", ".png", ".json"):
            f.with_suffix(suffix).unlink(missing_ok=True)
    return files[:n]


def _pick(n_states: int, every: int) -> list[int]:
    """Indices of the logged states that become frames: every ``every``-th, and the last."""
    idx = list(range(0, n_states, every))
    if idx[-1] != n_states - 1:
        idx.append(n_states - 1)
    return idx


# ---------------------------------------------------------------- the rollout's hook
@dataclass
class _Film:
    env: object
    cfg: object                                     # the episode's env config (a varied one's own)
    states: list = field(default_factory=list)      # (capture(env), step, sim_time, K)
    result: dict | None = None


class EpisodeVideos:
    """The frame hook of :func:`dpkit.eval.rollout.run_group` (module docstring)."""

    def __init__(self, spec: VideoSpec):
        self.spec = spec
        self.dir = Path(spec.dir)
        self._open: dict[int, _Film] = {}
        self._ended: list[_Film] = []
        self.rendered = 0                       # frames rendered so far (tests count them)
        self.written: list[Path] = []
        self._stage: Stage | None = None

    def wants(self, episode: int) -> bool:
        """Whether to log ``episode`` (asked when its group starts)."""
        if self.spec.of == "first":
            return episode < self.spec.n
        return len(videos_in(self.dir)) < self.spec.n

    def frame(self, slot: int, env, info: dict | None = None, calls: list | None = None) -> None:
        """After a reset (``info`` None) or an env step of the episode in ``slot``."""
        if info is None:
            film = self._open[slot] = _Film(env, env.cfg)
            step, sim_time = 0, 0.0
        else:
            film = self._open[slot]
            step, sim_time = int(info["steps"]), float(info["sim_time"])
        k = (calls[-1].get("steps") if calls else None) or self.spec.steps
        film.states.append((capture(env), step, sim_time, k))

    def finish(self, slot: int, result: dict) -> None:
        """The episode in ``slot`` ended; once every logged episode of the group has,
        the kept ones are rendered and written."""
        film = self._open.pop(slot, None)
        if film is None:
            return
        film.result = result
        if result["sim_time"] > film.states[-1][2] + 1e-9:     # ended while the robot held (env.advance)
            film.states.append((capture(film.env), result["steps"], result["sim_time"], film.states[-1][3]))
        self._ended.append(film)
        if not self._open:
            ended, self._ended = sorted(self._ended, key=lambda f: f.result["episode"]), []
            for f in ended:
                if self.spec.of == "failures" and (f.result["success"] or len(videos_in(self.dir)) >= self.spec.n):
                    continue
                self.written.append(self._write(f))
            if self._stage is not None:
                self._stage.close()
                self._stage = None

    def _write(self, film: _Film) -> Path:
        spec, res = self.spec, film.result
        max_steps = film.cfg.max_steps
        t0 = time.perf_counter()
        if self._stage is None:
            self._stage = Stage()
        self._stage.build(film.cfg)
        frames = []
        picks = _pick(len(film.states), spec.every)
        for n, i in enumerate(picks):
            state, step, sim_time, k = film.states[i]
            top = [f"{spec.label}  episode {res['episode']}"[:44],
                   f"step {step}/{max_steps}  t {sim_time:.2f} s  K {k if k else '-'}"]
            if n == len(picks) - 1:
                top.append((f"SUCCESS at step {res['steps']}", (90, 230, 90)) if res["success"] else
                           (f"FAILED: cube {100 * res['final_dist']:.1f} cm from target", (255, 90, 90)))
            frames.append(overlay(self._stage.render(state, spec.size), top))
        self.rendered += len(frames)
        t1 = time.perf_counter()
        path = write_mp4(self.dir / f"episode-{res['episode']:04d}.mp4", frames, spec.fps)
        write_poster(path.with_suffix(".png"), frames[-1])
        # What the video cost (the benchmark and docs read it): render (scene + frames + overlay), encode.
        facts = {"episode": res["episode"], "success": res["success"], "frames": len(frames), "fps": spec.fps,
                 "size": spec.size, "render_s": round(t1 - t0, 3), "encode_s": round(time.perf_counter() - t1, 3)}
        path.with_suffix(".json").write_text(json.dumps(facts) + "\n")
        return path


def make_hook(spec: VideoSpec | None) -> EpisodeVideos | None:
    return EpisodeVideos(spec) if spec is not None else None


# ---------------------------------------------------------------- dpkit view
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
        picks = _pick(len(states), cfg.every)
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
